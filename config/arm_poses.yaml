# Named arm poses for go_to_pose(name): joint positions j2s6s300_joint_1..6 in rad
# (limits: j2 47..313 deg, j3 19..341 deg, j5 30..330 deg; j1, j4, j6 continuous).
poses:
  # Folded beside the torso: upper arm up, forearm down, hand at ~0.65 m by the arm root.
  resting: [4.47, 1.47, 5.60, 2.28, 3.73, 4.33]
  # Forearm level towards the table, hand ~0.2 m above the table's near edge.
  ready: [2.82, 4.72, 0.53, 3.83, 2.71, 1.84]
