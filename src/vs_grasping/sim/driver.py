"""The simulated robot's driver (ROS-free): what the Kinova driver, the head and the test services
do around a Simulator, for pybullet_bridge (the thin ROS adapter over this class).

SimDriver owns the simulator's loop (physics steps, paced to a real-time factor, with periodic
callbacks in sim time), runs jobs that must happen in the loop's thread (creating or removing
bodies: the EGL renderer's OpenGL context belongs to it), and supervises the arm's trajectories
and the fingers' goals until they end, as the Kinova driver's actions do:
  trajectory: SUCCESS once past its end within the goal tolerance; TOLERANCE_VIOLATED (the arm
    stopped) when still outside it `settle` s after the end; PREEMPTED (the arm stopped) when
    cancelled or replaced by another command;
  fingers: SUCCESS within 2 (of 0..100) of the goal; STALLED when they stopped short of it (on
    an object: normal when grasping): over the last FINGER_STALL_WINDOW s no finger moved more
    than FINGER_STALL_FRACTION of what it would at full speed, or after 5 s; PREEMPTED (held
    where they are). A stalled goal stays set: the fingers keep squeezing with their force limit
    after the reply, as the KG-3's do.
  base moves (move_base): SUCCESS once within the pose controller's tolerances (the base
    stopped); INVALID_REQUEST for a goal in an unknown frame or not finite; TOLERANCE_VIOLATED
    (the base stopped) after a collision (the simulator refused a base step into the table, a
    box or an object), the controller's timeout or a sim/reset during the move (the base is
    home), the message naming the cause; PREEMPTED (the base stopped at once) when cancelled.
Codes are vs_grasping/SimStatus's (the generated class's constants). The simulator's services
(reset, which also rebuilds the table and homes the base, spawn_object, spawn_box,
get_contacts, get_ground_truth) answer (code, message, ...).
Sim time in s, joint values in rad, poses 4x4 in the world frame (m): world = odom = base_link
at the base's start pose (the table's frame; see sim.simulator). Thread-safe: every simulator
call holds `lock`.
"""
import math
import queue
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional, Sequence

import numpy as np

from vs_grasping.msg import SimStatus
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.geometry import position_quaternion_to_matrix
from vs_grasping.robot.names import ARM_JOINTS
from vs_grasping.robot.trajectory import JointTrajectory
from vs_grasping.sim.base import (REACHED, RUNNING, BaseLimits, PoseController,
                                  PoseControllerParams, goal_in_odom)
from vs_grasping.sim.objects import TableSpec
from vs_grasping.sim.simulator import SimConfig, Simulator

POLL = 0.02                  # s of sim time between two checks of a running action
DEFAULT_GOAL_TOLERANCE = math.radians(1.0)   # rad, a trajectory goal's tolerance given as 0
DEFAULT_SETTLE = 1.0         # s after a trajectory's end to reach the goal, given as 0
FINGER_TOLERANCE = 2.0       # of 0..100: a finger goal is reached this close
FINGER_STALL_WINDOW = 0.1    # s of sim time over which the fingers' progress is judged
FINGER_STALL_FRACTION = 0.1  # moving less than this fraction of the free closing speed = stalled
FINGER_TIMEOUT = 5.0         # s: STALLED whatever the motion
BASE_SETTLE = 1.0            # s of sim time for a base at its goal to come to rest
CLOCK_CHECKPOINT_PERIOD = 0.2   # s of wall time between the bridge's clock checkpoints


@dataclass
class BaseParams:
    """The mobile base in simulation (pybullet_bridge's ~base section, config/sim.yaml)."""
    limits: BaseLimits = field(default_factory=BaseLimits)     # speed, acceleration, timeout
    controller: PoseControllerParams = field(default_factory=PoseControllerParams)   # move_base
    odom_rate: float = 50.0            # Hz of sim time: odom and tf odom -> base_footprint
    collision_margin: float = 0.01     # m: a base step ending closer to the table, a box or an
                                       # object is refused (the base stops)

    def validate(self):
        self.limits.validate()
        self.controller.validate()
        if not 1.0 <= self.odom_rate <= 240.0:
            raise ValueError("~base/odom_rate must be in [1, 240] Hz")
        if not 0.0 <= self.collision_margin <= 0.1:
            raise ValueError("~base/collision_margin must be in [0, 0.1] m")
        return self


@dataclass
class BridgeParams:
    """pybullet_bridge's private parameters (config/sim.yaml and launch/sim.launch)."""
    gui: bool = False                  # open the PyBullet window
    renderer: str = "auto"             # auto | egl | tiny
    real_time_factor: float = 1.0      # pace sim time to this multiple of wall time; 0 = flat out
    camera_rate: float = 15.0          # Hz of sim time, RGB + depth + camera_info
    joint_state_rate: float = 100.0    # Hz of sim time
    camera_width: int = 640            # px, same field of view at any size
    camera_height: int = 480           # px
    velocity_timeout: float = 0.1      # s; a joint velocity command older than this is zeroed
    depth_noise: bool = False          # structured-light depth noise
    initial_pose: str = "resting"      # named arm pose at start
    table_height: float = 0.74         # m, table top at start, in [0.55, 0.90] (sim/reset changes it)
    table_width: float = 1.20          # m, along base_link y, in [0.60, 2.00]
    table_depth: float = 0.80          # m, along base_link x, in [0.50, 1.50]
    base: BaseParams = field(default_factory=BaseParams)   # the mobile base
    resume_clock: bool = True          # a restarted bridge goes on from the sim time its
                                       # predecessor last checkpointed (ROS time never runs back)
    clock_resume_margin: float = 2.0   # s of sim time added to that checkpoint: the clock ran on
                                       # after it (checkpoints every CLOCK_CHECKPOINT_PERIOD s wall)

    def validate(self):
        if not 0.0 <= self.clock_resume_margin <= 60.0:
            raise ValueError("~clock_resume_margin must be in [0, 60] s")
        if self.real_time_factor < 0:
            raise ValueError("~real_time_factor must be >= 0 (0 = as fast as possible)")
        if not 0 < self.camera_rate <= 60 or not 0 < self.joint_state_rate <= 240:
            raise ValueError("~camera_rate must be in (0, 60] Hz and ~joint_state_rate in (0, 240] Hz")
        if self.camera_width < 16 or self.camera_height < 16:
            raise ValueError("~camera_width/~camera_height must be >= 16 px")
        try:
            self.table()
        except ValueError as e:
            raise ValueError("~table_height/~table_width/~table_depth: %s" % e)
        self.base.validate()
        return self

    def table(self) -> TableSpec:
        """The start table (validated TableSpec)."""
        return TableSpec(height=self.table_height, width=self.table_width,
                         depth=self.table_depth).validate()


@dataclass
class ActionResult:
    """How a supervised action ended: SimStatus code, message, and what it reached."""
    code: int
    message: str
    final_error: float = 0.0                   # rad, trajectories: max |q - q_goal|; m, base
    positions: Sequence[float] = field(default_factory=list)   # fingers: closures, 0..100


def arm_order(names):
    """Index map from a command's joint names to ARM_JOINTS order (all six, any order; none =
    ARM_JOINTS order), or raise ValueError."""
    if not names:
        return list(range(6))
    if sorted(names) != sorted(ARM_JOINTS):
        raise ValueError("joint names must be the six arm joints %s, got %s"
                         % (list(ARM_JOINTS), list(names)))
    return [list(names).index(n) for n in ARM_JOINTS]


def trajectory_from_points(names, points):
    """JointTrajectory (ARM_JOINTS order) of a command's joint names and points
    [(time_from_start s, positions, velocities)]; velocities are used when every point has
    six. Raises ValueError for anything malformed."""
    order = arm_order(names)
    if not points:
        raise ValueError("trajectory has no points")
    positions = []
    for _, q, _ in points:
        if len(q) != 6:
            raise ValueError("every point needs 6 positions")
        positions.append([q[i] for i in order])
    vel = None
    if all(len(v) == 6 for _, _, v in points):
        vel = [[v[i] for i in order] for _, _, v in points]
    return JointTrajectory([t for t, _, _ in points], positions, vel)


def resume_time(params: BridgeParams, checkpoint):
    """s, the sim time a starting bridge begins at: 0 for a first start (no checkpoint) or when
    params.resume_clock is off; else the predecessor's last checkpointed time plus the margin
    (its clock ran on up to one checkpoint period after it). ValueError for a checkpoint that is
    not a finite time >= 0."""
    if checkpoint is None or not params.resume_clock:
        return 0.0
    try:
        t = float(checkpoint)
    except (TypeError, ValueError):
        raise ValueError("clock checkpoint %r is not a time" % (checkpoint,))
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError("clock checkpoint %r is not a finite time >= 0 s" % (checkpoint,))
    return t + params.clock_resume_margin


def start_simulator(params: BridgeParams, poses, start_time=0.0):
    """(Simulator, its camera's CameraIntrinsics) for the bridge's parameters, the arm at the
    named pose params.initial_pose of `poses`, its clock at `start_time` s; ValueError for an
    unknown pose."""
    if params.initial_pose not in poses:
        raise ValueError("~initial_pose '%s' is not a named pose (%s)"
                         % (params.initial_pose, ", ".join(poses)))
    intrinsics = CameraIntrinsics().scaled(params.camera_width, params.camera_height)
    config = SimConfig(gui=params.gui, renderer=params.renderer, camera=intrinsics,
                       velocity_timeout=params.velocity_timeout, depth_noise=params.depth_noise,
                       table=params.table(), base=params.base.limits,
                       base_collision_margin=params.base.collision_margin,
                       start_time=start_time)
    sim = Simulator(config, logger=None)
    sim.reset(poses[params.initial_pose])
    return sim, intrinsics


class FingerStall:
    """Whether closing fingers have stopped on something: over the last `window` s (sim time)
    no finger moved more than `fraction` of what it would at `free_speed` (closure units of
    0..100 per s). Fed one (time, closures) sample per check; judged only once the samples span
    the window (the first ones, taken as the goal is set, cannot tell a stall from a start)."""

    def __init__(self, free_speed, window=FINGER_STALL_WINDOW, fraction=FINGER_STALL_FRACTION):
        self.free_speed, self.window, self.fraction = float(free_speed), window, fraction
        self.samples = []                                  # [(t, closures)], oldest first

    def stalled(self, t, closures):
        self.samples.append((float(t), np.asarray(closures, dtype=float)))
        while len(self.samples) > 2 and self.samples[1][0] <= t - self.window:
            self.samples.pop(0)                            # keep one sample at or before the window
        t0, f0 = self.samples[0]
        if t - t0 < self.window - 1e-9:
            return False
        moved = np.max(np.abs(self.samples[-1][1] - f0))
        return bool(moved < self.fraction * self.free_speed * (t - t0))


class SimDriver:
    """sim: the Simulator; is_shutdown(): True ends the loop and every wait."""

    def __init__(self, sim, is_shutdown: Callable[[], bool] = lambda: False):
        self.sim, self.is_shutdown = sim, is_shutdown
        self.lock = threading.RLock()
        self._jobs = queue.Queue()

    def time(self):
        with self.lock:
            return self.sim.time

    # ------------------------------------------------------------------ the loop
    def in_sim_thread(self, fn):
        """Run fn() in the loop's thread and return its result (or raise its exception).
        Creating or removing bodies must happen there: the EGL renderer's OpenGL context belongs
        to that thread, and bodies made from another thread are never drawn."""
        job = {"fn": fn, "done": threading.Event()}
        self._jobs.put(job)
        while not job["done"].wait(0.1):
            if self.is_shutdown():
                raise RuntimeError("shutting down")
        if "error" in job:
            raise job["error"]
        return job["result"]

    def run_jobs(self):
        while not self._jobs.empty():
            job = self._jobs.get()
            try:
                with self.lock:
                    job["result"] = job["fn"]()
            except Exception as e:   # handed back to the caller's thread
                job["error"] = e
            job["done"].set()

    def wait(self, seconds):
        """Sleep `seconds` of sim time (the loop advances it)."""
        end = self.time() + seconds
        while not self.is_shutdown() and self.time() < end:
            time.sleep(0.002)

    def spin(self, real_time_factor, on_step, periodic=()):
        """Step the simulator until shutdown, then close it. on_step(now) after every step;
        periodic: [(period s, fn(now))] called when due (sim time); real_time_factor: sim time
        per wall time (0 = as fast as possible; running slow, it does not catch up in a burst)."""
        wall0, sim0 = time.monotonic(), self.time()
        due = [sim0] * len(periodic)          # a resumed clock does not start at 0
        while not self.is_shutdown():
            self.run_jobs()
            with self.lock:
                self.sim.step()
                now = self.sim.time
            on_step(now)
            for i, (period, fn) in enumerate(periodic):
                if now + 1e-9 >= due[i]:
                    fn(now)
                    due[i] += period
            if real_time_factor > 0:
                ahead = (now - sim0) / real_time_factor - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
                elif ahead < -1.0:       # running slow: do not try to catch up in a burst
                    wall0, sim0 = time.monotonic(), now
            else:
                time.sleep(0)            # let the other threads take the lock
        self.sim.close()

    # ------------------------------------------------------------------ commands
    def set_arm_velocity(self, names, velocities, trajectory_active=lambda: False):
        """A joint velocity command (any joint order); ValueError when refused (also while
        trajectory_active())."""
        order = arm_order(names)
        if len(velocities) != 6:
            raise ValueError("expected 6 velocities, got %d" % len(velocities))
        qdot = [velocities[i] for i in order]
        with self.lock:
            if trajectory_active():
                raise ValueError("a trajectory is being executed")
            self.sim.set_arm_velocity(qdot)

    def set_head_pan(self, pan):
        with self.lock:
            self.sim.set_head_pan(pan)

    def command_base(self, vx, vy, wz, goal_active=lambda: False):
        """A base twist (base frame, m/s, rad/s; cmd_vel); ValueError when refused: not
        finite, or while goal_active() (a move_base goal drives the base)."""
        with self.lock:
            if goal_active():
                raise ValueError("a move_base goal is driving the base")
            self.sim.command_base(vx, vy, wz)

    def base_status(self):
        with self.lock:
            return self.sim.base_status()

    def move_base(self, frame_id, x, y, yaw, params: PoseControllerParams,
                  preempted=lambda: False, feedback=None) -> Optional[ActionResult]:
        """Drive the base to (x, y, yaw) (m, rad) in frame_id ("odom", or "base_link" /
        "base_footprint": relative to the base now) with the pose controller; supervised until
        it ends (see the module docstring). feedback((x, y, yaw) in odom) every POLL s. None at
        shutdown (the base stopped)."""
        with self.lock:
            start, t0 = self.sim.base_pose(), self.sim.time
            collisions0 = self.sim.base_status().collisions
            teleports0 = self.sim.base_teleports
            limits = self.sim.config.base
        try:
            goal = goal_in_odom(frame_id, x, y, yaw, start)
        except ValueError as e:
            return ActionResult(SimStatus.INVALID_REQUEST, str(e))
        ctrl = PoseController(limits, params)
        ctrl.start(goal, t0)
        where = "goal (%.3f, %.3f, %.3f) in odom" % goal
        while not self.is_shutdown():
            with self.lock:
                now, pose, st = self.sim.time, self.sim.base_pose(), self.sim.base_status()
                if self.sim.base_teleports != teleports0:
                    self.sim.stop_base()
                    return ActionResult(SimStatus.TOLERANCE_VIOLATED, "the simulator was reset "
                                        "during the move (sim/reset): the base is home, stopped")
                if st.collisions > collisions0:
                    self.sim.stop_base()
                    return ActionResult(SimStatus.TOLERANCE_VIOLATED, (
                        "collision with the %s: the base stopped at (%.3f, %.3f, %.3f) in odom, "
                        "its %s within %.3f m, before the %s" % (
                            st.last_collision_body, pose[0], pose[1], pose[2],
                            st.last_collision_link, self.sim.config.base_collision_margin,
                            where)))
                if preempted():
                    self.sim.stop_base()
                    return ActionResult(SimStatus.PREEMPTED, "preempted at (%.3f, %.3f, %.3f) "
                                        "in odom" % pose)
                step = ctrl.update(pose, now)
                if step.status == RUNNING:
                    self.sim.command_base(step.vx, step.vy, step.wz)
                elif step.status == REACHED:
                    self.sim.command_base(0.0, 0.0, 0.0)
                else:
                    self.sim.stop_base()
                    return ActionResult(SimStatus.TOLERANCE_VIOLATED, (
                        "timeout: %.1f s and still %.3f m, %.3f rad from the %s"
                        % (params.timeout, step.xy_error, step.yaw_error, where)))
            if feedback is not None:
                feedback(pose)
            if step.status == REACHED:
                break
            self.wait(POLL)
        else:
            with self.lock:
                self.sim.stop_base()
            return None
        end = self.time() + BASE_SETTLE
        while self.base_status().moving and self.time() < end and not self.is_shutdown():
            self.wait(POLL)
        with self.lock:
            self.sim.stop_base()
            dist, yaw_err, _ = ctrl.errors(self.sim.base_pose())
        return ActionResult(SimStatus.SUCCESS, "reached the %s within %.4f m, %.4f rad"
                            % (where, dist, abs(yaw_err)), final_error=dist)

    def follow_trajectory(self, traj, tolerance=0.0, settle=0.0, preempted=lambda: False,
                          feedback=None):
        """Execute `traj` and supervise it until it ends (see the module docstring);
        tolerance (rad) / settle (s) 0 = the defaults. feedback(t, q_desired, q) every POLL s.
        Raises ValueError when the simulator refuses the trajectory."""
        tol = tolerance or DEFAULT_GOAL_TOLERANCE
        settle = settle or DEFAULT_SETTLE
        with self.lock:
            self.sim.follow_trajectory(traj)
        error = math.nan
        while not self.is_shutdown():
            with self.lock:
                active, t, q_des = self.sim.trajectory_progress()
                q = self.sim.arm_positions()
            if preempted() or not active:
                with self.lock:
                    self.sim.stop_arm()
                msg = "preempted" if active else "trajectory cancelled by another command"
                return ActionResult(SimStatus.PREEMPTED, msg, float(np.max(np.abs(q - traj.goal))))
            error = float(np.max(np.abs(q - traj.goal)))
            if t >= traj.duration and error <= tol:
                break
            if t >= traj.duration + settle:
                with self.lock:
                    self.sim.stop_arm()
                return ActionResult(SimStatus.TOLERANCE_VIOLATED, "goal missed by %.4f rad > "
                                    "tolerance %.4f rad" % (error, tol), error)
            if feedback is not None:
                feedback(t, q_des, q)
            self.wait(POLL)
        return ActionResult(SimStatus.SUCCESS, "reached the goal within %.4f rad" % error, error)

    def move_fingers(self, goal, preempted=lambda: False, feedback=None) -> Optional[ActionResult]:
        """Set the finger goals (0 open .. 100 closed) and supervise them until they end (see
        the module docstring); feedback(closures) every POLL s. None at shutdown. Raises
        ValueError when the simulator refuses the goals."""
        with self.lock:
            self.sim.set_fingers(goal)
        target = np.asarray(goal, dtype=float)
        stall = FingerStall(free_speed=100.0 * self.sim.config.finger_speed
                            / self.sim.config.finger_max_closure)
        start = self.time()
        while not self.is_shutdown():
            now = self.time()
            with self.lock:
                f = self.sim.finger_positions()
            if feedback is not None:
                feedback(f)
            if preempted():
                with self.lock:
                    self.sim.set_fingers(f)
                return ActionResult(SimStatus.PREEMPTED, "preempted", positions=f.tolist())
            if np.max(np.abs(f - target)) < FINGER_TOLERANCE:
                return ActionResult(SimStatus.SUCCESS, "fingers at %s" % np.round(f, 1).tolist(),
                                    positions=f.tolist())
            if stall.stalled(now, f) or now - start > FINGER_TIMEOUT:
                return ActionResult(SimStatus.STALLED, "fingers stopped at %s before the goal"
                                    % np.round(f, 1).tolist(), positions=f.tolist())
            self.wait(POLL)
        return None

    # ------------------------------------------------------------------ services
    def reset(self, poses, arm_pose="", arm_positions=(), remove_objects=False,
              table_height=0.0, table_width=0.0, table_depth=0.0):
        """(code, message): the base home (the world/odom origin, at rest), the arm to a
        named pose of `poses` (default resting) or to
        arm_positions (rad, tests only), objects removed on request, the table rebuilt with
        table_height / table_width / table_depth (m; 0 = keep each; a change needs
        remove_objects). INVALID_REQUEST with the reason, nothing changed, when refused."""
        name = arm_pose or "resting"
        if arm_positions:
            q, name = list(arm_positions), "%s rad" % np.round(arm_positions, 3).tolist()
        elif name in poses:
            q = poses[name]
        else:
            return SimStatus.INVALID_REQUEST, "unknown pose '%s'" % name
        dims = {}
        for key, v in (("height", table_height), ("width", table_width),
                       ("depth", table_depth)):
            if not math.isfinite(v) or v < 0:
                return SimStatus.INVALID_REQUEST, "table_%s %r m: give > 0 or 0 (keep)" % (key, v)
            if v > 0:
                dims[key] = v
        with self.lock:
            table = self.sim.config.table
        try:
            wanted = replace(table, **dims).validate()
        except ValueError as e:
            return SimStatus.INVALID_REQUEST, str(e)
        if wanted != table and not remove_objects:
            return SimStatus.INVALID_REQUEST, ("changing the table (%s) needs remove_objects: "
                                               "objects would be left floating or buried"
                                               % ", ".join(sorted(dims)))

        def job():
            self.sim._check_arm_positions(q)          # refuse before changing anything
            self.sim.reset(q, remove_objects=remove_objects)
            return self.sim.set_table(wanted.height, wanted.width, wanted.depth)
        try:
            t = self.in_sim_thread(job)
        except ValueError as e:
            return SimStatus.INVALID_REQUEST, str(e)
        return SimStatus.SUCCESS, "reset to %s; table top %.3f m, %.2f x %.2f m (width x depth)" % (
            name, t.height, t.width, t.depth)

    def spawn_object(self, object_id, x, y, yaw, name=""):
        """(code, message, body name): a catalogue object on the table grid."""
        try:
            name = self.in_sim_thread(lambda: self.sim.spawn_object(object_id, x, y, yaw,
                                                                    name or None))
        except KeyError as e:
            return SimStatus.UNKNOWN_OBJECT, str(e).strip("'\""), ""
        except ValueError as e:
            return SimStatus.INVALID_REQUEST, str(e), ""
        return SimStatus.SUCCESS, "spawned %s" % name, name

    def spawn_box(self, name, size, position, quaternion):
        """(code, message): a static box of full edges `size` (m) at position / quaternion
        (x, y, z, w; normalised here) in world (= base_link at the start pose)."""
        quat = np.array(quaternion, dtype=float)
        norm = float(np.linalg.norm(quat))
        values = np.r_[list(position), quat, list(size)]
        if not name:
            return SimStatus.INVALID_REQUEST, "a box needs a name"
        if not np.all(np.isfinite(values)) or norm < 1e-6:
            return SimStatus.INVALID_REQUEST, "box pose must be finite with a non-zero quaternion"
        pose = position_quaternion_to_matrix(list(position), quat / norm)
        half = [0.5 * v for v in size]
        try:
            self.in_sim_thread(lambda: self.sim.spawn_box(name, half, pose))
        except ValueError as e:
            return SimStatus.INVALID_REQUEST, str(e)
        return SimStatus.SUCCESS, "spawned box %s (%.3f x %.3f x %.3f m)" % ((name,) + tuple(size))

    def contacts(self, bodies, clear=False):
        """(code, message, record): which robot links touched the named bodies (all: empty)
        since the last clear (ground truth), the record emptied on request."""
        with self.lock:
            names = list(bodies)
            known = set(self.sim.bodies) | {c.body for c in self.sim.contact_record()}
            missing = [n for n in names if n not in known]
            if missing:
                return SimStatus.NOT_FOUND, "no body named %s" % missing, []
            record = self.sim.contact_record(names or None, clear=clear)
        what = ", ".join("%s-%s" % (c.link, c.body) for c in record) or "no contact"
        return SimStatus.SUCCESS, "%d pairs touched%s: %s" % (
            len(record), " (record cleared)" if clear else "", what), record

    def ground_truth(self, names):
        """(code, message, names, object poses, true hand_tool pose, true camera pose, sim
        time) of the named objects (all: empty); poses in world (= odom, the table's frame;
        base_link only while the base is at its start pose)."""
        with self.lock:
            names = list(names) or self.sim.object_names()
            missing = [n for n in names if n not in self.sim.object_names()]
            if missing:
                return SimStatus.NOT_FOUND, "no object named %s" % missing, [], [], None, None, 0.0
            return (SimStatus.SUCCESS, "%d objects" % len(names), names,
                    [self.sim.body_pose(n) for n in names], self.sim.hand_tool_pose(),
                    self.sim.camera_pose(), self.sim.time)
