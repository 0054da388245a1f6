# The wide_table scenario (issue 19) with the mobile base bolted down: the same 30 trials (same
# seed, objects, region and order, so the same placements and yaws) run with base_motion false,
# i.e. from the start pose only, as erl_grasping is run. Compare with wide_table.yaml.
#   rosrun vs_grasping benchmark --scenario wide_table_fixed_base --out out/wide_table_fixed_base --workers 2
# Table grid frame (bench/scenario.py): origin 0.14 m behind the table's near edge on its centre
# line, base_link (0.50, -0.10) at the start pose; x to the robot's left, y away from it. The
# robot's start pose faces grid x = +0.10 (base_link y = 0): the region below is centred there.
# Units: m, rad, s.
name: wide_table_fixed_base
description: "the 30 wide_table trials with the base bolted down (base_motion false): what one standing point reaches"
seed: 19
repetitions: 1
success_lift: 0.02          # m, the reference's (RSBB) success threshold
settle_time: 0.5            # s sim
trial_timeout: 1200         # s wall, as wide_table's
table_height: 0.74          # m
table_size: [1.60, 0.80]    # m, [width (base y), depth (base x)]; near edge and centre line stay
arm_mount_error: "0 0 0 0 0 0"      # m, rad
camera_mount_error: "0 0 0 0 0 0"   # m, rad
visual_feedback: true
target_tracking: false
stopping_distance: 0.005    # m
base_motion: false          # the base stays at its start pose (the launch arg base_motion:=false)
yaw: random                 # rad, uniform in [-pi, pi) per trial
region: {x: [-0.40, 0.60], y: [-0.10, 0.40]}   # m, grid frame: 1.0 m wide (base_link y -0.5..0.5), 0.5 m deep (base_link x 0.40..0.90)
random:
  objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange]
  per_object: 6
