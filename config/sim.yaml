# pybullet_bridge parameters (loaded by launch/sim.launch; launch args override some of them).
# Read once and validated (vs_grasping.sim.driver.BridgeParams): an unknown key or a mistyped
# value stops the node with a message naming it.
camera_rate: 15.0          # Hz of sim time: RGB, depth and camera_info
joint_state_rate: 100.0    # Hz of sim time: /joint_states
velocity_timeout: 0.1      # s: a joint velocity command older than this is zeroed (Kinova driver)
depth_noise: false         # add structured-light depth noise (sigma = 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2)
# The table (table_height / table_width / table_depth, m) is set by launch/sim.launch's args and
# rebuilt per benchmark trial by sim/reset; it is not a key here (the launch args would lose).
# The mobile base (issue 19; vs_grasping.sim.driver.BaseParams, sim.base's BaseLimits and
# PoseControllerParams). cmd_vel (base frame), odom + tf odom -> base_footprint, move_base.
# The limits are chosen for short moves beside a table, in the range of indoor service robots'
# navigation settings; they are not the MBot's datasheet (see sim/base.py).
base:
  limits:
    max_vx: 0.3              # m/s, forward and backward
    max_vy: 0.3              # m/s, sideways; 0 = a differential drive (the controller turns first)
    max_wz: 0.8              # rad/s
    max_linear_accel: 0.5    # m/s^2, on the (vx, vy) vector
    max_angular_accel: 1.5   # rad/s^2
    cmd_timeout: 0.5         # s: a cmd_vel older than this is replaced by zero (the base brakes)
  controller:                # move_base's pose controller
    xy_tolerance: 0.01       # m: SUCCEEDED within this distance of the goal ...
    yaw_tolerance: 0.02      # rad: ... and this heading error (it aims at half of each)
    timeout: 30.0            # s of sim time: ABORTED after this long
  odom_rate: 50.0            # Hz of sim time: odom and tf odom -> base_footprint
  collision_margin: 0.01     # m: a base step that would bring the robot this close to the table
                             # or a box (any link), or its base/head to an object, is refused:
                             # the base stops (a move_base goal ABORTS naming the collision)
