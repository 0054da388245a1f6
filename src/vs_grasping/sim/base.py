"""The mobile base, ROS-free and PyBullet-free: a planar base with velocity and acceleration limits
(`HolonomicBase`), and a pose controller for short moves near the table (`PoseController`).

Frames (REP-105): the pose (x, y, yaw) is base_footprint in `odom` (m, rad); in the simulator
odom = world = base_link at the start pose. The twist (vx, vy, wz) is in the base frame
(m/s, rad/s), as geometry_msgs/Twist on cmd_vel. A robot with a differential drive sets
`max_vy` to 0: the base then never moves sideways and the controller turns towards the goal
first.

Limits (`BaseLimits`) are chosen for slow, short moves beside a table, in the range of indoor
service robots' navigation settings (e.g. a TIAGo setup near people: 0.25 m/s, 0.2 m/s^2,
0.5 rad/s; a TurtleBot3 Waffle: 0.26 m/s, 1.82 rad/s); they are not the MBot's datasheet, which
this repository does not have. The 0.5 s command timeout is what base drivers commonly use
(diff_drive_controller's cmd_vel_timeout default is 0.5 s).
"""
import math
from dataclasses import dataclass
from typing import NamedTuple, Optional, Tuple

from vs_grasping.robot.names import BASE_FRAME, FOOTPRINT_FRAME, ODOM_FRAME


def wrap_angle(a: float) -> float:
    """a (rad) wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class BaseLimits:
    """Limits of the base, validated by `validate()`."""
    max_vx: float = 0.3               # m/s, forward and backward
    max_vy: float = 0.3               # m/s, sideways; 0 = a differential drive
    max_wz: float = 0.8               # rad/s
    max_linear_accel: float = 0.5     # m/s^2, on the (vx, vy) vector
    max_angular_accel: float = 1.5    # rad/s^2
    cmd_timeout: float = 0.5          # s: a velocity command older than this is replaced by zero

    def validate(self):
        for name in ("max_vx", "max_wz", "max_linear_accel", "max_angular_accel", "cmd_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError("base %s must be finite and > 0, got %r" % (name, v))
        if not (math.isfinite(self.max_vy) and self.max_vy >= 0):
            raise ValueError("base max_vy must be finite and >= 0 (0 = differential drive), got %r"
                             % self.max_vy)
        return self

    @property
    def holonomic(self) -> bool:
        return self.max_vy > 0


class BaseState(NamedTuple):
    """Pose of the base in odom (m, rad) and its twist in the base frame (m/s, rad/s)."""
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    @property
    def pose(self) -> Tuple[float, float, float]:
        return (self.x, self.y, self.yaw)

    @property
    def twist(self) -> Tuple[float, float, float]:
        return (self.vx, self.vy, self.wz)

    @property
    def moving(self) -> bool:
        return abs(self.vx) + abs(self.vy) + abs(self.wz) > 1e-9


def _toward(value, target, max_change):
    return value + max(-max_change, min(max_change, target - value))


class HolonomicBase:
    """A planar base: `command` sets a twist (base frame), `step` integrates it with the
    acceleration limits; a command older than `cmd_timeout` s counts as zero (the base then
    decelerates to rest, as a driver's watchdog does). Times are the caller's clock (s)."""

    def __init__(self, limits: Optional[BaseLimits] = None, state: BaseState = BaseState()):
        self.limits = (limits or BaseLimits()).validate()
        self.state = state
        self._cmd = (0.0, 0.0, 0.0)
        self._cmd_time = -math.inf

    def reset(self, pose=(0.0, 0.0, 0.0)):
        """At `pose` (x, y, yaw in odom) at rest, with no command."""
        self.state = BaseState(float(pose[0]), float(pose[1]), wrap_angle(float(pose[2])))
        self._cmd, self._cmd_time = (0.0, 0.0, 0.0), -math.inf

    def limit_twist(self, vx, vy, wz):
        """(vx, vy, wz) within the speed limits: vy dropped on a differential drive, then the
        twist scaled down as a whole (its direction and its turn per metre kept)."""
        lim = self.limits
        if not lim.holonomic:
            vy = 0.0
        ratio = max(abs(vx) / lim.max_vx, abs(vy) / lim.max_vy if lim.holonomic else 0.0,
                    abs(wz) / lim.max_wz, 1.0)
        return vx / ratio, vy / ratio, wz / ratio

    def command(self, vx: float, vy: float, wz: float, t: float):
        """Set the twist goal (base frame, m/s and rad/s) at time t (s); limited by
        `limit_twist`. ValueError for a non-finite value (nothing changes)."""
        values = (vx, vy, wz, t)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            raise ValueError("base command must be finite (vx, vy, wz, t), got %s" % (values,))
        self._cmd = self.limit_twist(float(vx), float(vy), float(wz))
        self._cmd_time = float(t)

    def commanded(self, t: float) -> Tuple[float, float, float]:
        """The twist goal in force at time t: the last command, or zero once it is older than
        cmd_timeout."""
        if t - self._cmd_time > self.limits.cmd_timeout:
            return (0.0, 0.0, 0.0)
        return self._cmd

    def stop(self):
        """Stop at once (an emergency stop: no deceleration ramp) and forget the command."""
        s = self.state
        self.state = BaseState(s.x, s.y, s.yaw)
        self._cmd, self._cmd_time = (0.0, 0.0, 0.0), -math.inf

    def next_state(self, dt: float, t: float) -> BaseState:
        """The state after dt s from time t, not committed (see `step`)."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("base step dt must be > 0 s, got %r" % dt)
        lim, s = self.limits, self.state
        gx, gy, gw = self.commanded(t)
        # the linear acceleration limit on the (vx, vy) vector: the path stays straight
        dvx, dvy = gx - s.vx, gy - s.vy
        dv = math.hypot(dvx, dvy)
        scale = min(1.0, lim.max_linear_accel * dt / dv) if dv > 0 else 1.0
        vx, vy = s.vx + dvx * scale, s.vy + dvy * scale
        wz = _toward(s.wz, gw, lim.max_angular_accel * dt)
        # integrate the mean twist over the step, at the mean heading (second order)
        mvx, mvy, mwz = 0.5 * (s.vx + vx), 0.5 * (s.vy + vy), 0.5 * (s.wz + wz)
        mid = s.yaw + 0.5 * mwz * dt
        c, si = math.cos(mid), math.sin(mid)
        return BaseState(s.x + (c * mvx - si * mvy) * dt, s.y + (si * mvx + c * mvy) * dt,
                         wrap_angle(s.yaw + mwz * dt), vx, vy, wz)

    def step(self, dt: float, t: float) -> BaseState:
        """Advance dt s from time t (s) and return the new state."""
        self.state = self.next_state(dt, t)
        return self.state


@dataclass
class PoseControllerParams:
    """The pose controller's settings, validated by `validate()`."""
    xy_tolerance: float = 0.01        # m: done with the base this close to the goal ...
    yaw_tolerance: float = 0.02       # rad: ... and its heading this close to the goal yaw
                                      # (the controller aims at half of each: see update)
    timeout: float = 30.0             # s: give up after this long
    linear_gain: float = 1.5          # 1/s: speed per metre of remaining distance near the goal
    angular_gain: float = 2.0         # 1/s: turn rate per radian of remaining heading error
    decel_fraction: float = 0.8       # of the acceleration limit planned for braking (margin)
    turn_first: float = 0.35          # rad: differential drive turns on the spot above this
                                      # heading error to the goal (below it, drives and steers)

    def validate(self):
        for name in ("xy_tolerance", "yaw_tolerance", "timeout", "linear_gain", "angular_gain",
                     "turn_first"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError("base controller %s must be finite and > 0, got %r" % (name, v))
        if not 0 < self.decel_fraction <= 1:
            raise ValueError("base controller decel_fraction must be in (0, 1]")
        return self


RUNNING, REACHED, TIMED_OUT = "running", "reached", "timed_out"


class ControlStep(NamedTuple):
    """One update: status (RUNNING, REACHED, TIMED_OUT), the twist to command (base frame,
    zero unless RUNNING) and the remaining errors (m, rad)."""
    status: str
    vx: float
    vy: float
    wz: float
    xy_error: float
    yaw_error: float


def braking_speed(distance, max_speed, accel, gain):
    """Speed (>= 0) from which the base can still stop within `distance` at `accel`, capped at
    max_speed and, near the goal, at gain * distance (a proportional finish)."""
    return min(max_speed, math.sqrt(2.0 * accel * distance), gain * distance)


class PoseController:
    """Drives a base to a goal pose (x, y, yaw in odom) within its limits: a proportional
    controller that brakes in time (the speed never exceeds what the acceleration limit can
    stop in the remaining distance). Holonomic: translates and turns at once. Differential
    drive (max_vy 0): turns towards the goal (or away from it, to back up when the goal is
    behind), drives while steering, then turns to the goal yaw."""

    def __init__(self, limits: BaseLimits, params: Optional[PoseControllerParams] = None):
        self.limits = limits.validate()
        self.p = (params or PoseControllerParams()).validate()
        self.goal = None
        self._start = 0.0
        self._position_reached = False

    def start(self, goal, t: float):
        """A new goal (x, y, yaw in odom; m, rad) at time t (s). ValueError if non-finite."""
        if len(goal) != 3 or not all(math.isfinite(v) for v in goal):
            raise ValueError("base goal must be 3 finite values (x, y, yaw), got %s" % (goal,))
        self.goal = (float(goal[0]), float(goal[1]), wrap_angle(float(goal[2])))
        self._start = float(t)
        self._position_reached = False

    def errors(self, pose):
        """(distance m, yaw error rad, goal offset (dx, dy) in the base frame)."""
        gx, gy, gyaw = self.goal
        x, y, yaw = pose
        dx, dy = gx - x, gy - y
        c, s = math.cos(yaw), math.sin(yaw)
        return math.hypot(dx, dy), wrap_angle(gyaw - yaw), (c * dx + s * dy, -s * dx + c * dy)

    def update(self, pose, t: float) -> ControlStep:
        """The twist to command now for the base at `pose` (x, y, yaw in odom) at time t."""
        if self.goal is None:
            raise RuntimeError("PoseController.update before start")
        p, lim = self.p, self.limits
        dist, yaw_err, (ex, ey) = self.errors(pose)
        # Aim at half the tolerances: the proportional finish creeps towards its target, and a
        # base stopped at the target's edge would end at the edge of the tolerance. Once at the
        # goal position only the turn remains, unless the base drifts out of the tolerance.
        if dist <= 0.5 * p.xy_tolerance:
            self._position_reached = True
        elif dist > p.xy_tolerance:
            self._position_reached = False
        if self._position_reached and abs(yaw_err) <= 0.5 * p.yaw_tolerance:
            return ControlStep(REACHED, 0.0, 0.0, 0.0, dist, yaw_err)
        if t - self._start > p.timeout:
            return ControlStep(TIMED_OUT, 0.0, 0.0, 0.0, dist, yaw_err)
        a_lin = lim.max_linear_accel * p.decel_fraction
        a_ang = lim.max_angular_accel * p.decel_fraction

        def turn(err):
            return math.copysign(braking_speed(abs(err), lim.max_wz, a_ang, p.angular_gain), err)

        if self._position_reached:
            return ControlStep(RUNNING, 0.0, 0.0, turn(yaw_err), dist, yaw_err)
        if lim.holonomic:
            speed = braking_speed(dist, min(lim.max_vx, lim.max_vy), a_lin, p.linear_gain)
            # the base's limit_twist scales a too fast turn and the translation together,
            # which keeps the straight path the braking assumed
            vx, vy, wz = ex / dist * speed, ey / dist * speed, turn(yaw_err)
            return ControlStep(RUNNING, vx, vy, wz, dist, yaw_err)
        heading = math.atan2(ey, ex)                  # of the goal, from the base's x axis
        backwards = abs(heading) > math.pi / 2        # the goal is behind: back up to it
        steer = wrap_angle(heading - math.pi) if backwards else heading
        if abs(steer) > p.turn_first:
            return ControlStep(RUNNING, 0.0, 0.0, turn(steer), dist, yaw_err)
        speed = braking_speed(dist, lim.max_vx, a_lin, p.linear_gain) * math.cos(steer)
        return ControlStep(RUNNING, -speed if backwards else speed, 0.0, turn(steer), dist,
                           yaw_err)


BASE_FRAMES = (BASE_FRAME, FOOTPRINT_FRAME)


def goal_in_odom(frame_id: str, x: float, y: float, yaw: float, base_pose) -> Tuple[float, ...]:
    """A goal pose (x, y, yaw; m, rad) given in `frame_id` as (x, y, yaw) in odom: "odom" as
    it is; "base_link" / "base_footprint" (the same in the plane) relative to the base at
    `base_pose` (x, y, yaw in odom). ValueError for another frame or a non-finite value."""
    values = (x, y, yaw)
    if not all(math.isfinite(v) for v in values):
        raise ValueError("goal pose is not finite: %s" % (values,))
    frame = frame_id.lstrip("/")
    if frame == ODOM_FRAME:
        return (float(x), float(y), wrap_angle(float(yaw)))
    if frame in BASE_FRAMES:
        bx, by, byaw = base_pose
        c, s = math.cos(byaw), math.sin(byaw)
        return (bx + c * x - s * y, by + s * x + c * y, wrap_angle(byaw + yaw))
    raise ValueError("unknown goal frame '%s' (known: %s)"
                     % (frame_id, ", ".join((ODOM_FRAME,) + BASE_FRAMES)))


def yaw_from_quaternion(qx, qy, qz, qw) -> float:
    """Yaw (rad) of a quaternion (x, y, z, w), any norm > 0; ValueError for a zero or
    non-finite one."""
    values = (qx, qy, qz, qw)
    if not all(math.isfinite(v) for v in values):
        raise ValueError("quaternion is not finite: %s" % (values,))
    n = math.sqrt(sum(v * v for v in values))
    if n < 1e-6:
        raise ValueError("quaternion has zero norm")
    qx, qy, qz, qw = (v / n for v in values)
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
