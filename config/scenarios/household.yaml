# Household grasping: the stack in a cluttered, varied world. Every trial draws (from the seed,
# so this file always gives the same 72 trials): the target's position uniformly over the
# reachable part of the table (grid frame x in [-0.25, 0.25] m, y in [0.0, 0.30] m: the `region`
# below, cut to each table less the object's margin), its yaw uniformly in [-pi, pi), and 0-3
# distractors of any catalogue object (the target's class included: a distractor of its class is
# always >= 5 cm farther from the robot, so the target stays the class's nearest object), each
# with a random position (>= 2 cm between footprints) and yaw.
# Groups: three table heights (0.60, 0.74, 0.85 m), each with its own table size; in each, the
# five benchmark objects and the three evaluation-only instances (small_bottle, short_mug,
# paper_cup: never in the detector's training data), 3 trials per object = 24 per table, 72 in
# all. The requested class is always the target object's class.
# Scoring: success = target lifted > 2 cm AND no distractor disturbed (moved > 3 cm, tipped
# > 30 deg or lifted); summary.md also gives the raw rate, rates by object and table height.
#   rosrun vs_grasping benchmark --scenario household --out out/household --workers 2
# Units: m, rad, s.
name: household
description: "8 objects (3 unseen) x 3 table heights x 3 random placements, random yaw, 0-3 random distractors"
seed: 2024
repetitions: 1
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 900          # s wall
arm_mount_error: "0 0 0 0 0 0"      # m, rad
camera_mount_error: "0 0 0 0 0 0"   # m, rad
visual_feedback: true
target_tracking: false
stopping_distance: 0.005    # m
yaw: random                 # rad, uniform in [-pi, pi) per trial
region: {x: [-0.25, 0.25], y: [0.0, 0.30]}   # m, grid frame: the reachable part of the table
distractors: {count: [0, 3], objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange, small_bottle, short_mug, paper_cup]}
groups:
  - name: table_060         # low coffee-table height, a small square table
    table_height: 0.60      # m
    table_size: [0.90, 0.70]   # m, width (base y) x depth (base x)
    random: &objects
      objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange, small_bottle, short_mug, paper_cup]
      per_object: 3
  - name: table_074         # the reference's 74 cm dining table
    table_height: 0.74      # m
    table_size: [1.20, 0.80]   # m
    random: *objects
  - name: table_085         # a kitchen counter: high and deep
    table_height: 0.85      # m
    table_size: [1.60, 1.00]   # m
    random: *objects
