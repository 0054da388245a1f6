"""Joint-space trajectory with cubic Hermite interpolation between waypoints (ROS-free), and
time-optimal timing of a geometric path under joint velocity and acceleration limits (TOPP-RA).

Times in s from the trajectory's start, positions in rad, velocities in rad/s, accelerations
rad/s^2.
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass
class JointTrajectory:
    times: np.ndarray                  # (N,), strictly increasing, >= 0
    positions: np.ndarray              # (N, J)
    velocities: Optional[np.ndarray] = None   # (N, J); None = estimated, zero at both ends

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=float).reshape(-1)
        self.positions = np.atleast_2d(np.asarray(self.positions, dtype=float))
        n = len(self.times)
        if n == 0 or self.positions.shape[0] != n:
            raise ValueError("trajectory needs as many positions as times (got %d and %d)"
                             % (n, self.positions.shape[0]))
        if not (np.all(np.isfinite(self.times)) and np.all(np.isfinite(self.positions))):
            raise ValueError("trajectory contains NaN or infinite values")
        if self.times[0] < 0 or np.any(np.diff(self.times) <= 0):
            raise ValueError("trajectory times must be >= 0 and strictly increasing")
        if self.velocities is None or len(self.velocities) == 0:
            self.velocities = self._estimate_velocities()
        else:
            self.velocities = np.atleast_2d(np.asarray(self.velocities, dtype=float))
            if self.velocities.shape != self.positions.shape or not np.all(np.isfinite(self.velocities)):
                raise ValueError("trajectory velocities must match positions and be finite")

    def _estimate_velocities(self):
        v = np.zeros_like(self.positions)
        if len(self.times) > 2:
            dt = self.times[2:] - self.times[:-2]
            v[1:-1] = (self.positions[2:] - self.positions[:-2]) / dt[:, None]
        return v

    @property
    def duration(self):
        return float(self.times[-1])

    @property
    def goal(self):
        return self.positions[-1]

    def sample(self, t):
        """(position, velocity) at time t; held at the ends."""
        times, q, v = self.times, self.positions, self.velocities
        if t <= times[0]:
            return q[0].copy(), np.zeros(q.shape[1]) if t < times[0] else v[0].copy()
        if t >= times[-1]:
            return q[-1].copy(), np.zeros(q.shape[1])
        i = int(np.searchsorted(times, t, side="right")) - 1
        h = times[i + 1] - times[i]
        s = (t - times[i]) / h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        pos = h00 * q[i] + h10 * h * v[i] + h01 * q[i + 1] + h11 * h * v[i + 1]
        d00, d10 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1
        d01, d11 = (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
        vel = d00 * q[i] + d10 * v[i] + d01 * q[i + 1] + d11 * v[i + 1]
        return pos, vel

    def check_velocity(self, max_velocity):
        """Raise ValueError if any segment needs more than max_velocity (rad/s, per joint)."""
        if len(self.times) < 2:
            return
        mean = np.abs(np.diff(self.positions, axis=0)) / np.diff(self.times)[:, None]
        worst = np.max(mean / np.asarray(max_velocity)[None, :])
        if worst > 1.0:
            raise ValueError("trajectory exceeds the joint speed limits by a factor of %.2f" % worst)

    def prepend(self, q0):
        """A copy that starts at q0 at t = 0 (for a first waypoint given at t > 0)."""
        return JointTrajectory(np.concatenate([[0.0], self.times]),
                               np.vstack([q0, self.positions]),
                               np.vstack([np.zeros(len(q0)), self.velocities]))

    @staticmethod
    def time_optimal(waypoints, max_velocity, max_acceleration, sample_step=0.02):
        """The fastest motion through `waypoints` (K, J) rad (K >= 2, a cubic spline through
        them, parametrised by the cumulative joint-space distance; two waypoints give the
        straight segment) that keeps every joint within max_velocity (rad/s) and
        max_acceleration (rad/s^2), at rest at both ends: TOPP-RA (Pham and Pham 2018, the
        `toppra` package), sampled every `sample_step` s with its velocities. None when TOPP-RA
        finds no parametrisation (the caller falls back to a slower timing)."""
        import toppra
        import toppra.algorithm
        import toppra.constraint
        toppra.setup_logging("WARNING")
        q = np.atleast_2d(np.asarray(waypoints, dtype=float))
        keep = np.concatenate([[True], np.max(np.abs(np.diff(q, axis=0)), axis=1) > 1e-9])
        q = q[keep]
        if len(q) < 2:
            return None
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        v = np.asarray(max_velocity, dtype=float) * np.ones(q.shape[1])
        a = np.asarray(max_acceleration, dtype=float) * np.ones(q.shape[1])
        path = toppra.SplineInterpolator(s, q)
        instance = toppra.algorithm.TOPPRA(
            [toppra.constraint.JointVelocityConstraint(np.column_stack([-v, v])),
             toppra.constraint.JointAccelerationConstraint(np.column_stack([-a, a]))],
            path, parametrizer="ParametrizeConstAccel")
        timed = instance.compute_trajectory(0.0, 0.0)
        if timed is None or not np.isfinite(timed.duration) or timed.duration <= 0:
            return None
        n = max(2, int(np.ceil(timed.duration / sample_step)) + 1)
        t = np.linspace(0.0, timed.duration, n)
        pos, vel = timed(t), timed(t, 1)
        pos[0], pos[-1] = q[0], q[-1]                   # exactly where it starts and ends
        vel[0] = vel[-1] = 0.0
        return JointTrajectory(t, pos, np.clip(vel, -v, v))

    @staticmethod
    def linear(q0, q1, max_velocity, min_duration=0.5):
        """A smooth point-to-point motion q0 -> q1 (zero velocity at both ends) timed so that no
        joint exceeds max_velocity (rad/s): the cubic's peak speed is 1.5 x the mean speed."""
        q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
        duration = max(min_duration, 1.5 * np.max(np.abs(q1 - q0) / np.asarray(max_velocity)))
        return JointTrajectory([0.0, duration], [q0, q1])
