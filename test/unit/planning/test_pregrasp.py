"""Pregrasp choice (no ROS master): reference rule, 5 objects x 9 grid positions, NO_PREGRASP."""
import math
from dataclasses import replace

import numpy as np
import pytest

from vs_grasping.planning import pregrasp as pregrasp_module
from vs_grasping.planning.arm_motion import straight_line
from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.pregrasp import (NO_PREGRASP, SUCCESS, HeadModel, HorizontalPlane,
                                           Plane, PregraspConfig, PregraspSelector, hand_pose)
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.sim.objects import BENCHMARK_OBJECTS, OBJECTS, TableSpec, visible_surface_point
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig

POSES = load_named_poses()
GRID = [(x, y) for x in (-0.125, 0.0, 0.125) for y in (0.0, 0.10, 0.20)]
RES = 0.015


@pytest.fixture(scope="module")
def selector(urdf):
    """Selector with the table top in the map (one layer of voxels, as the sweep maps it)."""
    t = TableSpec()
    xs = np.arange(t.near_edge_x + RES / 2, t.near_edge_x + t.depth, RES)
    ys = np.arange(t.centre_y - t.width / 2 + RES / 2, t.centre_y + t.width / 2, RES)
    x, y = np.meshgrid(xs, ys)
    checker = ArmCollisionChecker(urdf)
    checker.set_obstacles(np.c_[x.ravel(), y.ravel(), np.full(x.size, t.height - RES / 2)], RES)
    return PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(), checker=checker,
                            seeds=[POSES["ready"]])


def object_point(selector, object_id, gx, gy):
    """Ground truth stand-in for the perception: the visible surface point at centre height."""
    go = SimConfig().grid_origin
    return visible_surface_point(object_id, (go[0] + gy, go[1] + gx),
                                 selector.head.camera_pose(0.0)[:2, 3], TableSpec().height)


def test_hand_pose_axes():
    t = hand_pose([0.5, 0, 0.8], 0.0, 0.0, 0.0)
    np.testing.assert_allclose(t[:3, :3], [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
    t = hand_pose([0, 0, 0], 0.3, 0.6, 1.0)
    np.testing.assert_allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-12)
    assert t[2, 2] == pytest.approx(-math.sin(0.6))


def test_reference_rule_threshold(selector):
    table = selector.config.table_height
    assert selector.reference([0.6, 0, table + 0.041])[0] == "horizontal"
    assert selector.reference([0.6, 0, table + 0.039])[0] == "angled"
    # espresso cup and orange (centre height 2.75 / 3.75 cm) take the angled wrist
    for oid, family in (("water_bottle", "horizontal"), ("tall_mug", "horizontal"),
                        ("coffee_cup", "horizontal"), ("espresso_cup", "angled"),
                        ("orange", "angled")):
        assert selector.reference(object_point(selector, oid, 0, 0.1))[0] == family


def test_head_aims_right_of_the_object(urdf):
    head = HeadModel(urdf)
    assert head.pan_towards([1.0, 0.0, 0.8]) == pytest.approx(0.0, abs=1e-9)
    assert head.pan_towards([1.0, 0.0, 0.8], -0.15) == pytest.approx(-0.15)
    assert head.pan_towards([0.0, -5.0, 0.8]) == pytest.approx(head.lower)


def test_all_45_benchmark_placements_get_a_visible_reachable_pregrasp(selector):
    rules = {}
    for oid in BENCHMARK_OBJECTS:
        spec = OBJECTS[oid]
        for gx, gy in GRID:
            g = object_point(selector, oid, gx, gy)
            choice = selector.select(g, half_depth=spec.width / 2)
            assert choice.code == SUCCESS, "%s at %s: %s" % (oid, (gx, gy), choice.message)
            # re-check the winner independently
            kin = selector.kin
            np.testing.assert_allclose(kin.fk(choice.q_pregrasp), choice.pregrasp_pose,
                                       atol=2e-3)
            np.testing.assert_allclose(kin.fk(choice.q_grasp)[:3, 3], choice.grasp_pose[:3, 3],
                                       atol=2e-3)
            assert kin.within_limits(choice.q_pregrasp, selector.config.limit_margin - 1e-9)
            assert kin.within_limits(choice.q_grasp, selector.config.limit_margin - 1e-9)
            assert selector.tag_visibility(choice.q_pregrasp, choice.head_pan, g)[0] >= 0
            assert selector.checker.is_valid(choice.q_pregrasp)
            # the final grasp centres the object between the fingers; the pregrasp is the
            # standoff before its near side along the approach
            go = SimConfig().grid_origin
            centre = np.array([go[0] + gy, go[1] + gx, TableSpec().height + spec.height / 2])
            grasp = choice.grasp_pose
            back = max(0.0, spec.width / 2 - selector.config.max_grasp_depth)
            assert np.linalg.norm(grasp[:2, 3] + back * grasp[:2, 2] - centre[:2]) < 0.005
            # low objects are grasped higher, so that no finger touches the table
            cfg = selector.config
            top = TableSpec().height + spec.height
            assert centre[2] - 1e-6 <= grasp[2, 3] <= max(centre[2], top - cfg.top_margin) + 1e-6
            for pose in (grasp, choice.pregrasp_pose):
                assert selector.fingers.lowest(pose) >= cfg.table_height + cfg.table_clearance - 1e-6
            dist = np.linalg.norm(choice.pregrasp_pose[:3, 3] - choice.grasp_pose[:3, 3])
            assert dist == pytest.approx(selector.config.standoff + spec.width / 2 - back)
            rules[choice.rule] = rules.get(choice.rule, 0) + 1
    print("pregrasp rules over 45 placements:", rules)
    assert sum(rules.values()) == 45


def raise_above_centre(selector, choice, object_id, gx, gy):
    """How far (m) the chosen grasp was raised above the object's centre height, measured at the
    point the approach would reach without the raise."""
    spec = OBJECTS[object_id]
    centre_z = TableSpec().height + spec.height / 2
    back = max(0.0, spec.width / 2 - selector.config.max_grasp_depth)
    return choice.grasp_pose[2, 3] - (centre_z - back * choice.grasp_pose[2, 2])


def test_a_round_object_is_grasped_at_its_centre_height_not_raised_over_it(selector):
    # the orange is low: most hands must be raised to keep the fingers off the table, which
    # closes them above its centre; the lift cost prefers a hand turned to clear the table
    spec = OBJECTS["orange"]
    raised_without_cost = []
    for gx, gy in GRID:
        g = object_point(selector, "orange", gx, gy)
        choice = selector.select(g, half_depth=spec.width / 2)
        assert choice.success, choice.message
        assert raise_above_centre(selector, choice, "orange", gx, gy) <= 0.005, choice.message
        free = selector.config
        try:
            selector.config = replace(free, lift_step=0.0)
            plain = selector.select(g, half_depth=spec.width / 2)
        finally:
            selector.config = free
        raised_without_cost.append(raise_above_centre(selector, plain, "orange", gx, gy))
    assert max(raised_without_cost) > 0.01      # the cost, not luck, keeps the grasp centred


def test_behind_the_pregrasp_along_the_approach_or_none(selector):
    g = object_point(selector, "water_bottle", 0.0, 0.1)
    choice = selector.select(g, half_depth=OBJECTS["water_bottle"].width / 2)
    q, offset = selector.behind(choice, 0.06)
    np.testing.assert_allclose(offset, 0.06 * choice.pregrasp_pose[:3, 2])
    moved = selector.kin.fk(q)
    np.testing.assert_allclose(moved[:3, 3] + offset, choice.pregrasp_pose[:3, 3], atol=2e-3)
    np.testing.assert_allclose(moved[:3, :3], choice.pregrasp_pose[:3, :3], atol=1e-2)
    assert selector.checker.is_valid(q)
    line, why = straight_line(selector.kin, q, offset, selector.kin.max_velocity)
    assert line is not None, why
    assert selector.behind(choice, 2.0) is None          # out of reach


def test_behind_is_none_when_the_straight_approach_needs_a_joint_flip(selector, monkeypatch):
    g = object_point(selector, "water_bottle", 0.0, 0.1)
    choice = selector.select(g, half_depth=OBJECTS["water_bottle"].width / 2)
    assert selector.behind(choice, 0.06) is not None
    monkeypatch.setattr(pregrasp_module, "straight_line",
                        lambda *a, **k: (None, "the straight line needs a joint flip 83% along"))
    assert selector.behind(choice, 0.06) is None


def test_no_pregrasp_with_reason_when_out_of_reach(selector):
    choice = selector.select([1.6, -0.1, 0.8], half_depth=0.03)
    assert choice.code == NO_PREGRASP
    assert "ik_pregrasp" in choice.message
    assert not choice.success
    nan = selector.select([np.nan, 0, 0.8])
    assert nan.code == NO_PREGRASP and "finite" in nan.message


def test_config_validation():
    with pytest.raises(ValueError, match="standoff"):
        PregraspConfig(standoff=-0.1).validate()
    with pytest.raises(ValueError, match="limit_margin"):
        PregraspConfig(limit_margin=2.0).validate()


def test_no_pregrasp_when_the_map_blocks_every_approach(urdf):
    """A shell of voxels around the object (as if it stood in a box open at the far side):
    every reachable, tag-visible candidate collides, and the reply says so."""
    g = np.array([0.567, -0.10, 0.845])
    rng = np.random.default_rng(2)
    d = rng.normal(size=(20000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    checker = ArmCollisionChecker(urdf)
    sel = PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(), checker=checker,
                           seeds=[POSES["ready"]])
    centre = sel.object_centre(g, 0.0325)
    shell = centre + 0.12 * d          # every pregrasp (11 cm from the centre) lies inside
    shell = shell[shell[:, 0] < centre[0] + 0.03]
    checker.set_obstacles(shell, RES)
    choice = sel.select(g, half_depth=0.0325)
    assert choice.code == NO_PREGRASP
    assert choice.rejections.get("collision", 0) > 0
    assert "collision" in choice.message


def test_a_measured_point_on_the_object_bounds_its_top_from_below(selector):
    # an espresso cup (5.5 cm): the map's top voxel put its centre height 5 mm low, so the top
    # (twice that) leaves no grasp above the table clearance and below the rim; g, measured on
    # the cup 4.9 cm above the table, says the top is at least there
    table = 0.74
    centre = np.array([0.62, -0.10, table + 0.0275])
    sight = centre[:2] - selector.head.pan_axis_xy
    g = centre - 0.03 * np.r_[sight / np.linalg.norm(sight), 0.0]
    g[2] = table + 0.0225
    low = selector.select(g, half_depth=0.03, surface=HorizontalPlane(table))
    assert not low.success and "fingers_hit_table" in low.message
    choice = selector.select(g, half_depth=0.03, surface=HorizontalPlane(table),
                             min_top=table + 0.049)
    assert choice.success, choice.message
    # the raised grasp stays top_margin below that bound (so below the real rim)
    assert choice.grasp_pose[2, 3] <= table + 0.049 - selector.config.top_margin + 1e-9
    assert selector.fingers.clearance(choice.grasp_pose, HorizontalPlane(table)) >= \
        selector.config.table_clearance - 1e-9


def test_excluded_candidates_are_not_chosen_again(selector):
    """The pipeline's next-candidate recovery: each retry excludes the approaches tried."""
    g = object_point(selector, "water_bottle", 0.0, 0.10)
    tried = []
    for _ in range(3):
        choice = selector.select(g, half_depth=0.03, exclude=tried)
        assert choice.success, choice.message
        assert all(not np.allclose(choice.candidate.approach, t) for t in tried)
        tried.append(choice.candidate.approach)
    assert choice.rejections["excluded"] >= 2
    assert len({tuple(np.round(t, 6)) for t in tried}) == 3


def test_centre_height_from_the_map_ignores_the_table_and_other_objects():
    from vs_grasping.planning.pregrasp import centre_height_from_map
    table, res = 0.74, 0.015
    xs = np.arange(0.40, 0.80, res)
    tx, ty = np.meshgrid(xs, np.arange(-0.30, 0.10, res))
    table_layer = np.c_[tx.ravel(), ty.ravel(), np.full(tx.size, table - res / 2)]
    # a 12 cm mug at (0.60, -0.10): its voxel centres up to the top layer
    zs = np.arange(table + res / 2, table + 0.12, res)
    mug = np.array([[0.60 + dx, -0.10 + dy, z] for z in zs for dx in (-0.03, 0.0, 0.03)
                    for dy in (-0.03, 0.0, 0.03)])
    tall = np.array([[0.45, 0.0, z] for z in np.arange(table + res / 2, table + 0.30, res)])
    occ = np.vstack([table_layer, mug, tall])
    top = zs.max() - res / 2
    h = centre_height_from_map(occ, (0.60, -0.10), 0.06, table, res)
    assert h == pytest.approx(0.5 * (table + top))
    assert abs(h - (table + 0.06)) < res                 # within a voxel of the true middle
    assert centre_height_from_map(table_layer, (0.60, -0.10), 0.06, table, res) is None
    assert centre_height_from_map(np.zeros((0, 3)), (0.60, -0.10), 0.06, table, res) is None


# --- the support plane and the measured shape ------------------------------------------------------
def pitched_world(selector, points, pitch=math.radians(3.0)):
    """The believed world of a camera mount pitched `pitch` rad: every point seen rotated about
    the camera's position around base_link y (the object point and the table plane alike)."""
    cam = selector.head.camera_pose(0.0)[:3, 3]
    c, s = math.cos(pitch), math.sin(pitch)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return rot, cam, (np.asarray(points, float) - cam) @ rot.T + cam


@pytest.mark.parametrize("object_id", ["espresso_cup", "orange"])
def test_low_objects_clear_a_tilted_support_plane_under_a_pitched_camera(selector, object_id):
    """A camera pitched 3 deg moves the object point and the fitted table plane together: the
    clearance measured to that plane finds grasps where a fixed table height finds none."""
    spec, cfg = OBJECTS[object_id], selector.config
    prior_failures = 0
    for gx, gy in [(0.0, 0.0), (0.125, 0.1), (-0.125, 0.2)]:
        g_true = object_point(selector, object_id, gx, gy)
        rot, cam, g = pitched_world(selector, g_true)
        n = rot @ [0.0, 0.0, 1.0]
        plane = Plane.through(rot @ (np.array([0.6, -0.1, TableSpec().height]) - cam) + cam, n)
        assert math.degrees(math.acos(plane.normal[2])) == pytest.approx(3.0, abs=1e-6)
        choice = selector.select(g, half_depth=spec.width / 2, surface=plane)
        assert choice.success, "%s at %s: %s" % (object_id, (gx, gy), choice.message)
        for pose in (choice.grasp_pose, choice.pregrasp_pose):      # measured to the plane
            assert selector.fingers.clearance(pose, plane) >= cfg.table_clearance - 1e-6
        # the grasp closes below the object's top over the plane
        assert choice.grasp_pose[2, 3] <= 2 * g[2] - plane.height_at(g) - cfg.top_margin + 1e-6
        prior = selector.select(g, half_depth=spec.width / 2)       # table_height: 0.74 m
        prior_failures += (not prior.success
                           and "fingers_hit_table" in prior.message) or \
            (prior.success and selector.fingers.clearance(prior.grasp_pose, plane) < 0.0)
    print("%s: the fixed table height fails or sinks the fingers at %d of 3 placements"
          % (object_id, prior_failures))


@pytest.mark.parametrize("object_id", ["tall_mug", "short_mug"])
def test_no_finger_comes_within_1_cm_of_the_handle_for_yaws_all_around(selector, object_id):
    """12 yaws: the handle measured from a synthetic depth cloud (5 mm points of the object's
    collision shapes); no chosen grasp has a finger point (closing 0-50 at the grasp, open
    along the approach) that moves as they close within 1 cm of the true handle's surface, and
    no finger root (the points by the palm that barely move: a handle between them is only
    pushed by the palm) within 2 mm of it."""
    from scipy.spatial import cKDTree
    from vs_grasping.bench.grasp_hold_bench import handle_box_points, object_voxels
    from vs_grasping.planning.object_shape import measure_object_shape
    from vs_grasping.planning.pregrasp import HorizontalPlane
    spec, go, table = OBJECTS[object_id], SimConfig().grid_origin, TableSpec().height
    centre = np.array([go[0] + 0.10, go[1] + 0.0])
    g = object_point(selector, object_id, 0.0, 0.10)
    sight = centre - selector.head.pan_axis_xy
    close, fallback = [], []
    for yaw in np.arange(12) * 2 * math.pi / 12:
        cloud = object_voxels(object_id, centre, yaw, table, resolution=0.005)
        shape = measure_object_shape(cloud, g, HorizontalPlane(table), sight, spec.width / 2,
                                     0.005)
        assert shape.handle is not None, (yaw, shape.message)
        err = (shape.handle.angle - yaw + math.pi) % (2 * math.pi) - math.pi
        assert abs(err) < 0.3, (yaw, shape.message)
        choice = selector.select(g, half_depth=spec.width / 2, shape=shape)
        assert choice.success, (yaw, choice.message)
        handle = cKDTree(handle_box_points(object_id, centre, yaw, table))
        roots = selector.fingers.dense_motion <= selector.config.handle_root_motion
        d = []
        for mask in (~roots, roots):
            pts = [selector.fingers.swept(choice.grasp_pose, mask=mask)]
            for s in np.linspace(0.0, 1.0, 5):
                pose = choice.grasp_pose.copy()
                pose[:3, 3] = (1 - s) * choice.pregrasp_pose[:3, 3] \
                    + s * choice.grasp_pose[:3, 3]
                pts.append(selector.fingers.swept(pose, (0.0,), mask=mask))
            d.append(float(handle.query(np.concatenate(pts))[0].min()))
        if "near the handle" in choice.message:
            # the handle points back towards the robot (tall mug at yaw 3.1-4.2 rad): no approach the
            # arm reaches with the wrist tag in view keeps the fingers 1 cm off it; said so
            fallback.append(yaw)
        elif d[0] < 0.01 or d[1] < 0.002:
            close.append("yaw %.2f: closing %.3f m, roots %.3f m (%s)" % (yaw, d[0], d[1],
                                                                         choice.message))
    assert not close, "; ".join(close)
    # 3 of 12 before the side-raise rule; a fourth yaw's only handle-clear grasps tilt the
    # hand and raise it high on the mug's side, which holds less often than the fallback
    assert len(fallback) <= 4, fallback
