"""The grasp pipeline as a state machine (ROS-free): the reference Algorithm 1 plus recoveries.

    START_LOCALIZER -> SWEEP_HEAD -> TURN_HEAD_TO_OBJECT -> MOVE_TO_PREGRASP -> CHECK_TAGS
    -> VISUAL_SERVO (or OPEN_LOOP_APPROACH, the reference's baseline) -> CLOSE_GRIPPER
    -> LIFT_AND_LOWER -> OPEN_GRIPPER -> RETREAT -> GO_TO_RESTING

Recoveries (each logged in userdata 'recoveries' and counted in the result):
  - wrist tags not seen at the pregrasp, or lost while servoing: re-aim the head (CHECK_TAGS
    tries the pans in `reaim_offsets` around the believed hand), then the next pregrasp
    candidate (BACK_OFF -> MOVE_TO_PREGRASP with the tried approaches excluded);
  - tags not in view at any pan and no online correction yet, or a pregrasp trajectory that
    stopped short of its goal before any correction (the real arm, far from its model, ran into
    the scene): SHOW_TAGS moves the hand to `tag_view_pose` to measure one, then the candidates
    are planned for the corrected arm;
  - the servo stuck at a joint limit / singularity, or out of time: the next candidate;
  - a path or its execution failing: the next candidate;
  - no pregrasp candidate qualifies from where the robot stands (out of reach, or so close that
    the wrist tags would leave the view): REPOSITION_BASE asks for a standing pose parallel to
    the perceived table edge with more qualifying candidates, moves the base there and the
    pipeline starts again at SWEEP_HEAD (map and object measured anew from there;
    `max_repositions` per request; never when `base_motion` is off or the request asks for a
    fixed base);
  - the grasp not verified (fingers closed on nothing, object dropped in the lift): open, back
    off, re-measure the object and retry from a pregrasp, `max_regrasps` times. A failed grasp
    may have moved the object (pushed, flung, dropped): when it is not seen where it was, RESWEEP
    takes the arm out of the view, restarts the localizer (its object choice too) and repeats the
    mapping sweep (the map cleared and rebuilt), so the object is found anywhere on the table
    (`max_resweeps` per request); only when that sweep finds nothing the request ends
    GRASP_FAILED, saying that the table was re-swept.
Clutter: the localizer publishes only the object it chose (the class's nearest to the robot, by
class vote over the views); the sweep's detections (base_link) are grouped into objects
(`object_separation`) and the one of the localizer's last detection (its final choice; the
nearest steady one when that was seen fewer than `min_object_detections` times) becomes g; later
re-measurements keep only detections of that object.
When a recovery runs out of candidates the result carries the code of the failure that started
it (e.g. MARKER_LOST), not NO_PREGRASP.
Online correction (visual servoing only): when CHECK_TAGS sees the tags, their hand pose against
the arm model's gives C (real arm = C x model, base_link); within `max_correction` /
`max_correction_angle` it holds for the rest of the episode: the planner plans the next
candidates for the corrected arm (visibility and collisions), the head re-aims at the corrected
hand, and Cartesian moves (lift, back-off, retreat) are turned into the model's. It is measured
again at every CHECK_TAGS and dropped at the next request.

The robot is reached only through the injected `robot` object (see `GraspRobot` for the calls
and their units); the ROS implementation is vs_grasping.nodes.grasp_robot.RosGraspRobot, the
tests use a fake. Frames: base_link (believed model) unless a name says camera; m, rad, s.
"""
import math
from dataclasses import dataclass, field, fields
from typing import Optional, Sequence

import numpy as np

from vs_grasping.executive.state_machine import Preempted, State, StateMachine
from vs_grasping.msg import PlanningStatus, ServoStatus
from vs_grasping.diagnostics import constant_names
from vs_grasping.params import fill_dataclass
from vs_grasping.robot.arm_calibration import correction_size, pose6_from_matrix
from vs_grasping.srv import GraspObjectResponse

# Result codes: the generated classes' constants are the one source (srv/GraspObject.srv here;
# PregraspOutcome.code is a msg/PlanningStatus code, ServoOutcome.code a msg/ServoStatus one);
# test/test_result_codes.py checks every name used against the files.
CODE_NAMES = constant_names(GraspObjectResponse)                # GraspObject code -> its name
SUCCESS = GraspObjectResponse.SUCCESS
UNKNOWN_CLASS = GraspObjectResponse.UNKNOWN_CLASS
NOT_DETECTED = GraspObjectResponse.NOT_DETECTED
NO_PREGRASP = GraspObjectResponse.NO_PREGRASP
PLANNING_FAILED = GraspObjectResponse.PLANNING_FAILED
MARKER_LOST = GraspObjectResponse.MARKER_LOST
SERVO_TIMEOUT = GraspObjectResponse.SERVO_TIMEOUT
KINEMATIC_LIMIT = GraspObjectResponse.KINEMATIC_LIMIT
GRASP_FAILED = GraspObjectResponse.GRASP_FAILED
BUSY = GraspObjectResponse.BUSY
PREEMPTED = GraspObjectResponse.PREEMPTED
ABORTED = GraspObjectResponse.ABORTED

# machine outcomes -> codes
OUTCOME_CODES = {"succeeded": SUCCESS, "unknown_class": UNKNOWN_CLASS,
                 "not_detected": NOT_DETECTED, "no_pregrasp": NO_PREGRASP,
                 "planning_failed": PLANNING_FAILED, "marker_lost": MARKER_LOST,
                 "servo_timeout": SERVO_TIMEOUT, "kinematic_limit": KINEMATIC_LIMIT,
                 "grasp_failed": GRASP_FAILED, "preempted": PREEMPTED, "aborted": ABORTED,
                 "recovery_exhausted": ABORTED}      # the code is the failure that began it


@dataclass
class StateTimeouts:
    """s per state; a state past its timeout ends the request with its failure code."""
    SWEEP_HEAD: float = 30.0
    TURN_HEAD_TO_OBJECT: float = 15.0
    MOVE_TO_PREGRASP: float = 90.0
    CHECK_TAGS: float = 20.0
    VISUAL_SERVO: float = 60.0
    OPEN_LOOP_APPROACH: float = 60.0
    CLOSE_GRIPPER: float = 20.0
    LIFT_AND_LOWER: float = 60.0
    OPEN_GRIPPER: float = 20.0
    RETREAT: float = 60.0
    GO_TO_RESTING: float = 90.0
    BACK_OFF: float = 60.0
    OPEN_FOR_RETRY: float = 20.0
    RETRY_BACK_OFF: float = 60.0
    RESWEEP: float = 120.0                # the arm to rest, then the sweep
    REPOSITION_BASE: float = 120.0        # the standing-pose choice and the base's move
    SHOW_TAGS: float = 90.0               # raise, the move to tag_view, the looks

    def get(self, state_name, default=None):
        return getattr(self, state_name) if state_name in self.names() else default

    def __getitem__(self, state_name):
        if state_name not in self.names():
            raise KeyError(state_name)
        return getattr(self, state_name)

    @classmethod
    def names(cls):
        return [f.name for f in fields(cls)]

    def validate(self):
        for k in self.names():
            v = getattr(self, k)
            if not 0.0 < float(v) <= 600.0:
                raise ValueError("state_timeouts.%s = %r: must be in (0, 600] s" % (k, v))
        return self


@dataclass
class GraspConfig:
    """Parameters of the pipeline (config/grasp.yaml documents each; units in the names).
    Filled from a dict by vs_grasping.params.fill_dataclass (unknown or mistyped keys refused
    by name; state_timeouts given in part keep the other states' defaults)."""
    sweep_pans: Sequence[float] = (-0.6, -0.2, 0.2)   # rad, head pans of the mapping sweep
    search_pans: Sequence[float] = (-1.0, 0.6, 1.0)   # rad, further pans looked at (mapping on)
                                          # only when the sweep saw none of the class: the rest
                                          # of a wide table, up to the first pan that sees one
    sweep_dwell: float = 0.5              # s at each pan (the map integrates depth meanwhile)
    head_settle: float = 0.3              # s after a head command before measuring
    observe_frames: int = 5               # detections averaged for g at the aimed pan
    observe_timeout: float = 2.0          # s to collect them
    head_pan_offset: float = -0.15        # rad, head aimed right of the object (wrist in view)
    plan_during_turn: bool = True         # the pregrasp request (planning, then the arm's move)
                                          # starts with the sweep's g while the head turns to
                                          # the object and g is measured again there
    replan_distance: float = 0.02         # m, a re-measured g this far from the sweep's cancels
                                          # that request and the pregrasp is planned again
    visual_feedback: bool = True          # False: the reference's open-loop baseline
    use_rotation: bool = True             # servo the hand orientation too (6-DoF PBVS)
    target_tracking: bool = False         # servo on the localizer's live g (it masks the hand);
                                          # False: on the g measured before the arm moved
    stopping_distance: float = 0.005      # m, servo success threshold |h - g|
    align_distance: float = 0.08          # m, first servo goal this far before the grasp point
                                          # on the approach line (0 = one straight run)
    align_tolerance: float = 0.01         # m, |h - g| that ends that first stage
    approach_overshoot: float = 0.004     # m, the last stage's goal lies this far beyond the
                                          # grasp point along the approach: the servo stops on
                                          # the way in, once within stopping_distance of its goal
    servo_timeout: float = 20.0           # s per servo run
    tag_timeout: float = 1.5              # s to see the wrist tags after a motion / re-aim
    reaim_offsets: Sequence[float] = (0.15, -0.15, 0.3)   # rad, pans tried around the hand
    max_candidates: int = 4               # pregrasp approaches tried per request
    max_reaims: int = 3                   # head re-aims per request
    max_regrasps: int = 1                 # retries after a grasp that was not verified
    max_resweeps: int = 1                 # table re-sweeps per request (object lost after one)
    object_separation: float = 0.06       # m, horizontal: sweep detections this close are one
                                          # object; re-measurements keep those this close to g
    min_object_detections: int = 2        # a sweep object seen fewer times is a flicker (unless
                                          # no object was seen more often)
    lift_height: float = 0.06             # m, lift of the verification
    lower_gap: float = 0.01               # m, put back this much above where it stood
    lift_hold: float = 0.3                # s held up before checking and lowering
    empty_closure: float = 95.0           # finger closure (0..100) reached by all fingers = empty
    lift_check: bool = True               # the camera checks that the object rose with the hand
                                          # (fingers resting on a tipped mug's rim stop short of
                                          # empty_closure although nothing is lifted)
    lift_check_frames: int = 1            # fresh detections per look (each after the class is
                                          # announced again: near the hand it locks after one)
    lift_check_timeout: float = 0.4       # s per look (before and after the lift) at most: an
                                          # unseen object costs this twice
    lift_check_radius: float = 0.12       # m, horizontal: the look keeps detections this close
                                          # to where the object was before the lift (a tall mug
                                          # lying on its side puts g up to ~its height away)
    lift_rise_fraction: float = 0.5       # the object's g must rise this part of the hand's rise;
                                          # less: it stayed on the table (dropped or tipped)
    back_off: float = 0.08                # m, retreat along the approach before a retry
    retreat: float = 0.10                 # m, retreat along the approach after releasing
    rest_clearance: float = 0.08          # m, hand raised to this above the grasp before the
                                          # move to rest (the retreat's rise counts)
    resting_pose: str = "resting"         # named arm pose at the end
    calibration_warning: float = 0.02     # m, the tags' hand this far from the arm model's at
                                          # the pregrasp: warn that the calibration drifted
    online_correction: bool = True        # with visual_feedback: once the tags are seen, the
                                          # arm's believed pose is corrected by their hand for
                                          # the rest of the episode (the planner's next
                                          # candidates, head aim, Cartesian moves)
    max_correction: float = 0.15          # m, a larger measured correction is not applied
    max_correction_angle: float = 0.35    # rad, nor one that turns the arm by more
    min_correction: float = 0.005         # m, a correction that moves the hand less (and turns
    min_correction_angle: float = 0.0175  # it less, rad) is the tags' noise: not applied
    correction_frames: int = 3            # tag poses averaged for the correction (arm still)
    tag_view_pose: str = "tag_view"       # named arm pose where the tags stay in view for large
                                          # arm errors: shown there once per request when no
                                          # pregrasp showed them ("" = never)
    base_motion: bool = True              # a pregrasp out of reach from here moves the mobile
                                          # base (REPOSITION_BASE); False: a fixed base (a robot
                                          # in a tight space, or no move_base)
    max_repositions: int = 1              # base moves per request
    state_timeouts: StateTimeouts = field(default_factory=StateTimeouts)   # s per state

    def validate(self):
        def check(name, ok, what):
            if not ok:
                raise ValueError("%s = %r: must be %s" % (name, getattr(self, name), what))
        check("sweep_pans", len(self.sweep_pans) > 0 and all(abs(p) <= 1.5 for p in self.sweep_pans),
              "a non-empty list of pans within +-1.5 rad")
        check("search_pans", all(abs(p) <= 1.5 for p in self.search_pans),
              "a list of pans within +-1.5 rad")
        check("sweep_dwell", 0.0 < self.sweep_dwell <= 10.0, "in (0, 10] s")
        check("head_settle", 0.0 <= self.head_settle <= 5.0, "in [0, 5] s")
        check("observe_frames", 1 <= int(self.observe_frames) <= 100, "in [1, 100]")
        check("observe_timeout", 0.0 < self.observe_timeout <= 30.0, "in (0, 30] s")
        check("head_pan_offset", abs(self.head_pan_offset) <= 1.0, "within +-1 rad")
        check("replan_distance", 0.0 < self.replan_distance <= 0.1, "in (0, 0.1] m")
        check("stopping_distance", 0.0 < self.stopping_distance <= 0.05, "in (0, 0.05] m")
        check("servo_timeout", 0.0 < self.servo_timeout <= 300.0, "in (0, 300] s")
        check("align_distance", 0.0 <= self.align_distance <= 0.3, "in [0, 0.3] m")
        check("align_tolerance", 0.0 < self.align_tolerance <= 0.05, "in (0, 0.05] m")
        check("approach_overshoot", 0.0 <= self.approach_overshoot <= self.stopping_distance,
              "in [0, stopping_distance] m")
        check("tag_timeout", 0.0 < self.tag_timeout <= 30.0, "in (0, 30] s")
        check("max_candidates", 1 <= int(self.max_candidates) <= 20, "in [1, 20]")
        check("max_reaims", 0 <= int(self.max_reaims) <= 10, "in [0, 10]")
        check("max_regrasps", 0 <= int(self.max_regrasps) <= 5, "in [0, 5]")
        check("max_resweeps", 0 <= int(self.max_resweeps) <= 5, "in [0, 5]")
        check("object_separation", 0.01 <= self.object_separation <= 0.3, "in [0.01, 0.3] m")
        check("min_object_detections", 1 <= int(self.min_object_detections) <= 100,
              "in [1, 100]")
        check("lift_height", 0.02 < self.lift_height <= 0.2, "in (0.02, 0.2] m")
        check("lift_hold", 0.0 <= self.lift_hold <= 10.0, "in [0, 10] s")
        check("lower_gap", 0.0 <= self.lower_gap < self.lift_height, "in [0, lift_height) m")
        check("empty_closure", 50.0 <= self.empty_closure <= 100.0, "in [50, 100]")
        check("lift_check_frames", 1 <= int(self.lift_check_frames) <= 10, "in [1, 10]")
        check("lift_check_timeout", 0.0 < self.lift_check_timeout <= 10.0, "in (0, 10] s")
        check("lift_check_radius", 0.01 <= self.lift_check_radius <= 0.3, "in [0.01, 0.3] m")
        check("lift_rise_fraction", 0.0 < self.lift_rise_fraction <= 1.0, "in (0, 1]")
        check("back_off", 0.0 <= self.back_off <= 0.3, "in [0, 0.3] m")
        check("retreat", 0.0 <= self.retreat <= 0.3, "in [0, 0.3] m")
        check("rest_clearance", 0.0 <= self.rest_clearance <= 0.3, "in [0, 0.3] m")
        check("calibration_warning", 0.001 <= self.calibration_warning <= 1.0,
              "in [0.001, 1] m")
        check("max_correction", 0.0 < self.max_correction <= 0.5, "in (0, 0.5] m")
        check("max_correction_angle", 0.0 < self.max_correction_angle <= 1.0, "in (0, 1] rad")
        check("min_correction", 0.0 <= self.min_correction < self.max_correction,
              "in [0, max_correction) m")
        check("min_correction_angle", 0.0 <= self.min_correction_angle <
              self.max_correction_angle, "in [0, max_correction_angle) rad")
        check("correction_frames", 1 <= int(self.correction_frames) <= 30, "in [1, 30]")
        check("max_repositions", 0 <= int(self.max_repositions) <= 5, "in [0, 5]")
        if isinstance(self.state_timeouts, dict):       # GraspConfig(state_timeouts={...})
            self.state_timeouts = fill_dataclass(StateTimeouts, self.state_timeouts,
                                                 "state_timeouts")
        self.state_timeouts.validate()
        return self


@dataclass
class Observation:
    """A measured object point: g in base_link (m), how many detections were averaged."""
    point: np.ndarray
    count: int


@dataclass
class SeenObject:
    """One object of the sweep: the median of its detections (base_link, m), how many, and its
    horizontal distance from base_link's origin (m)."""
    point: np.ndarray
    count: int
    distance: float


def group_objects(points, separation):
    """Detections (base_link, m) -> [SeenObject]: a detection within `separation` (horizontal)
    of an object's running median joins it (greedy, in arrival order), else starts one."""
    groups = []                                  # [[points], median]
    for p in points:
        p = np.asarray(p, float)
        near = [g for g in groups if np.hypot(*(p - g[1])[:2]) <= separation]
        if near:
            g = min(near, key=lambda g: np.hypot(*(p - g[1])[:2]))
            g[0].append(p)
            g[1] = np.median(g[0], axis=0)
        else:
            groups.append([[p], p])
    return [SeenObject(m, len(ps), float(np.hypot(m[0], m[1]))) for ps, m in groups]


def nearest_object(objects, min_count):
    """The object nearest to the robot among those seen at least min_count times (all of them
    when none was): the localizer's rule, so the two agree on which one is meant."""
    steady = [o for o in objects if o.count >= min_count] or list(objects)
    return min(steady, key=lambda o: o.distance) if steady else None


def chosen_object(objects, last_point, min_count):
    """The localizer's final choice: the object of its last detection (`last_point`, base_link
    m), when seen at least min_count times; else nearest_object. The localizer publishes only
    its chosen object and may drop an earlier choice during the sweep (a nearer one came into
    view, or its class vote was lost), so its last word counts, not the nearest group."""
    if last_point is not None and objects:
        last = min(objects, key=lambda o: float(np.hypot(*(o.point - last_point)[:2])))
        if last.count >= min_count:
            return last
    return nearest_object(objects, min_count)


@dataclass
class PregraspOutcome:
    """Reply of GraspRobot.move_to_pregrasp. code: PlanningStatus value."""
    code: int
    message: str
    approach: tuple = ()                       # rad, (yaw offset, pitch, roll) of the candidate
    grasp_pose: Optional[np.ndarray] = None    # 4x4 hand_tool pose at the grasp, base_link
    head_pan: float = 0.0                      # rad, the pan the tags were checked with


class PendingPregrasp:
    """A move_to_pregrasp request under way (GraspRobot.start_move_to_pregrasp): wait(ctx) ->
    its PregraspOutcome (preemption as in move_to_pregrasp: the request cancelled, the arm
    stopped, Preempted raised); or cancel(): the request stopped, the arm too, without a reply
    (wait is not called after it)."""

    def wait(self, ctx): raise NotImplementedError
    def cancel(self): raise NotImplementedError


class DeferredPregrasp(PendingPregrasp):
    """The default for a robot without a non-blocking pregrasp request: nothing starts until
    wait(ctx), which makes the blocking call (request(ctx) -> PregraspOutcome)."""

    def __init__(self, request):
        self.request = request

    def wait(self, ctx):
        return self.request(ctx)

    def cancel(self):
        self.request = None


@dataclass
class ServoOutcome:
    """Reply of GraspRobot.visual_servo. code: ServoStatus value."""
    code: int
    code_name: str
    message: str
    final_error: float                         # m, |h - g| last measured
    duration: float                            # s


@dataclass
class MotionOutcome:
    success: bool
    message: str
    positions: tuple = ()                      # fingers: closure reached, 0..100 each; the
                                               # base: (x, y, yaw) m, rad it moved by


@dataclass
class StandingPoseOutcome:
    """Reply of GraspRobot.choose_standing_pose: where the base should stand to grasp the
    object, (x, y, yaw) m, rad relative to the current base_link, or None when no pose is
    better than here (message says why); qualifying pregrasp candidates here and there."""
    goal: Optional[tuple]
    message: str
    candidates_here: int = 0
    candidates_there: int = 0


class GraspRobot:
    """What the states need from the robot (the ROS implementation: nodes/grasp_robot.py).

    Blocking calls take the state's ctx and must call ctx.check_preempt() while they wait (it
    raises Preempted; the call then stops what it started and re-raises)."""

    def known_classes(self): raise NotImplementedError
    def start_localizer(self, object_class): raise NotImplementedError
    def stop_localizer(self): raise NotImplementedError
    def start_mapping(self): raise NotImplementedError          # clears, then integrates depth
    def stop_mapping(self): raise NotImplementedError
    def turn_head(self, pan, ctx): raise NotImplementedError    # rad; returns when commanded
    def current_head_pan(self): raise NotImplementedError       # rad, last reported, or None
    def head_pan_towards(self, point, offset): raise NotImplementedError   # rad, clipped
    def detections_since(self, t):                               # [Observation] seen since t
        raise NotImplementedError
    def observe_target(self, ctx, frames, timeout, near=None, radius=math.inf):
        """Observation | None: the median of the detections (up to `frames`, `timeout` s),
        only those within `radius` m (horizontal) of `near` (base_link) when given."""
        raise NotImplementedError
    def observe_target_afresh(self, ctx, object_class, frames, timeout, near=None,
                              radius=math.inf):
        """Observation | None: like observe_target, but each of up to `frames` detections
        (within `timeout` s in all) comes after the class is announced again: with the hand
        within its approach_distance the localizer repeats the point it locked (LOCKED, not a
        detection), and an announcement of the same class makes it measure afresh once. Its
        chosen object (base_link) stays: a box that the hand covers never replaces it (the
        detector may call the closed hand itself a cup), so what it reports is the object near
        where it stood, held or not."""
        points, end = [], ctx.now() + timeout
        for _ in range(int(frames)):
            left = end - ctx.now()
            if left <= 0.0:
                break
            self.start_localizer(object_class)
            obs = self.observe_target(ctx, 1, left, near=near, radius=radius)
            if obs is not None:
                points.append(np.asarray(obs.point, float))
        if not points:
            return None
        return Observation(np.median(points, axis=0), len(points))

    def move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        raise NotImplementedError                                # -> PregraspOutcome
    def start_move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        """move_to_pregrasp's request started, returning at once: a PendingPregrasp. This
        default starts it when waited for (no overlap)."""
        return DeferredPregrasp(lambda wait_ctx: self.move_to_pregrasp(
            target, object_class, exclude, wait_ctx, feedback))
    def wait_for_hand(self, ctx, timeout): raise NotImplementedError   # bool: tags seen
    def believed_hand_position(self): raise NotImplementedError   # base_link m, corrected
    def hand_model_error(self): raise NotImplementedError   # m, last seen h to the model's, NaN
    def measure_arm_correction(self, ctx, frames, timeout, since=None):
        """4x4 C (base_link, real arm = C x model) from the tags' hand pose (`frames` poses seen
        since `since`, s, waiting up to `timeout` s for them; the arm standing since) against
        the model's; None without one."""
        raise NotImplementedError
    def set_arm_correction(self, correction):
        """C (4x4) in force for believed_hand_position, move_hand_to, move_hand_relative and
        move_to_pregrasp until replaced; None: the model as it is."""
        raise NotImplementedError
    def set_servo_goal_offset(self, offset): raise NotImplementedError # base_link m or None
    def hold_target(self, point): raise NotImplementedError      # base_link m, None = live g
    def visual_servo(self, ctx, stopping_distance, timeout, desired_orientation, feedback):
        raise NotImplementedError                                # -> ServoOutcome
    def measured_error(self): raise NotImplementedError          # m, last |h - g| or NaN
    def move_hand_to(self, position, ctx): raise NotImplementedError   # -> MotionOutcome
    def move_hand_relative(self, offset, ctx): raise NotImplementedError   # -> MotionOutcome
    def set_fingers(self, closure, ctx): raise NotImplementedError     # -> MotionOutcome
    def go_to_named_pose(self, name, ctx): raise NotImplementedError   # -> MotionOutcome
    def choose_standing_pose(self, target, object_class, ctx):
        """StandingPoseOutcome: a base pose (parallel to the perceived table edge) from which
        more pregrasp candidates for g = `target` (base_link m) qualify."""
        raise NotImplementedError
    def move_base(self, goal, ctx):
        """Move the mobile base by goal = (x, y, yaw) (m, rad, relative to the current
        base_link) -> MotionOutcome (positions: the move made, when known)."""
        raise NotImplementedError
    def stop_arm(self): raise NotImplementedError                # the arm and the base


def shown_name(name, limit=40):
    """A requested class name for a message: as given up to `limit` characters, else its start
    and its length (a 10,000-character request must not come back in every reply and log)."""
    name = str(name)
    return name if len(name) <= limit else "%s... (%d characters)" % (name[:limit], len(name))


def new_userdata(object_class, fixed_base=False):
    """The blackboard one request starts with. fixed_base: never move the base for it."""
    return {"object_class": object_class, "fixed_base": bool(fixed_base), "repositions": 0,
            "no_pregrasp_message": "", "target": None, "detections": [],
            "approach": None, "grasp_pose": None, "head_pan": 0.0, "excluded": [],
            "recoveries": [], "reaims": 0, "regrasps": 0, "pending_code": None,
            "look_again": False, "resweeps": 0, "grasp_failure": "", "objects_seen": 0,
            "final_error": float("nan"), "servo_time": 0.0, "code": ABORTED, "message": "",
            "servo_error": float("nan"), "substate": "", "hand_model_error": float("nan"),
            "arm_correction": None, "corrected": False, "tags_unseen": False,
            "trajectory_missed": False, "tags_shown": False, "pending_pregrasp": None}


_COMMON = ("preempted", "aborted")


class GraspState(State):
    """A pipeline state: the robot, the config, and helpers for failures and recoveries."""
    name = ""
    input_keys = tuple(new_userdata("").keys())
    output_keys = input_keys

    def __init__(self, robot: GraspRobot, config: GraspConfig):
        super().__init__(outcomes=tuple(self.outcomes) + _COMMON,
                         timeout=config.state_timeouts.get(self.name))
        self.robot, self.cfg = robot, config

    @staticmethod
    def fail(ud, code, message):
        ud["code"], ud["message"] = code, message

    @staticmethod
    def recover(ud, ctx, cause, action, code=None):
        line = "%s: %s -> %s" % (ctx.state_name, cause, action)
        ud["recoveries"] = list(ud["recoveries"]) + [line]
        if code is not None and ud["pending_code"] is None:
            ud["pending_code"] = code
        ctx.log.warning("recovery %d: %s", len(ud["recoveries"]), line)

    def approach_axis(self, ud):
        return np.asarray(ud["grasp_pose"])[:3, 2]


class StartLocalizer(GraspState):
    name, outcomes = "START_LOCALIZER", ("started", "unknown_class")

    def execute(self, ud, ctx):
        known = list(self.robot.known_classes())
        if ud["object_class"] not in known:
            self.fail(ud, UNKNOWN_CLASS, "unknown object class '%s' (the detector knows: %s)"
                      % (shown_name(ud["object_class"]), ", ".join(known)))
            return "unknown_class"
        self.robot.set_arm_correction(None)      # a correction holds for one episode
        self.robot.start_localizer(ud["object_class"])
        return "started"


class SweepHead(GraspState):
    """Pan the head over sweep_pans while the map integrates depth; collect detections; g is
    the localizer's choice (see the module doc's Clutter). When the sweep saw none of the
    class, the head goes on over search_pans (the rest of a wide table) until one is seen."""
    name, outcomes = "SWEEP_HEAD", ("detected", "not_detected")

    def execute(self, ud, ctx):
        return self.sweep(ud, ctx)

    def not_found(self, ud):
        self.fail(ud, NOT_DETECTED, "no '%s' detected during the head sweep (pans %s rad)"
                  % (ud["object_class"], _pans(self.swept_pans())))
        return "not_detected"

    def swept_pans(self):
        return tuple(self.cfg.sweep_pans) + tuple(self.cfg.search_pans)

    def sweep(self, ud, ctx):
        self.robot.start_mapping()
        t0 = ctx.now()
        try:
            for pan in sweep_order(self.cfg.sweep_pans, self.robot.current_head_pan()):
                self.robot.turn_head(pan, ctx)
                ctx.sleep(self.cfg.head_settle + self.cfg.sweep_dwell)
            if not self.robot.detections_since(t0) and self.cfg.search_pans:
                ctx.log.info("no '%s' in the sweep; looking further (pans %s rad)",
                             ud["object_class"], _pans(self.cfg.search_pans))
                for pan in sweep_order(self.cfg.search_pans, self.robot.current_head_pan()):
                    self.robot.turn_head(pan, ctx)
                    ctx.sleep(self.cfg.head_settle + self.cfg.sweep_dwell)
                    if self.robot.detections_since(t0):
                        break
        finally:
            self.robot.stop_mapping()
        seen = self.robot.detections_since(t0)
        if not seen:
            return self.not_found(ud)
        objects = group_objects([o.point for o in seen], self.cfg.object_separation)
        chosen = chosen_object(objects, np.asarray(seen[-1].point, float),
                               self.cfg.min_object_detections)
        ud["detections"], ud["objects_seen"] = chosen.count, len(objects)
        ud["target"] = chosen.point                   # a median: robust to a stray box
        ud["grasp_pose"], ud["look_again"] = None, False
        ctx.log.info("sweep: %d detections of %d '%s' object(s) (%s); the localizer's choice "
                     "(%.2f m from the robot): g = (%.3f, %.3f, %.3f) m", len(seen), len(objects),
                     ud["object_class"], "; ".join("%d at (%.2f, %.2f)" % (o.count, *o.point[:2])
                                                   for o in objects),
                     chosen.distance, *chosen.point)
        return "detected"


class Resweep(SweepHead):
    """After a failed grasp the object is not where it was: look for it again on the whole
    table. The arm goes to rest first (the hand near the table hides part of it from the head and
    from the map), the localizer restarts (its kept choice is the old place), then the mapping
    sweep runs again (the map cleared and rebuilt: the old one has the object where it was)."""
    name, outcomes = "RESWEEP", ("detected", "not_detected")

    def execute(self, ud, ctx):
        ud["resweeps"] += 1
        up = self.robot.move_hand_relative(np.array([0.0, 0.0, self.cfg.rest_clearance]), ctx)
        if not up.success:
            ctx.log.warning("raising the hand before the re-sweep failed: %s", up.message)
        rest = self.robot.go_to_named_pose(self.cfg.resting_pose, ctx)
        if not rest.success:       # sweep anyway: most of the table is still in view
            ctx.log.warning("arm not at '%s' for the re-sweep: %s", self.cfg.resting_pose,
                            rest.message)
        self.robot.stop_localizer()
        self.robot.start_localizer(ud["object_class"])
        return self.sweep(ud, ctx)

    def not_found(self, ud):
        self.fail(ud, GRASP_FAILED, "%s; the object was not where it was, and a re-sweep of the "
                  "table (pans %s rad, the map rebuilt) found no '%s'" % (
                      ud["grasp_failure"] or "grasp failed", _pans(self.swept_pans()),
                      ud["object_class"]))
        return "not_detected"


class TurnHeadToObject(GraspState):
    """Aim the head at g (offset so the wrist tags stay in view) and re-measure g there.

    With `plan_during_turn`, on a first look at this g (not a retry after a failed grasp) the
    pregrasp request for the sweep's g starts first and runs meanwhile (the planner thinks for
    0.3-3 s of sim time before the arm moves, the turn and the look take ~0.8 s; the planner
    aims the head at the same pan); MOVE_TO_PREGRASP waits for it (ud["pending_pregrasp"]).
    Any other way out of this state cancels it."""
    name, outcomes = "TURN_HEAD_TO_OBJECT", ("aimed", "not_detected", "lost")

    def execute(self, ud, ctx):
        early = None
        if self.cfg.plan_during_turn and not ud["look_again"] and \
                len(ud["excluded"]) < self.cfg.max_candidates:
            planned_for = np.array(ud["target"], float)

            def feedback(sub, message):
                ud["substate"] = sub
            early = self.robot.start_move_to_pregrasp(planned_for, ud["object_class"],
                                                      list(ud["excluded"]), ctx, feedback)
        try:
            outcome = self.aim_and_measure(ud, ctx)
        except BaseException:
            if early is not None:
                early.cancel()
            raise
        if early is not None:
            if outcome == "aimed":
                ud["pending_pregrasp"] = (early, planned_for)
            else:
                early.cancel()
        return outcome

    def aim_and_measure(self, ud, ctx):
        pan = self.robot.head_pan_towards(ud["target"], self.cfg.head_pan_offset)
        self.robot.turn_head(pan, ctx)
        ud["head_pan"] = pan
        ctx.sleep(self.cfg.head_settle)
        # only detections of the chosen object (another of its class may be in view)
        obs = self.robot.observe_target(ctx, self.cfg.observe_frames, self.cfg.observe_timeout,
                                        near=ud["target"], radius=self.cfg.object_separation)
        ud["grasp_pose"] = None                  # chosen afresh for this g
        if obs is None:
            if ud["look_again"]:     # a retry after a failed grasp: the object may have moved
                if ud["resweeps"] < self.cfg.max_resweeps:
                    self.recover(ud, ctx, "object not seen where it was after the failed grasp",
                                 "re-sweep the table", GRASP_FAILED)
                    return "lost"
                self.fail(ud, GRASP_FAILED, "%s; the object was not seen where it was, and no "
                          "re-sweep is left (max_resweeps %d)" % (
                              ud["grasp_failure"] or "grasp failed", self.cfg.max_resweeps))
                return "not_detected"
            ctx.log.warning("object not re-measured at pan %+.2f rad; using the sweep's g", pan)
            self.robot.hold_target(None if self.cfg.target_tracking else ud["target"])
            return "aimed"
        ud["target"], ud["look_again"] = obs.point, False
        ctx.log.info("g = (%.3f, %.3f, %.3f) m from %d detections at pan %+.2f rad",
                     *obs.point, obs.count, pan)
        # tracking off: the servo uses this g, measured before the arm moved into the view
        self.robot.hold_target(None if self.cfg.target_tracking else obs.point)
        return "aimed"


class MoveToPregrasp(GraspState):
    """Choose a pregrasp (skipping tried approaches), plan and move there; the first request
    may be under way already (TURN_HEAD_TO_OBJECT's, for the sweep's g)."""
    name = "MOVE_TO_PREGRASP"
    outcomes = ("reached", "no_pregrasp", "planning_failed", "exhausted", "reposition",
                "show_tags")

    def execute(self, ud, ctx):
        # (request, the g it was started for); _request waits for it or cancels it
        pending, ud["pending_pregrasp"] = ud["pending_pregrasp"], None
        while True:
            if len(ud["excluded"]) >= self.cfg.max_candidates:
                if pending is not None:
                    pending[0].cancel()
                return self._exhausted(ud, "tried %d pregrasp candidates" % len(ud["excluded"]))
            out, pending = self._request(ud, ctx, pending), None
            ud["substate"] = ""
            if out.code == PlanningStatus.PREEMPTED:
                raise Preempted()
            if out.code == PlanningStatus.SUCCESS:
                ud["approach"], ud["grasp_pose"] = tuple(out.approach), out.grasp_pose
                ud["head_pan"] = out.head_pan
                ud["excluded"] = list(ud["excluded"]) + [tuple(out.approach)]
                return "reached"
            if out.code == PlanningStatus.NO_PREGRASP:
                if ud["excluded"]:
                    return self._exhausted(ud, out.message)
                self.fail(ud, NO_PREGRASP, out.message)
                if self._may_reposition(ud):
                    ud["no_pregrasp_message"] = out.message
                    return "reposition"
                return "no_pregrasp"
            if out.code in (PlanningStatus.PLANNING_FAILED, PlanningStatus.EXECUTION_FAILED) \
                    and out.approach:
                # this approach is unusable from here: the next candidate
                ud["excluded"] = list(ud["excluded"]) + [tuple(out.approach)]
                if out.code == PlanningStatus.EXECUTION_FAILED and may_show_tags(ud, self.cfg):
                    # a collision-free path that stopped short: the arm may be far from its
                    # model (camera_error's 8 cm arm error ran four paths into the scene)
                    ud["trajectory_missed"] = True
                    self.recover(ud, ctx, out.message, "show the tags to measure the arm",
                                 PLANNING_FAILED)
                    return "show_tags"
                self.recover(ud, ctx, out.message, "next pregrasp candidate", PLANNING_FAILED)
                continue
            self.fail(ud, PLANNING_FAILED, out.message)
            return "planning_failed"

    def _request(self, ud, ctx, pending):
        """The pregrasp request's PregraspOutcome: the pending one's (planned for the sweep's
        g, its grasp pose moved with the re-measured g: the grasp stays where it was chosen on
        the object) unless g moved more than replan_distance (then cancelled), else a new one."""
        if pending is not None:
            handle, planned_for = pending
            moved = np.asarray(ud["target"], float) - planned_for
            if np.linalg.norm(moved) <= self.cfg.replan_distance:
                out = handle.wait(ctx)
                if out.grasp_pose is not None:
                    out.grasp_pose = np.array(out.grasp_pose, float)
                    out.grasp_pose[:3, 3] += moved
                return out
            ctx.log.info("g re-measured %.0f mm from the sweep's g the pregrasp request was "
                         "started for (replan_distance %.0f mm): planning again",
                         1000 * np.linalg.norm(moved), 1000 * self.cfg.replan_distance)
            handle.cancel()

        def feedback(sub, message):
            ud["substate"] = sub
        return self.robot.move_to_pregrasp(ud["target"], ud["object_class"],
                                           list(ud["excluded"]), ctx, feedback)

    def _may_reposition(self, ud):
        return self.cfg.base_motion and not ud["fixed_base"] and \
            ud["repositions"] < self.cfg.max_repositions

    def _exhausted(self, ud, why):
        code = ud["pending_code"] if ud["pending_code"] is not None else NO_PREGRASP
        self.fail(ud, code, "%s after recoveries (%s): %s" % (
            CODE_NAMES[code], "; ".join(ud["recoveries"]) or "none", why))
        return "exhausted"


class RepositionBase(GraspState):
    """No pregrasp qualifies from where the robot stands: choose a standing pose (parallel to
    the perceived table edge) with more qualifying candidates, move the base there (the arm at
    rest, the localizer restarted: its choice and votes are in the old base_link), then the
    pipeline measures the world again from SWEEP_HEAD. Nothing better, or no base motion to be
    had: the request ends NO_PREGRASP with both reasons."""
    name, outcomes = "REPOSITION_BASE", ("moved", "stay")

    def execute(self, ud, ctx):
        ud["repositions"] += 1
        why = ud["no_pregrasp_message"] or "no pregrasp qualifies"
        choice = self.robot.choose_standing_pose(ud["target"], ud["object_class"], ctx)
        if choice.goal is None:
            self.fail(ud, NO_PREGRASP, "%s; base repositioning: %s" % (why, choice.message))
            return "stay"
        if ud["tags_shown"]:        # SHOW_TAGS left the hand up: not through the room like that
            rest = self.robot.go_to_named_pose(self.cfg.resting_pose, ctx)
            if not rest.success:
                self.fail(ud, NO_PREGRASP, "%s; the arm did not reach '%s' before the base "
                          "move: %s" % (why, self.cfg.resting_pose, rest.message))
                return "stay"
        x, y, yaw = (float(v) for v in choice.goal)
        ctx.log.info("standing pose: %d qualifying candidates there, %d here: moving the base "
                     "by (%.3f m, %.3f m, %.1f deg)", choice.candidates_there,
                     choice.candidates_here, x, y, math.degrees(yaw))
        self.robot.stop_localizer()
        try:
            moved = self.robot.move_base((x, y, yaw), ctx)
        finally:
            self.robot.start_localizer(ud["object_class"])
        if not moved.success and not moved.positions:
            self.fail(ud, NO_PREGRASP, "%s; the base move by (%.2f m, %.2f m, %.0f deg) failed: "
                      "%s" % (why, x, y, math.degrees(yaw), moved.message))
            return "stay"
        done = moved.positions or (x, y, yaw)
        self.recover(ud, ctx, why, "base moved by (%.3f m, %.3f m, %.1f deg)%s for %d "
                     "qualifying candidates (%d here)" % (
                         done[0], done[1], math.degrees(done[2]),
                         "" if moved.success else " (short: %s)" % moved.message,
                         choice.candidates_there, choice.candidates_here), NO_PREGRASP)
        ud["target"], ud["grasp_pose"], ud["look_again"] = None, None, False
        return "moved"


class CheckTags(GraspState):
    """The wrist tags must be in view before the servo; re-aim the head if they are not."""
    name, outcomes = "CHECK_TAGS", ("visible", "next_candidate")

    def execute(self, ud, ctx):
        self.robot.turn_head(ud["head_pan"], ctx)
        self.still_since = ctx.now()        # arm and head stand from here: their poses count
        if self.robot.wait_for_hand(ctx, self.cfg.tag_timeout):
            return self.visible(ud, ctx)
        base = self.robot.head_pan_towards(self.robot.believed_hand_position(), 0.0)
        for offset in self.cfg.reaim_offsets:
            if ud["reaims"] >= self.cfg.max_reaims:
                break
            pan = base + offset
            ud["reaims"] += 1
            self.recover(ud, ctx, "wrist tags not in view", "re-aim the head to %+.2f rad" % pan,
                         MARKER_LOST)
            self.robot.turn_head(pan, ctx)
            self.still_since = ctx.now()
            if self.robot.wait_for_hand(ctx, self.cfg.tag_timeout):
                ud["head_pan"] = pan
                return self.visible(ud, ctx)
        self.recover(ud, ctx, "wrist tags not in view", "next pregrasp candidate", MARKER_LOST)
        ud["tags_unseen"] = True
        return "next_candidate"

    def visible(self, ud, ctx):
        """Calibration drift: with the arm still at the pregrasp, the tags' hand against the arm
        model's (the servo cancels the difference; planning, the head's aim and the open-loop
        baseline do not)."""
        ud["tags_unseen"] = False
        error = self.robot.hand_model_error()
        ud["hand_model_error"] = error
        if math.isfinite(error):
            (ctx.log.warning if error > self.cfg.calibration_warning else ctx.log.info)(
                "wrist tags put the hand %.1f mm from the arm model's hand%s", 1000 * error,
                "" if error <= self.cfg.calibration_warning else
                " (> %.0f mm: the arm or camera mount has moved since calibration; measure "
                "it: rosrun vs_grasping calibrate_arm_mount --execute --out FILE, then launch "
                "with arm_mount_correction:=FILE)"
                % (1000 * self.cfg.calibration_warning))
        if self.cfg.visual_feedback and self.cfg.online_correction:
            correct_arm(self.robot, self.cfg, ud, ctx, self.still_since)
        return "visible"


def correct_arm(robot, cfg, ud, ctx, still_since):
    """The online correction: where the tags put the hand, against the model, applied to the
    rest of the episode when within the limits (a larger one is a flipped tag pose or a wrong
    hand, not a mount error). still_since: s, since when the arm has stood (tag poses from then
    on count). True when applied. The open-loop baseline never comes here."""
    c = robot.measure_arm_correction(ctx, cfg.correction_frames, cfg.tag_timeout,
                                     since=still_since)
    ud["arm_correction"] = None               # this check's measurement (the log's)
    if c is None:
        ctx.log.warning("no tag pose for the online arm correction; the last one (if any) "
                        "stays in force")
        return False
    # how far it moves the hand (the tags' hand against the model's) and by what angle
    shift_at_origin, angle = correction_size(c)
    shift = robot.hand_model_error()
    if not math.isfinite(shift):
        shift = shift_at_origin
    text = "%.1f mm, %.2f deg" % (1000 * shift, math.degrees(angle))
    pose = pose6_from_matrix(c)
    if shift > cfg.max_correction or angle > cfg.max_correction_angle:
        ctx.log.warning("online arm correction of %s not applied: beyond max_correction "
                        "%.0f mm / max_correction_angle %.1f deg", text,
                        1000 * cfg.max_correction, math.degrees(cfg.max_correction_angle))
        ud["arm_correction"] = {"applied": False, "why": "beyond the limits", "pose": pose}
        return False
    if shift < cfg.min_correction and angle < cfg.min_correction_angle:
        ctx.log.info("online arm correction of %s not needed: the model agrees with the tags "
                     "within min_correction / min_correction_angle", text)
        ud["arm_correction"] = {"applied": False, "why": "not needed", "pose": pose}
        return False
    robot.set_arm_correction(c)
    ud["arm_correction"] = {"applied": True, "why": "", "pose": pose}
    ud["corrected"] = True
    ctx.log.info("online arm correction %s applied for the rest of the episode (x y z roll "
                 "pitch yaw: %s)", text, " ".join("%.4f" % v for v in pose))
    return True


def may_show_tags(ud, cfg):
    """SHOW_TAGS may measure an online correction: none known yet, not shown yet this request,
    visual servoing with online_correction and a tag_view_pose."""
    return not ud["corrected"] and not ud["tags_shown"] and cfg.visual_feedback and \
        cfg.online_correction and bool(cfg.tag_view_pose)


class ShowTags(GraspState):
    """The wrist tags were not in view at a pregrasp, or a pregrasp trajectory stopped short of
    its goal, and no correction is known yet (a large mount error put the real hand outside the
    planned view, or the real arm into the scene on a path planned for its model): raise the
    hand, move it to
    `tag_view_pose` (a named pose whose tags stay in view for arm errors up to about 10 cm),
    look at it (the head's pan towards it, then the re-aim offsets) and measure the online
    correction; the candidates tried for the uncorrected arm are then open again, planned for
    the corrected one. Once per request, visual servoing with online_correction only; otherwise,
    or when a move fails, it passes straight on."""
    name, outcomes = "SHOW_TAGS", ("shown", "skipped")

    def execute(self, ud, ctx):
        c = self.cfg
        if not ((ud["tags_unseen"] or ud["trajectory_missed"]) and may_show_tags(ud, c)):
            return "skipped"
        ud["tags_shown"], ud["arm_correction"] = True, None
        up = self.robot.move_hand_relative(np.array([0.0, 0.0, c.rest_clearance]), ctx)
        moved = self.robot.go_to_named_pose(c.tag_view_pose, ctx) if up.success else up
        if not moved.success:
            self.recover(ud, ctx, "showing the tags: %s" % moved.message,
                         "next pregrasp candidate")
            return "skipped"
        base = self.robot.head_pan_towards(self.robot.believed_hand_position(), 0.0)
        for pan in [base] + [base + o for o in c.reaim_offsets]:
            self.robot.turn_head(pan, ctx)
            still_since = ctx.now()              # arm and head stand: their poses count
            if self.robot.wait_for_hand(ctx, c.tag_timeout):
                if correct_arm(self.robot, c, ud, ctx, still_since):
                    self.recover(ud, ctx, "wrist tags not in view at the pregrasp"
                                 if ud["tags_unseen"] else "a pregrasp trajectory stopped short",
                                 "shown at %s: arm corrected, candidates open again"
                                 % c.tag_view_pose)
                    ud["excluded"] = []
                return "shown"
        self.recover(ud, ctx, "wrist tags not in view at %s either" % c.tag_view_pose,
                     "next pregrasp candidate")
        return "shown"


class VisualServo(GraspState):
    """PBVS to the grasp point (the object centred between the fingers), in two stages: first
    to `align_distance` before it on the approach line (within `align_tolerance`), then along
    the line. With a miscalibrated arm the pregrasp is off to the side of where it was planned;
    a single straight servo run would cut the corner and sweep the open fingers into the object.
    The second stage's goal lies `approach_overshoot` beyond the grasp point: coming in along
    the line the servo stops as soon as it is within stopping_distance of its goal, which for
    the grasp point itself was 4-5 mm short every time (the soak's bottle, pulled that much
    towards the palm by each closing, crept 6 cm towards the robot in 15 grasps).
    """
    name = "VISUAL_SERVO"
    outcomes = ("reached", "marker_lost", "next_candidate", "servo_timeout", "kinematic_limit")

    def execute(self, ud, ctx):
        grasp = np.asarray(ud["grasp_pose"])
        orientation = grasp[:3, :3] if self.cfg.use_rotation else None
        stages = [(grasp[:3, 3] + self.cfg.approach_overshoot * grasp[:3, 2],
                   self.cfg.stopping_distance)]
        if self.cfg.align_distance > 0.0:
            stages.insert(0, (grasp[:3, 3] - self.cfg.align_distance * grasp[:3, 2],
                              self.cfg.align_tolerance))

        def feedback(error):
            ud["servo_error"] = error
        for goal, tolerance in stages:
            self.robot.set_servo_goal_offset(goal - np.asarray(ud["target"]))
            out = self.robot.visual_servo(ctx, tolerance, self.cfg.servo_timeout, orientation,
                                          feedback)
            ud["servo_time"] = ud["servo_time"] + out.duration
            if out.code != ServoStatus.SUCCESS:
                break
        self.robot.set_servo_goal_offset(grasp[:3, 3] - np.asarray(ud["target"]))
        ud["servo_error"] = float("nan")
        if math.isfinite(out.final_error):
            ud["final_error"] = out.final_error
        if out.code == ServoStatus.SUCCESS:
            return "reached"
        if out.code == ServoStatus.PREEMPTED:
            raise Preempted()
        if out.code in (ServoStatus.MARKER_LOST, ServoStatus.NO_TARGET) and \
                ud["reaims"] < self.cfg.max_reaims:
            self.recover(ud, ctx, "servo: %s" % out.message, "check the tags again", MARKER_LOST)
            return "marker_lost"
        code = {ServoStatus.MARKER_LOST: MARKER_LOST, ServoStatus.NO_TARGET: MARKER_LOST,
                ServoStatus.SERVO_TIMEOUT: SERVO_TIMEOUT,
                ServoStatus.KINEMATIC_LIMIT: KINEMATIC_LIMIT}.get(out.code, ABORTED)
        if code in (KINEMATIC_LIMIT, SERVO_TIMEOUT) and \
                len(ud["excluded"]) < self.cfg.max_candidates:
            self.recover(ud, ctx, "servo %s: %s" % (out.code_name, out.message),
                         "back off, next pregrasp candidate", code)
            return "next_candidate"
        self.fail(ud, code, "servo %s: %s" % (out.code_name, out.message))
        return {MARKER_LOST: "marker_lost", SERVO_TIMEOUT: "servo_timeout",
                KINEMATIC_LIMIT: "kinematic_limit"}.get(code, "aborted")


class OpenLoopApproach(GraspState):
    """The reference's baseline: the hand to the grasp point through the believed kinematics."""
    name, outcomes = "OPEN_LOOP_APPROACH", ("reached", "kinematic_limit")

    def execute(self, ud, ctx):
        grasp = np.asarray(ud["grasp_pose"])
        self.robot.set_servo_goal_offset(grasp[:3, 3] - np.asarray(ud["target"]))  # the report
        out = self.robot.move_hand_to(grasp[:3, 3], ctx)
        error = self.robot.measured_error()       # camera-measured, for the report only
        if math.isfinite(error):
            ud["final_error"] = error
        if not out.success:
            self.fail(ud, KINEMATIC_LIMIT, "open-loop approach: %s" % out.message)
            return "kinematic_limit"
        return "reached"


class CloseGripper(GraspState):
    name, outcomes = "CLOSE_GRIPPER", ("holding", "empty", "grasp_failed")

    def execute(self, ud, ctx):
        out = self.robot.set_fingers(100.0, ctx)
        if not out.success:
            self.fail(ud, ABORTED, "closing the fingers: %s" % out.message)
            return "aborted"
        if _empty(out.positions, self.cfg.empty_closure):
            return _regrasp_or_fail(self, ud, ctx, "fingers closed on nothing (%s)"
                                    % _fmt(out.positions))
        return "holding"


class LiftAndLower(GraspState):
    """Lift, check the object rose with the hand and the fingers still hold something, lower it
    back.

    The camera's check (`lift_check`): the object's g is measured afresh with the fingers
    closed (hand still) and again once the hand is up (the look overlaps `lift_hold`), both
    through the same head camera that has not moved, so calibration errors cancel in the
    difference. It rose less than `lift_rise_fraction` of the hand's rise: the object stayed on
    the table (tipped over while the fingers closed, the fingers resting on its rim short of
    `empty_closure`, or dropped) -> retry or GRASP_FAILED. Not seen after the lift (the hand
    hides it, or it fell out of view, or lies farther from where it stood than the localizer's
    association_distance): the fingers decide, as without the check. Fingers closed on
    nothing: dropped, whatever the camera saw."""
    name, outcomes = "LIFT_AND_LOWER", ("verified", "empty", "grasp_failed")

    def execute(self, ud, ctx):
        cfg = self.cfg
        start_z = self.robot.believed_hand_position()[2]
        before = self._look(ud, ctx, ud["target"]) if cfg.lift_check else None
        for height in (cfg.lift_height, cfg.lift_height / 2):
            # half the lift still tells a held object from an empty hand; a straight line up
            # can end at a joint limit where the grasp was chosen close to one
            up = self.robot.move_hand_relative(np.array([0.0, 0.0, height]), ctx)
            if up.success:
                break
            ctx.log.warning("lift of %.0f mm failed: %s", 1000 * height, up.message)
        raised = self.robot.believed_hand_position()[2] - start_z
        if not up.success and raised < cfg.lift_height / 4:
            self.fail(ud, ABORTED, "lift: %s" % up.message)
            return "aborted"
        t_up = ctx.now()
        # the fresh g before the lift, else the one measured before the approach
        reference = None if before is None else before.point
        if reference is None and ud["target"] is not None:
            reference = np.asarray(ud["target"], float)
        after = self._look(ud, ctx, reference) if cfg.lift_check else None
        ctx.sleep(max(0.0, cfg.lift_hold - (ctx.now() - t_up)))
        check = self.robot.set_fingers(100.0, ctx)            # re-squeeze: reports the closure
        held = check.success and not _empty(check.positions, cfg.empty_closure)
        stayed = self._stayed_on_table(ud, ctx, before is not None, reference, after,
                                       raised) if cfg.lift_check else ""
        # put it back down, stopping lower_gap above where it stood: an object that slipped a
        # little in the fingers touches the table first, and pushing on would only jam the arm
        raised = self.robot.believed_hand_position()[2] - start_z
        down = self.robot.move_hand_relative(
            np.array([0.0, 0.0, -max(0.0, raised - cfg.lower_gap)]), ctx)
        if not held:
            return _regrasp_or_fail(self, ud, ctx, "object dropped during the lift (%s)"
                                    % _fmt(check.positions))
        if stayed:
            return _regrasp_or_fail(self, ud, ctx, "the object stayed on the table during the "
                                    "lift: %s (fingers %s)" % (stayed, _fmt(check.positions)))
        if not down.success:     # verified already; releasing from a little higher is fine
            ctx.log.warning("lowering stopped short: %s", down.message)
        return "verified"

    def _look(self, ud, ctx, near):
        """The object's g now (Observation, base_link) from fresh detections within
        lift_check_radius of `near`, or None."""
        if near is None:
            return None
        return self.robot.observe_target_afresh(
            ctx, ud["object_class"], self.cfg.lift_check_frames, self.cfg.lift_check_timeout,
            near=np.asarray(near, float), radius=self.cfg.lift_check_radius)

    def _stayed_on_table(self, ud, ctx, fresh, reference, after, raised):
        """Why the object did not rise with the hand ("" when it did or was not seen): its g
        after the lift (`after`) against `reference` (base_link; fresh: seen just before the
        lift, else g measured before the approach)."""
        if after is None or reference is None:
            ctx.log.warning("lift check: the %s not seen after the lift (the hand may hide it): "
                            "the fingers decide", ud["object_class"])
            return ""
        if not fresh:
            ctx.log.info("lift check: no fresh view before the lift; comparing with g measured "
                         "before the approach")
        if raised < self.cfg.lift_height / 4:
            ctx.log.warning("lift check: the hand rose only %.0f mm: the fingers decide",
                            1000 * raised)
            return ""
        rise = float(after.point[2] - reference[2])
        need = self.cfg.lift_rise_fraction * raised
        text = "its g rose %.0f mm while the hand rose %.0f mm (%.0f mm needed)" % (
            1000 * rise, 1000 * raised, 1000 * need)
        if rise >= need:
            ctx.log.info("lift check: %s: lifted", text)
            return ""
        ctx.log.info("lift check: %s: stayed on the table", text)
        return text


class SetFingers(GraspState):
    """Open the fingers (after the verification, or to retry)."""
    outcomes = ("opened",)

    def __init__(self, robot, config, name):
        self.name = name
        super().__init__(robot, config)

    def execute(self, ud, ctx):
        out = self.robot.set_fingers(0.0, ctx)
        if not out.success:
            self.fail(ud, ABORTED, "opening the fingers: %s" % out.message)
            return "aborted"
        return "opened"


class BackOff(GraspState):
    """Move the hand back along the approach (before a retry or after releasing)."""
    outcomes = ("done",)

    def __init__(self, robot, config, name, distance):
        self.name = name
        super().__init__(robot, config)
        self.distance = distance

    def execute(self, ud, ctx):
        if ud["grasp_pose"] is not None and self.distance > 0:
            out = self.robot.move_hand_relative(-self.distance * self.approach_axis(ud), ctx)
            if not out.success:     # not fatal: the planner plans from wherever the arm is
                ctx.log.warning("back-off along the approach failed: %s", out.message)
        return "done"


class GoToResting(GraspState):
    name, outcomes = "GO_TO_RESTING", ("done",)

    def execute(self, ud, ctx):
        # up first: a joint-space path to the resting pose from near the table top can sweep
        # the hand through the table or the object; to rest_clearance above the grasp: what
        # the retreat along an angled or top-down approach rose already counts (issue 18)
        raise_by = rest_raise(self.cfg.rest_clearance, self.robot.believed_hand_position(),
                              ud["grasp_pose"])
        if raise_by > 0.0:
            up = self.robot.move_hand_relative(np.array([0.0, 0.0, raise_by]), ctx)
            if not up.success:
                ctx.log.warning("raising the hand before resting failed: %s", up.message)
        out = self.robot.go_to_named_pose(self.cfg.resting_pose, ctx)
        note = ""
        if not out.success:      # the object was grasped and verified: report it, and why
            note = "; the arm stopped short of '%s': %s" % (self.cfg.resting_pose, out.message)
            ctx.log.warning("grasp done but not at rest: %s", out.message)
        self.fail(ud, SUCCESS, "grasped and verified the %s%s%s" % (
            ud["object_class"], " after %d recoveries" % len(ud["recoveries"])
            if ud["recoveries"] else "", note))
        return "done"


MIN_RAISE = 0.01     # m, a smaller raise before resting is not worth a motion


def rest_raise(clearance, hand, grasp_pose):
    """m to raise the hand (base_link z) before the move to rest so that it stands `clearance`
    above the grasp (grasp_pose: 4x4, base_link; None: the whole clearance): the retreat along
    an angled approach has risen part of it, a top-down one all of it. 0 below MIN_RAISE."""
    if grasp_pose is None:
        return clearance
    rise = float(np.asarray(hand, float)[2] - np.asarray(grasp_pose, float)[2, 3])
    raise_by = min(clearance, max(0.0, clearance - rise))
    return raise_by if raise_by >= MIN_RAISE else 0.0


def sweep_order(pans, head_pan):
    """The sweep's pans from the end nearer the head's pan (rad; None: as given): the head
    turns over the range once instead of first crossing it."""
    pans = sorted(float(p) for p in pans)
    if head_pan is not None and abs(head_pan - pans[-1]) < abs(head_pan - pans[0]):
        pans.reverse()
    return pans


def _empty(positions, threshold):
    return len(positions) > 0 and min(positions) >= threshold


def _fmt(positions):
    return "closure " + "/".join("%.0f" % p for p in positions)


def _pans(pans):
    return ", ".join("%+.2f" % p for p in pans)


def _regrasp_or_fail(state, ud, ctx, why):
    if ud["regrasps"] < state.cfg.max_regrasps:
        ud["regrasps"] += 1
        ud["excluded"] = []              # the object may have moved: every approach again
        ud["look_again"], ud["grasp_failure"] = True, why
        state.recover(ud, ctx, why, "open, back off, re-measure, retry from a pregrasp",
                      GRASP_FAILED)
        return "empty"
    state.fail(ud, GRASP_FAILED, why + ("; %d retry(ies) used" % ud["regrasps"]
                                       if ud["regrasps"] else ""))
    return "grasp_failed"


MACHINE_OUTCOMES = tuple(OUTCOME_CODES)


def build_grasp_machine(robot: GraspRobot, config: GraspConfig, clock, sleep, logger=None):
    """The pipeline's StateMachine (run it with new_userdata(object_class))."""
    c = config
    sm = StateMachine(outcomes=MACHINE_OUTCOMES, input_keys=GraspState.input_keys,
                      output_keys=GraspState.output_keys, clock=clock, sleep=sleep,
                      logger=logger)
    common = {"preempted": "preempted", "aborted": "aborted"}
    approach = "VISUAL_SERVO" if c.visual_feedback else "OPEN_LOOP_APPROACH"
    sm.add("START_LOCALIZER", StartLocalizer(robot, c),
           dict(common, started="SWEEP_HEAD", unknown_class="unknown_class"))
    sm.add("SWEEP_HEAD", SweepHead(robot, c),
           dict(common, detected="TURN_HEAD_TO_OBJECT", not_detected="not_detected"))
    sm.add("TURN_HEAD_TO_OBJECT", TurnHeadToObject(robot, c),
           dict(common, aimed="MOVE_TO_PREGRASP", not_detected="grasp_failed",
                lost="RESWEEP"))
    sm.add("RESWEEP", Resweep(robot, c),
           dict(common, detected="TURN_HEAD_TO_OBJECT", not_detected="grasp_failed"))
    sm.add("MOVE_TO_PREGRASP", MoveToPregrasp(robot, c),
           dict(common, reached="CHECK_TAGS", no_pregrasp="no_pregrasp",
                planning_failed="planning_failed", exhausted="recovery_exhausted",
                reposition="REPOSITION_BASE", show_tags="SHOW_TAGS"))
    sm.add("REPOSITION_BASE", RepositionBase(robot, c),
           dict(common, moved="SWEEP_HEAD", stay="no_pregrasp"))
    sm.add("CHECK_TAGS", CheckTags(robot, c),
           dict(common, visible=approach, next_candidate="BACK_OFF"))
    sm.add("BACK_OFF", BackOff(robot, c, "BACK_OFF", c.back_off),
           dict(common, done="SHOW_TAGS"))
    sm.add("SHOW_TAGS", ShowTags(robot, c),
           dict(common, shown="MOVE_TO_PREGRASP", skipped="MOVE_TO_PREGRASP"))
    sm.add("VISUAL_SERVO", VisualServo(robot, c),
           dict(common, reached="CLOSE_GRIPPER", marker_lost="CHECK_TAGS",
                next_candidate="BACK_OFF", servo_timeout="servo_timeout",
                kinematic_limit="kinematic_limit"))
    sm.add("OPEN_LOOP_APPROACH", OpenLoopApproach(robot, c),
           dict(common, reached="CLOSE_GRIPPER", kinematic_limit="kinematic_limit"))
    sm.add("CLOSE_GRIPPER", CloseGripper(robot, c),
           dict(common, holding="LIFT_AND_LOWER", empty="OPEN_FOR_RETRY",
                grasp_failed="grasp_failed"))
    sm.add("LIFT_AND_LOWER", LiftAndLower(robot, c),
           dict(common, verified="OPEN_GRIPPER", empty="OPEN_FOR_RETRY",
                grasp_failed="grasp_failed"))
    sm.add("OPEN_FOR_RETRY", SetFingers(robot, c, "OPEN_FOR_RETRY"),
           dict(common, opened="RETRY_BACK_OFF"))
    sm.add("RETRY_BACK_OFF", BackOff(robot, c, "RETRY_BACK_OFF", c.back_off),
           dict(common, done="TURN_HEAD_TO_OBJECT"))
    sm.add("OPEN_GRIPPER", SetFingers(robot, c, "OPEN_GRIPPER"),
           dict(common, opened="RETREAT"))
    sm.add("RETREAT", BackOff(robot, c, "RETREAT", c.retreat), dict(common, done="GO_TO_RESTING"))
    sm.add("GO_TO_RESTING", GoToResting(robot, c), dict(common, done="succeeded"))
    return sm


def object_position(ud):
    """(x, y, z) m, base_link, of the object the request went for: the grasp point (the
    planner's centre estimate) once a pregrasp was chosen for the current g, else g; NaN when
    none was found."""
    if ud.get("grasp_pose") is not None:
        return tuple(float(v) for v in np.asarray(ud["grasp_pose"])[:3, 3])
    if ud.get("target") is not None:
        return tuple(float(v) for v in np.asarray(ud["target"])[:3])
    return (math.nan,) * 3


def result_code(outcome, ud):
    """(code, message) of a finished machine run: the outcome's code unless a state set a more
    specific one (e.g. MARKER_LOST when the recoveries ran out of candidates)."""
    if outcome == "preempted":
        return PREEMPTED, ud.get("message") or "cancelled"
    if outcome == "succeeded":
        return SUCCESS, ud.get("message", "")
    code = ud.get("code", ABORTED)
    if code == SUCCESS or code is None:
        code = OUTCOME_CODES.get(outcome, ABORTED)
    message = ud.get("message") or ud.get("error") or outcome
    return code, message
