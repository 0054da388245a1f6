# The online arm correction (issue 17): mount errors where the pregrasp planner, the head's aim at
# the wrist and the table clearance all trust the believed arm, so visual servoing alone loses
# grasps (tags out of view after the pregrasp, paths into the table, the start in collision).
# Each error runs the near row with visual servoing twice: with the correction the wrist tags give
# at CHECK_TAGS (the default) and without it (online_correction: false).
#   rosrun vs_grasping benchmark --scenario online_correction --out out/online_correction
# Units: m, rad, s. summary.by_group reports each group.
name: online_correction
description: "visual servoing with and without the online arm correction, large mount errors"
table_height: 0.74          # m
seed: 17
repetitions: 1
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 900          # s wall
camera_mount_error: "0 0 0 0 0 0"
visual_feedback: true
target_tracking: false
stopping_distance: 0.005    # m
yaw: 0.0                    # rad
groups:
  - {name: forward_10cm_corrected, arm_mount_error: "0.10 0 0 0 0 0", online_correction: true,
     grid: {objects: [water_bottle, tall_mug, orange], x: [0.0], y: [0.0]}}
  - {name: forward_10cm_uncorrected, arm_mount_error: "0.10 0 0 0 0 0", online_correction: false,
     grid: {objects: [water_bottle, tall_mug, orange], x: [0.0], y: [0.0]}}
  - {name: up_5cm_corrected, arm_mount_error: "0 0 0.05 0 0 0", online_correction: true,
     grid: {objects: [water_bottle, tall_mug, orange], x: [0.0], y: [0.0]}}
  - {name: up_5cm_uncorrected, arm_mount_error: "0 0 0.05 0 0 0", online_correction: false,
     grid: {objects: [water_bottle, tall_mug, orange], x: [0.0], y: [0.0]}}
  - name: forward_12cm_corrected       # the envelope's three placements (config/scenarios/envelope.yaml)
    arm_mount_error: "0.12 0 0 0 0 0"
    online_correction: true
    trials: &envelope_placements
      - {object: water_bottle, class: bottle, position: [-0.125, 0.0]}
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.125, 0.20]}
  - name: forward_12cm_uncorrected
    arm_mount_error: "0.12 0 0 0 0 0"
    online_correction: false
    trials: *envelope_placements
