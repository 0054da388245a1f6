#!/usr/bin/env python3
"""rostest node for test/ros/sim_bridge.test: the bridge as a ROS user drives it."""
import unittest

import numpy as np
import rospy
import rostest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

import actionlib
from vs_grasping.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal, SimStatus
from vs_grasping.nodes.manipulation import KinovaManipulation
from vs_grasping.robot.names import ARM_JOINTS
from vs_grasping.srv import GetGroundTruth, ResetSim, SpawnObject


class StampRecorder:
    """Records the sim-time stamps and sequence numbers of a topic's messages.

    The publisher numbers every message it sends (rospy's header.seq), so the rate it published
    is judged from (stamp, seq) pairs: a message this subscriber missed on a loaded machine
    leaves a gap in seq, not a slower rate.
    """

    def __init__(self, topic, msg_type):
        self.stamps, self.seqs = [], []
        self.last = None
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=None)

    def _cb(self, msg):
        self.last = msg
        if isinstance(msg, Clock):
            self.stamps.append(msg.clock.to_sec())
        else:
            self.stamps.append(msg.header.stamp.to_sec())
            self.seqs.append(msg.header.seq)

    def published_rate(self):
        """Messages published per second of sim time over the recording (first to last received)."""
        self.assert_ordered()
        return (self.seqs[-1] - self.seqs[0]) / (self.stamps[-1] - self.stamps[0])

    def published_periods(self):
        """Sim-time intervals between messages published one after the other (s)."""
        self.assert_ordered()
        consecutive = np.diff(self.seqs) == 1
        return np.diff(self.stamps)[consecutive]

    def assert_ordered(self):
        if len(self.seqs) < 2 or np.any(np.diff(self.seqs) <= 0) or np.any(np.diff(self.stamps) <= 0):
            raise AssertionError("need >= 2 messages with increasing seq and stamps, got %d" % len(self.seqs))

    def stop(self):
        self.sub.unregister()


class TestSimBridge(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_sim_bridge")
        rospy.wait_for_service("sim/reset", timeout=300)
        cls.arm = KinovaManipulation(speed_fraction=1.0)

    def test_1_rates_in_sim_time(self):
        # Small messages first, alone: deserialising images in this process would make it drop some.
        rec = {name: StampRecorder(topic, t) for name, topic, t in (
            ("clock", "/clock", Clock), ("joints", "/joint_states", JointState))}
        rospy.sleep(2.0)   # sim time
        for r in rec.values():
            r.stop()
        # A clock message every physics step: every interval a whole number of 1/240 s steps
        # (longer ones are messages this subscriber missed), the shortest exactly one.
        steps = np.diff(rec["clock"].stamps) * 240.0
        self.assertTrue(np.all(np.abs(steps - np.round(steps)) < 1e-3) and steps.min() > 0.5, steps)
        self.assertAlmostEqual(steps.min(), 1.0, delta=1e-3)
        # 100 Hz as published (75 Hz or 50 Hz fail both checks), whatever this subscriber missed.
        self.assertAlmostEqual(rec["joints"].published_rate(), 100.0, delta=3.0)
        periods = rec["joints"].published_periods()
        self.assertGreater(len(periods), 10)
        self.assertAlmostEqual(float(np.mean(periods)), 0.01, delta=0.0015)   # 2 or 3 physics steps
        self.assertLess(periods.max(), 0.01 + 1.0 / 240.0 + 1e-6, "a published gap over one period")
        rec.update({name: StampRecorder(topic, t) for name, topic, t in (
            ("rgb", "camera/rgb/image_raw", Image), ("depth", "camera/depth_registered/image_raw", Image),
            ("info", "camera/rgb/camera_info", CameraInfo))})
        rospy.sleep(3.0)
        for name in ("rgb", "depth", "info"):
            self.assertAlmostEqual(rec[name].published_rate(), 15.0, delta=1.0, msg=name)
        rgb, depth = rec["rgb"].last, rec["depth"].last
        self.assertEqual((rgb.encoding, rgb.width, rgb.height), ("rgb8", 640, 480))
        self.assertEqual(depth.encoding, "32FC1")
        self.assertEqual(rgb.header.frame_id, "camera_rgb_optical_frame")
        d = np.frombuffer(depth.data, dtype=np.float32)
        valid = d[np.isfinite(d)]
        self.assertGreater(valid.size, 0.5 * d.size)
        self.assertTrue(0.35 <= valid.min() and valid.max() <= 4.5)   # metres, REP-118
        js = rec["joints"].last
        self.assertTrue(all(n in js.name for n in ARM_JOINTS + ("head_pan_joint",)))

    def test_2_named_poses_reached_within_1_deg(self):
        for name in ("ready", "resting"):
            outcome = self.arm.go_to_pose(name)
            self.assertTrue(outcome.success, outcome.message)
            rospy.sleep(0.2)
            q = self.arm.joint_positions()
            goal = np.array(self.arm.poses[name])
            err = np.abs((q - goal + np.pi) % (2 * np.pi) - np.pi)
            self.assertLess(np.degrees(err.max()), 1.0, "%s: %s" % (name, np.degrees(err)))

    def test_3_finger_goal_completes(self):
        outcome = self.arm.close_gripper()
        self.assertEqual(outcome.code, SimStatus.SUCCESS, outcome.message)
        outcome = self.arm.open_gripper()
        self.assertEqual(outcome.code, SimStatus.SUCCESS, outcome.message)
        bad = self.arm.set_fingers(0, 120, 0)
        self.assertEqual(bad.code, SimStatus.INVALID_REQUEST, bad.message)

    def test_4_bad_trajectory_refused_and_arm_still(self):
        client = actionlib.SimpleActionClient("arm/follow_joint_trajectory", FollowJointTrajectoryAction)
        client.wait_for_server(rospy.Duration(10))
        q0 = self.arm.joint_positions()
        for names, point in (
                (list(ARM_JOINTS[:5]), q0[:5].tolist()),                       # 5 joints
                (list(ARM_JOINTS), [float("nan")] + q0[1:].tolist()),           # NaN
                (list(ARM_JOINTS), [q0[0], 0.1] + q0[2:].tolist())):            # j2 below 47 deg
            traj = JointTrajectory(joint_names=names, points=[
                JointTrajectoryPoint(positions=point, time_from_start=rospy.Duration(2.0))])
            client.send_goal(FollowJointTrajectoryGoal(trajectory=traj))
            self.assertTrue(client.wait_for_result(rospy.Duration(10)))
            self.assertEqual(client.get_result().status.code, SimStatus.INVALID_REQUEST)
        rospy.sleep(0.5)
        self.assertLess(np.abs(self.arm.joint_positions() - q0).max(), np.radians(0.5))

    def test_5_sim_services(self):
        reset = rospy.ServiceProxy("sim/reset", ResetSim)
        spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        self.assertEqual(reset(arm_pose="", remove_objects=True).status.code, SimStatus.SUCCESS)
        ok = spawn(object_id="orange", name="", x=0.125, y=0.1, yaw=0.0)
        self.assertEqual(ok.status.code, SimStatus.SUCCESS, ok.status.message)
        self.assertEqual(spawn(object_id="teapot", name="", x=0, y=0, yaw=0).status.code,
                         SimStatus.UNKNOWN_OBJECT)
        self.assertEqual(spawn(object_id="orange", name="o2", x=3.0, y=0, yaw=0).status.code,
                         SimStatus.INVALID_REQUEST)
        gt = truth(names=["orange"])
        self.assertEqual(gt.status.code, SimStatus.SUCCESS)
        self.assertAlmostEqual(gt.object_poses[0].position.z, 0.74, delta=0.005)
        # the table rebuilt by sim/reset: an object stands on the new top; a bad height refused
        bad = reset(arm_pose="", remove_objects=True, table_height=0.54)
        self.assertEqual(bad.status.code, SimStatus.INVALID_REQUEST)
        self.assertIn("0.54", bad.status.message)
        try:
            r = reset(arm_pose="", remove_objects=True, table_height=0.6, table_width=0.9,
                      table_depth=0.7)
            self.assertEqual(r.status.code, SimStatus.SUCCESS, r.status.message)
            ok = spawn(object_id="small_bottle", name="", x=0.0, y=0.1, yaw=0.5)
            self.assertEqual(ok.status.code, SimStatus.SUCCESS, ok.status.message)
            rospy.sleep(0.5)
            gt = truth(names=["small_bottle"])
            self.assertAlmostEqual(gt.object_poses[0].position.z, 0.6, delta=0.005)
        finally:
            reset(arm_pose="", remove_objects=True, table_height=0.74, table_width=1.2,
                  table_depth=0.8)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "sim_bridge", TestSimBridge)
