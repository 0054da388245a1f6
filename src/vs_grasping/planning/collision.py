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

Forward kinematics is a vectorised numpy version of the KDL chain (`BatchFk`), so that an edge
is checked for all its interpolated configurations in one call.
"""
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import PyKDL as kdl
from scipy.spatial import cKDTree

from vs_grasping.planning.kinematics import frame_to_matrix, urdf_to_chain

ARM_LINKS = tuple("j2s6s300_link_%d" % i for i in range(1, 7))
HAND_LINKS = tuple(["j2s6s300_link_finger_%d" % i for i in range(1, 4)]
                   + ["j2s6s300_link_finger_tip_%d" % i for i in range(1, 4)]
                   + ["wrist_tag_%d" % i for i in range(3)])
WRIST_LINK = "j2s6s300_link_6"


def _rpy_matrix(xyz, rpy):
    t = np.eye(4)
    t[:3, :3] = frame_to_matrix(kdl.Frame(kdl.Rotation.RPY(*rpy)))[:3, :3]
    t[:3, 3] = xyz
    return t


@dataclass(frozen=True)
class Shape:
    """One URDF collision primitive of a link: kind 'box' (size = 3 edges), 'cylinder'
    (size = radius, length; axis = z), 'sphere' (size = radius,); `origin` 4x4 in the link, m."""
    link: str
    kind: str
    size: tuple
    origin: np.ndarray


def collision_shapes(urdf_xml, links=None):
    """Dict link name -> list of Shape from the URDF's <collision> elements (meshes ignored)."""
    robot = ET.fromstring(urdf_xml)
    out = {}
    for link in robot.findall("link"):
        name = link.get("name")
        if links is not None and name not in links:
            continue
        for col in link.findall("collision"):
            origin = col.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                                      else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                      else "0 0 0").split()]
            geom = col.find("geometry")
            t = _rpy_matrix(xyz, rpy)
            if geom.find("box") is not None:
                size = tuple(float(v) for v in geom.find("box").get("size").split())
                out.setdefault(name, []).append(Shape(name, "box", size, t))
            elif geom.find("cylinder") is not None:
                c = geom.find("cylinder")
                out.setdefault(name, []).append(
                    Shape(name, "cylinder", (float(c.get("radius")), float(c.get("length"))), t))
            elif geom.find("sphere") is not None:
                out.setdefault(name, []).append(
                    Shape(name, "sphere", (float(geom.find("sphere").get("radius")),), t))
    return out


def fixed_transform(urdf_xml, root, tip):
    """Pose of link `tip` in link `root` (4x4, m) with every movable joint between them at 0."""
    chain = urdf_to_chain(urdf_xml, root, tip).chain
    frame = kdl.Frame()
    kdl.ChainFkSolverPos_recursive(chain).JntToCart(kdl.JntArray(chain.getNrOfJoints()), frame)
    return frame_to_matrix(frame)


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

    def frames(self, q):
        """q: (N, n_joints) rad -> dict link -> (N, 4, 4) poses in the root link."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        if not hasattr(self, "_k"):
            moving = [(a, o) for _, a, o in self._segments if a is not None]
            axes = np.array([a for a, _ in moving])
            self._k = np.array([[[0, -kz, ky], [kz, 0, -kx], [-ky, kx, 0]] for kx, ky, kz in axes])
            self._kk = self._k @ self._k
            self._o = np.array([o for _, o in moving])
        c, s = np.cos(q), np.sin(q)
        rot = (np.eye(3) + s[:, :, None, None] * self._k + (1 - c)[:, :, None, None] * self._kk)
        rt = np.zeros((n, self.n_joints, 4, 4))
        rt[:, :, :3, :3] = rot
        rt[:, :, :3, 3] = self._o - np.einsum("njab,jb->nja", rot, self._o)
        rt[:, :, 3, 3] = 1.0
        out, j, cur = {}, 0, None
        for name, (f0, axis, _) in zip(self.links, self._segments):
            if axis is None:
                cur = np.broadcast_to(f0, (n, 4, 4)) if cur is None else cur @ f0
            else:
                local = rt[:, j] @ f0
                j += 1
                cur = local if cur is None else cur @ local
            out[name] = cur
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


def _box_distance(p, half):
    """Signed-ish distance (>= 0 outside, 0 inside) of points p (N,3) to a centred box."""
    d = np.abs(p) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(np.max(d, axis=-1), 0.0)


def _cylinder_distance(p, radius, length):
    """Distance (negative inside) of points to a z-axis cylinder centred at the origin."""
    dr = np.hypot(p[..., 0], p[..., 1]) - radius
    dz = np.abs(p[..., 2]) - length / 2
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    return outside + np.minimum(np.maximum(dr, dz), 0.0)


def shape_distance(points, shape, pose=np.eye(4)):
    """Distance (m, negative inside) from points (N,3, root frame) to a Shape whose link has pose
    `pose` in the root frame."""
    t = pose @ shape.origin
    local = (np.asarray(points) - t[:3, 3]) @ t[:3, :3]
    if shape.kind == "box":
        return _box_distance(local, 0.5 * np.array(shape.size))
    if shape.kind == "cylinder":
        return _cylinder_distance(local, *shape.size)
    return np.linalg.norm(local, axis=-1) - shape.size[0]


def _unit(x):
    """x clipped to [0, 1] (np.clip is slow on small arrays)."""
    return np.minimum(np.maximum(x, 0.0), 1.0)


def segment_distance(p1, q1, p2, q2):
    """Distance between segments p1-q1 and p2-q2 (arrays (N,3)), vectorised (Ericson 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    denom = a * e - b * b
    s = np.where(denom > 1e-12, _unit((b * f - c * e) / np.maximum(denom, 1e-12)), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-12)
    s = np.where(t < 0, _unit(-c / np.maximum(a, 1e-12)), s)
    s = np.where(t > 1, _unit((b - c) / np.maximum(a, 1e-12)), s)
    t = _unit(t)
    c1 = p1 + d1 * s[..., None]
    c2 = p2 + d2 * t[..., None]
    return np.linalg.norm(c1 - c2, axis=-1)


def point_segment_distance(x, p, q):
    """Distance from points x (..., 3) to segments p-q (broadcastable (..., 3))."""
    d = q - p
    t = _unit(np.sum((x - p) * d, -1) / np.maximum(np.sum(d * d, -1), 1e-12))
    return np.linalg.norm(x - p - d * t[..., None], axis=-1)


class ArmCollisionChecker:
    """Validity of arm configurations against occupied voxels, the body and the arm itself.

    urdf_xml: the robot URDF (the model the stack believes). config: CollisionConfig.
    Use `set_obstacles(centres, resolution)` with occupied voxel centres (N,3 m, base_link).
    Counts every configuration checked in `n_checks`.
    """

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
        # Body shapes with a bounding sphere (centre in base_link, radius) for a broad phase.
        self._body_bounds = [(sh, sh.origin[:3, 3], 0.5 * float(np.linalg.norm(
            sh.size if sh.kind == "box" else (2 * sh.size[0], 2 * sh.size[0], sh.size[-1]))))
            for sh in self.body_shapes]
        self._self_pairs = (("j2s6s300_link_2", "j2s6s300_link_5"),)
        self._hand_vs = ("j2s6s300_link_2", "j2s6s300_link_3")
        self._tree = None
        self._obstacle_pad = 0.0
        self.obstacle_count = 0
        self.n_checks = 0
        self.lever_arms = self.fk.lever_arms(float(np.max(np.linalg.norm(
            self._local[:, :3], axis=1) + self.radii)))

    # --- obstacles ------------------------------------------------------------------------------
    def set_obstacles(self, centres, resolution):
        """Occupied voxel centres (N,3 m, base_link) and the voxel edge (m); N may be 0.

        Besides the exact cKDTree, builds a coarse distance field (cells of `coarse` m, scipy
        EDT) used only to skip exact queries for spheres that are certainly clear: for a point p
        in coarse cell c, dist(p, voxels) >= EDT(c) - |p - c| - coarse*sqrt(3)/2."""
        from scipy.ndimage import distance_transform_edt
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        self._tree = cKDTree(centres) if len(centres) else None
        self.obstacle_count = len(centres)
        self._obstacle_pad = resolution * math.sqrt(3) / 2 + self.config.margin
        self._field = None
        if len(centres):
            cell = self._coarse = max(2 * resolution, 0.03)
            reach = float(self.radii.max() + self._obstacle_pad)
            lo = np.floor((centres.min(axis=0) - 2 * reach) / cell) * cell
            keys = np.floor((centres - lo) / cell).astype(int)
            shape = keys.max(axis=0) + int(math.ceil(2 * reach / cell)) + 2
            grid = np.ones(shape, dtype=bool)
            grid[tuple(keys.T)] = False
            self._field = (lo, distance_transform_edt(grid, sampling=cell), shape)
            # outside the grid every point is >= 2 * reach - cell from all voxels
            self._outside = 2 * reach - cell * math.sqrt(3)

    def _maybe_near(self, pts, rad):
        """Mask of the points (M,3) whose spheres (radii rad) may reach an obstacle voxel."""
        lo, field, shape = self._field
        cell = self._coarse
        idx = np.floor((pts - lo) / cell).astype(int)
        inside = np.all((idx >= 0) & (idx < shape), axis=1)
        bound = np.full(len(pts), self._outside)
        ii = idx[inside]
        c = lo + (ii + 0.5) * cell
        bound[inside] = (field[ii[:, 0], ii[:, 1], ii[:, 2]]
                         - np.linalg.norm(pts[inside] - c, axis=1) - cell * math.sqrt(3) / 2)
        return bound < rad + self._obstacle_pad

    # --- queries ----------------------------------------------------------------------------------
    def sphere_centres(self, q):
        """(N, S, 3) sphere centres in base_link for joint vectors q (N, 6)."""
        return self._centres(self.fk.frames(q))

    def _centres(self, frames):
        parts = [frames[name][:, :3, :] @ local for name, local in self._local_by_link]
        return np.concatenate(parts, axis=2).transpose(0, 2, 1)

    def valid_batch(self, q):
        """Boolean array: which of the joint vectors q (N, 6) are collision-free."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        self.n_checks += len(q)
        frames = self.fk.frames(q)
        centres = self._centres(frames)
        ok = np.ones(len(q), dtype=bool)
        flat = centres.reshape(-1, 3)
        rad = np.tile(self.radii, len(q))
        for shape, centre, bound in self._body_bounds:
            near = np.nonzero(np.sum((flat - centre) ** 2, axis=1) < (bound + rad) ** 2)[0]
            if len(near):
                d = shape_distance(flat[near], shape) - rad[near] - self.config.margin
                ok[near[d < 0] // self.n_spheres] = False
        if self._tree is not None:
            near = np.nonzero(self._maybe_near(flat, rad))[0]
            if len(near):
                bound = float(self.radii.max() + self._obstacle_pad)
                dist, _ = self._tree.query(flat[near], k=1, distance_upper_bound=bound)
                ok[near[dist < rad[near] + self._obstacle_pad] // self.n_spheres] = False
        if self.config.check_self:
            ok &= self.self_clearance(frames, centres) > self.config.self_margin
        return ok

    def self_clearance(self, frames, centres):
        """Smallest distance (m, N) between link_2 and link_5 capsules and between the hand's
        spheres and the link_2 / link_3 capsules."""
        ends = {}
        for key, (link, a, b, r) in self._self_capsules.items():
            t = frames[link][:, :3, :]
            ends[key] = (t @ a, t @ b, r)
        out = None
        for k1, k2 in self._self_pairs:
            p1, q1, r1 = ends[k1]
            p2, q2, r2 = ends[k2]
            d = segment_distance(p1, q1, p2, q2) - r1 - r2
            out = d if out is None else np.minimum(out, d)
        # hand spheres vs link_2 / link_3: only configurations whose hand bounding sphere is near
        hc = frames[WRIST_LINK][:, :3, :] @ self._hand_centre
        for key in self._hand_vs:
            p, q, r = ends[key]
            coarse = point_segment_distance(hc, p, q) - self._hand_radius - r
            near = np.nonzero(coarse < out)[0]
            if len(near):
                hand = centres[near][:, self._hand_spheres, :]
                d = point_segment_distance(hand, p[near, None, :], q[near, None, :])
                d = (d - self.radii[self._hand_spheres] - r).min(axis=1)
                out[near] = np.minimum(out[near], d)
        return out

    def is_valid(self, q):
        """True if the joint vector q (6,) is collision-free."""
        return bool(self.valid_batch(np.asarray(q, dtype=float)[None, :])[0])

    def edge_configs(self, q0, q1, resolution=None):
        """Configurations on the straight joint-space segment q0 -> q1 (both ends included).

        resolution (rad) given: at most that joint step apart. Otherwise, with config.edge_step
        > 0: so close that no point of the arm moves more than edge_step m between neighbours
        (sum over joints of lever arm x joint step, `lever_arms`), so every configuration in
        between lies within edge_step / 2 of a checked one."""
        q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
        if resolution is None and self.config.edge_step > 0:
            n = max(1, int(math.ceil(float(self.lever_arms @ np.abs(q1 - q0))
                                     / self.config.edge_step)))
        else:
            res = resolution or self.config.edge_resolution
            n = max(1, int(math.ceil(np.max(np.abs(q1 - q0)) / res)))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        return q0 + s * (q1 - q0)

    def edge_valid(self, q0, q1, resolution=None):
        """True if every configuration on q0 -> q1 (see edge_configs) is collision-free."""
        configs = self.edge_configs(q0, q1, resolution)
        if len(configs) > 16:          # a coarse pass first: most invalid edges fail it
            coarse = np.zeros(len(configs), dtype=bool)
            coarse[::8] = True
            coarse[-1] = True
            if not np.all(self.valid_batch(configs[coarse])):
                return False
            configs = configs[~coarse]
        return bool(np.all(self.valid_batch(configs)))

    def path_valid(self, path, resolution=None):
        """True if every edge of a (K, 6) waypoint path is collision-free."""
        return all(self.edge_valid(a, b, resolution) for a, b in zip(path[:-1], path[1:]))
