"""RosGraspRobot: the grasp pipeline's robot (executive.grasp_states.GraspRobot) over ROS.

Wiring only: the decisions are in vs_grasping.executive.grasp_states, the bookkeeping and waiting
in executive.grasp_robot_core.GraspRobotCore. Relative names:
  object_localizer/target_class (String, out), object_localizer/detection (ObjectDetection, in),
  object_localizer/target_point (PointStamped, camera frame, in) -> ~servo_target (out: g moved
  to the grasp point, the servo's goal; servo.launch's target_topic); with target tracking off
  the g measured before the arm moved is held instead (the localizer's own lock happens when
  the hand is already near and may see the fingers), published at 15 Hz,
  octomap_builder/clear, octomap_builder/enable (services), head/pan_command (Float64, out),
  /joint_states, marker_tracker/status (in), pregrasp_planner/plan_and_execute,
  pregrasp_planner/move_to_joints and visual_servo (actions; the planner's goals carry the online
  arm correction when one is in force), arm/joint_velocity_command (zero on stop), the arm and
  fingers via KinovaManipulation; the mobile base: pregrasp_planner/choose_standing_pose
  (service) and move_base (move_base_msgs/MoveBaseAction, the navigation stack's: a goal in
  base_link, relative to where the base stands; cancelled with the arm's goals on a stop), tf
  odom -> base_footprint (REP-105) for the move it made.
Moves to a named pose (resting, tag_view) are planned: pregrasp_planner/move_to_joints, RRT-
Connect against the OctoMap; when the planner cannot answer (no map, no path, not running, the
request refused, no result) the straight joint move of KinovaManipulation.go_to_pose is made
instead, with a warning, so the arm still gets there.
tf (believed model, robot_state_publisher): base_link <-> camera_frame (the head camera's optical
frame, grasp_manager's ~camera_frame; the servo target's frame), hand_tool.
"""
import math
import threading

import numpy as np
import rospy
import actionlib
from actionlib_msgs.msg import GoalStatus
import tf2_ros
from geometry_msgs.msg import PointStamped
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool

from vs_grasping.diagnostics import constant_names
from vs_grasping.executive.grasp_robot_core import POLL, GraspRobotCore
from vs_grasping.executive.grasp_states import (MotionOutcome, PendingPregrasp, PregraspOutcome,
                                                ServoOutcome, StandingPoseOutcome)
from vs_grasping.executive.servo_target_sync import HeldStamps, TargetDelivery
from vs_grasping.executive.state_machine import Preempted
from vs_grasping.msg import (HandTracking, MoveToJointsAction, MoveToJointsGoal, ObjectDetection,
                             PlanAndExecutePregraspAction, PlanAndExecutePregraspGoal,
                             PlanningStatus, ServoStatus, VisualServoAction, VisualServoGoal)
from vs_grasping.nodes.manipulation import KinovaManipulation
from vs_grasping.nodes.ros_io import (GoalWatch, RosLogger, matrix_to_pose, pose_to_matrix,
                                      transform_to_matrix, yaw_quaternion)
from vs_grasping.planning.pregrasp import HeadModel
from vs_grasping.robot.names import (ARM_JOINTS, BASE_FRAME, CAMERA_OPTICAL_FRAME,
                                     FOOTPRINT_FRAME, HAND_FRAME, HEAD_JOINT, ODOM_FRAME)
from vs_grasping.srv import ChooseStandingPose, ChooseStandingPoseResponse, OctomapClear

TARGET_SETTLE = 0.2    # s, at most, for servo_node to report the servo goal just published
TARGET_POLL = 0.005    # s, how often that is looked at (servo_status comes every 0.01 s)
SERVO_MARGIN = 10.0    # s, a servo goal answers within its timeout plus this, or is abandoned
SERVER_LOST = -100     # ServoOutcome code (not a ServoStatus one): the servo server went away
PLANNED_MOVE_SERVER_WAIT = 1.0   # s, wait for pregrasp_planner/move_to_joints before falling back
# planned-move replies after which the straight joint move is made instead: nothing moved
STRAIGHT_FALLBACK = (PlanningStatus.NO_MAP, PlanningStatus.PLANNING_FAILED,
                     PlanningStatus.INVALID_REQUEST)
BASE_SERVER_WAIT = 1.0   # s, wait for move_base / choose_standing_pose before "not running"
CANCEL_WAIT = 2.0        # s, a cancelled pregrasp goal's answer (the planner stops the arm)
STANDING_CODES = constant_names(ChooseStandingPoseResponse)


def wait_for_result(client, ctx, limit):
    """Wait for an action's result: "" when it came, else why it will not (no status of the
    goal from its server: ros_io.GoalWatch; or no result within `limit` s; the goal is then
    cancelled and dropped). On preemption cancel the goal and raise Preempted."""
    watch, t0 = GoalWatch(client), rospy.get_time()
    while not client.wait_for_result(rospy.Duration(POLL)):
        if ctx.preempt_requested() or rospy.is_shutdown():
            client.cancel_goal()
            client.wait_for_result(rospy.Duration(2.0))
            raise Preempted()
        why = watch.gone()
        if not why and rospy.get_time() - t0 > limit:
            why = "no result within %.0f s" % limit
        if why:
            client.cancel_goal()
            client.stop_tracking_goal()
            return why
    return ""


def no_result_reason(client):
    """Why a finished wait brought no result (a restarted server forgets the goal: LOST)."""
    state = client.get_state()
    if state == GoalStatus.LOST:
        return "the action server lost the goal (it restarted)"
    return "no result (goal state %s)" % constant_names(GoalStatus).get(state, state)


class PlannerGoal(PendingPregrasp):
    """The pregrasp_planner/plan_and_execute goal just sent on `client`; wait(client, ctx,
    limit) -> "" or why no result came (wait_for_result's contract); stop_arm() stops the arm
    when it brings no answer; timeout: s, the longest wait for it."""

    def __init__(self, client, wait, stop_arm, timeout):
        self.client, self.wait_for, self.stop_arm = client, wait, stop_arm
        self.timeout = float(timeout)

    def wait(self, ctx):
        client = self.client
        why = self.wait_for(client, ctx, self.timeout)
        r = None if why else client.get_result()
        if r is None:
            self.stop_arm()
            return PregraspOutcome(PlanningStatus.EXECUTION_FAILED, "pregrasp_planner: %s; arm "
                                   "stopped" % (why or no_result_reason(client)))
        grasp = pose_to_matrix(r.grasp.pose) if r.status.code == PlanningStatus.SUCCESS or \
            len(r.approach) else None
        return PregraspOutcome(r.status.code, r.status.message, tuple(r.approach), grasp,
                               r.head_pan)

    def cancel(self):
        """The goal cancelled (the planner stops its trajectory) and its answer awaited, so the
        planner is free for the next request; a planner that does not answer in CANCEL_WAIT s
        is dropped and the arm stopped from here."""
        self.client.cancel_goal()
        if not self.client.wait_for_result(rospy.Duration(CANCEL_WAIT)):
            self.client.stop_tracking_goal()
            self.stop_arm()


class RosGraspRobot(GraspRobotCore):
    _wait = staticmethod(wait_for_result)      # how an action's result is awaited (tests fake it)

    def __init__(self, arm_speed_fraction=0.8, head_tolerance=0.02, action_timeout=60.0,
                 camera_frame=CAMERA_OPTICAL_FRAME):
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf)
        self.camera_frame = camera_frame
        arm = KinovaManipulation(speed_fraction=arm_speed_fraction, timeout=action_timeout)
        super().__init__(arm, HeadModel(rospy.get_param("robot_description"), camera_frame),
                         rospy.get_time, head_tolerance=head_tolerance,
                         logger=RosLogger("grasp_manager"))
        self.class_pub = rospy.Publisher("object_localizer/target_class", String, queue_size=2,
                                         latch=True)
        self.head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        self.servo_target_pub = rospy.Publisher("~servo_target", PointStamped, queue_size=5)
        self.held_stamps = HeldStamps()
        self.held_publish_lock = threading.Lock()    # a held goal's computation and publication
        self.target_delivery = TargetDelivery()
        self.velocity_pub = rospy.Publisher("arm/joint_velocity_command", JointState,
                                            queue_size=1)
        self.action_timeout = float(action_timeout)
        self.planner = actionlib.SimpleActionClient("pregrasp_planner/plan_and_execute",
                                                    PlanAndExecutePregraspAction)
        self.servo = actionlib.SimpleActionClient("visual_servo", VisualServoAction)
        # pregrasp_planner's too, started with plan_and_execute: not waited for here (a missing
        # one means straight joint moves, go_to_named_pose)
        self.joint_mover = actionlib.SimpleActionClient("pregrasp_planner/move_to_joints",
                                                        MoveToJointsAction)
        for client, name in ((self.planner, "pregrasp_planner/plan_and_execute"),
                             (self.servo, "visual_servo")):
            if not client.wait_for_server(rospy.Duration(action_timeout)):
                raise RuntimeError("action %s not available" % name)
        self.base = actionlib.SimpleActionClient("move_base", MoveBaseAction)   # optional
        self.standing_pose = rospy.ServiceProxy("pregrasp_planner/choose_standing_pose",
                                                ChooseStandingPose)
        self.map_clear = rospy.ServiceProxy("octomap_builder/clear", OctomapClear)
        self.map_enable = rospy.ServiceProxy("octomap_builder/enable", SetBool)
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
                not self.wants_detection(msg.class_name):
            return
        try:
            t = self._transform(BASE_FRAME, msg.header.frame_id, msg.header.stamp)
        except tf2_ros.TransformException:
            return
        self.add_detection(t[:3, :3] @ np.array([msg.point.x, msg.point.y, msg.point.z])
                           + t[:3, 3])

    def _on_target(self, msg):
        """Live g from the localizer -> the servo goal (unless a held g is in force)."""
        g = np.array([msg.point.x, msg.point.y, msg.point.z])
        offset = self.live_goal_offset(g)
        if offset is None:
            return
        try:
            r = self._transform(msg.header.frame_id, BASE_FRAME, msg.header.stamp)[:3, :3]
        except tf2_ros.TransformException:
            return
        out = PointStamped(header=msg.header)
        out.point.x, out.point.y, out.point.z = (g + r @ offset).tolist()
        self.servo_target_pub.publish(out)

    def _publish_held(self, _event):
        """Publish the held servo goal; returns its stamp (s), None when there is none. Stamps
        grow strictly and are taken with the goal under one lock: a message stamped after a goal
        change carries the new goal (servo_target_sync)."""
        with self.held_publish_lock:
            goal = self.held_servo_goal()
            if goal is None:
                return None
            stamp = self.held_stamps.next(rospy.get_time())
            out = PointStamped()
            out.header.stamp, out.header.frame_id = rospy.Time.from_sec(stamp), self.camera_frame
            out.point.x, out.point.y, out.point.z = goal.tolist()
            self.servo_target_pub.publish(out)
            return out.header.stamp.to_sec()

    def _on_servo_status(self, msg):
        self.target_delivery.on_status(msg.header.stamp.to_sec(), msg.target_age,
                                       msg.target_latency)

    def _await_servo_target(self, ctx, sent_stamp):
        """Sleep until servo_node reports the target stamped sent_stamp (s) or a later one, at
        most TARGET_SETTLE (then the run starts as it did after the fixed settle)."""
        deadline = rospy.get_time() + TARGET_SETTLE
        while not self.target_delivery.has(sent_stamp):
            left = deadline - rospy.get_time()
            if left <= 0.0:
                rospy.logwarn("grasp_manager: servo_node did not report the new servo goal "
                              "within %.2f s; servoing anyway" % TARGET_SETTLE)
                return
            ctx.sleep(min(TARGET_POLL, left))

    def _on_hand(self, msg):
        if msg.code == HandTracking.OK:
            pose = pose_to_matrix(msg.pose)
            self.hand_seen(pose[:3, 3], pose[:3, :3])

    # ------------------------------------------------------------------ GraspRobotCore's
    @property
    def head_pan(self):
        """Last reported head pan (rad) or None."""
        return self.arm.latest_position(HEAD_JOINT)

    def _command_head(self, pan):
        self.head_pub.publish(Float64(pan))

    def _announce_class(self, object_class):
        self.class_pub.publish(String(object_class))

    def _camera_from_base(self):
        try:
            return self._transform(self.camera_frame, BASE_FRAME)
        except tf2_ros.TransformException:
            return None

    # ------------------------------------------------------------------ GraspRobot
    def known_classes(self):
        return list(rospy.get_param("object_localizer/class_names", []))

    def start_mapping(self):
        self.map_clear()
        self.map_enable(True)

    def stop_mapping(self):
        self.map_enable(False)

    def move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        return self.start_move_to_pregrasp(target, object_class, exclude, ctx, feedback).wait(ctx)

    def start_move_to_pregrasp(self, target, object_class, exclude, ctx, feedback):
        """The plan_and_execute goal sent; a PlannerGoal to wait for or cancel."""
        goal = PlanAndExecutePregraspGoal(object_class=object_class, execute=True,
                                          exclude_approaches=[float(v) for a in exclude
                                                              for v in a])
        goal.target.header.frame_id = BASE_FRAME
        goal.target.header.stamp = rospy.Time.now()
        goal.target.point.x, goal.target.point.y, goal.target.point.z = map(float, target)
        self._carry_correction(goal)
        self.planner.send_goal(goal, feedback_cb=lambda f: feedback(f.state, f.message))
        return PlannerGoal(self.planner, self._wait, self.stop_arm, self.action_timeout)

    def go_to_named_pose(self, name, ctx):
        """A planned move (pregrasp_planner/move_to_joints: collision-free against the map, for
        the corrected arm when a correction is in force); the straight joint move when the
        planner cannot answer (STRAIGHT_FALLBACK, no server, no result), with a warning."""
        planned, why = self._planned_move(name, ctx)
        if planned is not None:
            return planned
        self.log.warning("planned move to '%s' not available (%s); moving straight in joint "
                         "space", name, why)
        return super().go_to_named_pose(name, ctx)

    def _carry_correction(self, goal):
        """The online arm correction in force (if any) into a planner goal: it plans and
        collision-checks for the arm where the tags showed it."""
        correction = self.arm_correction
        if correction is not None:
            goal.correct_arm, goal.arm_correction = True, matrix_to_pose(correction)

    def _planned_move(self, name, ctx):
        """(MotionOutcome, "") of the planned move, or (None, why) when none was made."""
        if not self.joint_mover.wait_for_server(rospy.Duration(PLANNED_MOVE_SERVER_WAIT)):
            return None, "pregrasp_planner/move_to_joints is not running"
        goal = MoveToJointsGoal(pose_name=name)
        self._carry_correction(goal)
        self.joint_mover.send_goal(goal)
        why = self._wait(self.joint_mover, ctx, self.action_timeout)
        r = None if why else self.joint_mover.get_result()
        if r is None:
            self.stop_arm()
            return None, "%s; arm stopped" % (why or no_result_reason(self.joint_mover))
        if ctx.preempt_requested():
            raise Preempted()
        if r.status.code in STRAIGHT_FALLBACK:
            return None, r.status.message
        if r.status.code == PlanningStatus.SUCCESS:
            self.log.info("planned move: %s", r.status.message)
        return MotionOutcome(r.status.code == PlanningStatus.SUCCESS,
                             "planned move: %s" % r.status.message), ""

    def choose_standing_pose(self, target, object_class, ctx):
        try:
            self.standing_pose.wait_for_service(BASE_SERVER_WAIT)
        except rospy.ROSException:
            return StandingPoseOutcome(None, "pregrasp_planner/choose_standing_pose is not "
                                       "running")
        # REPOSITION_BASE asks only after no pregrasp qualified here with the map
        req = self.standing_pose.request_class(object_class=object_class, here_failed=True)
        req.target.header.frame_id, req.target.header.stamp = BASE_FRAME, rospy.Time.now()
        req.target.point.x, req.target.point.y, req.target.point.z = map(float, target)
        self._carry_correction(req)
        try:
            r = self.standing_pose(req)
        except rospy.ServiceException as e:
            return StandingPoseOutcome(None, "choose_standing_pose: %s" % e)
        ctx.check_preempt()
        text = "%s (%s, %d poses in %.1f s)" % (r.message, STANDING_CODES.get(r.code, r.code),
                                                r.poses_evaluated, r.planning_time)
        goal = (r.base_goal.x, r.base_goal.y, r.base_goal.theta) \
            if r.code == ChooseStandingPoseResponse.SUCCESS else None
        return StandingPoseOutcome(goal, text, r.candidates_here, r.candidates_there)

    def move_base(self, goal, ctx):
        if not self.base.wait_for_server(rospy.Duration(BASE_SERVER_WAIT)):
            return MotionOutcome(False, "move_base is not running (no mobile base, or its "
                                 "navigation is not started)")
        x, y, yaw = (float(v) for v in goal)
        target = MoveBaseGoal()
        target.target_pose.header.frame_id = BASE_FRAME
        target.target_pose.header.stamp = rospy.Time.now()
        target.target_pose.pose.position.x, target.target_pose.pose.position.y = x, y
        target.target_pose.pose.orientation = yaw_quaternion(yaw)
        start = self._base_in_odom()
        self.base.send_goal(target)
        why = self._wait(self.base, ctx, self.action_timeout)
        state = self.base.get_state()
        end = self._base_in_odom()
        made = ()
        if start is not None and end is not None:   # the move made, in the start's base frame
            d = np.linalg.solve(start, end)
            made = (float(d[0, 3]), float(d[1, 3]), math.atan2(d[1, 0], d[0, 0]))
        if not why and state == GoalStatus.SUCCEEDED:
            return MotionOutcome(True, "", made)
        text = self.base.get_goal_status_text() if not why else why
        self.base.cancel_all_goals()
        return MotionOutcome(False, "move_base: %s (%s)" % (
            text or "no reason given", constant_names(GoalStatus).get(state, state)),
            made if made and (math.hypot(made[0], made[1]) > 0.005 or abs(made[2]) > 0.01)
            else ())

    def _base_in_odom(self):
        """4x4 base_footprint in odom, or None (no odometry)."""
        try:
            return self._transform(ODOM_FRAME, FOOTPRINT_FRAME, timeout=0.5)
        except tf2_ros.TransformException:
            return None

    def model_hand_pose(self):
        return self._transform(BASE_FRAME, HAND_FRAME, timeout=1.0)

    def visual_servo(self, ctx, stopping_distance, timeout, desired_orientation, feedback):
        # the goal point may just have changed (two-stage approach): let servo_node receive the
        # new target before the run starts, or it would judge the stage by the old one
        sent = self._publish_held(None)
        if sent is None:     # the live target (tracking on): no stamp of ours to wait for
            ctx.sleep(TARGET_SETTLE)
        else:
            self._await_servo_target(ctx, sent)
        goal = VisualServoGoal(stopping_distance=stopping_distance, timeout=timeout)
        if desired_orientation is not None:
            r_cam_base = self._transform(self.camera_frame, BASE_FRAME, timeout=1.0)[:3, :3]
            m = np.eye(4)
            m[:3, :3] = r_cam_base @ np.asarray(desired_orientation)
            goal.use_rotation = True
            goal.desired_orientation = matrix_to_pose(m).orientation     # camera frame
        t0 = rospy.get_time()
        self.servo.send_goal(goal, feedback_cb=lambda f: feedback(f.error_norm))
        why = self._wait(self.servo, ctx, timeout + SERVO_MARGIN)
        r = None if why else self.servo.get_result()
        if r is None:        # the server died or restarted: the arm must not wait for it
            self.stop_arm()
            return ServoOutcome(SERVER_LOST, "SERVER_LOST", "visual_servo: %s; arm stopped"
                                % (why or no_result_reason(self.servo)), math.nan,
                                rospy.get_time() - t0)
        return ServoOutcome(r.code, r.code_name, r.message, r.final_error, r.duration)

    def stop_arm(self):
        for client in (self.servo, self.planner, self.joint_mover, self.base):
            client.cancel_all_goals()
        self.arm.stop()
        zero = JointState(name=list(ARM_JOINTS), velocity=[0.0] * len(ARM_JOINTS))
        zero.header.stamp = rospy.Time.now()
        self.velocity_pub.publish(zero)
