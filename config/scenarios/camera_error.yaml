# Camera miscalibration: the camera mount in the model the stack believes is wrong (the simulator
# always runs the true robot), the arm's mount in it right or 8 cm off. Visual servoing measures
# h (hand) and g (object) in the same camera frame, so its equilibrium does not depend on the
# camera mount; the pregrasp (planned in base_link from the believed camera) does.
# Each group is one stack configuration (camera_mount_error "x y z roll pitch yaw", m and rad,
# head axes) with the same placement subset of the reference grid: the 5 benchmark objects at
# 3 placements each (left-near (-0.125, 0.0), middle (0.0, 0.10), right-far (0.125, 0.20); yaw 0),
# 15 trials per error, 60 in all:
#   pitch_3deg   pitch +3 deg (0.05236 rad)
#   yaw_3deg     yaw +3 deg (0.05236 rad)
#   shift_2cm    a 2 cm shift along the head's x (0.02 m)
#   combined     pitch 3 deg + yaw 3 deg + 2 cm shift, with the 8 cm arm mount error of
#                tolerance_8cm.yaml (arm_mount_error y = -0.08 m)
#   rosrun vs_grasping benchmark --scenario camera_error --out out/camera_error --workers 2
# Units: m, rad, s.
name: camera_error
description: "camera mount errors (pitch 3 deg, yaw 3 deg, 2 cm, all + 8 cm arm error) on a 3-placement grid subset"
seed: 33
repetitions: 1
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 900          # s wall
table_height: 0.74          # m
arm_mount_error: "0 0 0 0 0 0"      # m, rad (the combined group overrides it)
visual_feedback: true
target_tracking: false
stopping_distance: 0.005    # m
yaw: 0.0                    # rad
groups:
  - name: pitch_3deg
    camera_mount_error: "0 0 0 0 0.05236 0"
    trials: &placements
      - {object: water_bottle, class: bottle, position: [-0.125, 0.0]}
      - {object: water_bottle, class: bottle, position: [0.0, 0.10]}
      - {object: water_bottle, class: bottle, position: [0.125, 0.20]}
      - {object: tall_mug, class: cup, position: [-0.125, 0.0]}
      - {object: tall_mug, class: cup, position: [0.0, 0.10]}
      - {object: tall_mug, class: cup, position: [0.125, 0.20]}
      - {object: coffee_cup, class: cup, position: [-0.125, 0.0]}
      - {object: coffee_cup, class: cup, position: [0.0, 0.10]}
      - {object: coffee_cup, class: cup, position: [0.125, 0.20]}
      - {object: espresso_cup, class: cup, position: [-0.125, 0.0]}
      - {object: espresso_cup, class: cup, position: [0.0, 0.10]}
      - {object: espresso_cup, class: cup, position: [0.125, 0.20]}
      - {object: orange, class: orange, position: [-0.125, 0.0]}
      - {object: orange, class: orange, position: [0.0, 0.10]}
      - {object: orange, class: orange, position: [0.125, 0.20]}
  - name: yaw_3deg
    camera_mount_error: "0 0 0 0 0 0.05236"
    trials: *placements
  - name: shift_2cm
    camera_mount_error: "0.02 0 0 0 0 0"
    trials: *placements
  - name: combined
    camera_mount_error: "0.02 0 0 0 0.05236 0.05236"
    arm_mount_error: "0 -0.08 0 0 0 0"
    trials: *placements
