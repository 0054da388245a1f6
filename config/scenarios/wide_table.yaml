# Reach the whole table (issue 19): a 1.6 x 0.8 m dining table (74 cm) and 30 placements drawn
# over a region 1.0 m wide and 0.5 m deep in front of the robot's start pose, most of them
# outside the 25 x 20 cm grid the arm reaches from one standing point (erl_grasping's). The grasp
# pipeline may move the mobile base (base_motion: true): when no pregrasp candidate qualifies
# from where it stands, or the wrist tags would leave the view, it asks pregrasp_planner's
# ~choose_standing_pose for a pose parallel to the perceived table edge, drives there
# (move_base), sweeps again and grasps. wide_table_fixed_base.yaml draws the same 30 trials
# (same seed, same order) with the base bolted down, for the comparison.
#   rosrun vs_grasping benchmark --scenario wide_table --out out/wide_table --workers 2
#   rosrun vs_grasping benchmark --scenario wide_table --out out/wide_table --dry-run
# Table grid frame (bench/scenario.py): origin 0.14 m behind the table's near edge on its centre
# line, base_link (0.50, -0.10) at the start pose; x to the robot's left, y away from it. The
# robot's start pose faces grid x = +0.10 (base_link y = 0): the region below is centred there.
# Units: m, rad, s.
name: wide_table
description: "5 objects x 6 random placements over 1.0 x 0.5 m of a 1.6 x 0.8 m table, random yaw, base motion on"
seed: 19
repetitions: 1
success_lift: 0.02          # m, the reference's (RSBB) success threshold
settle_time: 0.5            # s sim
trial_timeout: 1200         # s wall: a base move and a second sweep come on top of a grasp
table_height: 0.74          # m
table_size: [1.60, 0.80]    # m, [width (base y), depth (base x)]; near edge and centre line stay
arm_mount_error: "0 0 0 0 0 0"      # m, rad
camera_mount_error: "0 0 0 0 0 0"   # m, rad
visual_feedback: true
target_tracking: false
stopping_distance: 0.005    # m
base_motion: true           # the grasp pipeline may reposition the base
yaw: random                 # rad, uniform in [-pi, pi) per trial
region: {x: [-0.40, 0.60], y: [-0.10, 0.40]}   # m, grid frame: 1.0 m wide (base_link y -0.5..0.5), 0.5 m deep (base_link x 0.40..0.90)
random:
  objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange]
  per_object: 6
