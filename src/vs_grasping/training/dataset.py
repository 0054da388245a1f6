"""Labelled detection images rendered by the simulator, and simulator ground truth for perception.

Everything here is ROS-free and torch-free; it drives `vs_grasping.sim.Simulator`.

Classes (COCO names, index order of the shipped model): 0 `bottle` (water_bottle), 1 `cup`
(tall_mug, coffee_cup, espresso_cup), 2 `orange` (orange).

Randomised instances (`randomised_spec`): training scenes (`generate(..., randomise=True)`) show
mostly new instances of the classes built from the benchmark objects' ObjectSpecs -- sizes
(bottles 12-25 cm tall, cups 5-13 cm, oranges 6-9 cm, radii +-25 %), part colours (body, label
bands, stripes, caps, lids), cup handles (absent / present, four sides, with or without
connectors) and tapering (stacked cylinders) -- on tables of random height (0.58-0.88 m) and
colour, among distractors, so that the shape family and not the instance is learned. The
evaluation-only objects (`sim.objects.EVALUATION_ONLY`) are never rendered into training data:
`sample_layout` draws only from BENCHMARK_OBJECTS unless told otherwise (evaluation sets:
`unseen_scenes`), and `randomised_spec` refuses them.

Boxes are in continuous image coordinates: x from the left edge of the image, y from the top edge,
in pixels, so a box covering pixel columns c0..c1 spans x = c0 .. c1 + 1 (the convention of YOLO
labels and exports). A ROS pixel coordinate (sensor_msgs/CameraInfo: pixel centres at integers)
is u = x - 0.5.

Randomised scenes (`sample_layout`, `render_view`): 1-4 catalogue objects at random positions
and yaws on the table, 0-3 distractor primitives (boxes, spheres, cylinders, discs) in colours and
sizes chosen away from the class objects, a random table and floor colour, an arm pose (resting,
ready, or a random IK pose with the hand near an object, so it partly occludes), a head pan within
+/- 0.6 rad (mostly toward an object), and random lighting (direction, colour, ambient / diffuse /
specular coefficients, shadows) or the bridge's default lighting. Of these PyBullet 3.2.7 honours
only the light direction (both renderers) and shadows (TinyRenderer); the EGL renderer keeps the
last direction it was given, so default-lit layouts are rendered by a second client that never
gets a light argument (colour and intensity vary through train_detector's photometric
augmentation instead). Labels come from the
segmentation mask: the box of an object's visible pixels. An object with fewer than
`MIN_VISIBLE_PX` visible pixels or less than `MIN_VISIBLE_FRACTION` of its unoccluded in-image
silhouette visible is not a label but an "ignore" box (no loss either way in training).

The 45 benchmark scenes (`benchmark_scenes`: each of the 5 objects alone at each of the 9 grid
positions, yaw 0, head panned toward it) never occur in training: `is_benchmark_like` rejects any
random layout with a single object within 2 cm and 0.1 rad of one of them.
"""
import json
import logging
import math
import os
from dataclasses import dataclass, field
from typing import List, Tuple

import cv2
import numpy as np
import pybullet

from vs_grasping.robot.fingers import closure_to_angles
from vs_grasping.sim.camera import opengl_projection, opengl_view
from vs_grasping.sim.objects import (BENCHMARK_OBJECTS, EVALUATION_ONLY, OBJECTS, ObjectSpec,
                                     Part, TableSpec, footprint_radius)

CLASS_NAMES = ("bottle", "cup", "orange")
"""Class names of the shipped model, in output order (COCO names)."""
OBJECT_CLASS = {oid: spec.class_name for oid, spec in OBJECTS.items()}
"""Catalogue object id -> COCO class name."""
BENCHMARK_POSITIONS = tuple((x, y) for y in (0.0, 0.10, 0.20) for x in (-0.125, 0.0, 0.125))
"""Grid positions (x, y) of the benchmark's 3x3 grid, m, table grid frame."""
PAN_RANGE = 0.6                       # rad, head pans the pipeline uses (training range)
MIN_VISIBLE_PX = 120                  # px at 640x480: smaller objects are ignored, not labelled
MIN_VISIBLE_FRACTION = 0.35           # visible / unoccluded in-image silhouette
STORE_SIZE = (320, 240)               # training images are stored at this size (w, h), INTER_AREA
TRAIN_TABLE_HEIGHTS = (0.58, 0.88)    # m, table heights of randomised training scenes
DEFAULT_TABLE_HEIGHT = TableSpec().height
UNSEEN_TABLE_HEIGHTS = (0.60, 0.85)   # m, table heights of the unseen-object evaluation scenes

_log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------ head and scenes
def pan_toward(sim, x, y):
    """Head pan (rad) that points the camera's optical axis (seen from above) at grid position
    (x, y) m, as turn_head_to_object does (see `pan_toward_point`)."""
    bx, by = sim.grid_to_base(x, y)
    return pan_toward_point(sim.link_pose("head_pan_link"), sim.camera_pose(), bx, by)


def pan_toward_point(base_T_head, base_T_camera, bx, by):
    """Head pan (rad) that points the optical axis, seen from above, at base_link (bx, by) m,
    given the current poses (4x4, base_link) of head_pan_link and the camera optical frame.
    The camera sits ~0.1 m in front of the pan axis, so the angle is the fixed point of
    p = heading(target - R(p) offset) - axis heading in the head frame."""
    head, cam = np.asarray(base_T_head, float), np.asarray(base_T_camera, float)
    rel = np.linalg.inv(head) @ cam             # camera in head_pan_link: independent of the pan
    off = rel[:2, 3]                            # camera offset from the pan axis, m
    axis = rel[:2, 2]                           # optical axis, horizontal part (head frame)
    phi = math.atan2(axis[1], axis[0])
    tx, ty = bx - head[0, 3], by - head[1, 3]   # target from the pan axis, base axes
    p = math.atan2(ty, tx) - phi
    for _ in range(50):
        c, s = math.cos(p), math.sin(p)
        ox, oy = c * off[0] - s * off[1], s * off[0] + c * off[1]
        p_new = math.atan2(ty - oy, tx - ox) - phi
        if abs(p_new - p) < 1e-10:
            break
        p = p_new
    return float(p)


def aim_head(sim, pan):
    """Put the head at `pan` rad at once (teleport) and keep it there (controller target)."""
    sim.set_head_pan(pan)
    sim.client.resetJointState(sim.robot, sim.head_idx, pan, 0.0)


@dataclass(frozen=True)
class BenchmarkScene:
    object_id: str
    x: float                    # m, grid frame
    y: float
    yaw: float = 0.0

    @property
    def class_name(self):
        return OBJECT_CLASS[self.object_id]


def benchmark_scenes():
    """The 45 benchmark scenes: each object alone at each grid position, yaw 0."""
    return [BenchmarkScene(o, x, y) for o in BENCHMARK_OBJECTS for (x, y) in BENCHMARK_POSITIONS]


def setup_benchmark_scene(sim, scene, settle_s=0.1):
    """Resting arm, no other objects, the object spawned, head panned toward it as the pipeline's
    turn_head_to_object would, physics run `settle_s` s. Returns the object's body name."""
    sim.reset(remove_objects=True)
    name = sim.spawn_object(scene.object_id, scene.x, scene.y, scene.yaw)
    aim_head(sim, pan_toward(sim, scene.x, scene.y))
    if settle_s > 0:
        sim.run(settle_s)
    return name


def is_benchmark_like(objects, n_distractors):
    """True if a layout of (object_id, x, y, yaw) tuples equals a benchmark scene (within 2 cm,
    0.1 rad): one object alone on the table."""
    if len(objects) != 1 or n_distractors:
        return False
    oid, x, y, yaw = objects[0]
    near_yaw = abs((yaw + math.pi) % (2 * math.pi) - math.pi) < 0.1
    return near_yaw and any(math.hypot(x - bx, y - by) < 0.02 for bx, by in BENCHMARK_POSITIONS)


# ------------------------------------------------------------------------------ ground truth
def _ray_hits_part(part, o, d):
    """Smallest t > 0 with o + t d on the surface of one object part (object frame), or inf."""
    best = math.inf
    c = np.asarray(part.position, dtype=float)
    oc = o - c
    if part.shape == "sphere":
        r = part.size[0]
        b = float(oc @ d)
        disc = b * b - (float(oc @ oc) - r * r)
        if disc >= 0:
            for t in (-b - math.sqrt(disc), -b + math.sqrt(disc)):
                if t > 1e-9:
                    return t
        return best
    if part.shape == "cylinder":
        r, h = part.size
        a = d[0] ** 2 + d[1] ** 2
        if a > 1e-12:
            b = oc[0] * d[0] + oc[1] * d[1]
            disc = b * b - a * (oc[0] ** 2 + oc[1] ** 2 - r * r)
            if disc >= 0:
                for t in ((-b - math.sqrt(disc)) / a, (-b + math.sqrt(disc)) / a):
                    if t > 1e-9 and abs(oc[2] + t * d[2]) <= h / 2:
                        best = min(best, t)
                        break
        if abs(d[2]) > 1e-12:
            for zc in (h / 2, -h / 2):
                t = (zc - oc[2]) / d[2]
                p = oc + t * d
                if t > 1e-9 and p[0] ** 2 + p[1] ** 2 <= r * r:
                    best = min(best, t)
        return best
    half = np.asarray(part.size, dtype=float) / 2          # box, axis aligned in the object frame
    t0, t1 = -math.inf, math.inf
    for i in range(3):
        if abs(d[i]) < 1e-12:
            if abs(oc[i]) > half[i]:
                return best
            continue
        ta, tb = (-half[i] - oc[i]) / d[i], (half[i] - oc[i]) / d[i]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    if t0 <= t1 and t1 > 1e-9:
        return t0 if t0 > 1e-9 else t1
    return best


def surface_point_on_ray(object_id, cam_T_obj, ray):
    """Ground truth: the first point of catalogue object `object_id`'s surface (its primitives,
    at pose cam_T_obj: 4x4 object bottom-centre frame in the camera optical frame) on the ray
    from the camera centre along `ray` (3-vector, optical frame); optical frame, m, or None."""
    ray = np.asarray(ray, dtype=float)
    ray = ray / np.linalg.norm(ray)
    obj_T_cam = np.linalg.inv(cam_T_obj)
    o = obj_T_cam[:3, 3]
    d = obj_T_cam[:3, :3] @ ray
    t = min(_ray_hits_part(p, o, d) for p in OBJECTS[object_id].parts)
    return t * ray if math.isfinite(t) else None


def surface_point_along_pixel(sim, name, u, v, intrinsics=None):
    """Ground truth: the first point of object `name`'s true surface on the camera ray through
    ROS pixel (u, v) (pinhole, no distortion), in the camera optical frame (m); None if the ray
    misses the object. This is the "visible surface point" a perfect depth reading at (u, v)
    would give."""
    k = intrinsics or sim.config.camera
    cam_T_obj = np.linalg.inv(sim.camera_pose()) @ sim.body_pose(name)
    ray = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    return surface_point_on_ray(sim.object_id(name), cam_T_obj, ray)


def _spec(object_or_spec):
    return object_or_spec if isinstance(object_or_spec, ObjectSpec) else OBJECTS[object_or_spec]


def silhouette_points(object_id, cam_T_obj):
    """Points on the surfaces of an object's primitives (rims of cylinders, box corners, sphere
    samples), Nx3 in the camera optical frame (m): their projections' hull is its silhouette.
    object_id: a catalogue id or an ObjectSpec (a randomised instance)."""
    spec = _spec(object_id)
    pts = []
    ang = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    for part in spec.parts:
        c = np.asarray(part.position, dtype=float)
        if part.shape == "cylinder":
            r, h = part.size
            for z in (-h / 2, h / 2):
                pts += [c + [r * math.cos(a), r * math.sin(a), z] for a in ang]
        elif part.shape == "sphere":
            r = part.size[0]
            for el in np.linspace(-math.pi / 2, math.pi / 2, 9):
                pts += [c + r * np.array([math.cos(el) * math.cos(a), math.cos(el) * math.sin(a),
                                          math.sin(el)]) for a in ang]
        else:
            hx, hy, hz = np.asarray(part.size) / 2
            pts += [c + [sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                    for sz in (-1, 1)]
    p = np.c_[np.array(pts), np.ones(len(pts))]
    return (np.asarray(cam_T_obj) @ p.T).T[:, :3]


def reference_point_from_pose(object_id, cam_T_obj, intrinsics):
    """The reference point (see `reference_point`) of an unoccluded object from its true pose
    alone (no segmentation: the box is that of its projected silhouette, which equals the box of
    its visible pixels when nothing hides it). Returns (point (3,) m or None, box)."""
    uv = intrinsics.project(silhouette_points(object_id, cam_T_obj)) + 0.5
    box = (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()),
           float(uv[:, 1].max()))
    u, v = 0.5 * (box[0] + box[2]) - 0.5, 0.5 * (box[1] + box[3]) - 0.5
    ray = np.array([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, 1.0])
    return surface_point_on_ray(object_id, cam_T_obj, ray), box


def visible_box(seg, body_id):
    """(x1, y1, x2, y2, n_pixels) of body `body_id`'s visible pixels (continuous coordinates), or
    None when none are visible. seg: PyBullet segmentation mask (body ids; objects have no links,
    so their pixels hold exactly their body id)."""
    ys, xs = np.nonzero(seg == body_id)
    if xs.size == 0:
        return None
    return (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1), int(xs.size))


def reference_point(sim, name, seg=None, intrinsics=None):
    """The object's ground-truth reference point in the camera optical frame (m).

    Definition: the first point of the object's true surface on the camera ray through the
    centre of the object's true visible bounding box (the box of its pixels in the simulator's
    segmentation mask) -- the visible surface point at the box centre. For an upright cylinder
    seen from the head this is the front face (about a radius in front of the axis) at the height
    where the box-centre ray meets it; for the orange the near side of the sphere on that ray.
    It is what the localizer measures (depth at the box centre along the box-centre ray) with a
    perfect box and a perfect depth reading, so the localizer's error against it is its detection
    error plus its depth-sampling error. Returns (point (3,), box) or (None, None) if unseen.
    """
    if seg is None:
        _, _, seg = sim.render(intrinsics, segmentation=True)
    box = visible_box(seg, sim.bodies[name])
    if box is None:
        return None, None
    u = (box[0] + box[2]) / 2 - 0.5
    v = (box[1] + box[3]) / 2 - 0.5
    return surface_point_along_pixel(sim, name, u, v, intrinsics), box


def silhouette_hull_px(sim, name, intrinsics=None, spec=None, world_T_obj=None):
    """Area (px, inside the image) of the convex hull of object `name`'s projected surface: its
    unoccluded silhouette, for the visible fraction. 0 when it is behind the camera. For a body
    that is not a simulator object (a randomised instance) give its `spec` and its bottom-centre
    pose `world_T_obj` (4x4, base_link) instead of a name."""
    k = intrinsics or sim.config.camera
    if spec is None:
        spec, world_T_obj = sim.object_id(name), sim.body_pose(name)
    cam_T_obj = np.linalg.inv(sim.camera_pose()) @ world_T_obj
    pc = silhouette_points(spec, cam_T_obj)
    if np.any(pc[:, 2] < 0.05):
        return 0
    uv = k.project(pc) + 0.5                       # continuous coordinates
    hull = cv2.convexHull(uv.astype(np.float32))
    mask = np.zeros((k.height, k.width), np.uint8)
    cv2.fillConvexPoly(mask, np.round(hull[:, 0] * 4).astype(np.int32), 1, shift=2)
    return int(mask.sum())


# ------------------------------------------------------------------------------ random instances
def _hsv_rgba(h, s, v):
    bgr = cv2.cvtColor(np.uint8([[[int(h * 179) % 180, int(s * 255), int(v * 255)]]]),
                       cv2.COLOR_HSV2RGB)[0, 0]
    return tuple(float(c) / 255.0 for c in bgr) + (1.0,)


def _any_colour(rng):
    """Any colour: a random hue, saturation and brightness, or a grey / white / black."""
    if rng.random() < 0.2:
        g = rng.uniform(0.05, 0.97)
        return (g, g, min(1.0, g * rng.uniform(0.92, 1.08)), 1.0)
    return _hsv_rgba(rng.random(), rng.uniform(0.15, 1.0), rng.uniform(0.2, 1.0))


def _cylinder(r, h, z0, rgba, collides=True):
    return Part("cylinder", (float(r), float(h)), (0.0, 0.0, float(z0 + h / 2.0)), rgba, collides)


def _bands(rng, radius, z_lo, z_hi, p_first, p_second):
    """0-2 decorative bands (labels, stripes) on a cylinder of `radius` between z_lo and z_hi."""
    parts = []
    for p in (p_first, p_second):
        if rng.random() >= p:
            break
        h = (z_hi - z_lo) * rng.uniform(0.08, 0.5)
        z0 = rng.uniform(z_lo, z_hi - h)
        parts.append(_cylinder(radius + 0.0005 * (len(parts) + 1), h, z0, _any_colour(rng),
                               collides=False))
    return parts


def _random_bottle(spec, rng):
    body = spec.parts[0]
    r0 = body.size[0]
    height = rng.uniform(0.12, 0.25)
    # radius +-25 %, the body at least 2.2 times as tall as wide (shorter ones read as jars)
    r = float(np.clip(r0 * rng.uniform(0.75, 1.25), 0.022, min(0.045, height / 4.4)))
    neck_r = r * rng.uniform(0.45, 0.7)
    cap_r = neck_r * rng.uniform(0.85, 1.1)
    cap_h = height * rng.uniform(0.05, 0.1)
    neck_h = height * rng.uniform(0.08, 0.2)
    body_h = height - cap_h - neck_h
    if rng.random() < 0.5:                     # clear / tinted plastic or glass
        colour = _hsv_rgba(rng.random(), rng.uniform(0.05, 0.55), rng.uniform(0.6, 1.0))
    else:
        colour = _any_colour(rng)
    parts = [_cylinder(r, body_h, 0.0, colour)]
    if rng.random() < 0.45:                    # a shoulder between the body and the neck
        sh = min(neck_h * 0.5, body_h * 0.15)
        parts.append(_cylinder(0.5 * (r + neck_r), sh, body_h - 1e-4, colour))
    parts.append(_cylinder(neck_r, neck_h, body_h, colour))
    parts.append(_cylinder(cap_r, cap_h, body_h + neck_h, _any_colour(rng)))
    parts += _bands(rng, r, 0.05 * body_h, 0.95 * body_h, 0.85, 0.3)
    return ObjectSpec(spec.object_id + "~random", spec.class_name, float(height), 2 * r,
                      spec.mass, spec.lateral_friction, parts)


def _random_cup(spec, rng):
    r0, h0 = spec.parts[0].size
    if rng.random() < 0.5:
        height, r = h0 * rng.uniform(0.75, 1.35), r0 * rng.uniform(0.75, 1.25)
    else:
        height, r = rng.uniform(0.05, 0.13), rng.uniform(0.025, 0.05)
    height, r = float(np.clip(height, 0.05, 0.13)), float(np.clip(r, 0.025, 0.05))
    r = max(r, height / 3.4)      # at most 1.7 times as tall as wide (taller ones read as bottles)
    colour = _any_colour(rng)
    parts = []
    tapered = rng.random() < 0.4
    if tapered:                                # stacked cylinders widening upwards
        n = int(rng.integers(3, 5))
        bottom = rng.uniform(0.7, 0.92)
        band = int(rng.integers(n)) if rng.random() < 0.5 else -1
        band_colour = _any_colour(rng)
        for i in range(n):
            ri = r * (bottom + (1 - bottom) * (i + 1) / n)
            parts.append(_cylinder(ri, height / n, i * height / n,
                                   band_colour if i == band else colour))
    else:
        parts.append(_cylinder(r, height, 0.0, colour))
        parts += _bands(rng, r, 0.05 * height, 0.95 * height, 0.45, 0.25)
    u = rng.random()
    if u < 0.25:                               # a lid
        lid_h = rng.uniform(0.004, 0.012)
        parts.append(_cylinder(r + 0.0007, lid_h, height - lid_h + 1e-4, _any_colour(rng),
                               collides=False))
    elif u < 0.75:                             # the inside (or a drink) seen over the rim
        parts.append(_cylinder(r * rng.uniform(0.9, 0.99), 0.004, height - 0.0035,
                               _hsv_rgba(rng.random(), rng.uniform(0, 1), rng.uniform(0.05, 0.5)),
                               collides=False))
    if rng.random() < (0.35 if tapered else 0.6):   # a handle on one of four sides
        t, w = rng.uniform(0.008, 0.015), rng.uniform(0.008, 0.016)
        hv = height * rng.uniform(0.35, 0.75)
        zc = float(np.clip(height * rng.uniform(0.4, 0.6), hv / 2 + 0.003, height - hv / 2 - 0.003))
        gap = rng.uniform(0.003, 0.012)
        off = r + gap + t / 2
        hc = colour if rng.random() < 0.8 else _any_colour(rng)
        side = int(rng.integers(4))
        ax = (1.0, 0.0) if side < 2 else (0.0, 1.0)
        sign = 1.0 if side % 2 == 0 else -1.0
        def bar(radial, tangential, vertical, centre_r, z):
            size = (radial, tangential, vertical) if side < 2 else (tangential, radial, vertical)
            return Part("box", tuple(float(v) for v in size),
                        (float(sign * ax[0] * centre_r), float(sign * ax[1] * centre_r), float(z)),
                        hc)
        parts.append(bar(t, w, hv, off, zc))
        if rng.random() < 0.5:                 # connectors from the body to the bar
            reach = gap + 0.003
            for z in (zc + hv / 2 - t / 2, zc - hv / 2 + t / 2):
                parts.append(bar(reach, w, t, r - 0.002 + reach / 2, z))
    return ObjectSpec(spec.object_id + "~random", spec.class_name, height, 2 * r, spec.mass,
                      spec.lateral_friction, parts)


def _random_orange(spec, rng):
    r = rng.uniform(0.03, 0.045)
    colour = _hsv_rgba(rng.uniform(0.045, 0.11), rng.uniform(0.75, 1.0), rng.uniform(0.72, 1.0))
    parts = [Part("sphere", (float(r),), (0.0, 0.0, float(r)), colour)]
    if rng.random() < 0.3:                     # the stem end
        parts.append(Part("sphere", (float(rng.uniform(0.003, 0.006)),),
                          (0.0, 0.0, float(2 * r - 0.002)),
                          _hsv_rgba(rng.uniform(0.12, 0.3), rng.uniform(0.4, 0.9),
                                    rng.uniform(0.25, 0.6)), collides=False))
    return ObjectSpec(spec.object_id + "~random", spec.class_name, 2 * r, 2 * r, spec.mass,
                      spec.lateral_friction, parts)


_RANDOMISERS = {"bottle": _random_bottle, "cup": _random_cup, "orange": _random_orange}


def randomised_spec(spec, rng):
    """A new random instance of `spec`'s class, built from the benchmark object's ObjectSpec
    (its class and proportions): sizes, colours, bands, caps, lids, handles, tapering. Its
    object_id is spec's + '~random'. Raises ValueError for an evaluation-only object (those are
    never training data) or an unknown class."""
    if spec.object_id in EVALUATION_ONLY or spec.object_id.split("~")[0] in EVALUATION_ONLY:
        raise ValueError("'%s' is evaluation-only: no training instance is made from it"
                         % spec.object_id)
    if spec.class_name not in _RANDOMISERS:
        raise ValueError("no randomiser for class '%s'" % spec.class_name)
    return _RANDOMISERS[spec.class_name](spec, rng)


def spawn_spec(sim, spec, x, y, yaw, rgba_scale=None):
    """Add a static, visual-only body of `spec` (a catalogue or randomised instance) standing
    on the table at grid (x, y) m, yaw rad; returns its PyBullet id. Its base frame is the
    object's bottom-centre frame. Only for rendering: nothing collides with it."""
    c = sim.client
    kinds = {"cylinder": pybullet.GEOM_CYLINDER, "box": pybullet.GEOM_BOX,
             "sphere": pybullet.GEOM_SPHERE}
    kw = dict(shapeTypes=[], radii=[], halfExtents=[], lengths=[], rgbaColors=[],
              visualFramePositions=[])
    for part in spec.parts:
        kw["shapeTypes"].append(kinds[part.shape])
        kw["radii"].append(part.size[0] if part.shape != "box" else 0.0)
        kw["halfExtents"].append([s / 2 for s in part.size] if part.shape == "box" else [0, 0, 0])
        kw["lengths"].append(part.size[1] if part.shape == "cylinder" else 0.0)
        kw["visualFramePositions"].append(list(part.position))
        kw["rgbaColors"].append(list(part.rgba))
    vis = c.createVisualShapeArray(**kw)
    bx, by = sim.grid_to_base(x, y)
    return c.createMultiBody(0, -1, vis, [bx, by, sim.config.table.height + 0.0005],
                             c.getQuaternionFromEuler([0, 0, yaw]))


# ------------------------------------------------------------------------------ random scenes
@dataclass
class Layout:
    objects: List[Tuple[str, float, float, float]]        # (object_id, x, y, yaw), grid frame
    distractors: List[dict]
    table_rgba: Tuple[float, float, float, float]
    floor_rgba: Tuple[float, float, float, float]
    arm: str                                              # "resting", "ready" or "ik"
    specs: List[ObjectSpec] = field(default_factory=list) # per object: catalogue or randomised
    names: List[str] = field(default_factory=list)        # body names once built
    body_ids: List[int] = field(default_factory=list)     # PyBullet ids once built
    distractor_ids: List[int] = field(default_factory=list)


def _distractor_colour(rng):
    """A colour away from the class objects' (orange, bottle blue, mug red, cup white/yellow):
    hues in green..cyan..purple..pink or greys/blacks."""
    if rng.random() < 0.25:
        g = rng.uniform(0.05, 0.6)
        return (g, g, g * rng.uniform(0.9, 1.1), 1.0)
    h = rng.choice([rng.uniform(0.22, 0.5), rng.uniform(0.68, 0.92)])
    return _hsv_rgba(h, rng.uniform(0.35, 1.0), rng.uniform(0.3, 0.95))


def _sample_distractor(rng, randomise):
    kind = str(rng.choice(["box", "sphere", "cylinder", "disc"]))
    if kind == "box":
        size = [rng.uniform(0.03, 0.14), rng.uniform(0.03, 0.14), rng.uniform(0.02, 0.16)]
        r = 0.5 * math.hypot(size[0], size[1])
    elif kind == "sphere":
        size = [rng.uniform(0.015, 0.03) if rng.random() < 0.5 else rng.uniform(0.05, 0.07)]
        r = size[0]
    elif kind == "cylinder":      # thin and tall, or wide and low: no cup/bottle shapes
        if rng.random() < 0.5:
            size = [rng.uniform(0.01, 0.02), rng.uniform(0.08, 0.25)]
        else:
            size = [rng.uniform(0.06, 0.09), rng.uniform(0.015, 0.04)]
        r = size[0]
    else:
        size = [rng.uniform(0.04, 0.12), rng.uniform(0.004, 0.012)]
        r = size[0]
    # randomised scenes: the instances take any colour, so only shape tells a class; distractors
    # too, except spheres (a sphere in an orange's colours would be an orange)
    colour = _any_colour(rng) if randomise and kind != "sphere" and rng.random() < 0.6 \
        else _distractor_colour(rng)
    return kind, size, r, colour


def sample_layout(sim, rng, randomise=False, object_ids=BENCHMARK_OBJECTS, n_objects=None,
                  n_distractors=None, p_catalogue=0.25):
    """A random layout (not yet in the simulator), objects drawn from `object_ids` (the
    benchmark objects unless an evaluation set asks otherwise). randomise: each object is a
    `randomised_spec` of its catalogue spec, except with probability p_catalogue the catalogue
    object itself; distractors then take any colour but a sphere's. n_objects / n_distractors:
    (lo, hi) inclusive counts (default 1-4 objects, 0-3 distractors)."""
    t = sim.config.table
    n_objects = n_objects or (1, 4)
    n_distractors = n_distractors or (0, 3)
    while True:
        n_obj = int(rng.integers(n_objects[0], n_objects[1] + 1))
        n_dis = int(rng.integers(n_distractors[0], n_distractors[1] + 1))
        placed, objects, specs, distractors = [], [], [], []
        tries = 0
        while len(objects) < n_obj and tries < 200:
            tries += 1
            oid = str(rng.choice(object_ids))
            spec = OBJECTS[oid]
            if randomise and rng.random() >= p_catalogue:
                spec = randomised_spec(spec, rng)
            r = footprint_radius(spec)
            x, y = rng.uniform(-0.42, 0.42), rng.uniform(-0.10, 0.42)
            bx, by = sim.grid_to_base(x, y)
            margin = spec.width / 2 + 0.012
            if not (t.near_edge_x + margin <= bx <= t.near_edge_x + t.depth - margin
                    and abs(by - t.centre_y) <= t.width / 2 - margin):
                continue
            if any(math.hypot(x - px, y - py) < r + pr + 0.01 for px, py, pr in placed):
                continue
            placed.append((x, y, r))
            objects.append((oid, x, y, float(rng.uniform(-math.pi, math.pi))))
            specs.append(spec)
        tries = 0
        while len(distractors) < n_dis and tries < 200:
            tries += 1
            kind, size, r, colour = _sample_distractor(rng, randomise)
            x, y = rng.uniform(-0.45, 0.45), rng.uniform(-0.10, 0.45)
            bx, by = sim.grid_to_base(x, y)
            if not (t.near_edge_x + r <= bx <= t.near_edge_x + t.depth - r
                    and abs(by - t.centre_y) <= t.width / 2 - r):
                continue
            if any(math.hypot(x - px, y - py) < r + pr + 0.01 for px, py, pr in placed):
                continue
            placed.append((x, y, r))
            distractors.append(dict(kind=kind, size=size, x=x, y=y,
                                    yaw=float(rng.uniform(-math.pi, math.pi)), rgba=colour))
        if objects and not is_benchmark_like(objects, len(distractors)):
            break
    table = _hsv_rgba(rng.random(), rng.uniform(0.0, 0.6), rng.uniform(0.25, 0.95))
    if rng.random() < 0.3:
        table = TableSpec().rgba                          # the simulator's own table colour
    floor_v = rng.uniform(0.3, 0.9)
    floor = _hsv_rgba(rng.random(), rng.uniform(0.0, 0.25), floor_v)
    arm = str(rng.choice(["resting", "ready", "ik", "ik"], p=[0.35, 0.15, 0.25, 0.25]))
    return Layout(objects, distractors, table, floor, arm, specs)


def build_layout(sim, layout, rng, kinematics=None, poses=None):
    """Put a layout into the simulator (removing what was there); returns the layout. Objects
    are static visual bodies of their specs (`spawn_spec`), for rendering only."""
    from vs_grasping.robot.poses import load_named_poses
    poses = poses or load_named_poses()
    c = sim.client
    sim.reset(poses["resting"], remove_objects=True)
    clear_objects(sim, layout)
    specs = layout.specs or [OBJECTS[o[0]] for o in layout.objects]
    layout.specs = list(specs)
    layout.body_ids = [spawn_spec(sim, spec, x, y, yaw)
                       for spec, (_, x, y, yaw) in zip(specs, layout.objects)]
    layout.names = ["obj%d" % i for i in range(len(layout.objects))]
    layout.distractor_ids = []
    th = sim.config.table.height
    for d in layout.distractors:
        bx, by = sim.grid_to_base(d["x"], d["y"])
        if d["kind"] == "box":
            vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[s / 2 for s in d["size"]],
                                      rgbaColor=d["rgba"])
            z = d["size"][2] / 2
        elif d["kind"] == "sphere":
            vis = c.createVisualShape(pybullet.GEOM_SPHERE, radius=d["size"][0], rgbaColor=d["rgba"])
            z = d["size"][0]
        else:
            vis = c.createVisualShape(pybullet.GEOM_CYLINDER, radius=d["size"][0],
                                      length=d["size"][1], rgbaColor=d["rgba"])
            z = d["size"][1] / 2
        layout.distractor_ids.append(c.createMultiBody(
            0, -1, vis, [bx, by, th + z + 0.0005], c.getQuaternionFromEuler([0, 0, d["yaw"]])))
    sim.set_table_color(layout.table_rgba)
    c.changeVisualShape(sim.bodies["floor"], -1, rgbaColor=list(layout.floor_rgba))
    q = poses["resting"] if layout.arm == "resting" else poses["ready"]
    if layout.arm == "ik" and kinematics is not None and layout.objects:
        _, x, y, _ = layout.objects[int(rng.integers(len(layout.objects)))]
        bx, by = sim.grid_to_base(x, y)
        target = np.array([bx + rng.uniform(-0.15, 0.05), by + rng.uniform(-0.12, 0.12),
                           sim.config.table.height + rng.uniform(0.06, 0.30)])
        res = kinematics.ik(target, seed=poses["ready"], position_only=True, rng=rng,
                            max_restarts=20, time_budget=0.05)
        if res.success:
            q = res.q
    sim.reset(q)
    q_f = rng.uniform(0, 60)
    for j in sim.finger_idx:
        c.resetJointState(sim.robot, j, float(closure_to_angles(q_f, sim.config.finger_max_closure)[0]), 0.0)
    return layout


def clear_distractors(sim, layout):
    for b in layout.distractor_ids:
        sim.client.removeBody(b)
    layout.distractor_ids = []


def clear_objects(sim, layout):
    """Remove a built layout's object bodies (and its distractors)."""
    for b in layout.body_ids:
        sim.client.removeBody(b)
    layout.body_ids = []
    clear_distractors(sim, layout)


def random_light(rng):
    """getCameraImage lighting arguments, or {} (the bridge's default lighting) 35% of the time.
    (PyBullet 3.2.7 honours the direction, and shadows in TinyRenderer; the other arguments are
    passed for renderers that read them.)"""
    if rng.random() < 0.35:
        return {}
    return random_light_direction(rng)


def random_light_direction(rng):
    """Random lighting arguments, never {} (see `random_light`)."""
    az, el = rng.uniform(-math.pi, math.pi), rng.uniform(0.35, 1.45)
    tint = rng.uniform(0.8, 1.0, 3)
    return dict(lightDirection=[math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                                math.sin(el)],
                lightColor=(tint / tint.max()).tolist(), lightDistance=2.0,
                lightAmbientCoeff=float(rng.uniform(0.3, 0.75)),
                lightDiffuseCoeff=float(rng.uniform(0.3, 0.8)),
                lightSpecularCoeff=float(rng.uniform(0.0, 0.4)),
                shadow=int(rng.random() < 0.3))


def render_lit(sim, light):
    """Head camera RGB (HxWx3 uint8) and segmentation (HxW int32) under `light` arguments."""
    from vs_grasping.sim.simulator import _c_stdout_to_stderr      # EGL prints on stdout
    k = sim.config.camera
    kw = dict(light)
    kw.setdefault("shadow", 0)
    with _c_stdout_to_stderr():
        _, _, rgba, _, seg = sim.client.getCameraImage(
            k.width, k.height, opengl_view(sim.camera_pose()), opengl_projection(k),
            renderer=sim._renderer, **kw)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[:, :, :3]
    return np.ascontiguousarray(rgb), np.asarray(seg, dtype=np.int32).reshape(k.height, k.width)


def _body_pose(sim, body):
    pos, orn = sim.client.getBasePositionAndOrientation(body)
    m = np.eye(4)
    m[:3, :3] = np.array(pybullet.getMatrixFromQuaternion(orn)).reshape(3, 3)
    m[:3, 3] = pos
    return m


def labels_from_seg(sim, layout, seg, with_objects=False):
    """(labels [(class_index, x1, y1, x2, y2)], ignore boxes [(x1, y1, x2, y2)]) at render size;
    with_objects: also the layout object index of each label, as a third list."""
    labels, ignore, which = [], [], []
    for i, (spec, body) in enumerate(zip(layout.specs, layout.body_ids)):
        box = visible_box(seg, body)
        if box is None:
            continue
        n_px = box[4]
        full = silhouette_hull_px(sim, None, spec=spec, world_T_obj=_body_pose(sim, body))
        frac = n_px / full if full > 0 else 0.0
        if n_px >= MIN_VISIBLE_PX and frac >= MIN_VISIBLE_FRACTION:
            labels.append((CLASS_NAMES.index(spec.class_name),) + box[:4])
            which.append(i)
        else:
            ignore.append(box[:4])
    return (labels, ignore, which) if with_objects else (labels, ignore)


def sample_table_height(rng, randomise):
    """Training table height (m): the simulator's own 35% of the time, else uniform in
    TRAIN_TABLE_HEIGHTS; always the simulator's own when not randomising."""
    if not randomise or rng.random() < 0.35:
        return DEFAULT_TABLE_HEIGHT
    return float(rng.uniform(*TRAIN_TABLE_HEIGHTS))


class _SimPair:
    """Two simulator clients on one table: `lit` renders random light directions, `default`
    never gets a light argument (the EGL renderer keeps the last direction it was given, so
    the bridge's default lighting needs a client of its own)."""

    def __init__(self, renderer, seed, table_height):
        from vs_grasping.sim.simulator import SimConfig, Simulator
        cfg = lambda: SimConfig(renderer=renderer, seed=seed,
                                table=TableSpec(height=table_height))
        self.lit = Simulator(cfg())
        try:
            self.default = Simulator(cfg())
        except Exception:
            self.lit.close()
            raise
        self.table_height = table_height

    def close(self):
        self.lit.close()
        self.default.close()


def shrink(rgb, size=STORE_SIZE):
    """Resize as the detector's pre-processing does (INTER_AREA when shrinking)."""
    if (rgb.shape[1], rgb.shape[0]) == tuple(size):
        return rgb
    return cv2.resize(rgb, tuple(size), interpolation=cv2.INTER_AREA)


def generate(out_dir, n_images, seed, renderer="auto", views_per_layout=2, store_size=STORE_SIZE,
             prefix="img", log_every=100, randomise=False, layouts_per_table=20):
    """Render `n_images` labelled images into out_dir/<prefix>_NNNNNN.png (RGB, `store_size`;
    None = full 640x480) plus out_dir/<prefix>.json (list of {file, labels, ignore, objects,
    renderer, scale, table_height, light}); boxes are scaled to the stored size, `objects` names
    each label's instance (catalogue id, '~random' for a randomised one). randomise: randomised
    instances (`randomised_spec`) and table heights (a new table every `layouts_per_table`
    layouts), else the catalogue's benchmark objects on the simulator's table (held-out sets).
    Deterministic for a given seed, renderer and randomise."""
    from vs_grasping.planning.kinematics import ArmKinematics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.robot.poses import load_named_poses

    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(seed)
    poses = load_named_poses()
    kin = ArmKinematics(load_robot_urdf())
    records = []
    pair = None
    i = n_layouts = 0
    try:
        while i < n_images:
            fresh = (i % 400) < views_per_layout and n_layouts > 0    # GL memory, now and then
            if pair is None or fresh or (randomise and n_layouts % layouts_per_table == 0):
                if pair is not None:
                    pair.close()
                pair = _SimPair(renderer, seed, sample_table_height(rng, randomise))
            default_light = rng.random() < 0.35
            sim = pair.default if default_light else pair.lit
            layout = build_layout(sim, sample_layout(sim, rng, randomise), rng, kin, poses)
            n_layouts += 1
            for _ in range(views_per_layout):
                if i >= n_images:
                    break
                if rng.random() < 0.15:
                    pan = rng.uniform(-PAN_RANGE, PAN_RANGE)
                else:
                    _, x, y, _ = layout.objects[int(rng.integers(len(layout.objects)))]
                    pan = float(np.clip(pan_toward(sim, x, y) + rng.normal(0, 0.12),
                                        -PAN_RANGE, PAN_RANGE))
                aim_head(sim, pan)
                light = {} if default_light else random_light_direction(rng)
                rgb, seg = render_lit(sim, light)
                labels, ignore, which = labels_from_seg(sim, layout, seg, with_objects=True)
                scale = 1.0
                if store_size is not None:
                    scale = store_size[0] / rgb.shape[1]
                    rgb = shrink(rgb, store_size)
                fname = "%s_%06d.png" % (prefix, i)
                cv2.imwrite(os.path.join(out_dir, fname), rgb[:, :, ::-1])
                records.append(dict(
                    file=fname, renderer=sim.renderer_name, scale=scale,
                    labels=[[c] + [round(v * scale, 2) for v in b] for c, *b in labels],
                    ignore=[[round(v * scale, 2) for v in b] for b in ignore],
                    objects=[layout.specs[k].object_id for k in which],
                    table_height=round(pair.table_height, 4),
                    light="default" if default_light else "random"))
                i += 1
                if log_every and i % log_every == 0:
                    _log.info("%s: %d / %d images", prefix, i, n_images)
            clear_objects(sim, layout)
    finally:
        if pair is not None:
            pair.close()
    with open(os.path.join(out_dir, prefix + ".json"), "w") as f:
        json.dump(records, f)
    return records


# ------------------------------------------------------------------------------ evaluation sets
UNSEEN_KINDS = ("alone", "distractors", "mixed")


def unseen_scenes(n_scenes=300, seed=100, object_ids=EVALUATION_ONLY,
                  table_heights=UNSEEN_TABLE_HEIGHTS, renderer="auto", scenes_per_table=5):
    """The unseen-instance evaluation set: `n_scenes` full-size (640x480) renders of the
    evaluation-only objects as the robot sees them (the bridge's default lighting, the
    simulator's table colour, resting or ready arm, head panned toward an object), in three
    kinds taking turns: 'alone' (one object, nothing else), 'distractors' (one object among 1-4
    distractors), 'mixed' (2-3 objects, 0-3 distractors). Random positions and yaws; table
    height uniform in `table_heights` (a new table every `scenes_per_table` scenes).
    Deterministic for a seed. Returns a list of dicts {rgb, labels [[class, x1, y1, x2, y2]],
    ignore, objects (object id per label), kind, table_height}."""
    from vs_grasping.robot.poses import load_named_poses
    from vs_grasping.sim.simulator import SimConfig, Simulator
    rng = np.random.default_rng(seed)
    poses = load_named_poses()
    out = []
    sim = None
    counts = {"alone": ((1, 1), (0, 0)), "distractors": ((1, 1), (1, 4)),
              "mixed": ((2, 3), (0, 3))}
    try:
        for i in range(n_scenes):
            if i % scenes_per_table == 0:   # a fresh client: default lighting, a new table
                if sim is not None:
                    sim.close()
                h = float(rng.uniform(*table_heights))
                sim = Simulator(SimConfig(renderer=renderer, seed=seed, table=TableSpec(height=h)))
            kind = UNSEEN_KINDS[i % len(UNSEEN_KINDS)]
            n_obj, n_dis = counts[kind]
            layout = sample_layout(sim, rng, False, object_ids, n_obj, n_dis)
            layout.table_rgba = TableSpec().rgba
            layout.floor_rgba = (0.75, 0.75, 0.72, 1.0)
            layout.arm = "resting" if rng.random() < 0.7 else "ready"
            build_layout(sim, layout, rng, None, poses)
            _, x, y, _ = layout.objects[int(rng.integers(len(layout.objects)))]
            aim_head(sim, pan_toward(sim, x, y))
            rgb, seg = render_lit(sim, {})
            labels, ignore, which = labels_from_seg(sim, layout, seg, with_objects=True)
            out.append(dict(rgb=rgb, labels=[list(l) for l in labels],
                            ignore=[list(b) for b in ignore],
                            objects=[layout.specs[k].object_id for k in which], kind=kind,
                            table_height=round(sim.config.table.height, 4)))
            clear_objects(sim, layout)
    finally:
        if sim is not None:
            sim.close()
    return out


def load_records(out_dir, prefix):
    with open(os.path.join(out_dir, prefix + ".json")) as f:
        return json.load(f)


def _main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description="Render a labelled detection data set.")
    ap.add_argument("--out", required=True)
    ap.add_argument("--images", type=int, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--renderer", default="auto", choices=("auto", "egl", "tiny"))
    ap.add_argument("--prefix", default="img")
    ap.add_argument("--full-size", action="store_true", help="store 640x480 (held-out sets)")
    ap.add_argument("--randomise", action="store_true",
                    help="randomised instances and table heights (training sets)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    generate(a.out, a.images, a.seed, a.renderer, store_size=None if a.full_size else STORE_SIZE,
             prefix=a.prefix, randomise=a.randomise)


if __name__ == "__main__":
    _main()
