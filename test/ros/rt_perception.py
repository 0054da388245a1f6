#!/usr/bin/env python3
"""rostest node for test/ros/perception.test: target_object and hand_visual against ground truth.

A bottle stands on the middle of the grid; the head turned as the pipeline turns it, the object
localizer is asked for 'bottle' with the arm at rest (where the pipeline's sweep chooses the
object), then the arm is teleported (sim/reset, tests only) to the pregrasp the selector picks on
robot_description, beside the bottle. Ground truth (sim/get_ground_truth) only scores.
"""
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from std_msgs.msg import Float64, String

from vs_grasping.nodes.ros_io import pose_to_matrix
from vs_grasping.planning.pregrasp import PregraspSelector
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.sim.objects import OBJECTS
from vs_grasping.srv import GetGroundTruth, ResetSim, SpawnObject
from vs_grasping.training import dataset as ds

OPTICAL = "camera_rgb_optical_frame"
OBJECT_TOLERANCE = 0.03    # m, worst case allowed by the issue (1.5 cm median over the 45 scenes)
HAND_TOLERANCE = 0.015     # m, worst case allowed by the issue (5 mm median)


def translation(t):
    v = t.transform.translation
    return np.array([v.x, v.y, v.z])


class TestPerception(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_perception")
        for srv in ("sim/reset", "sim/spawn_object", "sim/get_ground_truth"):
            rospy.wait_for_service(srv, timeout=300)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        cls.listener = tf2_ros.TransformListener(cls.tf)
        cls.class_pub = rospy.Publisher("object_localizer/target_class", String, queue_size=1,
                                        latch=True)
        cls.head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)

    def wait_for_frame(self, frame, after, timeout):
        """The frame's translation in the optical frame once stamped after `after`, or None."""
        deadline = rospy.Time.now() + rospy.Duration(timeout)
        while rospy.Time.now() < deadline:
            rospy.sleep(0.2)
            try:
                t = self.tf.lookup_transform(OPTICAL, frame, rospy.Time(0))
            except tf2_ros.TransformException:
                continue
            if t.header.stamp > after:
                return translation(t)
        return None

    def test_target_object_and_hand_visual_agree_with_ground_truth(self):
        reset = rospy.ServiceProxy("sim/reset", ResetSim)
        reset(arm_pose="resting", remove_objects=True)
        reply = rospy.ServiceProxy("sim/spawn_object", SpawnObject)(
            object_id="water_bottle", name="bottle", x=0.0, y=0.10, yaw=0.0)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        gt = self.truth(names=["bottle"])
        bottom = pose_to_matrix(gt.object_poses[0])[:3, 3]
        centre = bottom + [0.0, 0.0, OBJECTS["water_bottle"].height / 2]
        choice = PregraspSelector(rospy.get_param("robot_description"),
                                  CameraIntrinsics()).select(centre, half_depth=0.03)
        self.assertTrue(choice.success, choice.message)
        # as the grasp pipeline does: the localizer chooses the object with the arm at rest
        # (the head sweep), then the arm stands at the pregrasp beside it
        self.head_pub.publish(Float64(choice.head_pan))
        rospy.sleep(2.0)                                   # head turned
        self.class_pub.publish(String("bottle"))
        self.assertIsNotNone(self.wait_for_frame("target_object", rospy.Time.now(), 20.0),
                             "tf target_object never appeared with the arm at rest")
        reply = reset(arm_pose="", arm_positions=choice.q_pregrasp.tolist(), remove_objects=False)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        rospy.sleep(2.0)                                   # arm still at the pregrasp
        settled = rospy.Time.now()

        target = self.wait_for_frame("target_object", settled, 20.0)
        hand = self.wait_for_frame("hand_visual", settled, 20.0)
        self.assertIsNotNone(target, "tf target_object not published with the hand beside it")
        self.assertIsNotNone(hand, "tf hand_visual never appeared")

        gt = self.truth(names=["bottle"])
        cam_T_base = np.linalg.inv(pose_to_matrix(gt.camera_pose))
        ref, _ = ds.reference_point_from_pose("water_bottle",
                                              cam_T_base @ pose_to_matrix(gt.object_poses[0]),
                                              CameraIntrinsics())
        true_hand = (cam_T_base @ pose_to_matrix(gt.hand_tool_pose))[:3, 3]
        object_error = float(np.linalg.norm(target - ref))
        hand_error = float(np.linalg.norm(hand - true_hand))
        rospy.loginfo("rt_perception: target_object %.4f m, hand_visual %.4f m from ground truth",
                      object_error, hand_error)
        self.assertLess(object_error, OBJECT_TOLERANCE)
        self.assertLess(hand_error, HAND_TOLERANCE)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "perception", TestPerception)
