# Calibration-error tolerance test of the reference (Sec. 6.2.3): the arm's mount in the model the
# stack believes is 8 cm to the right of the true one (arm_mount_error y = -0.08 m; the simulator
# always runs the true robot). First the reference's comparison, bottle, tall mug and orange at
# one position each without (open loop: reference 0/3) and with visual feedback (reference 3/3),
# then the full 3x3 grid with all 5 objects and visual feedback (goal: >= 95%).
#   rosrun vs_grasping benchmark --scenario tolerance_8cm --out out/tolerance_8cm --workers 2
# Units: m, rad, s. Groups share the defaults below and override visual_feedback; results.json's
# summary.by_group and summary.md report each group on its own.
name: tolerance_8cm
description: "arm mount 8 cm off to the right: open loop vs visual servoing, then the grid"
table_height: 0.74          # m
seed: 8
repetitions: 1
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 900          # s wall
arm_mount_error: "0 -0.08 0 0 0 0"  # m, rad: believed arm mount 8 cm to the right (base_link -y)
camera_mount_error: "0 0 0 0 0 0"   # m, rad
target_tracking: false
stopping_distance: 0.005    # m, the stack default (reference: 1 cm)
yaw: 0.0                    # rad
groups:
  - name: open_loop         # no visual feedback: the final approach trusts the (wrong) model
    visual_feedback: false
    trials:
      - {object: water_bottle, class: bottle, position: [0.0, 0.10]}
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.0, 0.10]}
  - name: visual_servo      # same three grasps with visual servoing
    visual_feedback: true
    trials:
      - {object: water_bottle, class: bottle, position: [0.0, 0.10]}
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.0, 0.10]}
  - name: grid              # 5 objects x 9 positions with visual servoing
    visual_feedback: true
    grid:
      objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange]
      x: [-0.125, 0.0, 0.125]   # m, grid frame, robot's left
      y: [0.0, 0.10, 0.20]      # m, away from the robot
