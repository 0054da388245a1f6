"""The pregrasp planning pipeline (planning/pregrasp_pipeline.py) driven through fake ports: no
ROS master, no simulator, no real planner. Success with the straight approach, no pregrasp,
planning failure, arrival miss, and the requests refused before anything moves; the planned
move to a joint goal (a named pose: the grasp pipeline's move to rest)."""
import os
from dataclasses import dataclass

import numpy as np
import pytest
import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.msg import PlanningStatus
from vs_grasping.params import fill_dataclass
from vs_grasping.planning.motion_planner import PLANNING_FAILED, SUCCESS, PlanResult
from vs_grasping.planning.params import PregraspPlannerParams
from vs_grasping.planning.pregrasp import NO_PREGRASP, Candidate, Plane, PregraspChoice
from vs_grasping.planning.pregrasp_pipeline import (JointGoalRequest, MapSnapshot, MapUnavailable,
                                                    PlannerArm, PregraspPipeline, PregraspRequest,
                                                    SceneMap)
from vs_grasping.robot.trajectory import JointTrajectory

Q_START = np.zeros(6)
Q_PREGRASP = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
Q_BEHIND = Q_PREGRASP - 0.05
G = np.array([0.60, -0.10, 0.82])
BACK = (0.0, 0.0, 0.06)                       # m, the straight move from behind to the pregrasp


@dataclass
class Moved:
    success: bool
    message: str = ""


class FakeArm(PlannerArm):
    """Goes where it is told, ending `miss` rad off on joint 1 (continuous joint 6 by a turn)."""
    continuous = np.array([False] * 5 + [True])

    def __init__(self, miss=0.0, execute_ok=True):
        self.q, self.miss, self.execute_ok = Q_START.copy(), miss, execute_ok
        self.calls = []

    def joint_positions(self):
        return self.q.copy()

    def execute(self, trajectory, goal_tolerance=0.0, preempted=None):
        self.calls.append(("execute", goal_tolerance))
        self.trajectories = getattr(self, "trajectories", []) + [trajectory]
        if not self.execute_ok:
            return Moved(False, "goal missed by 0.2 rad > tolerance 0.0175 rad")
        self.q = trajectory.goal.copy()
        if np.allclose(self.q, Q_PREGRASP):          # the approach line in the same trajectory
            self.q = Q_PREGRASP + np.r_[self.miss, 0, 0, 0, 0, 2 * np.pi]
        return Moved(True, "reached")

    def move_eef_relative(self, x, y, z, preempted=None):
        self.calls.append(("move_eef_relative", (x, y, z)))
        self.q = Q_PREGRASP + np.r_[self.miss, 0, 0, 0, 0, 2 * np.pi]
        return Moved(True, "reached")


class FakeMap(SceneMap):
    def __init__(self, occupied=np.zeros((0, 3)), error=None):
        self.occupied, self.error = occupied, error

    def get(self):
        if self.error:
            raise MapUnavailable(self.error)
        return MapSnapshot(self.occupied, 0.015)


class FakeSelector:
    def __init__(self, found=True, behind=True):
        self.found, self.has_behind = found, behind
        self.asked, self.surfaces, self.shapes = [], [], []

    def object_centre(self, g, half_depth):
        return np.asarray(g) + [half_depth, 0.0, 0.0]

    def select(self, g, half_depth, exclude, surface=None, shape=None, min_top=None):
        self.asked.append((np.array(g), half_depth, exclude))
        self.surfaces.append(surface)
        self.shapes.append(shape)
        self.min_tops = getattr(self, "min_tops", []) + [min_top]
        if not self.found:
            return PregraspChoice(NO_PREGRASP, "no pregrasp qualifies among 432 candidates")
        pose = np.eye(4)
        pose[:3, 3] = g
        return PregraspChoice(SUCCESS, "reference-horizontal pregrasp", "reference-horizontal",
                              Candidate(0.2, 0.0, 0.0, 1, False), pose, pose, Q_PREGRASP,
                              Q_PREGRASP, head_pan=-0.3, tag=1)

    def behind(self, choice, distance):
        return (Q_BEHIND, BACK) if self.has_behind else None


class FakeChecker:
    def __init__(self):
        self.obstacles = []

    def set_obstacles(self, occupied, resolution):
        self.obstacles.append(len(occupied))

    def is_valid(self, q):
        return True


class FakePlanner:
    """RRT-Connect's stand-in; continue_straight (through=True) goes on to Q_PREGRASP."""
    def __init__(self, ok=True, through=True):
        self.ok, self.through, self.goals, self.lines = ok, through, [], []

    def plan(self, q0, q_goal):
        self.goals.append(np.array(q_goal))
        if not self.ok:
            return PlanResult(PLANNING_FAILED, "RRT-Connect found no path in 2.0 s",
                              planning_time=2.0)
        traj = JointTrajectory([0.0, 3.0], [q0, q_goal])
        return PlanResult(SUCCESS, "RRT-Connect (3 waypoints)", trajectory=traj,
                          planning_time=0.4)

    def continue_straight(self, result, offset):
        self.lines.append((result.trajectory.goal.copy(), tuple(offset)))
        if not self.through:
            return PlanResult(PLANNING_FAILED, "straight line: in collision",
                              planning_time=result.planning_time)
        traj = JointTrajectory([0.0, 3.0, 3.4], [result.trajectory.positions[0],
                                                 result.trajectory.goal, Q_PREGRASP])
        return PlanResult(SUCCESS, result.message + ", then 6 cm straight (0.40 s)",
                          trajectory=traj, planning_time=result.planning_time)


class Logger:
    def __init__(self):
        self.lines = []

    def _log(self, msg, *args):
        self.lines.append(msg % args if args else msg)

    debug = info = warning = error = _log


def shipped_params():
    """pregrasp_planner's parameters as planning.launch loads them (config/planning.yaml)."""
    with open(os.path.join(PACKAGE_ROOT, "config", "planning.yaml")) as f:
        d = yaml.safe_load(f)
    d.pop("octomap")                     # octomap_builder's section: the node's reader skips it
    return fill_dataclass(PregraspPlannerParams, d, "pregrasp_planner")


def pipeline(arm=None, scene=None, selector=None, planner=None, surface_source=None):
    p = shipped_params()
    sleeps, heads = [], []
    pipe = PregraspPipeline(p, selector or FakeSelector(), FakeChecker(), planner or FakePlanner(),
                            arm or FakeArm(), scene or FakeMap(), sleep=sleeps.append,
                            aim_head=heads.append, logger=Logger(),
                            surface_source=surface_source)
    pipe.sleeps, pipe.heads = sleeps, heads
    return pipe


def request(**kw):
    kw.setdefault("target", G)
    kw.setdefault("object_class", "bottle")
    kw.setdefault("execute", True)
    return PregraspRequest(**kw)


def test_success_plans_behind_the_pregrasp_and_goes_the_last_centimetres_straight():
    """The path to behind the pregrasp and the straight line from there, planned before the arm
    moves, are one trajectory: no settle, IK or second goal between them (issue 18)."""
    arm, planner, selector = FakeArm(miss=0.01), FakePlanner(), FakeSelector()
    pipe = pipeline(arm=arm, planner=planner, selector=selector)
    states = []
    r = pipe.run(request(), feedback=lambda s, m: states.append(s))
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert states == ["choosing", "planning", "executing"]
    np.testing.assert_allclose(planner.goals[0], Q_BEHIND)           # planned to behind it
    assert len(planner.lines) == 1 and planner.lines[0][1] == BACK   # then the line from there
    np.testing.assert_allclose(planner.lines[0][0], Q_BEHIND)
    assert arm.calls == [("execute", pytest.approx(0.0175))]         # one motion
    np.testing.assert_allclose(arm.trajectories[0].goal, Q_PREGRASP)
    assert pipe.heads == [-0.3] and pipe.sleeps == []                # head aimed; no settle
    assert r.q_pregrasp == list(Q_PREGRASP) and r.approach == [0.2, 0.0, 0.0]
    assert r.final_error == pytest.approx(0.01)     # the continuous joint's whole turn ignored
    assert r.head_pan == -0.3 and r.tag == 1 and r.planning_time == 0.4
    assert r.trajectory_duration == 3.4 and "arrived within 0.0100 rad" in r.message
    assert "then 6 cm straight" in r.message
    assert selector.asked[0][1] == pytest.approx(0.0325)   # the class's half depth (bottle)


def test_a_line_that_cannot_continue_the_plan_is_moved_after_it_from_the_joint_states():
    """When the line cannot be planned with the path (its IK, or in collision), the arm stops
    behind the pregrasp, settles, and the line is moved from the joint states as before."""
    arm, planner = FakeArm(miss=0.01), FakePlanner(through=False)
    pipe = pipeline(arm=arm, planner=planner)
    r = pipe.run(request())
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert arm.calls == [("execute", pytest.approx(0.0175)), ("move_eef_relative", BACK)]
    np.testing.assert_allclose(arm.trajectories[0].goal, Q_BEHIND)
    assert pipe.sleeps == [0.2] and r.trajectory_duration == 3.0
    assert r.q_pregrasp == list(Q_PREGRASP) and r.final_error == pytest.approx(0.01)
    assert any("stops behind the pregrasp: straight line: in collision" in line
               for line in pipe.log.lines)


def test_the_map_is_fetched_while_the_support_surface_is_asked_for():
    """Both are octomap_builder services: the map request goes out before the surface's reply
    is in (a surface port that waits for the map request would time out when asked first)."""
    import threading
    map_asked = threading.Event()
    waited = []

    class SlowMap(FakeMap):
        def get(self):
            map_asked.set()
            return super().get()

    def surface(point):
        waited.append(map_asked.wait(timeout=5.0))
        return Plane(np.array([0.0, 0.0, 1.0]), -0.74)
    r = pipeline(scene=SlowMap(), surface_source=surface).run(request())
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert waited == [True]
    r = pipeline(scene=FakeMap(error="no depth frame integrated yet"),
                 surface_source=surface).run(request())
    assert (r.code, r.message) == (PlanningStatus.NO_MAP, "no depth frame integrated yet")


def test_plan_only_does_not_move_the_arm():
    arm = FakeArm()
    r = pipeline(arm=arm, selector=FakeSelector(behind=False)).run(request(execute=False))
    assert r.code == PlanningStatus.SUCCESS and "not executed" in r.message
    assert arm.calls == [] and r.q_pregrasp == list(Q_PREGRASP)


def test_no_pregrasp():
    arm = FakeArm()
    r = pipeline(arm=arm, selector=FakeSelector(found=False)).run(request())
    assert r.code == PlanningStatus.NO_PREGRASP and "qualifies" in r.message
    assert arm.calls == [] and r.pregrasp is None and r.approach == []


def test_planning_failure_reports_the_candidate_it_was_for():
    arm = FakeArm()
    r = pipeline(arm=arm, planner=FakePlanner(ok=False)).run(request())
    assert r.code == PlanningStatus.PLANNING_FAILED and "no path" in r.message
    assert r.approach == [0.2, 0.0, 0.0] and r.planning_time == 2.0   # the next one is tried
    assert arm.calls == []


def test_arrival_miss_is_an_execution_failure():
    r = pipeline(arm=FakeArm(miss=0.05)).run(request())
    assert r.code == PlanningStatus.EXECUTION_FAILED
    assert r.message == "arm stopped 0.050 rad from the pregrasp"
    assert r.final_error == pytest.approx(0.05)


@pytest.mark.parametrize("through, goal", [(True, Q_PREGRASP), (False, Q_BEHIND)])
def test_a_failed_trajectory_skips_the_approach(through, goal):
    """The error is measured to where the failed trajectory was to end: the pregrasp when the
    line was in it, else the point behind it."""
    arm = FakeArm(execute_ok=False)
    r = pipeline(arm=arm, planner=FakePlanner(through=through)).run(request())
    assert r.code == PlanningStatus.EXECUTION_FAILED and r.message.startswith("trajectory action")
    assert [c[0] for c in arm.calls] == ["execute"]
    assert r.final_error == pytest.approx(np.max(np.abs(goal - Q_START)))


def test_requests_refused_before_planning():
    assert pipeline().run(request(target=(np.nan, 0, 0))).code == PlanningStatus.INVALID_REQUEST
    r = pipeline().run(request(frame="camera_rgb_optical_frame"))     # no frames port
    assert r.code == PlanningStatus.INVALID_REQUEST and r.message.startswith("target frame:")
    r = pipeline().run(request(exclude_approaches=[0.2, 0.0]))
    assert r.code == PlanningStatus.INVALID_REQUEST and "triplets" in r.message
    r = pipeline(scene=FakeMap(error="no depth frame integrated yet")).run(request())
    assert (r.code, r.message) == (PlanningStatus.NO_MAP, "no depth frame integrated yet")


def test_the_map_near_the_target_is_left_out_and_preemption_stops_before_the_motion():
    near, far = G + [0.0325, 0.0, 0.0], G + [0.0, 0.5, 0.0]
    pipe = pipeline(scene=FakeMap(np.array([near, far])))
    r = pipe.run(request(), preempted=lambda: True)
    assert r.code == PlanningStatus.PREEMPTED and r.message == "preempted before planning"
    assert pipe.checker.obstacles == [1]                 # only the far voxel is kept


def test_a_measured_target_leaves_the_map_and_a_close_neighbour_stays_an_obstacle():
    from vs_grasping.bench.grasp_hold_bench import object_voxels
    axis = G[:2] + [0.0325, 0.0]                  # FakeSelector's centre: g + half depth along x
    target = object_voxels("water_bottle", axis, 0.0, 0.74)
    neighbour = object_voxels("small_bottle", axis + [0.0, 0.10], 0.0, 0.74)   # 10 cm away
    far = np.array([G + [0.0, 0.5, 0.0]])
    pipe = pipeline(scene=FakeMap(np.concatenate([target, neighbour, far])))
    r = pipe.run(request(), preempted=lambda: True)
    assert r.code == PlanningStatus.PREEMPTED
    shape = pipe.selector.shapes[-1]
    assert shape.measured, shape.message
    assert pipe.selector.min_tops[-1] == pytest.approx(G[2])    # g is on the object: top >= it
    # the whole bottle (body grown by exclusion_margin) leaves the map; the neighbour, inside the
    # 13 cm exclusion sphere, and the far voxel stay
    assert pipe.checker.obstacles == [len(neighbour) + 1]
    assert not shape.contains(neighbour, pipe.params.pregrasp.exclusion_margin).any()
    assert shape.contains(target, pipe.params.pregrasp.exclusion_margin).all()
    # an explicit exclusion radius in the request is a sphere, as asked
    pipe = pipeline(scene=FakeMap(np.concatenate([target, neighbour, far])))
    pipe.run(request(exclusion_radius=0.13), preempted=lambda: True)
    assert pipe.checker.obstacles[-1] < len(neighbour) + 1


def test_the_nodes_parameters_refuse_unknown_and_mistyped_keys_by_name():
    p = shipped_params()
    assert p.aim_head and p.octomap_service == "octomap_builder/get"
    assert p.exclusion_radius == pytest.approx(0.13) and p.half_depth_for("cup") == 0.04
    assert p.half_depth_for("mug") == pytest.approx(0.035)
    with pytest.raises(ValueError, match="pregrasp_planner.pregrasp.lift_stp"):
        fill_dataclass(PregraspPlannerParams, {"pregrasp": {"lift_stp": 0.0}}, "pregrasp_planner")
    with pytest.raises(ValueError, match="pregrasp_planner.aim_head: expected true or false"):
        fill_dataclass(PregraspPlannerParams, {"aim_head": "yes"}, "pregrasp_planner")
    with pytest.raises(ValueError, match="exclusion_radius"):
        fill_dataclass(PregraspPlannerParams, {"pregrasp": {"exclusion_radius": 2.0}})


def tilted_table(height=G[2] - 0.06, tilt=np.radians(3.0)):
    """A support plane tilted 3 deg about base_link y, 6 cm below G (what the surface port
    answers: the plane interface of mapping.support_surface.SupportSurface)."""
    return Plane.through([G[0], G[1], height], [np.sin(tilt), 0.0, np.cos(tilt)])


def mug_voxels(height, res=0.015):
    """A 12 cm high, 8 cm wide body on the plane at `height`, centred 4 cm beyond G."""
    zs = np.arange(height + res / 2, height + 0.12, res)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    return np.array([[G[0] + 0.04 + 0.04 * np.cos(a), G[1] + 0.04 * np.sin(a), z]
                     for z in zs for a in ang])


def test_the_surface_port_is_asked_under_the_object_point_and_its_plane_used():
    asked, table, selector = [], tilted_table(), FakeSelector()
    pipe = pipeline(selector=selector, scene=FakeMap(mug_voxels(G[2] - 0.06)),
                    surface_source=lambda p: asked.append(np.array(p)) or table)
    r = pipe.run(request(execute=False))
    assert r.code == PlanningStatus.SUCCESS, r.message
    np.testing.assert_allclose(asked[0], G)                   # below = the object point
    assert selector.surfaces[0] is table                       # the measured plane, not a height
    assert not any("prior table height" in line for line in pipe.log.lines)
    shape = selector.shapes[0]                                 # measured over that plane
    assert shape is not None and shape.measured, shape
    assert shape.height == pytest.approx(0.12, abs=0.02)


@pytest.mark.parametrize("port", [None, lambda p: None,
                                  lambda p: (_ for _ in ()).throw(LookupError("no plane"))])
def test_without_a_surface_the_prior_table_height_is_used_with_a_warning(port):
    selector = FakeSelector()
    pipe = pipeline(selector=selector, surface_source=port)
    r = pipe.run(request(execute=False))
    assert r.code == PlanningStatus.SUCCESS, r.message
    prior = shipped_params().pregrasp.table_height
    assert selector.surfaces[0].height_at(G[:2]) == pytest.approx(prior)
    warned = [line for line in pipe.log.lines if "prior table height" in line]
    assert len(warned) == 1 and ("%.3f" % prior) in warned[0]


def test_an_arm_correction_plans_with_the_corrected_models_and_turns_the_approach():
    """A request with the grasp pipeline's online correction C: choice, collision check and
    plan come from the models rebuilt for C (built once while C stays); the last straight
    centimetres, moved on their own (the line could not continue the plan), are commanded in
    the model's axes (C's rotation taken out); continuing the plan, the corrected planner gets
    them in the corrected axes (its kinematics are the corrected arm's)."""
    built = []

    def corrected(c):
        built.append(np.array(c))
        return FakeSelector(), FakeChecker(), FakePlanner(through=False)
    arm, believed = FakeArm(), FakeSelector()
    pipe = pipeline(arm=arm, selector=believed)
    pipe.corrected_models = corrected
    yaw = np.radians(90.0)
    c = np.eye(4)
    c[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    c[:3, 3] = [0.0, 0.05, 0.0]
    r = pipe.run(request(arm_correction=c))
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert len(built) == 1 and believed.asked == []        # the believed model was not asked
    assert pipe.selector.asked and pipe.planner.goals
    moved = [v for k, v in arm.calls if k == "move_eef_relative"][0]
    np.testing.assert_allclose(moved, c[:3, :3].T @ np.array(BACK), atol=1e-12)
    arm.q = Q_START.copy()
    assert pipe.run(request(arm_correction=c.copy())).code == PlanningStatus.SUCCESS
    assert len(built) == 1                                  # the same C: the same models
    arm.q = Q_START.copy()
    assert pipe.run(request()).code == PlanningStatus.SUCCESS
    assert believed.asked                                   # no correction: the believed model
    assert pipe.planner.lines[-1][1] == BACK and arm.calls[-1][0] == "execute"
    corrected_planner = corrected(c)[2]
    corrected_planner.through = True
    pipe._corrected = (c.copy(), (FakeSelector(), FakeChecker(), corrected_planner))
    arm.q = Q_START.copy()
    assert pipe.run(request(arm_correction=c)).code == PlanningStatus.SUCCESS
    assert corrected_planner.lines[-1][1] == BACK and arm.calls[-1][0] == "execute"


def test_an_arm_correction_that_cannot_be_applied_is_refused_before_anything_moves():
    arm = FakeArm()
    pipe = pipeline(arm=arm)                                # no corrected_models port
    r = pipe.run(request(arm_correction=np.eye(4)))
    assert r.code == PlanningStatus.INVALID_REQUEST and "cannot apply" in r.message
    pipe.corrected_models = lambda c: (FakeSelector(), FakeChecker(), FakePlanner())
    skewed = np.eye(4)
    skewed[0, 0] = 2.0                                      # not a rotation
    for bad in (skewed, np.full((4, 4), np.nan), np.eye(3)):
        r = pipe.run(request(arm_correction=bad))
        assert r.code == PlanningStatus.INVALID_REQUEST and "rigid" in r.message, r.message
    assert arm.calls == []


# --- the planned move to a joint goal (move_to_joints: the grasp pipeline's move to rest) --------
Q_RESTING = np.array([5.05, 1.54, 5.69, 0.19, 2.23, 2.82])
VOXELS = np.array([[0.6, -0.1, 0.75], [0.6, 0.0, 0.75], [0.0, 0.0, 0.2]])


class ShortArm(FakeArm):
    """Its trajectory 'succeeds' but the arm ends `miss` rad off on joint 2 (a brushed table)."""

    def execute(self, trajectory, goal_tolerance=0.0, preempted=None):
        self.calls.append(("execute", goal_tolerance))
        self.q = trajectory.goal + np.r_[0, self.miss, 0, 0, 0, 0]
        return Moved(True, "reached")


class StartInCollisionChecker(FakeChecker):
    """The map calls the arm's start in collision until the voxel next to it (the first) goes."""

    def __init__(self):
        super().__init__()
        self.valid = False

    def set_obstacles(self, occupied, resolution):
        super().set_obstacles(occupied, resolution)
        self.valid = len(occupied) < len(VOXELS)

    def is_valid(self, q):
        return self.valid

    def voxels_away_from(self, q, occupied, resolution):
        return np.arange(len(occupied)) > 0


def joint_pipeline(**kw):
    pipe = pipeline(**kw)
    pipe.named_poses = {"resting": list(Q_RESTING)}
    return pipe


def test_a_named_pose_is_planned_against_the_whole_map_and_executed():
    arm, planner = FakeArm(), FakePlanner()
    pipe = joint_pipeline(arm=arm, planner=planner, scene=FakeMap(VOXELS))
    states = []
    r = pipe.serve_joint_goal(JointGoalRequest(pose_name="resting"),
                              feedback=lambda s, m: states.append(s))
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert states == ["planning", "executing"]
    np.testing.assert_allclose(planner.goals[0], Q_RESTING)
    assert pipe.checker.obstacles == [len(VOXELS)]    # nothing left out: no target near the goal
    assert arm.calls == [("execute", pytest.approx(0.0175))]   # no straight approach after it
    np.testing.assert_allclose(arm.q, Q_RESTING)
    assert r.goal == list(Q_RESTING) and r.planning_time == 0.4 and r.trajectory_duration == 3.0
    # no settle: the trajectory action answers within goal_tolerance; the head is not turned
    assert r.final_error == 0.0 and pipe.sleeps == [] and pipe.heads == []
    assert "'resting'" in r.message and "arrived within 0.0000 rad" in r.message


def test_explicit_positions_are_a_goal_too():
    arm, planner = FakeArm(), FakePlanner()
    goal = [0.5, 2.0, 3.0, 1.0, 2.0, 3.0]
    r = joint_pipeline(arm=arm, planner=planner).move_to_joints(JointGoalRequest(positions=goal))
    assert r.code == PlanningStatus.SUCCESS, r.message
    np.testing.assert_allclose(planner.goals[0], goal)
    np.testing.assert_allclose(arm.q, goal)


@pytest.mark.parametrize("req, says", [
    (JointGoalRequest(pose_name="dance"), "unknown pose 'dance' (known: resting)"),
    (JointGoalRequest(), "got 0"),
    (JointGoalRequest(positions=[0.0] * 5), "got 5"),
    (JointGoalRequest(positions=[0.0] * 5 + [np.nan]), "finite"),
])
def test_a_joint_goal_without_a_pose_or_six_finite_positions_is_refused(req, says):
    arm, planner = FakeArm(), FakePlanner()
    r = joint_pipeline(arm=arm, planner=planner).move_to_joints(req)
    assert r.code == PlanningStatus.INVALID_REQUEST and says in r.message, r.message
    assert arm.calls == [] and planner.goals == []


def test_without_a_map_or_a_path_nothing_moves():
    arm = FakeArm()
    r = joint_pipeline(arm=arm, scene=FakeMap(error="map service octomap_builder/get: timeout")) \
        .move_to_joints(JointGoalRequest(pose_name="resting"))
    assert r.code == PlanningStatus.NO_MAP and "timeout" in r.message and "'resting'" in r.message
    r = joint_pipeline(arm=arm, planner=FakePlanner(ok=False)).move_to_joints(
        JointGoalRequest(pose_name="resting"))
    assert r.code == PlanningStatus.PLANNING_FAILED and "no path" in r.message
    assert r.planning_time == 2.0 and arm.calls == []


def test_stopping_short_of_the_goal_is_an_execution_failure():
    r = joint_pipeline(arm=ShortArm(miss=0.28)).move_to_joints(JointGoalRequest(pose_name="resting"))
    assert r.code == PlanningStatus.EXECUTION_FAILED and "0.280 rad from 'resting'" in r.message
    assert r.final_error == pytest.approx(0.28)
    r = joint_pipeline(arm=FakeArm(execute_ok=False)).move_to_joints(
        JointGoalRequest(pose_name="resting"))
    assert r.code == PlanningStatus.EXECUTION_FAILED and "trajectory action" in r.message


def test_a_start_in_the_map_leaves_the_voxels_next_to_the_arm_out():
    """After a grasp the hand stands among the object's and the table's voxels."""
    pipe = joint_pipeline(scene=FakeMap(VOXELS))
    pipe.checker = checker = StartInCollisionChecker()
    pipe.models = (pipe.selector, checker, pipe.planner)
    r = pipe.move_to_joints(JointGoalRequest(pose_name="resting"))
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert checker.obstacles == [len(VOXELS), len(VOXELS) - 1]
    assert any("ignoring the 1 voxels next to the arm" in line for line in pipe.log.lines)


def test_a_joint_goal_with_an_arm_correction_is_checked_for_the_corrected_arm():
    corrected_planner = FakePlanner()
    believed_planner = FakePlanner()
    pipe = joint_pipeline(planner=believed_planner)
    pipe.corrected_models = lambda c: (FakeSelector(), FakeChecker(), corrected_planner)
    c = np.eye(4)
    c[:3, 3] = [0.0, 0.0, 0.05]
    r = pipe.move_to_joints(JointGoalRequest(pose_name="resting", arm_correction=c))
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert len(corrected_planner.goals) == 1 and believed_planner.goals == []
    bad = np.eye(4)
    bad[0, 0] = 2.0
    r = pipe.move_to_joints(JointGoalRequest(pose_name="resting", arm_correction=bad))
    assert r.code == PlanningStatus.INVALID_REQUEST and "rigid" in r.message


def test_a_joint_goal_is_preempted_before_the_arm_moves_and_busy_is_refused():
    arm = FakeArm()
    pipe = joint_pipeline(arm=arm)
    r = pipe.move_to_joints(JointGoalRequest(pose_name="resting"), preempted=lambda: True)
    assert r.code == PlanningStatus.PREEMPTED and arm.calls == []
    with pipe._busy:                        # a pregrasp request in progress
        r = pipe.serve_joint_goal(JointGoalRequest(pose_name="resting"))
    assert r.code == PlanningStatus.INVALID_REQUEST and "busy" in r.message and arm.calls == []


class CountingPlanner(FakePlanner):
    """Records how many voxels the checker held when each path was planned."""
    def __init__(self, checker, fail_first=False, **kw):
        super().__init__(**kw)
        self.checker, self.fail_first, self.held = checker, fail_first, []

    def plan(self, q0, q_goal):
        self.held.append(self.checker.obstacles[-1])
        if self.fail_first and len(self.held) == 1:
            return PlanResult(PLANNING_FAILED, "RRT-Connect found no path in 2.0 s",
                              planning_time=2.0)
        return super().plan(q0, q_goal)


class TargetTouchingChecker(FakeChecker):
    """Every configuration collides once the map holds more than `limit` voxels."""
    def __init__(self, limit):
        super().__init__()
        self.limit = limit

    def is_valid(self, q):
        return self.obstacles[-1] <= self.limit


def bottle_scene():
    from vs_grasping.bench.grasp_hold_bench import object_voxels
    axis = G[:2] + [0.0325, 0.0]                  # FakeSelector's centre: g + half depth along x
    target = object_voxels("water_bottle", axis, 0.0, 0.74)
    far = np.array([G + [0.0, 0.5, 0.0]])
    return target, far


@pytest.mark.parametrize("fail_first", [False, True])
def test_the_path_to_the_pregrasp_goes_round_the_target_itself(fail_first):
    """The choice ignores the target's voxels (the hand goes there), the path does not: it has
    no reason to pass through the object (a bottle was knocked off the table by a path planned
    through it). When no path goes round them, one through them is planned as before."""
    target, far = bottle_scene()
    pipe = pipeline(scene=FakeMap(np.concatenate([target, far])))
    pipe.planner = CountingPlanner(pipe.checker, fail_first=fail_first)
    pipe.models = (pipe.selector, pipe.checker, pipe.planner)
    r = pipe.run(request())
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert pipe.checker.obstacles[0] == len(far)            # the choice: without the target
    if fail_first:
        assert pipe.planner.held == [len(far) + len(target), len(far)]
        assert r.planning_time == pytest.approx(2.4)        # both attempts counted
        assert any("no path round the target" in line for line in pipe.log.lines)
    else:
        assert pipe.planner.held == [len(far) + len(target)]


def test_a_pregrasp_touching_the_target_is_planned_through_its_voxels():
    target, far = bottle_scene()
    pipe = pipeline(scene=FakeMap(np.concatenate([target, far])))
    pipe.checker = TargetTouchingChecker(limit=len(far))
    pipe.planner = CountingPlanner(pipe.checker)
    pipe.models = (pipe.selector, pipe.checker, pipe.planner)
    r = pipe.run(request())
    assert r.code == PlanningStatus.SUCCESS, r.message
    assert pipe.planner.held == [len(far)]
    assert any("touches the target's own voxels" in line for line in pipe.log.lines)
