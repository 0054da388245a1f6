"""RosGraspRobot: the grasp pipeline's robot (executive.grasp_states.GraspRobot) over ROS.

Wiring only; the decisions are in vs_grasping.executive.grasp_states. Relative names:
  object_localizer/target_class (String, out), object_localizer/detection (ObjectDetection, in),
  object_localizer/target_point (PointStamped, camera frame, in) -> ~servo_target (out: g moved
  to the grasp point, the servo's goal; servo.launch's target_topic); with target tracking off
  the g measured before the arm moved is held instead (the localizer's own lock happens when
  the hand is already near and may see the fingers), published at 15 Hz,
  octomap_builder/clear, octomap_builder/enable (services), head/pan_command (Float64, out),
  /joint_states, marker_tracker/status + marker_tracker/hand_pose (in),
  pregrasp_planner/plan_and_execute and visual_servo (actions), arm/joint_velocity_command
  (zero on stop), the arm and finger actions through KinovaManipulation.
tf (believed model, robot_state_publisher): base_link <-> camera_rgb_optical_frame, hand_tool.
"""
import math
import threading

import numpy as np
import rospy
import actionlib
import tf2_ros
from geometry_msgs.msg import PointStamped, PoseStamped, Quaternion
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool

from vs_grasping.executive.grasp_states import (GraspRobot, MotionOutcome, Observation,
                                                PregraspOutcome, ServoOutcome)
from vs_grasping.executive.state_machine import Preempted
from vs_grasping.robot.geometry import matrix_to_position_quaternion
from vs_grasping.msg import (HandTracking, ObjectDetection, PlanAndExecutePregraspAction,
                             PlanAndExecutePregraspGoal, PlanningStatus, ServoStatus,
                             VisualServoAction, VisualServoGoal)
from vs_grasping.nodes.conversions import pose_to_matrix
from vs_grasping.nodes.manipulation import KinovaManipulation
from vs_grasping.nodes.octomap_builder import transform_to_matrix
from vs_grasping.planning.pregrasp import HeadModel
from vs_grasping.robot.names import ARM_JOINTS
from vs_grasping.srv import OctomapClear

BASE = "base_link"
CAMERA = "camera_rgb_optical_frame"
HAND = "hand_tool"
HEAD_JOINT = "head_pan_joint"
POLL = 0.02            # s, wait slice while polling an action or a topic
TARGET_SETTLE = 0.2    # s, a changed servo goal reaches servo_node (3 target periods at 15 Hz)


class RosGraspRobot(GraspRobot):
    def __init__(self, arm_speed_fraction=0.8, head_tolerance=0.02, action_timeout=60.0):
        self.lock = threading.Lock()
        self.urdf = rospy.get_param("robot_description")
        self.head_model = HeadModel(self.urdf)
        self.head_tolerance = head_tolerance
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf)
        self.arm = KinovaManipulation(speed_fraction=arm_speed_fraction, timeout=action_timeout)
        self.class_pub = rospy.Publisher("object_localizer/target_class", String, queue_size=2,
                                         latch=True)
        self.head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        self.servo_target_pub = rospy.Publisher("~servo_target", PointStamped, queue_size=5)
        self.velocity_pub = rospy.Publisher("arm/joint_velocity_command", JointState,
                                            queue_size=1)
        self.planner = actionlib.SimpleActionClient("pregrasp_planner/plan_and_execute",
                                                    PlanAndExecutePregraspAction)
        self.servo = actionlib.SimpleActionClient("visual_servo", VisualServoAction)
        for client, name in ((self.planner, "pregrasp_planner/plan_and_execute"),
                             (self.servo, "visual_servo")):
            if not client.wait_for_server(rospy.Duration(action_timeout)):
                raise RuntimeError("action %s not available" % name)
        self.map_clear = rospy.ServiceProxy("octomap_builder/clear", OctomapClear)
        self.map_enable = rospy.ServiceProxy("octomap_builder/enable", SetBool)
        self.object_class = ""
        self.detections = []                # (arrival time s, point base_link)
        self.hand_seen_at = -1.0            # s, arrival of the last OK hand pose
        self.offset = None                  # base_link, m: servo goal = g + offset
        self.last_target_cam = None         # g, camera frame (last received)
        self.last_hand_cam = None           # h, camera frame (last OK)
        self.servo_status = None
        self.held_target = None             # base_link, m: g held for the servo (tracking off)
        rospy.Timer(rospy.Duration(1.0 / 15.0), self._publish_held)
        rospy.Subscriber("object_localizer/detection", ObjectDetection, self._on_detection,
                         queue_size=10)
        rospy.Subscriber("object_localizer/target_point", PointStamped, self._on_target,
                         queue_size=5)
        rospy.Subscriber("marker_tracker/status", HandTracking, self._on_hand, queue_size=5)
        rospy.Subscriber("servo_status", ServoStatus, self._on_servo_status, queue_size=1)

    # ------------------------------------------------------------------ callbacks
    def _transform(self, target, source, stamp=rospy.Time(0), timeout=0.2):
        return transform_to_matrix(self.tf.lookup_transform(target, source, stamp,
                                                            rospy.Duration(timeout)))

    def _on_detection(self, msg):
        if msg.status != ObjectDetection.DETECTED or not msg.has_point or \
                msg.class_name != self.object_class:
            return
        try:
            t = self._transform(BASE, msg.header.frame_id, msg.header.stamp)
        except tf2_ros.TransformException:
            return
        p = t[:3, :3] @ np.array([msg.point.x, msg.point.y, msg.point.z]) + t[:3, 3]
        with self.lock:
            self.detections.append((rospy.get_time(), p))

    def _on_target(self, msg):
        """Live g from the localizer -> the servo goal (unless a held g is in force)."""
        g = np.array([msg.point.x, msg.point.y, msg.point.z])
        with self.lock:
            self.last_target_cam = g
            offset, held = self.offset, self.held_target
        if offset is None or held is not None:
            return
        try:
            r = self._transform(msg.header.frame_id, BASE, msg.header.stamp)[:3, :3]
        except tf2_ros.TransformException:
            return
        out = PointStamped(header=msg.header)
        out.point.x, out.point.y, out.point.z = (g + r @ offset).tolist()
        self.servo_target_pub.publish(out)

    def _publish_held(self, _event):
        """Held g (base_link, measured before the arm moved) -> the servo goal in the camera
        frame through the head's model: exact while the head stays where g was measured."""
        with self.lock:
            offset, held = self.offset, self.held_target
        if offset is None or held is None:
            return
        try:
            t = self._transform(CAMERA, BASE)
        except tf2_ros.TransformException:
            return
        out = PointStamped()
        out.header.stamp, out.header.frame_id = rospy.Time.now(), CAMERA
        out.point.x, out.point.y, out.point.z = (t[:3, :3] @ (held + offset) + t[:3, 3]).tolist()
        self.servo_target_pub.publish(out)

    def _on_hand(self, msg):
        if msg.code == HandTracking.OK:
            p = msg.pose.position
            with self.lock:
                self.hand_seen_at = rospy.get_time()
                self.last_hand_cam = np.array([p.x, p.y, p.z])

    @property
    def head_pan(self):
        """Last reported head pan (rad) or None."""
        return self.arm.latest_position(HEAD_JOINT)

    def _on_servo_status(self, msg):
        self.servo_status = msg

    # ------------------------------------------------------------------ GraspRobot
    def known_classes(self):
        return list(rospy.get_param("object_localizer/class_names", []))

    def start_localizer(self, object_class):
        with self.lock:
            self.object_class = object_class
            self.detections = []
            self.offset = None
            self.held_target = None
        self.class_pub.publish(String(object_class))

    def stop_localizer(self):
        with self.lock:
            self.object_class = ""
            self.offset = None
            self.held_target = None
        self.class_pub.publish(String(""))

    def start_mapping(self):
        self.map_clear()
        self.map_enable(True)

    def stop_mapping(self):
        self.map_enable(False)

    def turn_head(self, pan, ctx):
        moved = self.head_pan is None or abs(self.head_pan - pan) > self.head_tolerance
        self.head_pub.publish(Float64(pan))
        deadline = ctx.now() + 5.0
        while self.head_pan is None or abs(self.head_pan - pan) > self.head_tolerance:
            if ctx.now() > deadline:
                rospy.logwarn("grasp_manager: head did not reach %+.2f rad" % pan)
                break
            ctx.sleep(POLL)
        if moved and self.object_class:
            # held/locked object points are camera-frame: measure afresh from the new view
            self.class_pub.publish(String(self.object_class))

    def head_pan_towards(self, point, offset):
        return self.head_model.pan_towards(point, offset)

    def detections_since(self, t):
        with self.lock:
            return [Observation(p, 1) for (ts, p) in self.detections if ts >= t]

    def observe_target(self, ctx, frames, timeout):
        t0 = ctx.now()
        while ctx.now() - t0 < timeout:
            seen = self.detections_since(t0)
            if len(seen) >= frames:
                break
            ctx.sleep(POLL)
        seen = self.detections_since(t0)
        if not seen:
            return None
        return Observation(np.median([o.point for o in seen], axis=0), len(seen))

    def move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        goal = PlanAndExecutePregraspGoal(object_class=object_class, execute=True,
                                          exclude_approaches=[float(v) for a in exclude
                                                              for v in a])
        goal.target.header.frame_id = BASE
        goal.target.header.stamp = rospy.Time.now()
        goal.target.point.x, goal.target.point.y, goal.target.point.z = map(float, target)
        self.planner.send_goal(goal, feedback_cb=lambda f: feedback(f.state, f.message))
        self._wait(self.planner, ctx)
        r = self.planner.get_result()
        if r is None:
            return PregraspOutcome(PlanningStatus.EXECUTION_FAILED, "no result from the planner")
        grasp = pose_to_matrix(r.grasp.pose) if r.status.code == PlanningStatus.SUCCESS or \
            len(r.approach) else None
        return PregraspOutcome(r.status.code, r.status.message, tuple(r.approach), grasp,
                               r.head_pan)

    def wait_for_hand(self, ctx, timeout):
        t0 = ctx.now()
        while ctx.now() - t0 < timeout:
            if self.hand_seen_at >= t0:
                return True
            ctx.sleep(POLL)
        return False

    def believed_hand_position(self):
        return self._transform(BASE, HAND, timeout=1.0)[:3, 3]

    def hold_target(self, point):
        with self.lock:
            self.held_target = None if point is None else np.asarray(point, float)

    def set_servo_goal_offset(self, offset):
        with self.lock:
            self.offset = None if offset is None else np.asarray(offset, float)

    def visual_servo(self, ctx, stopping_distance, timeout, desired_orientation, feedback):
        # the goal point may just have changed (two-stage approach): let servo_node receive the
        # new target before the run starts, or it would judge the stage by the old one
        self._publish_held(None)
        ctx.sleep(TARGET_SETTLE)
        goal = VisualServoGoal(stopping_distance=stopping_distance, timeout=timeout)
        if desired_orientation is not None:
            r_cam_base = self._transform(CAMERA, BASE, timeout=1.0)[:3, :3]
            m = np.eye(4)
            m[:3, :3] = r_cam_base @ np.asarray(desired_orientation)
            _, q = matrix_to_position_quaternion(m)          # x, y, z, w
            goal.use_rotation = True
            goal.desired_orientation = Quaternion(*q)
        self.servo.send_goal(goal, feedback_cb=lambda f: feedback(f.error_norm))
        self._wait(self.servo, ctx)
        r = self.servo.get_result()
        if r is None:
            return ServoOutcome(ServoStatus.PREEMPTED, "PREEMPTED", "no servo result", math.nan,
                                0.0)
        return ServoOutcome(r.code, r.code_name, r.message, r.final_error, r.duration)

    def measured_error(self):
        with self.lock:
            h, g, offset, held = (self.last_hand_cam, self.last_target_cam, self.offset,
                                  self.held_target)
        try:
            t = self._transform(CAMERA, BASE)
        except tf2_ros.TransformException:
            return math.nan
        if held is not None:
            g = t[:3, :3] @ held + t[:3, 3]
        if h is None or g is None:
            return math.nan
        if offset is not None:
            g = g + t[:3, :3] @ offset
        return float(np.linalg.norm(h - g))

    def move_hand_to(self, position, ctx):
        now = self.believed_hand_position()
        return self.move_hand_relative(np.asarray(position) - now, ctx)

    def move_hand_relative(self, offset, ctx):
        out = self.arm.move_eef_relative(*np.asarray(offset, float),
                                         preempted=ctx.preempt_requested)
        return self._outcome(out, ctx)

    def set_fingers(self, closure, ctx):
        out = self.arm.set_fingers(closure, closure, closure, preempted=ctx.preempt_requested)
        return self._outcome(out, ctx)

    def go_to_named_pose(self, name, ctx):
        return self._outcome(self.arm.go_to_pose(name, preempted=ctx.preempt_requested), ctx)

    def stop_arm(self):
        for client in (self.servo, self.planner):
            client.cancel_all_goals()
        self.arm.stop()
        zero = JointState(name=list(ARM_JOINTS), velocity=[0.0] * len(ARM_JOINTS))
        zero.header.stamp = rospy.Time.now()
        self.velocity_pub.publish(zero)

    # ------------------------------------------------------------------ helpers
    def _wait(self, client, ctx):
        """Wait for an action's result; on preemption cancel the goal and raise Preempted."""
        while not client.wait_for_result(rospy.Duration(POLL)):
            if ctx.preempt_requested() or rospy.is_shutdown():
                client.cancel_goal()
                client.wait_for_result(rospy.Duration(2.0))
                raise Preempted()

    @staticmethod
    def _outcome(out, ctx):
        if ctx.preempt_requested():
            raise Preempted()
        return MotionOutcome(out.success, out.message, tuple(out.positions))
