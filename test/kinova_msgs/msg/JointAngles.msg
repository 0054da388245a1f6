# Joint angles of kinova-ros (kinova_msgs/JointAngles), deg per actuator (the driver's
# out/joint_angles, the joint_angles action). joint7 is unused on 6-DoF arms.
float32 joint1
float32 joint2
float32 joint3
float32 joint4
float32 joint5
float32 joint6
float32 joint7
