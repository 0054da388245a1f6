"""The grasp pipeline's state machine against a fake robot (no ROS master, no simulator):
the order of Algorithm 1, each failure's code, and every recovery."""
import threading
import time

import numpy as np
import pytest

from vs_grasping.executive import grasp_states as gs
from vs_grasping.executive.grasp_states import (GraspConfig, GraspRobot, MotionOutcome,
                                                Observation, PregraspOutcome, ServoOutcome,
                                                StandingPoseOutcome, build_grasp_machine,
                                                new_userdata, result_code)
from vs_grasping.msg import PlanningStatus, ServoStatus
from vs_grasping.params import fill_dataclass
from vs_grasping.robot.arm_calibration import matrix_from_pose6

G = np.array([0.60, -0.10, 0.82])               # m, base_link: the object point


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += max(dt, 1e-3)


class FakeRobot(GraspRobot):
    """Scriptable robot: each list is consumed one entry per call (the last entry repeats)."""

    def __init__(self, clock, seen_at=(0.2, -0.3), hand_visible=(True,), servo=("SUCCESS",),
                 closures=((60.0, 55.0, 55.0),), plan=("ok",), classes=("bottle", "cup"),
                 moves=("ok",)):
        self.clock, self.classes = clock, classes
        self.moves = list(moves)                  # "ok" or "fail" per move_hand_relative
        self.hand = G - [0.08, 0.0, 0.0]          # believed hand position (m)
        self.seen_at = list(seen_at)              # pans (rad) where the object is detected
        self.hand_visible, self.servo, self.closures = list(hand_visible), list(servo), \
            list(closures)
        self.plan = list(plan)
        self.calls = []
        self.pan = 0.0
        self.detections = []
        self.mapping = False
        self.offset = None
        self.rest_ok = True
        self.servo_goals = []
        self.held = None
        self.obj = G.copy()                       # where the object is (m, base_link)
        self.others = []                          # [(point, pans seen at)]: others of the class
        self.after_close = []                     # callables, one per closing of the fingers
        self.carries = True                       # a closed hand that holds moves the object
        self.after_lift = []                      # callables, one per lift with closed fingers
        self.holding = False                      # the fingers closed on something
        self.model_error = 0.003                  # m, the tags' hand to the arm model's
        self.measured_correction = None           # 4x4 the tags show at CHECK_TAGS, or None
        self.correction = None                    # 4x4 in force
        # standing-pose replies and base moves ("ok", "fail": nothing moved, "short": half)
        self.standing = [StandingPoseOutcome((-0.15, 0.35, 0.1), "better there", 0, 40)]
        self.base_moves = ["ok"]

    def move_object(self, point, seen_at):
        """The object is now at `point`, detected at the pans `seen_at` (() = gone)."""
        self.obj, self.seen_at = np.array(point, float), list(seen_at)

    def _visible(self, pan):
        return any(abs(pan - p) < 0.45 for p in self.seen_at)

    @staticmethod
    def _next(queue):
        return queue.pop(0) if len(queue) > 1 else queue[0]

    def known_classes(self):
        return list(self.classes)

    def start_localizer(self, object_class):
        self.calls.append(("start_localizer", object_class))

    def stop_localizer(self):
        self.calls.append(("stop_localizer",))

    def start_mapping(self):
        self.mapping = True
        self.calls.append(("start_mapping",))

    def stop_mapping(self):
        self.mapping = False
        self.calls.append(("stop_mapping",))

    def turn_head(self, pan, ctx):
        self.pan = pan
        self.calls.append(("turn_head", round(pan, 3)))
        # the localizer's stream: at each pan, its choice last (it switches to a nearer object
        # of the class that comes into view)
        seen = [self.obj + 0.001] if self._visible(pan) else []
        seen += [np.asarray(point, float) for point, pans in self.others
                 if any(abs(pan - p) < 0.45 for p in pans)]
        for point in sorted(seen, key=lambda p: -np.hypot(p[0], p[1])):
            self.detections.append((self.clock.now(), point))

    def head_pan_towards(self, point, offset):
        return float(np.arctan2(point[1], point[0]) + offset)

    def current_head_pan(self):
        return self.pan

    def detections_since(self, t):
        return [Observation(p, 1) for ts, p in self.detections if ts >= t]

    def observe_target(self, ctx, frames, timeout, near=None, radius=np.inf):
        self.calls.append(("observe_target",))
        seen = [self.obj] if self._visible(self.pan) else []
        seen += [np.asarray(p, float) for p, pans in self.others
                 if any(abs(self.pan - q) < 0.45 for q in pans)]
        if near is not None:
            seen = [p for p in seen if np.hypot(*(p - near)[:2]) <= radius]
        if not seen:
            return None
        return Observation(min(seen, key=lambda p: np.hypot(*(p - (near if near is not None
                                                                  else p))[:2])).copy(), frames)

    def move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        ctx.check_preempt()
        n = len(exclude)
        approach = (0.2 * n, 0.0, 0.0)
        self.calls.append(("move_to_pregrasp", tuple(map(tuple, exclude))))
        feedback("planning", "")
        kind = self._next(self.plan)
        if kind == "none":
            return PregraspOutcome(PlanningStatus.NO_PREGRASP, "no pregrasp qualifies")
        if kind == "plan_fail":
            return PregraspOutcome(PlanningStatus.PLANNING_FAILED, "RRT-Connect timed out", approach)
        if kind == "exec_fail":
            return PregraspOutcome(PlanningStatus.EXECUTION_FAILED,
                                   "arm stopped 0.412 rad from the pregrasp", approach)
        grasp = np.eye(4)
        grasp[:3, 3] = target + [0.03, 0.0, 0.0]
        return PregraspOutcome(PlanningStatus.SUCCESS, "reached", approach, grasp, -0.2)

    def wait_for_hand(self, ctx, timeout):
        self.calls.append(("wait_for_hand", round(self.pan, 3)))
        return self._next(self.hand_visible)

    def believed_hand_position(self):
        return self.hand.copy()

    def hand_model_error(self):
        return self.model_error

    def measure_arm_correction(self, ctx, frames, timeout, since=None):
        assert since is not None and since <= ctx.now()     # poses from the still arm only
        self.calls.append(("measure_arm_correction", frames))
        return self.measured_correction

    def set_arm_correction(self, correction):
        self.calls.append(("set_arm_correction", correction is not None))
        self.correction = correction

    def set_servo_goal_offset(self, offset):
        self.offset = offset

    def hold_target(self, point):
        self.held = point

    def visual_servo(self, ctx, stopping_distance, timeout, desired_orientation, feedback):
        self.calls.append(("visual_servo", desired_orientation is not None))
        self.servo_goals.append((np.array(self.offset), stopping_distance))
        kind = self._next(self.servo)
        if kind == "SLOW":                          # long enough for a preemption to arrive
            for _ in range(2000):
                if ctx.preempt_requested():
                    return ServoOutcome(ServoStatus.PREEMPTED, "PREEMPTED", "cancelled", 0.05, 1.0)
                time.sleep(0.001)
            kind = "SUCCESS"
        feedback(0.02)
        codes = {"SUCCESS": ServoStatus.SUCCESS, "MARKER_LOST": ServoStatus.MARKER_LOST,
                 "KINEMATIC_LIMIT": ServoStatus.KINEMATIC_LIMIT, "TIMEOUT": ServoStatus.SERVO_TIMEOUT}
        error = 0.006 if kind == "SUCCESS" else 0.05
        return ServoOutcome(codes[kind], kind, kind.lower(), error, 1.5)

    def measured_error(self):
        return 0.081

    def move_hand_to(self, position, ctx):
        self.calls.append(("move_hand_to", tuple(np.round(position, 3))))
        self.hand = np.array(position, float)
        return MotionOutcome(True, "")

    def move_hand_relative(self, offset, ctx):
        self.calls.append(("move_hand_relative", tuple(np.round(offset, 3))))
        if self._next(self.moves) != "ok":
            return MotionOutcome(False, "no IK 83% along the move")
        self.hand = self.hand + offset
        if offset[2] > 0.0 and self.holding and self.after_lift:
            self.after_lift.pop(0)()
        if self.holding and self.carries:     # the grasped one of them, whichever it is
            self.obj = self.obj + offset
            self.others = [(np.asarray(p, float) + offset, pans) for p, pans in self.others]
        return MotionOutcome(True, "")

    def set_fingers(self, closure, ctx):
        self.calls.append(("set_fingers", closure))
        if closure == 0.0:
            if self.holding and self.carries:     # released lower_gap up: it drops back
                self.obj[2] = self.grasped_z
                self.others = [(np.r_[np.asarray(p, float)[:2], z], pans) for (p, pans), z
                               in zip(self.others, self.others_z)]
            self.holding = False
            return MotionOutcome(True, "", (0.0, 0.0, 0.0))
        out = MotionOutcome(True, "", tuple(self._next(self.closures)))
        if not self.holding:
            self.grasped_z = float(self.obj[2])
            self.others_z = [float(np.asarray(p, float)[2]) for p, _ in self.others]
        self.holding = min(out.positions) < 95.0
        if self.after_close:
            self.after_close.pop(0)()
        return out

    def go_to_named_pose(self, name, ctx):
        self.calls.append(("go_to_named_pose", name))
        return MotionOutcome(self.rest_ok, "" if self.rest_ok else "goal missed by 0.115 rad")

    def choose_standing_pose(self, target, object_class, ctx):
        self.calls.append(("choose_standing_pose", tuple(np.round(target, 3)), object_class))
        return self._next(self.standing)

    def move_base(self, goal, ctx):
        ctx.check_preempt()
        self.calls.append(("move_base", tuple(np.round(goal, 3))))
        kind = self._next(self.base_moves)
        if kind == "fail":
            return MotionOutcome(False, "move_base is not running")
        x, y, yaw = (v / 2 for v in goal) if kind == "short" else goal
        c, s = np.cos(yaw), np.sin(yaw)            # the object in the new base_link
        d = self.obj - [x, y, 0.0]
        self.obj = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        return MotionOutcome(kind == "ok", "" if kind == "ok" else "stopped: bumped the table",
                             (x, y, yaw))

    def stop_arm(self):
        self.calls.append(("stop_arm",))

    def names(self):
        return [c[0] for c in self.calls]


def run(robot, clock, object_class="bottle", fixed_base=False, **config):
    cfg = GraspConfig(**config).validate()
    sm = build_grasp_machine(robot, cfg, clock=clock.now, sleep=clock.sleep)
    states = []
    sm.set_transition_callback(lambda a, o, b, ud: states.append(b))
    ud = new_userdata(object_class, fixed_base)
    outcome = sm.execute(ud)
    code, message = result_code(outcome, ud)
    return code, message, ud, states


@pytest.fixture
def clock():
    return FakeClock()


def test_happy_path_follows_algorithm_1(clock):
    robot = FakeRobot(clock)
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states == ["START_LOCALIZER", "SWEEP_HEAD", "TURN_HEAD_TO_OBJECT", "MOVE_TO_PREGRASP",
                      "CHECK_TAGS", "VISUAL_SERVO", "CLOSE_GRIPPER", "LIFT_AND_LOWER",
                      "OPEN_GRIPPER", "RETREAT", "GO_TO_RESTING", "succeeded"]
    assert ud["recoveries"] == []
    assert ud["final_error"] == pytest.approx(0.006)
    # the head swept every pan with the map on, and the map was off before the arm moved
    sweep = robot.calls[:robot.names().index("stop_mapping")]
    pans = [c[1] for c in sweep if c[0] == "turn_head"]
    # the head starts at 0: the sweep begins at its nearer end
    assert pans == [round(p, 3) for p in sorted(GraspConfig().sweep_pans, reverse=True)]
    assert robot.names().index("stop_mapping") < robot.names().index("move_to_pregrasp")
    # servo goals: first on the approach line before the grasp point (the grasp pose's z is
    # base z here), then the grasp point, g moved by the grasp pose's offset; rotation servoed
    (first, tol1), (second, tol2) = robot.servo_goals
    cfg = GraspConfig()
    np.testing.assert_allclose(first, [0.03, 0.0, -cfg.align_distance], atol=1e-3)
    # the last goal approach_overshoot beyond the grasp point along the approach: the servo
    # stops within stopping_distance of it on the way in
    assert cfg.approach_overshoot > 0.001
    np.testing.assert_allclose(second, [0.03, 0.0, cfg.approach_overshoot], atol=1e-4)
    assert (tol1, tol2) == (cfg.align_tolerance, cfg.stopping_distance)
    np.testing.assert_allclose(robot.offset, [0.03, 0.0, 0.0], atol=1e-3)
    assert ("visual_servo", True) in robot.calls
    assert ud["servo_time"] == pytest.approx(3.0)
    np.testing.assert_allclose(robot.held, G)       # tracking off: g from before the arm moved
    lifts = [c[1] for c in robot.calls if c[0] == "move_hand_relative"]
    cfg = GraspConfig()
    assert lifts[0][2] == pytest.approx(cfg.lift_height)
    assert lifts[1][2] == pytest.approx(-(cfg.lift_height - cfg.lower_gap))
    assert robot.calls[-1] == ("go_to_named_pose", "resting")
    assert lifts[-1][2] == pytest.approx(GraspConfig().rest_clearance)   # up before resting


def test_a_verified_grasp_that_stops_short_of_rest_succeeds_and_says_so(clock):
    robot = FakeRobot(clock)
    robot.rest_ok = False
    code, message, _, _ = run(robot, clock)
    assert code == gs.SUCCESS
    assert "stopped short of 'resting'" in message and "0.115 rad" in message


def test_unknown_class_answers_at_once(clock):
    robot = FakeRobot(clock)
    code, message, _, states = run(robot, clock, object_class="banana")
    assert code == gs.UNKNOWN_CLASS
    assert "banana" in message and "bottle" in message
    assert states == ["START_LOCALIZER", "unknown_class"]
    assert robot.calls == []


def test_absent_object_answers_not_detected_after_the_whole_sweep(clock):
    robot = FakeRobot(clock, seen_at=(5.0,))
    code, message, _, states = run(robot, clock)
    assert code == gs.NOT_DETECTED, message
    assert states[-1] == "not_detected"
    cfg = GraspConfig()
    assert sum(1 for c in robot.calls if c[0] == "turn_head") == \
        len(cfg.sweep_pans) + len(cfg.search_pans)
    assert not robot.mapping
    assert "move_to_pregrasp" not in robot.names()


def test_tags_out_of_view_recovered_by_re_aiming_the_head(clock):
    robot = FakeRobot(clock, hand_visible=(False, True))
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert len(ud["recoveries"]) == 1 and "re-aim" in ud["recoveries"][0]
    assert robot.names().count("move_to_pregrasp") == 1


def test_tags_never_visible_tries_each_candidate_then_marker_lost(clock):
    robot = FakeRobot(clock, hand_visible=(False,))
    code, message, ud, _ = run(robot, clock, max_candidates=3, max_reaims=2)
    assert code == gs.MARKER_LOST, message            # not NO_PREGRASP: say what went wrong
    excludes = [c[1] for c in robot.calls if c[0] == "move_to_pregrasp"]
    assert [len(e) for e in excludes] == [0, 1, 2]    # each retry excludes the tried approaches
    assert sum("re-aim" in r for r in ud["recoveries"]) == 2
    # each candidate, and the hand shown once at the tag_view pose (no correction came of it)
    assert sum("next pregrasp candidate" in r for r in ud["recoveries"]) == 4
    assert ("go_to_named_pose", "tag_view") in robot.calls
    assert "visual_servo" not in robot.names()
    robot = FakeRobot(clock, hand_visible=(False,))
    code, message, ud, states = run(robot, clock, max_candidates=3, max_reaims=2,
                                    tag_view_pose="")
    assert code == gs.MARKER_LOST and "go_to_named_pose" not in robot.names()
    assert sum("next pregrasp candidate" in r for r in ud["recoveries"]) == 3


def test_tags_out_of_view_are_shown_at_the_tag_view_pose_and_the_arm_corrected(clock):
    """A large mount error: no pregrasp shows the tags. The hand goes to tag_view, the tags
    seen there give the correction, and the candidates are planned again for the corrected
    arm (the tried one is open again); once only."""
    c = np.eye(4)
    c[:3, 3] = [-0.10, 0.0, 0.0]
    robot = FakeRobot(clock, hand_visible=(False, False, False, False, True))
    robot.measured_correction, robot.model_error = c, 0.10
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    names = robot.names()
    show = names.index("go_to_named_pose")
    assert robot.calls[show] == ("go_to_named_pose", "tag_view")
    assert robot.calls[show - 1][0] == "move_hand_relative"      # raised first
    assert robot.calls[show - 1][1][2] == pytest.approx(GraspConfig().rest_clearance)
    assert names.index("set_arm_correction", 1) > show and robot.correction is c
    excludes = [x[1] for x in robot.calls if x[0] == "move_to_pregrasp"]
    assert [len(e) for e in excludes] == [0, 0]                 # open again after the correction
    assert states.count("SHOW_TAGS") == 1 and "arm corrected" in ud["recoveries"][-1]
    assert ud["tags_shown"] and ud["corrected"]
    # tags seen at the pregrasp, or the open-loop baseline: SHOW_TAGS passes straight on
    for config in ({}, {"visual_feedback": False}):
        robot = FakeRobot(clock, servo=("KINEMATIC_LIMIT", "SUCCESS"))
        code, message, ud, states = run(robot, clock, **config)
        assert "go_to_named_pose" not in robot.names()[:-1], config   # only the rest at the end


def test_a_pregrasp_trajectory_stopping_short_shows_the_tags_before_the_next_candidate(clock):
    """camera_error's 8 cm arm error: the path planned for the model ran the real arm into the
    scene before any tag view. The hand is shown at tag_view; the correction measured there
    opens the candidates again, planned for the corrected arm; once per request."""
    c = np.eye(4)
    c[:3, 3] = [-0.08, 0.0, 0.0]
    robot = FakeRobot(clock, plan=("exec_fail", "ok"))
    robot.measured_correction, robot.model_error = c, 0.08
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states[states.index("MOVE_TO_PREGRASP") + 1] == "SHOW_TAGS"
    assert ("go_to_named_pose", "tag_view") in robot.calls and robot.correction is c
    excludes = [x[1] for x in robot.calls if x[0] == "move_to_pregrasp"]
    assert [len(e) for e in excludes] == [0, 0]                 # open again after the correction
    assert "stopped short" in ud["recoveries"][-1] and "arm corrected" in ud["recoveries"][-1]
    # a model that agrees with the tags: shown once, the failed approach stays excluded
    robot = FakeRobot(clock, plan=("exec_fail", "exec_fail", "ok"))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("SHOW_TAGS") == 1
    excludes = [x[1] for x in robot.calls if x[0] == "move_to_pregrasp"]
    assert [len(e) for e in excludes] == [0, 1, 2]
    # no online correction (or a planning failure, not a stopped trajectory): straight on
    for plan, config in ((("exec_fail", "ok"), {"online_correction": False}),
                         (("plan_fail", "ok"), {})):
        robot = FakeRobot(clock, plan=plan)
        code, message, ud, states = run(robot, clock, **config)
        assert code == gs.SUCCESS, message
        assert "SHOW_TAGS" not in states[:states.index("CHECK_TAGS")], (plan, config)
        assert ("go_to_named_pose", "tag_view") not in robot.calls


def test_servo_at_a_kinematic_limit_backs_off_and_takes_the_next_candidate(clock):
    robot = FakeRobot(clock, servo=("KINEMATIC_LIMIT", "SUCCESS"))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("MOVE_TO_PREGRASP") == 2 and "BACK_OFF" in states
    assert len(ud["recoveries"]) == 1 and "KINEMATIC_LIMIT" in ud["recoveries"][0]
    back = [c[1] for c in robot.calls if c[0] == "move_hand_relative"][0]
    assert back[2] == pytest.approx(-GraspConfig().back_off)    # along -approach (z here)
    assert ud["servo_time"] == pytest.approx(4.5)     # failed first stage + both of the retry


def test_servo_limits_on_every_candidate_end_kinematic_limit(clock):
    robot = FakeRobot(clock, servo=("KINEMATIC_LIMIT",))
    code, message, ud, _ = run(robot, clock, max_candidates=2)
    assert code == gs.KINEMATIC_LIMIT, message
    assert robot.names().count("visual_servo") == 2


def test_marker_lost_while_servoing_re_checks_the_tags(clock):
    robot = FakeRobot(clock, servo=("MARKER_LOST", "SUCCESS"))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("CHECK_TAGS") == 2 and states.count("VISUAL_SERVO") == 2


def test_planning_failure_moves_on_to_the_next_candidate(clock):
    robot = FakeRobot(clock, plan=("plan_fail", "ok"))
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert len(ud["recoveries"]) == 1 and "RRT-Connect" in ud["recoveries"][0]


def test_no_pregrasp_at_all(clock):
    robot = FakeRobot(clock, plan=("none",))
    code, message, ud, states = run(robot, clock)
    assert code == gs.NO_PREGRASP and "qualifies" in message
    assert states.count("REPOSITION_BASE") == 1 == ud["repositions"]   # max_repositions: 1


def test_no_pregrasp_here_moves_the_base_and_measures_again(clock):
    robot = FakeRobot(clock, plan=("none", "ok"))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states[:7] == ["START_LOCALIZER", "SWEEP_HEAD", "TURN_HEAD_TO_OBJECT",
                          "MOVE_TO_PREGRASP", "REPOSITION_BASE", "SWEEP_HEAD",
                          "TURN_HEAD_TO_OBJECT"]
    names = robot.names()
    choose = names.index("choose_standing_pose")
    assert robot.calls[choose][1] == tuple(np.round(G, 3))    # for g as measured for the plan
    # the localizer restarted around the move (its votes were in the old base_link), the map
    # rebuilt after it, and the plan made for g measured from the new pose
    assert names[choose + 1:choose + 4] == ["stop_localizer", "move_base", "start_localizer"]
    assert names[choose + 4] == "start_mapping"
    assert robot.calls[choose + 2] == ("move_base", (-0.15, 0.35, 0.1))
    plans = [i for i, n in enumerate(names) if n == "move_to_pregrasp"]
    assert len(plans) == 2 and plans[1] > choose
    assert np.allclose(ud["target"], robot.obj, atol=0.002)
    assert len(ud["recoveries"]) == 1 and "base moved by (-0.150 m, 0.350 m, 5.7 deg)" in \
        ud["recoveries"][0] and "40 qualifying" in ud["recoveries"][0]


@pytest.mark.parametrize("how", ["parameter", "request"])
def test_a_fixed_base_never_moves(clock, how):
    robot = FakeRobot(clock, plan=("none", "ok"))
    if how == "parameter":
        code, message, _, states = run(robot, clock, base_motion=False)
    else:
        code, message, _, states = run(robot, clock, fixed_base=True)
    assert code == gs.NO_PREGRASP and "REPOSITION_BASE" not in states
    assert "choose_standing_pose" not in robot.names() and "move_base" not in robot.names()


def test_no_better_standing_pose_ends_no_pregrasp_with_both_reasons(clock):
    robot = FakeRobot(clock, plan=("none", "ok"))
    robot.standing = [StandingPoseOutcome(None, "no table edge in the map")]
    code, message, _, states = run(robot, clock)
    assert code == gs.NO_PREGRASP and states[-2:] == ["REPOSITION_BASE", "no_pregrasp"]
    assert "qualifies" in message and "no table edge in the map" in message
    assert "move_base" not in robot.names()


def test_a_base_move_that_went_nowhere_ends_no_pregrasp(clock):
    robot = FakeRobot(clock, plan=("none", "ok"))
    robot.base_moves = ["fail"]
    code, message, _, states = run(robot, clock)
    assert code == gs.NO_PREGRASP and "move_base is not running" in message
    names = robot.names()
    assert names.index("start_localizer", names.index("move_base")) > names.index("move_base")
    assert states.count("SWEEP_HEAD") == 1


def test_a_short_base_move_still_measures_again_from_where_it_stopped(clock):
    robot = FakeRobot(clock, plan=("none", "ok"))
    robot.base_moves = ["short"]
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("SWEEP_HEAD") == 2 and "short: stopped: bumped" in ud["recoveries"][0]


def test_the_hand_goes_to_rest_before_the_base_moves_after_showing_the_tags(clock):
    """SHOW_TAGS left the hand up at tag_view: the state alone, with that userdata."""
    robot = FakeRobot(clock)
    cfg = GraspConfig().validate()
    ud = new_userdata("bottle")
    ud.update(target=G, tags_shown=True, no_pregrasp_message="no pregrasp qualifies")

    class Ctx:
        state_name = "REPOSITION_BASE"
        log = __import__("logging").getLogger("test")

        @staticmethod
        def check_preempt():
            pass
    assert gs.RepositionBase(robot, cfg).execute(ud, Ctx()) == "moved"
    names = robot.names()
    assert names.index("go_to_named_pose") < names.index("move_base")
    assert robot.calls[names.index("go_to_named_pose")] == ("go_to_named_pose", "resting")


def test_empty_fingers_retry_once_from_a_pregrasp(clock):
    robot = FakeRobot(clock, closures=((100.0, 99.0, 99.5), (60.0, 55.0, 55.0)))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert "OPEN_FOR_RETRY" in states and "RETRY_BACK_OFF" in states
    assert states.count("TURN_HEAD_TO_OBJECT") == 2           # g re-measured before the retry
    assert len(ud["recoveries"]) == 1 and "nothing" in ud["recoveries"][0]


def test_empty_fingers_twice_is_grasp_failed(clock):
    robot = FakeRobot(clock, closures=((100.0, 100.0, 100.0),))
    code, message, ud, _ = run(robot, clock, max_regrasps=1)
    assert code == gs.GRASP_FAILED, message
    assert robot.names().count("visual_servo") == 4   # two stages, twice


def test_object_dropped_in_the_lift_is_retried(clock):
    # closures: close (held), re-squeeze up (dropped), close again (held), re-squeeze (held)
    robot = FakeRobot(clock, closures=((60.0, 55.0, 55.0), (100.0, 99.0, 99.0),
                                       (60.0, 55.0, 55.0)))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("LIFT_AND_LOWER") == 2 and "dropped" in ud["recoveries"][0]


def lift_looks(robot):
    """The calls of LIFT_AND_LOWER from the first close to the lowering: (names, lifts)."""
    names = robot.names()
    start = names.index("set_fingers")
    return names[start:start + 12]


def test_a_held_object_that_rose_with_the_hand_is_verified_by_the_camera(clock, caplog):
    robot = FakeRobot(clock)
    with caplog.at_level("INFO"):
        code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS and not ud["recoveries"], message
    assert states.count("LIFT_AND_LOWER") == 1
    # a look before the lift (hand still, fingers closed), the lift, a look up there, the
    # re-squeeze: each look after the class announced again (the localizer measures afresh)
    assert lift_looks(robot)[:8] == [
        "set_fingers", "start_localizer", "observe_target", "move_hand_relative",
        "start_localizer", "observe_target", "set_fingers", "move_hand_relative"]
    assert "its g rose 60 mm while the hand rose 60 mm (30 mm needed): lifted" in caplog.text


def test_fingers_on_a_tipped_mug_but_the_object_on_the_table_is_no_success(clock):
    # the fingers stop short of empty_closure on a tipped mug's rim, yet nothing rises
    robot = FakeRobot(clock, closures=((60.0, 55.0, 55.0),))
    robot.carries = False
    code, message, ud, states = run(robot, clock, max_regrasps=0)
    assert code == gs.GRASP_FAILED, message
    assert "the object stayed on the table during the lift" in message
    assert "its g rose 0 mm while the hand rose 60 mm (30 mm needed)" in message
    assert "fingers closure 60/55/55" in message
    assert states[-2:] == ["LIFT_AND_LOWER", "grasp_failed"]
    # lowered before the reply, as after a drop
    assert robot.calls[-1] == ("move_hand_relative", (0.0, 0.0, -0.05))


def test_an_object_left_on_the_table_is_retried_and_then_grasped(clock):
    robot = FakeRobot(clock)
    robot.carries = False

    def carry_from_now_on():
        robot.carries = True
    robot.after_close = [lambda: None, lambda: None, carry_from_now_on]
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("LIFT_AND_LOWER") == 2 and "OPEN_FOR_RETRY" in states
    assert "stayed on the table" in ud["recoveries"][0]
    assert "after 1 recoveries" in message


def test_an_object_that_rose_too_little_is_not_lifted(clock):
    # it slipped down the fingers to the table: rose 20 mm of the hand's 60 (30 mm needed)
    robot = FakeRobot(clock)
    robot.after_lift = [lambda: robot.move_object(robot.obj - [0.0, 0.0, 0.04], robot.seen_at)]
    code, message, ud, states = run(robot, clock, max_regrasps=0)
    assert code == gs.GRASP_FAILED and "rose 20 mm while the hand rose 60 mm" in message, \
        message


def test_an_object_unseen_after_the_lift_leaves_the_decision_to_the_fingers(clock, caplog):
    robot = FakeRobot(clock)
    robot.carries = False       # would fail the check, were the object in view
    robot.after_lift = [lambda: robot.move_object(robot.obj, ())]
    with caplog.at_level("INFO"):
        code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS and not ud["recoveries"], message
    assert "not seen after the lift (the hand may hide it): the fingers decide" in caplog.text
    # and the fingers still catch an empty hand
    robot = FakeRobot(clock, closures=((60.0, 55.0, 55.0), (100.0, 99.0, 99.0)))
    robot.after_lift = [lambda: robot.move_object(robot.obj, ())]
    code, message, ud, states = run(robot, clock, max_regrasps=0)
    assert code == gs.GRASP_FAILED and "object dropped during the lift" in message, message


def test_no_view_before_the_lift_compares_with_the_approach_g(clock, caplog):
    robot = FakeRobot(clock)
    robot.carries = False
    robot.after_close = [lambda: robot.move_object(robot.obj, ())]
    robot.after_lift = [lambda: robot.move_object(robot.obj, (0.2, -0.3))]
    with caplog.at_level("INFO"):
        code, message, ud, states = run(robot, clock, max_regrasps=0)
    assert code == gs.GRASP_FAILED and "stayed on the table" in message, message
    assert "no fresh view before the lift" in caplog.text


def test_the_lift_check_can_be_turned_off(clock):
    robot = FakeRobot(clock)
    robot.carries = False
    code, message, ud, states = run(robot, clock, lift_check=False)
    assert code == gs.SUCCESS, message                # the fingers alone: the old behaviour
    assert "observe_target" not in lift_looks(robot)


@pytest.mark.parametrize("key, value", [("lift_check_frames", 0), ("lift_check_timeout", 0.0),
                                        ("lift_check_radius", 0.5), ("lift_rise_fraction", 0.0),
                                        ("lift_rise_fraction", 1.5),
                                        ("approach_overshoot", -0.001),
                                        ("approach_overshoot", 0.006)])
def test_lift_check_parameters_are_validated(key, value):
    with pytest.raises(ValueError, match=key):
        GraspConfig(**{key: value}).validate()


def test_clutter_the_object_nearest_to_the_robot_is_grasped(clock):
    # G is 0.61 m from base_link's origin; another bottle 0.76 m away seen at every pan, and a
    # nearer false box seen once (a flicker)
    robot = FakeRobot(clock)
    robot.others = [((0.75, 0.10, 0.82), (-0.6, -0.2, 0.2)), ((0.35, -0.25, 0.82), (-0.9,))]
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert ud["objects_seen"] == 3
    np.testing.assert_allclose(ud["target"], G, atol=0.002)
    # a real nearer one is chosen instead, and re-measured, not mixed with G
    robot = FakeRobot(clock)
    near = np.array([0.45, -0.05, 0.82])
    robot.others = [(near, (-0.6, -0.2, 0.2))]
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    np.testing.assert_allclose(ud["target"], near, atol=1e-9)
    np.testing.assert_allclose(gs.object_position(ud), near + [0.03, 0.0, 0.0])   # grasp point


def test_clutter_the_localizers_final_choice_is_grasped_not_an_earlier_nearer_one(clock):
    # the localizer chose a nearer object at the first pan (seen 3 times: steady), then dropped
    # it (most views called it another class) and published only G: G is grasped
    robot = FakeRobot(clock)
    robot.pan = -0.6                          # the sweep starts there
    dropped = (0.40, -0.30, 0.82)
    robot.others = [(dropped, (-0.6,))] * 3
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert ud["objects_seen"] == 2
    np.testing.assert_allclose(ud["target"], G, atol=0.002)


def test_an_object_beyond_the_sweep_is_searched_for_further_out(clock):
    """A wide table: the object is seen only at the head's far left. The sweep finds nothing,
    the search pans go on from the nearer end and stop at the first one that sees it."""
    robot = FakeRobot(clock, seen_at=(1.0,))            # in view from pan 0.6 on (the fake: 0.45)
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    pans = [c[1] for c in robot.calls if c[0] == "turn_head"]
    assert pans[:3] == [0.2, -0.2, -0.6]              # the sweep
    assert pans[3:5] == [-1.0, 0.6]                   # the search, nearest end first, to the
    mapping = [c[0] for c in robot.calls if c[0] in ("start_mapping", "stop_mapping",
                                                     "turn_head")]                # first sight
    assert mapping[0] == "start_mapping" and mapping[6] == "stop_mapping"   # map on throughout
    assert pans[5] != 1.0


def test_not_detected_after_the_search_names_every_pan(clock):
    robot = FakeRobot(clock, seen_at=())
    code, message, _, _ = run(robot, clock)
    assert code == gs.NOT_DETECTED
    assert "+1.00" in message and "-1.00" in message and "-0.60" in message
    assert len([c for c in robot.calls if c[0] == "turn_head"]) == 6
    robot = FakeRobot(clock, seen_at=())
    code, message, _, _ = run(robot, clock, search_pans=())
    assert code == gs.NOT_DETECTED and "+1.00" not in message
    assert len([c for c in robot.calls if c[0] == "turn_head"]) == 3


def test_the_sweep_starts_at_the_end_nearer_the_head():
    assert gs.sweep_order((-0.6, -0.2, 0.2), 0.0) == [0.2, -0.2, -0.6]
    assert gs.sweep_order((0.2, -0.6, -0.2), -0.4) == [-0.6, -0.2, 0.2]
    assert gs.sweep_order((-0.6, -0.2, 0.2), None) == [-0.6, -0.2, 0.2]


def test_chosen_object_is_the_last_detections_when_steady():
    pts = [[0.40, -0.30, 0.8], [0.40, -0.30, 0.8], G, G]
    objects = gs.group_objects(pts, 0.06)
    assert gs.chosen_object(objects, np.array(G), 2).point[0] == pytest.approx(G[0])
    assert gs.chosen_object(objects, None, 2).point[0] == pytest.approx(0.40)   # nearest
    # a last detection seen once is no choice to follow: the nearest steady one
    objects = gs.group_objects(pts[:2] + [G], 0.06)
    assert gs.chosen_object(objects, np.array(G), 2).point[0] == pytest.approx(0.40)


def test_the_hand_model_error_is_measured_at_the_tags_and_a_drift_warned(clock, caplog):
    robot = FakeRobot(clock)
    with caplog.at_level("INFO"):
        code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert ud["hand_model_error"] == pytest.approx(0.003)
    assert "3.0 mm from the arm model's hand" in caplog.text
    assert "mount has moved" not in caplog.text
    robot = FakeRobot(clock)
    robot.model_error = 0.08                      # the arm mount 8 cm off: servoing still works
    caplog.clear()
    with caplog.at_level("INFO"):
        code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    warned = [r for r in caplog.records if r.levelname == "WARNING" and "80.0 mm" in r.message]
    assert warned and "mount has moved since calibration" in warned[0].message
    robot = FakeRobot(clock)
    robot.model_error = float("nan")              # unknown (no camera transform): no claim
    caplog.clear()
    with caplog.at_level("INFO"):
        code, _, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS and "arm model's hand" not in caplog.text
    with pytest.raises(ValueError, match="calibration_warning"):
        GraspConfig(calibration_warning=0.0).validate()


def test_the_online_correction_is_applied_within_its_limits_for_the_episode(clock, caplog):
    c = np.eye(4)
    c[:3, 3] = [0.10, 0.0, 0.0]                  # the arm 10 cm further forward than modelled
    robot = FakeRobot(clock)
    robot.measured_correction, robot.model_error = c, 0.10
    with caplog.at_level("INFO"):
        code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    names = robot.names()
    # dropped at the start of the request, measured and applied at CHECK_TAGS, before the servo
    assert robot.calls[0] == ("set_arm_correction", False)
    assert names.index("measure_arm_correction") < names.index("visual_servo")
    assert ("set_arm_correction", True) in robot.calls and robot.correction is c
    assert ud["arm_correction"]["applied"] is True
    np.testing.assert_allclose(ud["arm_correction"]["pose"], [0.10, 0, 0, 0, 0, 0], atol=1e-12)
    assert "online arm correction 100.0 mm, 0.00 deg applied" in caplog.text
    # a correction beyond the limits (a flipped tag pose) is reported, not applied
    for limit, big in (("max_correction", [0.30, 0.0, 0.0, 0.0, 0.0, 0.0]),
                       ("max_correction_angle", [0.0, 0.0, 0.0, 0.0, 0.0, 0.6])):
        robot = FakeRobot(clock)
        robot.measured_correction, robot.model_error = matrix_from_pose6(big), 0.30
        caplog.clear()
        with caplog.at_level("INFO"):
            code, message, ud, _ = run(robot, clock)
        assert code == gs.SUCCESS, message
        assert robot.correction is None and ud["arm_correction"]["applied"] is False
        assert "not applied: beyond" in caplog.text and limit in caplog.text
    # one the model already agrees with (the tags' noise: 3 mm, 0.3 deg) is not applied either
    robot = FakeRobot(clock)
    robot.measured_correction = matrix_from_pose6([0.003, 0.0, 0.0, 0.0, 0.0, 0.005])
    caplog.clear()
    with caplog.at_level("INFO"):
        code, _, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS and robot.correction is None
    assert ud["arm_correction"]["why"] == "not needed" and "not needed" in caplog.text
    # no tag pose: nothing applied, said so
    robot = FakeRobot(clock)
    caplog.clear()
    with caplog.at_level("INFO"):
        code, _, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS and robot.correction is None and ud["arm_correction"] is None
    assert "no tag pose for the online arm correction" in caplog.text
    # the open-loop baseline and online_correction: false never measure one
    for config in ({"visual_feedback": False}, {"online_correction": False}):
        robot = FakeRobot(clock)
        robot.measured_correction = c
        code, message, ud, _ = run(robot, clock, **config)
        assert "measure_arm_correction" not in robot.names() and robot.correction is None
    for bad in ({"max_correction": 0.0}, {"max_correction_angle": 2.0},
                {"correction_frames": 0}, {"min_correction": 0.2},
                {"min_correction_angle": -0.1}):
        with pytest.raises(ValueError, match=list(bad)[0]):
            GraspConfig(**bad).validate()


def test_group_objects_and_nearest():
    pts = [G, G + [0.01, 0.0, 0.0], [0.45, 0.2, 0.8], G + [0.0, 0.02, 0.0], [0.3, 0.0, 0.8]]
    objects = gs.group_objects(pts, 0.06)
    assert [o.count for o in objects] == [3, 1, 1]
    assert gs.nearest_object(objects, 2).count == 3         # single sightings are flickers
    assert gs.nearest_object(objects, 1).point[0] == pytest.approx(0.3)
    assert gs.nearest_object(gs.group_objects([G], 0.06), 2).count == 1   # all there is


def test_object_moved_by_a_failed_close_is_found_by_a_re_sweep_and_grasped(clock):
    robot = FakeRobot(clock, closures=((100.0, 99.0, 99.5), (60.0, 55.0, 55.0)))
    moved = G + [0.05, 0.25, 0.0]                  # pushed to the left, out of the aimed view
    robot.after_close = [lambda: robot.move_object(moved, (0.2,))]
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert states.count("RESWEEP") == 1 and states.count("SWEEP_HEAD") == 1
    i = states.index("RESWEEP")
    assert states[i - 1] == "TURN_HEAD_TO_OBJECT" and states[i + 1] == "TURN_HEAD_TO_OBJECT"
    np.testing.assert_allclose(ud["target"], moved, atol=1e-9)
    np.testing.assert_allclose(gs.object_position(ud), moved + [0.03, 0.0, 0.0])
    assert any("re-sweep the table" in r for r in ud["recoveries"])
    names = robot.names()
    # the map cleared and rebuilt; the arm out of the view and the localizer restarted first
    assert names.count("start_mapping") == 2
    second = len(names) - 1 - names[::-1].index("start_mapping")
    before = names[:second]
    assert before[-3:] == ["go_to_named_pose", "stop_localizer", "start_localizer"]
    assert names.count("move_to_pregrasp") == 2
    assert ud["excluded"] and len(ud["excluded"]) == 1      # every approach allowed again


def test_object_dropped_in_the_lift_and_rolled_away_is_found_by_a_re_sweep(clock):
    robot = FakeRobot(clock, closures=((60.0, 55.0, 55.0), (100.0, 99.0, 99.0),
                                       (60.0, 55.0, 55.0)))
    moved = G + [0.1, -0.2, 0.0]
    robot.after_close = [lambda: None, lambda: robot.move_object(moved, (-0.6,))]
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    assert "RESWEEP" in states and "dropped" in ud["recoveries"][0]
    np.testing.assert_allclose(ud["target"], moved, atol=1e-9)


def test_object_gone_after_a_failed_grasp_re_sweeps_then_grasp_failed_saying_so(clock):
    robot = FakeRobot(clock, closures=((100.0, 100.0, 100.0),))
    robot.after_close = [lambda: robot.move_object(G, ())]   # flung off the table
    code, message, ud, states = run(robot, clock)
    assert code == gs.GRASP_FAILED, message
    assert states[-2:] == ["RESWEEP", "grasp_failed"]
    assert "closed on nothing" in message and "re-sweep of the table" in message
    assert "found no 'bottle'" in message
    assert robot.names().count("start_mapping") == 2 and not robot.mapping
    assert robot.names().count("move_to_pregrasp") == 1


def test_object_gone_without_re_sweeps_left_is_grasp_failed(clock):
    robot = FakeRobot(clock, closures=((100.0, 100.0, 100.0),))
    robot.after_close = [lambda: robot.move_object(G, ())]
    code, message, ud, states = run(robot, clock, max_resweeps=0)
    assert code == gs.GRASP_FAILED and "no re-sweep is left" in message, message
    assert "RESWEEP" not in states


def test_a_retry_with_the_object_still_in_place_does_not_re_sweep(clock):
    robot = FakeRobot(clock, closures=((100.0, 99.0, 99.5), (60.0, 55.0, 55.0)))
    robot.after_close = [lambda: robot.move_object(G + [0.03, 0.0, 0.0], robot.seen_at)]
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS and "RESWEEP" not in states, message
    np.testing.assert_allclose(ud["target"], G + [0.03, 0.0, 0.0])


def test_a_lift_stopped_by_the_arm_is_halved_and_lowered_by_what_it_rose(clock):
    robot = FakeRobot(clock, moves=("fail", "ok"))
    code, message, ud, states = run(robot, clock)
    assert code == gs.SUCCESS, message
    cfg = GraspConfig()
    lifts = [c[1][2] for c in robot.calls if c[0] == "move_hand_relative"]
    assert lifts[:3] == pytest.approx([cfg.lift_height, cfg.lift_height / 2,
                                       -(cfg.lift_height / 2 - cfg.lower_gap)])


def test_a_lift_that_cannot_start_aborts_with_the_reason(clock):
    robot = FakeRobot(clock, moves=("fail",))
    code, message, ud, states = run(robot, clock)
    assert code == gs.ABORTED and "lift: no IK" in message, message
    assert states[-2:] == ["LIFT_AND_LOWER", "aborted"]


def test_open_loop_baseline_goes_to_the_believed_grasp_point(clock):
    robot = FakeRobot(clock)
    code, message, ud, states = run(robot, clock, visual_feedback=False)
    assert code == gs.SUCCESS, message
    assert "VISUAL_SERVO" not in states and "OPEN_LOOP_APPROACH" in states
    target = [c[1] for c in robot.calls if c[0] == "move_hand_to"][0]
    np.testing.assert_allclose(target, G + [0.03, 0.0, 0.0], atol=1e-3)
    assert ud["final_error"] == pytest.approx(0.081)            # camera-measured, reported
    assert ud["servo_time"] == 0.0


def test_target_tracking_servos_on_the_live_g(clock):
    robot = FakeRobot(clock)
    code, _, _, _ = run(robot, clock, target_tracking=True)
    assert code == gs.SUCCESS and robot.held is None


def test_translation_only_servo_when_rotation_is_off(clock):
    robot = FakeRobot(clock)
    run(robot, clock, use_rotation=False)
    assert ("visual_servo", False) in robot.calls


def test_preemption_during_the_servo_ends_preempted(clock):
    robot = FakeRobot(clock, servo=("SLOW",))
    cfg = GraspConfig()
    sm = build_grasp_machine(robot, cfg, clock=clock.now, sleep=clock.sleep)
    states = []
    sm.set_transition_callback(lambda a, o, b, ud: states.append(b))
    ud = new_userdata("bottle")
    result = {}
    worker = threading.Thread(target=lambda: result.update(outcome=sm.execute(ud)))
    worker.start()
    deadline = time.monotonic() + 10.0
    while "VISUAL_SERVO" not in states and time.monotonic() < deadline:
        time.sleep(0.001)
    sm.request_preempt()
    worker.join(10.0)
    assert result["outcome"] == "preempted"
    assert result_code(result["outcome"], ud)[0] == gs.PREEMPTED
    assert "CLOSE_GRIPPER" not in states


def test_config_rejects_bad_values_naming_the_key():
    with pytest.raises(ValueError, match="lift_height"):
        GraspConfig(lift_height=0.5).validate()
    for bad in (dict(max_resweeps=6), dict(object_separation=0.0),
                dict(min_object_detections=0)):
        with pytest.raises(ValueError, match=list(bad)[0]):
            GraspConfig(**bad).validate()
    with pytest.raises(ValueError, match="unknown parameter.*lift_heigth"):
        fill_dataclass(GraspConfig, {"lift_heigth": 0.05})
    with pytest.raises(ValueError, match="max_candidates: expected an integer"):
        fill_dataclass(GraspConfig, {"max_candidates": "four"})
    with pytest.raises(ValueError, match="state_timeouts.SWEEP"):
        fill_dataclass(GraspConfig, {"state_timeouts": {"SWEEP": 3.0}})
    cfg = fill_dataclass(GraspConfig, {"state_timeouts": {"SWEEP_HEAD": 3.0}})
    assert cfg.state_timeouts["SWEEP_HEAD"] == 3.0
    assert cfg.state_timeouts.get("BACK_OFF") == 60.0      # the others keep their defaults


def test_shipped_config_loads(pytestconfig):
    import yaml
    d = yaml.safe_load(open(pytestconfig.rootpath / "config" / "grasp.yaml"))
    node_keys = {"log_dir", "log_rate", "arm_speed_fraction", "action_timeout"}
    cfg = fill_dataclass(GraspConfig, {k: v for k, v in d.items() if k not in node_keys})
    assert cfg.visual_feedback and cfg.stopping_distance == 0.005


class TiltedGraspRobot(FakeRobot):
    """Grasps along an approach pitched down by `pitch` (rad; pi/2: top-down)."""

    def __init__(self, clock, pitch):
        super().__init__(clock)
        self.pitch = pitch

    def move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        out = super().move_to_pregrasp(target, object_class, exclude, ctx, feedback)
        if out.grasp_pose is not None:
            c, s = np.cos(self.pitch), np.sin(self.pitch)
            out.grasp_pose[:3, :3] = [[0.0, s, c], [1.0, 0.0, 0.0], [0.0, c, -s]]  # z: approach
        return out

    def visual_servo(self, ctx, stopping_distance, timeout, desired_orientation, feedback):
        out = super().visual_servo(ctx, stopping_distance, timeout, desired_orientation, feedback)
        if out.code == ServoStatus.SUCCESS:     # the servo ends at its goal: held g + offset
            self.hand = np.asarray(self.held, float) + self.offset
        return out


@pytest.mark.parametrize("pitch, raised", [(0.0, 0.07), (0.6, 0.07 - 0.1 * np.sin(0.6)),
                                           (np.pi / 2, None)])
def test_the_raise_before_resting_counts_what_the_retreat_rose(clock, pitch, raised):
    """The hand is raised to rest_clearance above the grasp before the move to rest: after a
    horizontal approach by rest_clearance less the lower_gap it was put back from; after an
    angled one the retreat (back along the approach) rose part of it; after a top-down one
    all of it, and no raise is made (issue 18)."""
    robot = TiltedGraspRobot(clock, pitch)
    # the fake hand ends at the servo goal: at the grasp point itself, not beyond it
    code, message, ud, states = run(robot, clock, approach_overshoot=0.0)
    assert code == gs.SUCCESS, message
    moves = [c[1] for c in robot.calls if c[0] == "move_hand_relative"]
    retreat = moves[2]                                   # lift, lower, retreat, (raise)
    np.testing.assert_allclose(retreat, -0.1 * np.asarray(ud["grasp_pose"])[:3, 2], atol=1e-3)
    if raised is None:
        assert len(moves) == 3
    else:
        assert len(moves) == 4 and moves[3][:2] == (0.0, 0.0)
        assert moves[3][2] == pytest.approx(raised, abs=1e-3)
    assert robot.calls[-1] == ("go_to_named_pose", "resting")
    hand_z = robot.believed_hand_position()[2]
    assert hand_z - ud["grasp_pose"][2, 3] >= GraspConfig().rest_clearance - 0.01


class EarlyPlanRobot(FakeRobot):
    """A robot with a non-blocking pregrasp request: start_move_to_pregrasp records the g it
    was started for; the handle's wait/cancel are recorded in order with the other calls."""

    def start_move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        self.calls.append(("start_move_to_pregrasp", tuple(np.round(target, 4))))
        robot = self

        class Handle(gs.PendingPregrasp):
            def wait(self, wait_ctx):
                robot.calls.append(("wait_pregrasp",))
                return robot.move_to_pregrasp(target, object_class, exclude, wait_ctx, feedback)

            def cancel(self):
                robot.calls.append(("cancel_pregrasp",))
        return Handle()


def test_the_pregrasp_is_planned_while_the_head_turns_to_the_object(clock):
    """The first request starts with the sweep's g before the head turns to the object (issue
    18); its grasp pose moves with the re-measured g, so the servo's goal is where the grasp
    was chosen on the object; nothing else is planned."""
    robot = EarlyPlanRobot(clock)
    code, message, ud, _ = run(robot, clock)
    assert code == gs.SUCCESS, message
    names = robot.names()
    start = names.index("start_move_to_pregrasp")
    turn_to_object = len(GraspConfig().sweep_pans)       # the turns after the sweep's pans
    assert start < [i for i, n in enumerate(names) if n == "turn_head"][turn_to_object]
    assert start < names.index("observe_target") < names.index("wait_pregrasp")
    assert names.count("move_to_pregrasp") == 1 and "cancel_pregrasp" not in names
    np.testing.assert_allclose(robot.calls[start][1], G + 0.001, atol=1e-4)  # the sweep's g
    np.testing.assert_allclose(ud["target"], G)                              # re-measured
    np.testing.assert_allclose(ud["grasp_pose"][:3, 3], G + [0.03, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(robot.servo_goals[-1][0],
                               [0.03, 0.0, GraspConfig().approach_overshoot], atol=1e-9)


def test_a_g_that_moved_more_than_replan_distance_is_planned_again(clock):
    robot = EarlyPlanRobot(clock)
    look = robot.observe_target

    def look_aside(ctx, frames, timeout, near=None, radius=np.inf):
        """The look at the object finds it 3 cm from the sweep's g."""
        seen = look(ctx, frames, timeout, near=near, radius=radius)
        return Observation(seen.point + [0.0, 0.03, 0.0], seen.count)
    robot.observe_target = look_aside
    code, message, ud, _ = run(robot, clock, replan_distance=0.02)
    assert code == gs.SUCCESS, message
    names = robot.names()
    assert names.index("cancel_pregrasp") < names.index("move_to_pregrasp")
    assert "wait_pregrasp" not in names and names.count("move_to_pregrasp") == 1
    np.testing.assert_allclose(ud["grasp_pose"][:3, 3], G + [0.03, 0.03, 0.0], atol=1e-9)


def test_the_early_request_is_cancelled_when_the_turn_is_preempted(clock):
    robot = EarlyPlanRobot(clock)
    cfg = GraspConfig().validate()
    sm = build_grasp_machine(robot, cfg, clock=clock.now, sleep=clock.sleep)
    turn = robot.turn_head

    def turn_then_cancel(pan, ctx):
        turn(pan, ctx)
        if "start_move_to_pregrasp" in robot.names():
            sm.request_preempt()
            ctx.check_preempt()
    robot.turn_head = turn_then_cancel
    outcome = sm.execute(new_userdata("bottle"))
    assert outcome == "preempted"
    assert "cancel_pregrasp" in robot.names()
    assert "wait_pregrasp" not in robot.names() and "move_to_pregrasp" not in robot.names()


@pytest.mark.parametrize("how", ["off", "retry"])
def test_no_early_request_when_off_or_on_a_retry_after_a_failed_grasp(clock, how):
    robot = EarlyPlanRobot(clock, closures=((100.0, 100.0, 100.0), (60.0, 55.0, 55.0)))
    code, message, ud, _ = run(robot, clock, plan_during_turn=(how != "off"))
    assert code == gs.SUCCESS, message
    starts = robot.names().count("start_move_to_pregrasp")
    assert starts == (0 if how == "off" else 1)       # the retry's look is not a first look
    assert robot.names().count("move_to_pregrasp") == 2
