"""ROS-free measurement of a graspable object's shape from the mapped points around its object point.

Why: the grasp used per-class numbers (half_depth) and assumed the handle of a mug was nowhere in
particular; a mug turned so that its handle faces a closing finger is flung off the table. The
map (or a depth cloud) around the object point tells the body's radius and height and where a
handle sticks out, whatever the object's yaw.

Frames and units: base_link, m, rad. Inputs: `points` (N, 3) occupied voxel centres (or depth
points), the object point g (the visible surface point at centre height), a support plane (any
object with signed_distance(points) and height_at(xy), e.g. mapping.support_surface.
SupportSurface), the horizontal line of sight to g and the class's prior radius.

`measure_object_shape`:
1. the points between `min_height` (at least one voxel: the table's own layer stays out) and
   `max_height` above the plane, within `search_radius` (xy) of the prior centre
   (g + prior_radius * sight);
2. the cluster connected (within `link_factor` voxels) to the point nearest g: neighbouring
   objects stay out;
3. the body: a circle fitted (algebraic, then trimmed `fit_rounds` times to the points within
   `handle_margin` of it) to the cluster's xy; a fit whose radius leaves `radius_range`, or
   whose centre lies more than `max_centre_shift` from the prior centre, is replaced by the
   prior centre and the radius fitted around it (a narrow visible arc fits badly);
4. the handle: the cluster's points farther than radius + `handle_margin` from the body's axis,
   the angular window of `handle_window` rad holding most of them; a handle needs
   `min_handle_points` there and that window must hold `handle_share` of those far points
   (scattered voxel noise around the rim is no handle), and it must stick out of the body as
   a whole: its outermost cell's inner side `min_handle_extent` beyond the body's radius (the
   radius measured without the handle's cells; a cell outside only its own layer's circle, as
   on a sphere's pole layers, is no handle). Its region is the box over those points
   (grown by half a voxel: the voxel centres lie inside the surface's cells) from the body's
   radius outwards, in the frame (u = handle direction, v = u turned +90 deg about z, z).
The result carries a status code and a message; `measured` is False when only the prior holds.
"""
import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

SHAPE_OK = 0             # body (and handle, if any) measured
SHAPE_PRIOR = 1          # too few points: the prior centre and radius only
SHAPE_INVALID = -1       # the input is not usable (object point not finite)


@dataclass
class ObjectShapeConfig:
    """search_radius: m, xy around the prior centre. min_height / max_height: m above the plane
    of the points considered (min_height is raised to one voxel edge). link_factor: neighbours
    within this many voxel edges (at least min_link m) are connected. min_points: points the body needs.
    radius_range: m, plausible body radii. max_centre_shift: m, a fitted centre farther than this
    from the prior centre is not trusted. fit_rounds: trimming rounds of the circle fit, which
    keeps the points within fit_trim (m) of it (voxel centres scatter by up to res/sqrt(2)).
    handle_margin: m beyond the body's radius where handle points start. handle_window: rad,
    angular width of the handle's window. min_handle_points: points a handle needs.
    min_handle_extent: m, its outermost cell's inner side lies at least this far beyond the
    body's radius (a sphere's pole layers put 2-3 cells outside their own layer's circle, none
    outside the body; a mug's handle cells 4-16 mm; negative: no such test). handle_share: fraction of the far points
    the handle's window must hold.
    radius_percentile: the body's radius is this percentile of the layers' radii (75: the wide
    sections, not a handle's layer)."""
    search_radius: float = 0.10
    min_height: float = 0.008
    max_height: float = 0.40
    link_factor: float = 1.8
    min_link: float = 0.012
    min_points: int = 6
    radius_range: Sequence[float] = (0.015, 0.08)
    max_centre_shift: float = 0.02
    fit_rounds: int = 3
    fit_trim: float = 0.009
    handle_margin: float = 0.003
    handle_window: float = 1.0
    min_handle_points: int = 4
    min_handle_extent: float = 0.003
    handle_share: float = 0.6
    radius_percentile: float = 75.0

    def validate(self):
        if not 0.02 <= self.search_radius <= 0.3:
            raise ValueError("object_shape/search_radius must be in [0.02, 0.3] m")
        if not 0.0 <= self.min_height < self.max_height <= 1.0:
            raise ValueError("object_shape: 0 <= min_height < max_height <= 1 m must hold")
        lo, hi = self.radius_range
        if not 0.0 < lo < hi <= 0.2:
            raise ValueError("object_shape/radius_range must be 0 < lo < hi <= 0.2 m")
        if not 0.0 < self.handle_margin <= 0.05:
            raise ValueError("object_shape/handle_margin must be in (0, 0.05] m")
        if not 0.1 <= self.handle_window <= math.pi:
            raise ValueError("object_shape/handle_window must be in [0.1, pi] rad")
        if self.min_points < 3 or self.min_handle_points < 1:
            raise ValueError("object_shape: min_points >= 3 and min_handle_points >= 1")
        if not 0.0 <= self.radius_percentile <= 100.0:
            raise ValueError("object_shape/radius_percentile must be in [0, 100]")
        if not -0.05 <= self.min_handle_extent <= 0.05:
            raise ValueError("object_shape/min_handle_extent must be in [-0.05, 0.05] m")
        if not 0.0 < self.handle_share <= 1.0:
            raise ValueError("object_shape/handle_share must be in (0, 1]")
        return self


@dataclass
class Handle:
    """A handle's region: a box from the body's radius outwards. direction (3,): unit,
    horizontal, from the body's axis to the handle (base_link). centre (3,), half (3,): the box's
    centre and half edges (m) along (direction, direction turned +90 deg about z, z).
    points: how many mapped points it holds. extent: m, how far its outermost cell's inner
    side lies beyond the body's radius (the protrusion the map proves)."""
    direction: np.ndarray
    centre: np.ndarray
    half: np.ndarray
    points: int
    extent: float = 0.0

    @property
    def angle(self):
        """rad, the handle's direction's yaw in base_link."""
        return math.atan2(self.direction[1], self.direction[0])

    def axes(self):
        u = self.direction
        return np.array([u, [-u[1], u[0], 0.0], [0.0, 0.0, 1.0]])

    def distance(self, points):
        """m from each point (N, 3) to the box (0 inside)."""
        p = (np.asarray(points, float).reshape(-1, 3) - self.centre) @ self.axes().T
        out = np.maximum(np.abs(p) - self.half, 0.0)
        return np.linalg.norm(out, axis=1)


@dataclass
class ObjectShape:
    """code: SHAPE_OK / SHAPE_PRIOR / SHAPE_INVALID; message says why. centre (3,): the body's
    axis xy at its centre height (m, base_link); radius: m; bottom / top: m, z of the plane
    under the centre and of the highest point; handle: Handle or None; points: cluster size."""
    code: int
    message: str
    centre: np.ndarray
    radius: float
    bottom: float
    top: float
    handle: Optional[Handle] = None
    points: int = 0

    @property
    def measured(self):
        return self.code == SHAPE_OK

    @property
    def height(self):
        return self.top - self.bottom

    def contains(self, points, margin):
        """(N,) bool: the points (base_link, m) inside the measured body (a vertical cylinder
        from the plane to the top) or its handle's box, both grown by `margin` m."""
        p = np.asarray(points, float).reshape(-1, 3)
        inside = ((np.hypot(*(p[:, :2] - self.centre[:2]).T) <= self.radius + margin)
                  & (p[:, 2] >= self.bottom - margin) & (p[:, 2] <= self.top + margin))
        if self.handle is not None:
            inside |= self.handle.distance(p) <= margin
        return inside


def _circle_fit(xy):
    """(centre (2,), radius) of the algebraic least-squares circle through xy (N, 2)."""
    a = np.c_[2.0 * xy, np.ones(len(xy))]
    b = np.sum(xy ** 2, axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:2]
    return c, float(math.sqrt(max(sol[2] + c @ c, 0.0)))


def _cluster_from(points, seed_index, link):
    """Indices of the points connected to points[seed_index] by steps no longer than link."""
    from scipy.spatial import cKDTree
    tree = cKDTree(points)
    seen = np.zeros(len(points), bool)
    seen[seed_index] = True
    frontier = [seed_index]
    while frontier:
        nxt = []
        for nbrs in tree.query_ball_point(points[frontier], link):
            for j in nbrs:
                if not seen[j]:
                    seen[j] = True
                    nxt.append(j)
        frontier = nxt
    return np.flatnonzero(seen)


def _layer_radius(nearest, farthest, tolerance=0.0005):
    """(smallest, middle) m of the smallest run of radii crossing most of one layer's cells (a
    cell missed by more than `tolerance` m counts one). The smallest for the handle: a handle's
    cells lie only outside the body, so a larger circle that also crosses them is not the
    body's (least squares of the misses preferred a circle passing near every cell, handle
    included, over one crossing all the body's cells). The middle for the body's radius:
    every radius of the run crosses the same cells and the surface lies anywhere in them; the
    lower end is biased small (in the benchmark's maps the bottle's 32.5 mm came out 28-31 mm,
    and the grasp centre as much short)."""
    rs = np.arange(max(nearest.min(), 0.005), farthest.max() + 1e-4, 0.0005)
    miss = np.maximum(nearest[None, :] - rs[:, None], 0.0) \
        + np.maximum(rs[:, None] - farthest[None, :], 0.0)
    missed = np.sum(miss > tolerance, axis=1)
    best = np.flatnonzero(missed == missed.min())
    gaps = np.flatnonzero(np.diff(best) > 1)
    run = best[: gaps[0] + 1] if len(gaps) else best
    return float(rs[run[0]]), float(rs[run].mean())


def _body_radius(layer, nearest, farthest, body, cfg):
    """m, the body's radius from its cells (`body` (N,) bool), or None with no layer of 4: per
    layer the middle of the radii crossing most of its cells, then the `radius_percentile` over
    the layers, clipped to radius_range."""
    mids = [_layer_radius(nearest[sel], farthest[sel])[1] for sel in
            ((layer == k) & body for k in np.unique(layer)) if sel.sum() >= 4]
    if not mids:
        return None
    lo, hi = cfg.radius_range
    return float(np.clip(np.percentile(mids, cfg.radius_percentile), lo, hi))


def _handle_cells(far, members):
    """(N,) bool of the cluster's points: the handle's (members indexes the far points)."""
    out = np.zeros(len(far), bool)
    out[np.flatnonzero(far)[members]] = True
    return out


def _cell_fit(xy, layer, shell, c0, r0, half, cap, span=0.008, step=0.001):
    """The axis (2,) m near c0 whose per-layer circles cross the shell cells best (grid search
    within span m)."""
    offs = np.arange(-span, span + 1e-9, step)
    layers = [np.flatnonzero((layer == k) & shell) for k in np.unique(layer)]
    layers = [ix for ix in layers if len(ix) >= 4]
    if not layers:
        return c0
    rs = np.arange(0.6 * r0, 1.4 * r0 + 1e-9, 0.001)
    costs = []
    for dx in offs:
        for dy in offs:
            c = c0 + (dx, dy)
            rel = np.abs(xy - c)
            nearest = np.linalg.norm(np.maximum(rel - half, 0.0), axis=1)
            farthest = np.linalg.norm(rel + half, axis=1)
            cost = 0.0
            for ix in layers:
                miss = np.maximum(nearest[ix][None, :] - rs[:, None], 0.0) \
                    + np.maximum(rs[:, None] - farthest[ix][None, :], 0.0)
                cost += float(np.min(np.sum(np.minimum(miss, cap) ** 2, axis=1)))
            costs.append((cost, dx, dy))
    # the cells cross a band of circles: the middle of the best centres, not the first one
    costs = np.array(costs)
    good = costs[:, 0] <= costs[:, 0].min() + 1e-6 + 0.1 * costs[:, 0].min()
    return c0 + costs[good, 1:].mean(axis=0)


def measure_object_shape(points, object_point, surface, sight_xy, prior_radius, resolution,
                         config=None):
    """ObjectShape of the object at object_point (see the module docstring). points (N, 3) m;
    surface: plane with signed_distance / height_at; sight_xy (2,): horizontal line of sight
    to the object point; prior_radius, resolution: m (resolution: the map's voxel edge, 0 for
    raw depth points)."""
    cfg = (config or ObjectShapeConfig()).validate()
    g = np.asarray(object_point, float).reshape(3)
    sight = np.asarray(sight_xy, float)[:2]
    sight = sight / max(np.linalg.norm(sight), 1e-9)
    prior_c = g[:2] + prior_radius * sight
    bottom0 = float(surface.height_at(prior_c))

    def prior(code, message, n=0):
        top = 2.0 * g[2] - bottom0           # g is at the centre height
        return ObjectShape(code, message, np.r_[prior_c, 0.5 * (bottom0 + top)], prior_radius,
                           bottom0, top, None, n)

    if not np.all(np.isfinite(g)):
        return ObjectShape(SHAPE_INVALID, "object point is not finite", np.full(3, np.nan),
                           prior_radius, bottom0, bottom0)
    pts = np.asarray(points, float).reshape(-1, 3)
    if len(pts):
        h = surface.signed_distance(pts)
        keep = (h >= max(cfg.min_height, resolution)) & (h <= cfg.max_height)
        keep &= np.linalg.norm(pts[:, :2] - prior_c, axis=1) <= cfg.search_radius
        pts = pts[keep]
    if len(pts) < cfg.min_points:
        return prior(SHAPE_PRIOR, "%d points above the plane near the object: prior shape"
                     % len(pts), len(pts))
    seed = int(np.argmin(np.linalg.norm(pts - g, axis=1)))
    # (at least min_link: a handle's grip leaves a gap to the body that fine points show)
    pts = pts[_cluster_from(pts, seed, max(cfg.link_factor * resolution, cfg.min_link))]
    if len(pts) < cfg.min_points:
        return prior(SHAPE_PRIOR, "%d connected points at the object: prior shape" % len(pts),
                     len(pts))
    xy = pts[:, :2]
    # body: circle fit trimmed to the points near it (a handle's points leave the fit)
    inl = np.ones(len(xy), bool)
    c, r = prior_c, prior_radius
    for _ in range(cfg.fit_rounds + 1):
        if inl.sum() < cfg.min_points:
            break
        c, r = _circle_fit(xy[inl])
        d = np.linalg.norm(xy - c, axis=1) - r
        # the shell only: a top face's inner voxels pull the circle in
        inl = (d < cfg.fit_trim) & (d > -0.5 * r)
    lo, hi = cfg.radius_range
    note = "circle fit"
    if not (lo <= r <= hi) or np.linalg.norm(c - prior_c) > cfg.max_centre_shift:
        # a narrow visible arc fits badly: keep the prior centre, radius from the points
        c = prior_c
        d = np.linalg.norm(xy - c, axis=1)
        r = float(np.clip(np.median(d[d < prior_radius + cfg.handle_margin])
                          if np.any(d < prior_radius + cfg.handle_margin) else prior_radius,
                          lo, hi))
        note = "prior centre (fit rejected)"
    # refine: the voxels' cells, not their centres, hold the surface (a 1.5 cm grid moves the
    # centres' circle by millimetres); a shared axis and one radius per layer (a tapered cup,
    # a sphere) such that the circle crosses every shell cell, handle cells capped
    layer = np.floor((pts[:, 2] - pts[:, 2].min()) / max(resolution, 0.005)).astype(int)
    half = 0.5 * resolution
    shell = np.linalg.norm(xy - c, axis=1) > 0.5 * r
    c = _cell_fit(xy, layer, shell, c, r, half, cfg.handle_margin)
    rel = xy - c
    dist = np.linalg.norm(rel, axis=1)
    nearest = np.linalg.norm(np.maximum(np.abs(rel) - half, 0.0), axis=1)
    farthest = np.linalg.norm(np.abs(rel) + half, axis=1)
    # the handle: cells outside the smallest radius that crosses most of its layer's cells (a
    # handle's cells lie only outside the body: a larger circle may cross them too)
    body_r = np.full(len(pts), r)
    radii = []
    for k in np.unique(layer):
        sel = (layer == k) & shell
        if sel.sum() >= 4:
            body_r[layer == k] = _layer_radius(nearest[sel], farthest[sel])[0]
            radii.append(body_r[sel][0])
    if radii:
        r = float(np.clip(np.median(radii), lo, hi))
    # a voxel is handle when its whole cell lies outside its layer's circle grown by the margin
    far = nearest > body_r + cfg.handle_margin
    bottom = float(surface.height_at(c))
    top = float(np.max(pts[:, 2])) - 0.5 * resolution   # the top voxel's lower face: low side
    handle = None
    body_r_without_handle = None      # the body's radius with the handle's cells left out
    if np.sum(far) >= cfg.min_handle_points:
        ang = np.arctan2(rel[far, 1], rel[far, 0])
        # the window (centred on one of the far points) holding most far points
        diff = np.abs((ang[:, None] - ang[None, :] + math.pi) % (2 * math.pi) - math.pi)
        counts = np.sum(diff <= cfg.handle_window / 2, axis=1)
        best = int(np.argmax(counts))
        members = diff[best] <= cfg.handle_window / 2
        if counts[best] >= cfg.min_handle_points and counts[best] >= cfg.handle_share * far.sum():
            cells = _handle_cells(far, members)
            # a real handle sticks out of the body as a whole, not only out of its own layer's
            # circle: a sphere's pole layers (radius changing within the layer) put cells
            # outside their layer's circle but never outside the body's radius
            body_r_without_handle = _body_radius(layer, nearest, farthest, shell & ~cells, cfg)
            extent = float(np.max(nearest[cells])) - (
                r if body_r_without_handle is None else body_r_without_handle)
            if extent < cfg.min_handle_extent:
                members = None
        else:
            members = None
        if members is not None:
            hp = pts[far][members]
            u = np.sum(rel[far][members] / dist[far][members, None], axis=0)
            u = np.r_[u / np.linalg.norm(u), 0.0]
            axes = np.array([u, [-u[1], u[0], 0.0], [0.0, 0.0, 1.0]])
            local = (hp - np.r_[c, 0.0]) @ axes.T
            grow = 0.5 * resolution
            lo_b = np.array([r, local[:, 1].min() - grow, local[:, 2].min() - grow])
            hi_b = np.array([local[:, 0].max() + grow, local[:, 1].max() + grow,
                             local[:, 2].max() + grow])
            handle = Handle(u, np.r_[c, 0.0] + 0.5 * (lo_b + hi_b) @ axes, 0.5 * (hi_b - lo_b),
                            int(members.sum()), extent)
    # the body's radius: per layer the middle of the radii crossing most of its cells, the
    # handle's cells left out (the smallest such radius is the lower end: the bottle's 32.5 mm
    # came out 28-31 mm); the wide sections (a sphere's equator, a tapered cup's rim: the
    # near side that g measures, what the fingers open around), not the widest (noise)
    body_r_all = body_r_without_handle if handle is not None else \
        _body_radius(layer, nearest, farthest, shell, cfg)
    if body_r_all is not None:
        r = body_r_all
    msg = "%s: radius %.3f m, height %.3f m, %d points, %s" % (
        note, r, top - bottom, len(pts),
        "handle at %+.2f rad (%d points, %.0f mm out)" % (handle.angle, handle.points,
                                                           1000 * handle.extent) if handle
        else "no handle")
    return ObjectShape(SHAPE_OK, msg,
                       np.r_[c, 0.5 * (bottom + top)], r, bottom, top, handle, len(pts))
