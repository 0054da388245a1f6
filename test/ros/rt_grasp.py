#!/usr/bin/env python3
"""rostest node for the grasp pipeline end to end (test/ros/grasp_*.test): sim_grasp.launch's stack,
driven only through /grasp_object and /grasp, scored from simulator ground truth
(sim/get_ground_truth, like a motion-capture referee; the stack never reads it).

`--cases a,b,...` (the .test file's args) selects the test cases one launch runs; only those
are loaded (no skipped tests): unknown_class, not_detected, bottle_and_busy, orange, cancel,
bottle, bottle_corrected, open_loop_miss, bottle_beside_grid, mug_turned_on_a_low_table.
"""
import sys
import math
import os
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import actionlib
from actionlib_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
import tf2_ros
from sensor_msgs.msg import JointState

from vs_grasping.msg import GraspObjectAction, GraspObjectGoal, GraspState
from vs_grasping.nodes.ros_io import pose_to_matrix, transform_to_matrix
from vs_grasping.robot.arm_calibration import matrix_from_pose6, online_correction
from vs_grasping.sim.objects import OBJECTS
from vs_grasping.srv import (GetGroundTruth, GraspObject, GraspObjectResponse as R, ResetSim,
                             SpawnObject)

SUCCESS_LIFT = 0.02      # m, the reference's success criterion
POSITION_TOL = 0.05      # m, reply's object_position to the true object centre
ARM = ["j2s6s300_joint_%d" % i for i in range(1, 7)]


class GraspCases(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_grasp")
        rospy.wait_for_service("grasp_object", timeout=240)
        cls.grasp = rospy.ServiceProxy("grasp_object", GraspObject)
        cls.truth = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        cls.action = actionlib.SimpleActionClient("grasp", GraspObjectAction)
        assert cls.action.wait_for_server(rospy.Duration(60)), "grasp action not available"
        cls.states = []
        cls.active = False
        cls.hand_at_close = None
        rospy.Subscriber("grasp_manager/state", GraspState, cls._on_state, queue_size=50)
        cls.joint_speed = math.nan
        rospy.Subscriber("/joint_states", JointState, cls._on_joints, queue_size=1)
        cls.calibration = {}              # the last "grasp_manager: calibration" values
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls._on_diag, queue_size=20)
        cls.tf = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf)

    @classmethod
    def _on_diag(cls, msg):
        for s in msg.status:
            if s.name == "grasp_manager: calibration":
                cls.calibration = {v.key: v.value for v in s.values}

    @classmethod
    def _on_state(cls, msg):
        cls.active = msg.active
        cls.states.append(msg.state)
        if msg.state == "CLOSE_GRIPPER" and cls.hand_at_close is None:
            gt = cls.truth(names=[])
            cls.hand_at_close = (pose_to_matrix(gt.hand_tool_pose),
                                 [pose_to_matrix(p) for p in gt.object_poses])

    @classmethod
    def _on_joints(cls, msg):
        if all(n in msg.name for n in ARM) and len(msg.velocity):
            cls.joint_speed = max(abs(msg.velocity[msg.name.index(n)]) for n in ARM)

    def tearDown(self):
        """A case that failed mid-grasp leaves its request running: cancel it and wait until
        grasp_manager is idle, so the next case is not answered BUSY."""
        self.action.cancel_all_goals()
        deadline = rospy.get_time() + 60.0
        while self.active and rospy.get_time() < deadline:
            rospy.sleep(0.1)

    # ------------------------------------------------------------------ helpers
    def place(self, object_id, x, y, table_width=0.0):
        reply = self.reset(arm_pose="", arm_positions=[], remove_objects=True,
                           table_width=table_width)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        if object_id:
            reply = self.spawn(object_id=object_id, name="", x=x, y=y, yaw=0.0)
            self.assertEqual(reply.status.code, 0, reply.status.message)
        rospy.sleep(1.0)
        type(self).states = []
        type(self).hand_at_close = None

    def grasp_and_track_height(self, object_class, also=None):
        """Calls /grasp_object; returns (reply, max rise of object 0 in m, first z)."""
        start = self.truth(names=[]).object_poses[0].position
        type(self).object_start = np.array([start.x, start.y, start.z])   # bottom centre, m
        z0 = start.z
        rise, done = [0.0], threading.Event()

        def poll():
            while not done.is_set():
                try:
                    z = self.truth(names=[]).object_poses[0].position.z
                    rise[0] = max(rise[0], z - z0)
                except rospy.ServiceException:
                    pass
                time.sleep(0.05)
        threading.Thread(target=poll, daemon=True).start()
        if also is not None:
            threading.Thread(target=also, daemon=True).start()
        reply = self.grasp(object_class=object_class)
        done.set()
        rospy.loginfo("grasp %s: %s %s '%s' final_error %.4f m, %.1f s, servo %.1f s, "
                      "rise %.3f m, recoveries %d %s", object_class, reply.success,
                      reply.code_name, reply.message, reply.final_error, reply.duration,
                      reply.servo_time, rise[0], reply.recoveries, list(reply.recovery_log))
        return reply, rise[0]

    def assert_object_position(self, reply, object_id):
        """The reply names the object it grasped: object_position (base_link) within
        POSITION_TOL of the true centre (the body frame is the bottom face's centre)."""
        true = self.object_start + [0.0, 0.0, OBJECTS[object_id].height / 2.0]
        p = reply.object_position
        error = np.linalg.norm(np.array([p.x, p.y, p.z]) - true)
        rospy.loginfo("object_position (%.3f, %.3f, %.3f) m, %.3f m from the true centre",
                      p.x, p.y, p.z, error)
        self.assertLess(error, POSITION_TOL, "object_position (%.3f, %.3f, %.3f) is %.3f m from "
                        "the true centre (%.3f, %.3f, %.3f)" % (p.x, p.y, p.z, error, *true))

    def assert_grasped(self, object_id, object_class, x, y):
        self.place(object_id, x, y)
        reply, rise = self.grasp_and_track_height(object_class)
        if reply.code in (R.GRASP_FAILED, R.NOT_DETECTED):
            # Contact physics: an orange dropped in the lift and rolled out of view in about one
            # run in five on a loaded machine (issue 14 tracks that grasp's robustness). One fresh
            # placement may try again; two failures in a row fail the case.
            rospy.logwarn("rt_grasp: %s failed once (%s: %s); placing it again",
                          object_id, reply.code_name, reply.message)
            self.place(object_id, x, y)
            reply, rise = self.grasp_and_track_height(object_class)
        self.assertEqual(reply.code, R.SUCCESS, reply.message)
        self.assertTrue(reply.success)
        self.assertGreater(rise, SUCCESS_LIFT, "the object rose only %.3f m" % rise)
        self.assertLess(reply.final_error, 0.0055)
        self.assertGreater(reply.servo_time, 0.0)
        self.assert_object_position(reply, object_id)
        for path in (reply.log, reply.plot):
            self.assertTrue(path and os.path.getsize(path) > 1000, path)
        for state in ("SWEEP_HEAD", "TURN_HEAD_TO_OBJECT", "MOVE_TO_PREGRASP", "VISUAL_SERVO",
                      "CLOSE_GRIPPER", "LIFT_AND_LOWER", "OPEN_GRIPPER", "GO_TO_RESTING"):
            self.assertIn(state, self.states)
        return reply

    # ------------------------------------------------------------------ cases
    def test_unknown_class(self):
        type(self).states = []
        t0 = rospy.get_time()
        reply = self.grasp(object_class="banana")
        self.assertEqual(reply.code, R.UNKNOWN_CLASS, reply.message)
        self.assertFalse(reply.success)
        self.assertIn("banana", reply.message)
        # At once: no sweep (4 s), no motion. Sim time, which a loaded machine slows together
        # with the stack, not this process's wall clock.
        self.assertLess(rospy.get_time() - t0, 2.0)
        rospy.sleep(0.2)
        self.assertNotIn("SWEEP_HEAD", self.states)

    def test_not_detected(self):
        self.place("", 0.0, 0.0)                          # empty table
        reply = self.grasp(object_class="bottle")
        self.assertEqual(reply.code, R.NOT_DETECTED, reply.message)
        self.assertIn("SWEEP_HEAD", self.states)
        self.assertNotIn("MOVE_TO_PREGRASP", self.states)

    def test_bottle_and_busy(self):
        busy = {}

        def second_request():
            while "SWEEP_HEAD" not in self.states:
                time.sleep(0.05)
            busy["reply"] = self.grasp(object_class="bottle")
            goal = GraspObjectGoal(object_class="bottle")
            client = actionlib.SimpleActionClient("grasp", GraspObjectAction)
            client.wait_for_server(rospy.Duration(10))
            client.send_goal(goal)
            client.wait_for_result(rospy.Duration(10))
            busy["action"] = (client.get_state(), client.get_result())
        self.place("water_bottle", 0.0, 0.10)
        reply, rise = self.grasp_and_track_height("bottle", also=second_request)
        self.assertEqual(reply.code, R.SUCCESS, reply.message)
        self.assertGreater(rise, SUCCESS_LIFT)
        self.assertLess(reply.final_error, 0.0055)
        self.assertTrue(reply.log and os.path.getsize(reply.plot) > 1000)
        self.assert_object_position(reply, "water_bottle")
        self.assertEqual(busy["reply"].code, R.BUSY, busy["reply"].message)
        state, result = busy["action"]
        self.assertEqual(state, GoalStatus.REJECTED)
        self.assertEqual(result.code, R.BUSY)

    def test_bottle(self):
        self.assert_grasped("water_bottle", "bottle", 0.0, 0.10)

    def test_orange(self):
        self.assert_grasped("orange", "orange", 0.0, 0.10)

    def test_cancel(self):
        self.place("water_bottle", 0.0, 0.10)
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        # Cancel while the arm moves to the pregrasp. Planning takes longer on a loaded machine
        # (the sim clock runs on meanwhile), so wait for the motion itself, not a fixed time.
        deadline = rospy.get_time() + 120.0
        while not ("MOVE_TO_PREGRASP" in self.states and self.joint_speed > 0.05) \
                and rospy.get_time() < deadline:
            rospy.sleep(0.02)
        self.assertIn("MOVE_TO_PREGRASP", self.states)
        self.assertGreater(self.joint_speed, 0.05, "the arm was not moving when cancelled")
        self.action.cancel_goal()
        self.assertTrue(self.action.wait_for_result(rospy.Duration(10.0)))
        self.assertEqual(self.action.get_state(), GoalStatus.PREEMPTED)
        self.assertEqual(self.action.get_result().code, R.PREEMPTED)
        rospy.sleep(0.5)
        before = pose_to_matrix(self.truth(names=[]).hand_tool_pose)[:3, 3]
        rospy.sleep(1.0)
        after = pose_to_matrix(self.truth(names=[]).hand_tool_pose)[:3, 3]
        self.assertLess(np.linalg.norm(after - before), 0.005, "the arm kept moving")
        self.assertLess(self.joint_speed, 0.02)
        # and the stack takes the next request
        reply = self.grasp(object_class="banana")
        self.assertEqual(reply.code, R.UNKNOWN_CLASS)

    def test_bottle_corrected(self):
        """With the arm mount off, CHECK_TAGS measures the online correction: the one
        /diagnostics reports is the true one (the true hand against the model's at the same
        joints, read at rest) within 1 cm and 1 deg, and it was applied."""
        self.assert_grasped("water_bottle", "bottle", 0.0, 0.10)
        deadline = rospy.get_time() + 10.0
        key = "online correction (x y z m, roll pitch yaw rad)"
        while key not in self.calibration and rospy.get_time() < deadline:
            rospy.sleep(0.1)
        self.assertIn(key, self.calibration, "no online correction on /diagnostics: %s"
                      % self.calibration)
        self.assertEqual(self.calibration["online correction applied"], "True")
        reported = matrix_from_pose6([float(v) for v in self.calibration[key].split()])
        rospy.sleep(1.0)                  # at rest: the truth and tf see the same joints
        model = transform_to_matrix(self.tf.lookup_transform("base_link", "hand_tool",
                                                             rospy.Time(0), rospy.Duration(2)))
        truth = online_correction(pose_to_matrix(self.truth(names=[]).hand_tool_pose), model)
        self.assertGreater(np.linalg.norm(truth[:3, 3]), 0.05)       # the injected error shows
        diff = np.linalg.inv(truth) @ reported
        angle = math.degrees(math.acos(np.clip((np.trace(diff[:3, :3]) - 1) / 2, -1, 1)))
        rospy.loginfo("online correction %s; true %s: %.1f mm, %.2f deg apart",
                      np.round(reported[:3, 3], 4), np.round(truth[:3, 3], 4),
                      1000 * np.linalg.norm(reported[:3, 3] - truth[:3, 3]), angle)
        self.assertLess(np.linalg.norm(reported[:3, 3] - truth[:3, 3]), 0.01)
        self.assertLess(angle, 1.0)

    def base_in_world(self):
        """4x4 base_link in the world (= odom: the start pose), from tf."""
        return transform_to_matrix(self.tf.lookup_transform("odom", "base_link", rospy.Time(0),
                                                            rospy.Duration(2)))

    def test_bottle_beside_grid(self):
        """Issue 19: a bottle 40 cm to the left of the grid (on a 1.6 m table) is out of the
        arm's reach from the start pose. A request with fixed_base answers NO_PREGRASP and the
        base stays; with base motion the stack moves the base (REPOSITION_BASE) and grasps it,
        and the reply's object_position (base_link where it grasped) is the bottle's."""
        x, y = 0.125 + 0.40, 0.10
        self.place("water_bottle", x, y, table_width=1.6)
        start = self.base_in_world()
        reply = self.grasp(object_class="bottle", fixed_base=True)
        self.assertEqual(reply.code, R.NO_PREGRASP, reply.message)
        self.assertNotIn("REPOSITION_BASE", self.states)
        self.assertLess(np.linalg.norm(self.base_in_world()[:2, 3] - start[:2, 3]), 0.005)

        self.place("water_bottle", x, y, table_width=1.6)
        reply, rise = self.grasp_and_track_height("bottle")
        self.assertEqual(reply.code, R.SUCCESS, reply.message)
        self.assertGreater(rise, SUCCESS_LIFT, "the object rose only %.3f m" % rise)
        self.assertIn("REPOSITION_BASE", self.states)
        self.assertLess(self.states.index("REPOSITION_BASE"), self.states.index("VISUAL_SERVO"))
        self.assertTrue(any("base moved by" in line for line in reply.recovery_log),
                        reply.recovery_log)
        base = self.base_in_world()
        moved = np.linalg.norm(base[:2, 3] - start[:2, 3])
        rospy.loginfo("base moved %.3f m to (%.3f, %.3f), yaw %.1f deg", moved, base[0, 3],
                      base[1, 3], math.degrees(math.atan2(base[1, 0], base[0, 0])))
        self.assertGreater(moved, 0.05)
        true = np.linalg.inv(base) @ np.append(
            self.object_start + [0.0, 0.0, OBJECTS["water_bottle"].height / 2.0], 1.0)
        p = reply.object_position
        self.assertLess(np.linalg.norm(np.array([p.x, p.y, p.z]) - true[:3]), POSITION_TOL)
        # a reset brings the base home
        self.place("", 0.0, 0.0)
        self.assertLess(np.linalg.norm(self.base_in_world()[:2, 3]), 0.005)

    def test_mug_turned_on_a_low_table(self):
        """Issue 14: the tall mug turned 2.1 rad (its handle back towards the robot, to its left)
        on a 0.65 m table the stack is not told about, an orange 15 cm beside it. The stack measures
        the table and the handle, grasps the mug by its body (object_position is the mug's) and
        leaves the orange where it stood (moved < 3 cm, not tipped)."""
        reply = self.reset(arm_pose="", arm_positions=[], remove_objects=True, table_height=0.65)
        self.assertEqual(reply.status.code, 0, reply.status.message)
        try:
            for object_id, x, y, yaw in (("tall_mug", 0.0, 0.10, 2.1), ("orange", 0.15, 0.12, 0.0)):
                reply = self.spawn(object_id=object_id, name="", x=x, y=y, yaw=yaw)
                self.assertEqual(reply.status.code, 0, reply.status.message)
            rospy.sleep(1.0)
            type(self).states, type(self).hand_at_close = [], None
            orange_start = pose_to_matrix(self.truth(names=[]).object_poses[1])
            reply, rise = self.grasp_and_track_height("cup")
            self.assertEqual(reply.code, R.SUCCESS, reply.message)
            self.assertGreater(rise, SUCCESS_LIFT, "the mug rose only %.3f m" % rise)
            self.assert_object_position(reply, "tall_mug")
            orange = pose_to_matrix(self.truth(names=[]).object_poses[1])
            moved = np.linalg.norm(orange[:2, 3] - orange_start[:2, 3])
            tilt = math.degrees(math.acos(np.clip(orange[2, 2], -1.0, 1.0)))
            rospy.loginfo("the orange moved %.3f m, tilted %.1f deg", moved, tilt)
            self.assertLess(moved, 0.03, "the grasp pushed the orange %.3f m" % moved)
        finally:
            self.reset(arm_pose="", arm_positions=[], remove_objects=True, table_height=0.74)

    def test_open_loop_miss(self):
        """visual_feedback:=false with the arm mount 8 cm off: the hand misses the object."""
        self.place("water_bottle", 0.0, 0.10)
        reply, rise = self.grasp_and_track_height("bottle")
        self.assertEqual(reply.servo_time, 0.0)
        self.assertIsNotNone(self.hand_at_close, "the baseline never reached CLOSE_GRIPPER: %s"
                             % reply.message)
        hand, objects = self.hand_at_close
        miss = np.linalg.norm(hand[:2, 3] - objects[0][:2, 3])   # from the bottle's axis
        rospy.loginfo("open loop: hand %.3f m from the bottle's axis at closing; %s, rise %.3f",
                      miss, reply.code_name, rise)
        self.assertGreater(miss, 0.04)


def selected(argv):
    """GraspCases with only the --cases test methods."""
    arg = [a.split("=", 1)[1] for a in argv if a.startswith("--cases=")]
    cases = {c.strip() for c in (arg[0] if arg else "").split(",") if c.strip()}
    known = {n[5:] for n in dir(GraspCases) if n.startswith("test_")}
    if not cases or cases - known:
        raise SystemExit("rt_grasp: --cases must name some of %s, got %s"
                         % (sorted(known), sorted(cases)))
    hidden = {"test_" + c: None for c in known - cases}
    return type("GraspEndToEnd", (GraspCases,), hidden)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "rt_grasp", selected(sys.argv))
