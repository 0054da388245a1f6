"""The grasp pipeline's robot without its transport (ROS-free): what RosGraspRobot
(nodes/grasp_robot.py) does with the measurements it receives and the commands it sends.

GraspRobotCore implements the grasp_states.GraspRobot calls that are bookkeeping and waiting:
the object class the localizer looks for, the detections of g (base_link) since a time, the
last wrist-tag sighting, the servo goal (g + offset, from the live g or a held one), the head
turn, the measured |h - g|, the online arm correction and the hand motions through the arm
port. A transport subclass feeds it (add_detection, hand_seen, live_goal_offset) and supplies
the primitives:
  _command_head(pan rad), _announce_class(name) (the localizer's target class, "" = none),
  head_pan (property: last reported pan rad or None), _camera_from_base() (4x4 of base_link in
  the camera optical frame, or None when unknown), model_hand_pose() (4x4 of the hand in
  base_link by the arm model's forward kinematics; raises when unknown),
and the calls that are the collaborators' own (known_classes, start/stop_mapping,
move_to_pregrasp, visual_servo, stop_arm).
arm: the manipulation port (nodes.manipulation.KinovaManipulation): move_eef_relative,
set_fingers, go_to_pose, each taking preempted= and returning .success, .message, .positions.
Times are the injected clock's (s; ROS time in the node), the same as the states' ctx.now().
"""
import collections
import logging
import math
import threading

import numpy as np

from vs_grasping.executive.grasp_states import GraspRobot, MotionOutcome, Observation
from vs_grasping.executive.state_machine import Preempted
from vs_grasping.robot.arm_calibration import average_pose, online_correction

POLL = 0.02            # s, wait slice while polling an action or a topic
HEAD_TIMEOUT = 5.0     # s, the head's turn is waited for this long at most


class GraspRobotCore(GraspRobot):
    def __init__(self, arm, head_model, clock, head_tolerance=0.02, logger=None):
        self.arm, self.head_model, self.clock = arm, head_model, clock
        self.head_tolerance = head_tolerance
        self.log = logger or logging.getLogger(__name__)
        self.lock = threading.Lock()
        self.object_class = ""
        self.detections = []                # (arrival time s, point base_link)
        self.hand_seen_at = -1.0            # s, arrival of the last OK hand pose
        self.offset = None                  # base_link, m: servo goal = g + offset
        self.last_target_cam = None         # g, camera frame (last received)
        self.last_hand_cam = None           # h, camera frame (last OK)
        self.hand_poses = collections.deque(maxlen=30)   # (arrival s, 4x4 camera frame)
        self.arm_correction = None          # 4x4 base_link, real arm = C x model; None
        self.held_target = None             # base_link, m: g held for the servo (tracking off)

    # ------------------------------------------------------------------ measurements in
    def wants_detection(self, class_name):
        """True for a detection of the class the localizer looks for."""
        return class_name == self.object_class

    def add_detection(self, point):
        """A detection of the target class: g in base_link (m), arrived now."""
        with self.lock:
            self.detections.append((self.clock(), np.asarray(point, float)))

    def hand_seen(self, position_cam, rotation_cam=None):
        """An OK wrist-tag measurement: h in the camera frame (m), arrived now; with the hand's
        rotation (3x3, camera frame) also a pose for the online correction."""
        with self.lock:
            self.hand_seen_at = self.clock()
            self.last_hand_cam = np.asarray(position_cam, float)
            if rotation_cam is not None:
                pose = np.eye(4)
                pose[:3, :3], pose[:3, 3] = rotation_cam, position_cam
                self.hand_poses.append((self.hand_seen_at, pose))

    def live_goal_offset(self, g_cam):
        """The localizer's live g (camera frame) arrived: the offset (base_link) to add for the
        servo goal, or None when no goal is to be published from it (no offset set, or a held g
        in force)."""
        with self.lock:
            self.last_target_cam = np.asarray(g_cam, float)
            offset, held = self.offset, self.held_target
        return None if held is not None else offset

    def held_servo_goal(self):
        """The servo goal (camera frame, m) from the held g (base_link, measured before the arm
        moved) through the head's model, or None (no held g or offset, or no transform): exact
        while the head stays where g was measured."""
        with self.lock:
            offset, held = self.offset, self.held_target
        if offset is None or held is None:
            return None
        t = self._camera_from_base()
        if t is None:
            return None
        return t[:3, :3] @ (held + offset) + t[:3, 3]

    # ------------------------------------------------------------------ GraspRobot
    def start_localizer(self, object_class):
        with self.lock:
            self.object_class = object_class
            self.detections = []
            self.offset = None
            self.held_target = None
        self._announce_class(object_class)

    def stop_localizer(self):
        with self.lock:
            self.object_class = ""
            self.offset = None
            self.held_target = None
        self._announce_class("")

    def turn_head(self, pan, ctx):
        moved = self.head_pan is None or abs(self.head_pan - pan) > self.head_tolerance
        self._command_head(pan)
        deadline = ctx.now() + HEAD_TIMEOUT
        while self.head_pan is None or abs(self.head_pan - pan) > self.head_tolerance:
            if ctx.now() > deadline:
                self.log.warning("head did not reach %+.2f rad" % pan)
                break
            ctx.sleep(POLL)
        if moved and self.object_class:
            # held/locked object points are camera-frame: measure afresh from the new view
            self._announce_class(self.object_class)

    def head_pan_towards(self, point, offset):
        return self.head_model.pan_towards(point, offset)

    def current_head_pan(self):
        return self.head_pan

    def hand_model_error(self):
        """m between the last wrist-tag hand (camera frame, put in base_link through the
        believed camera) and the arm model's hand (forward kinematics); NaN when either is
        unknown. Both come through the believed model: a mount error shows here (and the servo
        cancels it)."""
        with self.lock:
            h_cam = self.last_hand_cam
        t = self._camera_from_base()
        if h_cam is None or t is None:
            return math.nan
        h_base = t[:3, :3].T @ (h_cam - t[:3, 3])
        return float(np.linalg.norm(h_base - self.model_hand_pose()[:3, 3]))

    def measure_arm_correction(self, ctx, frames, timeout, since=None):
        """C from the tag poses seen since `since` (s; default now), waiting up to `timeout` s
        for `frames` of them (averaged; the last one seen before when none comes), against the
        model's hand now: the arm must stand still since `since`. None without a pose or the
        camera transform."""
        t0 = ctx.now() if since is None else since
        t_wait = ctx.now()

        def since():
            with self.lock:
                return [p for (ts, p) in self.hand_poses if ts >= t0]
        while len(since()) < frames and ctx.now() - t_wait < timeout:
            ctx.sleep(POLL)
        poses = since()
        if not poses:
            with self.lock:
                poses = [self.hand_poses[-1][1]] if self.hand_poses else []
        t = self._camera_from_base()
        if not poses or t is None:
            return None
        observed = np.linalg.inv(t) @ average_pose(poses)
        return online_correction(observed, self.model_hand_pose())

    def set_arm_correction(self, correction):
        with self.lock:
            self.arm_correction = None if correction is None else np.asarray(correction, float)

    def believed_hand_position(self):
        """m, base_link: the model's hand, moved by the online correction in force."""
        pose = self.model_hand_pose()
        c = self.arm_correction
        return pose[:3, 3] if c is None else c[:3, :3] @ pose[:3, 3] + c[:3, 3]

    def detections_since(self, t):
        with self.lock:
            return [Observation(p, 1) for (ts, p) in self.detections if ts >= t]

    def observe_target(self, ctx, frames, timeout, near=None, radius=math.inf):
        t0 = ctx.now()

        def seen_near():
            seen = self.detections_since(t0)
            if near is None:
                return seen
            c = np.asarray(near, float)
            return [o for o in seen if np.hypot(*(o.point - c)[:2]) <= radius]
        while ctx.now() - t0 < timeout:
            if len(seen_near()) >= frames:
                break
            ctx.sleep(POLL)
        seen = seen_near()
        if not seen:
            return None
        return Observation(np.median([o.point for o in seen], axis=0), len(seen))

    def wait_for_hand(self, ctx, timeout):
        t0 = ctx.now()
        while ctx.now() - t0 < timeout:
            if self.hand_seen_at >= t0:
                return True
            ctx.sleep(POLL)
        return False

    def hold_target(self, point):
        with self.lock:
            self.held_target = None if point is None else np.asarray(point, float)

    def set_servo_goal_offset(self, offset):
        with self.lock:
            self.offset = None if offset is None else np.asarray(offset, float)

    def measured_error(self):
        with self.lock:
            h, g, offset, held = (self.last_hand_cam, self.last_target_cam, self.offset,
                                  self.held_target)
        t = self._camera_from_base()
        if t is None:
            return math.nan
        if held is not None:
            g = t[:3, :3] @ held + t[:3, 3]
        if h is None or g is None:
            return math.nan
        if offset is not None:
            g = g + t[:3, :3] @ offset
        return float(np.linalg.norm(h - g))

    def move_hand_to(self, position, ctx):
        now = self.believed_hand_position()
        return self.move_hand_relative(np.asarray(position) - now, ctx)

    def move_hand_relative(self, offset, ctx):
        """A base_link offset of the (corrected) hand; the arm port moves the model's, so a
        correction's rotation is taken out first."""
        offset = np.asarray(offset, float)
        c = self.arm_correction
        if c is not None:
            offset = c[:3, :3].T @ offset
        out = self.arm.move_eef_relative(*offset, preempted=ctx.preempt_requested)
        return self._outcome(out, ctx)

    def set_fingers(self, closure, ctx):
        out = self.arm.set_fingers(closure, closure, closure, preempted=ctx.preempt_requested)
        return self._outcome(out, ctx)

    def go_to_named_pose(self, name, ctx):
        return self._outcome(self.arm.go_to_pose(name, preempted=ctx.preempt_requested), ctx)

    @staticmethod
    def _outcome(out, ctx):
        if ctx.preempt_requested():
            raise Preempted()
        return MotionOutcome(out.success, out.message, tuple(out.positions))

    # ------------------------------------------------------------------ the transport's
    @property
    def head_pan(self):
        raise NotImplementedError

    def _command_head(self, pan):
        raise NotImplementedError

    def _announce_class(self, object_class):
        raise NotImplementedError

    def _camera_from_base(self):
        raise NotImplementedError
