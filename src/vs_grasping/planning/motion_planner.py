"""ROS-free joint-space motion planning: OMPL RRT-Connect, path shortcutting, time parametrisation.

Joint values in rad, ordered j2s6s300_joint_1..6; times in s; velocities rad/s.

State space: OMPL RealVectorStateSpace(6). Revolute joints keep their URDF limits. Continuous
joints (j1, j4, j6) are bounded to [min(start, goal) - continuous_slack,
max(start, goal) + continuous_slack] (default slack pi/2), within the kinematics' nominal
+/-2 pi: the arm never winds up a continuous joint by more than needed. The goal's continuous
joints are first moved by whole turns to the turn nearest the start (same pose).

Validity: a custom OMPL MotionValidator checks every edge with `ArmCollisionChecker.edge_valid`
(configurations so close that no point of the arm moves more than the checker's `edge_step`, 2 cm,
between them, both ends included; see ArmCollisionChecker.edge_configs and edges_valid). The
start and the goal are checked before planning; RRT-Connect adds every other state through an
edge check, so the OMPL state validity checker accepts every state (no check is done twice).
After RRT-Connect, `simplify` shortens and smooths the path with batched edge checks (vertex
reduction, partial shortcuts, corner cutting; see there), then every edge of the result and the
sampled timed trajectory are checked; if that fails, the vertex-reduced path (all of its edges
checked whole) is tried, then RRT-Connect runs again: a path that fails is never executed.

Timing: the path is densified (<= `dense_step` rad per segment) and timed time-optimally
(`timing: time_optimal`, TOPP-RA through JointTrajectory.time_optimal) so that no joint exceeds
speed_scale x the Kinova limits (36 deg/s j1-j3, 48 deg/s j4-j6, from the URDF) nor the
acceleration that reaches that speed in `accel_time` s. `timing: trapezoid` (and the fallback
when TOPP-RA finds no parametrisation) is the older profile: trapezoidal along the path length,
the path parameter accelerating in `accel_time` s, the interpolated (cubic Hermite) velocity
sampled and time stretched uniformly where it would peak above a limit; it runs every joint
below its limit wherever another joint is the slowest, so it takes longer (about 1.2 x on the
pregrasp paths). Either way the sampled trajectory is collision-checked before it is returned.
"""
import importlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from vs_grasping.msg import PlanningStatus
from vs_grasping.planning.arm_motion import straight_line
from vs_grasping.robot.trajectory import JointTrajectory

SUCCESS = PlanningStatus.SUCCESS                  # PlanResult.code: vs_grasping/PlanningStatus
PLANNING_FAILED = PlanningStatus.PLANNING_FAILED
_SEEDED = False
TIMINGS = ("time_optimal", "trapezoid")


@dataclass
class PlannerConfig:
    """timeout: s of CPU time for RRT-Connect. range: RRT-Connect step, rad (0 = OMPL's default).
    continuous_slack: rad (see module doc). simplify_steps: partial-shortcut candidates per
    round (0 = vertex reduction only; see `simplify`). smooth_steps: corner-cutting passes.
    speed_scale: fraction of the
    joint speed limits. accel_time: s to reach full speed. dense_step: rad between timed points.
    timing: "time_optimal" (TOPP-RA) or "trapezoid" (see the module doc).
    attempts: RRT-Connect runs if the final check rejects a path. best_of: RRT-Connect runs
    whose checked paths are compared, the fastest trajectory kept (1 = the first; each run is
    a different random tree, and their simplified paths differ by up to 1.5 x in duration).
    seed: OMPL RNG seed.
    start_escape: rad, largest change per joint to a free configuration when the model calls the
    arm's start in collision (where the real arm stands: a stale voxel, a conservative shape);
    the plan starts with that short move (0: refuse such a start)."""
    timeout: float = 2.0
    range: float = 1.0
    continuous_slack: float = math.pi / 2
    simplify_steps: int = 10
    smooth_steps: int = 2
    speed_scale: float = 0.8
    accel_time: float = 0.5
    dense_step: float = 0.05
    attempts: int = 3
    best_of: int = 1
    seed: int = 1
    start_escape: float = 0.15
    timing: str = "time_optimal"

    def validate(self):
        if not 0.01 <= self.timeout <= 60.0:
            raise ValueError("planner timeout must be in [0.01, 60] s, got %r" % self.timeout)
        if not 0.0 <= self.range <= 3.0:
            raise ValueError("planner range must be in [0, 3] rad")
        if not 0.0 <= self.continuous_slack <= 2 * math.pi:
            raise ValueError("continuous_slack must be in [0, 2 pi] rad")
        if not 0.05 <= self.speed_scale <= 1.0:
            raise ValueError("speed_scale must be in [0.05, 1]")
        if not 0.0 < self.accel_time <= 5.0:
            raise ValueError("accel_time must be in (0, 5] s")
        if not 0.0 <= self.start_escape <= 0.5:
            raise ValueError("start_escape must be in [0, 0.5] rad, got %r" % self.start_escape)
        if not 0.005 <= self.dense_step <= 0.5:
            raise ValueError("dense_step must be in [0.005, 0.5] rad")
        if not (0 <= self.simplify_steps <= 1000 and 0 <= self.smooth_steps <= 20):
            raise ValueError("simplify_steps must be in [0, 1000], smooth_steps in [0, 20]")
        if not 1 <= self.attempts <= 20:
            raise ValueError("attempts must be in [1, 20]")
        if not 1 <= self.best_of <= 20:
            raise ValueError("best_of must be in [1, 20]")
        if self.timing not in TIMINGS:
            raise ValueError("timing must be one of %s, got %r" % (", ".join(TIMINGS),
                                                                   self.timing))
        return self


@dataclass
class PlanResult:
    """code SUCCESS or PLANNING_FAILED; message says why. path: (K, 6) waypoints (rad);
    trajectory: the timed JointTrajectory; planning_time: s of RRT-Connect; total_time: s of
    everything; checks: configurations collision-checked."""
    code: int
    message: str
    path: Optional[np.ndarray] = None
    trajectory: Optional[JointTrajectory] = None
    planning_time: float = 0.0
    total_time: float = 0.0
    checks: int = 0

    @property
    def success(self):
        return self.code == SUCCESS


def time_path(path, max_velocity, accel_time=0.5, dense_step=0.05):
    """JointTrajectory through the (K, n) waypoints, trapezoidal along the path, no joint above
    max_velocity (rad/s). Zero velocity at both ends."""
    path = np.asarray(path, float)
    dense = densify(path, dense_step)
    if len(dense) < 2:
        return JointTrajectory([0.0, 0.5], [path[0], path[0]])
    vmax = np.asarray(max_velocity, float)
    # Path parameter u in "seconds at full speed": du = time needed per segment at vmax.
    du = np.max(np.abs(np.diff(dense, axis=0)) / vmax, axis=1)
    u = np.concatenate([[0.0], np.cumsum(du)])
    total = u[-1]
    # Trapezoid: speed (du/dt) ramps 0 -> 1 over accel_time; a = 1 / accel_time.
    acc = 1.0 / accel_time
    u_ramp = 0.5 * acc * accel_time ** 2
    if 2 * u_ramp > total:                      # triangle profile
        t_peak = math.sqrt(total / acc)
        t_total = 2 * t_peak

        def t_of(x):
            return np.where(x <= total / 2, np.sqrt(2 * x / acc),
                            t_total - np.sqrt(np.maximum(2 * (total - x) / acc, 0.0)))

        def speed(x):
            return np.minimum(np.sqrt(2 * acc * x), np.sqrt(2 * acc * np.maximum(total - x, 0)))
    else:
        t_total = total + accel_time

        def t_of(x):
            return np.where(x < u_ramp, np.sqrt(2 * x / acc),
                            np.where(x <= total - u_ramp, accel_time + (x - u_ramp),
                                     t_total - np.sqrt(np.maximum(2 * (total - x) / acc, 0.0))))

        def speed(x):
            return np.minimum(1.0, np.minimum(np.sqrt(2 * acc * x),
                                              np.sqrt(2 * acc * np.maximum(total - x, 0))))
    times = t_of(u)
    times = np.maximum.accumulate(times)
    if np.any(np.diff(times) <= 0):
        for i in range(1, len(times)):          # strictly increasing
            if times[i] <= times[i - 1]:
                times[i] = times[i - 1] + 1e-4
    # Velocity: dq/du (central differences) x du/dt.
    dq_du = np.zeros_like(dense)
    with np.errstate(invalid="ignore", divide="ignore"):
        if len(dense) > 2:
            dq_du[1:-1] = (dense[2:] - dense[:-2]) / np.maximum(u[2:] - u[:-2], 1e-9)[:, None]
    vel = dq_du * speed(u)[:, None]
    vel[0] = vel[-1] = 0.0
    vel = np.clip(vel, -vmax, vmax)
    traj = JointTrajectory(times, dense, vel)
    # The cubic Hermite pieces can peak above their end velocities at corners: sample them and
    # stretch time uniformly if any joint would exceed its limit.
    peak = float(np.max(np.abs(sample_trajectory(traj, np.linspace(0.0, traj.duration,
                                                                     8 * len(times)))[1]) / vmax))
    if peak > 1.0:
        f = peak * 1.001
        traj = JointTrajectory(times * f, dense, vel / f)
    return traj


def densify(path, dense_step):
    """(K, n) waypoints -> the same polyline with no joint changing more than dense_step rad
    between consecutive points."""
    path = np.asarray(path, float)
    if len(path) < 2:
        return path
    steps = np.maximum(1, np.ceil(np.max(np.abs(np.diff(path, axis=0)), axis=1) / dense_step)
                       .astype(int))
    return np.concatenate([path[:1]] + [a + np.linspace(0, 1, n + 1)[1:, None] * (b - a)
                                        for a, b, n in zip(path[:-1], path[1:], steps)])


def time_path_optimal(path, max_velocity, accel_time=0.5, dense_step=0.05):
    """The time-optimal JointTrajectory (TOPP-RA) along the densified path within max_velocity
    (rad/s) and max_velocity / accel_time (rad/s^2), at rest at both ends; time_path's profile
    when TOPP-RA finds none."""
    dense = _dedupe(densify(path, dense_step))
    vmax = np.asarray(max_velocity, float)
    if len(dense) >= 2:
        traj = JointTrajectory.time_optimal(dense, vmax, vmax / accel_time)
        if traj is not None:
            return traj
    return time_path(path, max_velocity, accel_time, dense_step)


def sample_trajectory(traj, times):
    """Positions and velocities (M, J) of a JointTrajectory at the times (M,) s: the same cubic
    Hermite pieces and end holds as JointTrajectory.sample, for many times at once."""
    ts = np.asarray(times, dtype=float).reshape(-1)
    t, q, v = traj.times, traj.positions, traj.velocities
    if len(t) < 2:
        pairs = [traj.sample(x) for x in ts]
        return np.array([p for p, _ in pairs]), np.array([w for _, w in pairs])
    i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((ts - t[i])[:, None] / h)
    s2, s3 = s * s, s * s * s
    pos = ((2 * s3 - 3 * s2 + 1) * q[i] + (s3 - 2 * s2 + s) * h * v[i]
           + (-2 * s3 + 3 * s2) * q[i + 1] + (s3 - s2) * h * v[i + 1])
    vel = (((6 * s2 - 6 * s) / h) * q[i] + (3 * s2 - 4 * s + 1) * v[i]
           + ((-6 * s2 + 6 * s) / h) * q[i + 1] + (3 * s2 - 2 * s) * v[i + 1])
    before, after = ts <= t[0], ts >= t[-1]
    pos[before], pos[after] = q[0], q[-1]
    vel[before] = np.where((ts[before] < t[0])[:, None], 0.0, v[0])
    vel[after] = 0.0
    return pos, vel


def _dedupe(path, tol=1e-9):
    """path without consecutive duplicate waypoints."""
    keep = np.r_[True, np.max(np.abs(np.diff(path, axis=0)), axis=1) > tol]
    return path[keep]


class JointSpacePlanner:
    """RRT-Connect (OMPL) for the arm in joint space.

    kinematics: ArmKinematics of the arm (limits, continuous mask, speed limits).
    checker: ArmCollisionChecker (its current obstacles are used). config: PlannerConfig.
    """

    def __init__(self, kinematics, checker, config=None, logger=None):
        import ompl.util as ou
        self.config = (config or PlannerConfig()).validate()
        if self.config.timing == "time_optimal":
            importlib.import_module("toppra")     # here, or the first plan pays its ~0.5 s
        self.log = logger or logging.getLogger(__name__)
        self.kin = kinematics
        self.checker = checker
        self._plans = 0
        self.last_simplify_time = 0.0
        global _SEEDED
        ou.setLogLevel(ou.LogLevel.LOG_WARN)
        if not _SEEDED and hasattr(ou, "RNG"):
            ou.RNG.setSeed(self.config.seed)   # OMPL seeds once per process
            _SEEDED = True

    def _bounds(self, q0, q1):
        cfg = self.config
        lo = self.kin.lower.copy()
        hi = self.kin.upper.copy()
        cont = self.kin.continuous
        lo[cont] = np.maximum(lo[cont], np.minimum(q0, q1)[cont] - cfg.continuous_slack)
        hi[cont] = np.minimum(hi[cont], np.maximum(q0, q1)[cont] + cfg.continuous_slack)
        return lo, hi

    def unwrap_goal(self, q_start, q_goal):
        """q_goal with continuous joints moved by whole turns to the turn nearest q_start."""
        q = np.array(q_goal, float)
        cont = self.kin.continuous
        q[cont] = q[cont] + 2 * math.pi * np.round((q_start[cont] - q[cont]) / (2 * math.pi))
        # stay within the nominal range
        for i in np.nonzero(cont)[0]:
            while q[i] > self.kin.upper[i]:
                q[i] -= 2 * math.pi
            while q[i] < self.kin.lower[i]:
                q[i] += 2 * math.pi
        return q

    def plan(self, q_start, q_goal, timeout=None):
        """Plan q_start -> q_goal (rad). Returns a PlanResult (never raises for infeasible
        problems)."""
        import ompl.base as ob
        import ompl.geometric as og
        cfg = self.config
        t_begin = time.perf_counter()
        checks0 = self.checker.n_checks
        self._plans += 1
        q_start = np.asarray(q_start, float)
        q_goal = self.unwrap_goal(q_start, q_goal)
        n = len(q_start)

        def fail(msg, t_plan=0.0):
            return PlanResult(PLANNING_FAILED, msg, planning_time=t_plan,
                              total_time=time.perf_counter() - t_begin,
                              checks=self.checker.n_checks - checks0)

        if not self.kin.within_limits(q_goal):
            return fail("goal outside the joint limits")
        if not self.checker.is_valid(q_start):
            q_free = self.free_start(q_start)
            if q_free is None:
                return fail("start configuration is in collision (no free configuration within "
                            "%.2f rad)" % cfg.start_escape)
            return self._plan_from_escape(q_start, q_free, q_goal, timeout, t_begin, checks0)
        if not self.checker.is_valid(q_goal):
            return fail("goal configuration is in collision")
        if self.checker.edge_valid(q_start, q_goal):
            path = np.array([q_start, q_goal])
            return self._finish(path, 0.0, t_begin, checks0, "direct joint-space line is free")

        lo, hi = self._bounds(q_start, q_goal)
        if np.any(q_start < lo - 1e-9) or np.any(q_start > hi + 1e-9):
            return fail("start configuration outside the joint limits")
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i in range(n):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(hi[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        si = ss.getSpaceInformation()
        checker = self.checker

        def state_valid(s):
            # RRT-Connect adds a state to a tree only through checkMotion, which checks both
            # ends of the edge; start and goal were checked above. A separate state check would
            # only repeat the edge check's end (one more call per extension).
            return True

        class EdgeValidator(ob.MotionValidator):
            def checkMotion(self, s1, s2, *args):
                a = np.array([s1[i] for i in range(n)])
                b = np.array([s2[i] for i in range(n)])
                return checker.edge_valid(a, b)

        ss.setStateValidityChecker(state_valid)
        validator = EdgeValidator(si)
        si.setMotionValidator(validator)
        si.setStateValidityCheckingResolution(0.01)   # unused: EdgeValidator checks edges
        start, goal = space.allocState(), space.allocState()
        for i in range(n):
            start[i], goal[i] = float(q_start[i]), float(q_goal[i])
        ss.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        if cfg.range > 0:
            planner.setRange(cfg.range)
        ss.setPlanner(planner)
        t_plan = 0.0
        timeout = cfg.timeout if timeout is None else timeout
        found, rejected = [], 0          # checked results; runs whose path failed the checks
        for attempt in range(cfg.attempts + cfg.best_of - 1):
            remaining = timeout - t_plan
            if remaining <= 0 or rejected >= cfg.attempts or len(found) >= cfg.best_of:
                break
            # The budget is this thread's CPU time (RRT-Connect and its Python checks run in
            # it), not the wall clock: a loaded machine gets the same search, only later.
            t0 = time.thread_time()
            status = ss.solve(ob.PlannerTerminationCondition(
                lambda: time.thread_time() - t0 >= remaining))
            t_plan += time.thread_time() - t0
            if not ss.haveExactSolutionPath():
                if found:                 # out of time for another run: the best so far
                    break
                return fail("RRT-Connect found no path within %.2f s (%s)" % (timeout, status),
                            t_plan)
            t0 = time.perf_counter()
            path_g = ss.getSolutionPath()
            path = np.array([[path_g.getState(k)[i] for i in range(n)]
                             for k in range(path_g.getStateCount())])
            path, fallback = self.simplify(path, np.random.default_rng([cfg.seed, self._plans,
                                                                         attempt]))
            self.last_simplify_time = time.perf_counter() - t0
            # The simplified path, else the vertex-reduced one (fewer, straighter edges): the
            # first whose every edge and timed trajectory pass the final checks is executed.
            last = None
            for k, cand in enumerate((path, fallback)[:1 if fallback is path else 2]):
                if not checker.path_valid(cand):
                    self.log.debug("candidate path %d failed the final edge check" % k)
                    continue
                last = self._finish(cand, t_plan, t_begin, checks0,
                                    "RRT-Connect path, %d waypoints after simplification"
                                    % len(cand))
                if last.success:
                    found.append(last)
                    break
            else:
                rejected += 1
                self.log.warning("planned path failed the final %s check; replanning"
                                 % ("edge" if last is None else "trajectory"))
            ss.clear()
        if found:
            best = min(found, key=lambda r: r.trajectory.duration)
            if len(found) > 1:
                best.message += " (the fastest of %d runs: %.2f s; slowest %.2f s)" % (
                    len(found), best.trajectory.duration,
                    max(r.trajectory.duration for r in found))
            best.planning_time = t_plan
            best.total_time = time.perf_counter() - t_begin
            best.checks = self.checker.n_checks - checks0
            return best
        return fail("no path passed the final collision check after %d attempts" % cfg.attempts,
                    t_plan)

    # --- simplification -----------------------------------------------------------------------
    def _edges_valid(self, starts, ends):
        """(M,) bool: which edges are free (one batched call when the checker offers it)."""
        starts, ends = np.broadcast_arrays(np.atleast_2d(starts), np.atleast_2d(ends))
        batch = getattr(self.checker, "edges_valid", None)
        if batch is not None:
            return np.asarray(batch(starts, ends), dtype=bool)
        return np.array([self.checker.edge_valid(a, b) for a, b in zip(starts, ends)], bool)

    def simplify(self, path, rng):
        """Shorten and smooth a collision-free (K, 6) path with batched edge checks. Returns
        (path, fallback): `fallback` is the path after stage 1 only, every edge of which has
        been checked whole; `path`'s new edges are checked, the pieces of old edges they leave
        are not (the caller checks the whole result and falls back when it fails).
        1. vertex reduction (greedy: the farthest vertex with a free edge, see _reduce_vertices);
        2. `simplify_steps` partial shortcuts per round (random pairs of points on the path;
           the best free, non-overlapping ones spliced in), 2 rounds, then 1. again;
        3. `smooth_steps` corner-cutting passes (Chaikin: each corner replaced by the points at
           1/4 of its two edges where the edge between them is free)."""
        cfg = self.config
        path = self._reduce_vertices(np.asarray(path, float))
        fallback = path
        if cfg.simplify_steps > 0 and len(path) > 2:
            for _ in range(2):
                path = self._partial_shortcuts(path, rng, cfg.simplify_steps)
            path = self._reduce_vertices(path)
        for _ in range(cfg.smooth_steps):
            if len(path) <= 2:
                break
            path = self._cut_corners(path)
        return path, fallback

    def _reduce_vertices(self, path):
        """Greedy vertex reduction: from the start, jump to the farthest vertex the straight
        edge reaches freely (all candidates of a jump checked in one batch), and so on."""
        k = len(path)
        chain = [0]
        while chain[-1] < k - 2:
            i = chain[-1]
            cand = np.arange(k - 1, i + 1, -1)
            free = self._edges_valid(np.broadcast_to(path[i], (len(cand), path.shape[1])),
                                     path[cand])
            chain.append(int(cand[free][0]) if free.any() else i + 1)
        if chain[-1] != k - 1:
            chain.append(k - 1)
        return path[chain]

    def _partial_shortcuts(self, path, rng, tries):
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        if cum[-1] <= 0:
            return path

        def point(u):
            e = min(int(np.searchsorted(cum, u, side="right")) - 1, len(seg) - 1)
            f = (u - cum[e]) / seg[e] if seg[e] > 0 else 0.0
            return e, path[e] + f * (path[e + 1] - path[e])

        cands = []
        for _ in range(tries):
            u1, u2 = np.sort(rng.uniform(0.0, cum[-1], 2))
            (e1, p1), (e2, p2) = point(u1), point(u2)
            if e1 == e2:
                continue                      # same edge: nothing to cut
            saving = (u2 - u1) - float(np.linalg.norm(p2 - p1))
            if saving > 1e-6:
                cands.append((saving, e1, p1, e2, p2))
        if not cands:
            return path
        free = self._edges_valid(np.array([c[2] for c in cands]), np.array([c[4] for c in cands]))
        taken = []
        for c, ok in sorted(zip(cands, free), key=lambda x: -x[0][0]):
            if ok and all(c[3] < t[1] or c[1] > t[3] for t in taken):
                taken.append(c)
        if not taken:
            return path
        out, e = [path[0]], 0
        for _, e1, p1, e2, p2 in sorted(taken, key=lambda c: c[1]):
            out.extend(path[e + 1:e1 + 1])
            out.extend([p1, p2])
            e = e2
        out.extend(path[e + 1:])
        return _dedupe(np.array(out))

    def _cut_corners(self, path):
        a, v, b = path[:-2], path[1:-1], path[2:]
        c1, c2 = v + 0.25 * (a - v), v + 0.25 * (b - v)
        free = self._edges_valid(c1, c2)
        if not free.any():
            return path
        out = [path[0]]
        for k in range(len(v)):
            out.extend([c1[k], c2[k]] if free[k] else [v[k]])
        out.append(path[-1])
        return _dedupe(np.array(out))

    def free_start(self, q_start, samples=64):
        """The free configuration nearest q_start (max joint change, rad) among random ones in
        growing boxes up to start_escape around it, or None (deterministic per start)."""
        cfg = self.config
        if cfg.start_escape <= 0.0:
            return None
        rng = np.random.default_rng([cfg.seed, 7])
        for radius in np.linspace(0.0, cfg.start_escape, 4)[1:]:
            q = q_start + rng.uniform(-radius, radius, (samples, len(q_start)))
            q = q[[self.kin.within_limits(c) for c in q]]
            if not len(q):
                continue
            free = q[np.asarray(self.checker.valid_batch(q), bool)]
            if len(free):
                return free[np.argmin(np.max(np.abs(free - q_start), axis=1))]
        return None

    def _plan_from_escape(self, q_start, q_free, q_goal, timeout, t_begin, checks0):
        """Plan from q_free and prepend the short move q_start -> q_free, which is the one part
        of the trajectory not collision-checked (the model says the arm is already in
        collision there)."""
        res = self.plan(q_free, q_goal, timeout)
        if not res.success:
            return res
        path = np.vstack([q_start, res.path])
        traj = self._time(path)
        step = float(np.max(np.abs(q_free - q_start)))
        return PlanResult(SUCCESS, "start in collision: left it by %.3f rad first; %s"
                          % (step, res.message), path=path, trajectory=traj,
                          planning_time=res.planning_time,
                          total_time=time.perf_counter() - t_begin,
                          checks=self.checker.n_checks - checks0)

    def continue_straight(self, result, offset, steps_per_cm=1.0):
        """The successful plan `result` followed at once by the straight line that translates the
        kinematics' tip by `offset` (3,) m in its root frame, orientation kept, planned now
        (arm_motion.straight_line: IK at one point per cm, each seeded by the previous, from the
        plan's goal, timed time-optimally within the plan's speed and acceleration limits). One
        trajectory: the plan's, then the line's from the instant the arm comes to rest at the
        plan's goal (the same motions as two goals, without the wait, the settle and the IK
        between them). The line's edges are collision-checked as a path's. A PlanResult whose
        trajectory ends at the line's end, or PLANNING_FAILED saying why (no IK or a joint flip
        along the line, the line in collision; the caller then moves the line on its own).
        (Re-timing path and line as one spline without the stop is slower: at the corner
        between them TOPP-RA slows to ~0.04 rad/s anyway, and the spline rings around it.)"""
        t_begin = time.perf_counter()
        cfg = self.config
        vmax = self.kin.max_velocity * cfg.speed_scale
        line, why = straight_line(self.kin, result.trajectory.goal, offset, vmax, steps_per_cm,
                                  vmax / cfg.accel_time)
        if line is None:
            return PlanResult(PLANNING_FAILED, "straight line: %s" % why,
                              planning_time=result.planning_time)
        checks0 = self.checker.n_checks
        if not self.checker.path_valid(line.positions):
            return PlanResult(PLANNING_FAILED, "straight line: in collision",
                              planning_time=result.planning_time)
        first = result.trajectory
        traj = JointTrajectory(np.r_[first.times, first.duration + line.times[1:]],
                               np.vstack([first.positions, line.positions[1:]]),
                               np.vstack([first.velocities, line.velocities[1:]]))
        return PlanResult(SUCCESS, "%s, then %d cm straight (%.2f s)" % (
            result.message, round(100 * float(np.linalg.norm(offset))), line.duration),
            path=np.vstack([result.path, line.positions[1:]]), trajectory=traj,
            planning_time=result.planning_time,
            total_time=result.total_time + time.perf_counter() - t_begin,
            checks=result.checks + self.checker.n_checks - checks0)

    def _timings(self):
        """The configured timing first; the trapezoid after it (its cubic pieces stay closer to
        the checked polyline than TOPP-RA's spline through the dense points)."""
        return (time_path_optimal, time_path) if self.config.timing == "time_optimal" \
            else (time_path,)

    def _time(self, path):
        cfg = self.config
        return self._timings()[0](path, self.kin.max_velocity * cfg.speed_scale,
                                  cfg.accel_time, cfg.dense_step)

    def _finish(self, path, t_plan, t_begin, checks0, message):
        cfg = self.config
        # 4 samples per dense_step of the path (the checker's cost is per configuration; a
        # time-optimal trajectory has a point every 20 ms, several per dense step)
        n_samples = 4 * len(densify(path, cfg.dense_step))
        for timing in self._timings():
            traj = timing(path, self.kin.max_velocity * cfg.speed_scale, cfg.accel_time,
                          cfg.dense_step)
            # The timed points lie on the checked path; the curve between them may cut
            # corners by a hair: check the trajectory sampled densely too.
            samples = sample_trajectory(traj, np.linspace(0.0, traj.duration, n_samples))[0]
            if np.all(self.checker.valid_batch(samples)):
                break
        else:
            return PlanResult(PLANNING_FAILED, "timed trajectory left the checked path",
                              path=path, planning_time=t_plan)
        return PlanResult(SUCCESS, message, path=path, trajectory=traj, planning_time=t_plan,
                          total_time=time.perf_counter() - t_begin,
                          checks=self.checker.n_checks - checks0)
