# Self-calibration (issue 17): for each injected error, the worker runs
# `calibrate_arm_mount --execute` once on the stack (calibrate: true), relaunches it with the
# correction, and the trials then grasp OPEN LOOP (visual_feedback: false: the final approach
# trusts the corrected model alone). Each record keeps the calibration's JSON; compare it with
# the injected truth with `rosrun vs_grasping check_calibration OUT`.
#   rosrun vs_grasping benchmark --scenario calibration --out out/calibration --workers 1
# The last two groups are tolerance_8cm's comparison after calibration: the arm 8 cm to the
# right, bottle, tall mug and orange open loop (without calibration 0/3) and with visual
# servoing (3/3). The open-loop one shares the first group's stack (one calibration).
# Units: m, rad, s. Errors "x y z roll pitch yaw": arm in base_link axes, camera in head axes.
name: calibration
description: "calibrate_arm_mount for 8 injected errors, then open-loop grasps on the corrected model"
table_height: 0.74          # m
seed: 17
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 900          # s wall
calibrate: true
visual_feedback: false
groups:
  - name: arm_8cm_right
    arm_mount_error: "0 -0.08 0 0 0 0"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: arm_10cm_forward
    arm_mount_error: "0.10 0 0 0 0 0"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: arm_5cm_up
    arm_mount_error: "0 0 0.05 0 0 0"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: arm_yaw_10deg
    arm_mount_error: "0 0 0 0 0 0.174533"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: arm_roll_5deg
    arm_mount_error: "0 0 0 0.087266 0 0"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: arm_combined      # 5 cm forward, 4 cm right, 3 cm up, roll 3, pitch -2, yaw 6 deg
    arm_mount_error: "0.05 -0.04 0.03 0.052360 -0.034907 0.104720"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: camera_tilt_3deg  # the believed camera pitched 3 degrees (head axes)
    camera_mount_error: "0 0 0 0 0.052360 0"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: camera_shift_2cm  # the believed camera 2 cm off sideways (head y)
    camera_mount_error: "0 0.02 0 0 0 0"
    trials: [{object: water_bottle, class: bottle, position: [0.0, 0.10]}]
  - name: tolerance_8cm_open_loop
    arm_mount_error: "0 -0.08 0 0 0 0"
    trials:
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.0, 0.10]}
  - name: tolerance_8cm_visual_servo
    arm_mount_error: "0 -0.08 0 0 0 0"
    visual_feedback: true
    trials:
      - {object: water_bottle, class: bottle, position: [0.0, 0.10]}
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.0, 0.10]}
