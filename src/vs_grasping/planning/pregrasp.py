"""ROS-free pregrasp choice: the reference rule plus scored candidates around it.

Frames and units: base_link, m, rad. The object point g is the measured surface point of the
target (what the perception gives: the visible surface at the object's centre height), in
base_link. The hand pose is the pose of `hand_tool` (z = approach direction, x = the closing
fingers' axis for roll 0), as `ArmKinematics(tip="hand_tool")` solves it.

Approach direction of a candidate (yaw psi about the vertical from base_link +x, pitch theta down
from the horizontal):  a = (cos(theta) cos(psi), cos(theta) sin(psi), -sin(theta)).
Hand axes: z = a; x0 = normalise(up x a) (horizontal), y0 = z x x0; roll phi about z turns
x = cos(phi) x0 + sin(phi) y0. Roll 0 is the reference's horizontal grasp (fingers close
horizontally); roll pi closes along the same axis with the thumb on the other side.
The object's centre c is g moved by half_depth along the horizontal line of sight
(g is the visible surface, the centre lies behind it as seen from the camera, whatever the
approach). Final grasp position = c (the servo's goal: the object centred between the fingers),
moved back along the approach by half_depth - max_grasp_depth for objects wider than the
fingers' depth (their near side must stay in front of the finger bases, or the fingers start
inside the object); pregrasp position = c - (half_depth + standoff) * a, i.e. `standoff` before
the object's near side along the approach.

Reference rule (thesis sec. 5.4): object point height above the table > height_threshold (4 cm)
-> horizontal wrist (psi 0, theta 0), else the raised angled wrist (psi 0, theta angled_pitch);
standoff 8 cm along the approach.

Candidates: the reference plus every combination of yaw_offsets, pitch_offsets and
roll_offsets. Each has a deviation from the reference (sum of |offset| / step over the three
offsets, roll measured from 0 or pi, plus `flip_deviation` for a wrist flipped by pi).
Candidates are evaluated by increasing deviation; the first
deviation level with a qualifying candidate wins, and within it the best score (tag facing
cosine + 0.5 x normalised joint-limit clearance). A candidate qualifies when
  (a) IK reaches the pregrasp and the final grasp (and `path_checks` points between them, each
      reached from the previous one within `max_joint_step`) and the verification lift
      `lift_check` straight up from the grasp, within `limit_margin` of the joint limits,
  (b) at least one wrist tag faces the camera (cos of the angle between its z axis and the
      direction to the camera >= min_tag_cos) and projects inside the image with `fov_margin`
      px to spare (its plate's corners with `tag_corner_margin`), with the head aimed as the
      pipeline aims it (`head_pan_for`), and the object point is in the image too; and so at
      every approach point up to the final grasp (the servo must see the wrist all the way in:
      the reference's main failure),
  (c) the pregrasp configuration is collision-free (an ArmCollisionChecker holding the map with
      the target's neighbourhood excluded),
  (d) no finger point (the corners of the fingers' collision boxes, at closures 0, 25 and 50,
      i.e. until they meet a 7 cm object) comes within `table_clearance` of the table top at
      the pregrasp or the grasp: the map near the target is excluded, and a finger stopped by
      the table turns a three-finger grasp into an unstable two-finger one (what squeezes an
      orange out of the hand). For low objects the pregrasp and grasp are raised until the
      fingers clear the table, up to `top_margin` below the object's top (2 g_z - table).
      Such a raise adds round(raise / lift_step) to the candidate's deviation: fingers closing
      above the centre squeeze a round object out of the hand (in the contact physics an orange
      grasped 12 mm high slipped out under 5 mm of hand error, one raised 0-3 mm did not), so a
      hand turned to clear the table without raising wins over a raised one; and a raise
      whose part across the approach (raise x cos pitch) exceeds `max_side_raise` times the
      object's radius adds `side_raise_deviation` (tried after the others, the handle's
      fallbacks too): the fingers then close on the side well above the centre (bench_grasp_hold:
      a 12 cm mug raised 0.44-1.0 radii lifted in 0 of 8, its unraised grasps with the handle
      in front of the palm 4 of 8; espresso cups raised 0.33 radii 40 of 42).
Support surface: the table clearance (d), the reference rule's height and the object's top are
measured from a support plane (an object with height_at(xy) and signed_distance(points), e.g.
mapping.support_surface.SupportSurface fitted to the same depth data as the object point, so a
camera mount error tilts and shifts both together); without one, the horizontal plane at the
prior `table_height`. A finger point's clearance is its signed distance to the plane (a tilted
plane is used as such, not as one height); a raise for clearance goes straight up and adds
n_z x raise to it. The verification lift stays straight up in base_link: the executive lifts so.
Object shape (planning.object_shape.ObjectShape, measured from the map, optional): its radius
replaces half_depth, its top the top above, and its handle region is kept free:
  (e) no closing finger point (the fingers' collision boxes sampled on a 3x3x3 grid, at
      closures 0 to 50 at the grasp, and open along the approach) comes within
      `handle_clearance` of the handle's box, and no root (the points by the palm that move
      at most `handle_root_motion` while closing) within `handle_root_clearance`; a candidate
      that does is tried only after every other one (deviation + `handle_deviation`, plus a
      unit per `handle_root_step` the roots come closer than `handle_root_spread`): fingers
      closing on a handle fling a mug off the table, while one with the handle behind it, in
      front of the palm between the roots (the palm only pushes it) or clear of the fingers is
      grasped by its body; among the fallbacks a handle at the finger tips is held more often
      than one at a root. Approaches along the handle (`handle_yaws` about its direction) are
      tried besides yaw_offsets;
  (f) no open finger point (at the grasp and along the approach) lies more than
      `body_tolerance` inside the measured body (cylinder from its bottom to its top): such a
      finger lands on the object (a steep approach puts it on a tall mug's rim) instead of
      closing around it (rejected: fingers_on_object).
Head aim: pan = atan2 of the object point seen from the pan axis + head_pan_offset (default
-0.15 rad: the head turns slightly to the right of the object, towards the arm that comes from
the robot's right, so the wrist stays in view), clipped to the pan limits.
"""
import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from vs_grasping.msg import PlanningStatus
from vs_grasping.planning.arm_motion import straight_line
from vs_grasping.planning.collision import WRIST_LINK
from vs_grasping.robot.chain import fixed_transform
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot.fingers import FINGER_MAX_CLOSURE, FINGER_TIP_RATIO, closure_to_angles
from vs_grasping.robot.names import CAMERA_OPTICAL_FRAME, HEAD_JOINT, WRIST_TAG_LINKS

TAG_LINKS = WRIST_TAG_LINKS

SUCCESS = PlanningStatus.SUCCESS                  # PregraspChoice.code: vs_grasping/PlanningStatus
NO_PREGRASP = PlanningStatus.NO_PREGRASP


@dataclass
class PregraspConfig:
    """Settings of the pregrasp choice (units in the names' docs; see module docstring)."""
    table_height: float = 0.74          # m, prior table top above base_link: used only when no
                                        # support surface is given (the pipeline warns then)
    height_threshold: float = 0.04      # m, object point height above the table: > horizontal
    standoff: float = 0.08              # m, pregrasp distance from the object point along a
    angled_pitch: float = 0.6           # rad, approach pitch (down) of the angled-wrist pregrasp
    yaw_offsets: Sequence[float] = (0.0, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6, 0.8, -0.8)   # rad
    pitch_offsets: Sequence[float] = (0.0, 0.2, -0.2, 0.4, 0.6, 0.97)       # rad
    roll_offsets: Sequence[float] = (0.0, math.pi, 0.35, -0.35, math.pi + 0.35,
                                     math.pi - 0.35, 0.7, -0.7)              # rad
    yaw_step: float = 0.2               # rad per deviation unit
    pitch_step: float = 0.2             # rad per deviation unit
    roll_step: float = 0.35             # rad per deviation unit
    flip_deviation: int = 2             # deviation units of a wrist flipped by pi (thumb on the
                                        # other side): tried after the unflipped hand at equal
                                        # offsets, as the thumb closes first and can push a wide,
                                        # light object out of the hand
    max_pitch: float = 1.5708           # rad, steepest approach allowed (pi/2: top-down)
    limit_margin: float = 0.1           # rad, IK solutions this far inside the joint limits
    ik_time_budget: float = 0.01        # s of CPU time per IK call (load does not shrink the search)
    path_checks: int = 3                # IK points between pregrasp and grasp
    max_joint_step: float = 0.6         # rad, largest joint change between those points
    head_pan_offset: float = -0.15      # rad, added to the pan that centres the object
    min_tag_cos: float = 0.4            # cos of the largest tag-to-camera angle (66 deg)
    fov_margin: float = 25.0            # px, tag and object point this far inside the image
    tag_half_size: float = 0.025        # m, half the tag plate's edge
    tag_corner_margin: float = 5.0      # px, the plate's corners this far inside the image (the
                                        # detector drops a tag cut by the border)
    min_tag_distance: float = 0.3       # m, closest a tag may be to the camera
    max_grasp_depth: float = 0.03       # m, the object's near side at most this far behind
                                        # hand_tool (the finger bases are 4.5 cm behind it)
    table_clearance: float = 0.005      # m, lowest finger point above the table top
    top_margin: float = 0.01            # m, a grasp raised for table clearance stays this far
                                        # below the object's top
    lift_step: float = 0.004            # m of that raise per deviation unit (0: raising is free)
    max_side_raise: float = 0.4         # a raise's part across the approach (raise x cos
                                        # pitch: how far above the centre the fingers close on
                                        # the object's side) over the object's radius, beyond
                                        # which the candidate is tried only after the others
                                        # (+ side_raise_deviation)
    side_raise_deviation: int = 50      # deviation units for it (0: no such rule)
    lift_check: float = 0.06            # m, straight lift above the grasp that must be reachable
                                        # (grasp.yaml's lift_height)
    handle_clearance: float = 0.012     # m, finger points this far from a measured handle's box
    handle_deviation: int = 50          # deviation units added to a candidate whose fingers come
                                        # closer (tried after all others; 0: handle ignored)
    handle_root_clearance: float = 0.0  # m, the finger roots' points (moving at most
                                        # handle_root_motion while closing) this far from it
    handle_root_motion: float = 0.006   # m, a finger point moving at most this much between the
                                        # least and most closed handle_closures is a root
    handle_root_spread: float = 0.05    # m, near-handle candidates (the fallback) are ranked by
    handle_root_step: float = 0.01      # how far the handle stays from the finger roots: one
                                        # deviation unit per handle_root_step closer than
                                        # handle_root_spread (0: ranked equally)
    body_tolerance: float = 0.003       # m, open fingers (at the grasp and along the approach)
                                        # may reach this far into the measured body; deeper, the
                                        # candidate is rejected (a finger lands on the rim)
    handle_yaws: Sequence[float] = (0.0, 0.3, -0.3)   # rad, extra approach yaws about a
                                        # measured handle's direction (handle behind the object)
    handle_closures: Sequence[float] = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)  # finger closures
                                        # (0-100) checked against the handle at the grasp
    finger_max_closure: float = FINGER_MAX_CLOSURE   # rad, proximal finger joint at closure 100
    finger_tip_ratio: float = FINGER_TIP_RATIO       # tip joint angle / proximal angle
    seed: int = 0                       # IK restart seed (deterministic)

    def validate(self):
        if not 0.0 < self.standoff <= 0.3:
            raise ValueError("standoff must be in (0, 0.3] m, got %r" % self.standoff)
        if not 0.0 <= self.height_threshold <= 0.3:
            raise ValueError("height_threshold must be in [0, 0.3] m")
        if not 0.0 < self.angled_pitch < 1.5:
            raise ValueError("angled_pitch must be in (0, 1.5) rad")
        if not 0.0 <= self.limit_margin <= 0.5:
            raise ValueError("limit_margin must be in [0, 0.5] rad")
        if not -1.0 <= self.head_pan_offset <= 1.0:
            raise ValueError("head_pan_offset must be in [-1, 1] rad")
        if not -1.0 <= self.min_tag_cos < 1.0:
            raise ValueError("min_tag_cos must be in [-1, 1)")
        if not 0.0 <= self.table_clearance <= 0.05:
            raise ValueError("table_clearance must be in [0, 0.05] m")
        if not 0.0 <= self.lift_check <= 0.3:
            raise ValueError("lift_check must be in [0, 0.3] m")
        if not 0.0 <= self.lift_step <= 0.1:
            raise ValueError("lift_step must be in [0, 0.1] m (0: no cost)")
        if not 0.0 < self.max_side_raise <= 10.0:
            raise ValueError("max_side_raise must be in (0, 10] (a ratio to the radius)")
        if not (isinstance(self.side_raise_deviation, int) and
                0 <= self.side_raise_deviation <= 10000):
            raise ValueError("side_raise_deviation must be an integer in [0, 10000]")
        if not 0.0 <= self.handle_clearance <= 0.05:
            raise ValueError("handle_clearance must be in [0, 0.05] m")
        if not 0.0 <= self.handle_root_clearance <= self.handle_clearance:
            raise ValueError("handle_root_clearance must be in [0, handle_clearance] m")
        if not 0.0 <= self.handle_root_motion <= 0.03:
            raise ValueError("handle_root_motion must be in [0, 0.03] m")
        if not 0.0 <= self.handle_root_spread <= 0.2 or not 0.0 <= self.handle_root_step <= 0.1:
            raise ValueError("handle_root_spread must be in [0, 0.2] m, handle_root_step in "
                             "[0, 0.1] m")
        if not 0.0 <= self.body_tolerance <= 0.03:
            raise ValueError("body_tolerance must be in [0, 0.03] m")
        if not 0 <= self.handle_deviation <= 1000:
            raise ValueError("handle_deviation must be in [0, 1000] deviation units")
        if not self.handle_closures or not all(0.0 <= c <= 100.0 for c in self.handle_closures):
            raise ValueError("handle_closures must be closures in [0, 100]")
        if not 0.3 <= self.table_height <= 1.5:
            raise ValueError("table_height (the prior) must be in [0.3, 1.5] m")
        if not (self.yaw_offsets and self.pitch_offsets and self.roll_offsets):
            raise ValueError("yaw/pitch/roll offsets must not be empty")
        return self


@dataclass
class Candidate:
    yaw: float
    pitch: float
    roll: float
    deviation: float
    is_reference: bool

    @property
    def approach(self):
        """(yaw offset, pitch, roll), rad: the candidate's identity (see select's exclude)."""
        return (self.yaw, self.pitch, self.roll)


@dataclass
class PregraspChoice:
    """Outcome of PregraspSelector.select. code SUCCESS or NO_PREGRASP; message says why.
    pregrasp_pose / grasp_pose: hand_tool poses (4x4, base_link); q_pregrasp / q_grasp: joint
    values (rad); head_pan: the pan (rad) it was checked with; tag: the visible tag's index;
    rule: 'reference-horizontal' / 'reference-angled' or 'candidate'; evaluated: candidates
    tried; rejections: counts per reason."""
    code: int
    message: str
    rule: str = ""
    candidate: Optional[Candidate] = None
    pregrasp_pose: Optional[np.ndarray] = None
    grasp_pose: Optional[np.ndarray] = None
    q_pregrasp: Optional[np.ndarray] = None
    q_grasp: Optional[np.ndarray] = None
    head_pan: float = 0.0
    tag: int = -1
    tag_cos: float = 0.0
    evaluated: int = 0
    rejections: dict = field(default_factory=dict)

    @property
    def success(self):
        return self.code == SUCCESS


def hand_pose(position, yaw, pitch, roll):
    """hand_tool pose (4x4, base_link) at `position` with the approach of (yaw, pitch, roll)."""
    a = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw),
                  -math.sin(pitch)])
    x0 = np.cross([0.0, 0.0, 1.0], a)
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(a, x0)
    x = math.cos(roll) * x0 + math.sin(roll) * y0
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, np.cross(a, x), a, position
    return t


class HeadModel:
    """Camera optical frame pose in base_link as a function of the head pan (URDF chain).
    camera_frame: the URDF link of the camera's optical frame (the nodes' ~camera_frame); a
    link that is not below the head pan joint is refused (ValueError)."""

    def __init__(self, urdf_xml, camera_frame=CAMERA_OPTICAL_FRAME):
        self.kin = ArmKinematics(urdf_xml, root="base_link", tip=camera_frame)
        if tuple(self.kin.joint_names) != (HEAD_JOINT,):
            raise ValueError("camera frame '%s' must hang from the head pan joint %s alone "
                             "(the chain from base_link moves with %s)" % (
                                 camera_frame, HEAD_JOINT, ", ".join(self.kin.joint_names)
                                 or "no joint"))
        axis_origin = fixed_transform(urdf_xml, "base_link", "head_pan_link")
        self.pan_axis_xy = axis_origin[:2, 3]
        self.lower, self.upper = float(self.kin.lower[0]), float(self.kin.upper[0])

    def camera_pose(self, pan):
        return self.kin.fk(np.array([pan]))

    def pan_towards(self, point, offset=0.0):
        """Pan (rad) that turns the head to `point` (base_link) plus `offset`, within limits."""
        d = np.asarray(point, float)[:2] - self.pan_axis_xy
        return float(np.clip(math.atan2(d[1], d[0]) + offset, self.lower, self.upper))


class Plane:
    """A support plane n . p = offset (m, base_link; n unit, n_z > 0): the interface of
    mapping.support_surface.SupportSurface that the choice uses (height_at, signed_distance)."""

    def __init__(self, normal, offset):
        n = np.asarray(normal, float)
        self.normal, self.offset = n / np.linalg.norm(n), float(offset)

    @classmethod
    def through(cls, point, normal):
        """The plane with this normal (need not be unit) through `point` (3,)."""
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        return cls(n, float(n @ np.asarray(point, float)))

    def height_at(self, xy):
        """z (m) of the plane under xy: (2,) or (3,) -> float; (N, 2|3) -> (N,)."""
        p = np.asarray(xy, float)
        z = (self.offset - p[..., 0] * self.normal[0] - p[..., 1] * self.normal[1]) \
            / self.normal[2]
        return float(z) if np.ndim(z) == 0 else z

    def signed_distance(self, points):
        """m along the normal, positive above: (3,) -> float, (N, 3) -> (N,)."""
        d = np.asarray(points, float) @ self.normal - self.offset
        return float(d) if np.ndim(d) == 0 else d


class HorizontalPlane(Plane):
    """A horizontal support plane z = height (m, base_link): the prior when no support surface
    was measured."""

    def __init__(self, height):
        super().__init__([0.0, 0.0, 1.0], height)


def as_surface(table):
    """A support plane from a plane object (returned as is) or a table height (m)."""
    return table if hasattr(table, "signed_distance") else HorizontalPlane(float(table))


def centre_height_from_map(occupied, centre_xy, radius, table, resolution):
    """The object's centre height (m, base_link) from the mapped voxels above the support plane
    within `radius` (m) of its centre's xy: half-way between the plane under the centre and the
    lower face of the highest voxel. table: the support plane (height_at, signed_distance) or a
    table height (m). None when the map has no such voxel. The detector's box centre sits above
    the object's middle when the camera looks down on it (the box includes the top face), so
    this is the better height for the grasp; the map saw the object's top during the sweep."""
    surface = as_surface(table)
    occ = np.asarray(occupied, float).reshape(-1, 3)
    if not len(occ):
        return None
    near = np.linalg.norm(occ[:, :2] - np.asarray(centre_xy, float)[:2], axis=1) <= radius
    above = surface.signed_distance(occ) > 1.5 * resolution   # not the table top's own layer
    pts = occ[near & above]
    if not len(pts):
        return None
    # the highest voxel's lower face: the surface lies inside that voxel, and a low estimate
    # keeps a raised grasp (for table clearance) below the real rim, where the fingers would
    # squeeze a short cup out
    top = float(pts[:, 2].max()) - resolution / 2
    return 0.5 * (surface.height_at(centre_xy) + top)


class FingerSweep:
    """Points of the fingers (corners of their URDF collision boxes) in the hand_tool frame at
    several closures, from the URDF's finger chains (m)."""

    def __init__(self, urdf_xml, max_closure, tip_ratio, closures=(0.0, 25.0, 50.0),
                 fingers=(1, 2, 3), prefix="j2s6s300_", dense_closures=(0.0,)):
        from vs_grasping.robot.shapes import collision_shapes
        hand = np.linalg.inv(fixed_transform(urdf_xml, WRIST_LINK, "hand_tool"))
        points, dense = [], {c: [] for c in dense_closures}
        grid = np.array([[sx, sy, sz, 1.0] for sx in (-1, 0, 1) for sy in (-1, 0, 1)
                         for sz in (-1, 0, 1)])
        for n in fingers:
            proximal, tip = "%slink_finger_%d" % (prefix, n), "%slink_finger_tip_%d" % (prefix, n)
            kin = ArmKinematics(urdf_xml, root=WRIST_LINK, tip=tip)
            shapes = collision_shapes(urdf_xml, links=(proximal, tip))
            for c in sorted(set(closures) | set(dense_closures)):
                q = np.array(closure_to_angles(c, max_closure, tip_ratio))
                for link, frame in ((proximal, kin.fk_frame(q, proximal)), (tip, kin.fk(q))):
                    for shape in shapes.get(link, []):
                        if shape.kind != "box":
                            continue
                        half = np.r_[np.asarray(shape.size) / 2, 1.0]
                        pose = hand @ frame @ shape.origin
                        if c in closures:       # corners: a box's lowest point is one of them
                            corners = grid[np.all(grid[:, :3] != 0, axis=1)] * half
                            points.append((pose @ corners.T).T[:, :3])
                        if c in dense:          # faces too: a thin handle fits between corners
                            dense[c].append((pose @ (grid * half).T).T[:, :3])
        self.points = np.concatenate(points) if points else np.zeros((0, 3))
        self.dense = {c: np.concatenate(v) if v else np.zeros((0, 3)) for c, v in dense.items()}
        # every dense closure holds the same points in the same order: how far each one moves
        # between the least and the most closed of them (the roots by the palm barely move)
        cs = sorted(self.dense)
        self.dense_motion = np.linalg.norm(self.dense[cs[-1]] - self.dense[cs[0]], axis=1)

    def clearance(self, hand_pose, surface):
        """Smallest signed distance (m) of the finger points to the support plane (positive
        above) with hand_tool at hand_pose (4x4)."""
        if not len(self.points):
            return math.inf
        return float(np.min(surface.signed_distance(self.points @ hand_pose[:3, :3].T
                                                    + hand_pose[:3, 3])))

    def swept(self, hand_pose, closures=None, mask=None):
        """(N, 3) dense finger points (base_link) at the closures (all dense ones: None);
        mask: (dense points,) bool, only those points."""
        cs = self.dense if closures is None else closures
        pts = np.concatenate([self.dense[c] if mask is None else self.dense[c][mask]
                              for c in cs])
        return pts @ hand_pose[:3, :3].T + hand_pose[:3, 3]

    def lowest(self, hand_pose):
        """Lowest z (m, base_link) of the finger points with hand_tool at hand_pose (4x4)."""
        if not len(self.points):
            return math.inf
        return float(np.min(self.points @ hand_pose[2, :3] + hand_pose[2, 3]))


class PregraspSelector:
    """Chooses the pregrasp (see the module docstring).

    urdf_xml: robot URDF (believed model). intrinsics: object with fx, fy, cx, cy, width, height
    (px) of the head camera. checker: ArmCollisionChecker (holding the map) or None (no
    collision filter). seeds: IK seeds (rad) tried in order (e.g. the ready pose).
    camera_frame: the head camera's optical frame (HeadModel's).
    """

    def __init__(self, urdf_xml, intrinsics, config=None, checker=None, seeds=(), logger=None,
                 camera_frame=CAMERA_OPTICAL_FRAME):
        self.config = (config or PregraspConfig()).validate()
        self.log = logger or logging.getLogger(__name__)
        self.kin = ArmKinematics(urdf_xml, root="base_link", tip="hand_tool")
        self.head = HeadModel(urdf_xml, camera_frame)
        self.k = intrinsics
        self.checker = checker
        self.seeds = [np.asarray(s, float) for s in seeds] or [None]
        self._tags = [fixed_transform(urdf_xml, WRIST_LINK, t) for t in TAG_LINKS]
        h = self.config.tag_half_size
        self._plate_corners = np.array([[sx * h, sy * h, 0.0, 1.0] for sx in (-1, 1)
                                        for sy in (-1, 1)]).T
        self.fingers = FingerSweep(urdf_xml, self.config.finger_max_closure,
                                   self.config.finger_tip_ratio,
                                   dense_closures=tuple(self.config.handle_closures))
        self._rng = np.random.default_rng(self.config.seed)

    # --- the reference rule ----------------------------------------------------------------------
    def reference(self, object_point, surface=None):
        """('horizontal' | 'angled', pitch rad) of the reference rule for this object point
        (height above the support plane: the prior table height without one)."""
        surface = as_surface(self.config.table_height if surface is None else surface)
        height = float(object_point[2]) - surface.height_at(object_point)
        if height > self.config.height_threshold:
            return "horizontal", 0.0
        return "angled", self.config.angled_pitch

    def candidates(self, object_point, surface=None, extra_yaws=()):
        """All candidates, sorted by deviation from the reference (reference first).
        extra_yaws: rad, approach yaws tried besides yaw_offsets (e.g. along a handle)."""
        cfg = self.config
        _, ref_pitch = self.reference(object_point, surface)
        out = []
        yaws = list(cfg.yaw_offsets) + [y for y in extra_yaws
                                        if not any(abs(y - o) < 1e-6 for o in cfg.yaw_offsets)]
        for dy in yaws:
            for dp in cfg.pitch_offsets:
                pitch = ref_pitch + dp
                if not -0.3 <= pitch <= cfg.max_pitch:
                    continue
                for r in cfg.roll_offsets:
                    roll_dev = min(abs(r), abs(abs(r) - math.pi))
                    flipped = abs(abs(r) - math.pi) < abs(r)
                    dev = (round(abs(dy) / cfg.yaw_step) + round(abs(dp) / cfg.pitch_step)
                           + round(roll_dev / cfg.roll_step))
                    out.append(Candidate(dy, pitch, r, dev + cfg.flip_deviation * flipped,
                                         dev == 0 and not flipped))
        out.sort(key=lambda c: c.deviation)
        return out

    # --- checks ----------------------------------------------------------------------------------
    def tag_visibility(self, q, head_pan, object_point=None):
        """(best tag index or -1, its facing cosine) of the wrist tags at joint values q seen
        from the camera at head_pan; -1 when none is facing and inside the image."""
        cfg = self.config
        cam = self.head.camera_pose(head_pan)
        cam_inv = np.linalg.inv(cam)
        if object_point is not None and not self._in_image(cam_inv, object_point):
            return -1, -1.0
        link6 = self.kin.fk_frame(q, WRIST_LINK)
        best = (-1, -1.0)
        for i, t_tag in enumerate(self._tags):
            tag = link6 @ t_tag
            p = tag[:3, 3]
            to_cam = cam[:3, 3] - p
            dist = np.linalg.norm(to_cam)
            cos = float(tag[:3, 2] @ to_cam / dist)
            if cos < cfg.min_tag_cos or dist < cfg.min_tag_distance:
                continue
            if cos <= best[1] or not self._in_image(cam_inv, p):
                continue
            # the detector drops a tag cut by the image border: its whole plate must be inside
            corners = tag @ self._plate_corners
            if all(self._in_image(cam_inv, c, cfg.tag_corner_margin) for c in corners.T[:, :3]):
                best = (i, cos)
        return best

    def _in_image(self, cam_inv, point, margin=None):
        k = self.k
        m = self.config.fov_margin if margin is None else margin
        pc = cam_inv[:3, :3] @ np.asarray(point, float) + cam_inv[:3, 3]
        if pc[2] <= 0.05:
            return False
        u = k.fx * pc[0] / pc[2] + k.cx
        v = k.fy * pc[1] / pc[2] + k.cy
        return m <= u <= k.width - 1 - m and m <= v <= k.height - 1 - m

    def _ik(self, pose, seed, restarts=30):
        cfg = self.config
        return self.kin.ik(pose, seed=seed, limit_margin=cfg.limit_margin,
                           time_budget=cfg.ik_time_budget, max_restarts=restarts, rng=self._rng)

    def _reach(self, pre_pose, grasp_pose):
        """((q_pre, q_grasp, [q along the approach, q_pre first, q_grasp last]), "") or
        (None, reason)."""
        cfg = self.config
        res = None
        for seed in self.seeds:
            res = self._ik(pre_pose, seed)
            if res.success:
                break
        if res is None or not res.success:
            return None, "ik_pregrasp"
        q_pre = res.q
        q = q_pre
        path = [q_pre]
        for s in np.linspace(0.0, 1.0, cfg.path_checks + 2)[1:]:
            pose = pre_pose.copy()
            pose[:3, 3] = (1 - s) * pre_pose[:3, 3] + s * grasp_pose[:3, 3]
            step = self._ik(pose, q, restarts=0)
            if not step.success:
                return None, "ik_grasp"
            if np.max(np.abs(step.q - q)) > cfg.max_joint_step:
                return None, "grasp_branch_jump"
            q = step.q
            path.append(q)
        # the verification lift goes straight up from the grasp: a grasp it cannot leave would
        # hold the object at the table
        q_up = q
        for s in (0.5, 1.0):
            pose = grasp_pose.copy()
            pose[2, 3] += s * cfg.lift_check
            step = self._ik(pose, q_up, restarts=0)
            if not step.success or np.max(np.abs(step.q - q_up)) > cfg.max_joint_step:
                return None, "ik_lift"
            q_up = step.q
        return (q_pre, q, path), ""

    def behind(self, choice, distance, max_jump=0.5):
        """(q, offset) of the hand `distance` m behind the choice's pregrasp along its approach,
        orientation kept: q (rad) the collision-free configuration there within max_jump (rad)
        of q_pregrasp, offset (3,) m the straight move from there to the pregrasp (checked: IK
        along it without a joint flip); or None when there is none (the planner then goes
        straight to the pregrasp)."""
        pose = choice.pregrasp_pose.copy()
        offset = distance * pose[:3, 2]
        pose[:3, 3] -= offset
        res = self.kin.ik(pose, seed=choice.q_pregrasp)
        if not res.success or np.max(np.abs(res.q - choice.q_pregrasp)) >= max_jump:
            return None
        if self.checker is not None and not self.checker.is_valid(res.q):
            return None
        # the arm goes the last centimetres by IK along the line (manipulation's
        # move_eef_relative): a line that needs a joint flip fails there, after the planned move
        # (household: "the straight line needs a joint flip 83% along" on every candidate)
        line, why = straight_line(self.kin, res.q, offset, self.kin.max_velocity)
        if line is None:
            self.log.info("no straight approach from %.2f m behind the pregrasp: %s", distance,
                          why)
            return None
        return res.q, offset

    def object_centre(self, object_point, half_depth):
        """The object's centre (base_link, m): the surface point g moved by half_depth along the
        horizontal line of sight to it (from the head's pan axis, next to the camera)."""
        g = np.asarray(object_point, dtype=float)
        sight = g[:2] - self.head.pan_axis_xy
        sight /= max(np.linalg.norm(sight), 1e-9)
        return g + half_depth * np.r_[sight, 0.0]

    def handle_distance(self, pre, grasp, handle):
        """(closing, roots): m, the closest finger point to the handle's box among the points
        that move as the fingers close (more than `handle_root_motion` between the least and
        the most closed handle_closures) and among the roots by the palm that barely move;
        each over the fingers closing at the grasp (the dense closures) and open along the
        straight approach from the pregrasp."""
        roots = self.fingers.dense_motion <= self.config.handle_root_motion
        out = []
        for mask in (~roots, roots):
            if not mask.any():
                out.append(math.inf)
                continue
            d = float(np.min(handle.distance(self.fingers.swept(grasp, mask=mask))))
            for s in np.linspace(0.0, 1.0, self.config.path_checks + 2)[:-1]:
                pose = grasp.copy()
                pose[:3, 3] = (1 - s) * pre[:3, 3] + s * grasp[:3, 3]
                d = min(d, float(np.min(handle.distance(
                    self.fingers.swept(pose, (0.0,), mask=mask)))))
            out.append(d)
        return tuple(out)

    def fingers_in_body(self, pre, grasp, shape):
        """True when an open finger point (the least closed handle_closure) at the grasp or
        along the straight approach lies more than `body_tolerance` inside the measured body
        (its vertical cylinder from the bottom to the top): that finger lands on the object
        (a steep approach to a tall mug put finger 1 on its rim, 8 mm into the body, and the
        mug was not lifted) instead of closing around it."""
        tol = self.config.body_tolerance
        axis = np.asarray(shape.centre, float)[:2]
        for s in np.linspace(0.0, 1.0, self.config.path_checks + 2):
            pose = grasp.copy()
            pose[:3, 3] = (1 - s) * pre[:3, 3] + s * grasp[:3, 3]
            pts = self.fingers.swept(pose, (min(self.fingers.dense),))
            inside = ((np.hypot(*(pts[:, :2] - axis).T) < shape.radius - tol)
                      & (pts[:, 2] < shape.top - tol) & (pts[:, 2] > shape.bottom + tol))
            if inside.any():
                return True
        return False

    def handle_penalty(self, pre, grasp, handle):
        """Deviation units added for the handle: 0 when no closing finger point comes within
        `handle_clearance` of the handle's box and no root within `handle_root_clearance`;
        else `handle_deviation` (tried after every other candidate) plus one unit per
        `handle_root_step` that the roots come closer than `handle_root_spread`. A finger
        closing on the handle flings the mug, while a handle between the roots, in front of
        the palm, is only pushed by it and the fingers close on the body; among the fallbacks
        a handle far from the roots (at the finger tips) is held more often: a tall mug whose
        handle lay 0-1 cm from the roots was lifted in 8 of 46 hold trials, 4-5 cm in 15 of
        27, 5 cm or more in 11 of 16 (bench_grasp_hold, yaw 2.1, every qualifying candidate)."""
        cfg = self.config
        closing, roots = self.handle_distance(pre, grasp, handle)
        if closing >= cfg.handle_clearance and roots >= cfg.handle_root_clearance:
            return 0
        spread = 0 if cfg.handle_root_step <= 0.0 else \
            int(round(max(0.0, cfg.handle_root_spread - roots) / cfg.handle_root_step))
        return cfg.handle_deviation + spread

    def _placed_candidates(self, g, centre, half_depth, top, excluded, rejections, surface,
                           shape=None):
        """[(candidate, pregrasp pose, grasp pose)] of the candidates not excluded, not stopped
        by the table and (with a measured shape) not landing a finger on its body, sorted by
        deviation including the table-clearance lift and the handle penalty (cheap: no IK).
        Counts the others in rejections."""
        cfg = self.config
        handle = None if shape is None else shape.handle
        placed = []
        n_z = max(float(surface.normal[2]), 1e-3) if hasattr(surface, "normal") else 1.0
        # a handle behind the object keeps clear of the closing fingers: approaches along it
        extra = () if handle is None else [
            (handle.angle + d + math.pi) % (2 * math.pi) - math.pi for d in cfg.handle_yaws]
        for cand in self.candidates(g, surface, extra):
            if any(np.allclose(cand.approach, e, atol=1e-6) for e in excluded):
                rejections["excluded"] = rejections.get("excluded", 0) + 1
                continue
            pre = hand_pose(g, cand.yaw, cand.pitch, cand.roll)
            a = pre[:3, 2]
            grasp = pre.copy()
            pre[:3, 3] = centre - (half_depth + cfg.standoff) * a
            # wide objects: their near side must stay in front of the finger bases
            grasp[:3, 3] = centre - max(0.0, half_depth - cfg.max_grasp_depth) * a
            # low objects: raise the grasp until the fingers clear the table, as long as the
            # hand still closes below the object's top (height from g: the centre height)
            # (clearance along the plane's normal: a raise of h adds n_z h to it)
            lift = max(0.0, (cfg.table_clearance - min(self.fingers.clearance(pre, surface),
                                                       self.fingers.clearance(grasp, surface)))
                       / n_z)
            if grasp[2, 3] + lift > top - cfg.top_margin:
                rejections["fingers_hit_table"] = rejections.get("fingers_hit_table", 0) + 1
                continue
            pre[2, 3] += lift
            grasp[2, 3] += lift
            if cfg.lift_step > 0.0:
                # a raised grasp closes above the centre: a round object is squeezed out of it
                cand = replace(cand, deviation=cand.deviation + round(lift / cfg.lift_step))
            if cfg.side_raise_deviation > 0 and \
                    lift * math.sqrt(max(0.0, 1.0 - a[2] ** 2)) > \
                    cfg.max_side_raise * half_depth:
                # a near-horizontal hand raised far above a tall object's centre closes on its
                # upper part, which slips out or tips (a top-down one only moves back): after
                # every other candidate, the handle's fallbacks included
                rejections["raised_off_centre"] = rejections.get("raised_off_centre", 0) + 1
                cand = replace(cand, deviation=cand.deviation + cfg.side_raise_deviation)
            if shape is not None and self.fingers_in_body(pre, grasp, shape):
                rejections["fingers_on_object"] = rejections.get("fingers_on_object", 0) + 1
                continue
            penalty = 0 if handle is None or cfg.handle_deviation <= 0 else \
                self.handle_penalty(pre, grasp, handle)
            if penalty:
                # fingers closing on the handle fling the mug: tried after every other one
                rejections["near_handle"] = rejections.get("near_handle", 0) + 1
                cand = replace(cand, deviation=cand.deviation + penalty)
            placed.append((cand, pre, grasp))
        placed.sort(key=lambda item: item[0].deviation)     # stable: offsets' order kept
        return placed

    def _qualify(self, pre, grasp, pan, g, check_collision=True):
        """(reason, q_pre, q_grasp, tag, cos) of one placed candidate: reason "" when it
        qualifies (reach, tag view at the pregrasp and along the approach, and with
        check_collision the map), else the rejection's name (the other fields then None/-1)."""
        reach, why = self._reach(pre, grasp)
        if reach is None:
            return why, None, None, -1, -1.0
        q_pre, q_grasp, path = reach
        tag, cos = self.tag_visibility(q_pre, pan, g)
        if tag < 0:
            return "tag_not_visible", None, None, -1, -1.0
        # the servo needs the wrist in view all the way in, not only at the pregrasp
        along = [self.tag_visibility(qa, pan)[1] for qa in path[1:]]
        if min(along) < self.config.min_tag_cos:
            return "tag_lost_on_approach", None, None, -1, -1.0
        cos = min([cos] + along)
        if check_collision and self.checker is not None and not self.checker.is_valid(q_pre):
            return "collision", None, None, -1, -1.0
        return "", q_pre, q_grasp, tag, cos

    def count_qualifying(self, object_point, half_depth=0.03, surface=None, cap=None,
                         max_evaluated=None, deadline=None, shape=None):
        """(qualifying, evaluated, rejections) for the object point g (base_link, m): how many
        candidates pass every check of select except the map's collision check (the standing
        pose choice asks this for base poses the map was not made from), tried in select's
        order (by deviation). cap: stop once this many qualify; max_evaluated: stop after this
        many IK-checked candidates; deadline: a time.monotonic() value to stop at (None: no
        limit). shape: the measured ObjectShape in this base_link or None: its radius, top and
        body as in select, and a candidate whose fingers come near its handle does not count
        (a base pose from which the handle stays clear counts more). The map's voxels are not
        used; the head aimed as select aims it."""
        g = np.asarray(object_point, dtype=float).reshape(3)
        if not np.all(np.isfinite(g)):
            return 0, 0, {"not_finite": 1}
        cfg = self.config
        pan = self.head.pan_towards(g, cfg.head_pan_offset)
        surface = as_surface(cfg.table_height if surface is None else surface)
        measured = shape is not None and shape.measured
        if measured:
            half_depth = float(shape.radius)
        centre = self.object_centre(g, half_depth)
        top = 2.0 * g[2] - surface.height_at(g)
        if measured:
            top = max(top, float(shape.top))
        rejections = {}
        qualifying = evaluated = 0
        for cand, pre, grasp in self._placed_candidates(g, centre, half_depth, top, [],
                                                        rejections, surface,
                                                        shape if measured else None):
            if measured and shape.handle is not None and \
                    cand.deviation >= cfg.handle_deviation > 0:
                break                   # sorted: only near-handle candidates are left
            if (cap is not None and qualifying >= cap) or \
                    (max_evaluated is not None and evaluated >= max_evaluated) or \
                    (deadline is not None and time.monotonic() >= deadline):
                break
            evaluated += 1
            why = self._qualify(pre, grasp, pan, g, check_collision=False)[0]
            if why:
                rejections[why] = rejections.get(why, 0) + 1
            else:
                qualifying += 1
        return qualifying, evaluated, rejections

    # --- choice ----------------------------------------------------------------------------------
    def select(self, object_point, half_depth=0.03, head_pan=None, exclude=(), surface=None,
               shape=None, min_top=None):
        """Choose the pregrasp for the object point g (base_link, m); half_depth (m) moves the
        final grasp beyond g along the approach. head_pan: the pan the pipeline will use (None:
        head_pan_for(g)). exclude: (yaw offset, pitch, roll) triplets (rad) of candidates not to
        choose (tried already). surface: the support plane under the object (height_at,
        signed_distance; None: the prior table_height). shape: the measured ObjectShape or None
        (its radius replaces half_depth, its top raises the one from g, its handle is kept clear).
        min_top: m (base_link z) the object's top reaches at least, or None: the height of a
        measured point on it (the detector's g before the map's centre height replaced it; the
        map's top voxel only bounds the top from below by up to a voxel).
        Returns a PregraspChoice (never raises for unreachable objects)."""
        g = np.asarray(object_point, dtype=float).reshape(3)
        if not np.all(np.isfinite(g)):
            return PregraspChoice(NO_PREGRASP, "object point is not finite")
        cfg = self.config
        pan = self.head.pan_towards(g, cfg.head_pan_offset) if head_pan is None else head_pan
        surface = as_surface(cfg.table_height if surface is None else surface)
        measured = shape is not None and shape.measured
        if measured:
            half_depth = float(shape.radius)       # what the map shows, not the class's number
        family, _ = self.reference(g, surface)
        centre = self.object_centre(g, half_depth)
        # g is at the object's centre height: its top twice as far above the plane, or measured
        # (the map's top is its top voxel's lower face, up to a voxel low: never below g's)
        top = 2.0 * g[2] - surface.height_at(g)
        if measured:
            top = max(top, float(shape.top))
        if min_top is not None and np.isfinite(min_top):
            top = max(top, float(min_top))
        handle = shape.handle if measured else None
        rejections = {}
        evaluated = 0
        level, level_best = None, None
        excluded = [np.asarray(e, float) for e in exclude]
        for cand, pre, grasp in self._placed_candidates(g, centre, half_depth, top, excluded,
                                                        rejections, surface,
                                                        shape if measured else None):
            if level is not None and cand.deviation != level:
                if level_best is not None:
                    break
            level = cand.deviation
            evaluated += 1
            why, q_pre, q_grasp, tag, cos = self._qualify(pre, grasp, pan, g)
            if why:
                rejections[why] = rejections.get(why, 0) + 1
                continue
            clearance = min(np.min(q_pre - self.kin.lower), np.min(self.kin.upper - q_pre))
            score = cos + 0.5 * min(clearance, 1.0)
            if level_best is None or score > level_best[0]:
                rule = ("reference-" + family) if cand.is_reference else "candidate"
                level_best = (score, PregraspChoice(
                    SUCCESS, "", rule, cand, pre, grasp, q_pre, q_grasp, pan, tag, cos))
        if level_best is None:
            reasons = ", ".join("%s: %d" % kv for kv in sorted(rejections.items()))
            return PregraspChoice(NO_PREGRASP, "no pregrasp qualifies among %d candidates (%s)"
                                  % (evaluated, reasons), evaluated=evaluated,
                                  rejections=rejections, head_pan=pan)
        choice = level_best[1]
        choice.evaluated, choice.rejections = evaluated, rejections
        c = choice.candidate
        choice.message = ("%s: yaw %+.2f pitch %.2f roll %+.2f rad (deviation %d), tag %d (cos "
                          "%.2f), head pan %+.2f rad, %d candidates tried"
                          % (choice.rule, c.yaw, c.pitch, c.roll, c.deviation, choice.tag,
                             choice.tag_cos, pan, evaluated))
        if handle is not None and c.deviation >= cfg.handle_deviation > 0:
            choice.message += "; fingers near the handle (no candidate clears it)"
        return choice
