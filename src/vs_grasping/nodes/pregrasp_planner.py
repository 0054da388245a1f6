"""pregrasp_planner: choose the pregrasp, plan (RRT-Connect vs the scene OctoMap), execute.

Thin node: the pipeline is vs_grasping.planning.pregrasp_pipeline.PregraspPipeline (over
pregrasp.PregraspSelector, collision.ArmCollisionChecker, motion_planner.JointSpacePlanner);
this file wires its ports to ROS. Every reply carries a vs_grasping/PlanningStatus.

Interfaces (relative names, remappable):
  service ~plan  vs_grasping/PlanPregrasp            choose + plan (+ execute if requested)
  action  ~plan_and_execute vs_grasping/PlanAndExecutePregrasp   same, with feedback and cancel
  action  ~move_to_joints vs_grasping/MoveToJoints   plan (RRT-Connect against the whole map) and
          execute a move to a joint goal: a named pose of config/arm_poses.yaml or positions;
          nothing moves without a map (NO_MAP) or a path (PLANNING_FAILED). The grasp
          pipeline's moves to named poses (resting, tag_view) come this way
  service ~choose_standing_pose vs_grasping/ChooseStandingPose   where the mobile base should
          stand for the object (planning/standing_pose.py over the pregrasp choice's count of
          qualifying candidates, the table's plane and near edge from the surface service):
          base_goal in the current base_link; nothing moves (the grasp pipeline sends it to
          move_base). One request at a time across the four (another meanwhile:
          INVALID_REQUEST, busy)
  uses    octomap_builder/get (vs_grasping/OctomapGet), param ~octomap_service
          octomap_builder/get_support_surface (vs_grasping/GetSupportSurface), param
          ~pregrasp/surface_service ("" = none): the table under the object point; without an
          answer the prior ~pregrasp/table_height is used (warned)
          arm/follow_joint_trajectory (via KinovaManipulation), /joint_states
          head/pan_command (std_msgs/Float64) when ~aim_head: the head is turned to the pan the
          tag visibility was checked with before the arm moves
          camera/rgb/camera_info (once, at start: the intrinsics of the tag visibility check)
  tf      target frame -> base_link
  A request (either action's) with correct_arm plans for the arm moved by its arm_correction (the grasp
  pipeline's online correction: the model rebuilt with it, kept while requests bring the same).
  /diagnostics  "pregrasp_planner: requests" (active or idle, the last reply's code: a failure
          WARN, planning time against ~diagnostics/latency_* x 100), "pregrasp_planner: inputs"
          (/joint_states age and rate), "clock"
A plan_and_execute goal whose client node is gone (killed, or restarted) is preempted: its
trajectory is cancelled and the arm stopped (nodes.client_watch).
Parameters: the collision, pregrasp, planner, execution and standing_pose sections of
config/planning.yaml in
the private namespace plus ~octomap_service, ~aim_head and ~camera_frame (the head camera's
optical frame, a URDF link below the head pan joint; default camera_rgb_optical_frame), read
once and validated (planning.params.PregraspPlannerParams); ~diagnostics/* (vs_grasping.
diagnostics.DiagnosticsParams, s); robot_description (believed model).
"""
import numpy as np
import rospy
import actionlib
import tf2_ros
from geometry_msgs.msg import Pose2D, PointStamped, PoseStamped
from sensor_msgs.msg import CameraInfo
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from vs_grasping import diagnostics as diag

from vs_grasping.msg import (MoveToJointsAction, MoveToJointsFeedback, MoveToJointsResult,
                             PlanAndExecutePregraspAction, PlanAndExecutePregraspFeedback,
                             PlanAndExecutePregraspResult, PlanningStatus)
from vs_grasping.nodes.client_watch import ClientWatch, watched_preempt
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.nodes.manipulation import KinovaManipulation
from vs_grasping.nodes.ros_io import (RosLogger, intrinsics_from_camera_info, matrix_to_pose,
                                      pose_to_matrix, read_params, support_surface_from_msg,
                                      transform_to_matrix)
from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.planning.motion_planner import JointSpacePlanner
from vs_grasping.planning.params import PregraspPlannerParams
from vs_grasping.planning.pregrasp import PregraspSelector
from vs_grasping.planning.pregrasp_pipeline import (JointGoalRequest, MapSnapshot,
                                                    MapUnavailable, PregraspPipeline,
                                                    PregraspRequest, SceneMap,
                                                    StandingPoseRequest)
from vs_grasping.robot.arm_calibration import urdf_with_arm_correction
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.names import BASE_FRAME, HAND_FRAME
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.srv import (ChooseStandingPose, ChooseStandingPoseResponse, GetSupportSurface,
                             OctomapGet, PlanPregrasp, PlanPregraspResponse)

NAME = "pregrasp_planner"


class OctomapServiceMap(SceneMap):
    """The scene map from octomap_builder's get service, exclusions applied."""

    def __init__(self, service):
        self.service = service

    def get(self):
        try:
            rospy.wait_for_service(self.service, timeout=5.0)
            reply = rospy.ServiceProxy(self.service, OctomapGet)(with_exclusions=True)
        except (rospy.ROSException, rospy.ServiceException) as e:
            raise MapUnavailable("map service %s: %s" % (self.service, e)) from None
        if reply.status.code != PlanningStatus.SUCCESS:
            raise MapUnavailable(reply.status.message)
        occupied = np.array([[q.x, q.y, q.z] for q in reply.occupied]).reshape(-1, 3)
        return MapSnapshot(occupied, reply.resolution)


class SupportSurfaceService:
    """The pipeline's surface port: octomap_builder's get_support_surface under a point."""

    def __init__(self, service, timeout):
        self.service, self.timeout = service, timeout

    def __call__(self, point):
        try:
            rospy.wait_for_service(self.service, timeout=self.timeout)
            below = PointStamped()
            below.header.frame_id = BASE_FRAME
            below.point.x, below.point.y, below.point.z = (float(v) for v in point)
            reply = rospy.ServiceProxy(self.service, GetSupportSurface)(has_below=True,
                                                                        below=below)
        except (rospy.ROSException, rospy.ServiceException) as e:
            raise LookupError("service %s: %s" % (self.service, e)) from None
        if reply.status.code != PlanningStatus.SUCCESS:
            raise LookupError(reply.status.message)
        return support_surface_from_msg(reply.surface)


def goal_correction(msg):
    """A request's online arm correction (4x4, base_link) or None (correct_arm false)."""
    return pose_to_matrix(msg.arm_correction) if msg.correct_arm else None


class PregraspPlannerNode:
    def __init__(self):
        self.params = read_params(PregraspPlannerParams, exclude=("octomap", "diagnostics"))
        self._diagnostics(read_diagnostics_params())
        log = RosLogger(NAME)
        urdf = rospy.get_param("robot_description")
        intrinsics = self._camera_intrinsics()
        poses = load_named_poses()
        seeds = [poses["ready"]] if self.params.execution.ready_seed else []

        def models(model_urdf):
            """(selector, checker, planner) over one model (the believed one, or it with an
            online arm correction: rebuilt in about 0.1 s)."""
            kin = ArmKinematics(model_urdf, root=BASE_FRAME, tip=HAND_FRAME)
            checker = ArmCollisionChecker(model_urdf, self.params.collision)
            selector = PregraspSelector(model_urdf, intrinsics, self.params.pregrasp, checker,
                                        seeds=seeds, logger=log,
                                        camera_frame=self.params.camera_frame)
            return selector, checker, JointSpacePlanner(kin, checker, self.params.planner,
                                                        logger=log)
        selector, checker, planner = models(urdf)
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        arm = KinovaManipulation(speed_fraction=self.params.planner.speed_scale)
        self.pipeline = PregraspPipeline(
            self.params, selector, checker, planner, arm,
            OctomapServiceMap(self.params.octomap_service), sleep=rospy.sleep,
            frames=self._base_from,
            aim_head=(lambda pan: head_pub.publish(Float64(pan))) if self.params.aim_head
            else None, logger=log,
            surface_source=SupportSurfaceService(self.params.pregrasp.surface_service,
                                                 self.params.pregrasp.surface_timeout)
            if self.params.pregrasp.surface_service else None,
            corrected_models=lambda c: models(urdf_with_arm_correction(urdf, c)),
            named_poses=poses)
        rospy.Service("~plan", PlanPregrasp, self.on_plan)
        rospy.Service("~choose_standing_pose", ChooseStandingPose, self.on_choose_standing_pose)
        self.action = actionlib.SimpleActionServer("~plan_and_execute",
                                                   PlanAndExecutePregraspAction,
                                                   execute_cb=self.on_action, auto_start=False)
        self.preempted = watched_preempt(self.action, ClientWatch(), NAME)
        self.joints_action = actionlib.SimpleActionServer("~move_to_joints", MoveToJointsAction,
                                                          execute_cb=self.on_move_to_joints,
                                                          auto_start=False)
        self.joints_preempted = watched_preempt(self.joints_action, ClientWatch(), NAME)
        self.action.start()
        self.joints_action.start()
        rospy.loginfo("pregrasp_planner ready")

    def _diagnostics(self, params):
        self.active, self.last_reply = False, None       # (code, message, planning time s)
        self.diag = NodeDiagnostics(params)
        joints = diag.InputMonitor("joint_states", params.limits("joint_state_age"))
        rospy.Subscriber("/joint_states", JointState, lambda _m: joints.tick(rospy.get_time()),
                         queue_size=1)
        self.diag.add("inputs", lambda: joints.report(rospy.get_time()))
        latency = params.limits("latency")
        slow = diag.Limits(latency.warn * 100, latency.error * 100)     # planning takes seconds
        names = diag.constant_names(PlanningStatus)

        def requests():
            code, message, seconds = self.last_reply or (None, "", None)
            fails = [c for c in names if c not in (PlanningStatus.SUCCESS,
                                                   PlanningStatus.PREEMPTED)]
            r = diag.merge([diag.code_report("last reply", code, names.get(code, str(code)),
                                             message, warn_codes=fails),
                            diag.latency_report("planning time", seconds, slow)])
            r.values["active"] = str(self.active)
            return r
        self.diag.add("requests", requests)

    def _served(self, r):
        self.last_reply = (r.code, r.message, r.planning_time)
        return r

    @staticmethod
    def _camera_intrinsics():
        try:
            info = rospy.wait_for_message("camera/rgb/camera_info", CameraInfo, timeout=10.0)
            return intrinsics_from_camera_info(info)
        except rospy.ROSException:
            rospy.logwarn("pregrasp_planner: no camera_info within 10 s; using the default "
                          "640x480 intrinsics")
            return CameraIntrinsics()

    def _base_from(self, frame):
        """4x4 pose of `frame` in base_link (the pipeline's frames port)."""
        try:
            return transform_to_matrix(self.tf_buffer.lookup_transform(
                BASE_FRAME, frame, rospy.Time(0), rospy.Duration(1.0)))
        except (tf2_ros.LookupException, tf2_ros.ExtrapolationException,
                tf2_ros.ConnectivityException) as e:
            raise LookupError(str(e)) from None

    # --- requests -------------------------------------------------------------------------------
    @staticmethod
    def _request(msg):
        p = msg.target.point
        return PregraspRequest(target=(p.x, p.y, p.z), frame=msg.target.header.frame_id,
                               object_class=msg.object_class, half_depth=msg.half_depth,
                               exclusion_radius=msg.exclusion_radius,
                               exclude_approaches=list(msg.exclude_approaches),
                               execute=msg.execute, arm_correction=goal_correction(msg))

    @staticmethod
    def _pose(m):
        ps = PoseStamped()
        ps.header.frame_id = BASE_FRAME
        ps.header.stamp = rospy.Time.now()
        if m is not None:
            ps.pose = matrix_to_pose(m)
        return ps

    def _fields(self, r):
        """The reply fields shared by the service's response and the action's result."""
        return dict(status=PlanningStatus(code=r.code, message=r.message), rule=r.rule,
                    pregrasp=self._pose(r.pregrasp), grasp=self._pose(r.grasp),
                    approach=r.approach, q_pregrasp=r.q_pregrasp, head_pan=r.head_pan,
                    tag=r.tag, planning_time=r.planning_time,
                    trajectory_duration=r.trajectory_duration, final_error=r.final_error)

    def _serve(self, serve, request, **kwargs):
        """One request through the pipeline, shown active on /diagnostics meanwhile; the reply
        kept for them."""
        self.active = True
        try:
            return self._served(serve(request, **kwargs))
        finally:
            self.active = False

    @staticmethod
    def _conclude(server, result, r):
        """End an action's goal as its reply's code says."""
        if r.code == PlanningStatus.PREEMPTED:
            server.set_preempted(result, r.message)
        elif r.code == PlanningStatus.SUCCESS:
            server.set_succeeded(result, r.message)
        else:
            server.set_aborted(result, r.message)

    def on_plan(self, req):
        r = self._serve(self.pipeline.serve, self._request(req))
        return PlanPregraspResponse(**self._fields(r))

    def on_choose_standing_pose(self, req):
        p = req.target.point
        r = self.pipeline.serve_standing_pose(StandingPoseRequest(
            target=(p.x, p.y, p.z), frame=req.target.header.frame_id,
            object_class=req.object_class, arm_correction=goal_correction(req),
            here_failed=req.here_failed))
        x, y, theta = r.goal
        return ChooseStandingPoseResponse(code=r.code, message=r.message,
                                          base_goal=Pose2D(x=x, y=y, theta=theta),
                                          candidates_here=r.count_here,
                                          candidates_there=r.count_there,
                                          poses_evaluated=r.poses_evaluated,
                                          planning_time=r.planning_time)

    def on_action(self, goal):
        def feedback(state, message):
            self.action.publish_feedback(PlanAndExecutePregraspFeedback(state=state,
                                                                         message=message))
        r = self._serve(self.pipeline.serve, self._request(goal), feedback=feedback,
                        preempted=self.preempted)
        self._conclude(self.action, PlanAndExecutePregraspResult(**self._fields(r)), r)

    def on_move_to_joints(self, goal):
        def feedback(state, message):
            self.joints_action.publish_feedback(MoveToJointsFeedback(state=state,
                                                                     message=message))
        req = JointGoalRequest(pose_name=goal.pose_name, positions=list(goal.positions),
                               arm_correction=goal_correction(goal))
        r = self._serve(self.pipeline.serve_joint_goal, req, feedback=feedback,
                        preempted=self.joints_preempted)
        self._conclude(self.joints_action,
                       MoveToJointsResult(status=PlanningStatus(code=r.code, message=r.message),
                                          goal=r.goal, planning_time=r.planning_time,
                                          trajectory_duration=r.trajectory_duration,
                                          final_error=r.final_error), r)


def main():
    rospy.init_node(NAME)
    try:
        PregraspPlannerNode()
    except (ValueError, KeyError) as e:
        rospy.logfatal("pregrasp_planner: bad parameters: %s" % e)
        raise SystemExit(2)
    rospy.spin()
