"""The localizer's object point g against ray-cast depth images of an upright cylinder and a sphere
seen by a camera tilted down as the head's is (no simulator: exact surfaces, optional noise).

The grasp centre is g moved by the object's radius along the horizontal line of sight
(PregraspSelector.object_centre), so g must be the near side of the object's widest horizontal
section on that line. The reference depth statistic (a percentile of z, the optical-axis
distance) puts g in front of an upright side, since z shrinks towards the top of the image
when the camera looks down; `near_side` takes the percentile of the horizontal distance along
the line of sight instead.
"""
import math

import numpy as np
import pytest

from vs_grasping.perception import localizer as loc
from vs_grasping.perception.detector import Detection
from vs_grasping.robot.camera import CameraIntrinsics

CAMERA_HEIGHT = 1.30      # m, base_link z of the head camera (about the robot's)
TABLE = 0.74              # m


def camera_pose(tilt):
    """base_T_camera: optical frame at (0, 0, CAMERA_HEIGHT) looking along base x, pitched down
    by `tilt` rad (x right = -y base, z forward)."""
    c, s = math.cos(tilt), math.sin(tilt)
    z = np.array([c, 0.0, -s])
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, :3] = np.c_[x, y, z]
    t[:3, 3] = (0.0, 0.0, CAMERA_HEIGHT)
    return t


def render(shape, centre_xy, radius, height, base_t_cam, k, noise=0.0, seed=0):
    """(depth HxW float32 with NaN off the object and table, object box): ray casting a vertical
    cylinder (bottom on the table) or a sphere resting on it, and the table plane."""
    vv, uu = np.mgrid[0:k.height, 0:k.width]
    rays = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu, float)], -1)
    d = rays.reshape(-1, 3) @ base_t_cam[:3, :3].T          # base_link direction, z_cam = 1
    o = base_t_cam[:3, 3]
    big = np.full(len(d), np.inf)
    t_table = np.where(d[:, 2] < 0, (TABLE - o[2]) / np.minimum(d[:, 2], -1e-9), np.inf)
    t_obj = big.copy()
    c = np.array([centre_xy[0], centre_xy[1]])
    if shape == "cylinder":
        oc = o[:2] - c
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2 * (d[:, :2] @ oc)
        cc = oc @ oc - radius ** 2
        disc = b * b - 4 * a * cc
        ok = disc >= 0
        t_side = np.where(ok, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        z_side = o[2] + t_side * d[:, 2]
        t_side = np.where(ok & (z_side >= TABLE) & (z_side <= TABLE + height), t_side, np.inf)
        t_top = (TABLE + height - o[2]) / np.minimum(d[:, 2], -1e-9)
        p_top = o[:2] + t_top[:, None] * d[:, :2]
        t_top = np.where(np.linalg.norm(p_top - c, axis=1) <= radius, t_top, np.inf)
        t_obj = np.minimum(t_side, t_top)
    else:
        sc = np.r_[c, TABLE + radius]
        oc = o - sc
        a = np.sum(d * d, axis=1)
        b = 2 * (d @ oc)
        cc = oc @ oc - radius ** 2
        disc = b * b - 4 * a * cc
        t_obj = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    on_obj = (t_obj < t_table).reshape(k.height, k.width)
    depth = np.minimum(t_obj, t_table).reshape(k.height, k.width)    # = z (rays have z_cam 1)
    depth = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
    if noise:
        depth += np.random.default_rng(seed).normal(0.0, noise, depth.shape).astype(np.float32)
    v, u = np.nonzero(on_obj)
    box = np.array([u.min(), v.min(), u.max() + 1.0, v.max() + 1.0])
    return depth, box


def g_error(shape, near_side, tilt=0.55, distance=0.62, lateral=0.08, radius=0.0325,
            height=0.21, noise=0.0, seed=0):
    """m, g's horizontal position along the line of sight minus the true near side's (+ = g
    behind it, towards the axis)."""
    k = CameraIntrinsics()
    t = camera_pose(tilt)
    centre = np.array([distance, lateral])
    depth, box = render(shape, centre, radius, height, t, k, noise, seed)
    geo = loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height)
    cfg = loc.LocalizerConfig(near_side=near_side)
    res, _ = loc.measure([Detection(0, "bottle", 0.9, box)], depth, geo, "bottle", cfg,
                         base_from_camera=t)
    assert res.status == loc.DETECTED, res.message
    g = t[:3, :3] @ res.point + t[:3, 3]
    sight = centre - t[:2, 3]
    sight /= np.linalg.norm(sight)
    return float((g[:2] - (centre - radius * sight)) @ sight)


@pytest.mark.parametrize("shape,radius,height", [("cylinder", 0.0325, 0.21),
                                                 ("cylinder", 0.045, 0.095),
                                                 ("sphere", 0.0375, 0.075)])
def test_near_side_g_lies_on_the_widest_sections_near_side(shape, radius, height):
    for tilt, distance, lateral in ((0.55, 0.62, 0.08), (0.7, 0.75, -0.15), (0.45, 0.9, 0.0)):
        err = g_error(shape, True, tilt, distance, lateral, radius, height)
        assert abs(err) <= 0.0015, (shape, tilt, distance, lateral, err)


def test_the_z_percentile_puts_g_in_front_of_a_bottle_and_behind_an_orange():
    """What the soak measured (the bottle's g ~1 cm in front of its surface) and its opposite on
    a sphere: the reference statistic's bias, which the near side removes."""
    bottle = g_error("cylinder", False), g_error("cylinder", True)
    orange = g_error("sphere", False, radius=0.0375, height=0.075), \
        g_error("sphere", True, radius=0.0375, height=0.075)
    assert bottle[0] < -0.006 and orange[0] > 0.004, (bottle, orange)
    assert abs(bottle[1]) < 0.001 and abs(orange[1]) < 0.001, (bottle, orange)


def test_near_side_with_depth_noise_stays_within_a_millimetre():
    """The simulator's noise at ~0.8 m (sigma ~1.5 mm; the per-row medians take it out)."""
    errs = [g_error("cylinder", True, noise=0.0015, seed=s) for s in range(3)]
    assert all(abs(e) <= 0.001 for e in errs), errs


def test_without_a_base_transform_or_looking_straight_down_the_z_percentile_is_used():
    k = CameraIntrinsics()
    geo = loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height)
    t = camera_pose(0.55)
    depth, box = render("cylinder", (0.62, 0.08), 0.0325, 0.21, t, k)
    cfg_near = loc.LocalizerConfig(near_side=True)
    cfg_z = loc.LocalizerConfig(near_side=False)
    dets = [Detection(0, "bottle", 0.9, box)]
    no_tf, _ = loc.measure(dets, depth, geo, "bottle", cfg_near)
    ref, _ = loc.measure(dets, depth, geo, "bottle", cfg_z)
    assert no_tf.depth == pytest.approx(ref.depth)
    down = camera_pose(math.pi / 2 - 0.05)              # nearly vertical: no line of sight
    assert loc.near_side_depth(depth, box, cfg_near, geo, down) is None


def test_rays_match_the_single_pixel_ray_also_with_distortion():
    k = CameraIntrinsics()
    for dist in (None, [0.1, -0.05, 0.001, 0.002, 0.0]):
        geo = loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height, D=dist)
        u, v = np.array([3.0, 320.0, 600.5]), np.array([7.0, 240.0, 410.0])
        many = geo.rays(u, v)
        for i in range(3):
            assert many[i] == pytest.approx(geo.ray(u[i], v[i]), abs=1e-9)
