"""pybullet_bridge: the simulated robot behind the ROS interfaces of the real one.

Thin adapter over vs_grasping.sim.Simulator. Publishes /clock (the stack runs on sim time),
/joint_states, head camera RGB (rgb8) and registered depth (32FC1, m, REP-118) with camera_info;
takes arm joint velocity commands, joint trajectories (action), finger goals (action) and head pan
commands; offers /sim/* services for tests and scoring (never for the grasp stack): reset,
spawn_object, get_ground_truth, spawn_box (static box obstacle by name) and get_contacts (which
robot links touched which named bodies since the last clear, ground truth).

Parameters (private, read once):
  ~gui (bool, false)                 open the PyBullet window
  ~renderer (str, auto)              auto | egl | tiny
  ~real_time_factor (float, 1.0)     pace sim time to this multiple of wall time; 0 = flat out
  ~camera_rate (float, 15.0)         Hz of sim time, RGB + depth + camera_info
  ~joint_state_rate (float, 100.0)   Hz of sim time
  ~camera_width, ~camera_height (int, 640 x 480)  px, same field of view at any size
  ~velocity_timeout (float, 0.1)     s; a joint velocity command older than this is zeroed
  ~depth_noise (bool, false)         structured-light depth noise
  ~initial_pose (str, resting)       named arm pose at start
"""
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np
import rospy
import actionlib
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64

from vs_grasping.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryFeedback,
                             FollowJointTrajectoryResult, SetFingerPositionsAction,
                             SetFingerPositionsFeedback, SetFingerPositionsResult, SimStatus)
from vs_grasping.srv import (GetContacts, GetContactsResponse, GetGroundTruth,
                             GetGroundTruthResponse, ResetSim, ResetSimResponse, SpawnBox,
                             SpawnBoxResponse, SpawnObject, SpawnObjectResponse)
from vs_grasping.robot.geometry import position_quaternion_to_matrix
from vs_grasping.nodes.conversions import matrix_to_pose
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.robot.names import ARM_JOINTS
from vs_grasping.sim.simulator import SimConfig, Simulator
from vs_grasping.robot.trajectory import JointTrajectory

OPTICAL_FRAME = "camera_rgb_optical_frame"


@dataclass
class BridgeParams:
    gui: bool = False
    renderer: str = "auto"
    real_time_factor: float = 1.0
    camera_rate: float = 15.0
    joint_state_rate: float = 100.0
    camera_width: int = 640
    camera_height: int = 480
    velocity_timeout: float = 0.1
    depth_noise: bool = False
    initial_pose: str = "resting"

    @classmethod
    def from_ros(cls):
        p = cls(**{k: rospy.get_param("~" + k, v) for k, v in cls().__dict__.items()})
        if p.real_time_factor < 0:
            raise ValueError("~real_time_factor must be >= 0 (0 = as fast as possible)")
        if not 0 < p.camera_rate <= 60 or not 0 < p.joint_state_rate <= 240:
            raise ValueError("~camera_rate must be in (0, 60] Hz and ~joint_state_rate in (0, 240] Hz")
        if p.camera_width < 16 or p.camera_height < 16:
            raise ValueError("~camera_width/~camera_height must be >= 16 px")
        return p


def status(code, message):
    return SimStatus(code=code, message=message)


def to_pose(m):
    return matrix_to_pose(m)


class PyBulletBridge:
    def __init__(self, params: BridgeParams):
        self.p = params
        self.poses = load_named_poses()
        if params.initial_pose not in self.poses:
            raise ValueError("~initial_pose '%s' is not a named pose (%s)"
                             % (params.initial_pose, ", ".join(self.poses)))
        self.intrinsics = CameraIntrinsics().scaled(params.camera_width, params.camera_height)
        config = SimConfig(gui=params.gui, renderer=params.renderer, camera=self.intrinsics,
                           velocity_timeout=params.velocity_timeout, depth_noise=params.depth_noise)
        self.sim = Simulator(config, logger=None)
        self.sim.reset(self.poses[params.initial_pose])
        rospy.loginfo("pybullet_bridge: renderer %s, camera %dx%d at %.0f Hz", self.sim.renderer_name,
                      params.camera_width, params.camera_height, params.camera_rate)
        self.lock = threading.RLock()
        self._jobs = queue.Queue()
        # Deep queues: a slow subscriber must not make the bridge drop clock ticks or joint states.
        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=500)
        self.js_pub = rospy.Publisher("/joint_states", JointState, queue_size=200)
        self.rgb_pub = rospy.Publisher("camera/rgb/image_raw", Image, queue_size=2)
        self.rgb_info_pub = rospy.Publisher("camera/rgb/camera_info", CameraInfo, queue_size=2)
        self.depth_pub = rospy.Publisher("camera/depth_registered/image_raw", Image, queue_size=2)
        self.depth_info_pub = rospy.Publisher("camera/depth_registered/camera_info", CameraInfo,
                                              queue_size=2)
        self.camera_info = self._camera_info()
        rospy.Subscriber("arm/joint_velocity_command", JointState, self._on_velocity, queue_size=1)
        rospy.Subscriber("head/pan_command", Float64, self._on_head, queue_size=1)
        self.traj_server = actionlib.SimpleActionServer(
            "arm/follow_joint_trajectory", FollowJointTrajectoryAction, self._execute_trajectory,
            auto_start=False)
        self.finger_server = actionlib.SimpleActionServer(
            "arm/finger_positions", SetFingerPositionsAction, self._execute_fingers, auto_start=False)
        rospy.Service("sim/reset", ResetSim, self._on_reset)
        rospy.Service("sim/spawn_object", SpawnObject, self._on_spawn)
        rospy.Service("sim/get_ground_truth", GetGroundTruth, self._on_ground_truth)
        rospy.Service("sim/spawn_box", SpawnBox, self._on_spawn_box)
        rospy.Service("sim/get_contacts", GetContacts, self._on_get_contacts)
        self.traj_server.start()
        self.finger_server.start()

    # ------------------------------------------------------------------ helpers
    def _camera_info(self):
        k = self.intrinsics
        info = CameraInfo()
        info.header.frame_id = OPTICAL_FRAME
        info.width, info.height = k.width, k.height
        info.distortion_model = "plumb_bob"
        info.D = [0.0] * 5
        info.K = k.matrix().reshape(-1).tolist()
        info.R = np.eye(3).reshape(-1).tolist()
        info.P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        return info

    def _sim_time(self):
        with self.lock:
            return self.sim.time

    def _in_sim_thread(self, fn):
        """Run fn() in the main loop's thread and return its result (or raise its exception).
        Creating or removing bodies must happen there: the EGL renderer's OpenGL context belongs
        to that thread, and bodies made from another thread are never drawn."""
        job = {"fn": fn, "done": threading.Event()}
        self._jobs.put(job)
        while not job["done"].wait(0.1):
            if rospy.is_shutdown():
                raise RuntimeError("shutting down")
        if "error" in job:
            raise job["error"]
        return job["result"]

    def _run_jobs(self):
        while not self._jobs.empty():
            job = self._jobs.get()
            try:
                with self.lock:
                    job["result"] = job["fn"]()
            except Exception as e:   # handed back to the caller's thread
                job["error"] = e
            job["done"].set()

    def _wait_sim(self, seconds):
        """Sleep `seconds` of sim time (the main loop advances it)."""
        end = self._sim_time() + seconds
        while not rospy.is_shutdown() and self._sim_time() < end:
            time.sleep(0.002)

    def _arm_names_order(self, names):
        """Index map from a message's joint names to ARM_JOINTS order, or raise ValueError."""
        if not names:
            return list(range(6))
        if sorted(names) != sorted(ARM_JOINTS):
            raise ValueError("joint names must be the six arm joints %s, got %s"
                             % (list(ARM_JOINTS), list(names)))
        return [list(names).index(n) for n in ARM_JOINTS]

    # ------------------------------------------------------------------ subscribers
    def _on_velocity(self, msg):
        try:
            order = self._arm_names_order(msg.name)
            if len(msg.velocity) != 6:
                raise ValueError("expected 6 velocities, got %d" % len(msg.velocity))
            qdot = [msg.velocity[i] for i in order]
            with self.lock:
                if self.traj_server.is_active():
                    raise ValueError("a trajectory is being executed")
                self.sim.set_arm_velocity(qdot)
        except ValueError as e:
            rospy.logwarn_throttle(1.0, "pybullet_bridge: joint velocity command refused: %s" % e)

    def _on_head(self, msg):
        try:
            with self.lock:
                self.sim.set_head_pan(msg.data)
        except ValueError as e:
            rospy.logwarn("pybullet_bridge: head command refused: %s" % e)

    # ------------------------------------------------------------------ actions
    def _execute_trajectory(self, goal):
        result = FollowJointTrajectoryResult()
        tol = goal.goal_tolerance or np.radians(1.0)
        settle = goal.goal_time_tolerance or 1.0
        try:
            order = self._arm_names_order(goal.trajectory.joint_names)
            points = goal.trajectory.points
            if not points:
                raise ValueError("trajectory has no points")
            times = [pt.time_from_start.to_sec() for pt in points]
            positions = []
            for pt in points:
                if len(pt.positions) != 6:
                    raise ValueError("every point needs 6 positions")
                positions.append([pt.positions[i] for i in order])
            vel = None
            if all(len(pt.velocities) == 6 for pt in points):
                vel = [[pt.velocities[i] for i in order] for pt in points]
            traj = JointTrajectory(times, positions, vel)
            with self.lock:
                self.sim.follow_trajectory(traj)
        except ValueError as e:
            rospy.logwarn("pybullet_bridge: trajectory refused: %s" % e)
            result.status = status(SimStatus.INVALID_REQUEST, str(e))
            self.traj_server.set_aborted(result, str(e))
            return
        feedback = FollowJointTrajectoryFeedback(joint_names=list(ARM_JOINTS))
        while not rospy.is_shutdown():
            with self.lock:
                active, t, q_des = self.sim.trajectory_progress()
                q = self.sim.arm_positions()
            if self.traj_server.is_preempt_requested() or not active:
                with self.lock:
                    self.sim.stop_arm()
                result.final_error = float(np.max(np.abs(q - traj.goal)))
                msg = "preempted" if active else "trajectory cancelled by another command"
                result.status = status(SimStatus.PREEMPTED, msg)
                self.traj_server.set_preempted(result, msg)
                return
            error = float(np.max(np.abs(q - traj.goal)))
            if t >= traj.duration and error <= tol:
                break
            if t >= traj.duration + settle:
                with self.lock:
                    self.sim.stop_arm()
                result.final_error = error
                msg = "goal missed by %.4f rad > tolerance %.4f rad" % (error, tol)
                result.status = status(SimStatus.TOLERANCE_VIOLATED, msg)
                self.traj_server.set_aborted(result, msg)
                return
            feedback.desired, feedback.actual, feedback.time_from_start = list(q_des), list(q), t
            self.traj_server.publish_feedback(feedback)
            self._wait_sim(0.02)
        result.final_error = error
        result.status = status(SimStatus.SUCCESS, "reached the goal within %.4f rad" % error)
        self.traj_server.set_succeeded(result, result.status.message)

    def _execute_fingers(self, goal):
        result = SetFingerPositionsResult()
        try:
            with self.lock:
                self.sim.set_fingers(goal.positions)
        except ValueError as e:
            result.status = status(SimStatus.INVALID_REQUEST, str(e))
            self.finger_server.set_aborted(result, str(e))
            return
        target = np.asarray(goal.positions, dtype=float)
        feedback = SetFingerPositionsFeedback()
        last, still_since, start = None, None, self._sim_time()
        while not rospy.is_shutdown():
            now = self._sim_time()
            with self.lock:
                f = self.sim.finger_positions()
            feedback.positions = f.tolist()
            self.finger_server.publish_feedback(feedback)
            result.positions = f.tolist()
            if self.finger_server.is_preempt_requested():
                with self.lock:
                    self.sim.set_fingers(f)
                result.status = status(SimStatus.PREEMPTED, "preempted")
                self.finger_server.set_preempted(result, "preempted")
                return
            if np.max(np.abs(f - target)) < 2.0:
                result.status = status(SimStatus.SUCCESS, "fingers at %s" % np.round(f, 1).tolist())
                self.finger_server.set_succeeded(result, result.status.message)
                return
            moving = last is None or np.max(np.abs(f - last)) > 0.05
            still_since = None if moving else (still_since or now)
            last = f
            # Stopped short of the goal for 0.3 s (on an object) or out of time: report STALLED.
            if (still_since is not None and now - still_since > 0.3) or now - start > 5.0:
                result.status = status(SimStatus.STALLED, "fingers stopped at %s before the goal"
                                       % np.round(f, 1).tolist())
                self.finger_server.set_succeeded(result, result.status.message)
                return
            self._wait_sim(0.02)

    # ------------------------------------------------------------------ services
    def _on_reset(self, req):
        name = req.arm_pose or "resting"
        if req.arm_positions:
            q, name = list(req.arm_positions), "%s rad" % np.round(req.arm_positions, 3).tolist()
        elif name in self.poses:
            q = self.poses[name]
        else:
            return ResetSimResponse(status(SimStatus.INVALID_REQUEST, "unknown pose '%s'" % name))
        try:
            self._in_sim_thread(lambda: self.sim.reset(q, remove_objects=req.remove_objects))
        except ValueError as e:
            return ResetSimResponse(status(SimStatus.INVALID_REQUEST, str(e)))
        return ResetSimResponse(status(SimStatus.SUCCESS, "reset to %s" % name))

    def _on_spawn(self, req):
        try:
            name = self._in_sim_thread(lambda: self.sim.spawn_object(
                req.object_id, req.x, req.y, req.yaw, req.name or None))
        except KeyError as e:
            return SpawnObjectResponse(status(SimStatus.UNKNOWN_OBJECT, str(e).strip("'\"")), "")
        except ValueError as e:
            return SpawnObjectResponse(status(SimStatus.INVALID_REQUEST, str(e)), "")
        return SpawnObjectResponse(status(SimStatus.SUCCESS, "spawned %s" % name), name)

    def _on_spawn_box(self, req):
        p, o = req.pose.position, req.pose.orientation
        quat = np.array([o.x, o.y, o.z, o.w], dtype=float)
        norm = float(np.linalg.norm(quat))
        values = np.r_[[p.x, p.y, p.z], quat, list(req.size)]
        if not req.name:
            return SpawnBoxResponse(status(SimStatus.INVALID_REQUEST, "a box needs a name"))
        if not np.all(np.isfinite(values)) or norm < 1e-6:
            return SpawnBoxResponse(status(SimStatus.INVALID_REQUEST,
                                           "box pose must be finite with a non-zero quaternion"))
        pose = position_quaternion_to_matrix([p.x, p.y, p.z], quat / norm)
        half = [0.5 * v for v in req.size]
        try:
            self._in_sim_thread(lambda: self.sim.spawn_box(req.name, half, pose))
        except ValueError as e:
            return SpawnBoxResponse(status(SimStatus.INVALID_REQUEST, str(e)))
        return SpawnBoxResponse(status(SimStatus.SUCCESS, "spawned box %s (%.3f x %.3f x %.3f m)"
                                       % ((req.name,) + tuple(req.size))))

    def _on_get_contacts(self, req):
        with self.lock:
            names = list(req.bodies)
            known = set(self.sim.bodies) | {c.body for c in self.sim.contact_record()}
            missing = [n for n in names if n not in known]
            if missing:
                return GetContactsResponse(status=status(SimStatus.NOT_FOUND,
                                                         "no body named %s" % missing))
            record = self.sim.contact_record(names or None, clear=req.clear)
        forces = [float(c.max_force) for c in record]
        what = ", ".join("%s-%s" % (c.link, c.body) for c in record) or "no contact"
        return GetContactsResponse(
            status(SimStatus.SUCCESS, "%d pairs touched%s: %s" % (
                len(record), " (record cleared)" if req.clear else "", what)),
            [c.link for c in record], [c.body for c in record], forces, max(forces, default=0.0))

    def _on_ground_truth(self, req):
        with self.lock:
            names = list(req.names) or self.sim.object_names()
            missing = [n for n in names if n not in self.sim.object_names()]
            if missing:
                return GetGroundTruthResponse(status=status(SimStatus.NOT_FOUND,
                                                            "no object named %s" % missing))
            poses = [to_pose(self.sim.body_pose(n)) for n in names]
            return GetGroundTruthResponse(
                status(SimStatus.SUCCESS, "%d objects" % len(names)), names, poses,
                to_pose(self.sim.hand_tool_pose()), to_pose(self.sim.camera_pose()), self.sim.time)

    # ------------------------------------------------------------------ main loop
    def _publish_joint_states(self, stamp):
        with self.lock:
            js = self.sim.joint_state()
        msg = JointState(name=list(js.names), position=js.position.tolist(),
                         velocity=js.velocity.tolist(), effort=js.effort.tolist())
        msg.header.stamp = stamp
        self.js_pub.publish(msg)

    def _publish_camera(self, stamp):
        with self.lock:
            rgb, depth, _ = self.sim.render()
        k = self.intrinsics
        for pub, info_pub, enc, arr, bpp in (
                (self.rgb_pub, self.rgb_info_pub, "rgb8", rgb, 3),
                (self.depth_pub, self.depth_info_pub, "32FC1", depth, 4)):
            img = Image(height=k.height, width=k.width, encoding=enc, is_bigendian=0,
                        step=k.width * bpp, data=np.ascontiguousarray(arr).tobytes())
            img.header.stamp, img.header.frame_id = stamp, OPTICAL_FRAME
            self.camera_info.header.stamp = stamp
            pub.publish(img)
            info_pub.publish(self.camera_info)

    def spin(self):
        dt = self.sim.config.time_step
        js_period, cam_period = 1.0 / self.p.joint_state_rate, 1.0 / self.p.camera_rate
        next_js = next_cam = 0.0
        wall0, sim0 = time.monotonic(), self._sim_time()
        while not rospy.is_shutdown():
            self._run_jobs()
            with self.lock:
                self.sim.step()
                now = self.sim.time
            stamp = rospy.Time.from_sec(now)
            self.clock_pub.publish(Clock(clock=stamp))
            if now + 1e-9 >= next_js:
                self._publish_joint_states(stamp)
                next_js += js_period
            if now + 1e-9 >= next_cam:
                self._publish_camera(stamp)
                next_cam += cam_period
            if self.p.real_time_factor > 0:
                ahead = (now - sim0) / self.p.real_time_factor - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
                elif ahead < -1.0:       # running slow: do not try to catch up in a burst
                    wall0, sim0 = time.monotonic(), now
            else:
                time.sleep(0)            # let callbacks take the lock
        self.sim.close()


def main():
    rospy.init_node("pybullet_bridge")
    try:
        params = BridgeParams.from_ros()
        bridge = PyBulletBridge(params)
    except (ValueError, RuntimeError) as e:
        rospy.logfatal("pybullet_bridge: %s" % e)
        raise SystemExit(1)
    bridge.spin()
