"""ROS-free choice of where the mobile base should stand to grasp an object (issue 19).

The arm reaches a patch of the table from one standing point (the benchmark's 25 x 20 cm grid);
an object beside it is out of reach, and one close to the table's near edge brings the wrist so
near the head that its tags leave the camera's view. This module picks a standing pose from
which the pregrasp choice has the most qualifying candidates for the object.

Frames and units: everything in the CURRENT base_link (x forward, z up, the floor at z = 0), m,
rad, s. A standing pose is parallel to the perceived table's near edge: its x axis perpendicular
to the edge, pointing into the table; base_link's origin `standoff` m from the edge's line,
slid `lateral` m along it from the foot of the current base_link origin on that line (positive
lateral: towards the edge's end, i.e. to the robot's left for an edge from right to left).
The candidates' standoffs and slides lie on steps through the ones that put the object at
`sweet_spot` (and through the current standoff and slide), inside their ranges and max_move.
The current pose is always a candidate too (whether or not it is parallel to the edge).

For each pose the object point g and the support plane are transformed into that pose's
base_link and an injected `count_qualifying(object_point, plane) -> int` says how many pregrasp
candidates qualify there (the pipeline passes PregraspSelector.count_qualifying: every check of
the pregrasp choice except the map's collision check, as the map was made from the current
pose; capped at StandingPoseParams.candidates_cap). The pose with the most wins, ties to the
smallest move (translation, then turn); moving must gain at least min_gain over here, else STAY.

Evaluation order and budget (a count costs ~0.05-0.7 s of IK on this machine: little for a
pose that reaches the cap early, the most for one where nothing qualifies): the current pose
first (at the cap: STAY at once); then the poses by how close they bring the object to
`sweet_spot` (where the object is best placed relative to base_link: the middle of the reachable
grid), so a good pose is usually found in the first few; once a pose reaches the cap only poses
with a smaller move are still counted (they could tie with it), and counting stops after
`max_poses` poses or `time_budget` s of the choosing thread's CPU time (the pose being counted
finishes; CPU time as the IK and RRT-Connect budgets: a loaded machine takes longer but gives
the same answer).
"""
import math
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from vs_grasping.planning.pregrasp import Plane

SUCCESS = 0           # ChooseStandingPose.srv's codes (test_standing_pose checks they agree)
STAY = 1
NO_SURFACE = -1
NO_POSE = -2
INVALID_REQUEST = -3

NEAR_HERE = (0.05, 0.1)   # m, rad: a pose this close to the current one is the same failure
                          # when no pregrasp qualified here with the map (here_failed)
BASE_FOOTPRINT_RADIUS = 0.25
"""m, the MBot base's collision cylinder (urdf/mbot_kinova.urdf.xacro: radius 0.25 about
base_link's z axis); the torso box above it (x -0.15..0.11, y +-0.15) and the arm's mount (x 0.06,
y -0.15) lie inside that circle, and the arm rests tucked over the base while the base moves."""


@dataclass
class StandingPoseParams:
    """Settings of the standing-pose choice (config/planning.yaml, standing_pose section).

    standoff_min / standoff_max / standoff_step: m, base_link origin's distance from the table's
      near edge line, the candidates' range and step (the current standoff is tried as well when
      inside the range). standoff_min >= footprint_radius + footprint_margin.
    footprint_radius: m, the base's footprint radius about base_link's origin; footprint_margin:
      m, kept free between it and the table edge.
    lateral_range / lateral_step: m, slides along the edge, -range..+range from the current foot.
    max_move: m, the largest translation of base_link considered.
    min_gain: qualifying candidates a move must add to the count here (else STAY).
    candidates_cap: qualifying candidates counted per pose at most (a pose with this many is as
      good as any: the count stops there); candidates_max: candidates IK-checked per pose at most
      (by deviation from the reference rule: the ones the pregrasp choice prefers).
    sweet_spot: m, base_link (x, y) where the object is best placed: poses that bring it closer
      are counted first.
    max_poses: poses counted at most, the current one included; time_budget: s of the choosing
      thread's CPU time, no new pose is counted after it.
    """
    standoff_min: float = 0.30
    standoff_max: float = 0.60
    standoff_step: float = 0.10
    footprint_radius: float = BASE_FOOTPRINT_RADIUS
    footprint_margin: float = 0.05
    lateral_range: float = 0.50
    lateral_step: float = 0.10
    max_move: float = 0.70
    min_gain: int = 2
    candidates_cap: int = 5
    candidates_max: int = 40
    sweet_spot: Sequence[float] = (0.60, -0.10)
    max_poses: int = 30
    time_budget: float = 3.0

    def validate(self):
        def need(ok, what):
            if not ok:
                raise ValueError("standing_pose/" + what)
        need(0.0 < self.footprint_radius <= 1.5,
             "footprint_radius must be in (0, 1.5] m, got %r" % self.footprint_radius)
        need(0.0 <= self.footprint_margin <= 0.5,
             "footprint_margin must be in [0, 0.5] m, got %r" % self.footprint_margin)
        need(self.standoff_min >= self.footprint_radius + self.footprint_margin - 1e-9,
             "standoff_min %.3f m is inside the base's footprint (radius %.3f m + margin %.3f m)"
             % (self.standoff_min, self.footprint_radius, self.footprint_margin))
        need(self.standoff_min <= self.standoff_max <= 2.0,
             "standoff_max must be in [standoff_min, 2] m, got %r" % self.standoff_max)
        need(0.01 <= self.standoff_step <= 1.0,
             "standoff_step must be in [0.01, 1] m, got %r" % self.standoff_step)
        need(0.0 <= self.lateral_range <= 2.0,
             "lateral_range must be in [0, 2] m, got %r" % self.lateral_range)
        need(0.01 <= self.lateral_step <= 1.0,
             "lateral_step must be in [0.01, 1] m, got %r" % self.lateral_step)
        need(0.0 < self.max_move <= 3.0, "max_move must be in (0, 3] m, got %r" % self.max_move)
        need(isinstance(self.min_gain, int) and 1 <= self.min_gain <= 1000,
             "min_gain must be an integer in [1, 1000], got %r" % self.min_gain)
        need(isinstance(self.candidates_cap, int) and 1 <= self.candidates_cap <= 1000,
             "candidates_cap must be an integer in [1, 1000], got %r" % self.candidates_cap)
        need(isinstance(self.candidates_max, int) and
             self.candidates_cap <= self.candidates_max <= 10000,
             "candidates_max must be an integer in [candidates_cap, 10000], got %r"
             % self.candidates_max)
        need(len(self.sweet_spot) == 2 and all(math.isfinite(float(v)) for v in self.sweet_spot),
             "sweet_spot must be [x, y] in m, got %r" % (self.sweet_spot,))
        need(isinstance(self.max_poses, int) and 1 <= self.max_poses <= 1000,
             "max_poses must be an integer in [1, 1000], got %r" % self.max_poses)
        need(0.0 < self.time_budget <= 60.0,
             "time_budget must be in (0, 60] s, got %r" % self.time_budget)
        return self


@dataclass
class StandingPose:
    """A candidate pose of base_link in the current base_link: x, y (m), yaw (rad); standoff
    (m from the edge line) and lateral (m along it) as generated (NaN for the current pose);
    count: qualifying candidates there (None until counted)."""
    x: float
    y: float
    yaw: float
    standoff: float = float("nan")
    lateral: float = float("nan")
    count: Optional[int] = None

    @property
    def move(self) -> float:
        """m, the translation from the current base_link."""
        return math.hypot(self.x, self.y)

    def matrix(self) -> np.ndarray:
        """4x4 pose of this base_link in the current one."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        t = np.eye(4)
        t[:2, :2] = [[c, -s], [s, c]]
        t[:2, 3] = self.x, self.y
        return t


@dataclass
class StandingPoseChoice:
    """The answer: code (SUCCESS, STAY, NO_SURFACE, NO_POSE, INVALID_REQUEST), message (human),
    goal (x, y m, yaw rad: where base_link should go, in the current base_link; zeros unless
    SUCCESS), count_here / count_there (qualifying candidates, capped), evaluated (the poses
    counted, the current one first), planning_time (s wall)."""
    code: int
    message: str
    goal: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    count_here: int = 0
    count_there: int = 0
    evaluated: List[StandingPose] = field(default_factory=list)
    planning_time: float = 0.0

    @property
    def poses_evaluated(self) -> int:
        return len(self.evaluated)


def edge_frame(edge_start, edge_end):
    """(foot (2,), along (2,), inward (2,)) of the table's near edge in base_link: the foot of
    base_link's origin on the edge's line, the unit direction start -> end, and the unit normal
    pointing from the robot into the table. ValueError for a degenerate edge or one through
    the robot."""
    a = np.asarray(edge_start, float).reshape(-1)[:2]
    b = np.asarray(edge_end, float).reshape(-1)[:2]
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("table edge is not finite")
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 0.05:
        raise ValueError("table edge is %.3f m long (under 5 cm)" % length)
    along = d / length
    foot = a - (a @ along) * along               # the closest point of the line to the origin
    inward = np.array([-along[1], along[0]])
    if foot @ inward < 0.0:
        inward = -inward
    if abs(foot @ inward) < 1e-3:
        raise ValueError("table edge passes through base_link's origin")
    return foot, along, inward


def transform_plane(plane, pose: StandingPose):
    """The support plane (normal, offset in the current base_link) in `pose`'s base_link."""
    t = pose.matrix()
    n = np.asarray(plane.normal, float)
    return Plane(t[:3, :3].T @ n, float(plane.offset - n @ t[:3, 3]))


def transform_point(point, pose: StandingPose):
    """A point of the current base_link (3,) in `pose`'s base_link."""
    t = pose.matrix()
    return t[:3, :3].T @ (np.asarray(point, float) - t[:3, 3])


def transform_shape(shape, pose: StandingPose):
    """A measured planning.object_shape.ObjectShape (current base_link) in `pose`'s base_link:
    its axis and handle box moved and turned with the base (a planar move: heights stay)."""
    from dataclasses import replace
    if shape is None:
        return None
    t = pose.matrix()
    rot = t[:3, :3].T
    handle = shape.handle
    if handle is not None:
        handle = replace(handle, direction=rot @ np.asarray(handle.direction, float),
                         centre=transform_point(handle.centre, pose))
    return replace(shape, centre=transform_point(shape.centre, pose), handle=handle)


def _steps(lo, hi, step):
    n = int(math.floor((hi - lo) / step + 1e-9))
    return [lo + i * step for i in range(n + 1)]


def _around(centre, lo, hi, step, extras):
    """Values centre + k step inside [lo, hi] (centre clipped into it first), plus the
    `extras` inside it that are not there already."""
    c = min(max(centre, lo), hi)
    out = [c + k * step for k in range(-int((c - lo) / step + 1e-9),
                                       int((hi - c) / step + 1e-9) + 1)]
    for extra in extras:
        if lo - 1e-9 <= extra <= hi + 1e-9 and all(abs(v - extra) > 1e-3 for v in out):
            out.append(extra)
    return out


def candidate_poses(params: StandingPoseParams, edge_start, edge_end,
                    object_point=None) -> List[StandingPose]:
    """The standing poses parallel to the edge within max_move (the current pose not among
    them), in no particular order: standoffs in [standoff_min, standoff_max] and slides in
    +-lateral_range (m, from the current foot), on steps through the standoff and slide that
    put object_point (when given) at sweet_spot, plus the current standoff and slide and the
    standoff range's ends (the closest the footprint allows).
    ValueError for an unusable edge."""
    foot, along, inward = edge_frame(edge_start, edge_end)
    side = np.array([-inward[1], inward[0]])      # a pose's y axis
    standoff_now = float(foot @ inward)           # > 0: the edge is in front of the robot
    sweet = np.asarray(params.sweet_spot, float)
    if object_point is None:
        ideal_standoff, ideal_lateral = params.standoff_min, 0.0
    else:
        rel = np.asarray(object_point, float)[:2] - foot
        ideal_standoff = float(sweet[0] - rel @ inward)
        ideal_lateral = float((rel @ side - sweet[1]) / (along @ side))
    standoffs = _around(ideal_standoff, params.standoff_min, params.standoff_max,
                        params.standoff_step,
                        (standoff_now, params.standoff_min, params.standoff_max))
    laterals = _around(ideal_lateral, -params.lateral_range, params.lateral_range,
                       params.lateral_step, (0.0,))
    yaw = math.atan2(inward[1], inward[0])
    out = []
    for s in standoffs:
        for lat in laterals:
            xy = foot - s * inward + lat * along
            pose = StandingPose(float(xy[0]), float(xy[1]), yaw, s, lat)
            if pose.move <= params.max_move + 1e-9:
                out.append(pose)
    return out


def choose_standing_pose(object_point, plane, edge_start, edge_end,
                         count_qualifying: Callable[..., int],
                         params: StandingPoseParams = None, clock=time.thread_time,
                         shape=None, here_failed=False):
    """Choose the standing pose (see the module docstring). object_point: g (3,) m, current
    base_link; plane: the support plane (normal, offset: e.g. mapping.support_surface.
    SupportSurface) in it; edge_start / edge_end: the table's near edge (its end points, m);
    count_qualifying(object point, plane) -> qualifying candidates, both in a pose's base_link
    (with `shape`: count_qualifying(object point, plane, shape), the shape in that base_link
    too, so that a pose from which the fingers clear a measured handle counts more);
    clock: s, what time_budget is measured in (the thread's CPU time); shape: the measured
    ObjectShape (current base_link) or None; here_failed: the caller found no pregrasp here
    with the map (the count here is the map-free one, so it overstates here): staying is no
    answer, the pose with the most candidates elsewhere is chosen when it has min_gain of them.
    Returns a StandingPoseChoice (never raises for bad input); its planning_time is wall time."""
    p = (params or StandingPoseParams()).validate()
    t0, wall0 = clock(), time.monotonic()
    g = np.asarray(object_point, float).reshape(-1)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        return StandingPoseChoice(INVALID_REQUEST, "object point is not a finite (x, y, z)")
    if plane is None or not hasattr(plane, "normal"):
        return StandingPoseChoice(NO_SURFACE, "no support plane under the object")
    try:
        poses = candidate_poses(p, edge_start, edge_end, g)
    except ValueError as e:
        return StandingPoseChoice(NO_SURFACE, "no usable table edge: %s" % e)

    def count(pose):
        args = (transform_point(g, pose), transform_plane(plane, pose))
        if shape is not None:
            args += (transform_shape(shape, pose),)
        pose.count = min(int(count_qualifying(*args)), p.candidates_cap)
        return pose.count

    here = StandingPose(0.0, 0.0, 0.0)
    evaluated = [here]
    count(here)
    best = None if here_failed else here
    sweet = np.asarray(p.sweet_spot, float)
    poses.sort(key=lambda q: (float(np.linalg.norm(transform_point(g, q)[:2] - sweet)), q.move))
    stopped = ""
    for pose in poses:
        if here_failed and pose.move < NEAR_HERE[0] and abs(pose.yaw) < NEAR_HERE[1]:
            continue                      # where the map already ruled every candidate out
        if best is not None and best.count >= p.candidates_cap and \
                pose.move >= best.move - 1e-9:
            continue                      # at best a tie with a larger move
        if len(evaluated) >= p.max_poses:
            stopped = "; stopped at max_poses %d" % p.max_poses
            break
        if clock() - t0 > p.time_budget:
            stopped = "; stopped at the time budget %.1f s CPU" % p.time_budget
            break
        evaluated.append(pose)
        count(pose)
        if best is None or pose.count > best.count or (
                pose.count == best.count and
                (pose.move, abs(pose.yaw)) < (best.move, abs(best.yaw))):
            best = pose
    elapsed = time.monotonic() - wall0
    summary = "%d poses counted in %.2f s (%.2f s CPU)%s" % (len(evaluated), elapsed,
                                                            clock() - t0, stopped)
    result = dict(count_here=here.count, evaluated=evaluated, planning_time=elapsed)
    if best is None:                      # here_failed and no other pose counted
        best = here
    if best.count == 0 or (here_failed and best is here):
        return StandingPoseChoice(NO_POSE, "no standing pose gives a qualifying pregrasp "
                                  "candidate (%s)" % summary, **result)
    if here_failed and best.count < p.min_gain:
        return StandingPoseChoice(STAY, "staying: no pregrasp here with the map, and the best "
                                  "other pose gives %d (min_gain %d; %s)"
                                  % (best.count, p.min_gain, summary),
                                  count_there=here.count, **result)
    if not here_failed and (best is here or best.count < here.count + p.min_gain):
        return StandingPoseChoice(STAY, "staying: %d qualifying candidates here, the best pose "
                                  "gives %d (min_gain %d; %s)" % (here.count, best.count,
                                                                  p.min_gain, summary),
                                  count_there=here.count, **result)
    return StandingPoseChoice(
        SUCCESS, "move base_link by (%+.2f, %+.2f) m, yaw %+.2f rad (standoff %.2f m from the "
        "table edge, %+.2f m along it): %d qualifying candidates there, %d here (%s)"
        % (best.x, best.y, best.yaw, best.standoff, best.lateral, best.count, here.count,
           summary), goal=(best.x, best.y, best.yaw), count_there=best.count, **result)
