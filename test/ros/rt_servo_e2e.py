#!/usr/bin/env python3
"""rostest node for test/ros/servo_e2e.test: pregrasp -> visual servo -> ground-truth check.

The stack's side uses only what the real pipeline has: robot_description (possibly with the
arm mount error), the pregrasp selector on that model, the marker tracker's hand pose. The test
plays the object localizer with a perfect target point in the camera frame, and reads ground
truth (sim/get_ground_truth) only to score.
"""
import unittest

import numpy as np
import rospy
import rostest
import actionlib
from geometry_msgs.msg import PointStamped, PoseStamped
from std_msgs.msg import Float64

from vs_grasping.msg import ServoStatus, VisualServoAction, VisualServoGoal
from vs_grasping.nodes.ros_io import pose_to_matrix
from vs_grasping.planning.pregrasp import PregraspSelector
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.srv import GetGroundTruth, ResetSim

CAMERA_FRAME = "camera_rgb_optical_frame"
STOPPING_DISTANCE = 0.01   # m
# The target: a point above the middle of the benchmark grid, bottle-centre height (base_link, m).
TARGET_BASE = np.array([0.60, -0.10, 0.74 + 0.08])


class TestServoEndToEnd(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_servo_e2e")
        rospy.wait_for_service("sim/get_ground_truth", timeout=300)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.head = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        cls.target_pub = rospy.Publisher("target_point", PointStamped, queue_size=1)
        cls.client = actionlib.SimpleActionClient("visual_servo", VisualServoAction)
        assert cls.client.wait_for_server(rospy.Duration(60)), "visual_servo not available"
        cls.hand_seen = []
        rospy.Subscriber("marker_tracker/hand_pose", PoseStamped,
                         lambda m: cls.hand_seen.append(m.header.stamp.to_sec()), queue_size=10)
        cls.mount_error = rospy.get_param("~arm_mount_error", "0 0 0 0 0 0")
        cls.believed_urdf = rospy.get_param("robot_description")
        cls.target_camera = None
        rospy.Timer(rospy.Duration(1.0 / 15.0), cls._publish_target)

    @classmethod
    def _publish_target(cls, _event):
        if cls.target_camera is None:
            return
        msg = PointStamped()
        msg.header.stamp, msg.header.frame_id = rospy.Time.now(), CAMERA_FRAME
        msg.point.x, msg.point.y, msg.point.z = cls.target_camera.tolist()
        cls.target_pub.publish(msg)

    def test_servo_reaches_the_target_by_ground_truth(self):
        selector = PregraspSelector(self.believed_urdf, CameraIntrinsics())
        choice = selector.select(TARGET_BASE, half_depth=0.0)
        self.assertTrue(choice.success, choice.message)
        target = choice.grasp_pose[:3, 3]                      # 8 cm beyond the pregrasp
        reply = self.reset(arm_pose="", arm_positions=choice.q_pregrasp.tolist(), remove_objects=True)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        self.head.publish(Float64(choice.head_pan))
        rospy.sleep(2.0)                                       # head turned, arm settled
        gt = self.truth(names=[])
        T_base_cam = pose_to_matrix(gt.camera_pose)            # the camera chain carries no error
        T_cam_base = np.linalg.inv(T_base_cam)
        type(self).target_camera = T_cam_base[:3, :3] @ target + T_cam_base[:3, 3]
        start_error = np.linalg.norm(pose_to_matrix(gt.hand_tool_pose)[:3, 3] - target)
        t0 = rospy.get_time()
        while rospy.get_time() - t0 < 3.0 and not [t for t in self.hand_seen if t > t0]:
            rospy.sleep(0.05)
        self.assertTrue([t for t in self.hand_seen if t > t0], "marker tracker never saw the wrist")

        self.client.send_goal(VisualServoGoal(stopping_distance=STOPPING_DISTANCE, timeout=30.0))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(60.0)))
        result = self.client.get_result()
        rospy.sleep(0.3)                                       # the arm has stopped
        gt = self.truth(names=[])
        final_error = np.linalg.norm(pose_to_matrix(gt.hand_tool_pose)[:3, 3] - target)
        rospy.loginfo("servo e2e (arm_mount_error '%s'): start %.4f m, result %d '%s', measured "
                      "%.4f m, true final error %.4f m", self.mount_error, start_error,
                      result.code, result.message, result.final_error, final_error)
        self.assertEqual(result.code, ServoStatus.SUCCESS, result.message)
        self.assertGreater(start_error, 0.05)                  # it had to move
        self.assertLess(final_error, STOPPING_DISTANCE)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "servo_e2e", TestServoEndToEnd)
