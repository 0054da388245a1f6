# ERL "Object Grasping and Manipulation" functionality benchmark as in the reference (Sec. 6.1,
# Tables 6.1 and 6.2): each of the 5 objects at each of the 9 positions of the 3x3 grid on a 74 cm
# dining table, 45 grasps, correct calibration, visual servoing on.
#   rosrun vs_grasping benchmark --scenario erl_grasping --out out/erl_grasping --workers 2
# Units: m, rad, s. Scoring: success when the object rose more than success_lift (RSBB, 2 cm);
# results.json also reports the ERL referee box's 3 cm criterion (success_rate_3cm).
name: erl_grasping
description: "5 objects x 3x3 grid (reference Tables 6.1/6.2), calibrated robot, visual servoing"
table_height: 0.74          # m, the table top (any value in 0.55-0.90 m is built)
seed: 1                     # per-trial seeds derive from it and the trial index
repetitions: 1              # grasps per (object, position)
success_lift: 0.02          # m, the reference's (RSBB) success threshold
settle_time: 0.5            # s sim time between placing the object and the grasp request
trial_timeout: 900          # s wall for one /grasp_object reply before the trial is ABORTED
arm_mount_error: "0 0 0 0 0 0"      # m, rad: the believed model is correct
camera_mount_error: "0 0 0 0 0 0"   # m, rad
visual_feedback: true       # PBVS for the final approach
target_tracking: false      # the object is localised once, at the start (reference default)
stopping_distance: 0.005    # m, |h - g| at which the servo stops (reference: 1 cm; the stack default 5 mm)
yaw: 0.0                    # rad, object yaw on the table (the mug's handle to the robot's left)
grid:
  objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange]
  x: [-0.125, 0.0, 0.125]   # m, table grid frame: to the robot's left (reference Fig. 6.3)
  y: [0.0, 0.10, 0.20]      # m, away from the robot: near, middle, far row
