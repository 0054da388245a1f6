"""ROS-free collision checking of the Kinova arm against occupied voxels and the robot's body.

Frames and units: every pose and point is in `base_link` (m); joint values in rad, ordered
j2s6s300_joint_1..6 as in `ArmKinematics.joint_names`.

Model (built from the URDF's <collision> elements, so the checker and the simulator share one
source):
- Arm links j2s6s300_link_1..link_6, the three fingers (proximal + tip, open: finger joints at 0,
  placed from link_6 through the URDF) and the wrist tag plates are each covered by a chain of
  spheres. A cylinder (radius r, length l) becomes the capsule of radius r over its full length; a
  box becomes the capsule along its longest edge whose radius is the half-diagonal of its cross
  section. Spheres of radius sqrt(r^2 + (r/2)^2) sit on the axis, the outer ones r/2 inside the
  end faces, at most r apart, so together they contain the cylinder: the model is conservative
  (never smaller than the URDF shape; 0.12 r thicker at the sides, 0.62 r beyond the ends).
- The robot's body (base_link's box and cylinder collision elements) is tested analytically
  (sphere vs box / cylinder distance). The arm's root link (link_base) is bolted to the body and is
  not checked.
- Obstacles: occupied voxel centres (e.g. from `mapping.octomap_core.OctomapCore`) in a scipy
  cKDTree. A voxel is a cube of edge `resolution`; a sphere collides with it when the distance from
  the sphere centre to the voxel centre is below sphere radius + resolution*sqrt(3)/2 (the cube's
  half diagonal, conservative) + `margin`.
- Self collision: the URDF cylinders of link_2, link_3 and link_5 as capsules; link_2/link_5
  (capsule-capsule) and the hand's spheres (link_6, fingers, tags) against link_2 and link_3
  must stay `self_margin` apart. link_1 (a stub at the root) is left out: in the
  folded resting pose the hand rests beside it.

Edges: configurations on q0 -> q1 are checked so densely that no point of the arm moves more than
`edge_step` (2 cm) between neighbours (joint lever arms x joint steps); every configuration in
between is then within edge_step / 2 = 1 cm of a checked one, which the default `margin` (1 cm)
covers: with margin >= edge_step / 2 an accepted edge is collision-free for the (conservative)
model, not only at its samples.

Speed (the answers are those of checking every configuration, see `edges_valid`): forward
kinematics is a closed-form numpy version of the KDL chain (`BatchFk`), the spheres are placed and
tested as x, y, z arrays for many configurations in one call, voxels are first bounded with a
coarse distance field (exact tree queries only near them), and an edge is checked in two batches:
every 8th configuration with its clearance, then only the configurations that no clearance
certifies (a configuration closer to a checked one than the distance its spheres would have to
move to collide needs no check). `evaluate` gives the validity and that clearance.
"""
import math
from dataclasses import dataclass

import numpy as np
import PyKDL as kdl
from scipy.spatial import cKDTree

from vs_grasping.robot.chain import fixed_transform, frame_to_matrix, urdf_to_chain
from vs_grasping.robot.shapes import collision_shapes

ARM_LINKS = tuple("j2s6s300_link_%d" % i for i in range(1, 7))
HAND_LINKS = tuple(["j2s6s300_link_finger_%d" % i for i in range(1, 4)]
                   + ["j2s6s300_link_finger_tip_%d" % i for i in range(1, 4)]
                   + ["wrist_tag_%d" % i for i in range(3)])
WRIST_LINK = "j2s6s300_link_6"


def shape_spheres(shape, spacing_factor=1.0):
    """(centres Nx3 in the link frame, radii N) of spheres that contain the shape."""
    if shape.kind == "sphere":
        return shape.origin[:3, 3][None, :].copy(), np.array([shape.size[0]])
    if shape.kind == "cylinder":
        r, length = shape.size
        axis = 2
    else:
        dims = np.array(shape.size)
        axis = int(np.argmax(dims))
        other = [d for i, d in enumerate(dims) if i != axis]
        r, length = 0.5 * math.hypot(*other), dims[axis]
    # Sphere centres on the axis from -l/2 + e to l/2 - e (e = r/2), at most spacing_factor * r
    # apart; radius sqrt(r^2 + (r/2)^2) covers the slab of +-r/2 around each centre (so the end
    # faces too) and bulges 0.12 r beyond the side, 0.62 r beyond the ends.
    e = min(0.5 * r, 0.5 * length)
    span = length - 2 * e
    n = max(1, int(math.ceil(span / (spacing_factor * r))) + 1) if span > 1e-9 else 1
    s = np.linspace(-span / 2, span / 2, n) if n > 1 else np.zeros(1)
    half = max(e, span / (2 * (n - 1)) if n > 1 else 0.0)
    local = np.zeros((n, 4))
    local[:, axis] = s
    local[:, 3] = 1.0
    centres = (shape.origin @ local.T).T[:, :3]
    return centres, np.full(n, math.sqrt(r * r + half * half))


class BatchFk:
    """Vectorised forward kinematics of a serial URDF chain: poses of every chain link for many
    joint vectors at once (agrees with KDL to machine precision; see tests)."""

    def __init__(self, urdf_xml, root="base_link", tip=WRIST_LINK):
        model = urdf_to_chain(urdf_xml, root, tip)
        self.links = model.links
        self.n_joints = len(model.joints)
        self._segments = []   # (pose at 0 4x4, axis 3 or None, point on axis 3)
        for i in range(model.chain.getNrOfSegments()):
            seg = model.chain.getSegment(i)
            joint = seg.getJoint()
            f0 = frame_to_matrix(seg.pose(0.0))
            if joint.getType() == kdl.Joint.Fixed:
                self._segments.append((f0, None, None))
            else:
                if joint.getType() != kdl.Joint.RotAxis:
                    raise ValueError("BatchFk supports revolute joints only (%s)" % joint.getName())
                axis = np.array([joint.JointAxis()[k] for k in range(3)])
                origin = np.array([joint.JointOrigin()[k] for k in range(3)])
                self._segments.append((f0, axis / np.linalg.norm(axis), origin))

    def lever_arms(self, tip_reach):
        """Upper bound (m, per joint) on the distance from each joint axis of any point carried
        by the chain: the segment lengths beyond the joint plus `tip_reach` (the farthest point
        from its own link's origin)."""
        lengths = [float(np.linalg.norm(f0[:3, 3])) for f0, _, _ in self._segments]
        out = []
        for i, (f0, axis, origin) in enumerate(self._segments):
            if axis is None:
                continue
            out.append(float(np.linalg.norm(f0[:3, 3] - origin)) + sum(lengths[i + 1:])
                       + tip_reach)
        return np.array(out)

    def point_lever_arms(self, link, points):
        """Upper bound (m) on the distance of points fixed in `link` (P, 3, in that link's frame)
        from each joint axis: (n_joints, P), 0 for the joints after the link. So a straight
        joint-space move by dq moves point p by at most point_lever_arms[:, p] . |dq|."""
        last = self.links.index(link)
        points = np.asarray(points, float).reshape(-1, 3)
        reach = np.linalg.norm(points, axis=1)
        lengths = [float(np.linalg.norm(f0[:3, 3])) for f0, _, _ in self._segments]
        out = []
        for i, (f0, axis, origin) in enumerate(self._segments):
            if axis is None:
                continue
            if i > last:
                out.append(np.zeros(len(points)))
            else:
                out.append(float(np.linalg.norm(f0[:3, 3] - origin)) + sum(lengths[i + 1:last + 1])
                           + reach)
        return np.array(out)

    def _prepare(self):
        """Constants of the closed-form poses. A revolute segment's local pose at q is
        R(q) = R0 + sin q K R0 + (1 - cos q) K^2 R0, t(q) = o + u + sin q K u + (1 - cos q) K^2 u
        with u = t0 - o (Rodrigues about the unit axis k through o; K = [k]x). The fixed
        segments before the first joint are folded into it."""
        pre_r, pre_t = np.eye(3), np.zeros(3)
        self._prefix = []                    # poses of the leading fixed segments
        moving = []
        self._layout = []    # per segment: ("prefix", i) | ("joint", j) | ("fixed", (r0, t0))
        for f0, axis, origin in self._segments:
            r0, t0 = f0[:3, :3].copy(), f0[:3, 3].copy()
            if axis is None:
                if not moving:
                    pre_t, pre_r = pre_r @ t0 + pre_t, pre_r @ r0
                    self._layout.append(("prefix", len(self._prefix)))
                    self._prefix.append((pre_r.copy(), pre_t.copy()))
                else:
                    self._layout.append(("fixed", (r0, t0)))
                continue
            kx, ky, kz = axis
            k = np.array([[0, -kz, ky], [kz, 0, -kx], [-ky, kx, 0]])
            kk = k @ k
            u = t0 - origin
            m = (r0, k @ r0, kk @ r0, origin + u, k @ u, kk @ u)
            if not moving:                   # fold the prefix into the first joint
                m = (pre_r @ m[0], pre_r @ m[1], pre_r @ m[2], pre_r @ m[3] + pre_t,
                     pre_r @ m[4], pre_r @ m[5])
            self._layout.append(("joint", len(moving)))
            moving.append(m)
        self._jr = [np.array([m[i] for m in moving]) for i in range(3)]      # (J, 3, 3) each
        self._jt = [np.array([m[i] for m in moving]) for i in range(3, 6)]   # (J, 3) each

    def poses(self, q):
        """q: (N, n_joints) rad -> list over `links` of (R, t): each link's rotation (N, 3, 3)
        and origin (N, 3) in the root link (m); links before the first joint (fixed) get
        unbatched (3, 3) and (3,) arrays."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if not hasattr(self, "_layout"):
            self._prepare()
        s = np.sin(q)
        c1 = 1.0 - np.cos(q)
        r0, kr, kkr = self._jr
        ou, ku, kku = self._jt
        r_all = r0 + s[:, :, None, None] * kr + c1[:, :, None, None] * kkr     # (N, J, 3, 3)
        t_all = ou + s[:, :, None] * ku + c1[:, :, None] * kku                # (N, J, 3)
        out, cur_r, cur_t = [], None, None
        for kind, v in self._layout:
            if kind == "prefix":
                out.append(self._prefix[v])
                continue
            if kind == "joint":
                r_loc, t_loc = r_all[:, v], t_all[:, v]
            else:
                r_loc, t_loc = v
            if cur_r is None:
                cur_r, cur_t = r_loc, t_loc
            else:
                cur_t = (cur_r @ t_loc[..., None])[..., 0] + cur_t
                cur_r = cur_r @ r_loc
            out.append((cur_r, cur_t))
        return out

    def frames(self, q):
        """q: (N, n_joints) rad -> dict link -> (N, 4, 4) poses in the root link."""
        n = len(np.atleast_2d(q))
        out = {}
        for name, (r, t) in zip(self.links, self.poses(q)):
            r, t = np.broadcast_to(r, (n, 3, 3)), np.broadcast_to(t, (n, 3))
            m = np.zeros((n, 4, 4))
            m[:, :3, :3] = r
            m[:, :3, 3] = t
            m[:, 3, 3] = 1.0
            out[name] = m
        return out


@dataclass
class CollisionConfig:
    """margin: extra clearance to obstacle voxels and the body, m. self_margin: extra clearance
    between arm links, m. edge_step: max distance any point of the arm moves between checked
    configurations on an edge, m (bounded with the joints' lever arms; 0 = use edge_resolution).
    edge_resolution: max joint step between checked configurations when edge_step is 0, rad.
    spacing_factor: sphere spacing along a capsule / capsule radius (<= 1).
    check_self / check_body: test arm-arm and arm-body collisions."""
    margin: float = 0.01
    self_margin: float = 0.0
    edge_step: float = 0.02
    edge_resolution: float = 0.02
    spacing_factor: float = 1.0
    check_self: bool = True
    check_body: bool = True

    def validate(self):
        if not 0.0 <= self.margin <= 0.2:
            raise ValueError("collision margin must be in [0, 0.2] m, got %r" % self.margin)
        if not 0.0 <= self.self_margin <= 0.1:
            raise ValueError("self_margin must be in [0, 0.1] m, got %r" % self.self_margin)
        if not 0.001 <= self.edge_resolution <= 0.2:
            raise ValueError("edge_resolution must be in [0.001, 0.2] rad, got %r"
                             % self.edge_resolution)
        if not 0.0 <= self.edge_step <= 0.1:
            raise ValueError("edge_step must be in [0, 0.1] m, got %r" % self.edge_step)
        if not 0.2 <= self.spacing_factor <= 1.0:
            raise ValueError("spacing_factor must be in [0.2, 1]")
        return self


def _unit(x):
    """x clipped to [0, 1] (np.clip is slow on small arrays)."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def _dot(a, b):
    """Row-wise dot product of (..., 3) arrays (faster than np.sum(a * b, -1) on short rows)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def segment_distance(p1, q1, p2, q2):
    """Distance between segments p1-q1 and p2-q2 (arrays (N,3)), vectorised (Ericson 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    f = _dot(d2, r)
    c = _dot(d1, r)
    b = _dot(d1, d2)
    denom = a * e - b * b
    s = np.where(denom > 1e-12, _unit((b * f - c * e) / np.maximum(denom, 1e-12)), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-12)
    s = np.where(t < 0, _unit(-c / np.maximum(a, 1e-12)), s)
    s = np.where(t > 1, _unit((b - c) / np.maximum(a, 1e-12)), s)
    t = _unit(t)
    w = p1 + d1 * s[..., None] - p2 - d2 * t[..., None]
    return np.sqrt(_dot(w, w))


def point_segment_distance(x, p, q):
    """Distance from points x (..., 3) to segments p-q (broadcastable (..., 3))."""
    d = q - p
    t = _unit(_dot(x - p, d) / np.maximum(_dot(d, d), 1e-12))
    w = x - p - d * t[..., None]
    return np.sqrt(_dot(w, w))


def _point_segment_distance_soa(x, y, z, p, q):
    """Distance from points given as x, y, z arrays (..., K) to segments p-q ((..., 3) each,
    broadcast against the points' leading axes)."""
    d = q - p
    px, py, pz = p[..., 0:1], p[..., 1:2], p[..., 2:3]
    dx, dy, dz = d[..., 0:1], d[..., 1:2], d[..., 2:3]
    rx, ry, rz = x - px, y - py, z - pz
    t = _unit((rx * dx + ry * dy + rz * dz) / np.maximum(dx * dx + dy * dy + dz * dz, 1e-12))
    ex, ey, ez = rx - t * dx, ry - t * dy, rz - t * dz
    return np.sqrt(ex * ex + ey * ey + ez * ez)


class ArmCollisionChecker:
    """Validity of arm configurations against occupied voxels, the body and the arm itself.

    urdf_xml: the robot URDF (the model the stack believes). config: CollisionConfig.
    Use `set_obstacles(centres, resolution)` with occupied voxel centres (N,3 m, base_link).
    Counts every configuration checked in `n_checks`.
    """
    COARSE = 8    # edge checks: every COARSE-th configuration first (see edges_valid)
    HAND_BROAD = 0.12  # m (> the largest self_margin): closer hand-capsule bounds are refined
    DIRECT = 64    # edge checks: at most this many configurations are checked in one call

    def __init__(self, urdf_xml, config=None, body_link="base_link"):
        self.config = (config or CollisionConfig()).validate()
        self.fk = BatchFk(urdf_xml, "base_link", WRIST_LINK)
        shapes = collision_shapes(urdf_xml)
        self.body_shapes = shapes.get(body_link, []) if self.config.check_body else []
        centres, radii, owner = [], [], []
        group_of = {name: i for i, name in enumerate(ARM_LINKS)}
        self._link_slices = []
        for link in ARM_LINKS + HAND_LINKS:
            if link in ARM_LINKS:
                frame_link, offset = link, np.eye(4)
            else:
                frame_link, offset = WRIST_LINK, fixed_transform(urdf_xml, WRIST_LINK, link)
            for shape in shapes.get(link, []):
                c, r = shape_spheres(shape, self.config.spacing_factor)
                c = (offset @ np.c_[c, np.ones(len(c))].T).T[:, :3]
                centres.append((frame_link, c))
                radii.append(r)
                owner.append(np.full(len(r), group_of.get(link, 5)))
        # Every sphere rides on one chain link: one gather + einsum places them all.
        self._frame_links = sorted({fl for fl, _ in centres}, key=ARM_LINKS.index)
        self._sphere_link = np.concatenate([np.full(len(c), self._frame_links.index(fl))
                                            for fl, c in centres])
        self._local = np.concatenate([np.c_[c, np.ones(len(c))] for _, c in centres])
        order = np.argsort(self._sphere_link, kind="stable")
        radii = [np.concatenate(radii)[order]]
        owner = [np.concatenate(owner)[order]]
        self._local_by_link = [(name, self._local[self._sphere_link == i].T)
                               for i, name in enumerate(self._frame_links)]
        self.radii = np.concatenate(radii)
        self.group = np.concatenate(owner)
        self.n_spheres = len(self.radii)
        # Self collision on one capsule per link (segment ends in the carrying link, radius).
        self._self_capsules = {}
        for link in ("j2s6s300_link_2", "j2s6s300_link_3", "j2s6s300_link_5"):
            shape = shapes[link][0]
            a = shape.origin @ np.array([0, 0, -shape.size[1] / 2, 1.0])
            b = shape.origin @ np.array([0, 0, shape.size[1] / 2, 1.0])
            self._self_capsules[link] = (link, a, b, shape.size[0])
        self._hand_spheres = self._sphere_link == self._frame_links.index(WRIST_LINK)
        hand_local = self._local[self._hand_spheres][:, :3]
        self._hand_centre = np.r_[hand_local.mean(axis=0), 1.0]
        self._hand_radius = float(np.max(np.linalg.norm(hand_local - hand_local.mean(axis=0),
                                                        axis=1) + self.radii[self._hand_spheres]))
        # Body shapes (fixed in base_link): (kind, rotation or None if axis-aligned, origin,
        # size: half edges for a box, (radius, length) for a cylinder, (radius,) for a sphere).
        self._body = []
        for sh in self.body_shapes:
            rot = sh.origin[:3, :3]
            self._body.append((sh.kind, None if np.allclose(rot, np.eye(3), atol=1e-12)
                               else rot.copy(), sh.origin[:3, 3].copy(),
                               0.5 * np.array(sh.size) if sh.kind == "box" else tuple(sh.size)))
        # Structure-of-arrays layout for the queries: per frame link its index in the FK's link
        # list and the local sphere centres (3, k); the hand's spheres are the last ones.
        link_pos = {name: i for i, name in enumerate(self.fk.links)}
        self._soa_links = [(link_pos[name], np.ascontiguousarray(local[:3]))
                           for name, local in self._local_by_link]
        hand = np.flatnonzero(self._hand_spheres)
        if not np.array_equal(hand, np.arange(hand[0], self.n_spheres)):
            raise ValueError("hand spheres must come last")
        self._hand_slice = slice(int(hand[0]), self.n_spheres)
        self._hand_radii = self.radii[self._hand_slice]
        self._capsule_soa = {key: (link_pos[link], np.array([a[:3], b[:3]]).T, r)
                             for key, (link, a, b, r) in self._self_capsules.items()}
        self._hand_link = link_pos[WRIST_LINK]
        self._self_pairs = (("j2s6s300_link_2", "j2s6s300_link_5"),)
        self._hand_vs = ("j2s6s300_link_2", "j2s6s300_link_3")
        self._hand_vs_radii = np.array([[self._self_capsules[k][3]] for k in self._hand_vs])
        self._tree = None
        self._field = None
        self._obstacle_pad = 0.0
        self.obstacle_count = 0
        self.n_checks = 0
        self.lever_arms = self.fk.lever_arms(float(np.max(np.linalg.norm(
            self._local[:, :3], axis=1) + self.radii)))
        # Per sphere centre (joints x S) and for the self check (the capsule ends and the hand
        # spheres, joints,) the lever arms of the edge certification (see edges_valid).
        self.sphere_lever_arms = np.concatenate(
            [self.fk.point_lever_arms(name, local[:3].T) for name, local in self._local_by_link],
            axis=1)
        self_points = [self.sphere_lever_arms[:, self._hand_slice]]
        for link, a, b, _ in self._self_capsules.values():
            self_points.append(self.fk.point_lever_arms(link, np.array([a[:3], b[:3]])))
        self._self_lever = np.concatenate(self_points, axis=1)    # (J, P)
    # --- obstacles ------------------------------------------------------------------------------
    def set_obstacles(self, centres, resolution):
        """Occupied voxel centres (N,3 m, base_link) and the voxel edge (m); N may be 0.

        Besides the exact cKDTree, builds a coarse distance field (cells of `coarse` m, scipy
        EDT over the cells holding a voxel centre) used only to skip exact queries for spheres
        that are certainly clear: for a point p in coarse cell c,
        dist(p, voxels) >= EDT(c) - |p - c| - offset, offset = the largest distance of a voxel
        centre from its cell's centre (<= coarse*sqrt(3)/2)."""
        from scipy.ndimage import distance_transform_edt
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        self._tree = cKDTree(centres) if len(centres) else None
        self.obstacle_count = len(centres)
        self._obstacle_pad = resolution * math.sqrt(3) / 2 + self.config.margin
        self._query_bound = float(self.radii.max() + self._obstacle_pad)
        self._rad_pad = self.radii + self._obstacle_pad
        self._field = None
        if len(centres):
            cell = self._coarse = max(2 * resolution, 0.03)
            reach = float(self.radii.max() + self._obstacle_pad)
            lo = np.floor((centres.min(axis=0) - 2 * reach) / cell) * cell
            keys = np.floor((centres - lo) / cell).astype(int)
            shape = keys.max(axis=0) + int(math.ceil(2 * reach / cell)) + 2
            grid = np.ones(shape, dtype=bool)
            grid[tuple(keys.T)] = False
            edt = distance_transform_edt(grid, sampling=cell)
            # A voxel centre lies within `offset` of its cell's centre (cell*sqrt(3)/2 at most;
            # res*sqrt(3)/2 for maps on OctoMap's grid, whose voxels split each cell 2x2x2).
            offset = float(np.max(np.linalg.norm(centres - (lo + (keys + 0.5) * cell), axis=1)))
            self._field = (lo, (edt - offset).ravel(), shape)
            extra = (1,) * 2
            self._field_lo = lo.reshape((3,) + extra)
            self._field_hi = (np.asarray(shape) - 1).reshape((3,) + extra)
            # outside the grid every point is >= 2 * reach - cell from all voxels
            self._outside = 2 * reach - cell * math.sqrt(3)

    # --- queries ----------------------------------------------------------------------------------
    def voxels_away_from(self, q, occupied, resolution, slack=0.02):
        """Mask (n,) of the occupied voxel centres (n x 3, m) farther than any arm sphere's
        reach (its radius + resolution + margin + slack, m) from the arm at q (rad): the ones
        that can still block it. Voxels where the arm already is are stale or a surface it
        touches after a grasp attempt; leaving them out lets a plan start from there."""
        from scipy.spatial import cKDTree
        occupied = np.asarray(occupied, float).reshape(-1, 3)
        if not len(occupied):
            return np.zeros(0, dtype=bool)
        centres = self.sphere_centres(np.asarray(q, float)[None])[0]
        reach = float(np.max(self.radii)) + resolution + self.config.margin + slack
        dist, _ = cKDTree(centres).query(occupied, k=1)
        return dist > reach

    def sphere_centres(self, q):
        """(N, S, 3) sphere centres in base_link for joint vectors q (N, 6)."""
        return self._soa_centres(self.fk.poses(q)).transpose(1, 2, 0)

    def _soa_centres(self, poses):
        """(3, N, S) sphere centres (x, y, z rows) from `BatchFk.poses`."""
        parts = []
        for i, local in self._soa_links:
            r, t = poses[i]
            parts.append(r @ local + t[:, :, None])        # (N, 3, k)
        return np.ascontiguousarray(np.concatenate(parts, axis=2).transpose(1, 0, 2))

    def _field_bound(self, c):
        """Lower bound (m) on the distance from each point (c: (3, ...) x, y, z rows, base_link)
        to the nearest voxel centre: EDT(cell) - offset - |p - cell centre| inside the coarse
        grid (see set_obstacles), the grid's outside bound beyond it."""
        lo, field, shape = self._field
        cell = self._coarse
        idx = np.floor((c - self._field_lo) * (1.0 / cell)).astype(np.intp)
        cl = np.minimum(np.maximum(idx, 0), self._field_hi)
        inside = (cl == idx).all(axis=0)
        off = c - (self._field_lo + 0.5 * cell) - cl * cell
        sy, sz = int(shape[1]), int(shape[2])
        bound = (field.take((cl[0] * sy + cl[1]) * sz + cl[2])
                 - np.sqrt((off * off).sum(axis=0)))
        return np.where(inside, bound, self._outside)

    def _body_distance(self, kind, rot, t, size, c):
        """Distance (m, negative inside) of points c ((3, ...) x, y, z rows, base_link) to one
        body shape (kind, rotation or None, origin, size as in self._body)."""
        d = c - t.reshape((3,) + (1,) * (c.ndim - 1))
        if rot is not None:
            d = np.tensordot(rot.T, d, axes=1)
        if kind == "box":
            a = np.abs(d) - size.reshape((3,) + (1,) * (c.ndim - 1))
            p = np.maximum(a, 0.0)
            return np.sqrt((p * p).sum(axis=0)) + np.minimum(a.max(axis=0), 0.0)
        if kind == "cylinder":
            dr = np.sqrt(d[0] * d[0] + d[1] * d[1]) - size[0]
            dh = np.abs(d[2]) - 0.5 * size[1]
            pr, ph = np.maximum(dr, 0.0), np.maximum(dh, 0.0)
            return np.sqrt(pr * pr + ph * ph) + np.minimum(np.maximum(dr, dh), 0.0)
        return np.sqrt((d * d).sum(axis=0)) - size[0]

    def evaluate(self, q, slack=False, motion=None):
        """Check joint vectors q (N, 6). Returns (valid (N,) bool, clearance (N,) or None).

        valid: collision-free against the obstacles (sphere-voxel distance >= sphere radius +
        voxel half diagonal + margin), the body (>= radius + margin) and itself (> self_margin).
        clearance (slack=True): a lower bound on how far the arm may move from this
        configuration before it could become invalid; negative when invalid.
          motion None: in m, for every arm point (the smallest sphere slack to the obstacles
            and the body, and half the self slack, since two links move at once);
          motion (N, 6) joint steps (rad, >= 0): in steps of that size along a straight
            joint-space line, each sphere's slack over its own motion bound per step
            (`sphere_lever_arms` . motion), the self slack over twice the largest motion of
            the self-check points.
        Both follow the same rules as `valid`: a configuration within `clearance` (strictly) of
        a checked one is valid."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = len(q)
        self.n_checks += n
        poses = self.fk.poses(q)
        c = self._soa_centres(poses)                        # (3, n, S)
        x, y, z = c
        ok = np.ones(n, dtype=bool)
        body = obst = None                                  # (n, S) slacks, m
        if self._body:
            rad_m = self.radii + self.config.margin
            for kind, rot, t, size in self._body:
                d = self._body_distance(kind, rot, t, size, c) - rad_m
                body = d if body is None else np.minimum(body, d)
            ok &= body.min(axis=1) >= 0.0
        if self._tree is not None:
            obst = self._field_bound(c) - self._rad_pad          # (n, S)
            flat = obst.reshape(-1)
            near = np.flatnonzero(flat < 0.0)
            if len(near):
                flat[near] = self._exact_slack(x, y, z, near, self._query_bound)
            ok &= obst.min(axis=1) >= 0.0
        self_slack = None
        if self.config.check_self:
            self_slack = self._self_clearance(poses, x, y, z) - self.config.self_margin
            ok &= self_slack > 0.0
        if not slack:
            return ok, None
        if motion is None:
            clear = np.full(n, np.inf)
            for part in (body, obst):
                if part is not None:
                    clear = np.minimum(clear, part.min(axis=1))
            if self_slack is not None:
                clear = np.minimum(clear, 0.5 * self_slack)
            return ok, clear
        motion = np.abs(np.atleast_2d(motion))
        rate = np.maximum(motion @ self.sphere_lever_arms, 1e-12)     # (n, S) m per step
        per_sphere = obst if body is None else (body if obst is None else np.minimum(body, obst))
        clear = np.full(n, np.inf) if per_sphere is None else (per_sphere / rate).min(axis=1)
        if self_slack is not None:
            rate = np.maximum(2.0 * (motion @ self._self_lever).max(axis=1), 1e-12)
            clear = np.minimum(clear, self_slack / rate)
        return ok, clear

    def _exact_slack(self, x, y, z, idx, bound):
        """Exact obstacle slack (m; distance to the nearest voxel centre - radius - pad, the
        distance capped at `bound`) of the flat sphere indices idx."""
        pts = np.stack((x.reshape(-1)[idx], y.reshape(-1)[idx], z.reshape(-1)[idx]), axis=1)
        dist, _ = self._tree.query(pts, k=1, distance_upper_bound=bound)
        return np.minimum(dist, bound) - self._rad_pad[idx % self.n_spheres]

    def valid_batch(self, q):
        """Boolean array: which of the joint vectors q (N, 6) are collision-free."""
        return self.evaluate(q)[0]

    def self_clearance(self, q):
        """Smallest distance (m, N) between the link_2 and link_5 capsules and between the
        hand's spheres and the link_2 / link_3 capsules, for joint vectors q (N, 6)."""
        poses = self.fk.poses(q)
        x, y, z = self._soa_centres(poses)
        return self._self_clearance(poses, x, y, z)

    def _self_clearance(self, poses, x, y, z):
        ends = {}
        for key, (i, ab, r) in self._capsule_soa.items():
            rot, t = poses[i]
            e = rot @ ab                                    # (n, 3, 2): both ends at once
            ends[key] = (e[:, :, 0] + t, e[:, :, 1] + t, r)
        out = None
        for k1, k2 in self._self_pairs:
            p1, q1, r1 = ends[k1]
            p2, q2, r2 = ends[k2]
            d = segment_distance(p1, q1, p2, q2) - r1 - r2
            out = d if out is None else np.minimum(out, d)
        # the hand's spheres against the link_2 and link_3 capsules (n, 2, H), for the
        # configurations whose hand bounding sphere comes within HAND_BROAD of a capsule (the
        # others keep that bound, a lower bound on the true distance)
        n = len(out)
        p, q = np.empty((n, 2, 3)), np.empty((n, 2, 3))
        for j, key in enumerate(self._hand_vs):
            p[:, j], q[:, j] = ends[key][0], ends[key][1]
        rot, t = poses[self._hand_link]
        hc = (rot @ self._hand_centre[:3] + t)[:, None, :]
        broad = (point_segment_distance(hc, p, q) - self._hand_vs_radii[:, 0]).min(axis=1)
        broad -= self._hand_radius
        near_mask = broad < self.HAND_BROAD
        out = np.minimum(out, np.where(near_mask, np.inf, broad))
        near = np.flatnonzero(near_mask)
        if len(near) == 0:
            return out
        hs = self._hand_slice
        if len(near) < n:
            x, y, z, p, q = x[near], y[near], z[near], p[near], q[near]
        d = _point_segment_distance_soa(x[:, None, hs], y[:, None, hs], z[:, None, hs], p, q)
        d = (d - self._hand_radii - self._hand_vs_radii).min(axis=(1, 2))
        out[near] = np.minimum(out[near], d)
        return out

    def is_valid(self, q):
        """True if the joint vector q (6,) is collision-free."""
        return bool(self.evaluate(np.asarray(q, dtype=float)[None, :])[0][0])

    def edge_configs(self, q0, q1, resolution=None):
        """Configurations on the straight joint-space segment q0 -> q1 (both ends included).

        resolution (rad) given: at most that joint step apart. Otherwise, with config.edge_step
        > 0: so close that no point of the arm moves more than edge_step m between neighbours
        (sum over joints of lever arm x joint step, `lever_arms`), so every configuration in
        between lies within edge_step / 2 of a checked one."""
        q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
        n = self._edge_steps(q0, q1, resolution)
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        return q0 + s * (q1 - q0)

    def _edge_steps(self, q0, q1, resolution):
        dq = np.abs(q1 - q0)
        if resolution is None and self.config.edge_step > 0:
            return max(1, int(math.ceil(float(self.lever_arms @ dq) / self.config.edge_step)))
        res = resolution or self.config.edge_resolution
        return max(1, int(math.ceil(float(dq.max()) / res)))

    def edge_valid(self, q0, q1, resolution=None):
        """True if every configuration on q0 -> q1 (see edge_configs) is collision-free."""
        return bool(self._edges(np.asarray(q0, float)[None], np.asarray(q1, float)[None],
                                resolution, stop_early=True)[0])

    def path_valid(self, path, resolution=None):
        """True if every configuration of `edge_configs` on every edge of a (K, 6) waypoint path
        is collision-free (see `edges_valid`)."""
        path = np.asarray(path, dtype=float)
        if len(path) < 2:
            return True
        return bool(self._edges(path[:-1], path[1:], resolution, stop_early=True).all())

    def edges_valid(self, starts, ends, resolution=None):
        """(M,) bool: which straight edges starts[i] -> ends[i] ((M, 6) or (6,) rad) are
        collision-free at every configuration of `edge_configs`.

        Same answers as checking them all. Up to DIRECT configurations in all are checked in one
        call; more with fewer checks, in two batches (three with a probe of long edges when
        several are given): first every
        `COARSE`-th configuration of each edge (and its last) with its clearance in edge steps
        (`evaluate` with motion); a configuration in between is then certified free without a
        check when it is fewer steps from a checked neighbour than that one's clearance (no
        sphere centre moves more than its `sphere_lever_arms` . |dq| along the edge, so every
        slack shrinks by at most that); the others are checked next."""
        starts, ends = np.atleast_2d(starts).astype(float), np.atleast_2d(ends).astype(float)
        starts, ends = np.broadcast_arrays(starts, ends)
        return self._edges(starts, ends, resolution, stop_early=False)

    def _edges(self, starts, ends, resolution, stop_early):
        k = self.COARSE
        m = len(starts)
        result = np.ones(m, dtype=bool)
        if m == 0:
            return result
        steps = [self._edge_steps(q0, q1, resolution) for q0, q1 in zip(starts, ends)]
        if m > 1:
            # Many edges at once (path simplification): most long candidates collide; a probe of
            # each long edge's middle configuration rules those out for one check each.
            long = [e for e in range(m) if steps[e] >= 2 * k]
            if long:
                mid = np.array([starts[e] + (steps[e] // 2) / steps[e] * (ends[e] - starts[e])
                                for e in long])
                free = self.evaluate(mid)[0]
                if stop_early and not free.all():
                    result[:] = False
                    return result
                result[np.array(long)[~free]] = False
        plans = []
        for e, (q0, q1) in enumerate(zip(starts, ends)):
            n = steps[e]
            idx = np.arange(0, n + 1, k)
            if idx[-1] != n:
                idx = np.r_[idx, n]
            plans.append((n, idx))
        live = np.flatnonzero(result)
        if len(live) == 0:
            return result
        if len(live) < m:
            sub = self._edges_checked(starts[live], ends[live], [plans[e] for e in live],
                                      stop_early)
            result[live] = sub
            return result
        return self._edges_checked(starts, ends, plans, stop_early)

    def _edges_checked(self, starts, ends, plans, stop_early):
        """Stages 1 and 2 of edges_valid for edges with their (steps, coarse indices)."""
        k = self.COARSE
        m = len(starts)
        result = np.ones(m, dtype=bool)
        if sum(n + 1 for n, _ in plans) <= self.DIRECT:
            # few configurations: one check of them all costs less than two calls
            configs = [q0 + np.linspace(0.0, 1.0, n + 1)[:, None] * (q1 - q0)
                       for (n, _), q0, q1 in zip(plans, starts, ends)]
            ok = self.evaluate(np.concatenate(configs))[0]
            if stop_early:
                result[:] = ok.all()
                return result
            owner = np.concatenate([np.full(n + 1, e) for e, (n, _) in enumerate(plans)])
            result[owner[~ok]] = False
            return result
        q_coarse = np.concatenate([q0 + (idx / n)[:, None] * (q1 - q0)
                                   for (n, idx), q0, q1 in zip(plans, starts, ends)])
        motion = np.concatenate([np.broadcast_to(np.abs(q1 - q0) / n, (len(idx), len(q0)))
                                 for (n, idx), q0, q1 in zip(plans, starts, ends)])
        ok, clear = self.evaluate(q_coarse, slack=True, motion=motion)
        if stop_early and not ok.all():
            result[:] = False
            return result
        fine, owner, start = [], [], 0
        for e, ((n, idx), q0, q1) in enumerate(zip(plans, starts, ends)):
            c = clear[start:start + len(idx)]
            good = ok[start:start + len(idx)].all()
            start += len(idx)
            if not good:
                result[e] = False
                continue
            if len(idx) == n + 1:
                continue                             # every configuration was checked
            j = np.arange(n + 1)
            left = j // k
            right = np.minimum(left + 1, len(idx) - 1)
            certified = (c[left] > j - idx[left]) | (c[right] > idx[right] - j)
            todo = np.flatnonzero(~certified)
            if len(todo):
                fine.append(q0 + (todo / n)[:, None] * (q1 - q0))
                owner.append(np.full(len(todo), e))
        if fine:
            ok = self.evaluate(np.concatenate(fine))[0]
            if stop_early:
                result[:] = ok.all()
            else:
                bad = np.concatenate(owner)[~ok]
                result[bad] = False
        return result
