#!/usr/bin/env python3
"""Helper of rt_fault_manager.py: sends one finger goal (close all three) to arm/finger_positions
and then waits to be killed."""
import actionlib
import rospy

from vs_grasping.msg import SetFingerPositionsAction, SetFingerPositionsGoal

if __name__ == "__main__":
    rospy.init_node("rt_fault_finger_client")
    client = actionlib.SimpleActionClient("arm/finger_positions", SetFingerPositionsAction)
    client.wait_for_server(rospy.Duration(60))
    client.send_goal(SetFingerPositionsGoal(positions=[100.0, 100.0, 100.0]))
    rospy.spin()
