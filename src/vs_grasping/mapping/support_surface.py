"""ROS-free support surface (table top) estimate from the depth points the scene map integrates.

Why: the table height used to be a fixed number while the object point comes through a possibly
miscalibrated camera; a camera mount pitched 2-3 deg makes the two disagree by centimetres. This
plane is fitted to the same depth data through the same (believed) camera transform as the
object point, so a mount error tilts and shifts both together and their difference stays right.

Frames and units: points and planes in base_link (m), angles in rad unless a name says _deg. A
plane is n . p = d with n a unit normal pointing up (n_z > 0).

`SupportSurfaceEstimator` keeps a bounded cloud: each frame's points within the height range
(`min_height`..`max_height`, base_link z) are randomly subsampled to `points_per_frame`, then the
cloud holds the newest point of every `voxel_size` voxel (the raw point, not the voxel centre, so
the grid does not quantise heights), at most `max_points` of them (the oldest frames go first).

`fit_support_surface(points, config, below=None)`:
0. the points in the height range, one per `voxel_size` voxel (the estimator's cloud is so
   already), so that point counts measure area (400 points of 1 cm voxels: 0.04 m^2) and a
   horizontal slice through vertical faces (box sides) stays small;
1. RANSAC (Open3D's `PointCloud.segment_plane`, `distance_threshold`, `ransac_iterations`)
   finds the dominant plane; its inliers leave the cloud and the next round looks again, up to
   `max_planes` rounds, so walls and box sides that win a round do not hide the table;
2. planes tilted more than `max_tilt_deg` from base_link's z axis are dropped; the inliers of
   the others split into connected patches (a `patch_cell` grid in xy), so two surfaces at the
   same height (two tables, a shelf) stay apart; patches under `min_inliers` points are dropped
   (box tops of clutter standing on the table, the table seen through a gap);
3. each patch is refined by least squares (SVD) on its inliers, twice, dropping points farther
   than `distance_threshold` from the refined plane;
4. the choice: with `below` (a query point, e.g. the object point): the highest patch whose plane
   lies below the point (or within `distance_threshold` above it) and whose xy hull, grown by
   `query_margin`, holds the point's xy (the table under the object, not the floor under the
   table, not a neighbouring box top); without: the patch with the most inliers.
The result (`SurfaceFit`) carries a status code and a human message; `surface` is None unless
the code is SUCCESS.
"""
import logging
import math
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

# Status codes of a fit (the same values as vs_grasping/SupportSurface.msg's).
SUCCESS = 0
NO_POINTS = -1       # too few points in the height range (nothing seen since the last clear)
NO_PLANE = -2        # points, but no near-horizontal patch with min_inliers points
NONE_BELOW = -3      # patches, but none under the query point
INVALID_QUERY = -4   # the query point is not finite


@dataclass
class SupportSurfaceConfig:
    """enabled: feed and fit the estimator at all. points_per_frame: random subsample of each
    frame's points in the height range. voxel_size: m, the kept cloud holds the newest point per
    voxel of this edge. max_points: cap on the kept cloud (oldest frames dropped first).
    distance_threshold: m, RANSAC and refinement inlier band. ransac_iterations: per RANSAC round.
    max_planes: RANSAC rounds (planes taken out of the cloud in turn). max_tilt_deg: deg, largest
    angle between a support plane's normal and base_link's z axis. min_inliers: points a patch
    needs (at voxel_size 1 cm, 400 points are about 0.04 m^2). min_height / max_height: m,
    base_link z range of the points considered (the floor at 0 m is outside by default).
    patch_cell: m, xy grid cell splitting a plane's inliers into connected patches.
    query_margin: m, a query point's xy may lie this far outside a patch's hull (the object
    hides the table under it, at a table edge too). seed: RANSAC and subsampling RNG seed."""
    enabled: bool = True
    points_per_frame: int = 4000
    voxel_size: float = 0.01
    max_points: int = 30000
    distance_threshold: float = 0.008
    ransac_iterations: int = 500
    max_planes: int = 5
    max_tilt_deg: float = 10.0
    min_inliers: int = 400
    min_height: float = 0.3
    max_height: float = 1.2
    patch_cell: float = 0.03
    query_margin: float = 0.15
    seed: int = 0

    def validate(self):
        def need(ok, what):
            if not ok:
                raise ValueError("support_surface/" + what)
        need(isinstance(self.points_per_frame, int) and 100 <= self.points_per_frame <= 10 ** 6,
             "points_per_frame must be an integer in [100, 1e6], got %r" % self.points_per_frame)
        need(0.002 <= self.voxel_size <= 0.05,
             "voxel_size must be in [0.002, 0.05] m, got %r" % self.voxel_size)
        need(isinstance(self.max_points, int) and 1000 <= self.max_points <= 10 ** 6,
             "max_points must be an integer in [1000, 1e6], got %r" % self.max_points)
        need(0.001 <= self.distance_threshold <= 0.05,
             "distance_threshold must be in [0.001, 0.05] m, got %r" % self.distance_threshold)
        need(isinstance(self.ransac_iterations, int) and 10 <= self.ransac_iterations <= 100000,
             "ransac_iterations must be an integer in [10, 1e5], got %r" % self.ransac_iterations)
        need(isinstance(self.max_planes, int) and 1 <= self.max_planes <= 20,
             "max_planes must be an integer in [1, 20], got %r" % self.max_planes)
        need(0.0 < self.max_tilt_deg <= 45.0,
             "max_tilt_deg must be in (0, 45] deg, got %r" % self.max_tilt_deg)
        need(isinstance(self.min_inliers, int) and 10 <= self.min_inliers <= self.max_points,
             "min_inliers must be an integer in [10, max_points], got %r" % self.min_inliers)
        need(-1.0 <= self.min_height < self.max_height <= 3.0,
             "min_height < max_height must hold, both in [-1, 3] m, got %r, %r"
             % (self.min_height, self.max_height))
        need(self.voxel_size <= self.patch_cell <= 0.2,
             "patch_cell must be in [voxel_size, 0.2] m, got %r" % self.patch_cell)
        need(0.0 <= self.query_margin <= 1.0,
             "query_margin must be in [0, 1] m, got %r" % self.query_margin)
        return self


@dataclass
class SupportSurface:
    """A support plane n . p = offset in base_link (m); normal (3,) unit, n_z > 0.

    inliers: points of the patch. rms: m, residual of the least-squares fit. tilt: rad, between
    normal and base_link's z axis. centroid (3,): m, mean of the inliers, on the plane.
    hull (K,3): m, convex hull of the inliers' xy (counter-clockwise seen from above) lifted
    onto the plane; area: m^2 of that hull in xy. near_edge (2,3): m, the side of the inliers'
    minimum-area rectangle that faces the robot (its outward normal closest to the direction
    from the rectangle's centre to base_link's z axis): the table edge facing the robot when it
    was in view, else where the view ended; right end (lower y) first. near_edge_x: m,
    base_link x of that edge's line at y = 0 (where the robot looks straight ahead) when the
    edge runs within 45 deg of base_link y, else the x of its point nearest the z axis."""
    normal: np.ndarray
    offset: float
    inliers: int
    rms: float
    tilt: float
    centroid: np.ndarray
    hull: np.ndarray
    area: float
    near_edge: np.ndarray
    near_edge_x: float

    def height_at(self, xy):
        """z (m) of the plane under base_link xy: (2,) or (3,) -> float; (N,2|3) -> (N,)."""
        p = np.asarray(xy, float)
        z = (self.offset - p[..., 0] * self.normal[0] - p[..., 1] * self.normal[1]) / self.normal[2]
        return float(z) if np.ndim(z) == 0 else z

    def signed_distance(self, points):
        """m, along the normal, positive above: (3,) -> float, (N,3) -> (N,)."""
        d = np.asarray(points, float) @ self.normal - self.offset
        return float(d) if np.ndim(d) == 0 else d

    def in_frame(self, base_t_frame):
        """(normal (3,), offset) of the plane in a frame whose pose in base_link is the 4x4
        base_t_frame (e.g. the camera optical frame): n_f . p_f = d_f."""
        t = np.asarray(base_t_frame, float)
        return t[:3, :3].T @ self.normal, float(self.offset - self.normal @ t[:3, 3])

    def contains_xy(self, xy, margin=0.0):
        """True if base_link xy lies inside the hull grown by `margin` (m)."""
        return _polygon_depth(self.hull[:, :2], np.asarray(xy, float)[:2]) >= -margin


@dataclass
class SurfaceFit:
    """The answer of a fit: code (SUCCESS or a failure above), message (human), surface (None
    unless SUCCESS), candidates (every near-horizontal patch found, most inliers first),
    points (cloud size)."""
    code: int
    message: str
    surface: Optional[SupportSurface] = None
    candidates: List[SupportSurface] = field(default_factory=list)
    points: int = 0

    @property
    def ok(self):
        return self.code == SUCCESS


class SupportSurfaceEstimator:
    """The bounded cloud of recent depth points (base_link) and its fit; see the module text."""

    def __init__(self, config=None, logger=None):
        self.config = (config or SupportSurfaceConfig()).validate()
        self.log = logger or logging.getLogger(__name__)
        self._rng = np.random.default_rng(self.config.seed)
        self.clear()

    def clear(self):
        """Forget every point (with the map: octomap_builder/clear)."""
        self._points = np.zeros((0, 3))
        self._frame = np.zeros(0, dtype=np.int64)
        self.frames = 0
        self.base_t_camera = None     # 4x4 camera pose of the last frame fed (None: none yet)

    @property
    def points(self):
        """(N,3) the kept cloud, base_link, m, oldest first."""
        return self._points

    def add_points(self, points, base_t_camera=None, reject=None):
        """Feed one frame's points (N,3, base_link, m); returns how many entered the cloud.
        base_t_camera: that frame's camera pose (kept for `SupportSurface.in_frame`).
        reject: optional function (M,3) -> bool mask of points to leave out, applied after the
        subsampling (the octomap core's self filter: the arm is not a table)."""
        cfg = self.config
        pts = np.asarray(points, float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)
                  & (pts[:, 2] >= cfg.min_height) & (pts[:, 2] <= cfg.max_height)]
        if len(pts) > cfg.points_per_frame:
            pts = pts[self._rng.choice(len(pts), cfg.points_per_frame, replace=False)]
        if reject is not None and len(pts):
            pts = pts[~np.asarray(reject(pts), bool)]
        self.frames += 1
        if base_t_camera is not None:
            self.base_t_camera = np.array(base_t_camera, float)
        if not len(pts):
            return 0
        cloud = np.vstack([self._points, pts])
        frame = np.concatenate([self._frame, np.full(len(pts), self.frames, np.int64)])
        # Newest point per voxel: unique keys of the reversed cloud give each voxel's last point.
        keys = _voxel_keys(cloud, cfg.voxel_size)[::-1]
        _, first = np.unique(keys, return_index=True)
        keep = np.sort(len(cloud) - 1 - first)[-cfg.max_points:]   # insertion order: newest last
        self._points, self._frame = cloud[keep], frame[keep]
        return int(np.sum(self._frame == self.frames))

    def fit(self, below=None):
        """SurfaceFit of the kept cloud; below: optional query point (3,) in base_link."""
        return fit_support_surface(self._points, self.config, below, self.log)


def fit_support_surface(points, config=None, below=None, logger=None):
    """SurfaceFit of the cloud `points` (N,3, base_link, m), see the module text.
    below: optional (3,) query point in base_link: the surface just below it is chosen."""
    cfg = (config or SupportSurfaceConfig()).validate()
    log = logger or logging.getLogger(__name__)
    pts = np.asarray(points, float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)
              & (pts[:, 2] >= cfg.min_height) & (pts[:, 2] <= cfg.max_height)]
    _, first = np.unique(_voxel_keys(pts, cfg.voxel_size), return_index=True)
    pts = pts[np.sort(first)]
    if below is not None:
        below = np.asarray(below, float).reshape(-1)
        if below.shape != (3,) or not np.all(np.isfinite(below)):
            return SurfaceFit(INVALID_QUERY, "query point must be 3 finite numbers (m), got %r"
                              % (below.tolist(),), points=len(pts))
    if len(pts) < cfg.min_inliers:
        return SurfaceFit(NO_POINTS, "%d depth points between %.2f and %.2f m above base_link, "
                          "%d needed" % (len(pts), cfg.min_height, cfg.max_height,
                                         cfg.min_inliers), points=len(pts))
    candidates, rejected = _horizontal_patches(pts, cfg)
    candidates.sort(key=lambda s: -s.inliers)
    log.debug("support surface: %d points, %d patches (left out: %s)", len(pts),
              len(candidates), _first_few(rejected))
    if not candidates:
        return SurfaceFit(NO_PLANE, "no near-horizontal plane (tilt <= %.1f deg) with >= %d "
                          "points among %d points%s" % (
                              cfg.max_tilt_deg, cfg.min_inliers, len(pts),
                              (": " + _first_few(rejected)) if rejected else ""),
                          candidates=candidates, points=len(pts))
    return choose_patch(candidates, below, cfg, len(pts))


def choose_patch(candidates, below, config, points):
    """SurfaceFit of step 4: among the near-horizontal patches `candidates` (largest first, at
    least one) the largest (below None), or the highest under the query point `below` ((3,)
    base_link, m; NONE_BELOW when none is); points: how many cloud points were fitted."""
    cfg = config
    if below is None:
        best = candidates[0]
        how = "the largest of %d near-horizontal patches" % len(candidates)
    else:
        # Within the inlier band counts as below: the query may be the object's bottom point.
        under = [s for s in candidates if s.height_at(below) < below[2] + cfg.distance_threshold
                 and s.contains_xy(below, cfg.query_margin)]
        if not under:
            return SurfaceFit(NONE_BELOW, "none of the %d near-horizontal patches (heights %s m) "
                              "lies under (%.3f, %.3f, %.3f)" % (
                                  len(candidates),
                                  ", ".join("%.3f" % s.height_at(below) for s in candidates),
                                  *below), candidates=candidates, points=points)
        best = max(under, key=lambda s: s.height_at(below))
        how = "the highest of %d patches under the query point (%d found)" % (len(under),
                                                                             len(candidates))
    return SurfaceFit(SUCCESS, "plane at %.3f m (centroid), tilt %.2f deg, %d inliers, rms %.1f mm,"
                      " %.2f m^2: %s" % (best.centroid[2], math.degrees(best.tilt), best.inliers,
                                          best.rms * 1000, best.area, how),
                      surface=best, candidates=candidates, points=points)


# ----------------------------------------------------------------------------- internals
def _first_few(notes, n=4):
    more = len(notes) - n
    return "; ".join(notes[:n]) + ("; %d more" % more if more > 0 else "")


def _voxel_keys(pts, size):
    k = np.floor(pts / size).astype(np.int64) + (1 << 20)
    return k[:, 0] | (k[:, 1] << 21) | (k[:, 2] << 42)


def _horizontal_patches(pts, cfg):
    """Refined SupportSurfaces of the near-horizontal, large enough patches; and a note per
    plane or patch left out (for the human message)."""
    import open3d   # deferred: a multi-second import that only fitting needs (not every map user)
    open3d.utility.random.seed(cfg.seed)
    max_tilt = math.radians(cfg.max_tilt_deg)
    remaining = pts
    patches, rejected = [], []
    for _ in range(cfg.max_planes):
        if len(remaining) < cfg.min_inliers:
            break
        cloud = open3d.geometry.PointCloud(open3d.utility.Vector3dVector(remaining))
        model, idx = cloud.segment_plane(cfg.distance_threshold, 3, cfg.ransac_iterations)
        idx = np.asarray(idx, dtype=np.int64)
        if len(idx) < cfg.min_inliers:
            break
        normal = np.asarray(model[:3], float)
        tilt = math.acos(min(1.0, abs(normal[2]) / np.linalg.norm(normal)))
        inliers = remaining[idx]
        remaining = np.delete(remaining, idx, axis=0)
        if tilt > max_tilt:
            rejected.append("a %d-point plane tilted %.0f deg" % (len(idx), math.degrees(tilt)))
            continue
        for patch in _connected_patches(inliers, cfg.patch_cell):
            if len(patch) < cfg.min_inliers:
                rejected.append("a %d-point patch at %.3f m" % (len(patch), patch[:, 2].mean()))
                continue
            surface = _refine(patch, cfg)
            if surface is None or surface.tilt > max_tilt:
                rejected.append("a patch at %.3f m that did not refine" % patch[:, 2].mean())
                continue
            patches.append(surface)
    return patches, rejected


def _connected_patches(pts, cell):
    """The points (N,3) split into 8-connected patches of occupied xy cells (edge `cell`):
    surfaces more than a cell apart stay apart."""
    from scipy import ndimage
    ij = np.floor(pts[:, :2] / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    grid = np.zeros(tuple(ij.max(axis=0) + 1), dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    labels, count = ndimage.label(grid, np.ones((3, 3), int))
    of_point = labels[ij[:, 0], ij[:, 1]]
    return [pts[of_point == k] for k in range(1, count + 1)]


def _lsq_plane(pts):
    """(unit normal with n_z >= 0, offset, centroid) of the least-squares plane of (N,3)."""
    centroid = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centroid, full_matrices=False)
    n = vt[2] if vt[2][2] >= 0 else -vt[2]
    return n, float(n @ centroid), centroid


def _refine(patch, cfg):
    """SupportSurface of a patch: least squares twice, dropping points beyond the threshold."""
    pts = patch
    for _ in range(2):
        n, d, _ = _lsq_plane(pts)
        near = np.abs(pts @ n - d) <= cfg.distance_threshold
        if near.sum() < cfg.min_inliers:
            return None
        pts = pts[near]
    n, d, centroid = _lsq_plane(pts)
    if n[2] <= 0:
        return None
    residual = pts @ n - d
    xy = pts[:, :2]
    hull_xy = _convex_hull(xy)

    def lift(p2):
        return np.column_stack([p2, (d - p2 @ n[:2]) / n[2]])

    edge_xy, edge_x = _near_edge(hull_xy)
    return SupportSurface(normal=n, offset=d, inliers=len(pts),
                          rms=float(np.sqrt(np.mean(residual ** 2))),
                          tilt=float(math.acos(min(1.0, n[2]))), centroid=centroid,
                          hull=lift(hull_xy), area=_polygon_area(hull_xy),
                          near_edge=lift(edge_xy), near_edge_x=edge_x)


def _convex_hull(xy):
    """Counter-clockwise convex hull vertices (K,2) of (N,2) points."""
    from scipy.spatial import ConvexHull, QhullError
    try:
        return xy[ConvexHull(xy).vertices]    # 2-D hulls come counter-clockwise
    except QhullError:                        # degenerate (collinear) patch: its extreme points
        return xy[[np.argmin(xy[:, 0]), np.argmax(xy[:, 0])]]


def _polygon_area(poly):
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _polygon_depth(poly, p):
    """Smallest signed distance (m) of p inside the counter-clockwise convex polygon's edges:
    >= 0 inside, < 0 outside (by at most that much beyond the nearest violated edge)."""
    if len(poly) < 3:
        return -np.inf
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    length = np.linalg.norm(e, axis=1)
    ok = length > 1e-12
    inward = np.stack([-e[ok, 1], e[ok, 0]], axis=1) / length[ok, None]
    return float(np.min(np.sum((p - a[ok]) * inward, axis=1)))


def _near_edge(hull_xy):
    """((2,2) endpoints, near_edge_x) of the minimum-area rectangle's side facing the origin."""
    if len(hull_xy) < 3:
        seg = hull_xy[:2] if len(hull_xy) >= 2 else np.repeat(hull_xy[:1], 2, axis=0)
        return seg, float(seg[:, 0].min())
    best = None
    for i in range(len(hull_xy)):
        e = hull_xy[(i + 1) % len(hull_xy)] - hull_xy[i]
        if np.linalg.norm(e) < 1e-9:
            continue
        u = e / np.linalg.norm(e)
        v = np.array([-u[1], u[0]])
        a, b = hull_xy @ u, hull_xy @ v
        area = (a.max() - a.min()) * (b.max() - b.min())
        if best is None or area < best[0]:
            best = (area, u, v, a.min(), a.max(), b.min(), b.max())
    _, u, v, a0, a1, b0, b1 = best
    corners = [a0 * u + b0 * v, a1 * u + b0 * v, a1 * u + b1 * v, a0 * u + b1 * v]
    centre = 0.25 * sum(corners)
    to_robot = -centre / max(np.linalg.norm(centre), 1e-9)
    sides = [np.array([corners[i], corners[(i + 1) % 4]]) for i in range(4)]
    seg = max(sides, key=lambda sd: (0.5 * sd.sum(axis=0) - centre) @ to_robot
              / max(np.linalg.norm(0.5 * sd.sum(axis=0) - centre), 1e-9))
    direction = seg[1] - seg[0]
    if abs(direction[1]) >= abs(direction[0]):           # runs along y: cross it with y = 0
        x = seg[0, 0] - seg[0, 1] * direction[0] / direction[1]
    else:
        x = _closest_point_to_origin(seg)[0]
    seg = seg[np.argsort(seg[:, 1])]                     # right end (lower y) first
    return seg, float(x)


def _closest_point_to_origin(seg):
    d = seg[1] - seg[0]
    t = np.clip(-seg[0] @ d / max(d @ d, 1e-18), 0.0, 1.0)
    return seg[0] + t * d

