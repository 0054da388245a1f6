#!/usr/bin/env python3
"""rostest node for test/ros/marker_tracker.test: the hand tracker on the running simulated robot.

Moves the arm to a pregrasp pose whose wrist roll turns a tag towards the camera, then checks
that marker_tracker/hand_pose arrives at about the camera rate, agrees with the simulator's
ground truth (sim/get_ground_truth, base_link poses converted to the camera frame) within 1 cm,
that tf hand_visual exists and matches, and that with the hand out of view the tracker says
NOT_SEEN and publishes no pose.
"""
import math
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import PoseStamped

from vs_grasping.msg import HandTracking
from vs_grasping.nodes.ros_io import pose_to_matrix, transform_to_matrix
from vs_grasping.nodes.manipulation import KinovaManipulation
from vs_grasping.perception.tag_bundle import TagBundle
from vs_grasping.srv import GetGroundTruth

CAMERA_FRAME = "camera_rgb_optical_frame"
CAMERA_RATE = 15.0          # Hz of sim time (pybullet_bridge's ~camera_rate default)
# Hand horizontal, approaching along +x of base_link, fingers closing along base y.
HORIZONTAL_GRASP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


class Recorder:
    def __init__(self, topic, msg_type):
        self.lock = threading.Lock()
        self.msgs, self.latency = [], []       # latency: arrival - image stamp, s (sim time)
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=50)

    def _cb(self, msg):
        with self.lock:
            self.msgs.append(msg)
            self.latency.append(rospy.get_time() - msg.header.stamp.to_sec())

    def take(self):
        with self.lock:
            out, self.msgs, self.latency = self.msgs, [], []
        return out


class TestMarkerTracker(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_marker_tracker")
        rospy.wait_for_service("sim/get_ground_truth", timeout=300)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.arm = KinovaManipulation(speed_fraction=1.0)
        cls.tf = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf)
        cls.poses = Recorder("marker_tracker/hand_pose", PoseStamped)
        cls.status = Recorder("marker_tracker/status", HandTracking)
        cls.bundle = TagBundle.from_urdf(rospy.get_param("robot_description"), 0.04)

    def ground_truth_tool_in_camera(self):
        gt = self.truth(names=[])
        return np.linalg.inv(pose_to_matrix(gt.camera_pose)) @ pose_to_matrix(gt.hand_tool_pose)

    def facing_pregrasp(self):
        """Joint goal for the pregrasp 8 cm behind grid (0, 0.1) whose wrist roll turns a tag
        most directly towards the (true) camera."""
        gt = self.truth(names=[])
        cam = pose_to_matrix(gt.camera_pose)[:3, 3]
        target = np.eye(4)
        target[:3, :3] = HORIZONTAL_GRASP
        target[:3, 3] = [0.60 - 0.08, -0.10, 0.74 + 0.07]
        ik = self.arm.kin.ik(target, seed=self.arm.poses["ready"], prefer="distance",
                             rng=np.random.default_rng(0))
        self.assertTrue(ik.success, ik.message)
        best = None
        for roll in np.radians(np.arange(-180, 180, 10)):
            q = ik.q.copy()
            q[5] += roll
            tool = self.arm.kin.fk(q)               # end effector = hand_tool (no offset)
            for i in self.bundle.ids:
                tag = tool @ np.linalg.inv(self.bundle.tool_pose) @ self.bundle.tag_pose(i)
                to_cam = (cam - tag[:3, 3]) / np.linalg.norm(cam - tag[:3, 3])
                if best is None or tag[:3, 2] @ to_cam > best[0]:
                    best = (tag[:3, 2] @ to_cam, q)
        self.assertGreater(best[0], math.cos(math.radians(50)))
        return best[1]

    def test_1_hand_pose_matches_ground_truth(self):
        for step in (lambda: self.arm.go_to_pose("ready"),       # resting -> ready is clear
                     lambda: self.arm.go_to_joints(self.facing_pregrasp())):
            outcome = step()
            self.assertTrue(outcome.success, outcome.message)
        rospy.sleep(1.0)
        self.poses.take()
        self.status.take()
        t0 = rospy.get_time()
        rospy.sleep(3.0)                                   # sim time
        t1 = rospy.get_time()
        truth = self.ground_truth_tool_in_camera()
        latency = np.array(self.poses.latency)
        poses, statuses = self.poses.take(), self.status.take()
        rate = len(poses) / (t1 - t0)
        codes = [s.code for s in statuses]
        self.assertGreater(len(poses), 5, "hand poses: %d, status codes %s, messages %s"
                           % (len(poses), codes, [s.message for s in statuses[-3:]]))
        rospy.loginfo("rt_marker_tracker: %.1f poses/s (sim time), %d status messages, image to "
                      "pose latency median %.1f ms, max %.1f ms (sim time)", rate, len(statuses),
                      np.median(latency) * 1000, latency.max() * 1000)
        # Fresh poses, no queue building up: a queue of images would put seconds between an
        # image and its pose; the tracker's own work is a few ms (sim time, which a loaded
        # machine slows together with the tracker).
        self.assertLess(np.median(latency), 0.25)
        # One pose per camera frame, by the image stamps each pose carries: consecutive frames
        # one camera period apart, never a frame twice. A frame the tracker skips while a
        # loaded machine starves it is a longer interval, not a failure.
        stamps = np.array([p.header.stamp.to_sec() for p in poses])
        intervals = np.diff(stamps)
        self.assertTrue(np.all(intervals > 0), "a frame's pose twice, or out of order")
        self.assertAlmostEqual(float(np.median(intervals)), 1.0 / CAMERA_RATE, delta=0.2 / CAMERA_RATE)
        self.assertLess(rate, 1.2 * CAMERA_RATE)
        self.assertGreaterEqual(codes.count(HandTracking.OK), 0.9 * len(statuses))
        errors = []
        for msg in poses:
            self.assertEqual(msg.header.frame_id, CAMERA_FRAME)
            m = pose_to_matrix(msg.pose)
            self.assertTrue(np.all(np.isfinite(m)))
            errors.append(np.linalg.norm(m[:3, 3] - truth[:3, 3]))
        rospy.loginfo("rt_marker_tracker: position error median %.2f mm, max %.2f mm",
                      np.median(errors) * 1000, max(errors) * 1000)
        self.assertLess(max(errors), 0.01)
        ok = [s for s in statuses if s.code == HandTracking.OK]
        self.assertTrue(all(s.tag_ids and s.n_corners >= 4 and s.reprojection_error < 1.5
                            for s in ok))
        # stamps are the images' (sim time, inside the recording window)
        stamps = [p.header.stamp.to_sec() for p in poses]
        self.assertTrue(t0 - 0.2 <= min(stamps) and max(stamps) <= t1 + 0.1)
        # tf hand_visual (parent: the camera optical frame) at the last pose's stamp
        t = self.tf.lookup_transform(CAMERA_FRAME, "hand_visual", poses[-1].header.stamp,
                                     rospy.Duration(2.0))
        np.testing.assert_allclose(transform_to_matrix(t.transform),
                                   pose_to_matrix(poses[-1].pose), atol=1e-6)
        # and through robot_state_publisher's tree it sits on the modelled hand_tool
        t = self.tf.lookup_transform("base_link", "hand_visual", rospy.Time(0),
                                     rospy.Duration(2.0))
        model = self.tf.lookup_transform("base_link", "hand_tool", rospy.Time(0),
                                         rospy.Duration(2.0))
        gap = np.linalg.norm(transform_to_matrix(t.transform)[:3, 3]
                             - transform_to_matrix(model.transform)[:3, 3])
        self.assertLess(gap, 0.01)

    def test_2_hand_out_of_view_is_not_seen(self):
        for name in ("ready", "resting"):
            outcome = self.arm.go_to_pose(name)
            self.assertTrue(outcome.success, outcome.message)
        rospy.sleep(1.0)
        self.poses.take()
        self.status.take()
        rospy.sleep(2.0)
        poses, statuses = self.poses.take(), self.status.take()
        self.assertGreater(len(statuses), 10)
        self.assertEqual(poses, [])                        # nothing stale, nothing made up
        self.assertTrue(all(s.code == HandTracking.NOT_SEEN for s in statuses),
                        [s.message for s in statuses[:3]])


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "marker_tracker_rt", TestMarkerTracker)
