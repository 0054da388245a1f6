# Smoke test of the benchmark: three quick grasps (the easiest object classes, middle row), one
# stack, correct calibration. Used by test/benchmark_smoke.test.
#   rosrun vs_grasping benchmark --scenario smoke --out /tmp/bench_smoke
# Units: m, rad, s.
name: smoke
description: "3 quick grasps: bottle, coffee cup, tall mug on the middle row"
table_height: 0.74          # m
seed: 3
success_lift: 0.02          # m
settle_time: 0.5            # s sim
trial_timeout: 600          # s wall
visual_feedback: true
trials:
  - {object: water_bottle, class: bottle, position: [0.0, 0.10], yaw: 0.0}
  - {object: coffee_cup, class: cup, position: [0.125, 0.10], yaw: 0.0}
  - {object: tall_mug, class: cup, position: [-0.125, 0.10], yaw: 0.0}
