#!/usr/bin/env python3
"""rostest node for test/ros/fault_servo_death.test: servo_node dies while a grasp servos.

Driven through the /grasp action only; the arm's motion is read from /joint_states (the shared
stack case, test/ros/fault_stack.py). servo_node is killed with rosnode (as a crash would end
it); servo.launch respawns it.
"""
import os
import sys

import rosnode
import rospy
import rostest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fault_stack import FaultStackCase  # noqa: E402  (the fault rostests' shared stack case)
from vs_grasping.msg import GraspObjectGoal  # noqa: E402
from vs_grasping.srv import GraspObjectResponse as R  # noqa: E402

ANSWER_WITHIN = 20.0     # s (sim) from the kill to the grasp's result
STILL_SPEED = 0.01       # rad/s, largest arm joint speed that counts as still


class ServoDeath(FaultStackCase):
    node_name = "rt_fault_servo"

    def test_servo_node_killed_while_servoing(self):
        self.place_bottle()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        self.assertTrue(self.wait_for(lambda: self.state == "VISUAL_SERVO", 240.0),
                        "the grasp never reached VISUAL_SERVO (state %s)" % self.state)
        rospy.sleep(0.5)                                  # servoing
        killed = rosnode.kill_nodes(["/servo_node"])
        self.assertEqual(killed[0], ["/servo_node"], "servo_node not killed: %s" % (killed,))
        t_kill = rospy.get_time()
        self.assertTrue(self.action.wait_for_result(rospy.Duration(ANSWER_WITHIN)),
                        "no grasp result %.0f s after servo_node died (state %s)"
                        % (ANSWER_WITHIN, self.state))
        answered = rospy.get_time() - t_kill
        result = self.action.get_result()
        print("rt_fault_servo: answered %.1f s after the kill: %s %r" % (answered,
                                                                  result.code_name, result.message))
        self.assertEqual(result.code, R.ABORTED, result.message)
        self.assertIn("SERVER_LOST", result.message)         # gone, or back without the goal
        # the arm is still: the velocity watchdog (0.1 s) and the manager's stop
        self.assertTrue(self.wait_for(lambda: self.speed_now() < STILL_SPEED, 5.0),
                        "arm still moving at %.3f rad/s" % self.speed_now())
        rospy.sleep(1.0)
        self.assertLess(self.speed_now(), STILL_SPEED)
        # servo_node respawns; the stack grasps again without a relaunch
        self.assertTrue(self.wait_for(lambda: "/servo_node" in rosnode.get_node_names(), 60.0),
                        "servo_node did not respawn")
        self.wait_for(lambda: self.state in ("", "IDLE") or not self.state, 1.0)
        self.place_bottle()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        self.assertTrue(self.action.wait_for_result(rospy.Duration(300)), "no second result")
        result = self.action.get_result()
        self.assertEqual(result.code, R.SUCCESS, "after the respawn: %s '%s'"
                         % (result.code_name, result.message))


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "fault_servo_death", ServoDeath)
