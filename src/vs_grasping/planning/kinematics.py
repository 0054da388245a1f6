"""ROS-free kinematics of one serial chain of a URDF (PyKDL): FK, link frames, Jacobian, IK.

Frames: every pose is the pose of a chain link in the chain's root link (default `base_link`),
as a 4x4 homogeneous numpy matrix, translation in metres. Joint values are in rad (revolute,
continuous) or m (prismatic), ordered root to tip as in `ArmKinematics.joint_names`.

Joint ranges: revolute and prismatic joints use their URDF limits. Continuous joints get the
nominal range [-continuous_range, +continuous_range] (default [-2*pi, 2*pi]); `continuous`
marks them. IK returns continuous joints inside that range, wrapped to the turn nearest the seed,
and `within_limits` enforces it, so joint values stay bounded for planners and drivers.

The URDF -> KDL conversion is `vs_grasping.robot.chain.urdf_to_chain`.
KDL solvers keep internal state: use one ArmKinematics per thread.
"""
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import PyKDL as kdl

from vs_grasping.robot.chain import ROTARY_TYPES, frame_to_matrix, matrix_to_frame, urdf_to_chain
from vs_grasping.robot.geometry import rotation_angle

@dataclass
class IkResult:
    """Outcome of ArmKinematics.ik.

    success: q reaches the target within the tolerances and lies within the joint limits.
    q: joint values (rad / m); on failure the best attempt found (None if none was made).
    position_error: |p(q) - p_target|, m. rotation_error: angle of R(q)^T R_target, rad
        (0 for position-only requests). restarts: random restarts used (0 = solved from the seed).
    message: a human-readable summary.
    """
    success: bool
    q: np.ndarray
    position_error: float
    rotation_error: float
    restarts: int
    message: str


class ArmKinematics:
    """Kinematics of the chain `root` -> `tip` of a URDF.

    urdf_xml: URDF XML string (e.g. vs_grasping.robot.model.load_robot_urdf()).
    root, tip: link names; poses are of chain links in `root`, m.
    continuous_range: continuous joints get the range [-continuous_range, continuous_range], rad.
    logger: a logging.Logger-like object (debug/info/warning); default: this module's logger.
    Raises ValueError if the links are not connected or a joint is malformed.
    """

    def __init__(self, urdf_xml, root="base_link", tip="hand_tool", continuous_range=2 * math.pi,
                 logger=None):
        self._log = logger if logger is not None else logging.getLogger(__name__)
        model = urdf_to_chain(urdf_xml, root, tip)
        self.root, self.tip = root, tip
        self._chain = model.chain
        self._links = model.links
        specs = model.joints
        self._n = len(specs)
        self._names = tuple(s.name for s in specs)
        self._continuous = np.array([s.type == "continuous" for s in specs], dtype=bool)
        self._rotary = np.array([s.type in ROTARY_TYPES for s in specs], dtype=bool)
        self._lower = np.array([-continuous_range if c else s.lower
                                for s, c in zip(specs, self._continuous)], dtype=float)
        self._upper = np.array([continuous_range if c else s.upper
                                for s, c in zip(specs, self._continuous)], dtype=float)
        self._vmax = np.array([s.velocity for s in specs], dtype=float)
        for a in (self._continuous, self._rotary, self._lower, self._upper, self._vmax):
            a.setflags(write=False)
        self._fk_solver = kdl.ChainFkSolverPos_recursive(self._chain)
        self._jac_solver = kdl.ChainJntToJacSolver(self._chain)
        # LMA weights: m for position, rad scaled by 0.1 m for orientation; orientation off for
        # position-only. Convergence is checked against the caller's tolerances afterwards.
        self._ik_pose = kdl.ChainIkSolverPos_LMA(self._chain, np.array([1, 1, 1, .1, .1, .1]),
                                                 1e-7, 200)
        self._ik_position = kdl.ChainIkSolverPos_LMA(self._chain, np.array([1., 1, 1, 0, 0, 0]),
                                                     1e-7, 200)
        self._reach_center, self._reach_radius = self._reach_bound()

    # --- description -------------------------------------------------------------------------
    @property
    def joint_names(self):
        """Names of the movable joints, root to tip."""
        return self._names

    @property
    def link_names(self):
        """Names of the chain's links, root first, tip last."""
        return (self.root,) + self._links

    @property
    def n_joints(self):
        """Number of movable joints."""
        return self._n

    @property
    def lower(self):
        """Lower joint limits, rad or m (continuous joints: -continuous_range)."""
        return self._lower

    @property
    def upper(self):
        """Upper joint limits, rad or m (continuous joints: +continuous_range)."""
        return self._upper

    @property
    def continuous(self):
        """Boolean mask of the continuous joints."""
        return self._continuous

    @property
    def max_velocity(self):
        """URDF speed limits, rad/s or m/s (inf where the URDF gives none)."""
        return self._vmax

    def within_limits(self, q, margin=0.0):
        """True if lower + margin <= q <= upper - margin for every joint (margin in rad / m)."""
        q = self._as_q(q)
        return bool(np.all(q >= self._lower + margin) and np.all(q <= self._upper - margin))

    def random_q(self, rng, margin=0.0):
        """Joint values drawn uniformly within [lower + margin, upper - margin]; rng is a
        numpy Generator."""
        lo, hi = self._bounds(margin)
        return rng.uniform(lo, hi)

    # --- forward kinematics ------------------------------------------------------------------
    def fk(self, q):
        """Pose of the tip link in the root link (4x4, m) at joint values q."""
        frame = kdl.Frame()
        self._fk_solver.JntToCart(self._jnt(q), frame)
        return frame_to_matrix(frame)

    def fk_frame(self, q, link_name):
        """Pose of chain link `link_name` in the root link (4x4, m) at joint values q."""
        try:
            n_segments = self.link_names.index(link_name)
        except ValueError:
            raise ValueError("link %r is not on the chain %s -> %s" % (link_name, self.root,
                                                                      self.tip)) from None
        frame = kdl.Frame()
        self._fk_solver.JntToCart(self._jnt(q), frame, n_segments)
        return frame_to_matrix(frame)

    def link_frames(self, q):
        """Dict link name -> pose in the root link (4x4, m) of every chain link, root included."""
        q = self._as_q(q)
        frame, frames, j = kdl.Frame(), {self.root: np.eye(4)}, 0
        for i, name in enumerate(self._links):
            segment = self._chain.getSegment(i)
            if segment.getJoint().getType() == kdl.Joint.Fixed:
                frame = frame * segment.pose(0.0)
            else:
                frame = frame * segment.pose(float(q[j]))
                j += 1
            frames[name] = frame_to_matrix(frame)
        return frames

    def jacobian(self, q):
        """Geometric Jacobian (6 x n) of the tip: rows vx vy vz (m/s) wx wy wz (rad/s) of the
        tip origin, expressed in root axes, per unit joint speed."""
        jac = kdl.Jacobian(self._n)
        self._jac_solver.JntToJac(self._jnt(q), jac)
        return np.array([[jac[i, j] for j in range(self._n)] for i in range(6)])

    def manipulability(self, q):
        """Yoshikawa manipulability sqrt(det(J J^T)) of the 6 x n Jacobian (0 at singularities)."""
        j = self.jacobian(q)
        return math.sqrt(max(np.linalg.det(j @ j.T), 0.0))

    # --- inverse kinematics ------------------------------------------------------------------
    def ik(self, target, seed=None, position_only=False, max_restarts=100, tol_pos=1e-4,
           tol_rot=1e-3, limit_margin=0.0, time_budget=0.05, rng=None, prefer="speed"):
        """Joint values that put the tip at `target` (TRAC-IK-like: KDL LMA + random restarts).

        target: desired tip pose in the root link (4x4, m); with position_only a 3-vector (m)
            is accepted too, and the orientation is free.
        seed: start joint values (default: the middle of the limits); solutions keep rotary
            joints on the 2*pi turn nearest the seed.
        max_restarts: random restarts (uniform within the limits) after the seed attempt.
        tol_pos (m), tol_rot (rad): accepted errors. limit_margin (rad / m): solutions must lie
            within [lower + margin, upper - margin].
        time_budget: seconds of this thread's CPU time before giving up (None: only
            max_restarts bounds the search). CPU time, not the wall clock, so a loaded machine
            gets the same search, only later.
        rng: numpy Generator or int seed for the restarts (None: fresh entropy).
        prefer: "speed" returns the first valid solution; "distance" keeps searching until the
            budget or the restarts are spent and returns the valid solution nearest the seed.
        Returns an IkResult; never raises for unreachable targets (ValueError for bad inputs).
        """
        start = time.thread_time()
        if prefer not in ("speed", "distance"):
            raise ValueError("prefer must be 'speed' or 'distance', got %r" % (prefer,))
        target = np.asarray(target, dtype=float)
        if target.shape == (3,) and position_only:
            target = np.block([[np.eye(3), target[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
        if target.shape != (4, 4) or not np.all(np.isfinite(target)):
            raise ValueError("target must be a finite 4x4 pose (or a 3-vector when position_only)")
        lo, hi = self._bounds(limit_margin)
        seed = 0.5 * (lo + hi) if seed is None else self._as_q(seed)
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        p_target = target[:3, 3]

        distance = np.linalg.norm(p_target - self._reach_center)
        if distance > self._reach_radius:
            return IkResult(False, None, math.inf, math.inf, 0,
                            "target unreachable: %.3f m from the first joint, beyond the chain's "
                            "reach bound %.3f m" % (distance, self._reach_radius))

        solver = self._ik_position if position_only else self._ik_pose
        frame_target = matrix_to_frame(target)
        q_out = kdl.JntArray(self._n)
        best = best_fail = None  # (cost, q, pos_err, rot_err, restarts)
        restarts = 0
        q_start = seed
        while True:
            solver.CartToJnt(self._jnt(q_start), frame_target, q_out)
            q_raw = np.array([q_out[i] for i in range(self._n)])
            q = self._nearest_turn(q_raw, lo, hi, seed)  # None: outside the limits
            t = self.fk(q_raw)  # whole turns do not change the pose
            pos_err = float(np.linalg.norm(t[:3, 3] - p_target))
            rot_err = 0.0 if position_only else rotation_angle(t[:3, :3].T @ target[:3, :3])
            if q is not None and pos_err <= tol_pos and rot_err <= tol_rot:
                cost = float(np.linalg.norm(q - seed))
                if best is None or cost < best[0]:
                    best = (cost, q, pos_err, rot_err, restarts)
                if prefer == "speed":
                    break
            else:
                cost = pos_err + 0.1 * rot_err
                if best_fail is None or cost < best_fail[0]:
                    best_fail = (cost, q if q is not None else q_raw, pos_err, rot_err,
                                 restarts)
            elapsed = time.thread_time() - start
            if restarts >= max_restarts or (time_budget is not None and elapsed >= time_budget):
                break
            restarts += 1
            q_start = rng.uniform(lo, hi)

        elapsed = time.thread_time() - start
        if best is not None:
            _, q, pos_err, rot_err, used = best
            return IkResult(True, q, pos_err, rot_err, used,
                            "solved after %d restarts in %.1f ms" % (used, 1e3 * elapsed))
        _, q, pos_err, rot_err, _ = best_fail
        message = ("no solution within the limits after %d restarts in %.1f ms (best: position "
                   "error %.2e m, rotation error %.2e rad)" % (restarts, 1e3 * elapsed, pos_err,
                                                                rot_err))
        self._log.debug("ik: %s", message)
        return IkResult(False, q, pos_err, rot_err, restarts, message)

    # --- helpers -------------------------------------------------------------------------------
    def _as_q(self, q):
        q = np.asarray(q, dtype=float)
        if q.shape != (self._n,):
            raise ValueError("expected %d joint values, got shape %s" % (self._n, q.shape))
        return q

    def _jnt(self, q):
        q = self._as_q(q)
        arr = kdl.JntArray(self._n)
        for i in range(self._n):
            arr[i] = q[i]
        return arr

    def _bounds(self, margin):
        lo, hi = self._lower + margin, self._upper - margin
        if np.any(lo > hi):
            raise ValueError("limit margin %g leaves an empty range for %s" % (
                margin, [n for n, bad in zip(self._names, lo > hi) if bad]))
        return lo, hi

    def _nearest_turn(self, q, lo, hi, seed):
        """q with every rotary joint moved by whole turns into [lo, hi], nearest the seed (the
        pose is unchanged); None if some joint cannot be brought into range."""
        two_pi = 2 * math.pi
        k_min = np.where(self._rotary, np.ceil((lo - q) / two_pi), 0.0)
        k_max = np.where(self._rotary, np.floor((hi - q) / two_pi), 0.0)
        k = np.clip(np.round((seed - q) / two_pi), k_min, k_max)
        q = q + two_pi * np.where(self._rotary, k, 0.0)
        if np.any(k_min > k_max) or np.any(q < lo) or np.any(q > hi):
            return None
        return q

    def _reach_bound(self):
        """Centre (root frame, m) and radius (m) of a sphere that holds every reachable tip
        position: the origin of the first movable joint does not move, and each later segment
        adds at most its length (plus the stroke of a prismatic joint)."""
        frame, i, radius = kdl.Frame(), 0, 0.0
        n_seg = self._chain.getNrOfSegments()
        while i < n_seg and self._chain.getSegment(i).getJoint().getType() == kdl.Joint.Fixed:
            frame = frame * self._chain.getSegment(i).pose(0.0)
            i += 1
        if i == n_seg:
            return np.array([frame.p[k] for k in range(3)]), 0.0
        center = frame * self._chain.getSegment(i).getJoint().JointOrigin()
        j = 0
        for s in range(i, n_seg):
            segment = self._chain.getSegment(s)
            joint = segment.getJoint()
            if s > i:
                radius += segment.pose(0.0).p.Norm()
            if joint.getType() != kdl.Joint.Fixed:
                if s == i:  # the segment's own offset beyond the joint origin
                    radius += (segment.pose(0.0).p - joint.JointOrigin()).Norm()
                if not self._rotary[j]:
                    radius += max(abs(self._lower[j]), abs(self._upper[j]))
                j += 1
        return np.array([center[k] for k in range(3)]), radius
