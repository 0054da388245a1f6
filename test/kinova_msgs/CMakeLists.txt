# Test-only stand-in for kinova-ros's kinova_msgs: the messages and actions vs_grasping's
# kinova_adapter and fake_kinova_driver use, field for field as kinova-ros noetic-devel defines
# them (same package and type names, so the generated MD5 sums match the released package's).
# Built into vs_grasping's test workspace by `make build`; on a robot with ROS Noetic the
# released kinova_msgs (ros-noetic-kinova-msgs or a kinova-ros checkout) is used instead.
cmake_minimum_required(VERSION 3.10)
project(kinova_msgs)

find_package(catkin REQUIRED COMPONENTS message_generation actionlib_msgs)

add_message_files(DIRECTORY msg)
add_action_files(DIRECTORY action)
generate_messages(DEPENDENCIES actionlib_msgs)

catkin_package(CATKIN_DEPENDS message_runtime actionlib_msgs)
