# The calibration-tolerance envelope: grasp success against the error of the arm's mount in the
# model the stack believes (the simulator always runs the true robot), for visual servoing and
# the open-loop baseline. Each sweep runs the same 3 placements (the reference grid's diagonal:
# water bottle left-near, tall mug in the middle, orange right-far; yaw 0) at each magnitude and
# in both modes; the summary draws success (95% Wilson intervals) against the magnitude, one line
# per sweep and mode (envelope.png).
#   arm_left      arm mount error +y (base_link, the robot's left)  0, 4, 8, 12 cm
#   arm_right     -y                                                4, 8, 12 cm
#   arm_forward   +x (away from the robot)                          4, 8, 12 cm
#   arm_up        +z                                                4, 8, 12 cm
#   arm_yaw       yaw about the mount's z                           5, 10 deg
#   camera_tilt   camera_mount_error pitch (head axes)              1.5, 3 deg
# The sweeps other than arm_left have no 0: arm_left's 0 is the same stack (no error) and stands
# in for theirs in the figure. 17 points x 2 modes x 3 placements = 102 trials, 34 stacks.
# The reference measured one point: 8 cm to the right, 3/3 with visual servoing, 0/3 open loop.
#   rosrun vs_grasping benchmark --scenario envelope --out out/envelope [--workers N | --ray ADDRESS]
# Units: m, rad, s (magnitudes in m or rad; `unit` is only how the summary shows them).
name: envelope
description: "success against arm-mount (4 directions, yaw) and camera-tilt error, visual servoing vs open loop"
seed: 20
repetitions: 1
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 900          # s wall
table_height: 0.74          # m
arm_mount_error: "0 0 0 0 0 0"      # m, rad: each sweep adds magnitude x direction to it
camera_mount_error: "0 0 0 0 0 0"   # m, rad
target_tracking: false
stopping_distance: 0.005    # m, the stack default
yaw: 0.0                    # rad
groups:
  - name: arm_left
    sweep: {parameter: arm_mount_error, direction: left, magnitudes: [0.0, 0.04, 0.08, 0.12],
            unit: cm, visual_feedback: [true, false]}
    trials: &placements
      - {object: water_bottle, class: bottle, position: [-0.125, 0.0]}
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.125, 0.20]}
  - name: arm_right
    sweep: {parameter: arm_mount_error, direction: right, magnitudes: [0.04, 0.08, 0.12],
            unit: cm, visual_feedback: [true, false]}
    trials: *placements
  - name: arm_forward
    sweep: {parameter: arm_mount_error, direction: forward, magnitudes: [0.04, 0.08, 0.12],
            unit: cm, visual_feedback: [true, false]}
    trials: *placements
  - name: arm_up
    sweep: {parameter: arm_mount_error, direction: up, magnitudes: [0.04, 0.08, 0.12],
            unit: cm, visual_feedback: [true, false]}
    trials: *placements
  - name: arm_yaw           # 5 and 10 deg
    sweep: {parameter: arm_mount_error, direction: yaw, magnitudes: [0.0872665, 0.1745329],
            unit: deg, visual_feedback: [true, false]}
    trials: *placements
  - name: camera_tilt       # 1.5 and 3 deg
    sweep: {parameter: camera_mount_error, direction: pitch, magnitudes: [0.0261799, 0.0523599],
            unit: deg, visual_feedback: [true, false]}
    trials: *placements
