"""The pregrasp planning pipeline behind pregrasp_planner (ROS-free): one request from the object
point to the arm standing at the chosen pregrasp.

    target frame -> base_link; the support surface under the object point; the scene map with
    the target left out (the object's centre height and shape, handle included, measured from it
    first: planning.object_shape; then its measured body and handle grown by exclusion_margin,
    or without a measured shape a sphere of exclusion_radius, leave the map, and a neighbour
    closer than that sphere stays an obstacle); the pregrasp choice (PregraspSelector); a start the
    map calls in collision cleared around the arm; the retract configuration behind the
    pregrasp; RRT-Connect (JointSpacePlanner) and the last centimetres straight along the
    approach (JointSpacePlanner.continue_straight), executed as one trajectory (when the line
    cannot be planned so, the arm stops behind the pregrasp and moves it from the joint states);
    the arrival check from the joint states. The map is fetched while the support surface is
    asked for.

The same pipeline also moves the arm to a joint goal (move_to_joints: a named pose of
config/arm_poses.yaml, e.g. resting, or explicit positions), planned against the whole map: the
start cleared around the arm as above, RRT-Connect, execution, the arrival check. The grasp
pipeline goes to rest this way (the MoveToJoints action), so the hand does not sweep through the
table or the object as the straight joint move can.

The same pipeline chooses where the mobile base should stand for an object out of the arm's
comfortable reach (choose_standing_pose: planning.standing_pose over the selector's
count_qualifying, the table's plane and near edge from the surface port; nothing moves), under
the same one-request-at-a-time rule.

Every reply carries a vs_grasping/PlanningStatus code and a message (the standing-pose choice:
ChooseStandingPose's codes). The robot, the map, the
clock and the logger are injected ports (nodes/pregrasp_planner.py wires them to ROS; the tests
use fakes):
  arm        PlannerArm: joint_positions(), continuous, execute(trajectory, goal_tolerance,
             preempted), move_eef_relative(x, y, z, preempted) (both -> .success, .message)
  scene_map  SceneMap: get() -> MapSnapshot, raises MapUnavailable(message)
  frames     callable(frame) -> 4x4 pose of `frame` in base_link; raises LookupError(message)
  surface_source  callable(point (3,) base_link) -> the support surface under it (an object with
             height_at / signed_distance / normal, e.g. mapping.support_surface.SupportSurface)
             or None; may raise LookupError(message). None as the port, a None reply or an error:
             the prior pregrasp.table_height is used, with a warning saying so. The plane comes
             through the same believed camera transform as the object point, so it measures the
             table clearance, the object's centre height and its top (a camera mount error of a
             few degrees moves both together; a fixed table height would not move)
  aim_head   callable(pan rad) or None: the head is turned to the pan the tag visibility was
             checked with before the arm moves
  sleep      callable(seconds) of the robot's clock
  named_poses  {name: joint positions (rad)}: the poses a joint goal may name
  corrected_models  callable(C) -> (selector, checker, planner) over the model with the arm
             moved by C (4x4, base_link; real = C x model), or None: a request that carries an
             arm correction (the grasp pipeline's online correction from the wrist tags) is then
             refused. The last corrected set is kept while requests bring the same C.
Frames and units: base_link, m, rad, s.
"""
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from vs_grasping.msg import PlanningStatus
from vs_grasping.planning.arm_motion import shortest_goal
from vs_grasping.planning.object_shape import measure_object_shape
from vs_grasping.planning.pregrasp import HorizontalPlane, centre_height_from_map
from vs_grasping.planning import standing_pose
from vs_grasping.robot.names import ARM_JOINTS, BASE_FRAME

SETTLE_AFTER_MOVE = 0.2      # s after the planned trajectory when the approach line is moved on
                             # its own (from the joint states then: the arm must stand)


@dataclass
class PregraspRequest:
    """One request (the PlanPregrasp service's / PlanAndExecutePregrasp action's fields)."""
    target: Sequence[float]               # m, the object point g in `frame`
    frame: str = BASE_FRAME               # "" = base_link
    object_class: str = ""
    half_depth: float = 0.0               # m; <= 0: the class's from the parameters
    exclusion_radius: float = 0.0         # m; <= 0: the parameters'
    exclude_approaches: Sequence[float] = ()   # rad, flat (yaw, pitch, roll) triplets
    execute: bool = False
    arm_correction: Optional[np.ndarray] = None   # 4x4 base_link, real arm = C x model; None


@dataclass
class PregraspReply:
    """The reply's fields (code: PlanningStatus). Poses 4x4 in base_link, None when not chosen."""
    code: int = PlanningStatus.SUCCESS
    message: str = ""
    rule: str = ""
    pregrasp: Optional[np.ndarray] = None
    grasp: Optional[np.ndarray] = None
    approach: list = field(default_factory=list)
    q_pregrasp: list = field(default_factory=list)
    head_pan: float = 0.0
    tag: int = -1
    planning_time: float = 0.0
    trajectory_duration: float = 0.0
    final_error: float = 0.0


@dataclass
class JointGoalRequest:
    """A move to a joint goal (the MoveToJoints action's fields): a named pose or positions."""
    pose_name: str = ""                   # a named pose; "" = positions
    positions: Sequence[float] = ()       # rad, ARM_JOINTS order (with no pose_name)
    arm_correction: Optional[np.ndarray] = None   # 4x4 base_link, real arm = C x model; None


@dataclass
class StandingPoseRequest:
    """One standing-pose request (the ChooseStandingPose service's fields)."""
    target: Sequence[float]               # m, the object point g in `frame`
    frame: str = BASE_FRAME               # "" = base_link
    object_class: str = ""
    arm_correction: Optional[np.ndarray] = None   # 4x4 base_link, real arm = C x model; None
    here_failed: bool = False             # no pregrasp qualified here with the map: no STAY


@dataclass
class JointGoalReply:
    """The reply's fields (code: PlanningStatus)."""
    code: int = PlanningStatus.SUCCESS
    message: str = ""
    goal: list = field(default_factory=list)      # rad, the joint goal the arm was sent to
    planning_time: float = 0.0                    # s, RRT-Connect
    trajectory_duration: float = 0.0              # s
    final_error: float = 0.0                      # rad, largest joint distance after the move


@dataclass
class MapSnapshot:
    occupied: np.ndarray                  # (N, 3) m, occupied voxel centres in base_link
    resolution: float                     # m, voxel edge


class MapUnavailable(Exception):
    """The scene map could not be had (its text is the reply's message)."""


class SceneMap:
    """Port: the scene map, with the exclusions the map holds applied."""

    def get(self) -> MapSnapshot:
        raise NotImplementedError


class PlannerArm:
    """Port: the arm (the ROS implementation: nodes.manipulation.KinovaManipulation)."""
    continuous = ()                       # bool per joint: continuous joints

    def joint_positions(self):            # rad; RuntimeError without joint states
        raise NotImplementedError

    def execute(self, trajectory, goal_tolerance=0.0, preempted=None):
        raise NotImplementedError

    def move_eef_relative(self, x, y, z, preempted=None):
        raise NotImplementedError


def _reply_helpers(out, log, feedback):
    """(fail, say) for one request: fail(code, message) sets the reply's status, logs it and
    returns the reply; say(state, message) sends feedback when the caller wants it."""
    def fail(code, message):
        out.code, out.message = code, message
        log.warning("%s", message)
        return out

    def say(state, message):
        if feedback is not None:
            feedback(state, message)
    return fail, say


def _no_frames(frame):
    raise LookupError("no transforms available for frame '%s'" % frame)


class PregraspPipeline:
    """params: planning.params.PlannerSections (pregrasp_planner's); selector: PregraspSelector,
    checker: its ArmCollisionChecker, planner: JointSpacePlanner (all over the believed model)."""

    def __init__(self, params, selector, checker, planner, arm, scene_map, sleep,
                 frames=_no_frames, aim_head=None, logger=None, surface_source=None,
                 corrected_models=None, named_poses=None):
        self.params = params
        self.models = (selector, checker, planner)          # the believed model's
        self.selector, self.checker, self.planner = self.models   # the request's (run())
        self.corrected_models = corrected_models
        self.named_poses = dict(named_poses or {})
        self._corrected = (None, None)                      # (C, its models): the last one
        self.surface_source = surface_source
        self.arm, self.scene_map, self.sleep = arm, scene_map, sleep
        self.frames, self.aim_head = frames, aim_head
        self.log = logger or logging.getLogger(__name__)
        self._busy = threading.Lock()
        # the map is fetched while the support surface is asked for (both are octomap_builder
        # services: 0.4-3.5 s of wall time each on the loaded 2-core machine, issue 18)
        self._map_fetcher = ThreadPoolExecutor(max_workers=1,
                                               thread_name_prefix="pregrasp_map")

    def serve(self, req: PregraspRequest, feedback=None, preempted=lambda: False):
        """run() for one request at a time: another one meanwhile is answered at once
        (INVALID_REQUEST, busy)."""
        return self._one_at_a_time(self.run, PregraspReply, req, feedback, preempted)

    def serve_joint_goal(self, req: JointGoalRequest, feedback=None, preempted=lambda: False):
        """move_to_joints() under the same one-request-at-a-time rule as serve()."""
        return self._one_at_a_time(self.move_to_joints, JointGoalReply, req, feedback, preempted)

    def serve_standing_pose(self, req: StandingPoseRequest):
        """choose_standing_pose() under the same one-request-at-a-time rule as serve(): while
        another request runs (an arm that moves would change the answer) it is answered at once,
        INVALID_REQUEST, busy."""
        def busy(code, message):
            return standing_pose.StandingPoseChoice(standing_pose.INVALID_REQUEST, message)
        return self._one_at_a_time(lambda r, _f, _p: self.choose_standing_pose(r), busy, req,
                                   None, None)

    def _one_at_a_time(self, handler, reply_type, req, feedback, preempted):
        if not self._busy.acquire(blocking=False):
            return reply_type(code=PlanningStatus.INVALID_REQUEST,
                              message="busy with another request")
        try:
            return handler(req, feedback, preempted)
        finally:
            self._busy.release()

    def choose_standing_pose(self, req: StandingPoseRequest):
        """Where base_link should stand to grasp the object at req.target: a
        standing_pose.StandingPoseChoice (goal in the current base_link). The table's plane and
        near edge come from the surface port (none, or a plane without an edge: NO_SURFACE; the
        prior table height has no edge); the object's centre height from the map when it has
        one; each pose's count is the selector's count_qualifying (for the corrected arm when the
        request carries a correction), capped at standing_pose.candidates_cap over the first
        candidates_max candidates."""
        t0 = time.monotonic()
        params = self.params.standing_pose

        def fail(code, message):
            self.log.warning("standing pose: %s", message)
            return standing_pose.StandingPoseChoice(code, message,
                                                    planning_time=time.monotonic() - t0)
        try:
            selector = self.models_for(req.arm_correction)[0]
        except ValueError as e:
            return fail(standing_pose.INVALID_REQUEST, str(e))
        try:
            g = self._target_in_base(req)
        except ValueError as e:
            return fail(standing_pose.INVALID_REQUEST, str(e))
        if self.surface_source is None:
            return fail(standing_pose.NO_SURFACE, "no support surface port")
        try:
            surface = self.surface_source(g)
        except LookupError as e:
            return fail(standing_pose.NO_SURFACE, "support surface: %s" % e)
        edge = getattr(surface, "near_edge", None)
        if surface is None or edge is None:
            return fail(standing_pose.NO_SURFACE, "no support surface with a near edge under "
                        "the object")
        half_depth = self.params.half_depth_for(req.object_class)
        shape = None
        try:
            snapshot = self.scene_map.get()
            occ = np.asarray(snapshot.occupied, dtype=float).reshape(-1, 3)
            height = centre_height_from_map(occ, selector.object_centre(g, half_depth),
                                            half_depth + 0.02, surface, snapshot.resolution)
            if height is not None:
                g[2] = height
            # as serve measures it: a pose from which the fingers clear the handle counts more
            shape = self._measure_shape(selector, occ, g, surface, half_depth,
                                        snapshot.resolution)
            if shape is not None and not shape.measured:
                shape = None
        except MapUnavailable as e:
            self.log.info("standing pose: no map for the object's centre height (%s); the "
                          "object point's height is used", e)

        def count(point, plane, pose_shape=None):
            return selector.count_qualifying(point, half_depth, plane,
                                             cap=params.candidates_cap,
                                             max_evaluated=params.candidates_max,
                                             shape=pose_shape)[0]
        choice = standing_pose.choose_standing_pose(g, surface, edge[0], edge[1], count, params,
                                                    shape=shape, here_failed=req.here_failed)
        if req.here_failed and shape is not None and shape.handle is not None and \
                choice.code in (standing_pose.STAY, standing_pose.NO_POSE):
            # nothing here, and no pose clears the handle (a tall mug out of reach with its
            # handle towards the robot): a pose the grasp reaches with the handle's fallbacks
            # beats staying where nothing qualifies
            self.log.info("standing pose: %s; counting the candidates near the handle too",
                          choice.message)
            choice = standing_pose.choose_standing_pose(
                g, surface, edge[0], edge[1], count, params,
                shape=replace(shape, handle=None), here_failed=True)
        choice.planning_time = time.monotonic() - t0
        self.log.info("standing pose: %s", choice.message)
        return choice

    def _measure_shape(self, selector, occ, g, surface, half_depth, resolution):
        """The object's ObjectShape from the map's occupied centres around g (the horizontal
        line of sight from the head's pan axis through g), or None when shapes are not
        measured (pregrasp.measure_shape) or the map is empty."""
        if not self.params.pregrasp.measure_shape or not len(occ):
            return None
        sight = (selector.object_centre(g, half_depth) - g)[:2]
        return measure_object_shape(occ, g, surface, sight, half_depth, resolution,
                                    self.params.pregrasp.object_shape)

    def _target_in_base(self, req):
        """The request's target point (req.target in req.frame) in base_link, m; ValueError
        saying why not (not finite, an unknown frame)."""
        g = np.array(req.target, dtype=float).reshape(3)
        if not np.all(np.isfinite(g)):
            raise ValueError("target point is not finite")
        frame = req.frame or BASE_FRAME
        if frame != BASE_FRAME:
            try:
                t = self.frames(frame)
            except LookupError as e:
                raise ValueError("target frame: %s" % e)
            g = t[:3, :3] @ g + t[:3, 3]
        return g

    def models_for(self, correction):
        """(selector, checker, planner) for an arm correction C (None: the believed model's);
        raises ValueError when no corrected models can be had."""
        if correction is None:
            return self.models
        c = np.asarray(correction, float)
        if c.shape != (4, 4) or not np.all(np.isfinite(c)) or \
                not np.allclose(c[:3, :3] @ c[:3, :3].T, np.eye(3), atol=1e-6):
            raise ValueError("arm correction is not a rigid transform (a unit quaternion and "
                             "a finite position)")
        if self.corrected_models is None:
            raise ValueError("this planner cannot apply arm corrections")
        last, models = self._corrected
        if last is None or np.abs(last - c).max() > 1e-9:
            models = self.corrected_models(c)
            self._corrected = (c.copy(), models)
        return models

    def run(self, req: PregraspRequest, feedback=None, preempted=lambda: False):
        """Serve one request; returns a PregraspReply (status code + message always set).
        feedback(state, message) is called at each stage; preempted() is polled between them
        and while the arm moves (the arm is stopped, the reply PREEMPTED)."""
        out = PregraspReply()
        fail, say = _reply_helpers(out, self.log, feedback)
        try:
            self.selector, self.checker, self.planner = self.models_for(req.arm_correction)
        except ValueError as e:
            return fail(PlanningStatus.INVALID_REQUEST, str(e))
        # the arm's own Cartesian moves go through the believed model: a base_link direction
        # of the corrected world is turned into the model's
        to_model = np.eye(3) if req.arm_correction is None else \
            np.asarray(req.arm_correction, float)[:3, :3].T

        try:
            g = self._target_in_base(req)
        except ValueError as e:
            return fail(PlanningStatus.INVALID_REQUEST, str(e))
        half_depth = req.half_depth if req.half_depth > 0 else \
            self.params.half_depth_for(req.object_class)
        radius = req.exclusion_radius if req.exclusion_radius > 0 else self.params.exclusion_radius

        # the map (with the target's neighbourhood left out below), fetched meanwhile
        fetching = self._map_fetcher.submit(self.scene_map.get)
        surface = self.support_surface(g)
        try:
            snapshot = fetching.result()
        except MapUnavailable as e:
            return fail(PlanningStatus.NO_MAP, str(e))
        resolution = snapshot.resolution
        occ = np.asarray(snapshot.occupied, dtype=float).reshape(-1, 3)
        centre = self.selector.object_centre(g, half_depth)
        measured_z = float(g[2])       # a point on the object: its top is at least this high
        height = centre_height_from_map(occ, centre, half_depth + 0.02, surface, resolution)
        if height is not None and abs(height - g[2]) > 0.005:
            self.log.info("object centre height %.3f m from the map (g at %.3f m)", height, g[2])
            g[2] = height
            centre = self.selector.object_centre(g, half_depth)
        shape = self._measure_shape(self.selector, occ, g, surface, half_depth, resolution)
        if shape is not None:
            self.log.info("object shape: %s", shape.message)
        target = occ[:0]
        if len(occ):
            # the target's own voxels are no obstacle to the choice (the hand goes there); a
            # neighbour is. The path to the pregrasp goes round them (_plan_round_target)
            if shape is not None and shape.measured and req.exclusion_radius <= 0:
                own = shape.contains(occ, self.params.pregrasp.exclusion_margin)
            else:
                own = np.linalg.norm(occ - centre, axis=1) < radius
            occ, target = occ[~own], occ[own]
        self.checker.set_obstacles(occ, resolution)

        say("choosing", "choosing a pregrasp among the candidates")
        flat = list(req.exclude_approaches)
        if len(flat) % 3:
            return fail(PlanningStatus.INVALID_REQUEST, "exclude_approaches needs (yaw, pitch, "
                        "roll) triplets, got %d values" % len(flat))
        exclude = [flat[i:i + 3] for i in range(0, len(flat), 3)]
        choice = self.selector.select(g, half_depth=half_depth, exclude=exclude, surface=surface,
                                      shape=shape, min_top=measured_z)
        if not choice.success:
            return fail(PlanningStatus.NO_PREGRASP, choice.message)
        # which candidate and where: what an episode's failure is read from (wide_table's tall
        # mugs closed 3 cm above the map's centre height, and no log said on which approach)
        self.log.info("pregrasp chosen: %s; grasp at (%.3f, %.3f, %.3f) m for g (%.3f, %.3f, "
                      "%.3f)", choice.message, *choice.grasp_pose[:3, 3], *g)
        out.rule, out.pregrasp, out.grasp = choice.rule, choice.pregrasp_pose, choice.grasp_pose
        out.approach, out.q_pregrasp = list(choice.candidate.approach), list(choice.q_pregrasp)
        out.head_pan, out.tag = choice.head_pan, choice.tag
        if preempted():
            return fail(PlanningStatus.PREEMPTED, "preempted before planning")

        say("planning", "RRT-Connect to the pregrasp")
        try:
            q0, occ = self._free_start(occ, resolution)
        except RuntimeError as e:
            return fail(PlanningStatus.EXECUTION_FAILED, str(e))
        # the map near the target is left out: plan to a point behind the pregrasp and go the
        # last centimetres straight along the approach, so the open fingers never sweep sideways
        # into the object
        retract = self.params.execution.approach_retract
        q_goal, approach = choice.q_pregrasp, None
        if retract > 0.0:
            behind = self.selector.behind(choice, retract)
            if behind is not None:
                q_goal, approach = behind
            else:
                self.log.warning("no free configuration %.2f m behind the pregrasp; planning "
                                 "straight to it", retract)
        plan = self._plan_round_target(q0, q_goal, choice.q_pregrasp, occ, target, resolution)
        out.planning_time = plan.planning_time
        if not plan.success:
            return fail(PlanningStatus.PLANNING_FAILED, plan.message)
        via_behind = approach is not None
        if via_behind:
            # the straight approach planned now, while nothing moves, and sent with the path
            # as one trajectory: the line starts the instant the arm is at rest behind the
            # pregrasp (before: a settle, the line's IK and a second goal there, 0.25-0.3 s of
            # sim time in the smoke grasps, issue 18)
            through = self.planner.continue_straight(plan, approach)
            if through.success:
                plan, approach = through, None
            else:
                self.log.info("the approach line stops behind the pregrasp: %s",
                              through.message)
        out.trajectory_duration = plan.trajectory.duration
        out.q_pregrasp = list(choice.q_pregrasp) if via_behind else list(plan.trajectory.goal)
        if not req.execute:
            out.message = "%s; planned %s (%.2f s), not executed" % (
                choice.message, plan.message, plan.trajectory.duration)
            return out
        if preempted():
            return fail(PlanningStatus.PREEMPTED, "preempted before execution")

        say("executing", "moving to the pregrasp (%.1f s)" % plan.trajectory.duration)
        if self.aim_head is not None:
            self.aim_head(choice.head_pan)
        outcome = self._execute(plan.trajectory, preempted,
                                settle=SETTLE_AFTER_MOVE if approach is not None else 0.0)
        if outcome is None:
            return fail(PlanningStatus.PREEMPTED, "preempted while moving; the arm was stopped")
        # where the trajectory ends: behind the pregrasp when the line is still to come
        arrival = plan.trajectory.goal if approach is not None else out.q_pregrasp
        if outcome.success and approach is not None:
            outcome = self.arm.move_eef_relative(*(to_model @ np.asarray(approach, float)),
                                                 preempted=preempted)
            if preempted():
                return fail(PlanningStatus.PREEMPTED, "preempted while moving; the arm was "
                            "stopped")
            arrival = choice.q_pregrasp
        err = self.arrival_error(arrival)
        out.final_error = err
        if not outcome.success:
            return fail(PlanningStatus.EXECUTION_FAILED, "trajectory action: %s" % outcome.message)
        if err > self.params.execution.arrival_tolerance:
            return fail(PlanningStatus.EXECUTION_FAILED, "arm stopped %.3f rad from the pregrasp"
                        % err)
        out.message = "%s; executed %s, arrived within %.4f rad" % (choice.message, plan.message,
                                                                   err)
        return out

    def move_to_joints(self, req: JointGoalRequest, feedback=None, preempted=lambda: False):
        """Plan (RRT-Connect against the whole scene map, for the corrected arm when the request
        carries a correction) and execute a move to a joint goal; returns a JointGoalReply.
        Nothing moves unless a collision-free path was found: NO_MAP without a map,
        PLANNING_FAILED without a path (the caller decides whether to move anyway)."""
        out = JointGoalReply()
        fail, say = _reply_helpers(out, self.log, feedback)

        if req.pose_name:
            if req.pose_name not in self.named_poses:
                return fail(PlanningStatus.INVALID_REQUEST, "unknown pose '%s' (known: %s)" % (
                    req.pose_name, ", ".join(sorted(self.named_poses)) or "none"))
            goal, what = self.named_poses[req.pose_name], "'%s'" % req.pose_name
        else:
            goal, what = req.positions, "the joint goal"
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if len(goal) != len(ARM_JOINTS) or not np.all(np.isfinite(goal)):
            return fail(PlanningStatus.INVALID_REQUEST, "a joint goal needs a pose name or %d "
                        "finite positions (rad), got %d" % (len(ARM_JOINTS), len(goal)))
        try:
            self.selector, self.checker, self.planner = self.models_for(req.arm_correction)
        except ValueError as e:
            return fail(PlanningStatus.INVALID_REQUEST, str(e))
        try:
            snapshot = self.scene_map.get()
        except MapUnavailable as e:
            return fail(PlanningStatus.NO_MAP, "no scene map to plan the move to %s: %s"
                        % (what, e))
        resolution = snapshot.resolution
        occ = np.asarray(snapshot.occupied, dtype=float).reshape(-1, 3)
        self.checker.set_obstacles(occ, resolution)
        say("planning", "RRT-Connect to %s" % what)
        try:
            q0, occ = self._free_start(occ, resolution)
        except RuntimeError as e:
            return fail(PlanningStatus.EXECUTION_FAILED, str(e))
        plan = self.planner.plan(q0, goal)
        out.planning_time = plan.planning_time
        if not plan.success:
            return fail(PlanningStatus.PLANNING_FAILED, "planning the move to %s: %s"
                        % (what, plan.message))
        out.goal = list(plan.trajectory.goal)
        out.trajectory_duration = plan.trajectory.duration
        if preempted():
            return fail(PlanningStatus.PREEMPTED, "preempted before execution")
        say("executing", "moving to %s (%.1f s)" % (what, plan.trajectory.duration))
        outcome = self._execute(plan.trajectory, preempted, settle=0.0)
        if outcome is None:
            return fail(PlanningStatus.PREEMPTED, "preempted while moving; the arm was stopped")
        out.final_error = err = self.arrival_error(plan.trajectory.goal)
        if not outcome.success:
            return fail(PlanningStatus.EXECUTION_FAILED, "moving to %s: trajectory action: %s"
                        % (what, outcome.message))
        if err > self.params.execution.arrival_tolerance:
            return fail(PlanningStatus.EXECUTION_FAILED, "arm stopped %.3f rad from %s"
                        % (err, what))
        out.message = "moved to %s: %s (planned in %.2f s, %.1f s), arrived within %.4f rad" % (
            what, plan.message, plan.planning_time, plan.trajectory.duration, err)
        return out

    def support_surface(self, g):
        """The support plane under the object point g (base_link), from the surface port; the
        horizontal plane at the prior table_height (with a warning) when there is none."""
        prior = self.params.pregrasp.table_height
        why = "no support surface port"
        if self.surface_source is not None:
            try:
                surface = self.surface_source(g)
                if surface is not None:
                    self.log.info("support surface under the object: %.3f m (tilt %.1f deg)",
                                  surface.height_at(g),
                                  np.degrees(np.arccos(np.clip(surface.normal[2], -1, 1))))
                    return surface
                why = "no support surface under the object"
            except LookupError as e:
                why = "support surface: %s" % e
        self.log.warning("%s; using the prior table height %.3f m (pregrasp/table_height)",
                         why, prior)
        return HorizontalPlane(prior)

    def arrival_error(self, q_goal):
        """Largest joint distance (rad) from the arm's joint positions to q_goal, whole turns of
        the continuous joints ignored; inf without joint states."""
        try:
            q = self.arm.joint_positions()
        except RuntimeError:
            return float("inf")
        return float(np.max(np.abs(q - shortest_goal(q, q_goal, self.arm.continuous))))

    def _execute(self, trajectory, preempted, settle):
        """The trajectory executed, then `settle` s (0: none; the trajectory action answers
        with the arm within goal_tolerance of the goal, and the arrival check's tolerance is
        wider): its outcome, or None when it was preempted (the arm port stops the arm)."""
        outcome = self.arm.execute(trajectory, goal_tolerance=self.params.execution.goal_tolerance,
                                   preempted=preempted)
        if preempted():
            return None
        if settle > 0.0:
            self.sleep(settle)
        return outcome

    def _plan_round_target(self, q0, q_goal, q_pregrasp, occ, target, resolution):
        """RRT-Connect from q0 to q_goal with the target's own voxels (left out of `occ` for
        the choice) as obstacles too: the path has no reason to pass through the object, and
        one that did knocked a bottle off the table on the way to a pregrasp planned straight
        (wide_table, no free configuration behind it). Through them as before when the start,
        the goal or the pregrasp touches them, or no path goes round them."""
        if len(target):
            self.checker.set_obstacles(np.concatenate([occ, target]), resolution)
            if all(self.checker.is_valid(q) for q in (q0, q_goal, q_pregrasp)):
                plan = self.planner.plan(q0, q_goal)
                if plan.success:
                    return plan
                self.log.info("no path round the target's own voxels (%s); planning through "
                              "them", plan.message)
                spent = plan.planning_time
            else:
                self.log.info("the start, goal or pregrasp touches the target's own voxels; "
                              "planning through them")
                spent = 0.0
            self.checker.set_obstacles(occ, resolution)
            plan = self.planner.plan(q0, q_goal)
            plan.planning_time += spent
            return plan
        return self.planner.plan(q0, q_goal)

    def _free_start(self, occ, resolution):
        """(q0, occ): the arm's joints now, and the map without the voxels next to the arm when
        it calls that start in collision (after a grasp the hand is among the object's and the
        table's voxels). RuntimeError without joint states."""
        q0 = self.arm.joint_positions()
        if len(occ) and not self.checker.is_valid(q0):
            occ = self._clear_around_arm(q0, occ, resolution)
        return q0, occ

    def _clear_around_arm(self, q0, occ, resolution):
        keep = self.checker.voxels_away_from(q0, occ, resolution)
        self.log.warning("the start configuration is in collision with the map; ignoring the "
                         "%d voxels next to the arm", int(np.sum(~keep)))
        occ = occ[keep]
        self.checker.set_obstacles(occ, resolution)
        return occ
