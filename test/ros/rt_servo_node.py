#!/usr/bin/env python3
"""rostest node for test/ros/servo_node.test: servo_node's wiring and safety with FAKE measurements.

This node plays the marker tracker and the target source: at 15 Hz of sim time it publishes the
hand pose (the true hand_tool in the true camera optical frame, from sim/get_ground_truth, stamped
with the sim time it describes) and a target point fixed in the world 8 cm ahead of the starting
hand along its approach axis (hand_tool z). Only this test reads ground truth. It watches
arm/joint_velocity_command (what servo_node sends the arm), servo_status and the visual_servo
action, and checks: convergence to SUCCESS with the true hand within the stopping distance;
a zero command within one control period of the hand (then the target) measurement going stale,
MARKER_LOST / NO_TARGET while waiting, and the resumption; the abort after lost_abort_time;
cancel stopping the arm at once; goals with bad fields refused; a use_rotation goal turning the
hand to a desired orientation (given in the camera frame) as well.
"""
import threading
import unittest

import numpy as np
import rospy
import rostest
import actionlib
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import PointStamped, PoseStamped, Quaternion
from sensor_msgs.msg import JointState

from vs_grasping.msg import ServoStatus, VisualServoAction, VisualServoGoal
from vs_grasping.robot.geometry import matrix_to_position_quaternion
from vs_grasping.nodes.ros_io import matrix_to_pose, pose_to_matrix
from vs_grasping.srv import GetGroundTruth, ResetSim

CAMERA_FRAME = "camera_rgb_optical_frame"
APPROACH = 0.08          # m, target ahead of the starting hand
CAMERA_RATE = 15.0       # Hz of sim time, as the real camera
# From servo_node's parameters (config/servo.yaml, lost_abort_time overridden in servo_node.test).
TIMEOUT = 0.1            # s, measurement_timeout
PERIOD = 0.01            # s, 1 / control_rate
LOST_ABORT = 1.0         # s
CLOCK_STEP = 1.0 / 240   # s, the ROS clock moves in physics steps: a timer fires up to one step late
# Each process follows /clock on its own: under CPU load one may trail another by a few steps.
CLOCK_SKEW = 0.03
# A zero later than one control period is accepted only when servo_node sent nothing at all in
# between (it was not scheduled), and never later than this (s): a node that zeroed only on the
# next 15 Hz measurement would be up to 0.067 s late.
MAX_STARVATION = 0.05


class FakeCamera:
    """Publishes hand pose and target point at CAMERA_RATE from ground truth.

    A sampler thread keeps the latest ground truth (sim/get_ground_truth at ~50 Hz of sim time);
    the 15 Hz timer publishes the latest sample, stamped with the sim time it describes, so the
    frames go out on time however long a service call takes (a real camera is regular too)."""

    def __init__(self):
        self.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth, persistent=True)
        self.hand_pub = rospy.Publisher("marker_tracker/hand_pose", PoseStamped, queue_size=1, tcp_nodelay=True)
        self.target_pub = rospy.Publisher("target_point", PointStamped, queue_size=1, tcp_nodelay=True)
        self.lock = threading.Lock()
        self.publish_hand = False
        self.publish_target = False
        self.target_base = None      # 3-vector, m, true base_link
        self.sample = None           # (T_b_h, T_b_c, sim time s)
        self.hand_times = []         # sim times (s) the hand poses went out
        self.last_hand_time = None
        self.last_target_time = None
        self.sampler = threading.Thread(target=self._sample_loop, daemon=True)
        self.sampler.start()
        self.timer = rospy.Timer(rospy.Duration(1.0 / CAMERA_RATE), self._tick)

    def _call(self):
        with self.lock:
            gt = self.truth(names=[])
        return pose_to_matrix(gt.hand_tool_pose), pose_to_matrix(gt.camera_pose), gt.sim_time

    def _sample_loop(self):
        while not rospy.is_shutdown():
            try:
                self.sample = self._call()
            except (rospy.ServiceException, rospy.ROSInterruptException):
                pass
            try:
                rospy.sleep(0.02)
            except rospy.ROSInterruptException:
                return

    def ground_truth(self):
        """A fresh sample (blocking call)."""
        return self._call()

    def set_target_ahead(self, distance=APPROACH):
        T_b_h, _, _ = self.ground_truth()
        self.target_base = T_b_h[:3, 3] + distance * T_b_h[:3, 2]

    def true_error(self):
        T_b_h, _, _ = self.ground_truth()
        return float(np.linalg.norm(T_b_h[:3, 3] - self.target_base))

    def max_hand_gap(self, t0):
        """Largest interval (s) between hand poses sent after t0."""
        t = [x for x in self.hand_times if x > t0]
        return max(np.diff(t)) if len(t) > 1 else float("nan")

    def _tick(self, _event):
        sample = self.sample
        if not (self.publish_hand or self.publish_target) or self.target_base is None or sample is None:
            return
        T_b_h, T_b_c, t = sample
        stamp = rospy.Time.from_sec(t)
        T_c_b = np.linalg.inv(T_b_c)
        if self.publish_hand:
            msg = PoseStamped(pose=matrix_to_pose(T_c_b @ T_b_h))
            msg.header.stamp, msg.header.frame_id = stamp, CAMERA_FRAME
            self.hand_pub.publish(msg)
            self.last_hand_time = rospy.get_time()
            self.hand_times.append(self.last_hand_time)
        if self.publish_target:
            g = T_c_b[:3, :3] @ self.target_base + T_c_b[:3, 3]
            msg = PointStamped()
            msg.point.x, msg.point.y, msg.point.z = g.tolist()
            msg.header.stamp, msg.header.frame_id = stamp, CAMERA_FRAME
            self.target_pub.publish(msg)
            self.last_target_time = rospy.get_time()


class Recorder:
    """(stamp s, message) of every message on a topic."""

    def __init__(self, topic, msg_type):
        self.items = []
        self.lock = threading.Lock()
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=1000, tcp_nodelay=True)

    def _cb(self, msg):
        with self.lock:
            self.items.append((msg.header.stamp.to_sec(), msg))

    def between(self, t0, t1=float("inf")):
        with self.lock:
            return [(t, m) for t, m in self.items if t0 < t <= t1]


def moving(cmd):
    return any(abs(v) > 0.0 for v in cmd.velocity)


class TestServoNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_servo_node")
        rospy.wait_for_service("sim/get_ground_truth", timeout=300)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.camera = FakeCamera()
        cls.commands = Recorder("arm/joint_velocity_command", JointState)
        cls.status = Recorder("servo_status", ServoStatus)
        cls.client = actionlib.SimpleActionClient("visual_servo", VisualServoAction)
        if not cls.client.wait_for_server(rospy.Duration(60)):
            raise RuntimeError("visual_servo action server not available")
        # wait_for_server does not wait for the result topic's connection: a result sent at once
        # (a refused goal) could be lost. Let every connection form first.
        deadline = rospy.get_time() + 30
        while (cls.camera.hand_pub.get_num_connections() < 1 or cls.camera.target_pub.get_num_connections() < 1) \
                and rospy.get_time() < deadline:
            rospy.sleep(0.1)
        rospy.sleep(1.0)
        # servo_status flows once servo_node runs (it also waits for /clock).
        deadline = rospy.get_time() + 30
        while not cls.status.between(0) and rospy.get_time() < deadline:
            rospy.sleep(0.1)

    def setUp(self):
        self.assertEqual(self.reset(arm_pose="ready", remove_objects=True).status.code, 0)
        rospy.sleep(0.5)   # settle
        self.camera.publish_hand = self.camera.publish_target = False
        self.camera.set_target_ahead()
        self.camera.publish_hand = self.camera.publish_target = True
        rospy.sleep(0.3)   # a few frames before the goal

    def tearDown(self):
        self.client.cancel_all_goals()
        self.camera.publish_hand = self.camera.publish_target = False
        rospy.sleep(0.3)

    # -------------------------------------------------------------------- helpers
    def send(self, **fields):
        t = rospy.get_time()
        self.client.send_goal(VisualServoGoal(**fields))
        return t

    def wait_until(self, cond, timeout, what):
        deadline = rospy.get_time() + timeout
        while not cond():
            if rospy.get_time() > deadline:
                self.fail("timed out after %.1f s waiting for %s" % (timeout, what))
            rospy.sleep(0.005)

    def wait_moving(self, t0):
        self.wait_until(lambda: any(moving(m) for _, m in self.commands.between(t0)), 3.0,
                        "a non-zero joint velocity command")

    def check_stale_stops(self, t_last, code, what):
        """After the last `what` message went out at t_last (this node's clock): zero within one
        control period of it being stale, then only zeros while it stays away, status `code`,
        run still active. Staleness counts from the message's arrival at servo_node, which its
        servo_status reports (stamp - hand_age / target_age); that arrival is checked against
        t_last, so this test process's own send delays under CPU load do not blur the timing."""
        rospy.sleep(0.4)
        t_arr = self.last_arrival(t_last, what)
        after = self.commands.between(t_arr)
        deadline = t_arr + TIMEOUT   # stale from here on, by servo_node's own clock
        # 1. Never motion on stale input: every command stamped after the deadline is zero.
        late = ["%+.4f" % (t - t_arr) for t, m in after if t > deadline + 1e-5 and moving(m)]
        self.assertFalse(late, "non-zero commands after the %s went stale (%.3f s after its arrival), "
                               "at %s s" % (what, TIMEOUT, late[:5]))
        zeros = [t for t, m in after if not moving(m)]
        self.assertTrue(zeros, "no zero command after the %s stopped" % what)
        t_zero = zeros[0]
        # 2. The zero within one control period of the deadline, unless servo_node was not
        #    scheduled at all then (CPU starvation: no command of any kind in that interval).
        self.assert_prompt(t_zero, deadline, after, "%s stale" % what)
        rospy.loginfo("%s stale: first zero command %.4f s after the last message arrived (%.4f s after it was "
                      "sent)", what, t_zero - t_arr, t_zero - t_last)
        # The node keeps commanding zero at the control rate while it waits (> 60 Hz: clearly the
        # 100 Hz timer, not the 15 Hz measurements; under CPU load roscpp skips late ticks).
        self.assert_control_rate([t for t, _ in after if t >= t_zero], "while the %s is stale" % what)
        st = self.status.between(t_zero + 0.02)
        self.assertTrue(st)
        seen = sorted({(m.code_name, m.active, m.message) for _, m in st})
        self.assertTrue(all(m.active for _, m in st), "run not active while waiting: %s" % seen)
        self.assertEqual(st[-1][1].code, code, seen)
        self.assertIn(what, st[-1][1].message)   # "hand markers lost ..." / "target lost ..."
        # Only the expected code, except that a hand pose arriving more than TIMEOUT after the
        # previous one (jitter of this test process under CPU load) rightly shows MARKER_LOST,
        # which takes precedence: allowed only when that status itself says the hand is stale.
        others = [m for _, m in st if m.code != code]
        for m in others:
            self.assertEqual(m.code, ServoStatus.MARKER_LOST, seen)
            self.assertGreater(m.hand_age, TIMEOUT, "MARKER_LOST with a fresh hand: %s" % seen)
        self.assertLess(len(others), 0.5 * len(st), seen)
        if others:
            rospy.logwarn("%d of %d status messages MARKER_LOST during the %s dropout (hand poses late, "
                          "largest send gap %.3f s)", len(others), len(st), what,
                          self.camera.max_hand_gap(t_zero - 0.2))
        self.assertEqual(self.client.get_state(), GoalStatus.ACTIVE)
        return t_zero

    def last_arrival(self, t_last, what):
        """When servo_node received the last `what` message, by its servo_status (stamp - age),
        checked against t_last, when this node sent it."""
        age = "hand_age" if what == "hand" else "target_age"
        arrivals = [t - getattr(m, age) for t, m in self.status.between(t_last - CLOCK_SKEW)]
        self.assertTrue(arrivals)
        t_arr = max(arrivals)
        self.assertGreater(t_arr - t_last, -CLOCK_SKEW, "servo_node claims the %s arrived before it was sent" % what)
        self.assertLess(t_arr - t_last, 0.1, "the last %s took > 0.1 s to arrive" % what)
        return t_arr

    def assert_stopped_at(self, t_event, what):
        """servo_node ended the run at t_event (its clock, from servo_status): a zero command went
        out at that instant and nothing but zeros after it. Returns the zero's stamp."""
        # In publication order: a tick of the same instant may precede the final zero command.
        after = self.commands.between(t_event - 1e-6)
        first_zero = next((i for i, (_, m) in enumerate(after) if not moving(m)), None)
        self.assertIsNotNone(first_zero, "no zero command after the %s" % what)
        self.assertLessEqual(after[first_zero][0] - t_event, 1e-6,
                             "the zero command must go out as the %s is handled" % what)
        late = ["%+.4f" % (t - t_event) for t, m in after[first_zero:] if moving(m)]
        self.assertFalse(late, "non-zero commands after the %s, at %s s" % (what, late[:5]))
        return after[first_zero][0]

    def assert_control_rate(self, stamps, what):
        """Commands at the 100 Hz control rate, by their stamps (servo_node's clock): the median
        interval is one control period (a clearly slower timer, or one driven by the 15 Hz
        measurements, fails). Ticks roscpp skips while the node is starved on a loaded machine
        only make single intervals longer, so they are not counted against the node."""
        gaps = np.diff(np.sort(stamps))
        gaps = gaps[gaps > 1e-6]      # a measurement-driven command can share a tick's instant
        self.assertGreater(len(gaps), 10, "%s: only %d commands" % (what, len(stamps)))
        self.assertAlmostEqual(float(np.median(gaps)), PERIOD, delta=CLOCK_STEP + 1e-6,
                               msg="%s: median command interval %.4f s" % (what, np.median(gaps)))

    def assert_prompt(self, t_zero, t_due, commands, what):
        """The zero command (t_zero) came within one control period (+ one clock step) of t_due,
        or servo_node sent nothing at all in between (it was not scheduled: CPU starvation on
        a loaded machine; roscpp then catches up, and the first thing it sends is the zero)."""
        if t_zero <= t_due + PERIOD + CLOCK_STEP + 1e-6:
            return
        between = [t for t, _ in commands if t_due < t < t_zero]
        trace = ["%+.4f %s" % (t - t_due, "moving" if moving(m) else "zero") for t, m in commands
                 if t_due - 0.05 < t <= t_zero]
        self.assertFalse(between, "%s: zero command %.4f s after it was due, commands in between: %s"
                         % (what, t_zero - t_due, trace))
        self.assertLess(t_zero - t_due, MAX_STARVATION, "%s: zero command %.4f s late: %s"
                        % (what, t_zero - t_due, trace))
        rospy.logwarn("%s: servo_node silent (CPU starvation?), then the zero command %.4f s after it was due",
                      what, t_zero - t_due)

    def check_resumes(self, t_back):
        st = self.status.between(t_back - 0.5)
        last = st[-1][1] if st else None
        self.wait_until(lambda: any(moving(m) for _, m in self.commands.between(t_back)), 0.3,
                        "the command to resume (status: %s)" % (
                            "none" if last is None else "%s %s active=%s" % (last.code_name, last.message, last.active)))
        self.wait_until(lambda: any(m.code == ServoStatus.RUNNING for _, m in self.status.between(t_back)), 0.3,
                        "status RUNNING again")

    # -------------------------------------------------------------------- tests
    def test_0_bad_goals_refused(self):
        t0 = rospy.get_time()
        for fields, word in (({"stopping_distance": -0.01}, "stopping_distance"),
                             ({"timeout": -1.0}, "timeout"),
                             ({"use_rotation": True}, "desired_orientation")):
            self.client.send_goal(VisualServoGoal(**fields))
            self.assertTrue(self.client.wait_for_result(rospy.Duration(5)))
            self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
            r = self.client.get_result()
            self.assertEqual(r.code, ServoStatus.INVALID_GOAL)
            self.assertIn(word, r.message)
        rospy.sleep(0.2)
        self.assertFalse([m for _, m in self.commands.between(t0) if moving(m)])

    def test_1_converges_to_success_by_ground_truth(self):
        t0 = self.send(timeout=20.0)   # stopping_distance 0 = the node's 0.01 m
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30)))
        t1 = rospy.get_time()
        r = self.client.get_result()
        self.assertEqual(self.client.get_state(), GoalStatus.SUCCEEDED, r.message)
        self.assertEqual(r.code, ServoStatus.SUCCESS)
        self.assertLess(r.final_error, 0.01)
        rospy.sleep(0.3)   # the arm is stopped: the true error stays
        true_error = self.camera.true_error()
        self.assertLess(true_error, 0.01, "true |h - g| = %.4f m" % true_error)
        # Commands at the control rate during the run, none non-zero after the result.
        cmds = self.commands.between(t0, t1)
        self.assert_control_rate([t for t, _ in cmds], "during the run")
        rate = len(cmds) / max(r.duration, 1e-3)
        self.assertLess(rate, 140.0)   # 100 Hz ticks + one per hand and per target message
        done = [t for t, m in self.status.between(t0 - CLOCK_SKEW) if m.code == ServoStatus.SUCCESS]
        self.assertTrue(done, "no SUCCESS status")
        self.assert_stopped_at(done[0], "success")
        rospy.loginfo("converged in %.2f s, final error %.4f m (servo) %.4f m (true)",
                      r.duration, r.final_error, true_error)

    def test_2_stale_hand_then_target_zero_and_resume(self):
        t0 = self.send(stopping_distance=0.003, timeout=30.0)
        self.wait_moving(t0)
        rospy.sleep(0.3)
        # The tracker loses the hand.
        self.camera.publish_hand = False
        rospy.sleep(2.0 / CAMERA_RATE)   # let an in-flight frame go out
        t_last = self.camera.last_hand_time
        t_zero = self.check_stale_stops(t_last, ServoStatus.MARKER_LOST, "hand")
        # The arm really stands still (the bridge follows the zero command).
        e0 = self.camera.true_error()
        rospy.sleep(0.1)
        self.assertLess(abs(self.camera.true_error() - e0), 0.001)
        self.assertGreater(e0, 0.01, "the dropout came too late to be mid-servo")
        # The hand comes back: the run resumes.
        self.camera.publish_hand = True
        self.check_resumes(rospy.get_time())
        rospy.sleep(0.2)
        # Now the target source stops.
        self.camera.publish_target = False
        rospy.sleep(2.0 / CAMERA_RATE)
        self.check_stale_stops(self.camera.last_target_time, ServoStatus.NO_TARGET, "target")
        self.camera.publish_target = True
        self.check_resumes(rospy.get_time())
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30)))
        r = self.client.get_result()
        self.assertEqual(r.code, ServoStatus.SUCCESS, r.message)
        self.assertLess(self.camera.true_error(), 0.003 + 0.001)
        self.assertGreater(t_zero, t0)

    def test_3_lost_longer_than_abort_time_aborts(self):
        t0 = self.send(timeout=30.0)
        self.wait_moving(t0)
        rospy.sleep(0.2)
        self.camera.publish_hand = False
        rospy.sleep(2.0 / CAMERA_RATE)
        t_last = self.camera.last_hand_time
        self.assertTrue(self.client.wait_for_result(rospy.Duration(LOST_ABORT + 3.0)))
        r = self.client.get_result()
        self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
        self.assertEqual(r.code, ServoStatus.MARKER_LOST, r.message)
        # Stale TIMEOUT after the last hand pose arrived, aborted lost_abort_time later, both by
        # servo_node's own clock (its first inactive status); nothing but zeros once stale.
        t_arr = self.last_arrival(t_last, "hand")
        rospy.sleep(0.1)   # the inactive status goes out on the next control tick, on its own topic
        ended = [t for t, m in self.status.between(t_arr) if not m.active]
        self.assertTrue(ended, "no inactive status after the abort")
        late = ended[0] - t_arr - (TIMEOUT + LOST_ABORT)
        # Two control ticks (stale, then aborted) of up to a period and a clock step each, plus
        # what a starved node catches up late; never early.
        self.assertGreater(late, -CLOCK_STEP - 1e-6)
        self.assertLess(late, 2 * (PERIOD + CLOCK_STEP) + MAX_STARVATION, "aborted %.3f s late" % late)
        self.assertAlmostEqual(r.duration, t_arr + TIMEOUT + LOST_ABORT - t0, delta=0.15)
        self.assertFalse([t for t, m in self.commands.between(t_arr + TIMEOUT + 1e-5) if moving(m)])
        self.assertIn("aborted", r.message)

    def test_4_cancel_stops_the_arm_at_once(self):
        t0 = self.send(stopping_distance=0.002, timeout=30.0)
        self.wait_moving(t0)
        rospy.sleep(0.4)
        t_cancel = rospy.get_time()
        self.client.cancel_goal()
        self.assertTrue(self.client.wait_for_result(rospy.Duration(5)))
        self.assertEqual(self.client.get_state(), GoalStatus.PREEMPTED)
        self.assertEqual(self.client.get_result().code, ServoStatus.PREEMPTED)
        rospy.sleep(0.3)
        # When servo_node handled the cancel, by its own clock: its first PREEMPTED status.
        pre = [t for t, m in self.status.between(t_cancel - CLOCK_SKEW) if m.code == ServoStatus.PREEMPTED]
        self.assertTrue(pre, "no PREEMPTED status after cancel")
        t_pre = pre[0]
        self.assertGreater(t_pre - t_cancel, -CLOCK_SKEW)
        # Between two processes' clocks (sim time, which the loaded machine slows as well).
        self.assertLess(t_pre - t_cancel, 0.3, "servo_node took %.3f s to handle the cancel" % (t_pre - t_cancel))
        zeros = [self.assert_stopped_at(t_pre, "cancel")]
        rospy.loginfo("cancel: handled %.4f s after the request (clocks of two processes), zero command at once",
                      t_pre - t_cancel)
        # Idle: servo_node stops commanding (the arm is free for trajectories).
        self.assertFalse(self.commands.between(zeros[0] + 0.05))
        st = self.status.between(zeros[0] + 0.02)
        self.assertTrue(st and all(not m.active and m.code == ServoStatus.PREEMPTED for _, m in st))
        e0 = self.camera.true_error()
        rospy.sleep(0.2)
        self.assertLess(abs(self.camera.true_error() - e0), 0.001, "the arm kept moving after cancel")
        self.assertGreater(e0, 0.01)

    def test_5_full_pose_goal_reaches_position_and_orientation(self):
        T_b_h, T_b_c, _ = self.camera.ground_truth()
        R_c_h = T_b_c[:3, :3].T @ T_b_h[:3, :3]
        axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R_turn = np.eye(3) + np.sin(0.25) * K + (1 - np.cos(0.25)) * K @ K   # 0.25 rad
        R_c_hd = R_turn @ R_c_h
        T = np.eye(4)
        T[:3, :3] = R_c_hd
        _, q = matrix_to_position_quaternion(T)   # x y z w
        self.send(timeout=20.0, use_rotation=True, desired_orientation=Quaternion(*q))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30)))
        r = self.client.get_result()
        self.assertEqual(r.code, ServoStatus.SUCCESS, r.message)
        rospy.sleep(0.2)
        T_b_h, T_b_c, _ = self.camera.ground_truth()
        R_err = R_c_hd @ (T_b_c[:3, :3].T @ T_b_h[:3, :3]).T
        angle = float(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1)))
        self.assertLess(angle, 0.05 + 0.01, "true orientation error %.4f rad" % angle)   # stopping_angle 0.05
        self.assertLess(self.camera.true_error(), 0.01)
        rospy.loginfo("full pose: %.2f s, true orientation error %.4f rad, position %.4f m",
                      r.duration, angle, self.camera.true_error())


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "servo_node_wiring", TestServoNode)
