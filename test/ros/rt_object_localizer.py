#!/usr/bin/env python3
"""rostest node for test/ros/object_localizer.test: the object_localizer as the grasp manager uses it.

Spawns a water bottle and an orange through sim/spawn_object, turns the head toward them,
requests each class on object_localizer/target_class, and checks that tf `target_object`
(parent: the camera optical frame) appears and agrees with the ground-truth reference point
(vs_grasping.training.dataset.reference_point_from_pose: the visible surface point on the ray
through the centre of the object's silhouette box, from sim/get_ground_truth poses) within 3 cm
each and 1.5 cm on average; the detection message and target_point carry the same point.
"""
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64, String

from vs_grasping.msg import ObjectDetection
from vs_grasping.nodes.ros_io import pose_to_matrix
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.srv import GetGroundTruth, ResetSim, SpawnObject
from vs_grasping.training import dataset as ds

OPTICAL = "camera_rgb_optical_frame"
GRID_ORIGIN = (0.50, -0.10)          # m, base_link xy of the grid origin (SimConfig.grid_origin)
OBJECTS = (("bottle", "water_bottle", -0.06, 0.10), ("orange", "orange", 0.07, 0.05))


def tf_matrix(t):
    from geometry_msgs.msg import Point, Pose, Quaternion
    tr, q = t.transform.translation, t.transform.rotation
    return pose_to_matrix(Pose(Point(tr.x, tr.y, tr.z), Quaternion(q.x, q.y, q.z, q.w)))


class TestObjectLocalizer(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_object_localizer")
        for srv in ("sim/reset", "sim/spawn_object", "sim/get_ground_truth"):
            rospy.wait_for_service(srv, timeout=300)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        cls.listener = tf2_ros.TransformListener(cls.tf)
        cls.class_pub = rospy.Publisher("object_localizer/target_class", String, queue_size=1,
                                        latch=True)
        cls.head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        cls.detections, cls.points = [], []
        rospy.Subscriber("object_localizer/detection", ObjectDetection, cls.detections.append)
        rospy.Subscriber("object_localizer/target_point", PointStamped, cls.points.append)
        rospy.ServiceProxy("sim/reset", ResetSim)(arm_pose="resting", remove_objects=True)
        spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        for _, object_id, x, y in OBJECTS:
            reply = spawn(object_id=object_id, name=object_id, x=x, y=y, yaw=0.3)
            assert reply.status.code == 0, reply.status.message
        # head toward the pair, as turn_head_to_object would
        base_T_head = tf_matrix(cls.tf.lookup_transform("base_link", "head_pan_link", rospy.Time(0),
                                                        rospy.Duration(30.0)))
        base_T_cam = tf_matrix(cls.tf.lookup_transform("base_link", OPTICAL, rospy.Time(0),
                                                       rospy.Duration(30.0)))
        mx = np.mean([o[2] for o in OBJECTS])
        my = np.mean([o[3] for o in OBJECTS])
        cls.pan = ds.pan_toward_point(base_T_head, base_T_cam, GRID_ORIGIN[0] + my,
                                      GRID_ORIGIN[1] + mx)
        cls.head_pub.publish(Float64(cls.pan))
        deadline = rospy.Time.now() + rospy.Duration(10.0)
        while rospy.Time.now() < deadline:
            js = rospy.wait_for_message("/joint_states", JointState, timeout=10.0)
            if abs(js.position[js.name.index("head_pan_joint")] - cls.pan) < 0.005:
                break
        rospy.sleep(0.5)
        cls.settled = rospy.Time.now()

    def wait_detection(self, class_name, timeout=30.0):
        """First detection of `class_name` with a point, from an image after the head settled."""
        deadline = rospy.get_rostime() + rospy.Duration(timeout)
        while rospy.get_rostime() < deadline and not rospy.is_shutdown():
            for d in list(self.detections):
                if (d.class_name == class_name and d.header.stamp > self.settled
                        and d.status == ObjectDetection.DETECTED):
                    return d
            rospy.sleep(0.1)
        last = self.detections[-1] if self.detections else None
        self.fail("no DETECTED '%s' within %.0f s; last: %s" % (
            class_name, timeout, None if last is None else (last.status, last.message)))

    def reference(self, object_id):
        gt = self.truth(names=[object_id])
        self.assertEqual(gt.status.code, 0, gt.status.message)
        cam_T_obj = np.linalg.inv(pose_to_matrix(gt.camera_pose)) @ pose_to_matrix(gt.object_poses[0])
        ref, _ = ds.reference_point_from_pose(object_id, cam_T_obj, CameraIntrinsics())
        self.assertIsNotNone(ref)
        return ref

    def test_target_object_on_tf_agrees_with_ground_truth(self):
        errors = []
        for class_name, object_id, _, _ in OBJECTS:
            self.class_pub.publish(String(class_name))
            d = self.wait_detection(class_name)
            self.assertEqual(d.header.frame_id, OPTICAL)
            self.assertTrue(d.has_point and not d.held)
            self.assertGreater(d.score, 0.25)
            t = self.tf.lookup_transform(OPTICAL, "target_object", d.header.stamp,
                                         rospy.Duration(5.0))
            p_tf = np.array([t.transform.translation.x, t.transform.translation.y,
                             t.transform.translation.z])
            np.testing.assert_allclose(p_tf, [d.point.x, d.point.y, d.point.z], atol=1e-9)
            stamped = [p for p in self.points if p.header.stamp == d.header.stamp]
            self.assertTrue(stamped, "no target_point with the detection's stamp")
            self.assertEqual(stamped[0].header.frame_id, OPTICAL)
            err = float(np.linalg.norm(p_tf - self.reference(object_id)))
            rospy.loginfo("rt_object_localizer: %s error %.4f m", class_name, err)
            self.assertLess(err, 0.03, "%s: %.4f m from ground truth" % (class_name, err))
            errors.append(err)
        self.assertLess(float(np.mean(errors)), 0.015, errors)

    def test_unknown_class_is_reported(self):
        self.class_pub.publish(String("banana"))
        deadline = rospy.get_rostime() + rospy.Duration(20.0)
        while rospy.get_rostime() < deadline:
            if any(d.class_name == "banana" and d.status == ObjectDetection.UNKNOWN_CLASS
                   for d in list(self.detections)):
                break
            rospy.sleep(0.1)
        else:
            self.fail("no UNKNOWN_CLASS status for 'banana'")
        self.class_pub.publish(String(""))

    def test_debug_image_is_published(self):
        msg = rospy.wait_for_message("object_localizer/debug_image", Image, timeout=30.0)
        self.assertEqual((msg.encoding, msg.width, msg.height), ("rgb8", 640, 480))


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "object_localizer_wiring", TestObjectLocalizer)
