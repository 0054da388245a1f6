# pybullet_bridge parameters (loaded by launch/sim.launch; launch args override some of them).
# Read once and validated (vs_grasping.sim.driver.BridgeParams): an unknown key or a mistyped
# value stops the node with a message naming it.
camera_rate: 15.0          # Hz of sim time: RGB, depth and camera_info
joint_state_rate: 100.0    # Hz of sim time: /joint_states
velocity_timeout: 0.1      # s: a joint velocity command older than this is zeroed (Kinova driver)
depth_noise: false         # add structured-light depth noise (sigma = 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2)
# The table (table_height / table_width / table_depth, m) is set by launch/sim.launch's args and
# rebuilt per benchmark trial by sim/reset; it is not a key here (the launch args would lose).
