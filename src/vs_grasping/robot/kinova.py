"""The Kinova Gen2 driver's interface (kinova-ros) as data and arithmetic, ROS-free.

Used by nodes/kinova_adapter.py (the stack's arm interface on top of the real driver) and
nodes/fake_kinova_driver.py (the driver's interface on top of the simulator). Two sides:

  stack side   rad, rad/s; fingers 0 open .. 100 closed; joints named as the stack's URDF
               (robot.names: j2s6s300_joint_1..6, j2s6s300_joint_finger_1..3, ..._tip_1..3)
  driver side  kinova-ros: joint velocities deg/s (kinova_msgs/JointVelocity, streamed at 100 Hz,
               one command per 10 ms cycle of the arm's DSP), joint angles deg
               (kinova_msgs/JointAngles), fingers in encoder counts 0 .. 6800 (= 0 .. 80 deg,
               kinova_msgs/FingerPosition); out/joint_state in rad and rad/s with the robot
               type's prefix (`<prefix>joint_1..6`, `<prefix>joint_finger_1..3` at counts x
               80/6800 deg, `<prefix>joint_finger_tip_1..3` always 0)

Whatever the robot's prefix (j2s6s300_, j2n6s300_, ...), the stack sees its own names: the
adapter renames, so the stack does not change with the robot.
"""
import math
import re
from collections import deque
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

from vs_grasping.robot.fingers import angle_to_closure, closure_to_angles
from vs_grasping.robot.names import ARM_JOINTS, FINGER_JOINTS, FINGER_TIP_JOINTS
from vs_grasping.robot.trajectory import JointTrajectory

FINGER_COUNTS_CLOSED = 6800.0
"""Driver finger units at full closure (kinova-ros: 0 open .. 6800 closed)."""
FINGER_DEGREES_CLOSED = 80.0
"""deg, the finger angle the driver reports at FINGER_COUNTS_CLOSED (finger_conv_ratio 80/6800)."""
DSP_PERIOD = 0.01
"""s, the arm's control cycle: one joint velocity command moves the arm for one cycle (100 Hz)."""
DSP_TRAVEL_EPS = 1e-4
"""deg, travel still owed below which the fake driver's arm counts as at rest."""
N_ARM, N_FINGERS = 6, 3
KINOVA_JOINT_FIELDS = tuple("joint%d" % i for i in range(1, 8))
"""Fields of kinova_msgs/JointVelocity and JointAngles (joint7 unused on 6-DoF arms)."""
FINGER_FIELDS = ("finger1", "finger2", "finger3")

JACO2_MAX_VELOCITY_DEG = (36.0, 36.0, 36.0, 48.0, 48.0, 48.0)
"""deg/s, the Jaco2 actuators' speed limits (the URDF's joint velocity limits)."""

_ROBOT_TYPE = re.compile(r"^([a-z])(\d)([a-z])(\d)([a-z])(\d)00_$")


# ----------------------------------------------------------------------------- units
def rad_to_deg(x):
    """deg (or deg/s) of rad (or rad/s), element-wise (array-like)."""
    return np.degrees(np.asarray(x, dtype=float))


def deg_to_rad(x):
    """rad (or rad/s) of deg (or deg/s), element-wise (array-like)."""
    return np.radians(np.asarray(x, dtype=float))


def closure_to_counts(closure):
    """Driver finger counts (0 .. 6800) of stack closure command(s) 0 .. 100 (not clipped)."""
    return np.asarray(closure, dtype=float) / 100.0 * FINGER_COUNTS_CLOSED


def counts_to_closure(counts):
    """Stack closure(s) 0 .. 100 of driver finger counts, clipped to the range."""
    return np.clip(np.asarray(counts, dtype=float) / FINGER_COUNTS_CLOSED * 100.0, 0.0, 100.0)


def counts_to_driver_angle(counts):
    """rad, the finger angle kinova-ros puts on out/joint_state for finger counts."""
    return np.radians(np.asarray(counts, dtype=float) * FINGER_DEGREES_CLOSED / FINGER_COUNTS_CLOSED)


def driver_angle_to_counts(angle):
    """Finger counts of the angle (rad) kinova-ros reports on out/joint_state."""
    return np.degrees(np.asarray(angle, dtype=float)) * FINGER_COUNTS_CLOSED / FINGER_DEGREES_CLOSED


def to_kinova_joints(values):
    """The 7 fields (joint1 .. joint7) of a kinova_msgs/JointVelocity or JointAngles for six
    arm values already in the driver's units (deg/s or deg); joint7 = 0."""
    v = [float(x) for x in np.asarray(values, dtype=float).reshape(-1)]
    if len(v) != N_ARM:
        raise ValueError("expected %d joint values, got %d" % (N_ARM, len(v)))
    return dict(zip(KINOVA_JOINT_FIELDS, v + [0.0]))


def from_kinova_joints(msg):
    """(6,) array of joint1 .. joint6 of a kinova_msgs/JointVelocity or JointAngles (its units)."""
    return np.array([float(getattr(msg, f)) for f in KINOVA_JOINT_FIELDS[:N_ARM]])


# ----------------------------------------------------------------------------- names
@dataclass(frozen=True)
class DriverNames:
    """kinova-ros's joint names and topic namespace for a robot type prefix (`j2s6s300_`)."""
    prefix: str
    arm: tuple
    fingers: tuple
    finger_tips: tuple

    @property
    def all(self):
        """Every name on the driver's out/joint_state, in its order."""
        return self.arm + self.fingers + self.finger_tips

    @property
    def driver_namespace(self):
        """The driver node's namespace (`/j2s6s300_driver`) that kinova_robot.launch starts."""
        return "/%sdriver" % self.prefix


def driver_names(prefix):
    """DriverNames of a robot type prefix: `<type>_` with kinova-ros's 8-character robot type
    (category, version, wrist, DoF, mode, fingers, "00": j2s6s300_, j2n6s300_). ValueError unless
    it is a 6-DoF, 3-finger arm (the stack's arm and hand)."""
    m = _ROBOT_TYPE.match(prefix or "")
    if m is None:
        raise ValueError("robot_prefix %r is not a kinova-ros robot type followed by '_' "
                         "(e.g. 'j2s6s300_', 'j2n6s300_')" % (prefix,))
    dof, fingers = int(m.group(4)), int(m.group(6))
    if dof != N_ARM or fingers != N_FINGERS:
        raise ValueError("robot_prefix %r: the stack drives a 6-DoF arm with 3 fingers, this is "
                         "%d-DoF with %d fingers" % (prefix, dof, fingers))
    return DriverNames(prefix=prefix,
                       arm=tuple("%sjoint_%d" % (prefix, i) for i in range(1, N_ARM + 1)),
                       fingers=tuple("%sjoint_finger_%d" % (prefix, i) for i in range(1, 4)),
                       finger_tips=tuple("%sjoint_finger_tip_%d" % (prefix, i) for i in range(1, 4)))


def arm_order(names):
    """Index map from a command's joint names to ARM_JOINTS order (all six, any order; empty =
    ARM_JOINTS order), or ValueError naming what was given."""
    if not names:
        return list(range(N_ARM))
    if sorted(names) != sorted(ARM_JOINTS):
        raise ValueError("joint names must be the six arm joints %s, got %s"
                         % (list(ARM_JOINTS), list(names)))
    return [list(names).index(n) for n in ARM_JOINTS]


# ----------------------------------------------------------------------------- joint states
@dataclass
class JointStateData:
    """A sensor_msgs/JointState's arrays (rad, rad/s, Nm); velocity/effort may be empty."""
    name: List[str]
    position: List[float]
    velocity: List[float] = field(default_factory=list)
    effort: List[float] = field(default_factory=list)


def _pick(values, idx):
    return [float(values[i]) for i in idx] if len(values) else []


def driver_to_stack_state(state: JointStateData, names: DriverNames) -> Optional[JointStateData]:
    """The stack's joint state of the driver's out/joint_state: arm joints renamed (same rad,
    rad/s, Nm); the fingers' driver angles (counts x 80/6800 deg) turned into the stack model's
    angles of the same closure (robot.fingers), tips at the model's ratio (the driver reports 0).
    None unless all six arm joints are in it; fingers are left out when the driver has none."""
    index = {n: i for i, n in enumerate(state.name)}
    if not all(n in index for n in names.arm):
        return None
    arm = [index[n] for n in names.arm]
    out = JointStateData(list(ARM_JOINTS), _pick(state.position, arm), _pick(state.velocity, arm),
                         _pick(state.effort, arm))
    if all(n in index for n in names.fingers):
        fingers = [index[n] for n in names.fingers]
        closure = counts_to_closure(driver_angle_to_counts(_pick(state.position, fingers)))
        proximal, tip = closure_to_angles(closure)
        out.name += list(FINGER_JOINTS) + list(FINGER_TIP_JOINTS)
        out.position += proximal.tolist() + tip.tolist()
        if out.velocity:
            out.velocity += [0.0] * 6
        if out.effort:
            out.effort += [0.0] * 6
    return out


def stack_to_driver_state(state: JointStateData, names: DriverNames) -> Optional[JointStateData]:
    """What kinova-ros publishes on out/joint_state for the simulator's joint state (stack
    names): arm joints renamed, fingers as counts x 80/6800 deg of their closure, tips 0, finger
    velocities and efforts 0 (the driver has none). None unless arm and fingers are in it."""
    index = {n: i for i, n in enumerate(state.name)}
    if not all(n in index for n in ARM_JOINTS + FINGER_JOINTS):
        return None
    arm = [index[n] for n in ARM_JOINTS]
    fingers = [index[n] for n in FINGER_JOINTS]
    counts = closure_to_counts(angle_to_closure(_pick(state.position, fingers)))
    velocity = _pick(state.velocity, arm) or [0.0] * N_ARM
    effort = _pick(state.effort, arm) or [0.0] * N_ARM
    return JointStateData(list(names.all),
                          _pick(state.position, arm) + counts_to_driver_angle(counts).tolist() + [0.0] * 3,
                          velocity + [0.0] * 6, effort + [0.0] * 6)


def select_joints(state: JointStateData, wanted: Sequence[str]) -> Optional[JointStateData]:
    """The joints `wanted` of a joint state (e.g. the head's, for its own driver's topic), or
    None when any is missing."""
    index = {n: i for i, n in enumerate(state.name)}
    if not all(n in index for n in wanted):
        return None
    idx = [index[n] for n in wanted]
    return JointStateData(list(wanted), _pick(state.position, idx), _pick(state.velocity, idx),
                          _pick(state.effort, idx))


def merge_states(primary: JointStateData, extra: Optional[JointStateData]) -> JointStateData:
    """primary with the joints of `extra` it lacks appended (arrays padded with 0 where only
    one of them has velocities or efforts)."""
    if extra is None:
        return primary
    add = [i for i, n in enumerate(extra.name) if n not in primary.name]
    if not add:
        return primary
    out = JointStateData(primary.name + [extra.name[i] for i in add],
                         primary.position + _pick(extra.position, add))
    for key in ("velocity", "effort"):
        mine, theirs = getattr(primary, key), getattr(extra, key)
        if mine or theirs:
            setattr(out, key, (mine or [0.0] * len(primary.name))
                    + (_pick(theirs, add) if theirs else [0.0] * len(add)))
    return out


# ----------------------------------------------------------------------------- velocities
def velocity_command(names, velocities, max_velocity):
    """(6,) rad/s in ARM_JOINTS order of a stack velocity command (names any order or empty),
    scaled down as a whole (direction kept) when a joint exceeds max_velocity (rad/s, (6,)).
    ValueError for wrong names or count or non-finite values."""
    order = arm_order(names)
    if len(velocities) != N_ARM:
        raise ValueError("expected %d velocities, got %d" % (N_ARM, len(velocities)))
    v = np.array([float(velocities[i]) for i in order])
    if not np.all(np.isfinite(v)):
        raise ValueError("joint velocities must be finite, got %s" % v.tolist())
    return scale_to_limit(v, max_velocity)


def scale_to_limit(v, max_velocity):
    """v scaled down as a whole so that no |v_i| exceeds max_velocity_i (same units)."""
    v = np.asarray(v, dtype=float)
    ratio = float(np.max(np.abs(v) / np.asarray(max_velocity, dtype=float)))
    return v / ratio if ratio > 1.0 else v


class VelocityStream:
    """The adapter's stack-side velocity command and its watchdog: a command is streamed to the
    driver until `timeout` s after it arrived (the bridge's velocity_timeout semantics), then
    `stop_cycles` zero commands are sent so the arm stops at once, then nothing.

    command(now) -> (6,) rad/s to send this cycle, or None (send nothing)."""

    def __init__(self, timeout, stop_cycles=3):
        self.timeout, self.stop_cycles = timeout, stop_cycles
        self._v, self._since, self._zeros_left = None, -math.inf, 0

    def set(self, v, now):
        self._v, self._since = np.asarray(v, dtype=float), now
        self._zeros_left = self.stop_cycles

    def clear(self):
        """Drop the current command (a trajectory took over, or a stop): zeros follow."""
        if self._v is not None:
            self._v, self._since = None, -math.inf

    @property
    def live(self):
        return self._v is not None

    def command(self, now):
        if self._v is not None and now - self._since <= self.timeout:
            return self._v
        self._v = None
        if self._zeros_left > 0:
            self._zeros_left -= 1
            return np.zeros(N_ARM)
        return None


# ----------------------------------------------------------------------------- trajectories
@dataclass
class TrackStep:
    """One cycle of TrajectoryTracker: the velocity to send (rad/s) and, when the goal ended,
    how: outcome "succeeded" | "goal_missed" | "path_deviated", with a message and the final
    error (rad, max over the joints of |q - q_goal|)."""
    velocity: np.ndarray
    outcome: Optional[str] = None
    message: str = ""
    final_error: float = math.nan


class TrajectoryTracker:
    """Executes a joint trajectory by velocity streaming: each cycle sends
    qdot = qdot_des(t) + gain * (q_des(t) - q), clipped per joint to max_velocity (rad/s), as
    kinova-ros's own trajectory controller does on top of in/joint_velocity.

    Ends "succeeded" once t >= duration and every |q - q_goal| <= goal_tolerance (rad);
    "goal_missed" at duration + settle (s) otherwise; "path_deviated" as soon as some
    |q - q_des(t)| > path_tolerance (rad; 0 = never), e.g. the arm blocked."""

    def __init__(self, trajectory: JointTrajectory, start_time, gain, max_velocity,
                 goal_tolerance, settle, path_tolerance):
        self.traj, self.t0, self.gain = trajectory, start_time, gain
        self.max_velocity = np.asarray(max_velocity, dtype=float)
        self.goal_tolerance, self.settle, self.path_tolerance = goal_tolerance, settle, path_tolerance
        self.max_deviation = 0.0        # rad, the largest |q - q_des(t)| seen so far

    def step(self, now, q) -> TrackStep:
        t = now - self.t0
        q = np.asarray(q, dtype=float)
        q_des, v_des = self.traj.sample(t)
        error = float(np.max(np.abs(q - self.traj.goal)))
        deviation = float(np.max(np.abs(q - q_des)))
        self.max_deviation = max(self.max_deviation, deviation)
        zero = np.zeros(N_ARM)
        if self.path_tolerance > 0 and deviation > self.path_tolerance:
            worst = int(np.argmax(np.abs(q - q_des)))
            return TrackStep(zero, "path_deviated", "joint %d %.3f rad from the trajectory at t = "
                             "%.2f s (path_tolerance %.3f rad)" % (worst + 1, deviation, t,
                                                                   self.path_tolerance), error)
        if t >= self.traj.duration and error <= self.goal_tolerance:
            return TrackStep(zero, "succeeded", "reached the goal within %.4f rad (tracking error "
                             "at most %.3f rad)" % (error, self.max_deviation), error)
        if t >= self.traj.duration + self.settle:
            return TrackStep(zero, "goal_missed", "goal missed by %.4f rad > tolerance %.4f rad "
                             "%.1f s after the trajectory's end" % (error, self.goal_tolerance,
                                                                   self.settle), error)
        # clipped per joint, not scaled as a whole: each joint keeps to its own path as under
        # position control (scaling would slow every joint when one lags, e.g. a fingertip
        # dragging on the table would hold back the joints that lift the hand off it)
        return TrackStep(np.clip(v_des + self.gain * (q_des - q), -self.max_velocity,
                                 self.max_velocity))


def trajectory_for_arm(names, points, q_now, start_tolerance, max_velocity):
    """JointTrajectory (ARM_JOINTS order, rad) of a stack trajectory goal's joint names and
    points [(time_from_start s, positions, velocities)], starting at q_now (prepended when the
    first point is later than 0). ValueError when malformed, when it starts more than
    start_tolerance (rad) from q_now, or needs more than max_velocity (rad/s) x 1.05."""
    order = arm_order(names)
    if not points:
        raise ValueError("trajectory has no points")
    if any(len(q) != N_ARM for _, q, _ in points):
        raise ValueError("every point needs %d positions" % N_ARM)
    positions = [[q[i] for i in order] for _, q, _ in points]
    velocities = None
    if all(len(v) == N_ARM for _, _, v in points):
        velocities = [[v[i] for i in order] for _, _, v in points]
    traj = JointTrajectory([t for t, _, _ in points], positions, velocities)
    q_now = np.asarray(q_now, dtype=float)
    if traj.times[0] == 0.0:
        jump = float(np.max(np.abs(traj.positions[0] - q_now)))
        if jump > start_tolerance:
            raise ValueError("trajectory starts %.3f rad away from the current position (start "
                             "tolerance %.3f rad)" % (jump, start_tolerance))
    else:
        traj = traj.prepend(q_now)
    traj.check_velocity(np.asarray(max_velocity) * 1.05)
    return traj


# ----------------------------------------------------------------------------- the driver's DSP
class DspCommandBuffer:
    """What the arm does with kinova-ros's joint velocity commands (the fake driver's model):
    each command received is queued (FIFO, at most `capacity`; the oldest dropped when full) and
    moves the arm by exactly one DSP cycle's worth (command x 10 ms). A cycle with no queued
    command is a cycle at rest, so commands streamed at less than 100 Hz give less than the
    commanded speed, and the arm stops one cycle after they stop.

    cycle(now) -> the velocity (driver units, (6,)) to apply until the next call, or None once
    the arm is at rest and nothing is owed (nothing more to send). Each call consumes one queued
    command per DSP cycle elapsed since the last, and the velocity is chosen so that what was
    applied so far (the previous velocities times how long each was applied) catches up with
    the consumed commands' travel over the next two intervals (each as long as the last one):
    the travel is exact whatever the caller's loop jitter, at the price of one more cycle of lag
    (the arm starts and stops over a few cycles). Scaled as a whole to max_velocity."""

    def __init__(self, capacity=2000, period=DSP_PERIOD, max_velocity=None):
        self.period = period
        self.max_velocity = np.asarray(max_velocity if max_velocity is not None
                                       else JACO2_MAX_VELOCITY_DEG, dtype=float)
        self._queue = deque(maxlen=capacity)
        self._last_cycle = None          # time of the last DSP cycle boundary counted
        self._sent_at = None             # when the current velocity started to be applied
        self._current = np.zeros(N_ARM)
        self._owed = np.zeros(N_ARM)     # travel consumed but not applied yet (driver units x s)
        self._quiet = True

    def push(self, v):
        self._queue.append(np.asarray(v, dtype=float))

    def __len__(self):
        return len(self._queue)

    def clear(self):
        """Drop the queued commands and what is owed (a position goal took over)."""
        self._queue.clear()
        self._owed[:] = 0.0
        self._current[:] = 0.0
        self._quiet, self._sent_at = True, None

    def cycle(self, now):
        if self._last_cycle is None:
            self._last_cycle = now - self.period
        n = int(math.floor((now - self._last_cycle) / self.period + 1e-9))
        self._last_cycle += max(n, 0) * self.period
        taken = [self._queue.popleft() for _ in range(min(max(n, 0), len(self._queue)))]
        interval = self.period
        if self._sent_at is not None:
            interval = max(now - self._sent_at, 1e-6)
            self._owed -= self._current * interval          # what the arm did since
        for v in taken:
            self._owed += v * self.period
        if not taken and not self._queue and np.max(np.abs(self._owed)) < DSP_TRAVEL_EPS:
            self._owed[:] = 0.0
            if self._quiet:
                self._sent_at = None
                return None
            self._quiet = True                                # one zero, then quiet
            self._current, self._sent_at = np.zeros(N_ARM), now
            return self._current
        self._quiet = False
        # over two intervals: stable for any jitter below 4x, exact travel at a steady rate
        self._current = scale_to_limit(self._owed / (2.0 * max(interval, self.period)),
                                       self.max_velocity)
        self._sent_at = now
        return self._current


# ----------------------------------------------------------------------------- parameters
def _check_prefix(prefix):
    driver_names(prefix)


def _check_speeds(name, values):
    if len(values) != N_ARM or not all(0.0 < float(v) <= 180.0 for v in values):
        raise ValueError("%s must be %d speeds in (0, 180] deg/s, got %s" % (name, N_ARM, list(values)))


@dataclass
class KinovaAdapterParams:
    """kinova_adapter's private parameters (launch/kinova_adapter.launch, config/ none: the
    defaults fit a j2s6s300 under kinova_robot.launch)."""
    robot_prefix: str = "j2s6s300_"     # kinova-ros robot type + "_": driver joint names, namespace
    driver_namespace: str = ""          # the driver's topics and actions; "" = /<prefix>driver
    stream_rate: float = 100.0          # Hz, in/joint_velocity while a command is live (the driver
                                        # needs 100 Hz: one command per 10 ms DSP cycle)
    command_timeout: float = 0.1        # s, a stack velocity command is streamed this long after
                                        # it arrived, then the arm is stopped (the bridge's watchdog)
    max_joint_velocity: List[float] = field(default_factory=lambda: list(JACO2_MAX_VELOCITY_DEG))
                                        # deg/s per joint: commands above are scaled as a whole
    trajectory_gain: float = 2.0        # 1/s, position error feedback while tracking a trajectory
    goal_tolerance: float = 0.0175      # rad, a trajectory goal's tolerance given as 0
    goal_time_tolerance: float = 1.0    # s after the trajectory's end to reach it, given as 0
    path_tolerance: float = 0.5         # rad, |q - q_desired| that aborts a trajectory (the arm
                                        # blocked); 0 = off
    start_tolerance: float = 0.05       # rad, a trajectory's first point from the current position
    joint_state_timeout: float = 0.5    # s, driver joint states older than this refuse trajectories
    finger_timeout: float = 15.0        # s, a finger goal's limit before it is cancelled
    driver_wait: float = 60.0           # s, wait for the driver's actions at start
    extra_joint_states: str = "head/joint_states"   # other joints merged into the stack's
                                        # /joint_states (the head's driver); "" = none
    extra_joint_states_timeout: float = 1.0   # s, older extra joints are left out

    def validate(self):
        _check_prefix(self.robot_prefix)
        if not 50.0 <= self.stream_rate <= 200.0:
            raise ValueError("~stream_rate must be in [50, 200] Hz (kinova-ros needs 100)")
        if not 0.0 < self.command_timeout <= 1.0:
            raise ValueError("~command_timeout must be in (0, 1] s")
        _check_speeds("~max_joint_velocity", self.max_joint_velocity)
        if not 0.0 <= self.trajectory_gain <= 20.0:
            raise ValueError("~trajectory_gain must be in [0, 20] 1/s")
        if not 0.0 < self.goal_tolerance <= 0.2 or not 0.0 < self.goal_time_tolerance <= 10.0:
            raise ValueError("~goal_tolerance must be in (0, 0.2] rad, ~goal_time_tolerance in (0, 10] s")
        if not 0.0 <= self.path_tolerance <= 1.0 or not 0.0 < self.start_tolerance <= 0.5:
            raise ValueError("~path_tolerance must be in [0, 1] rad, ~start_tolerance in (0, 0.5] rad")
        for key in ("joint_state_timeout", "finger_timeout", "driver_wait",
                    "extra_joint_states_timeout"):
            if not 0.0 < getattr(self, key) <= 600.0:
                raise ValueError("~%s must be in (0, 600] s" % key)
        return self

    @property
    def names(self) -> DriverNames:
        return driver_names(self.robot_prefix)

    @property
    def namespace(self):
        return (self.driver_namespace or self.names.driver_namespace).rstrip("/")

    @property
    def max_velocity_rad(self):
        return deg_to_rad(self.max_joint_velocity)


@dataclass
class FakeKinovaDriverParams:
    """fake_kinova_driver's private parameters: kinova-ros's own names where it has them
    (status_interval_seconds, jointSpeedLimitParameter1/2)."""
    robot_prefix: str = "j2s6s300_"     # the robot type the driver pretends to drive
    status_interval_seconds: float = 0.1   # s between out/joint_state (+ joint_angles,
                                        # finger_position) messages; kinova-ros's default 0.1
    command_buffer: int = 2000          # velocity commands the DSP queues (kinova-ros: 2000)
    jointSpeedLimitParameter1: float = 10.0   # deg/s, joints 1-3 in the joint_angles action
    jointSpeedLimitParameter2: float = 20.0   # deg/s, joints 4-6 in the joint_angles action
    joint_angles_tolerance: float = 2.0  # deg, the joint_angles action's success tolerance
    head_joints: List[str] = field(default_factory=lambda: ["head_pan_joint"])
                                        # simulator joints that are not the arm's, published on
                                        # head/joint_states as the head's own driver would

    def validate(self):
        _check_prefix(self.robot_prefix)
        if not 0.005 <= self.status_interval_seconds <= 1.0:
            raise ValueError("~status_interval_seconds must be in [0.005, 1] s")
        if not 1 <= self.command_buffer <= 100000:
            raise ValueError("~command_buffer must be in [1, 100000] commands")
        for key in ("jointSpeedLimitParameter1", "jointSpeedLimitParameter2"):
            if not 0.0 < getattr(self, key) <= 180.0:
                raise ValueError("~%s must be in (0, 180] deg/s" % key)
        if not 0.0 < self.joint_angles_tolerance <= 20.0:
            raise ValueError("~joint_angles_tolerance must be in (0, 20] deg")
        return self

    @property
    def names(self) -> DriverNames:
        return driver_names(self.robot_prefix)

    def joint_angle_speeds(self):
        """deg/s per joint of the joint_angles action."""
        return np.array([self.jointSpeedLimitParameter1] * 3 + [self.jointSpeedLimitParameter2] * 3)
