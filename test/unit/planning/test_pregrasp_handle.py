"""The handle-aware pregrasp choice (issue 14): which finger points count near a measured handle,
fingers landing on the body, the ranking of the near-handle fallbacks, and the choice for mugs
at yaws all around from 1.5 cm voxel maps as the sweep makes them (bench_grasp_hold's)."""
import math

import numpy as np
import pytest

from vs_grasping.bench.grasp_hold_bench import object_voxels
from vs_grasping.planning.object_shape import measure_object_shape
from vs_grasping.planning.pregrasp import (HorizontalPlane, PregraspConfig, PregraspSelector,
                                           centre_height_from_map, hand_pose)
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.objects import OBJECTS, TableSpec, visible_surface_point
from vs_grasping.sim.simulator import SimConfig

TABLE = TableSpec().height
RESOLUTION = 0.015
GRID_OFFSET = (0.004, 0.011, 0.002)      # bench_grasp_hold's: voxel faces off the object's axis


@pytest.fixture(scope="module")
def selector(urdf):
    return PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(),
                            seeds=[load_named_poses()["ready"]])


def scene(selector, object_id, yaw, grid=(0.0, 0.10), offset=GRID_OFFSET):
    """(g at the map's centre height, measured top bound, shape, centre xy) of the object at
    the table grid's (x, y) (m; default (0, 0.10)) with yaw rad, as bench_grasp_hold and the
    pipeline measure them; offset: m, the voxel grid's origin (0: OctoMap's keys)."""
    spec = OBJECTS[object_id]
    go = SimConfig().grid_origin
    centre = np.array([go[0] + grid[1], go[1] + grid[0]])
    plane = HorizontalPlane(TABLE)
    g = visible_surface_point(object_id, centre, selector.head.pan_axis_xy, TABLE)
    vox = object_voxels(object_id, centre, yaw, TABLE, RESOLUTION, offset=offset)
    shape = measure_object_shape(vox, g, plane, centre - selector.head.pan_axis_xy,
                                 spec.width / 2, RESOLUTION)
    min_top = float(g[2])
    height = centre_height_from_map(vox, centre, spec.width / 2 + 0.02, plane, RESOLUTION)
    return np.r_[g[:2], height], min_top, shape, centre


def true_handle_distance(object_id, centre, yaw, points):
    """m from each point (N, 3) to the object's true handle box (ground truth; 0 inside)."""
    part = next(p for p in OBJECTS[object_id].parts if p.shape == "box" and p.collides)
    c, s = math.cos(yaw), math.sin(yaw)
    rel = np.asarray(points, float) - np.r_[centre, TABLE]
    local = rel @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) - part.position
    return np.linalg.norm(np.maximum(np.abs(local) - np.asarray(part.size) / 2, 0.0), axis=1)


def placed(selector, g, shape, yaw, pitch, roll):
    """(pregrasp, grasp) hand_tool poses of one candidate, placed as select places it."""
    cfg = selector.config
    centre = selector.object_centre(g, shape.radius)
    pre = hand_pose(g, yaw, pitch, roll)
    a = pre[:3, 2]
    grasp = pre.copy()
    pre[:3, 3] = centre - (shape.radius + cfg.standoff) * a
    grasp[:3, 3] = centre - max(0.0, shape.radius - cfg.max_grasp_depth) * a
    return pre, grasp


def test_finger_roots_are_the_points_that_barely_move(selector):
    motion = selector.fingers.dense_motion
    roots = motion <= selector.config.handle_root_motion
    # the proximal links' palm-side faces: 9 grid points of each of the 3 fingers
    assert roots.sum() == 27
    assert motion[~roots].min() > 0.01          # the rest sweeps inwards by centimetres
    assert np.all(selector.fingers.dense[0.0][roots][:, 2] < -0.035)   # next to the palm


def test_handle_in_front_of_the_palm_is_clear_a_handle_at_a_root_is_not(selector):
    """Tall mug, handle towards the robot (yaw pi): the choice approaches along the handle, so
    that it lies between the finger roots (only the palm pushes it; held 7 of 7 in
    bench_grasp_hold at yaw 3.0), though its roots come closer than handle_clearance (the old
    rule's fallback for every such approach); 0.5 rad off that line puts the handle on a
    finger's root (pushed out of the hand)."""
    g, min_top, shape, _ = scene(selector, "tall_mug", math.pi)
    assert shape.handle is not None, shape.message
    choice = selector.select(g, half_depth=0.04, surface=HorizontalPlane(TABLE), shape=shape,
                             min_top=min_top)
    assert choice.success and "near the handle" not in choice.message, choice.message
    along = shape.handle.angle + math.pi        # approach yaw with the handle at the palm
    c = choice.candidate
    assert abs((c.yaw - along + math.pi) % (2 * math.pi) - math.pi) <= 0.3, choice.message
    closing, roots = selector.handle_distance(choice.pregrasp_pose, choice.grasp_pose,
                                              shape.handle)
    assert roots < selector.config.handle_clearance <= closing
    for off in (0.5, -0.5):
        pre, grasp = placed(selector, g, shape, c.yaw + off, c.pitch, c.roll)
        assert selector.handle_penalty(pre, grasp, shape.handle) >= \
            selector.config.handle_deviation, off


def test_near_handle_fallbacks_rank_a_handle_far_from_the_roots_first(selector):
    """Tall mug at yaw 2.1: horizontal candidates turning the handle from a root (0.8 rad off
    the palm's line) towards the finger tips (1.6 rad) get a smaller penalty."""
    g, _, shape, _ = scene(selector, "tall_mug", 2.1)
    palm = shape.handle.angle + math.pi
    penalties, roots = [], []
    for rel in (0.8, 1.2, 1.6):
        pre, grasp = placed(selector, g, shape, palm + rel, 0.0, 0.0)
        penalties.append(selector.handle_penalty(pre, grasp, shape.handle))
        roots.append(selector.handle_distance(pre, grasp, shape.handle)[1])
    assert all(p >= selector.config.handle_deviation for p in penalties)
    assert roots[0] < roots[1] < roots[2]
    assert penalties[0] > penalties[1] > penalties[2], penalties


def test_a_finger_landing_on_the_rim_is_rejected(selector):
    """A steep approach (pitch 0.97) to the tall mug puts an open finger into the body under its
    top (on the rim, where it pushed the mug down instead of closing round it); horizontal and
    slightly pitched approaches keep the open fingers outside the body."""
    g, _, shape, _ = scene(selector, "tall_mug", math.pi)
    for yaw, pitch, roll in ((0.6, 0.97, 0.7), (-0.6, 0.97, 0.35)):
        assert selector.fingers_in_body(*placed(selector, g, shape, yaw, pitch, roll), shape)
    for yaw, pitch, roll in ((0.0, 0.0, 0.0), (0.0, 0.2, 0.0), (0.4, 0.0, math.pi)):
        assert not selector.fingers_in_body(*placed(selector, g, shape, yaw, pitch, roll), shape)


@pytest.mark.parametrize("object_id", ["tall_mug", "short_mug"])
def test_mugs_all_around_fingers_close_off_the_handle_and_round_the_body(selector, object_id):
    """24 yaws from 1.5 cm voxel maps: every choice succeeds; its open fingers stay outside the
    true body under its top; where a handle was measured (on its side: the measurement's
    misses are object_shape's, counted), unless the choice is a declared fallback, its
    closing finger points stay 8 mm off the true handle (the measured box is grown by half a
    voxel, its direction off by up to 0.25 rad) and its roots do not touch it; with the handle towards the robot
    (within 0.5 rad of the line of sight back to the head) the choice is never a fallback."""
    spec = OBJECTS[object_id]
    body_r = next(p.size[0] for p in spec.parts if p.shape == "cylinder" and p.collides)
    roots = selector.fingers.dense_motion <= selector.config.handle_root_motion
    problems, fallbacks, unmeasured = [], [], []
    for yaw in np.arange(24) * 2 * math.pi / 24:
        g, min_top, shape, centre = scene(selector, object_id, yaw)
        choice = selector.select(g, half_depth=spec.width / 2, surface=HorizontalPlane(TABLE),
                                 shape=shape, min_top=min_top)
        if not choice.success:
            problems.append("yaw %.2f: %s" % (yaw, choice.message))
            continue
        pre, grasp = choice.pregrasp_pose, choice.grasp_pose
        closing = [selector.fingers.swept(grasp, mask=~roots)]
        root_pts = [selector.fingers.swept(grasp, mask=roots)]
        open_pts = []
        for s in np.linspace(0.0, 1.0, 5):
            pose = grasp.copy()
            pose[:3, 3] = (1 - s) * pre[:3, 3] + s * grasp[:3, 3]
            closing.append(selector.fingers.swept(pose, (0.0,), mask=~roots))
            root_pts.append(selector.fingers.swept(pose, (0.0,), mask=roots))
            open_pts.append(selector.fingers.swept(pose, (0.0,)))
        open_pts = np.concatenate(open_pts)
        in_body = (np.hypot(*(open_pts[:, :2] - centre).T) < body_r - 0.003) \
            & (open_pts[:, 2] < TABLE + spec.height - 0.003)
        if in_body.any():
            problems.append("yaw %.2f: an open finger inside the body (%s)"
                            % (yaw, choice.message))
        if shape.handle is None:
            # the measurement's business (object_shape): nothing for the choice to keep clear
            unmeasured.append(round(float(yaw), 2))
            continue
        if abs((shape.handle.angle - yaw + math.pi) % (2 * math.pi) - math.pi) > 0.5:
            # a handle measured on the wrong side: the measurement's business too
            unmeasured.append(round(float(yaw), 2))
            continue
        sight = math.atan2(*(centre - selector.head.pan_axis_xy)[::-1])
        towards_robot = abs((shape.handle.angle - sight) % (2 * math.pi) - math.pi) < 0.5
        if "near the handle" in choice.message:
            fallbacks.append(round(float(yaw), 2))
            if towards_robot:
                problems.append("yaw %.2f: handle towards the robot, fallback (%s)"
                                % (yaw, choice.message))
            continue
        d_closing = float(true_handle_distance(object_id, centre, yaw,
                                               np.concatenate(closing)).min())
        d_roots = float(true_handle_distance(object_id, centre, yaw,
                                             np.concatenate(root_pts)).min())
        if d_closing < 0.008 or d_roots <= 0.0:
            problems.append("yaw %.2f: closing fingers %.3f m, roots %.3f m off the handle (%s; "
                            "%s)" % (yaw, d_closing, d_roots, choice.message, shape.message))
    print("%s: fallbacks at %s, no handle measured at %s" % (object_id, fallbacks, unmeasured))
    assert not problems, "; ".join(problems)
    assert len(unmeasured) <= 6, unmeasured
    # the handle to the robot's right and side, where no approach the arm reaches clears it
    assert len(fallbacks) <= 4, fallbacks


def side_raise(choice, g):
    """m the chosen grasp was raised above the unraised placement's height, across the approach
    (raise x cos pitch): how far above the centre the fingers close on the object's side."""
    a = choice.grasp_pose[:3, 2]
    unraised = g[2] + (choice.grasp_pose[:3, 3] - g)[:2] @ a[:2] * a[2] / max(
        1e-9, 1.0 - a[2] ** 2)
    return (choice.grasp_pose[2, 3] - unraised) * math.sqrt(max(0.0, 1.0 - a[2] ** 2))


@pytest.mark.parametrize("grid", [(0.0, 0.0), (0.0, 0.20), (0.125, 0.0), (0.125, 0.20)])
def test_a_tall_mug_is_not_grasped_by_a_tilted_hand_raised_high_on_its_side(selector, grid):
    """Handle towards the robot (yaw 3.0): the candidates that clear it tilt the hand and raise
    it 27-35 mm for the table, closing 2 cm below the rim (bench_grasp_hold: such grasps held
    0 of 8, the unraised ones with the handle in front of the palm 4 of 8). With the side-raise
    rule the choice closes within max_side_raise radii of the centre height; without it
    (side_raise_deviation 0) the raised one is chosen."""
    from dataclasses import replace
    g, min_top, shape, _ = scene(selector, "tall_mug", 3.0, grid, offset=(0.0, 0.0, 0.0))
    assert shape.handle is not None, shape.message
    limit = selector.config.max_side_raise * shape.radius
    choice = selector.select(g, shape=shape, min_top=min_top)
    assert choice.success, choice.message
    assert side_raise(choice, g) <= limit + 1e-6, choice.message
    keep = selector.config
    try:
        selector.config = replace(keep, side_raise_deviation=0)
        old = selector.select(g, shape=shape, min_top=min_top)
    finally:
        selector.config = keep
    assert old.success, old.message
    assert side_raise(old, g) > limit, old.message       # the rule, not luck, keeps it low
