# Finger positions of kinova-ros (kinova_msgs/FingerPosition), encoder units per finger:
# 0 = open .. about 6800 = closed (80 deg).
float32 finger1
float32 finger2
float32 finger3
