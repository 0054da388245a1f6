"""pybullet_bridge: the simulated robot behind the ROS interfaces of the real one.

Thin adapter over vs_grasping.sim: the Simulator, and sim.driver.SimDriver (the loop, the
trajectory and finger supervision, the test services). Publishes /clock (the stack runs on sim
time), /joint_states, head camera RGB (rgb8) and registered depth (32FC1, m, REP-118) with
camera_info (an image is rendered only while its topic or the other image topic has a
subscriber); takes arm joint velocity commands, joint trajectories (action), finger goals (action)
and head pan commands; offers /sim/* services for tests and scoring (never for the grasp stack):
reset (also rebuilds the table: height, width, depth), spawn_object, get_ground_truth,
spawn_box (static box obstacle by name), get_contacts
(which robot links touched which named bodies since the last clear, ground truth) and
pause_camera (std_srvs/SetBool: true stops the camera topics, false resumes them; fault tests).

The mobile base (issue 19; sim.base, REP-105): cmd_vel (geometry_msgs/Twist, base frame; refused
while a move_base goal drives the base), odom (nav_msgs/Odometry, odom -> base_footprint, ideal:
the simulator's true base pose) and tf odom -> base_footprint at ~base/odom_rate Hz of sim time,
base_footprint -> base_link static (identity; robot_state_publisher publishes from base_link
down), and the move_base action (move_base_msgs/MoveBaseAction: target_pose in odom, or in
base_link / base_footprint = relative to the base when the goal arrives; SUCCEEDED within the
controller's tolerances, ABORTED with the cause in the text: collision, timeout, unknown frame,
not finite, a sim/reset during the move; PREEMPTED on cancel, the base stopped at once;
feedback base_position in odom).
sim/reset also homes the base. The world frame of the simulator and of every sim/* pose (ground
truth, spawn_box) is odom: the table's fixed frame, = base_link at the base's start pose.

A trajectory or finger goal whose client node is gone (killed, or restarted: the new process did
not send it) is stopped like a cancelled one (nodes.client_watch). /diagnostics (every
~diagnostics/period s of wall time): "simulation" (clock, real-time factor, paused camera),
"joint_states" and "camera" (ages and rates of what the bridge publishes), "actions", "base"
(moving or idle, pose, refused steps and the last collision).

Parameters (private, read once, validated; sim.driver.BridgeParams documents each): ~gui,
~renderer, ~real_time_factor, ~camera_rate, ~joint_state_rate, ~camera_width, ~camera_height,
~velocity_timeout, ~depth_noise, ~initial_pose, ~table_height, ~table_width, ~table_depth,
~base/* (sim.driver.BaseParams: limits, controller, odom_rate, collision_margin),
~resume_clock, ~clock_resume_margin;
~diagnostics/* (vs_grasping.diagnostics.DiagnosticsParams, s).

Restarts (issue 16): the bridge checkpoints its sim time to ~state/clock (written by the bridge
itself, every CLOCK_CHECKPOINT_PERIOD s of wall time); a respawned bridge (sim.launch) resumes the
clock from there plus ~clock_resume_margin, so the running nodes' ROS time never runs back and
the stack goes on without a relaunch. The new simulator is a new scene: the arm at
~initial_pose, the table from the parameters, no objects.
"""
import threading
import time

import numpy as np
import rospy
import actionlib
import tf2_ros
from geometry_msgs.msg import TransformStamped, Twist
from move_base_msgs.msg import MoveBaseAction, MoveBaseFeedback, MoveBaseResult
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, SetBoolResponse

from vs_grasping import diagnostics as diag
from vs_grasping.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryFeedback,
                             FollowJointTrajectoryResult, SetFingerPositionsAction,
                             SetFingerPositionsFeedback, SetFingerPositionsResult, SimStatus)
from vs_grasping.nodes.client_watch import ClientWatch, watched_preempt
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.nodes.ros_io import (camera_info_from_intrinsics, matrix_to_pose, read_params,
                                      yaw_quaternion)
from vs_grasping.robot.names import (ARM_JOINTS, BASE_FRAME, CAMERA_OPTICAL_FRAME,
                                     FOOTPRINT_FRAME, ODOM_FRAME)
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.base import yaw_from_quaternion
from vs_grasping.sim.driver import (CLOCK_CHECKPOINT_PERIOD, BridgeParams, SimDriver, resume_time,
                                   start_simulator, trajectory_from_points)
from vs_grasping.srv import (GetContacts, GetContactsResponse, GetGroundTruth,
                             GetGroundTruthResponse, ResetSim, ResetSimResponse, SpawnBox,
                             SpawnBoxResponse, SpawnObject, SpawnObjectResponse)


CLOCK_CHECKPOINT_PARAM = "~state/clock"   # s, the last sim time this bridge checkpointed
ODOM_COVARIANCE = 1e-6      # m^2, rad^2 (diagonal): the simulator's odometry is the true pose


def status(code, message):
    return SimStatus(code=code, message=message)


class InputMonitorPaused(diag.InputMonitor):
    """The bridge's own camera output: ERROR while sim/pause_camera holds it."""

    def __init__(self, bridge, limits):
        super().__init__("camera images", limits)
        self.bridge = bridge

    def report(self, now):
        r = super().report(now)
        if self.bridge.camera_paused:
            r.level, r.message = diag.ERROR, "camera paused (sim/pause_camera)"
        return r


class PyBulletBridge:
    def __init__(self, params: BridgeParams, diagnostics: diag.DiagnosticsParams):
        self.p = params
        self.camera_paused = False
        self.poses = load_named_poses()
        checkpoint = rospy.get_param(CLOCK_CHECKPOINT_PARAM, None)
        self.start_time = resume_time(params, checkpoint)
        self.sim, self.intrinsics = start_simulator(params, self.poses, self.start_time)
        if self.start_time > 0.0:
            # respawned: the running nodes' ROS time must not run back (their timers and waits
            # would break); the scene is new (objects gone, arm at initial_pose, table from params)
            rospy.logwarn("pybullet_bridge: restarted; sim time resumes at %.3f s (the previous "
                          "simulator's last checkpoint %.3f s + %.1f s); objects must be spawned "
                          "again", self.start_time, float(checkpoint), params.clock_resume_margin)
        rospy.loginfo("pybullet_bridge: renderer %s, camera %dx%d at %.0f Hz",
                      self.sim.renderer_name, params.camera_width, params.camera_height,
                      params.camera_rate)
        self.driver = SimDriver(self.sim, is_shutdown=rospy.is_shutdown)
        # Deep queues: a slow subscriber must not make the bridge drop clock ticks or joint states.
        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=500)
        self.js_pub = rospy.Publisher("/joint_states", JointState, queue_size=200)
        self.rgb_pub = rospy.Publisher("camera/rgb/image_raw", Image, queue_size=2)
        self.rgb_info_pub = rospy.Publisher("camera/rgb/camera_info", CameraInfo, queue_size=2)
        self.depth_pub = rospy.Publisher("camera/depth_registered/image_raw", Image, queue_size=2)
        self.depth_info_pub = rospy.Publisher("camera/depth_registered/camera_info", CameraInfo,
                                              queue_size=2)
        self.camera_info = camera_info_from_intrinsics(self.intrinsics, CAMERA_OPTICAL_FRAME)
        rospy.Subscriber("arm/joint_velocity_command", JointState, self._on_velocity, queue_size=1)
        rospy.Subscriber("head/pan_command", Float64, self._on_head, queue_size=1)
        self.odom_pub = rospy.Publisher("odom", Odometry, queue_size=50)
        self.tf_broadcaster = tf2_ros.TransformBroadcaster()
        self.static_broadcaster = tf2_ros.StaticTransformBroadcaster()
        footprint = TransformStamped()
        footprint.header.frame_id, footprint.child_frame_id = FOOTPRINT_FRAME, BASE_FRAME
        footprint.header.stamp = rospy.Time.from_sec(self.driver.time())
        footprint.transform.rotation.w = 1.0
        self.static_broadcaster.sendTransform(footprint)
        rospy.Subscriber("cmd_vel", Twist, self._on_cmd_vel, queue_size=1)
        self.base_server = actionlib.SimpleActionServer("move_base", MoveBaseAction,
                                                        self._execute_move_base, auto_start=False)
        self.traj_server = actionlib.SimpleActionServer(
            "arm/follow_joint_trajectory", FollowJointTrajectoryAction, self._execute_trajectory,
            auto_start=False)
        self.finger_server = actionlib.SimpleActionServer(
            "arm/finger_positions", SetFingerPositionsAction, self._execute_fingers,
            auto_start=False)
        rospy.Service("sim/reset", ResetSim, self._on_reset)
        rospy.Service("sim/spawn_object", SpawnObject, self._on_spawn)
        rospy.Service("sim/get_ground_truth", GetGroundTruth, self._on_ground_truth)
        rospy.Service("sim/spawn_box", SpawnBox, self._on_spawn_box)
        rospy.Service("sim/get_contacts", GetContacts, self._on_get_contacts)
        rospy.Service("sim/pause_camera", SetBool, self._on_pause_camera)
        self.traj_preempted = watched_preempt(self.traj_server, ClientWatch(),
                                              "pybullet_bridge: trajectory")
        self.finger_preempted = watched_preempt(self.finger_server, ClientWatch(),
                                                "pybullet_bridge: finger goal")
        self._diagnostics(diagnostics)
        self.traj_server.start()
        self.finger_server.start()
        self.base_server.start()

    def _diagnostics(self, params):
        self.diag = NodeDiagnostics(params)
        self.js_monitor = self.diag.monitor("joint_states", "joint_states", "joint_state_age")
        self.camera_monitor = InputMonitorPaused(self, params.limits("image_age"))
        self.diag.add("camera", lambda: self.camera_monitor.report(rospy.get_time()))
        wall0, sim0 = [time.monotonic()], [rospy.get_time()]

        def simulation():
            wall, now = time.monotonic(), rospy.get_time()
            rtf = (now - sim0[0]) / max(wall - wall0[0], 1e-6)
            wall0[0], sim0[0] = wall, now
            return diag.Report(diag.OK, "real-time factor %.2f" % rtf,
                               {"real-time factor": "%.2f" % rtf, "sim time (s)": "%.2f" % now})
        self.diag.add("simulation", simulation)

        def actions():
            active = [n for n, s in (("trajectory", self.traj_server),
                                     ("fingers", self.finger_server)) if s.is_active()]
            return diag.Report(diag.OK, "active: %s" % (", ".join(active) or "none"),
                               {"trajectory active": str("trajectory" in active),
                                "finger goal active": str("fingers" in active)})
        self.diag.add("actions", actions)

        def base():
            b = self.driver.base_status()
            state = "moving" if b.moving else "idle"
            if self.base_server.is_active():
                state += " (move_base goal)"
            values = {"pose x y yaw (m, rad, odom)": "%.3f %.3f %.3f" % b.pose,
                      "twist vx vy wz (m/s, rad/s)": "%.3f %.3f %.3f" % b.twist,
                      "refused steps (collisions)": str(b.collisions)}
            message = state
            if b.collisions:
                values["last collision"] = "%s with %s at %.2f s" % (
                    b.last_collision_link, b.last_collision_body, b.last_collision_time)
                message += "; last collision: " + values["last collision"]
            return diag.Report(diag.OK, message, values)
        self.diag.add("base", base)

    def _on_pause_camera(self, req):
        self.camera_paused = bool(req.data)
        rospy.logwarn("pybullet_bridge: camera %s (sim/pause_camera)",
                      "paused" if self.camera_paused else "resumed")
        return SetBoolResponse(True, "camera %s" % ("paused" if self.camera_paused else "on"))

    # ------------------------------------------------------------------ subscribers
    def _on_velocity(self, msg):
        try:
            self.driver.set_arm_velocity(msg.name, msg.velocity, self.traj_server.is_active)
        except ValueError as e:
            rospy.logwarn_throttle(1.0, "pybullet_bridge: joint velocity command refused: %s" % e)

    def _on_cmd_vel(self, msg):
        try:
            self.driver.command_base(msg.linear.x, msg.linear.y, msg.angular.z,
                                     self.base_server.is_active)
        except ValueError as e:
            rospy.logwarn_throttle(1.0, "pybullet_bridge: cmd_vel refused: %s" % e)

    def _on_head(self, msg):
        try:
            self.driver.set_head_pan(msg.data)
        except ValueError as e:
            rospy.logwarn("pybullet_bridge: head command refused: %s" % e)

    # ------------------------------------------------------------------ actions
    def _execute_trajectory(self, goal):
        result = FollowJointTrajectoryResult()
        feedback = FollowJointTrajectoryFeedback(joint_names=list(ARM_JOINTS))

        def publish(t, q_des, q):
            feedback.desired, feedback.actual, feedback.time_from_start = list(q_des), list(q), t
            self.traj_server.publish_feedback(feedback)
        try:
            traj = trajectory_from_points(goal.trajectory.joint_names, [
                (pt.time_from_start.to_sec(), pt.positions, pt.velocities)
                for pt in goal.trajectory.points])
            r = self.driver.follow_trajectory(traj, goal.goal_tolerance, goal.goal_time_tolerance,
                                              self.traj_preempted, publish)
        except ValueError as e:
            rospy.logwarn("pybullet_bridge: trajectory refused: %s" % e)
            result.status = status(SimStatus.INVALID_REQUEST, str(e))
            self.traj_server.set_aborted(result, str(e))
            return
        result.final_error, result.status = r.final_error, status(r.code, r.message)
        {SimStatus.SUCCESS: self.traj_server.set_succeeded,
         SimStatus.PREEMPTED: self.traj_server.set_preempted}.get(
            r.code, self.traj_server.set_aborted)(result, r.message)

    def _execute_fingers(self, goal):
        result = SetFingerPositionsResult()
        feedback = SetFingerPositionsFeedback()

        def publish(f):
            feedback.positions = f.tolist()
            self.finger_server.publish_feedback(feedback)
        try:
            r = self.driver.move_fingers(goal.positions, self.finger_preempted, publish)
        except ValueError as e:
            result.status = status(SimStatus.INVALID_REQUEST, str(e))
            self.finger_server.set_aborted(result, str(e))
            return
        if r is None:                   # shutting down
            return
        result.positions, result.status = list(r.positions), status(r.code, r.message)
        (self.finger_server.set_preempted if r.code == SimStatus.PREEMPTED
         else self.finger_server.set_succeeded)(result, r.message)

    def _execute_move_base(self, goal):
        target = goal.target_pose
        p, o = target.pose.position, target.pose.orientation
        feedback = MoveBaseFeedback()
        feedback.base_position.header.frame_id = ODOM_FRAME

        def publish(pose):
            feedback.base_position.header.stamp = rospy.Time.from_sec(self.driver.time())
            feedback.base_position.pose.position.x, feedback.base_position.pose.position.y = \
                pose[0], pose[1]
            feedback.base_position.pose.orientation = yaw_quaternion(pose[2])
            self.base_server.publish_feedback(feedback)
        try:
            yaw = yaw_from_quaternion(o.x, o.y, o.z, o.w)
        except ValueError as e:
            r = None
            message = "goal orientation refused: %s" % e
        else:
            r = self.driver.move_base(target.header.frame_id, p.x, p.y, yaw,
                                      self.p.base.controller, self.base_server.is_preempt_requested,
                                      publish)
            if r is None:           # shutting down
                return
            message = r.message
        if r is not None and r.code == SimStatus.SUCCESS:
            rospy.loginfo("pybullet_bridge: move_base %s", message)
            self.base_server.set_succeeded(MoveBaseResult(), message)
        elif r is not None and r.code == SimStatus.PREEMPTED:
            self.base_server.set_preempted(MoveBaseResult(), message)
        else:
            rospy.logwarn("pybullet_bridge: move_base aborted: %s", message)
            self.base_server.set_aborted(MoveBaseResult(), message)

    # ------------------------------------------------------------------ services
    def _on_reset(self, req):
        return ResetSimResponse(status(*self.driver.reset(
            self.poses, req.arm_pose, req.arm_positions, req.remove_objects, req.table_height,
            req.table_width, req.table_depth)))

    def _on_spawn(self, req):
        code, message, name = self.driver.spawn_object(req.object_id, req.x, req.y, req.yaw,
                                                       req.name)
        return SpawnObjectResponse(status(code, message), name)

    def _on_spawn_box(self, req):
        p, o = req.pose.position, req.pose.orientation
        return SpawnBoxResponse(status(*self.driver.spawn_box(
            req.name, list(req.size), [p.x, p.y, p.z], [o.x, o.y, o.z, o.w])))

    def _on_get_contacts(self, req):
        code, message, record = self.driver.contacts(req.bodies, req.clear)
        forces = [float(c.max_force) for c in record]
        return GetContactsResponse(status(code, message), [c.link for c in record],
                                   [c.body for c in record], forces, max(forces, default=0.0))

    def _on_ground_truth(self, req):
        code, message, names, poses, hand, camera, t = self.driver.ground_truth(req.names)
        if code != SimStatus.SUCCESS:
            return GetGroundTruthResponse(status=status(code, message))
        return GetGroundTruthResponse(status(code, message), names,
                                      [matrix_to_pose(m) for m in poses], matrix_to_pose(hand),
                                      matrix_to_pose(camera), t)

    # ------------------------------------------------------------------ main loop
    def _publish_clock(self, now):
        self.clock_pub.publish(Clock(clock=rospy.Time.from_sec(now)))

    def _publish_joint_states(self, now):
        with self.driver.lock:
            js = self.sim.joint_state()
        msg = JointState(name=list(js.names), position=js.position.tolist(),
                         velocity=js.velocity.tolist(), effort=js.effort.tolist())
        msg.header.stamp = rospy.Time.from_sec(now)
        self.js_pub.publish(msg)
        self.js_monitor.tick(now)

    def _publish_odom(self, now):
        b = self.driver.base_status()
        stamp = rospy.Time.from_sec(now)
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, ODOM_FRAME
        odom.child_frame_id = FOOTPRINT_FRAME
        odom.pose.pose.position.x, odom.pose.pose.position.y = b.pose[0], b.pose[1]
        odom.pose.pose.orientation = yaw_quaternion(b.pose[2])
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = b.twist[0], b.twist[1]
        odom.twist.twist.angular.z = b.twist[2]
        for cov in (odom.pose.covariance, odom.twist.covariance):
            for i in range(6):
                cov[7 * i] = ODOM_COVARIANCE
        self.odom_pub.publish(odom)
        tf = TransformStamped()
        tf.header.stamp, tf.header.frame_id = stamp, ODOM_FRAME
        tf.child_frame_id = FOOTPRINT_FRAME
        tf.transform.translation.x, tf.transform.translation.y = b.pose[0], b.pose[1]
        tf.transform.rotation = odom.pose.pose.orientation
        self.tf_broadcaster.sendTransform(tf)

    def _publish_camera(self, now):
        if self.camera_paused:
            return
        k, stamp = self.intrinsics, rospy.Time.from_sec(now)
        if self.rgb_pub.get_num_connections() == 0 and self.depth_pub.get_num_connections() == 0:
            # nobody looks (image_pipeline's convention): the camera_info only, no render (the
            # render is most of the bridge's CPU time)
            self.camera_info.header.stamp = stamp
            self.rgb_info_pub.publish(self.camera_info)
            self.depth_info_pub.publish(self.camera_info)
            self.camera_monitor.tick(now)
            return
        with self.driver.lock:
            rgb, depth, _ = self.sim.render()
        for pub, info_pub, enc, arr, bpp in (
                (self.rgb_pub, self.rgb_info_pub, "rgb8", rgb, 3),
                (self.depth_pub, self.depth_info_pub, "32FC1", depth, 4)):
            img = Image(height=k.height, width=k.width, encoding=enc, is_bigendian=0,
                        step=k.width * bpp, data=np.ascontiguousarray(arr).tobytes())
            img.header.stamp, img.header.frame_id = stamp, CAMERA_OPTICAL_FRAME
            self.camera_info.header.stamp = stamp
            pub.publish(img)
            info_pub.publish(self.camera_info)
        self.camera_monitor.tick(now)

    def _checkpoint_clock(self):
        """Write the sim time to CLOCK_CHECKPOINT_PARAM every CLOCK_CHECKPOINT_PERIOD s of wall
        time (a respawned bridge resumes from it; roslaunch's clear_params drops it at a fresh
        launch)."""
        while not rospy.is_shutdown():
            try:
                rospy.set_param(CLOCK_CHECKPOINT_PARAM, self.driver.time())
            except Exception as e:      # master gone: nothing to checkpoint to
                rospy.logdebug_throttle(10.0, "pybullet_bridge: clock checkpoint: %s" % e)
            time.sleep(CLOCK_CHECKPOINT_PERIOD)

    def spin(self):
        threading.Thread(target=self._checkpoint_clock, name="clock_checkpoint",
                         daemon=True).start()
        self.driver.spin(self.p.real_time_factor, self._publish_clock,
                         [(1.0 / self.p.joint_state_rate, self._publish_joint_states),
                          (1.0 / self.p.base.odom_rate, self._publish_odom),
                          (1.0 / self.p.camera_rate, self._publish_camera)])


def main():
    rospy.init_node("pybullet_bridge")
    try:
        bridge = PyBulletBridge(read_params(BridgeParams, exclude=("diagnostics", "state")),
                                read_diagnostics_params())
    except (ValueError, RuntimeError) as e:
        rospy.logfatal("pybullet_bridge: %s" % e)
        raise SystemExit(1)
    bridge.spin()
