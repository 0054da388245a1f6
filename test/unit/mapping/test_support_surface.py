"""Support surface (table top) from depth points (mapping.support_surface), no ROS master:
synthetic clouds (heights, noise, clutter, floor, partial view, tilted camera, no table), the
octomap core's wiring, rendered depth through a believed camera pitched 2 deg, and the message
converters."""
import math

import numpy as np
import pytest

from vs_grasping.mapping.octomap_core import OctomapConfig, OctomapCore, depth_to_points
from vs_grasping.mapping.support_surface import (INVALID_QUERY, NO_PLANE, NO_POINTS, NONE_BELOW,
                                                 SUCCESS, SupportSurfaceConfig,
                                                 SupportSurfaceEstimator, fit_support_surface)

NOISE = 0.002                 # m, sensor noise (every axis)
TARGET_XY = (0.75, -0.25)     # m, the object to grasp: a 6 cm x 20 cm cylinder
TARGET_RADIUS, TARGET_HEIGHT = 0.03, 0.20


def rot_y(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rectangle(rng, x, y, z, n):
    return np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n), np.full(n, float(z))])


def box_surface(rng, centre, size, z0, density=6e4):
    """Top and four sides of a box standing at z0 (points per m^2: density)."""
    (cx, cy), (sx, sy, sz) = centre, size
    top = rectangle(rng, (cx - sx / 2, cx + sx / 2), (cy - sy / 2, cy + sy / 2), z0 + sz,
                    int(density * sx * sy))
    sides = []
    for axis, half, other in ((0, sx / 2, sy), (1, sy / 2, sx)):
        for sign in (-1, 1):
            n = int(density * other * sz)
            p = np.column_stack([rng.uniform(-other / 2, other / 2, n),
                                 rng.uniform(z0, z0 + sz, n)])
            side = np.zeros((n, 3))
            side[:, axis] = (cx, cy)[axis] + sign * half
            side[:, 1 - axis] = (cx, cy)[1 - axis] + p[:, 0]
            side[:, 2] = p[:, 1]
            sides.append(side)
    return np.vstack([top] + sides)


def cylinder_surface(rng, centre, radius, height, z0, density=6e4):
    n = int(density * 2 * math.pi * radius * height)
    a = rng.uniform(0, 2 * math.pi, n)
    wall = np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a),
                            rng.uniform(z0, z0 + height, n)])
    m = int(density * math.pi * radius ** 2)
    r, b = radius * np.sqrt(rng.uniform(0, 1, m)), rng.uniform(0, 2 * math.pi, m)
    top = np.column_stack([centre[0] + r * np.cos(b), centre[1] + r * np.sin(b),
                           np.full(m, z0 + height)])
    return np.vstack([wall, top])


def scene(height, tilt=0.0, clutter=True, floor=True, view=None, table=True, seed=0):
    """(points (N,3) base_link, object point (3,), object bottom (3,)): a 0.8 m x 1.0 m table
    top at `height` (m) with the target cylinder, three clutter objects and the floor, all
    rotated `tilt` rad about base_link y (a camera mount pitched that much) and noised.
    view: ((x0, x1), (y0, y1)), m: only what lies above that xy window is seen."""
    table_x, table_y = (0.40, 1.20), (-0.60, 0.40)
    rng = np.random.default_rng(seed)
    parts = []
    if table:
        top = rectangle(rng, table_x, table_y, height,
                        int(2.5e4 * (table_x[1] - table_x[0]) * (table_y[1] - table_y[0])))
        # The objects hide the table under them.
        hidden = np.hypot(top[:, 0] - TARGET_XY[0], top[:, 1] - TARGET_XY[1]) < TARGET_RADIUS
        parts.append(top[~hidden])
        parts.append(cylinder_surface(rng, TARGET_XY, TARGET_RADIUS, TARGET_HEIGHT, height))
        if clutter:
            parts += [box_surface(rng, (0.62, 0.05), (0.10, 0.10, 0.15), height),
                      cylinder_surface(rng, (0.95, -0.35), 0.04, 0.12, height),
                      # a wide flat box (a tray): its top is a near-horizontal plane of its own
                      box_surface(rng, (1.00, 0.15), (0.26, 0.22, 0.05), height)]
    if floor:
        parts.append(rectangle(rng, (0.0, 2.0), (-1.0, 1.0), 0.0, 40000))
    pts = np.vstack(parts) + rng.normal(0.0, NOISE, (sum(len(p) for p in parts), 3))
    if view is not None:
        (x0, x1), (y0, y1) = view
        pts = pts[(pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)]
    r = rot_y(tilt)
    obj = np.array([*TARGET_XY, height + TARGET_HEIGHT / 2])
    bottom = np.array([*TARGET_XY, height])
    return pts @ r.T, r @ obj, r @ bottom


def true_height_at(height, tilt, xy):
    """z of the table plane (z = height, rotated by tilt about y) at xy."""
    n = rot_y(tilt) @ [0.0, 0.0, 1.0]
    return (height - n[0] * xy[0] - n[1] * xy[1]) / n[2]


@pytest.mark.parametrize("height", [0.60, 0.74, 0.90])
@pytest.mark.parametrize("tilt_deg", [0.0, 3.0])
def test_table_found_among_clutter_height_and_tilt(height, tilt_deg):
    tilt = math.radians(tilt_deg)
    pts, obj, bottom = scene(height, tilt)
    for below in (None, obj):
        fit = fit_support_surface(pts, below=below)
        assert fit.code == SUCCESS, fit.message
        s = fit.surface
        err = s.height_at(obj) - true_height_at(height, tilt, obj)
        assert abs(err) < 0.003, (height, tilt_deg, err, fit.message)
        assert abs(s.signed_distance(bottom)) < 0.003
        assert abs(math.degrees(s.tilt) - tilt_deg) < 0.3, math.degrees(s.tilt)
        assert s.rms < 0.003 and s.inliers > 5000
        # The tray's top is a candidate too, but a smaller one, and not under the object.
        assert len(fit.candidates) >= 2
        assert all(c.height_at(obj) > s.height_at(obj) + 0.03 for c in fit.candidates[1:])
        # Extent and near edge: the table's 0.8 m x 1.0 m (less the objects' footprints).
        assert 0.7 < s.area < 0.82
        assert abs(s.near_edge_x - (rot_y(tilt) @ [0.40, 0.0, height])[0]) < 0.01, s.near_edge_x
        assert np.all(np.abs(s.signed_distance(s.hull)) < 1e-9)


def test_floor_in_range_is_chosen_only_without_a_query_point():
    """A height range reaching down to the floor: the floor is the largest plane, the table the
    one just under the object point."""
    cfg = SupportSurfaceConfig(min_height=-0.1)
    pts, obj, _ = scene(0.74)
    assert abs(fit_support_surface(pts, cfg).surface.centroid[2]) < 0.003   # the largest
    fit = fit_support_surface(pts, cfg, below=obj)
    assert fit.code == SUCCESS and abs(fit.surface.height_at(obj) - 0.74) < 0.003, fit.message
    # Default range: the floor is outside it.
    assert abs(fit_support_surface(pts).surface.height_at(obj) - 0.74) < 0.003
    # A point on the floor beside the table: the floor is what lies under it.
    fit = fit_support_surface(pts, cfg, below=[0.2, 0.8, 0.3])
    assert fit.code == SUCCESS and abs(fit.surface.centroid[2]) < 0.003


def test_object_on_the_tray_gets_the_tray():
    pts, _, _ = scene(0.74)
    fit = fit_support_surface(pts, below=[1.0, 0.15, 0.74 + 0.05 + 0.04])
    assert fit.code == SUCCESS and abs(fit.surface.height_at([1.0, 0.15]) - 0.79) < 0.003


def test_partial_view_of_the_table_tilted():
    tilt = math.radians(-2.5)
    pts, obj, _ = scene(0.80, tilt, view=((0.62, 0.95), (-0.40, -0.05)), seed=3)
    fit = fit_support_surface(pts, below=obj)
    assert fit.code == SUCCESS, fit.message
    assert abs(fit.surface.height_at(obj) - true_height_at(0.80, tilt, obj)) < 0.003
    assert abs(math.degrees(fit.surface.tilt) - 2.5) < 0.3
    near_x = (rot_y(tilt) @ [0.62, 0.0, 0.80])[0]        # where the view ends
    assert abs(fit.surface.near_edge_x - near_x) < 0.01, fit.surface.near_edge_x
    assert 0.33 * 0.35 * 0.9 < fit.surface.area < 0.33 * 0.35


def test_no_table_none_with_a_reason():
    empty = fit_support_surface(np.zeros((0, 3)))
    assert empty.code == NO_POINTS and empty.surface is None and "points" in empty.message
    rng = np.random.default_rng(1)
    # Floor (outside the height range) and a wall in front: no near-horizontal plane in range.
    wall = np.column_stack([np.full(20000, 1.5), rng.uniform(-1, 1, 20000),
                            rng.uniform(0, 1.6, 20000)])
    pts, _, _ = scene(0.74, table=False)
    fit = fit_support_surface(np.vstack([pts, wall]))
    assert fit.code == NO_PLANE and fit.surface is None, fit.message
    assert "tilted 90 deg" in fit.message
    # A table, but the query point is far from it: nothing under the point.
    pts, _, _ = scene(0.74)
    fit = fit_support_surface(pts, below=[0.2, 0.9, 1.0])
    assert fit.code == NONE_BELOW and fit.surface is None and "under" in fit.message
    fit = fit_support_surface(pts, below=[0.2, float("nan"), 1.0])
    assert fit.code == INVALID_QUERY


def test_plane_in_the_camera_frame():
    pts, obj, _ = scene(0.74, math.radians(3.0))
    s = fit_support_surface(pts).surface
    cam = np.eye(4)
    cam[:3, :3] = rot_y(0.6) @ np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])   # optical -> base
    cam[:3, 3] = [0.09, 0.0, 1.17]
    n_cam, d_cam = s.in_frame(cam)
    on_plane = s.hull[:5]
    in_cam = (on_plane - cam[:3, 3]) @ cam[:3, :3]
    np.testing.assert_allclose(in_cam @ n_cam - d_cam, 0.0, atol=1e-9)
    assert abs(np.linalg.norm(n_cam) - 1.0) < 1e-12


def test_estimator_accumulates_newest_point_per_voxel_and_clears():
    est = SupportSurfaceEstimator(SupportSurfaceConfig(points_per_frame=3000, max_points=8000))
    pts, obj, _ = scene(0.74, clutter=False)
    for i in range(6):
        kept = est.add_points(pts[i::6], base_t_camera=np.eye(4))
        assert 0 < kept <= 3000
    assert est.frames == 6 and len(est.points) <= 8000
    assert np.all((est.points[:, 2] > 0.3) & (est.points[:, 2] < 1.2))   # the floor left out
    keys = np.floor(est.points / 0.01).astype(int)
    assert len(np.unique(keys, axis=0)) == len(est.points)                 # one per voxel
    fit = est.fit(below=obj)
    assert fit.ok and abs(fit.surface.height_at(obj) - 0.74) < 0.003
    est.add_points(pts[:500], reject=lambda p: np.ones(len(p), bool))     # all rejected
    est.clear()
    assert len(est.points) == 0 and est.fit().code == NO_POINTS


def test_config_validation_and_planning_yaml_section():
    from vs_grasping.params import fill_dataclass
    from vs_grasping.planning.params import load_yaml
    import os
    import vs_grasping
    with pytest.raises(ValueError, match="max_tilt_deg"):
        SupportSurfaceConfig(max_tilt_deg=60).validate()
    with pytest.raises(ValueError, match="min_height"):
        SupportSurfaceConfig(min_height=1.0, max_height=0.5).validate()
    with pytest.raises(ValueError, match="support_surface.min_inlier"):
        fill_dataclass(OctomapConfig, {"support_surface": {"min_inlier": 3}})
    params = load_yaml(os.path.join(vs_grasping.PACKAGE_ROOT, "config", "planning.yaml"))
    assert isinstance(params.octomap.support_surface, SupportSurfaceConfig)


def test_octomap_core_feeds_the_estimator_and_clear_resets_it():
    """A synthetic depth image of a table top seen from above-front: the core integrates it and
    feeds the estimator; the map's clear empties both."""
    k = np.array([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    cam = np.eye(4)     # optical frame looking down along -z of base_link, 0.6 m above a 0.7 table
    cam[:3, :3] = np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1]])
    cam[:3, 3] = [0.8, 0.0, 1.3]
    depth = np.full((120, 160), 0.6, np.float32)
    core = OctomapCore(OctomapConfig())
    stats = core.integrate_depth(depth, k, cam)
    assert stats.support_points > 1000
    fit = core.support_surface(below=[0.8, 0.0, 0.8])
    assert fit.ok and abs(fit.surface.height_at([0.8, 0.0]) - 0.7) < 1e-6, fit.message
    np.testing.assert_allclose(core.support.base_t_camera, cam)
    core.clear()
    assert core.support_surface().code == NO_POINTS
    off = OctomapCore(OctomapConfig(support_surface=SupportSurfaceConfig(enabled=False)))
    assert off.integrate_depth(depth, k, cam).support_points == 0
    assert off.support_surface().code == NO_POINTS


# ----------------------------------------------------------------------------- rendered depth
def believed_camera(sim, pitch):
    """The camera pose a stack believes with its mount pitched `pitch` rad in head_pan_link axes
    (urdf camera_mount_error "0 0 0 0 pitch 0"), from the true poses."""
    head = sim.link_pose("head_pan_link")
    err = np.eye(4)
    err[:3, :3] = rot_y(pitch)
    return head @ err @ np.linalg.inv(head) @ sim.camera_pose()


@pytest.mark.parametrize("table_height", [0.65, 0.85])
def test_rendered_depth_through_a_pitched_believed_camera(urdf, table_height):
    """Depth rendered by the simulator (true camera, sensor noise on), back-projected through a
    believed camera pitched 2 deg: the fitted surface is the equally tilted plane, the object's
    bottom lies on it (within 3 mm) and the believed object point's height above it is the true
    one; the fixed table height is off by centimetres at the same point."""
    from vs_grasping.sim.objects import TableSpec
    from vs_grasping.sim.simulator import SimConfig, Simulator
    sim = Simulator(SimConfig(table=TableSpec(height=table_height), depth_noise=True),
                    urdf_xml=urdf)
    try:
        name = sim.spawn_object("water_bottle", 0.0, 0.25)
        intr = sim.config.camera.scaled(320, 240)
        _, depth, seg = sim.render(intr, segmentation=True)
        true_cam, cam = sim.camera_pose(), believed_camera(sim, math.radians(2.0))
        wrong = cam @ np.linalg.inv(true_cam)           # true base_link point -> believed
        bottom_true = sim.body_pose(name)[:3, 3]
        core = OctomapCore(OctomapConfig())
        core.integrate_depth(depth, intr.matrix(), cam)
        # The believed object point: the centroid of the object's pixels through that camera.
        obj_depth = np.where(seg == sim.bodies[name], depth, np.nan)
        obj_point = depth_to_points(obj_depth, intr.matrix(), cam).mean(axis=0)
        fit = core.support_surface(below=obj_point)
        assert fit.ok, fit.message
        s = fit.surface
        bottom = wrong[:3, :3] @ bottom_true + wrong[:3, 3]
        assert abs(s.signed_distance(bottom)) < 0.003, s.signed_distance(bottom)
        assert abs(math.degrees(s.tilt) - 2.0) < 0.3, math.degrees(s.tilt)
        true_obj = np.linalg.inv(wrong) @ np.append(obj_point, 1.0)
        true_height = true_obj[2] - table_height
        assert abs(s.signed_distance(obj_point) - true_height) < 0.003
        fixed_error = (obj_point[2] - table_height) - true_height
        assert abs(fixed_error) > 0.01, fixed_error
        print("table %.2f m: surface tilt %.2f deg, bottom %+.1f mm off the surface, object point "
              "height error %+.1f mm (fixed table height: %+.1f mm)"
              % (table_height, math.degrees(s.tilt), 1000 * s.signed_distance(bottom),
                 1000 * (s.signed_distance(obj_point) - true_height), 1000 * fixed_error))
    finally:
        sim.close()


# ----------------------------------------------------------------------------- messages
def test_message_converters_round_trip_and_marker():
    """nodes.ros_io: SurfaceFit -> vs_grasping/SupportSurface -> SupportSurface, the optical
    frame's plane, the marker; a failed fit keeps its code and reason."""
    from std_msgs.msg import Header
    from visualization_msgs.msg import Marker
    from vs_grasping.msg import SupportSurface as SupportSurfaceMsg
    from vs_grasping.nodes.ros_io import (support_surface_from_msg, support_surface_marker,
                                          support_surface_to_msg)
    pts, obj, _ = scene(0.74, math.radians(3.0))
    fit = fit_support_surface(pts, below=obj)
    cam = np.eye(4)
    cam[:3, :3] = rot_y(0.6) @ np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])
    cam[:3, 3] = [0.09, 0.0, 1.17]
    msg = support_surface_to_msg(fit, Header(frame_id="base_link"), frames=3, base_t_camera=cam,
                                 optical_frame="camera_rgb_optical_frame", query=obj)
    assert msg.code == SupportSurfaceMsg.SUCCESS == SUCCESS and msg.message == fit.message
    assert msg.has_query and abs(msg.height_at_query - fit.surface.height_at(obj)) < 1e-12
    back = support_surface_from_msg(msg)
    np.testing.assert_allclose(back.normal, fit.surface.normal)
    assert abs(back.height_at(obj) - fit.surface.height_at(obj)) < 1e-12
    assert back.contains_xy(obj) and len(back.hull) == len(msg.extent) >= 3
    n_cam, d_cam = fit.surface.in_frame(cam)
    np.testing.assert_allclose([msg.optical_normal.x, msg.optical_normal.y, msg.optical_normal.z],
                               n_cam)
    assert msg.optical_offset == pytest.approx(d_cam)
    marker = support_surface_marker(back, "base_link", msg.header.stamp)
    assert marker.type == Marker.TRIANGLE_LIST and len(marker.points) == 3 * len(back.hull)
    failed = support_surface_to_msg(fit_support_surface(np.zeros((0, 3))), Header())
    assert failed.code == SupportSurfaceMsg.NO_POINTS == NO_POINTS and failed.message
    assert support_surface_from_msg(failed) is None
    assert support_surface_marker(None, "base_link", msg.header.stamp).action == Marker.DELETE
    assert (NO_PLANE, NONE_BELOW, INVALID_QUERY) == (     # the message's codes are the core's
        SupportSurfaceMsg.NO_PLANE, SupportSurfaceMsg.NONE_BELOW, SupportSurfaceMsg.INVALID_REQUEST)
