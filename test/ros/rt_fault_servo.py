#!/usr/bin/env python3
"""rostest node for test/ros/fault_servo_death.test: servo_node dies while a grasp servos.

Driven through the /grasp action only; the arm's motion is read from /joint_states, the object's
from sim/get_ground_truth (scoring only). servo_node is killed with rosnode (as a crash would end
it); servo.launch respawns it.
"""
import math
import unittest

import actionlib
import rosnode
import rospy
import rostest
from sensor_msgs.msg import JointState

from vs_grasping.msg import GraspObjectAction, GraspObjectGoal, GraspState
from vs_grasping.srv import GetGroundTruth, GraspObjectResponse as R, ResetSim, SpawnObject

ARM = ["j2s6s300_joint_%d" % i for i in range(1, 7)]
ANSWER_WITHIN = 20.0     # s (sim) from the kill to the grasp's result
STILL_SPEED = 0.01       # rad/s, largest arm joint speed that counts as still


class ServoDeath(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_fault_servo")
        for srv in ("sim/reset", "sim/spawn_object", "sim/get_ground_truth"):
            rospy.wait_for_service(srv, timeout=300)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.action = actionlib.SimpleActionClient("grasp", GraspObjectAction)
        assert cls.action.wait_for_server(rospy.Duration(300)), "grasp action not available"
        cls.state, cls.speed = "", math.nan
        rospy.Subscriber("grasp_manager/state", GraspState, cls._on_state, queue_size=50)
        rospy.Subscriber("/joint_states", JointState, cls._on_joints, queue_size=1)

    @classmethod
    def _on_state(cls, msg):
        cls.state = msg.state

    @classmethod
    def _on_joints(cls, msg):
        if all(n in msg.name for n in ARM) and len(msg.velocity):
            cls.speed = max(abs(msg.velocity[msg.name.index(n)]) for n in ARM)

    def place_bottle(self):
        reply = self.reset(arm_pose="", arm_positions=[], remove_objects=True)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        reply = self.spawn(object_id="water_bottle", name="", x=0.0, y=0.10, yaw=0.0)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        rospy.sleep(1.0)

    def wait_for(self, predicate, timeout):
        deadline = rospy.get_time() + timeout
        while not predicate() and rospy.get_time() < deadline and not rospy.is_shutdown():
            rospy.sleep(0.05)
        return predicate()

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
        self.assertTrue(self.wait_for(lambda: self.speed < STILL_SPEED, 5.0),
                        "arm still moving at %.3f rad/s" % self.speed)
        rospy.sleep(1.0)
        self.assertLess(self.speed, STILL_SPEED)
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
