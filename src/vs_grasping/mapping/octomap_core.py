"""ROS-free scene map: depth images from a head sweep integrated into an OctoMap OcTree.

Frames and units: the map frame is `base_link` (m). A depth image is metric depth along the
optical axis (m, float32, NaN = invalid, REP-118) of a pinhole camera with intrinsics K (px),
whose optical frame (z forward, x right, y down) has pose `base_T_camera` (4x4) in base_link;
a real camera's distortion coefficients D (camera_info's, OpenCV order) undistort the pixels
before they become rays.

Per frame (`integrate_depth`):
1. back-project the valid pixels (every `stride`-th row and column) to points in base_link;
2. drop points outside the map's bounding box (`bounds_min`, `bounds_max`) and beyond
   `max_range` (m from the camera);
3. reduce the points to one per voxel (the voxel centre, OctoMap's key grid);
4. drop voxels whose centre lies inside the robot's own body: every link collision primitive of
   the URDF, placed by the given link poses (tf in the node, ground truth or FK in tests),
   inflated by `body_margin` (3 cm, more than the voxel half diagonal of 1.3 cm);
5. drop voxels inside the exclusion regions (spheres or axis-aligned boxes around the target,
   `exclude_sphere` / `exclude_box`), so that the target does not block its own final approach;
6. insert the remaining voxel centres with
   `OcTree.insertPointCloud(points, origin = camera position)`: OctoMap casts a ray from the
   camera to each point, marks the end voxel occupied and the voxels on the way free, so space
   seen through clears.
Occupied voxel centres for collision checks and markers come from `occupied_centres()`, with the
exclusion regions applied again (voxels mapped before a region was added are hidden too).

The support surface (mapping.support_surface): after step 2 a random subsample of the frame's
points (raw, not voxel centres: the table height must not be quantised to the voxel grid),
less the robot's body (step 4's filter on that subsample), feeds `self.support`, a
SupportSurfaceEstimator reset with the map; `support_surface(below)` fits it. The exclusion
regions do not apply there: the table under the target lies inside the target's sphere.
"""
import logging
import time
from dataclasses import dataclass, field
from typing import Dict, Sequence

import numpy as np
import octomap

from vs_grasping.atomic_file import atomic_path
from vs_grasping.mapping.support_surface import (NO_POINTS, SupportSurfaceConfig,
                                                 SupportSurfaceEstimator, SurfaceFit)
from vs_grasping.robot.shapes import collision_shapes, shape_distance


@dataclass
class OctomapConfig:
    """resolution: voxel edge, m. max_range: longest ray inserted, m. stride: use every n-th
    pixel row/column. body_margin: inflation of the robot's link shapes for self filtering, m.
    bounds_min/bounds_max: map box in base_link, m. prob_hit/prob_miss: OctoMap sensor model.
    support_surface: the table-top estimator's settings (mapping.support_surface)."""
    resolution: float = 0.015
    max_range: float = 2.5
    stride: int = 1
    body_margin: float = 0.03
    bounds_min: Sequence[float] = (-0.5, -1.2, 0.0)
    bounds_max: Sequence[float] = (1.6, 1.0, 1.6)
    prob_hit: float = 0.7
    prob_miss: float = 0.4
    support_surface: SupportSurfaceConfig = field(default_factory=SupportSurfaceConfig)

    def validate(self):
        if not 0.005 <= self.resolution <= 0.1:
            raise ValueError("octomap resolution must be in [0.005, 0.1] m, got %r"
                             % self.resolution)
        if not 0.1 <= self.max_range <= 10.0:
            raise ValueError("max_range must be in [0.1, 10] m, got %r" % self.max_range)
        if not (isinstance(self.stride, int) and 1 <= self.stride <= 16):
            raise ValueError("stride must be an integer in [1, 16], got %r" % self.stride)
        if not 0.0 <= self.body_margin <= 0.2:
            raise ValueError("body_margin must be in [0, 0.2] m, got %r" % self.body_margin)
        lo, hi = np.asarray(self.bounds_min, float), np.asarray(self.bounds_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or np.any(lo >= hi):
            raise ValueError("bounds_min must be below bounds_max, 3 values each (m)")
        if not 0.5 < self.prob_hit < 1.0 or not 0.0 < self.prob_miss < 0.5:
            raise ValueError("prob_hit must be in (0.5, 1), prob_miss in (0, 0.5)")
        self.support_surface.validate()
        return self


@dataclass
class InsertStats:
    """What one integrate_depth call did: pixels_valid (finite depth), points_inserted (inside
    the map box and range), then per voxel: points_body / points_excluded (voxels dropped by the
    self filter / exclusions), voxels_inserted (rays cast), support_points (points the support
    surface estimator kept of this frame); seconds."""
    pixels_valid: int = 0
    points_body: int = 0
    points_excluded: int = 0
    points_inserted: int = 0
    voxels_inserted: int = 0
    support_points: int = 0
    seconds: float = 0.0


def depth_to_points(depth, k, base_t_camera, stride=1, dist=None):
    """Points (N,3, base_link, m) of the valid pixels of a depth image (m, NaN invalid); dist:
    distortion coefficients of the image (OpenCV order; None or zeros: rectified)."""
    d = np.asarray(depth, dtype=np.float32)[::stride, ::stride]
    v, u = np.nonzero(np.isfinite(d) & (d > 0))
    z = d[v, u].astype(float)
    if dist is not None and np.any(np.asarray(dist, float) != 0):
        xn, yn = _normalised_grid(k, dist, depth.shape, stride)
        x, y = xn[v, u] * z, yn[v, u] * z
    else:
        x = (u * stride - k[0, 2]) / k[0, 0] * z
        y = (v * stride - k[1, 2]) / k[1, 1] * z
    pts = np.stack([x, y, z], axis=1)
    return pts @ base_t_camera[:3, :3].T + base_t_camera[:3, 3]


_grid_cache = {}


def _normalised_grid(k, dist, shape, stride):
    """(x/z, y/z) of every stride-th pixel, undistorted; computed once per camera, since
    undistorting every pixel of every frame would cost more than the insertion."""
    k = np.asarray(k, float)
    dist = np.asarray(dist, float).ravel()
    key = (k.tobytes(), dist.tobytes(), tuple(shape), stride)
    if key not in _grid_cache:
        import cv2    # deferred: only distorted cameras need it
        vv, uu = np.mgrid[0:shape[0]:stride, 0:shape[1]:stride]
        pix = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)[:, None, :]
        # more iterations than undistortPoints' 5 (1e-3 px off in the corners): computed once
        n = cv2.undistortPointsIter(pix, k, dist, None, None, (
            cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9))[:, 0, :]
        _grid_cache.clear()          # one camera at a time
        _grid_cache[key] = (n[:, 0].reshape(uu.shape), n[:, 1].reshape(uu.shape))
    return _grid_cache[key]


_OFFSET = 1 << 20


def voxel_centres(pts, res):
    """Centres (M,3) of the distinct voxels (edge res, grid aligned with OctoMap's keys at the
    finest level) holding the points (N,3); one sort of packed 63-bit keys."""
    if not len(pts):
        return np.zeros((0, 3))
    return packed_to_centres(packed_voxel_keys(pts, res), res)


def packed_voxel_keys(pts, res, as_octomap=False):
    """Sorted distinct 63-bit keys of the voxels (edge res) holding the points (N,3).
    as_octomap: round as OctoMap's coordToKey does (float32 coordinates times 1/res), so that a
    point on a voxel boundary gets the tree's voxel."""
    pts = np.asarray(pts, float).reshape(-1, 3)
    if as_octomap:
        scaled = pts.astype(np.float32).astype(np.float64) * (1.0 / res)
    else:
        scaled = pts / res
    k = np.floor(scaled).astype(np.int64) + _OFFSET
    return np.unique(k[:, 0] | (k[:, 1] << 21) | (k[:, 2] << 42))


def packed_to_centres(packed, res):
    """Voxel centres (M,3) of packed keys (packed_voxel_keys)."""
    packed = np.asarray(packed, dtype=np.int64)
    keys = np.stack([packed & 0x1FFFFF, (packed >> 21) & 0x1FFFFF, packed >> 42], axis=1)
    return (keys - _OFFSET + 0.5) * res


class OctomapCore:
    """OcTree of the scene in base_link plus the robot self filter and target exclusions.

    urdf_xml: robot URDF (link collision primitives for the self filter; None = no filter).
    logger: logging.Logger-like.
    """

    def __init__(self, config=None, urdf_xml=None, logger=None):
        self.config = (config or OctomapConfig()).validate()
        self.log = logger or logging.getLogger(__name__)
        self.shapes = collision_shapes(urdf_xml) if urdf_xml is not None else {}
        self._exclusions = []     # ("sphere", centre, radius) | ("box", lo, hi)
        self.support = SupportSurfaceEstimator(self.config.support_surface, self.log)
        self.clear()

    # --- map management --------------------------------------------------------------------------
    def clear(self):
        """Empty the tree and the support surface's cloud (exclusion regions are kept; see
        clear_exclusions)."""
        cfg = self.config
        self.support.clear()
        self.tree = octomap.OcTree(cfg.resolution)
        self.tree.setProbHit(cfg.prob_hit)
        self.tree.setProbMiss(cfg.prob_miss)
        self.frames_inserted = 0
        self.points_inserted = 0
        # every voxel a ray ended in (packed keys): only these can be occupied, so the occupied
        # set is checked there instead of walking all leaves, free ones included (a sweep's
        # tree has ~20x more free leaves: extractPointCloud took seconds); None after load()
        self._endpoints = np.zeros(0, dtype=np.int64)

    def exclude_sphere(self, centre, radius):
        """Hide and ignore everything within `radius` m of `centre` (base_link, m)."""
        if not radius > 0:
            raise ValueError("exclusion radius must be > 0 m")
        self._exclusions.append(("sphere", np.asarray(centre, float).reshape(3), float(radius)))

    def exclude_box(self, lo, hi):
        """Hide and ignore the axis-aligned box lo..hi (base_link, m)."""
        lo, hi = np.asarray(lo, float).reshape(3), np.asarray(hi, float).reshape(3)
        if np.any(lo >= hi):
            raise ValueError("exclusion box needs lo < hi")
        self._exclusions.append(("box", lo, hi))

    def clear_exclusions(self):
        self._exclusions = []

    def _excluded(self, pts):
        mask = np.zeros(len(pts), dtype=bool)
        for kind, a, b in self._exclusions:
            if kind == "sphere":
                mask |= np.sum((pts - a) ** 2, axis=1) < b * b
            else:
                mask |= np.all((pts >= a) & (pts <= b), axis=1)
        return mask

    def body_mask(self, pts, link_poses: Dict[str, np.ndarray]):
        """True for points (N,3 base_link) inside a robot link's collision shape inflated by
        body_margin; link_poses: link name -> 4x4 pose in base_link (links not given are
        skipped)."""
        mask = np.zeros(len(pts), dtype=bool)
        m = self.config.body_margin
        for link, shapes in self.shapes.items():
            pose = link_poses.get(link)
            if pose is None:
                continue
            for shape in shapes:
                centre = (pose @ shape.origin)[:3, 3]
                reach = 0.5 * float(np.linalg.norm(shape.size)) + shape.size[0] + m
                near = np.nonzero(np.sum((pts - centre) ** 2, axis=1) < reach * reach)[0]
                if len(near):
                    mask[near[shape_distance(pts[near], shape, pose) < m]] = True
        return mask

    def integrate_depth(self, depth, k, base_t_camera, link_poses=None, dist=None):
        """Insert one registered depth image (see the module docstring); returns InsertStats.

        depth: HxW float32, m, NaN invalid. k: 3x3 camera matrix (px). base_t_camera: 4x4 pose
        of the optical frame in base_link (m). link_poses: link -> 4x4 pose in base_link for the
        self filter (None: no self filter). dist: the image's distortion coefficients (OpenCV
        order, camera_info's D; None: rectified)."""
        start = time.perf_counter()
        cfg = self.config
        base_t_camera = np.asarray(base_t_camera, float)
        origin = base_t_camera[:3, 3]
        pts = depth_to_points(depth, np.asarray(k, float), base_t_camera, cfg.stride, dist)
        stats = InsertStats(pixels_valid=len(pts))
        keep = (np.all(pts >= cfg.bounds_min, axis=1) & np.all(pts <= cfg.bounds_max, axis=1)
                & (np.sum((pts - origin) ** 2, axis=1) <= cfg.max_range ** 2))
        pts = pts[keep]
        if cfg.support_surface.enabled:
            reject = (lambda p: self.body_mask(p, link_poses)) if link_poses else None
            stats.support_points = self.support.add_points(pts, base_t_camera, reject)
        # One point per voxel (its centre) before the filters: the filters then cost per voxel.
        res = cfg.resolution
        centres = voxel_centres(pts, res)
        stats.points_inserted = len(pts)
        if link_poses and len(centres):
            body = self.body_mask(centres, link_poses)
            stats.points_body = int(body.sum())
            centres = centres[~body]
        if self._exclusions and len(centres):
            ex = self._excluded(centres)
            stats.points_excluded = int(ex.sum())
            centres = centres[~ex]
        stats.voxels_inserted = len(centres)
        if len(centres):
            self.insert_points(centres, origin)
        self.frames_inserted += 1
        self.points_inserted += stats.pixels_valid
        stats.seconds = time.perf_counter() - start
        return stats

    def insert_points(self, points, origin, max_range=None):
        """Cast a ray from `origin` (3,) to each point (N,3; base_link, m: free on the way,
        occupied at the end, within max_range m: default the config's), no filters."""
        points = np.ascontiguousarray(np.asarray(points, float).reshape(-1, 3))
        if self._endpoints is not None:
            self._endpoints = np.union1d(self._endpoints,
                                         packed_voxel_keys(points, self.config.resolution,
                                                           as_octomap=True))
        self.tree.insertPointCloud(points, np.asarray(origin, float).reshape(3),
                                   maxrange=float(max_range or self.config.max_range),
                                   lazy_eval=False,
                                   discretize=False)

    # --- queries ---------------------------------------------------------------------------------
    def support_surface(self, below=None):
        """support_surface.SurfaceFit of the depth points fed since the last clear (code, human
        message, the surface or None); below: optional query point (3,) in base_link, m."""
        if not self.config.support_surface.enabled:
            return SurfaceFit(NO_POINTS, "support surface estimation is off "
                              "(support_surface.enabled: false)")
        return self.support.fit(below)

    def occupied_centres(self, apply_exclusions=True):
        """Centres (N,3 base_link, m) of the occupied leaf voxels at the finest resolution."""
        if self._endpoints is None:          # a loaded map: any leaf may be occupied
            occupied, _ = self.tree.extractPointCloud()
            occupied = np.asarray(occupied, dtype=float).reshape(-1, 3)
        else:
            candidates = packed_to_centres(self._endpoints, self.config.resolution)
            occupied = candidates[[self.is_occupied(c) for c in candidates]] \
                if len(candidates) else candidates
        if apply_exclusions and self._exclusions and len(occupied):
            occupied = occupied[~self._excluded(occupied)]
        return occupied

    def is_occupied(self, point):
        """True if the voxel holding `point` (base_link, m) is known and occupied."""
        node = self.tree.search(np.asarray(point, float))
        try:
            return bool(self.tree.isNodeOccupied(node))
        except Exception:   # unknown voxel: octomap-python raises on a null node
            return False

    def is_free(self, point):
        """True if the voxel holding `point` is known and free (observed through)."""
        node = self.tree.search(np.asarray(point, float))
        try:
            return not bool(self.tree.isNodeOccupied(node))
        except Exception:
            return False

    def save(self, path):
        """Write the tree as an OctoMap binary file (.bt, viewable in octovis), whole or not at
        all (a temporary file renamed over `path`: vs_grasping.atomic_file); returns path."""
        with atomic_path(path) as tmp:
            if not self.tree.writeBinary(tmp.encode()):
                raise IOError("could not write %s" % path)
        return path

    def to_bytes(self):
        """The tree in OctoMap's binary format (bytes; what octomap_msgs/Octomap.data carries
        with binary=True)."""
        import os
        import tempfile
        with tempfile.NamedTemporaryFile(suffix=".bt", delete=False) as f:
            name = f.name
        try:
            self.save(name)
            with open(name, "rb") as f:
                return f.read()
        finally:
            os.unlink(name)

    def load(self, path):
        """Replace the tree with a .bt file's."""
        tree = octomap.OcTree(self.config.resolution)
        if not tree.readBinary(str(path).encode()):
            raise IOError("could not read %s" % path)
        self.tree = tree
        self._endpoints = None
