"""Object localization: the target point g from detections and the registered depth image.

No rospy: numbers and arrays in, numbers and arrays out (perception.object_stream runs it per image
for the `object_localizer` node).

Measurement, as in the reference system:
  1. keep only boxes of the requested class; which of them is the object: see "Clutter" below
     (the reference took the best-scored box: with two cups that flips between them);
  2. sample the central region of the box (`central_fraction` of its width and height, centred)
     in the depth image registered to the RGB image; ignore zeros, NaN and depths outside
     [min_depth, max_depth] m; d = the `depth_percentile`-th percentile (25) of what is left;
     with `near_side` (default) and the camera's pose in base_link (base_from_camera), d is
     instead that of the box-centre ray's point at the object's near side, measured
     horizontally along the line of sight (`near_side_depth`: a z percentile put the bottle's g
     ~1 cm in front of it and the orange's ~1 cm behind its near side, and the grasp centre is
     g + radius along the line of sight);
  3. rectify the box centre and cast its ray with image_geometry's pinhole model
     (PinholeCameraModel.projectPixelTo3dRay, from the camera_info); g = d * r / r_z.
     projectPixelTo3dRay returns a unit vector while a depth image stores z (the distance along
     the optical axis, REP-118), so the ray is rescaled to z = 1 first; g = d * r with the unit
     ray would put g up to ~10 % short at the image border.
g is in the camera optical frame (x right, y down, z forward), metres.

Clutter (several boxes of the class; ObjectChoice): every box with valid depth is measured; the
object is the one nearest to the robot: the smallest horizontal distance of its point from
base_link's origin (the robot body's frame; fixed, unlike the arm's believed mount, which may be
miscalibrated; the planner checks the reach) when the image comes with base_from_camera, else the
smallest distance from the camera. That choice is kept while the head sweeps and the arm moves:
its base_link point is followed (a box within `association_distance` of it is the same object);
another box replaces it only when it is nearer by more than `switch_margin` in
`switch_frames` consecutive images (the near object coming into view during the sweep); a
farther box never does, so a far one that flickers, or the chosen one missing from an image
(NOT_DETECTED, "the chosen object not in view"), never flips the choice. Nor does a box whose
central region the hand covers by more than `self_filter_fraction` replace the choice: while the
arm moves to the object a detector may put a box of the class on the robot's own fingers, nearer
to the robot than the object (the first choice is made with the arm away, in the head sweep; the
chosen object is still followed when the hand covers it).
Class votes (ClassVotes): a detector may call an object of another class by the requested one from
one view (an unseen small bottle a "cup" from one head pan): every box of every class is measured
and counted, in base_link, for the object it stands on; a box of the requested class is a
candidate only while its object was called that class in more than `class_vote_fraction` of the
images that saw it, and a chosen object that loses the vote is dropped (the choice is made afresh
among the others). set_target() with
another class (or "") forgets the choice and the votes; with the same class (the grasp pipeline re-announces it
after turning the head) only the camera-frame points are forgotten, the base_link choice stays.

Approach handling (`target_tracking`):
  off (default, the reference system): g is re-measured in every image until the hand comes
      within `approach_distance` of g, then locked (LOCKED) until the next `set_target`/`reset`.
  on: g keeps being measured while the hand approaches, but an image in which the fingers may
      corrupt it does not move g: the hand region (spheres around hand points, from the hand's
      pose, projected into the image) is masked out of the depth sample; when it covers more
      than `occlusion_limit` of the box's central region, or the new point lies farther than
      `gate_distance` from the last good one, or the object is not seen while the hand is near,
      the last good estimate is held (HELD) and the result says why. `reacquire_frames`
      consecutive unoccluded measurements that agree with each other but not with the held
      point replace it (the object was moved).
Held and locked points assume the camera has not moved since they were measured (the head is
still during the approach).
"""
import logging
import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

# Status codes, the same values as vs_grasping/ObjectDetection.msg constants.
DETECTED = 0          # g measured in this image
HELD = 1              # tracking: this image's measurement rejected, the last good g repeated
LOCKED = 2            # tracking off: g locked when the hand approached, repeated unchanged
IDLE = 3              # no class requested
NOT_DETECTED = -1     # no box of the requested class above the score threshold
NO_VALID_DEPTH = -2   # a box, but too few valid depth pixels in its central region
UNKNOWN_CLASS = -3    # the requested class is not one of the model's classes
NO_CAMERA_INFO = -4   # (node) no camera_info received yet
BAD_INPUT = -5        # (node) image and depth sizes or encodings unusable

STATUS_NAMES = {DETECTED: "DETECTED", HELD: "HELD", LOCKED: "LOCKED", IDLE: "IDLE",
                NOT_DETECTED: "NOT_DETECTED", NO_VALID_DEPTH: "NO_VALID_DEPTH",
                UNKNOWN_CLASS: "UNKNOWN_CLASS", NO_CAMERA_INFO: "NO_CAMERA_INFO",
                BAD_INPUT: "BAD_INPUT"}


@dataclass
class LocalizerConfig:
    """Settings of the localizer (SI units); `validate()` raises ValueError naming a bad one."""
    central_fraction: float = 0.5     # sampled region's side / box side (0, 1]
    depth_percentile: float = 25.0    # percentile of the valid depths, [0, 100]
    near_side: bool = True            # with base_from_camera: g at the near side measured
                                      # horizontally along the line of sight (near_side_depth)
    near_side_percentile: float = 10.0  # percentile of the rows' median horizontal distances
    near_side_band: float = 0.25      # (0, 1], the band's width / the box's (its rows' medians)
    min_depth_pixels: int = 20        # fewer valid depth pixels: NO_VALID_DEPTH
    min_depth: float = 0.1            # m, depths outside [min_depth, max_depth] are invalid
    max_depth: float = 10.0           # m
    target_tracking: bool = False     # keep measuring during the approach (see module doc)
    approach_distance: float = 0.15   # m, tracking off: lock g when the hand is this close
    gate_distance: float = 0.04       # m, tracking on: farther from the last good g = outlier
    occlusion_limit: float = 0.25     # tracking on: hand covers more of the central region: hold
    reacquire_frames: int = 10        # tracking on: agreeing outliers that replace a held g
    hold_timeout: float = 2.0         # s, tracking on: unseen object with the hand away: give up
    association_distance: float = 0.06  # m (horizontal), a box's point this close to the chosen
                                        # object's is that object (objects stand farther apart)
    switch_margin: float = 0.03       # m, another box must be this much nearer the robot ...
    switch_frames: int = 3            # ... in this many consecutive images to replace the choice
    self_filter_fraction: float = 0.5  # a box whose central region the hand covers by more than
                                       # this never replaces the choice (the hand's own box)
    class_vote_fraction: float = 0.5  # a box of the class is a candidate only if its object was
                                      # called the class in more than this part of the images
                                      # that saw it (0 = every box is a candidate)

    def validate(self):
        if not 0.0 < self.central_fraction <= 1.0:
            raise ValueError("central_fraction must be in (0, 1], got %r" % self.central_fraction)
        if not 0.0 <= self.depth_percentile <= 100.0:
            raise ValueError("depth_percentile must be in [0, 100], got %r" % self.depth_percentile)
        if not 0.0 < self.near_side_band <= 1.0:
            raise ValueError("near_side_band must be in (0, 1], got %r" % self.near_side_band)
        if not 0.0 <= self.near_side_percentile <= 100.0:
            raise ValueError("near_side_percentile must be in [0, 100], got %r"
                             % self.near_side_percentile)
        if self.min_depth_pixels < 1:
            raise ValueError("min_depth_pixels must be >= 1")
        if not 0.0 <= self.min_depth < self.max_depth:
            raise ValueError("need 0 <= min_depth < max_depth (m)")
        for name in ("approach_distance", "gate_distance", "hold_timeout"):
            if not getattr(self, name) > 0.0:
                raise ValueError("%s must be > 0" % name)
        if not 0.0 <= self.occlusion_limit <= 1.0:
            raise ValueError("occlusion_limit must be in [0, 1]")
        if self.reacquire_frames < 1:
            raise ValueError("reacquire_frames must be >= 1")
        if not 0.0 < self.association_distance <= 0.5:
            raise ValueError("association_distance must be in (0, 0.5] m, got %r"
                             % self.association_distance)
        if not 0.0 <= self.switch_margin <= 1.0:
            raise ValueError("switch_margin must be in [0, 1] m, got %r" % self.switch_margin)
        if not 1 <= int(self.switch_frames) <= 100:
            raise ValueError("switch_frames must be in [1, 100], got %r" % self.switch_frames)
        if not 0.0 < self.self_filter_fraction <= 1.0:
            raise ValueError("self_filter_fraction must be in (0, 1], got %r"
                             % self.self_filter_fraction)
        if not 0.0 <= self.class_vote_fraction < 1.0:
            raise ValueError("class_vote_fraction must be in [0, 1), got %r"
                             % self.class_vote_fraction)
        return self


class CameraGeometry:
    """Pinhole camera of a camera_info, through image_geometry.PinholeCameraModel.

    from_camera_info(msg): a sensor_msgs/CameraInfo (or anything with its fields).
    from_intrinsics(K, width, height, D=None, R=None, P=None): plain arrays (P defaults to [K|0]).
    """

    def __init__(self, model):
        self.model = model
        self.width, self.height = int(model.width), int(model.height)
        d = model.D
        self._distorted = d is not None and np.any(np.abs(np.asarray(d)) > 0)

    @classmethod
    def from_camera_info(cls, msg):
        from image_geometry import PinholeCameraModel
        if len(msg.K) != 9 or len(msg.P) != 12 or msg.K[0] <= 0 or msg.K[4] <= 0:
            raise ValueError("camera_info has no valid K/P (uncalibrated camera?)")
        m = PinholeCameraModel()
        m.fromCameraInfo(msg)
        return cls(m)

    @classmethod
    def from_intrinsics(cls, K, width, height, D=None, R=None, P=None):
        from types import SimpleNamespace
        K = np.asarray(K, dtype=float).reshape(3, 3)
        P = np.c_[K, np.zeros(3)] if P is None else np.asarray(P, dtype=float).reshape(3, 4)
        roi = SimpleNamespace(x_offset=0, y_offset=0, width=0, height=0, do_rectify=False)
        info = SimpleNamespace(
            K=K.reshape(-1).tolist(), D=[] if D is None else list(np.ravel(D)),
            R=(np.eye(3) if R is None else np.asarray(R, float)).reshape(-1).tolist(),
            P=P.reshape(-1).tolist(), width=int(width), height=int(height), binning_x=0,
            binning_y=0, roi=roi, header=SimpleNamespace(frame_id="", stamp=0),
            distortion_model="plumb_bob")
        return cls.from_camera_info(info)

    def ray(self, u, v):
        """Ray through raw ROS pixel (u, v) (pixel centres at integers), rectified, scaled so its
        z is 1: a point at depth d on it is d * ray."""
        if self._distorted:
            u, v = self.model.rectifyPoint((u, v))
        r = np.array(self.model.projectPixelTo3dRay((float(u), float(v))), dtype=float)
        return r / r[2]

    def rays(self, u, v):
        """(N, 3) rays (z = 1) through raw pixels u, v (arrays; pixel centres at integers),
        rectified: `ray` for many pixels at once (the same pinhole model's numbers)."""
        uv = np.stack([np.asarray(u, float).ravel(), np.asarray(v, float).ravel()], axis=1)
        m = self.model
        if self._distorted:
            import cv2
            uv = cv2.undistortPoints(uv.reshape(-1, 1, 2), m.K, m.D, R=m.R,
                                     P=m.P).reshape(-1, 2)
        x = (uv[:, 0] - m.cx()) / m.fx()
        y = (uv[:, 1] - m.cy()) / m.fy()
        return np.stack([x, y, np.ones(len(x))], axis=1)

    def project(self, point):
        """Rectified pixel (u, v) of a point in the optical frame (m)."""
        return self.model.project3dToPixel(tuple(float(c) for c in point))

    def focal(self):
        return float(self.model.fx()), float(self.model.fy())


@dataclass
class HandSphere:
    centre: np.ndarray      # m, camera optical frame
    radius: float           # m


def hand_spheres(cam_T_hand, offsets_radii):
    """Spheres around the hand: offsets [x, y, z, r] in the hand frame (m) -> HandSphere list in
    the camera optical frame, for a hand pose cam_T_hand (4x4)."""
    t = np.asarray(cam_T_hand, dtype=float)
    out = []
    for x, y, z, r in offsets_radii:
        out.append(HandSphere(t[:3, :3] @ np.array([x, y, z]) + t[:3, 3], float(r)))
    return out


def hand_mask(geometry, spheres, shape):
    """Boolean image (H, W): pixels covered by the projection of any hand sphere (a disc of
    radius f * r / (z - r) about the projected centre, conservative). A sphere around the camera
    covers everything; one behind it nothing."""
    h, w = shape
    mask = np.zeros((h, w), bool)
    if not spheres:
        return mask
    fx, fy = geometry.focal()
    yy, xx = None, None
    for s in spheres:
        z = float(s.centre[2])
        if z + s.radius <= 0:
            continue
        if z - s.radius <= 0.02:
            mask[:] = True
            return mask
        u, v = geometry.project(s.centre)
        rad = max(fx, fy) * s.radius / (z - s.radius)
        x0, x1 = int(max(0, math.floor(u - rad))), int(min(w, math.ceil(u + rad) + 1))
        y0, y1 = int(max(0, math.floor(v - rad))), int(min(h, math.ceil(v + rad) + 1))
        if x0 >= x1 or y0 >= y1:
            continue
        if yy is None:
            yy, xx = np.mgrid[0:h, 0:w]
        sub = (xx[y0:y1, x0:x1] - u) ** 2 + (yy[y0:y1, x0:x1] - v) ** 2 <= rad * rad
        mask[y0:y1, x0:x1] |= sub
    return mask


def central_region(box, fraction, shape):
    """(row slice, column slice) of the central `fraction` of a box (continuous coordinates) in
    an image of `shape` (H, W): the pixels whose centres lie in it, at least one."""
    h, w = shape
    x1, y1, x2, y2 = (float(v) for v in box)
    cx, cy = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
    hw, hh = 0.5 * fraction * (x2 - x1), 0.5 * fraction * (y2 - y1)
    c0 = int(np.clip(math.ceil(cx - hw - 0.5), 0, w - 1))
    c1 = int(np.clip(math.floor(cx + hw - 0.5), c0, w - 1)) + 1
    r0 = int(np.clip(math.ceil(cy - hh - 0.5), 0, h - 1))
    r1 = int(np.clip(math.floor(cy + hh - 0.5), r0, h - 1)) + 1
    return slice(r0, r1), slice(c0, c1)


def sample_depth(depth, box, config, exclude=None):
    """(d m or None, valid pixel count, the region slices): the percentile of the valid depths
    in the box's central region, leaving out pixels where `exclude` (bool image) is set."""
    rows, cols = central_region(box, config.central_fraction, depth.shape)
    patch = np.asarray(depth[rows, cols], dtype=np.float32)
    valid = np.isfinite(patch) & (patch > config.min_depth) & (patch < config.max_depth)
    if exclude is not None:
        valid &= ~exclude[rows, cols]
    n = int(valid.sum())
    if n < config.min_depth_pixels:
        return None, n, (rows, cols)
    return float(np.percentile(patch[valid], config.depth_percentile)), n, (rows, cols)


MIN_SIGHT_HORIZONTAL = 0.2    # |horizontal part| of the unit box-centre ray below which (the
                              # camera looking nearly straight down) near_side falls back to z


def near_side_depth(depth, box, config, geometry, base_from_camera, exclude=None):
    """d (m, z of g on the box-centre ray) or None: the point of that ray at the object's near
    side. Distances are horizontal, from the camera along the ray's horizontal direction (the
    line of sight, base_link xy): each valid pixel of a band, the central `near_side_band` of
    the box's width over its whole height, back-projected on its own ray; per image row the
    median of its pixels' distances; the near side is the `near_side_percentile`-th percentile
    of those row medians.

    Why not the percentile of z: z is the distance along the optical axis, which the head's
    camera tilts down; on an upright side the upper pixels are nearer in z than the box
    centre's, so a z percentile put g ~1 cm in front of a bottle (the soak's bottle), and
    behind an orange's near side (the box-centre ray meets a sphere above its widest section).
    The horizontal distance is the same at every height of an upright side; per row, the
    median takes out the depth noise and the side's curvature across the band stays small; the
    low percentile over the rows is the widest section's near side (a sphere's equator, a
    tapered cup's rim), the one that the grasp centre (g + radius along the line of sight)
    needs, while a few rows nearer than the rest (a handle's end, a stray) are outvoted."""
    _, cols = central_region(box, config.near_side_band, depth.shape)
    rows, _ = central_region(box, 1.0, depth.shape)
    patch = np.asarray(depth[rows, cols], dtype=np.float32)
    valid = np.isfinite(patch) & (patch > config.min_depth) & (patch < config.max_depth)
    if exclude is not None:
        valid &= ~exclude[rows, cols]
    if int(valid.sum()) < config.min_depth_pixels:
        return None
    rot = np.asarray(base_from_camera, float)[:3, :3]
    cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    ray0 = geometry.ray(cx - 0.5, cy - 0.5)                # z = 1, camera frame
    horizontal = (rot @ ray0)[:2]
    h_len = float(np.linalg.norm(horizontal))
    if h_len < MIN_SIGHT_HORIZONTAL * float(np.linalg.norm(ray0)):
        return None
    sight = horizontal / h_len
    vv, uu = np.nonzero(valid)
    pts = geometry.rays(uu + cols.start, vv + rows.start) * patch[vv, uu][:, None]
    along = np.full(patch.shape, np.nan)
    along[vv, uu] = (pts @ rot.T)[:, :2] @ sight    # camera-relative: the translation cancels
    counts = valid.sum(axis=1)
    full = counts >= max(1, int(np.ceil(0.5 * patch.shape[1])))   # rows mostly valid
    if not np.any(full):
        return None
    row_medians = np.nanmedian(along[full], axis=1)
    return float(np.percentile(row_medians, config.near_side_percentile)) / h_len


@dataclass
class Localization:
    """One image's result. point: g in the camera optical frame (m) or None; box: (x1, y1, x2,
    y2) continuous px of the box used (None if none); depth: d (m, z along the optical axis);
    point_age: s since the point was measured (0 when measured in this image)."""
    status: int
    message: str
    class_name: str = ""
    score: float = 0.0
    box: Optional[np.ndarray] = None
    point: Optional[np.ndarray] = None
    depth: float = float("nan")
    depth_pixels: int = 0
    target_tracking: bool = False
    held: bool = False
    hand_occluding: bool = False
    occluded_fraction: float = 0.0
    point_age: float = 0.0

    @property
    def status_name(self):
        return STATUS_NAMES.get(self.status, str(self.status))

    @property
    def has_point(self):
        return self.point is not None


@dataclass
class _Estimate:
    point: np.ndarray
    stamp: float
    box: np.ndarray
    score: float
    depth: float
    depth_pixels: int


@dataclass
class Candidate:
    """One box of the class with valid depth: g (camera optical frame, m) and `position`, the
    point the choice works with (base_link m when the image came with base_from_camera, else
    g); `distance`: m to the robot (horizontal from base_link's origin, else from the camera)."""
    box: np.ndarray
    score: float
    point: np.ndarray
    depth: float
    depth_pixels: int
    position: np.ndarray
    distance: float
    hand_cover: float = 0.0     # [0, 1] of the central region covered by the hand mask


def box_cover(mask, box, fraction):
    """[0, 1]: the part of the box's central region (`fraction`) that the mask covers."""
    if mask is None or box is None:
        return 0.0
    rows, cols = central_region(box, fraction, mask.shape)
    region = mask[rows, cols]
    return float(region.mean()) if region.size else 0.0


def measure_candidates(detections, depth, geometry, class_name, config, exclude=None,
                       base_from_camera=None, hand=None):
    """Every box of the class measured: ([Candidate] with valid depth, [(score, box, valid
    pixels)] of those without). hand: the hand mask (HxW bool) or None, for hand_cover."""
    good, no_depth = [], []
    t = None if base_from_camera is None else np.asarray(base_from_camera, float)
    for det in detections:
        if det.class_name != class_name:
            continue
        box = np.asarray(det.box, dtype=float)
        d, n, _ = sample_depth(depth, box, config, exclude)
        if d is None:
            no_depth.append((float(det.score), box, n))
            continue
        # the near side needs the object's whole outline: with the hand anywhere in the box
        # (the arm beside the object) its rows mix finger and object, so the percentile stays
        if t is not None and config.near_side and not box_cover(hand, box, 1.0) > 0.0:
            d = near_side_depth(depth, box, config, geometry, t, exclude) or d
        cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
        g = d * geometry.ray(cx - 0.5, cy - 0.5)
        if t is not None:
            p = t[:3, :3] @ g + t[:3, 3]
            dist = float(np.hypot(p[0], p[1]))
        else:
            p, dist = g.copy(), float(np.linalg.norm(g))
        good.append(Candidate(box, float(det.score), g, d, n, p, dist,
                              box_cover(hand, box, config.central_fraction)))
    return good, no_depth


def nearest(cands):
    """The default choice of a stateless measure(): the candidate nearest to the robot."""
    return (min(cands, key=lambda c: c.distance), "") if cands else (None, "")


def measure(detections, depth, geometry, class_name, config, exclude=None,
            base_from_camera=None, choose=nearest, hand=None):
    """Steps 1-3 of the module doc: (Localization, estimate or None). choose([Candidate]) ->
    (the candidate that is the object or None, a note for the message); hand: the hand mask."""
    cands, no_depth = measure_candidates(detections, depth, geometry, class_name, config,
                                         exclude, base_from_camera, hand)
    if not cands and not no_depth:
        return Localization(NOT_DETECTED, "no '%s' box above the score threshold" % class_name,
                            class_name), None
    if not cands:
        score, box, n = max(no_depth, key=lambda b: b[0])
        return Localization(NO_VALID_DEPTH, "'%s' box (score %.2f) has %d valid depth pixels in "
                            "its central region (< %d)" % (class_name, score, n,
                                                          config.min_depth_pixels),
                            class_name, score, box, depth_pixels=n), None
    best, note = choose(cands)
    if best is None:
        return Localization(NOT_DETECTED, "the chosen '%s' not in view (%d other '%s' box(es) "
                            "ignored)%s" % (class_name, len(cands), class_name, note),
                            class_name), None
    others = len(cands) + len(no_depth) - 1
    est = _Estimate(best.point, 0.0, best.box, best.score, best.depth, best.depth_pixels)
    msg = "'%s' at %.3f m (score %.2f)" % (class_name, float(np.linalg.norm(best.point)),
                                           best.score)
    if others:
        msg += ", the nearest of %d '%s' boxes (%.2f m from the robot)%s" % (
            others + 1, class_name, best.distance, note)
    else:
        msg += note
    return Localization(DETECTED, msg, class_name, best.score, best.box, best.point, best.depth,
                        best.depth_pixels), est


class ObjectChoice:
    """Which box of the class is the object, kept across images (the module doc's Clutter)."""

    def __init__(self, config: LocalizerConfig):
        self.config = config
        self.reset()

    def reset(self):
        self.position = None          # the chosen object's point (base_link m, or camera)
        self.distance = math.inf      # m, its distance to the robot
        self.in_base = False          # position in base_link (else camera frame)
        self.switched = False         # the last choose() replaced an earlier choice
        self._challenger, self._streak = None, 0

    def _apart(self, a, b):
        """m between two positions: horizontal in base_link (the head's view changes height
        of the visible surface point little), 3-D in the camera frame."""
        return float(np.hypot(*(a - b)[:2])) if self.in_base else float(np.linalg.norm(a - b))

    def choose(self, cands, in_base):
        """(candidate or None, note); `in_base`: the candidates' positions are base_link."""
        cfg = self.config
        self.switched = False
        if self.position is not None and in_base != self.in_base:
            if self.in_base:          # a base_link choice cannot be checked in this image
                return None, " (no base_link transform for this image)"
            self.reset()              # camera-frame choice upgraded to base_link
        if self.position is None:
            best = min(cands, key=lambda c: c.distance)
            self._take(best, in_base)
            return best, ""
        same = [c for c in cands if self._apart(c.position, self.position)
                <= cfg.association_distance]
        own = min(same, key=lambda c: self._apart(c.position, self.position)) if same else None
        nearer = [c for c in cands if all(c is not o for o in same)
                  and c.distance < self.distance - cfg.switch_margin
                  and c.hand_cover <= cfg.self_filter_fraction]    # not the hand's own box
        if nearer:
            near = min(nearer, key=lambda c: c.distance)
            if self._challenger is not None and self._apart(near.position, self._challenger) \
                    <= cfg.association_distance:
                self._streak += 1
            else:
                self._streak = 1
            self._challenger = near.position
            if self._streak >= cfg.switch_frames:
                was = self.distance
                self._take(near, in_base)
                self.switched = True
                return near, " (switched from the one %.2f m away)" % was
        else:
            self._challenger, self._streak = None, 0
        if own is None:
            return None, ""
        # follow it (a nudged object stays chosen); a challenger's count goes on
        self.position, self.distance = own.position.copy(), own.distance
        return own, ""

    def _take(self, cand, in_base):
        self.position, self.distance, self.in_base = cand.position.copy(), cand.distance, in_base
        self._challenger, self._streak = None, 0


class ClassVotes:
    """Per object on the table (base_link, horizontal), how many images called it each class
    (the module doc's Class votes). An image's box joins the object nearest to its point within
    `radius`, else starts one; the object's position follows its latest box."""

    def __init__(self, radius):
        self.radius = radius
        self.objects = []             # [[xy (m), {class name: images}]]

    def reset(self):
        self.objects = []

    def _object(self, position):
        xy = np.asarray(position, float)[:2]
        near = [(float(np.hypot(*(o[0] - xy))), i) for i, o in enumerate(self.objects)]
        near = [n for n in near if n[0] <= self.radius]
        return self.objects[min(near)[1]] if near else None

    def add(self, labelled):
        """One image's boxes: [(class name, base_link point)]; one vote per box."""
        for class_name, position in labelled:
            obj = self._object(position)
            if obj is None:
                self.objects.append([np.asarray(position, float)[:2].copy(), {class_name: 1}])
            else:
                obj[0] = np.asarray(position, float)[:2].copy()
                obj[1][class_name] = obj[1].get(class_name, 0) + 1

    def share(self, position, class_name):
        """[0, 1]: the part of the images that saw the object at `position` which called it
        `class_name` (1 for a position no box has been counted at)."""
        obj = self._object(position)
        if obj is None:
            return 1.0
        return obj[1].get(class_name, 0) / float(sum(obj[1].values()))

    def names(self, position):
        """'bottle 5, cup 1': the object's votes, most first (for messages)."""
        obj = self._object(position)
        votes = sorted(obj[1].items(), key=lambda kv: -kv[1]) if obj else []
        return ", ".join("%s %d" % kv for kv in votes)


class ObjectLocalizer:
    """Stateful localizer of one requested class (see the module doc).

    class_names: the detector's classes. update() is called once per image with that image's
    detections, its registered depth (HxW float32 m, NaN/0 invalid), the CameraGeometry, the
    image stamp (s) and optionally the hand spheres (camera frame) from the hand's pose and
    base_from_camera (4x4: the camera optical frame in base_link at the image's stamp), which
    the choice among several boxes of the class needs to follow the object while the head turns.
    """

    def __init__(self, class_names: Sequence[str], config: Optional[LocalizerConfig] = None,
                 logger=None):
        self.class_names = list(class_names)
        self.config = (config or LocalizerConfig()).validate()
        self.log = logger or logging.getLogger(__name__)
        self.target = ""
        self.choice = ObjectChoice(self.config)
        self.votes = ClassVotes(self.config.association_distance)
        self._base = None              # base_from_camera of the image being processed
        self._mask = None              # its hand mask (HxW bool) or None
        self.reset()

    def reset(self, keep_choice=False):
        """Forget the estimates (camera frame); the chosen object too unless keep_choice and it
        is held in base_link (a camera-frame choice means nothing once the head turned)."""
        self._good: Optional[_Estimate] = None
        self._locked = False
        self._outliers: List[_Estimate] = []
        if not (keep_choice and self.choice.in_base):
            self.choice.reset()
            self.votes.reset()

    def set_target(self, class_name) -> Tuple[bool, str]:
        """Start localizing `class_name` ("" stops); forgets the previous estimate, and the
        chosen object unless the class is the one already localized (see the module doc)."""
        name = (class_name or "").strip()
        self.reset(keep_choice=bool(name) and name == self.target)
        self.target = name
        if not self.target:
            return True, "idle"
        if self.target not in self.class_names:
            return False, "unknown class '%s' (model classes: %s)" % (
                self.target, ", ".join(self.class_names))
        self.log.info("localizing class '%s' (target_tracking %s)", self.target,
                      self.config.target_tracking)
        return True, "localizing '%s'" % self.target

    @property
    def estimate(self):
        """Last good point (camera optical frame, m) or None."""
        return None if self._good is None else self._good.point.copy()

    def update(self, detections, depth, geometry, stamp, hand=None,
               base_from_camera=None) -> Localization:
        cfg = self.config
        if not self.target:
            return Localization(IDLE, "no class requested", target_tracking=cfg.target_tracking)
        if self.target not in self.class_names:
            return Localization(UNKNOWN_CLASS, "unknown class '%s' (model classes: %s)" % (
                self.target, ", ".join(self.class_names)), self.target,
                target_tracking=cfg.target_tracking)
        mask = hand_mask(geometry, hand, depth.shape) if hand else None
        self._base, self._mask = base_from_camera, mask
        if cfg.target_tracking:
            res = self._update_tracking(detections, depth, geometry, stamp, hand, mask)
        else:
            res = self._update_locking(detections, depth, geometry, stamp, hand, mask)
        res.target_tracking = cfg.target_tracking
        return res

    # ------------------------------------------------------------------ tracking off
    def _update_locking(self, detections, depth, geometry, stamp, hand, mask):
        cfg = self.config
        if self._locked:
            return self._repeat(LOCKED, "point locked when the hand approached (target_tracking "
                                "off)", stamp, mask)
        if self._good is not None and hand and self._hand_distance(hand, self._good.point) < \
                cfg.approach_distance:
            self._locked = True
            return self._repeat(LOCKED, "hand within %.2f m: point locked (target_tracking off)"
                                % cfg.approach_distance, stamp, mask)
        res, est = self._measure(detections, depth, geometry, None)
        self._flag_occlusion(res, mask)
        if est is not None:
            est.stamp = stamp
            self._good = est
        return res

    # ------------------------------------------------------------------ tracking on
    def _update_tracking(self, detections, depth, geometry, stamp, hand, mask):
        cfg = self.config
        res, est = self._measure(detections, depth, geometry, mask)
        self._flag_occlusion(res, mask)
        if self.choice.switched:       # a nearer object replaced the choice: not an outlier
            self._good, self._outliers = None, []
        good = self._good
        if est is not None:
            est.stamp = stamp
            occluded = res.occluded_fraction > cfg.occlusion_limit
            if good is None:                       # first estimate: take it (flags say occluded)
                self._accept(est)
                return res
            if occluded:
                self._outliers = []
                return self._repeat(HELD, "hand covers %.0f %% of the box centre (limit %.0f %%): "
                                    "holding" % (100 * res.occluded_fraction,
                                                 100 * cfg.occlusion_limit), stamp, mask, res)
            jump = float(np.linalg.norm(est.point - good.point))
            if jump <= cfg.gate_distance:
                self._accept(est)
                return res
            self._outliers.append(est)
            pts = np.array([o.point for o in self._outliers[-cfg.reacquire_frames:]])
            if (len(pts) >= cfg.reacquire_frames
                    and np.all(np.linalg.norm(pts - np.median(pts, 0), axis=1) <= cfg.gate_distance)):
                self._accept(est)
                res.message = "re-acquired '%s' %.3f m from the held point" % (self.target, jump)
                return res
            return self._repeat(HELD, "new point %.3f m from the last good one (gate %.3f m): "
                                "holding" % (jump, cfg.gate_distance), stamp, mask, res)
        # nothing measured in this image
        if good is not None:
            near = hand is not None and len(hand) > 0 and (
                self._hand_distance(hand, good.point) < cfg.approach_distance
                or self._box_fraction(mask, good.box) > 0.0)
            age = stamp - good.stamp
            if near or age <= cfg.hold_timeout:
                why = "hand near the object" if near else "unseen for %.1f s" % age
                return self._repeat(HELD, "%s (%s): holding" % (res.message, why), stamp, mask, res)
        return res

    # ------------------------------------------------------------------ helpers
    def _measure(self, detections, depth, geometry, exclude):
        in_base = self._base is not None
        voting = in_base and self.config.class_vote_fraction > 0.0
        if voting:     # every image's boxes count, also one without a box of the class
            self.votes.add(self._other_classes(detections, depth, geometry, exclude))

        def choose(cands):
            if not voting:
                return self.choice.choose(cands, in_base)
            return self._choose_by_vote(cands)
        return measure(detections, depth, geometry, self.target, self.config, exclude,
                       self._base, choose, self._mask)

    def _other_classes(self, detections, depth, geometry, exclude):
        """[(class, base_link point)] of this image's boxes of the other classes (those the hand
        covers left out: the fingers are no object on the table)."""
        labelled = []
        for name in sorted({d.class_name for d in detections} - {self.target}):
            cands, _ = measure_candidates(detections, depth, geometry, name, self.config,
                                          exclude, self._base, self._mask)
            labelled += [(name, c.position) for c in cands
                         if c.hand_cover <= self.config.self_filter_fraction]
        return labelled

    def _choose_by_vote(self, cands):
        cfg = self.config
        self.votes.add([(self.target, c.position) for c in cands
                        if c.hand_cover <= cfg.self_filter_fraction])
        note = ""
        chosen = self.choice.position
        if chosen is not None and self.choice.in_base and \
                self.votes.share(chosen, self.target) <= cfg.class_vote_fraction:
            note = " (dropped the object chosen before: seen as %s)" % self.votes.names(chosen)
            self.choice.reset()
        voted = [c for c in cands if self.votes.share(c.position, self.target)
                 > cfg.class_vote_fraction]
        if not voted:
            return None, "%s (%d '%s' box(es) on objects mostly seen as another class: %s)" % (
                note, len(cands), self.target,
                "; ".join(self.votes.names(c.position) for c in cands))
        best, more = self.choice.choose(voted, True)
        return best, note + more

    def _accept(self, est):
        self._good = est
        self._outliers = []

    def _repeat(self, status, message, stamp, mask, current=None):
        g = self._good
        res = Localization(status, message, self.target, g.score, g.box.copy(), g.point.copy(),
                           g.depth, g.depth_pixels, held=True, point_age=max(0.0, stamp - g.stamp))
        if current is not None:
            res.hand_occluding, res.occluded_fraction = current.hand_occluding, current.occluded_fraction
        else:
            self._flag_occlusion(res, mask)
        return res

    def _flag_occlusion(self, res, mask):
        if mask is not None and res.box is not None:
            res.occluded_fraction = self._box_fraction(mask, res.box)
            res.hand_occluding = res.occluded_fraction > 0.0

    def _box_fraction(self, mask, box):
        return box_cover(mask, box, self.config.central_fraction)

    @staticmethod
    def _hand_distance(hand, point):
        return min(float(np.linalg.norm(s.centre - point)) for s in hand)
