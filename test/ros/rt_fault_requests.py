#!/usr/bin/env python3
"""rostest node for fault_bad_requests.test (issue 16): odd class names, a cancel in each
moving state, then a normal grasp; every answer within ANSWER_LIMIT s of sim time with a defined
code. Scored from the simulator's ground truth (sim/get_ground_truth) and /joint_states."""
import os
import sys

import numpy as np
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus

from vs_grasping.msg import GraspObjectGoal
from vs_grasping.nodes.ros_io import pose_to_matrix
from vs_grasping.srv import GraspObjectResponse as R

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rt_grasp import GraspCases  # noqa: E402  (the sibling rostest node's cases and helpers)

ANSWER_LIMIT = 5.0      # s sim, from the request (or the cancel) to its answer
ODD_NAMES = ("", "x" * 10000, "бутылка", "\U0001F37A", "bottle\x00")
CANCEL_IN = ("SWEEP_HEAD", "MOVE_TO_PREGRASP", "VISUAL_SERVO", "LIFT_AND_LOWER",
             "GO_TO_RESTING")


class BadRequests(GraspCases):
    def test_1_odd_class_names_answer_unknown_class_at_once(self):
        for name in ODD_NAMES:
            t0 = rospy.get_time()
            reply = self.grasp(object_class=name)
            took = rospy.get_time() - t0
            self.assertEqual(reply.code, R.UNKNOWN_CLASS, "%r: %s" % (name[:20], reply.message))
            self.assertLess(took, ANSWER_LIMIT, "%r answered after %.1f s" % (name[:20], took))
            self.assertLess(len(reply.message), 400, "the message repeats a huge name")

    def test_2_cancel_in_every_moving_state_then_a_grasp(self):
        for state in CANCEL_IN:
            self.place("water_bottle", 0.0, 0.10)
            self.action.send_goal(GraspObjectGoal(object_class="bottle"))
            deadline = rospy.get_time() + 180.0
            while state not in self.states and rospy.get_time() < deadline:
                if self.action.get_state() not in (GoalStatus.PENDING, GoalStatus.ACTIVE):
                    break
                rospy.sleep(0.02)
            self.assertIn(state, self.states, "the grasp ended (%s) before %s" % (
                self.action.get_state(), state))
            rospy.sleep(0.3)                     # in the state's motion, not its first moment
            t0 = rospy.get_time()
            self.action.cancel_goal()
            self.assertTrue(self.action.wait_for_result(rospy.Duration(30.0)))
            took = rospy.get_time() - t0
            self.assertEqual(self.action.get_state(), GoalStatus.PREEMPTED, state)
            self.assertEqual(self.action.get_result().code, R.PREEMPTED, state)
            self.assertLess(took, ANSWER_LIMIT, "cancel in %s answered after %.1f s"
                            % (state, took))
            rospy.sleep(0.5)
            before = pose_to_matrix(self.truth(names=[]).hand_tool_pose)[:3, 3]
            rospy.sleep(1.0)
            after = pose_to_matrix(self.truth(names=[]).hand_tool_pose)[:3, 3]
            self.assertLess(np.linalg.norm(after - before), 0.005,
                            "the arm kept moving after a cancel in %s" % state)
            rospy.loginfo("cancel in %s: PREEMPTED after %.2f s, arm still", state, took)
        self.assert_grasped("water_bottle", "bottle", 0.0, 0.10)


for _name in dir(GraspCases):      # only this file's cases run (no skipped tests)
    if _name.startswith("test_"):
        setattr(BadRequests, _name, None)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "rt_fault_requests", BadRequests)
