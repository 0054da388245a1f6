# Joint velocity command of kinova-ros (kinova_msgs/JointVelocity), deg/s per actuator.
# The driver's in/joint_velocity takes it; it must be streamed at 100 Hz (one command per 10 ms
# cycle of the arm's DSP). joint7 is unused on 6-DoF arms.
float32 joint1
float32 joint2
float32 joint3
float32 joint4
float32 joint5
float32 joint6
float32 joint7
