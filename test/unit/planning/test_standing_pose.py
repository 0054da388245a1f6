"""Standing-pose choice (issue 19, no ROS master): poses parallel to the table's near edge, the
most qualifying pregrasp candidates, ties to the smallest move, STAY, the base's footprint; and
the real pregrasp selector's count for an object beside the grid and one too close."""
import math
import os
import time
from dataclasses import replace

import numpy as np
import pytest
import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.params import fill_dataclass
from vs_grasping.planning import standing_pose as sp
from vs_grasping.planning.params import PregraspPlannerParams
from vs_grasping.planning.pregrasp_pipeline import (MapUnavailable, PregraspPipeline, SceneMap,
                                                    StandingPoseRequest)
from vs_grasping.planning.pregrasp import (HorizontalPlane, Plane, PregraspConfig,
                                           PregraspSelector)
from vs_grasping.planning.standing_pose import (NEAR_HERE, NO_POSE, NO_SURFACE, STAY, SUCCESS,
                                                StandingPose, StandingPoseParams,
                                                choose_standing_pose, edge_frame,
                                                transform_plane, transform_point)
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.objects import TableSpec, visible_surface_point
from vs_grasping.sim.simulator import SimConfig

TABLE = TableSpec()
EDGE = ([TABLE.near_edge_x, -0.7, TABLE.height], [TABLE.near_edge_x, 0.5, TABLE.height])
PLANE = HorizontalPlane(TABLE.height)
PEAK = np.array([0.60, -0.10])          # m, where the fake reach model counts the most


def reach_model(peak=PEAK, width=0.12, top=10):
    """A fake count: `top` candidates with the object at `peak` (base_link xy), fewer away
    from it, none beyond `width` m; also records the planes it was asked with."""
    asked = []

    def count(g, plane):
        asked.append((np.asarray(g, float), plane))
        return max(0, int(round(top * (1.0 - np.linalg.norm(g[:2] - peak) / width))))
    count.asked = asked
    return count


def params(**kw):
    return replace(StandingPoseParams(candidates_cap=10, candidates_max=40, max_poses=200), **kw)


def goal_pose(choice):
    return StandingPose(*choice.goal)


def test_codes_agree_with_the_service():
    from vs_grasping.srv import ChooseStandingPoseResponse as r
    assert (r.SUCCESS, r.STAY, r.NO_SURFACE, r.NO_POSE, r.INVALID_REQUEST) == \
        (SUCCESS, STAY, NO_SURFACE, NO_POSE, sp.INVALID_REQUEST)


def test_object_beside_the_reach_moves_the_base_so_it_lands_at_the_peak():
    g = np.array([0.60, 0.30, 0.82])              # 40 cm left of the peak
    choice = choose_standing_pose(g, PLANE, *EDGE, reach_model(), params())
    assert choice.code == SUCCESS, choice.message
    assert choice.count_here == 0 and choice.count_there == 10
    # slid 40 cm along the edge at today's standoff: the object lands on the peak
    np.testing.assert_allclose(choice.goal, (0.0, 0.40, 0.0), atol=1e-6)
    np.testing.assert_allclose(transform_point(g, goal_pose(choice))[:2], PEAK, atol=1e-6)
    assert choice.evaluated[0].move == 0.0 and choice.poses_evaluated >= 2
    assert "move base_link" in choice.message


def test_ties_go_to_the_smallest_move():
    # a flat reach model: every pose within 0.3 m of the object's ideal place counts the same
    g = np.array([0.60, 0.30, 0.82])
    flat = reach_model(width=0.3, top=1)
    choice = choose_standing_pose(g, PLANE, *EDGE, flat, params(min_gain=1))
    assert choice.code == SUCCESS
    counted = [p for p in choice.evaluated if p.count == choice.count_there]
    assert goal_pose(choice).move == pytest.approx(min(p.move for p in counted))
    assert goal_pose(choice).move < 0.40 - 1e-6        # not the peak itself: a nearer tie


def test_poses_are_parallel_to_a_rotated_edge():
    yaw = math.radians(30.0)
    r = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    # the default table edge turned by 30 deg about base_link's z
    edge = [np.r_[r @ np.asarray(e[:2]), TABLE.height] for e in EDGE]
    g = np.r_[r @ np.array([0.60, 0.30]), 0.82]
    choice = choose_standing_pose(g, PLANE, *edge, reach_model(), params())
    assert choice.code == SUCCESS, choice.message
    assert choice.goal[2] == pytest.approx(yaw)
    for pose in choice.evaluated[1:]:
        assert pose.yaw == pytest.approx(yaw)
        # the edge seen from each pose runs along its y axis, standoff m ahead
        a, b = (transform_point(e, pose) for e in edge)
        assert a[0] == pytest.approx(b[0]) and a[0] == pytest.approx(pose.standoff)
    np.testing.assert_allclose(transform_point(g, goal_pose(choice))[:2], PEAK, atol=0.05)


def test_plane_and_point_move_into_the_pose_frame():
    tilted = Plane.through([0.6, 0.0, 0.74], [0.05, 0.02, 1.0])
    pose = StandingPose(-0.1, 0.3, 0.4)
    t = pose.matrix()
    g = np.array([0.7, 0.2, 0.8])
    local = transform_point(g, pose)
    np.testing.assert_allclose(t[:3, :3] @ local + t[:3, 3], g)
    moved = transform_plane(tilted, pose)
    assert moved.signed_distance(local) == pytest.approx(tilted.signed_distance(g))
    assert moved.normal[2] == pytest.approx(tilted.normal[2])


def test_stay_when_here_is_best():
    count = reach_model()
    choice = choose_standing_pose([0.60, -0.10, 0.82], PLANE, *EDGE, count, params())
    assert choice.code == STAY, choice.message
    assert choice.goal == (0.0, 0.0, 0.0)
    assert choice.count_here == choice.count_there == 10
    assert choice.poses_evaluated == 1 and len(count.asked) == 1     # at the cap: no search


def test_stay_when_no_pose_gains_min_gain():
    # here 8 of 10 (the object 2.4 cm off the peak); the best pose gives 10: a gain of 2
    g = np.array([0.60, -0.124, 0.82])
    assert choose_standing_pose(g, PLANE, *EDGE, reach_model(), params(min_gain=3)).code == STAY
    moved = choose_standing_pose(g, PLANE, *EDGE, reach_model(), params(min_gain=2))
    assert moved.code == SUCCESS and moved.count_here == 8 and moved.count_there == 10


def test_after_a_failure_here_the_best_other_pose_is_taken_without_the_gain_over_here():
    # here 8 of 10 by the map-free count, the best pose 10: a gain of 2 < min_gain 3 stays;
    # but when the map ruled out every candidate here, the 8 are no reason to stay
    g = np.array([0.60, -0.124, 0.82])
    stay = choose_standing_pose(g, PLANE, *EDGE, reach_model(), params(min_gain=3))
    assert stay.code == STAY
    moved = choose_standing_pose(g, PLANE, *EDGE, reach_model(), params(min_gain=3),
                                 here_failed=True)
    assert moved.code == SUCCESS, moved.message
    assert moved.count_here == 8 and moved.count_there >= 3
    # not where the map already failed: poses within NEAR_HERE of here are not taken
    assert math.hypot(*moved.goal[:2]) >= NEAR_HERE[0] or abs(moved.goal[2]) >= NEAR_HERE[1]
    # here at the cap would stop the search at once; after a failure here it goes on
    at_cap = choose_standing_pose([0.60, -0.10, 0.82], PLANE, *EDGE, reach_model(), params(),
                                  here_failed=True)
    assert at_cap.code == SUCCESS and at_cap.poses_evaluated > 1
    assert math.hypot(*at_cap.goal[:2]) >= NEAR_HERE[0] or abs(at_cap.goal[2]) >= NEAR_HERE[1]
    # elsewhere fewer than min_gain candidates: stay (and say why)
    few = choose_standing_pose(g, PLANE, *EDGE, lambda q, pl: 1, params(min_gain=2),
                               here_failed=True)
    assert few.code == STAY and "no pregrasp here with the map" in few.message


def test_no_pose_when_nothing_qualifies_anywhere():
    choice = choose_standing_pose([0.60, 0.30, 0.82], PLANE, *EDGE, lambda g, p: 0, params())
    assert choice.code == NO_POSE and choice.count_there == 0
    assert choice.poses_evaluated > 10


def test_no_surface_without_a_usable_edge_or_plane():
    g = [0.6, 0.0, 0.8]
    assert choose_standing_pose(g, PLANE, [0.4, 0, 0.74], [0.4, 0.01, 0.74],
                                reach_model(), params()).code == NO_SURFACE
    assert choose_standing_pose(g, None, *EDGE, reach_model(), params()).code == NO_SURFACE
    assert choose_standing_pose([np.nan, 0, 0], PLANE, *EDGE, reach_model(),
                                params()).code == sp.INVALID_REQUEST


def test_refuses_standoffs_inside_the_footprint():
    with pytest.raises(ValueError, match="inside the base's footprint"):
        StandingPoseParams(standoff_min=0.25).validate()
    # an object right at the edge that the reach model wants 30 cm in front of base_link: the
    # base still stops at the footprint radius + margin from the edge
    count = reach_model(peak=np.array([0.30, -0.10]), width=0.3)
    g = np.array([0.40, -0.10, 0.82])
    choice = choose_standing_pose(g, PLANE, *EDGE, count, params())
    p = StandingPoseParams()
    assert choice.code == SUCCESS
    for pose in choice.evaluated[1:]:
        assert pose.standoff >= p.footprint_radius + p.footprint_margin - 1e-9
    assert choice.goal[0] == pytest.approx(TABLE.near_edge_x - p.standoff_min)


def test_max_move_and_the_time_budget_bound_the_search():
    g = np.array([0.60, 0.30, 0.82])
    choice = choose_standing_pose(g, PLANE, *EDGE, reach_model(), params(max_move=0.2))
    assert all(p.move <= 0.2 + 1e-9 for p in choice.evaluated)
    assert choice.code in (NO_POSE, SUCCESS) and goal_pose(choice).move <= 0.2 + 1e-9
    ticks = iter(np.arange(0.0, 100.0, 1.0))         # each clock read: one more second
    slow = choose_standing_pose(g, PLANE, *EDGE, lambda q, pl: 0, params(time_budget=3.0),
                                clock=lambda: float(next(ticks)))
    assert slow.code == NO_POSE and slow.poses_evaluated == 4     # here + 3 within 3 s
    assert "time budget" in slow.message


def test_edge_frame_points_into_the_table_whatever_its_direction():
    for a, b in (EDGE, EDGE[::-1]):
        foot, along, inward = edge_frame(a, b)
        np.testing.assert_allclose(inward, [1.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(foot, [TABLE.near_edge_x, 0.0], atol=1e-12)


# --- the real pregrasp selector's count on the real robot model -----------------------------
@pytest.fixture(scope="module")
def selector(urdf):
    return PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(),
                            seeds=[load_named_poses()["ready"]])


def bottle_point(selector, gx, gy):
    """The water bottle's visible surface point at grid position (gx, gy) (m, grid frame)."""
    go = TABLE.grid_origin
    return visible_surface_point("water_bottle", (go[0] + gy, go[1] + gx),
                                 selector.head.camera_pose(0.0)[:2, 3], TABLE.height)


def selector_count(selector, p=StandingPoseParams()):
    def count(g, plane):
        return selector.count_qualifying(g, 0.0325, plane, cap=p.candidates_cap,
                                         max_evaluated=p.candidates_max)[0]
    return count


def test_real_selector_object_beside_the_grid_gets_a_reaching_pose(selector):
    # 40 cm to the robot's left of the grid's middle: out of the arm's comfortable reach
    g = bottle_point(selector, 0.40, 0.10)
    cpu0 = time.thread_time()
    choice = choose_standing_pose(g, PLANE, *EDGE, selector_count(selector))
    cpu = time.thread_time() - cpu0
    assert choice.code == SUCCESS, choice.message
    assert choice.count_here == 0 and choice.count_there > 0
    assert choice.goal[1] > 0.1                   # the base slides to its left
    # the CPU budget holds, give or take the pose being counted when it ran out (<= 0.7 s)
    assert cpu < StandingPoseParams().time_budget + 1.0, choice.message
    # the full pregrasp choice from there finds a pregrasp
    pose = goal_pose(choice)
    there = selector.select(transform_point(g, pose), half_depth=0.0325,
                            surface=transform_plane(PLANE, pose))
    assert there.success, there.message
    # from here only a far-turned hand reaches it (none of the first candidates_max does)
    here = selector.select(g, half_depth=0.0325, surface=PLANE)
    assert not here.success or here.candidate.deviation > there.candidate.deviation


def test_real_selector_object_too_close_steps_back(selector):
    # 10 cm in front of the grid's near row, 4 cm from the table edge: the wrist comes so
    # close to the head that the tags leave the view for the preferred candidates
    g = bottle_point(selector, 0.0, -0.10)
    choice = choose_standing_pose(g, PLANE, *EDGE, selector_count(selector))
    assert choice.code == SUCCESS, choice.message
    assert choice.count_there > choice.count_here
    assert choice.goal[0] < -0.02                 # farther back from the table
    assert abs(choice.goal[2]) < 1e-9


def test_real_selector_count_agrees_with_the_choice(selector):
    inside = bottle_point(selector, 0.0, 0.10)
    n, evaluated, _ = selector.count_qualifying(inside, 0.0325, PLANE, cap=3, max_evaluated=40)
    assert n == 3 and evaluated >= 3
    assert selector.select(inside, half_depth=0.0325, surface=PLANE).success
    far = bottle_point(selector, 0.40, 0.10)
    n, evaluated, why = selector.count_qualifying(far, 0.0325, PLANE, cap=3, max_evaluated=20)
    assert n == 0 and evaluated == 20 and sum(why.values()) >= 20


# --- the pipeline's request (pregrasp_planner's ~choose_standing_pose) ---------------------
class TableTop(Plane):
    """The support surface port's answer: the table's plane with its near edge (base_link)."""

    def __init__(self, height=TABLE.height, edge=EDGE):
        super().__init__([0.0, 0.0, 1.0], height)
        self.near_edge = np.array(edge, float)


class NoMap(SceneMap):
    def get(self):
        raise MapUnavailable("no map yet")


def standing_pipeline(selector, surface_source=lambda g: TableTop(), frames=None):
    with open(os.path.join(PACKAGE_ROOT, "config", "planning.yaml")) as f:
        d = yaml.safe_load(f)
    d.pop("octomap")
    p = fill_dataclass(PregraspPlannerParams, d, "pregrasp_planner")
    kw = {} if frames is None else {"frames": frames}
    return PregraspPipeline(p, selector, None, None, None, NoMap(), sleep=lambda s: None,
                            surface_source=surface_source, **kw)


def test_shipped_parameters_read_the_standing_pose_section():
    with open(os.path.join(PACKAGE_ROOT, "config", "planning.yaml")) as f:
        section = yaml.safe_load(f)["standing_pose"]
    p = fill_dataclass(StandingPoseParams, section, "standing_pose")
    assert p.standoff_min >= p.footprint_radius + p.footprint_margin
    with pytest.raises(ValueError, match="standing_pose.standof_min"):
        fill_dataclass(StandingPoseParams, {"standof_min": 0.3}, "standing_pose")


def test_the_pipeline_answers_in_base_link_for_a_target_in_another_frame(selector):
    odom = np.eye(4)
    odom[:3, 3] = (0.1, 0.0, 0.0)                 # base_link 10 cm ahead of the odom origin
    g = bottle_point(selector, 0.40, 0.10)
    asked = []

    def surface(point):
        asked.append(np.array(point))
        return TableTop()
    pipe = standing_pipeline(selector, surface, frames=lambda f: np.linalg.inv(odom))
    choice = pipe.serve_standing_pose(StandingPoseRequest(
        target=odom[:3, :3] @ g + odom[:3, 3], frame="odom", object_class="bottle"))
    assert choice.code == SUCCESS, choice.message
    np.testing.assert_allclose(asked[0], g, atol=1e-9)       # asked under the base_link point
    assert choice.goal[1] > 0.1 and choice.count_there > choice.count_here == 0
    assert choice.planning_time > 0.0


def test_the_pipeline_refuses_without_a_table_edge_or_while_busy(selector):
    g = bottle_point(selector, 0.40, 0.10)
    req = StandingPoseRequest(target=g, object_class="bottle")
    plane_only = standing_pipeline(selector, lambda p: Plane([0, 0, 1], 0.74))
    assert plane_only.serve_standing_pose(req).code == NO_SURFACE

    def lost(point):
        raise LookupError("no plane below the point")
    assert standing_pipeline(selector, lost).serve_standing_pose(req).code == NO_SURFACE
    assert standing_pipeline(selector, None).serve_standing_pose(req).code == NO_SURFACE
    pipe = standing_pipeline(selector)
    with pipe._busy:                             # a pregrasp request in progress
        busy = pipe.serve_standing_pose(req)
    assert busy.code == sp.INVALID_REQUEST and "busy" in busy.message

    def unknown(frame):
        raise LookupError("frame 'odom' does not exist")
    r = standing_pipeline(selector, frames=unknown).serve_standing_pose(
        StandingPoseRequest(target=g, frame="odom"))
    assert r.code == sp.INVALID_REQUEST and "odom" in r.message
    c = np.eye(4)
    c[:3, 3] = (0.0, 0.01, 0.0)
    r = pipe.serve_standing_pose(StandingPoseRequest(target=g, arm_correction=c))
    assert r.code == sp.INVALID_REQUEST and "cannot apply arm corrections" in r.message


class MugMap(SceneMap):
    """The tall mug's voxels as the sweep maps them (bench_grasp_hold's synthetic map)."""

    def __init__(self, centre, yaw):
        from vs_grasping.bench.grasp_hold_bench import object_voxels
        self.voxels = object_voxels("tall_mug", centre, yaw, TABLE.height, 0.015)

    def get(self):
        from vs_grasping.planning.pregrasp_pipeline import MapSnapshot
        return MapSnapshot(self.voxels, 0.015)


class HandleShyCount:
    """The real selector, but its count finds nothing that clears a measured handle (a tall mug
    out of reach, its handle towards the robot) and 3 candidates when the handle is ignored."""

    def __init__(self, selector):
        self.selector, self.shapes = selector, []

    def __getattr__(self, name):
        return getattr(self.selector, name)

    def count_qualifying(self, point, half_depth, plane, cap=None, max_evaluated=None,
                         shape=None):
        self.shapes.append(shape)
        found = 0 if shape is not None and shape.handle is not None else 3
        return found, 3, {}


@pytest.mark.parametrize("here_failed", [True, False])
def test_no_pose_clearing_the_handle_then_one_reaching_its_fallbacks(selector, here_failed,
                                                                     caplog):
    """Nothing qualifies here with the map and no pose clears the mug's handle: staying would
    end the request NO_PREGRASP, so the poses are counted again with the handle's fallbacks
    (wide_table #010: a tall mug 0.89 m away, its handle towards the robot). Without
    here_failed the first answer stands."""
    go = SimConfig().grid_origin
    centre = np.array([go[0] + 0.20, go[1] + 0.0])
    g = visible_surface_point("tall_mug", centre, selector.head.pan_axis_xy, TABLE.height)
    counter = HandleShyCount(selector)
    pipe = PregraspPipeline(standing_pipeline(selector).params, counter, None, None, None,
                            MugMap(centre, 3.0), sleep=lambda s: None,
                            surface_source=lambda p: TableTop())
    with caplog.at_level("INFO"):
        choice = pipe.serve_standing_pose(StandingPoseRequest(target=g, object_class="cup",
                                                              here_failed=here_failed))
    assert counter.shapes[0] is not None and counter.shapes[0].handle is not None, \
        "the sweep's mug must show its handle for this test"
    if here_failed:
        assert choice.code == SUCCESS and choice.count_there == 3, choice.message
        assert any(s is not None and s.handle is None for s in counter.shapes)
        assert "near the handle too" in caplog.text
    else:
        assert choice.code == NO_POSE, choice.message
        assert all(s.handle is not None for s in counter.shapes)
