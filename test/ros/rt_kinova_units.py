#!/usr/bin/env python3
"""rostest node for the kinova-ros interface's units and behaviour (test/ros/kinova_units.test):
fake_kinova_driver on the simulator, kinova_adapter on top of it. Every motion is measured on the
simulator's own joint states (/sim/joint_states, the truth behind both) and on what the driver
and the adapter report (out/joint_angles deg, /joint_states rad).

Tolerance of the "10 deg/s for 1 s moves 10 deg" checks: TRAVEL_TOL = 0.5 deg (5 %). The fake
driver's DSP model makes the travel exactly commands x 10 ms x 10 deg/s whatever its loop's jitter
(robot.kinova.DspCommandBuffer, unit-tested to 1e-3 deg) as long as the simulator applies each
velocity when it is sent; what remains is that it applies each change up to a physics step (4.2
ms) late: 0.04 deg at the start and at the stop, and after each late wake of the fake driver's
loop (its catch-up changes the velocity by up to ~7 deg/s) about 0.03 deg more, at random signs
(on a loaded machine: 10-20 late wakes per second); the bridge zeroing a velocity held past its
0.1 s watchdog when the fake driver is starved that long; float32 messages (1e-5 deg). Measured
here at load 15: -0.13 .. +0.33 deg. On the stack side the adapter must also keep its 100 Hz: each cycle it misses is
0.1 deg less. Confusing deg with rad (x 57), streaming at half the rate (5 deg) or one command
too many per cycle (20 deg) all fail it by far.
"""
import math
import threading
import unittest

import numpy as np
import rospy
import rostest
import actionlib
from actionlib_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState

from kinova_msgs.msg import (ArmJointAnglesAction, ArmJointAnglesGoal, FingerPosition,
                             JointAngles, JointVelocity, SetFingersPositionAction,
                             SetFingersPositionGoal)
from vs_grasping.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryGoal,
                             SetFingerPositionsAction, SetFingerPositionsGoal, SimStatus)
from vs_grasping.srv import GetGroundTruth, ResetSim, SpawnBox
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ARM = ["j2s6s300_joint_%d" % i for i in range(1, 7)]
DRIVER = "/j2s6s300_driver"
TRAVEL_TOL = 0.5         # deg, see the module docstring
JOINT = 5                # joint 6 (the wrist roll: no gravity load, continuous)


class KinovaUnits(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_kinova_units")
        cls.lock = threading.Lock()
        cls.truth_q = cls.stack_q = cls.driver_deg = cls.counts = None
        cls.stack_fingers = None
        rospy.Subscriber("/sim/joint_states", JointState, cls._on_truth, queue_size=10)
        rospy.Subscriber("/joint_states", JointState, cls._on_stack, queue_size=10)
        rospy.Subscriber(DRIVER + "/out/joint_angles", JointAngles, cls._on_angles, queue_size=10)
        rospy.Subscriber(DRIVER + "/out/finger_position", FingerPosition, cls._on_counts,
                         queue_size=10)
        cls.driver_vel = rospy.Publisher(DRIVER + "/in/joint_velocity", JointVelocity,
                                         queue_size=200)
        cls.stack_vel = rospy.Publisher("arm/joint_velocity_command", JointState, queue_size=200)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.spawn_box = rospy.ServiceProxy("sim/spawn_box", SpawnBox)
        cls.driver_fingers = actionlib.SimpleActionClient(
            DRIVER + "/fingers_action/finger_positions", SetFingersPositionAction)
        cls.driver_angles = actionlib.SimpleActionClient(DRIVER + "/joints_action/joint_angles",
                                                         ArmJointAnglesAction)
        cls.stack_fingers_client = actionlib.SimpleActionClient("arm/finger_positions",
                                                                SetFingerPositionsAction)
        cls.stack_traj = actionlib.SimpleActionClient("arm/follow_joint_trajectory",
                                                      FollowJointTrajectoryAction)
        for c in (cls.driver_fingers, cls.driver_angles, cls.stack_fingers_client, cls.stack_traj):
            assert c.wait_for_server(rospy.Duration(240)), c.action_client.ns
        rospy.wait_for_service("sim/reset", timeout=240)
        deadline = rospy.get_time() + 60
        while any(x is None for x in (cls.truth_q, cls.stack_q, cls.driver_deg)) \
                and rospy.get_time() < deadline:
            rospy.sleep(0.1)

    @classmethod
    def _on_truth(cls, msg):
        with cls.lock:
            cls.truth_q = np.array([msg.position[msg.name.index(n)] for n in ARM])

    @classmethod
    def _on_stack(cls, msg):
        if all(n in msg.name for n in ARM):
            with cls.lock:
                cls.stack_q = np.array([msg.position[msg.name.index(n)] for n in ARM])
                cls.stack_has_head = "head_pan_joint" in msg.name

    @classmethod
    def _on_angles(cls, msg):
        with cls.lock:
            cls.driver_deg = np.array([getattr(msg, "joint%d" % i) for i in range(1, 7)])

    @classmethod
    def _on_counts(cls, msg):
        with cls.lock:
            cls.counts = np.array([msg.finger1, msg.finger2, msg.finger3])

    def setUp(self):
        reply = self.reset(arm_pose="", arm_positions=[], remove_objects=True)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        rospy.sleep(0.5)

    def snapshot(self):
        with self.lock:
            return self.truth_q.copy(), self.stack_q.copy(), self.driver_deg.copy()

    def settle(self):
        rospy.sleep(0.5)          # sim time: the arm stops one 10 ms cycle after the commands
        return self.snapshot()

    def stream_driver(self, deg_s, rate, seconds):
        """kinova_msgs/JointVelocity on joint 6 at `rate` Hz of sim time for `seconds`."""
        r = rospy.Rate(rate)
        for _ in range(int(round(rate * seconds))):
            fields = {"joint%d" % i: 0.0 for i in range(1, 8)}
            fields["joint%d" % (JOINT + 1)] = deg_s
            self.driver_vel.publish(JointVelocity(**fields))
            r.sleep()

    def travel(self, before, after):
        """(truth, stack, driver) travel of joint 6 in deg."""
        return (math.degrees(after[0][JOINT] - before[0][JOINT]),
                math.degrees(after[1][JOINT] - before[1][JOINT]),
                after[2][JOINT] - before[2][JOINT])

    # ------------------------------------------------------------------ driver side
    def test_driver_10_deg_s_at_100_hz_for_1_s_moves_the_joint_10_deg(self):
        before = self.snapshot()
        self.stream_driver(10.0, 100.0, 1.0)
        truth, stack, driver = self.travel(before, self.settle())
        rospy.loginfo("10 deg/s at 100 Hz for 1 s: truth %.3f deg, adapter %.3f, driver %.3f",
                      truth, stack, driver)
        for name, value in (("truth", truth), ("/joint_states", stack), ("out/joint_angles", driver)):
            self.assertAlmostEqual(value, 10.0, delta=TRAVEL_TOL, msg="%s: %.3f deg" % (name, value))

    def test_driver_commands_at_50_hz_reach_only_half_the_speed(self):
        before = self.snapshot()
        self.stream_driver(10.0, 50.0, 1.0)
        truth, _, _ = self.travel(before, self.settle())
        rospy.loginfo("10 deg/s at 50 Hz for 1 s: truth %.3f deg", truth)
        self.assertAlmostEqual(truth, 5.0, delta=TRAVEL_TOL)

    def test_driver_stops_the_arm_when_commands_stop(self):
        self.stream_driver(20.0, 100.0, 0.5)
        rospy.sleep(0.1)
        a = self.snapshot()[0]
        rospy.sleep(0.5)
        b = self.snapshot()[0]
        moved = math.degrees(abs(b[JOINT] - a[JOINT]))
        rospy.loginfo("after the commands stopped: %.3f deg in 0.5 s", moved)
        self.assertLess(moved, 0.1)

    def test_driver_fingers_in_counts_and_a_stall_ends_the_goal_aborted(self):
        self.driver_fingers.send_goal(SetFingersPositionGoal(
            fingers=FingerPosition(finger1=3400.0, finger2=3400.0, finger3=3400.0)))
        self.assertTrue(self.driver_fingers.wait_for_result(rospy.Duration(20)))
        self.assertEqual(self.driver_fingers.get_state(), GoalStatus.SUCCEEDED)
        result = self.driver_fingers.get_result().fingers
        rospy.sleep(0.2)
        rospy.loginfo("fingers to 3400 counts: result %.0f %.0f %.0f, out/finger_position %s",
                      result.finger1, result.finger2, result.finger3, self.counts)
        # the simulator's finger tolerance is 2 of 0..100 = 136 counts
        np.testing.assert_allclose([result.finger1, result.finger2, result.finger3], 3400, atol=140)
        np.testing.assert_allclose(self.counts, 3400, atol=140)
        # a box between the fingers: they stop on it, the driver aborts the goal (kinova-ros)
        hand = self.truth(names=[]).hand_tool_pose
        reply = self.spawn_box(name="finger_block", size=[0.05, 0.05, 0.05], pose=hand)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        self.driver_fingers.send_goal(SetFingersPositionGoal(
            fingers=FingerPosition(finger1=6800.0, finger2=6800.0, finger3=6800.0)))
        self.assertTrue(self.driver_fingers.wait_for_result(rospy.Duration(20)))
        self.assertEqual(self.driver_fingers.get_state(), GoalStatus.ABORTED)
        stalled = self.driver_fingers.get_result().fingers
        self.assertLess(max(stalled.finger1, stalled.finger2, stalled.finger3), 6800 - 140)
        # the stack side: the same stall is STALLED, a success
        self.stack_fingers_client.send_goal(SetFingerPositionsGoal(positions=[0.0, 0.0, 0.0]))
        self.assertTrue(self.stack_fingers_client.wait_for_result(rospy.Duration(20)))
        self.stack_fingers_client.send_goal(SetFingerPositionsGoal(positions=[100.0, 100.0, 100.0]))
        self.assertTrue(self.stack_fingers_client.wait_for_result(rospy.Duration(20)))
        r = self.stack_fingers_client.get_result()
        rospy.loginfo("stack fingers to 100 on the box: %s '%s' %s", r.status.code,
                      r.status.message, list(r.positions))
        self.assertEqual(self.stack_fingers_client.get_state(), GoalStatus.SUCCEEDED)
        self.assertEqual(r.status.code, SimStatus.STALLED, r.status.message)
        self.assertLess(max(r.positions), 98.0)

    def test_driver_joint_angles_action_in_degrees(self):
        start = self.snapshot()[2]
        goal = start.copy()
        goal[JOINT] += 10.0
        fields = {"joint%d" % (i + 1): float(goal[i]) for i in range(6)}
        self.driver_angles.send_goal(ArmJointAnglesGoal(angles=JointAngles(joint7=0.0, **fields)))
        self.assertTrue(self.driver_angles.wait_for_result(rospy.Duration(30)))
        self.assertEqual(self.driver_angles.get_state(), GoalStatus.SUCCEEDED)
        reached = self.driver_angles.get_result().angles
        self.assertAlmostEqual(reached.joint6 - start[JOINT], 10.0, delta=2.0)   # its tolerance

    # ------------------------------------------------------------------ stack side (adapter)
    def test_stack_0_1745_rad_s_for_1_s_moves_the_joint_10_deg(self):
        """The stack's command holds until the next one (as the bridge's does): commanded for 1 s
        of sim time, then zero; the travel is 10 deg/s x the sim time between the first command
        and the zero (1 s plus however late this process sent the zero)."""
        before = self.snapshot()
        v = [0.0] * 6
        v[JOINT] = math.radians(10.0)
        received = []
        sub = rospy.Subscriber(DRIVER + "/in/joint_velocity", JointVelocity,
                               lambda m: received.append(m.joint6), queue_size=500)
        rospy.sleep(0.5)
        t0 = rospy.get_time()
        while rospy.get_time() < t0 + 1.0:
            self.stack_vel.publish(JointState(name=ARM, velocity=v))
            rospy.sleep(0.01)
        self.stack_vel.publish(JointState(name=ARM, velocity=[0.0] * 6))
        span = rospy.get_time() - t0
        truth, stack, driver = self.travel(before, self.settle())
        sub.unregister()
        moving = [w for w in received if w != 0.0]
        rospy.loginfo("stack 10 deg/s (rad/s) for %.3f s: truth %.3f deg, adapter %.3f, driver "
                      "%.3f; the adapter streamed %d commands of %s deg/s", span, truth, stack,
                      driver, len(moving), sorted(set(round(w, 4) for w in moving)))
        self.assertEqual(sorted(set(round(w, 4) for w in moving)), [10.0])    # rad/s -> deg/s
        # the arm moved what the adapter streamed (10 ms each), seen the same on /joint_states
        self.assertAlmostEqual(truth, 0.01 * sum(moving), delta=TRAVEL_TOL)
        self.assertAlmostEqual(stack, 0.01 * sum(moving), delta=TRAVEL_TOL)
        # and it streamed at 100 Hz: one command per 10 ms of the command's span, less the
        # cycles a starved adapter wakes too late for (it logs them; 0-5 of 100 measured here)
        self.assertLess(span, 1.1, "this process sent the zero %.3f s late: inconclusive" % (span - 1))
        self.assertGreaterEqual(len(moving), int(90 * span))
        self.assertLessEqual(len(moving), int(round(100 * span)) + 2)
        self.assertTrue(self.stack_has_head, "/joint_states lacks the head (merged from "
                        "head/joint_states)")

    def test_stack_trajectory_through_the_adapter(self):
        q0 = self.snapshot()[1]
        q1 = q0.copy()
        q1[JOINT] += 0.3
        q1[3] -= 0.2
        msg = JointTrajectory(joint_names=ARM)
        for t, q in ((0.0, q0), (2.0, q1)):
            msg.points.append(JointTrajectoryPoint(positions=q.tolist(), velocities=[0.0] * 6,
                                                   time_from_start=rospy.Duration(t)))
        self.stack_traj.send_goal(FollowJointTrajectoryGoal(trajectory=msg))
        self.assertTrue(self.stack_traj.wait_for_result(rospy.Duration(30)))
        result = self.stack_traj.get_result()
        self.assertEqual(self.stack_traj.get_state(), GoalStatus.SUCCEEDED, result.status.message)
        self.assertEqual(result.status.code, SimStatus.SUCCESS)
        truth = self.settle()[0]
        rospy.loginfo("trajectory: final error %.4f rad (truth %.4f)", result.final_error,
                      np.max(np.abs(truth - q1)))
        self.assertLess(np.max(np.abs(truth - q1)), 0.0175 + 0.005)
        # a trajectory that starts away from the arm is refused with the reason
        bad = JointTrajectory(joint_names=ARM, points=[JointTrajectoryPoint(
            positions=(q1 + 0.3).tolist(), time_from_start=rospy.Duration(0.0)),
            JointTrajectoryPoint(positions=(q1 + 0.3).tolist(), time_from_start=rospy.Duration(3.0))])
        self.stack_traj.send_goal(FollowJointTrajectoryGoal(trajectory=bad))
        self.assertTrue(self.stack_traj.wait_for_result(rospy.Duration(10)))
        self.assertEqual(self.stack_traj.get_state(), GoalStatus.ABORTED)
        self.assertEqual(self.stack_traj.get_result().status.code, SimStatus.INVALID_REQUEST)
        self.assertIn("away from the current position", self.stack_traj.get_result().status.message)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "rt_kinova_units", KinovaUnits)
