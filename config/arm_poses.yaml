# Named arm poses for go_to_pose(name): joint positions j2s6s300_joint_1..6 in rad
# (limits: j2 47..313 deg, j3 19..341 deg, j5 30..330 deg; j1, j4, j6 continuous).
# The straight joint-space path between resting and ready stays >= 5 cm from the body and the
# table (checked by test/test_sim.py).
poses:
  # Folded beside the torso: upper arm up, forearm down, hand at ~(0.07, -0.33, 0.65) m in base_link.
  resting: [5.05, 1.54, 5.69, 0.19, 2.23, 2.82]
  # Elbow up, hand ~(0.31, -0.31, 0.93) m in front of the arm, pointing forward 0.2 rad down.
  ready: [4.62, 1.96, 5.63, 1.32, 1.71, 4.21]
  # Hand ~(0.36, -0.51, 0.97) m, to the right above the table, a wrist tag plate facing the head
  # camera (pan towards the hand, ~-0.93 rad): it stays in view with the arm up to 10 cm and
  # 10 deg away from where the model has it (test/unit/planning/test_tag_view_pose.py). The grasp
  # pipeline shows the tags here when they were not in view at a pregrasp (SHOW_TAGS), to measure
  # the online arm correction.
  tag_view: [4.908, 3.094, 5.689, 1.739, 1.949, 5.268]
