"""Labelled detection images rendered by the simulator, and simulator ground truth for perception.

Everything here is ROS-free and torch-free; it drives `vs_grasping.sim.Simulator`.

Classes (COCO names, index order of the shipped model): 0 `bottle` (water_bottle), 1 `cup`
(tall_mug, coffee_cup, espresso_cup), 2 `orange` (orange).

Boxes are in continuous image coordinates: x from the left edge of the image, y from the top edge,
in pixels, so a box covering pixel columns c0..c1 spans x = c0 .. c1 + 1 (the convention of YOLO
labels and exports). A ROS pixel coordinate (sensor_msgs/CameraInfo: pixel centres at integers)
is u = x - 0.5.

Randomised scenes (`sample_layout`, `render_view`): 1-4 catalogue objects at random positions
and yaws on the table, 0-3 distractor primitives (boxes, spheres, cylinders, discs) in colours and
sizes chosen away from the class objects, a random table and floor colour, an arm pose (resting,
ready, or a random IK pose with the hand near an object, so it partly occludes), a head pan within
+/- 0.6 rad (mostly toward an object), and random lighting (direction, colour, ambient / diffuse /
specular coefficients, shadows) or the bridge's default lighting. Labels come from the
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
from vs_grasping.sim.objects import BENCHMARK_OBJECTS, OBJECTS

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


def silhouette_points(object_id, cam_T_obj):
    """Points on the surfaces of an object's primitives (rims of cylinders, box corners, sphere
    samples), Nx3 in the camera optical frame (m): their projections' hull is its silhouette."""
    spec = OBJECTS[object_id]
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


def silhouette_hull_px(sim, name, intrinsics=None):
    """Area (px, inside the image) of the convex hull of object `name`'s projected surface: its
    unoccluded silhouette, for the visible fraction. 0 when it is behind the camera."""
    k = intrinsics or sim.config.camera
    cam_T_obj = np.linalg.inv(sim.camera_pose()) @ sim.body_pose(name)
    pc = silhouette_points(sim.object_id(name), cam_T_obj)
    if np.any(pc[:, 2] < 0.05):
        return 0
    uv = k.project(pc) + 0.5                       # continuous coordinates
    hull = cv2.convexHull(uv.astype(np.float32))
    mask = np.zeros((k.height, k.width), np.uint8)
    cv2.fillConvexPoly(mask, np.round(hull[:, 0] * 4).astype(np.int32), 1, shift=2)
    return int(mask.sum())


# ------------------------------------------------------------------------------ random scenes
@dataclass
class Layout:
    objects: List[Tuple[str, float, float, float]]        # (object_id, x, y, yaw), grid frame
    distractors: List[dict]
    table_rgba: Tuple[float, float, float, float]
    floor_rgba: Tuple[float, float, float, float]
    arm: str                                              # "resting", "ready" or "ik"
    names: List[str] = field(default_factory=list)        # body names once built
    distractor_ids: List[int] = field(default_factory=list)


def _hsv_rgba(h, s, v):
    bgr = cv2.cvtColor(np.uint8([[[int(h * 179) % 180, int(s * 255), int(v * 255)]]]),
                       cv2.COLOR_HSV2RGB)[0, 0]
    return tuple(float(c) / 255.0 for c in bgr) + (1.0,)


def _distractor_colour(rng):
    """A colour away from the class objects' (orange, bottle blue, mug red, cup white/yellow):
    hues in green..cyan..purple..pink or greys/blacks."""
    if rng.random() < 0.25:
        g = rng.uniform(0.05, 0.6)
        return (g, g, g * rng.uniform(0.9, 1.1), 1.0)
    h = rng.choice([rng.uniform(0.22, 0.5), rng.uniform(0.68, 0.92)])
    return _hsv_rgba(h, rng.uniform(0.35, 1.0), rng.uniform(0.3, 0.95))


def sample_layout(sim, rng):
    """A random layout (not yet in the simulator)."""
    t = sim.config.table
    while True:
        n_obj = int(rng.integers(1, 5))
        n_dis = int(rng.integers(0, 4))
        placed, objects, distractors = [], [], []
        tries = 0
        while len(objects) < n_obj and tries < 200:
            tries += 1
            oid = str(rng.choice(BENCHMARK_OBJECTS))
            r = OBJECTS[oid].width / 2 + (0.015 if oid == "tall_mug" else 0.0)
            x, y = rng.uniform(-0.42, 0.42), rng.uniform(-0.10, 0.42)
            bx, by = sim.grid_to_base(x, y)
            margin = OBJECTS[oid].width / 2 + 0.012
            if not (t.near_edge_x + margin <= bx <= t.near_edge_x + t.depth - margin
                    and abs(by - t.centre_y) <= t.width / 2 - margin):
                continue
            if any(math.hypot(x - px, y - py) < r + pr + 0.01 for px, py, pr in placed):
                continue
            placed.append((x, y, r))
            objects.append((oid, x, y, float(rng.uniform(-math.pi, math.pi))))
        tries = 0
        while len(distractors) < n_dis and tries < 200:
            tries += 1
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
            x, y = rng.uniform(-0.45, 0.45), rng.uniform(-0.10, 0.45)
            bx, by = sim.grid_to_base(x, y)
            if not (t.near_edge_x + r <= bx <= t.near_edge_x + t.depth - r
                    and abs(by - t.centre_y) <= t.width / 2 - r):
                continue
            if any(math.hypot(x - px, y - py) < r + pr + 0.01 for px, py, pr in placed):
                continue
            placed.append((x, y, r))
            distractors.append(dict(kind=kind, size=size, x=x, y=y,
                                    yaw=float(rng.uniform(-math.pi, math.pi)),
                                    rgba=_distractor_colour(rng)))
        if objects and not is_benchmark_like(objects, len(distractors)):
            break
    table = _hsv_rgba(rng.random(), rng.uniform(0.0, 0.6), rng.uniform(0.25, 0.95))
    if rng.random() < 0.3:
        table = (0.62, 0.45, 0.30, 1.0)                   # the simulator's own table colour
    floor_v = rng.uniform(0.3, 0.9)
    floor = _hsv_rgba(rng.random(), rng.uniform(0.0, 0.25), floor_v)
    arm = str(rng.choice(["resting", "ready", "ik", "ik"], p=[0.35, 0.15, 0.25, 0.25]))
    return Layout(objects, distractors, table, floor, arm)


def build_layout(sim, layout, rng, kinematics=None, poses=None):
    """Put a layout into the simulator (removing what was there); returns the layout."""
    from vs_grasping.robot.poses import load_named_poses
    poses = poses or load_named_poses()
    c = sim.client
    sim.reset(poses["resting"], remove_objects=True)
    layout.names = [sim.spawn_object(oid, x, y, yaw, name="obj%d" % i)
                    for i, (oid, x, y, yaw) in enumerate(layout.objects)]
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


def random_light(rng):
    """getCameraImage lighting arguments, or {} (the bridge's default lighting) 35% of the time."""
    if rng.random() < 0.35:
        return {}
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
    k = sim.config.camera
    kw = dict(light)
    kw.setdefault("shadow", 0)
    _, _, rgba, _, seg = sim.client.getCameraImage(
        k.width, k.height, opengl_view(sim.camera_pose()), opengl_projection(k),
        renderer=sim._renderer, **kw)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[:, :, :3]
    return np.ascontiguousarray(rgb), np.asarray(seg, dtype=np.int32).reshape(k.height, k.width)


def labels_from_seg(sim, layout, seg):
    """(labels [(class_index, x1, y1, x2, y2)], ignore boxes [(x1, y1, x2, y2)]) at render size."""
    labels, ignore = [], []
    for name in layout.names:
        box = visible_box(seg, sim.bodies[name])
        if box is None:
            continue
        n_px = box[4]
        full = silhouette_hull_px(sim, name)
        frac = n_px / full if full > 0 else 0.0
        if n_px >= MIN_VISIBLE_PX and frac >= MIN_VISIBLE_FRACTION:
            labels.append((CLASS_NAMES.index(OBJECT_CLASS[sim.object_id(name)]),) + box[:4])
        else:
            ignore.append(box[:4])
    return labels, ignore


def shrink(rgb, size=STORE_SIZE):
    """Resize as the detector's pre-processing does (INTER_AREA when shrinking)."""
    if (rgb.shape[1], rgb.shape[0]) == tuple(size):
        return rgb
    return cv2.resize(rgb, tuple(size), interpolation=cv2.INTER_AREA)


def generate(out_dir, n_images, seed, renderer="auto", views_per_layout=2, store_size=STORE_SIZE,
             prefix="img", log_every=100):
    """Render `n_images` labelled images into out_dir/<prefix>_NNNNNN.png (RGB, `store_size`;
    None = full 640x480) plus out_dir/<prefix>.json (list of {file, labels, ignore, renderer,
    scale}); boxes are scaled to the stored size. Deterministic for a given seed and renderer."""
    from vs_grasping.planning.kinematics import ArmKinematics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.robot.poses import load_named_poses
    from vs_grasping.sim.simulator import SimConfig, Simulator

    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(seed)
    poses = load_named_poses()
    kin = ArmKinematics(load_robot_urdf())
    records = []
    sim = None
    i = 0
    try:
        while i < n_images:
            if sim is None or i % 400 == 0:          # a fresh client now and then (GL memory)
                if sim is not None:
                    sim.close()
                sim = Simulator(SimConfig(renderer=renderer, seed=seed))
            layout = build_layout(sim, sample_layout(sim, rng), rng, kin, poses)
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
                rgb, seg = render_lit(sim, random_light(rng))
                labels, ignore = labels_from_seg(sim, layout, seg)
                scale = 1.0
                if store_size is not None:
                    scale = store_size[0] / rgb.shape[1]
                    rgb = shrink(rgb, store_size)
                fname = "%s_%06d.png" % (prefix, i)
                cv2.imwrite(os.path.join(out_dir, fname), rgb[:, :, ::-1])
                records.append(dict(
                    file=fname, renderer=sim.renderer_name, scale=scale,
                    labels=[[c] + [round(v * scale, 2) for v in b] for c, *b in labels],
                    ignore=[[round(v * scale, 2) for v in b] for b in ignore]))
                i += 1
                if log_every and i % log_every == 0:
                    _log.info("%s: %d / %d images", prefix, i, n_images)
            clear_distractors(sim, layout)
    finally:
        if sim is not None:
            sim.close()
    with open(os.path.join(out_dir, prefix + ".json"), "w") as f:
        json.dump(records, f)
    return records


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
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    generate(a.out, a.images, a.seed, a.renderer, store_size=None if a.full_size else STORE_SIZE,
             prefix=a.prefix)


if __name__ == "__main__":
    _main()
