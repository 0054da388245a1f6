"""pregrasp_planner: choose the pregrasp, plan (RRT-Connect vs the scene OctoMap), execute.

Thin node over vs_grasping.planning (pregrasp.PregraspSelector, collision.ArmCollisionChecker,
motion_planner.JointSpacePlanner). Every reply carries a vs_grasping/PlanningStatus.

Interfaces (relative names, remappable):
  service ~plan  vs_grasping/PlanPregrasp            choose + plan (+ execute if requested)
  action  ~plan_and_execute vs_grasping/PlanAndExecutePregrasp   same, with feedback and cancel
  uses    octomap_builder/get (vs_grasping/OctomapGet), param ~octomap_service
          arm/follow_joint_trajectory (via KinovaManipulation), /joint_states
          head/pan_command (std_msgs/Float64) when ~aim_head: the head is turned to the pan the
          tag visibility was checked with before the arm moves
  tf      target frame -> base_link
Parameters: the collision, pregrasp, planner and execution sections of config/planning.yaml in
the private namespace, read once and validated; robot_description (believed model).
"""
import threading

import numpy as np
import rospy
import actionlib
import tf2_ros
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64

from vs_grasping.msg import (PlanAndExecutePregraspAction, PlanAndExecutePregraspFeedback,
                             PlanAndExecutePregraspResult, PlanningStatus)
from vs_grasping.nodes.conversions import matrix_to_pose
from vs_grasping.nodes.manipulation import KinovaManipulation, shortest_goal
from vs_grasping.nodes.octomap_builder import transform_to_matrix
from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.planning.motion_planner import JointSpacePlanner
from vs_grasping.planning.params import load_params
from vs_grasping.planning.pregrasp import PregraspSelector, centre_height_from_map
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.srv import OctomapGet, PlanPregrasp, PlanPregraspResponse

FRAME = "base_link"


class _Intrinsics:
    """fx, fy, cx, cy, width, height of a sensor_msgs/CameraInfo."""

    def __init__(self, info):
        self.fx, self.fy, self.cx, self.cy = info.K[0], info.K[4], info.K[2], info.K[5]
        self.width, self.height = info.width, info.height


class PregraspPlannerNode:
    def __init__(self):
        d = {k: rospy.get_param("~" + k, {}) for k in ("collision", "pregrasp", "planner",
                                                        "execution")}
        self.params = load_params(d)
        self.octomap_service = rospy.get_param("~octomap_service", "octomap_builder/get")
        self.aim_head = bool(rospy.get_param("~aim_head", True))
        urdf = rospy.get_param("robot_description")
        self.kin = ArmKinematics(urdf, root=FRAME, tip="hand_tool")
        self.checker = ArmCollisionChecker(urdf, self.params.collision)
        intrinsics = self._camera_intrinsics()
        seeds = [load_named_poses()["ready"]] if self.params.execution.ready_seed else []
        self.selector = PregraspSelector(urdf, intrinsics, self.params.pregrasp, self.checker,
                                         seeds=seeds, logger=rospy)
        self.planner = JointSpacePlanner(self.kin, self.checker, self.params.planner,
                                         logger=rospy)
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        self.arm = KinovaManipulation(speed_fraction=self.params.planner.speed_scale)
        self.busy = threading.Lock()
        rospy.Service("~plan", PlanPregrasp, self.on_plan)
        self.action = actionlib.SimpleActionServer("~plan_and_execute",
                                                   PlanAndExecutePregraspAction,
                                                   execute_cb=self.on_action, auto_start=False)
        self.action.start()
        rospy.loginfo("pregrasp_planner ready")

    def _camera_intrinsics(self):
        from sensor_msgs.msg import CameraInfo
        try:
            info = rospy.wait_for_message("camera/rgb/camera_info", CameraInfo, timeout=10.0)
            return _Intrinsics(info)
        except rospy.ROSException:
            rospy.logwarn("pregrasp_planner: no camera_info within 10 s; using the default "
                          "640x480 intrinsics")
            return CameraIntrinsics()

    # --- the work -------------------------------------------------------------------------------
    def run(self, req, feedback=None, preempted=lambda: False):
        """Returns a dict of the reply fields (status code + message always set)."""
        out = {"code": PlanningStatus.SUCCESS, "message": "", "rule": "", "pregrasp": None,
               "grasp": None, "approach": [], "q_pregrasp": [], "head_pan": 0.0,
               "tag": -1, "planning_time": 0.0, "trajectory_duration": 0.0, "final_error": 0.0}

        def fail(code, message):
            out.update(code=code, message=message)
            rospy.logwarn("pregrasp_planner: %s", message)
            return out

        def say(state, message):
            if feedback is not None:
                feedback(state, message)

        p = req.target.point
        g = np.array([p.x, p.y, p.z])
        if not np.all(np.isfinite(g)):
            return fail(PlanningStatus.INVALID_REQUEST, "target point is not finite")
        frame = req.target.header.frame_id or FRAME
        if frame != FRAME:
            try:
                t = transform_to_matrix(self.tf_buffer.lookup_transform(
                    FRAME, frame, rospy.Time(0), rospy.Duration(1.0)))
            except (tf2_ros.LookupException, tf2_ros.ExtrapolationException,
                    tf2_ros.ConnectivityException) as e:
                return fail(PlanningStatus.INVALID_REQUEST, "target frame: %s" % e)
            g = t[:3, :3] @ g + t[:3, 3]
        half_depth = req.half_depth if req.half_depth > 0 else \
            self.params.half_depth_for(req.object_class)
        radius = req.exclusion_radius if req.exclusion_radius > 0 else self.params.exclusion_radius

        # the map, with the target's neighbourhood left out
        try:
            rospy.wait_for_service(self.octomap_service, timeout=5.0)
            reply = rospy.ServiceProxy(self.octomap_service, OctomapGet)(with_exclusions=True)
        except (rospy.ROSException, rospy.ServiceException) as e:
            return fail(PlanningStatus.NO_MAP, "map service %s: %s" % (self.octomap_service, e))
        if reply.status.code != PlanningStatus.SUCCESS:
            return fail(PlanningStatus.NO_MAP, reply.status.message)
        occ = np.array([[q.x, q.y, q.z] for q in reply.occupied]).reshape(-1, 3)
        centre = self.selector.object_centre(g, half_depth)
        table = self.params.pregrasp.table_height
        height = centre_height_from_map(occ, centre, half_depth + 0.02, table, reply.resolution)
        if height is not None and abs(height - g[2]) > 0.005:
            rospy.loginfo("pregrasp_planner: object centre height %.3f m from the map (g at "
                          "%.3f m)", height, g[2])
            g[2] = height
            centre = self.selector.object_centre(g, half_depth)
        if len(occ):
            occ = occ[np.linalg.norm(occ - centre, axis=1) >= radius]
        self.checker.set_obstacles(occ, reply.resolution)

        say("choosing", "choosing a pregrasp among the candidates")
        flat = list(req.exclude_approaches)
        if len(flat) % 3:
            return fail(PlanningStatus.INVALID_REQUEST, "exclude_approaches needs (yaw, pitch, "
                        "roll) triplets, got %d values" % len(flat))
        exclude = [flat[i:i + 3] for i in range(0, len(flat), 3)]
        choice = self.selector.select(g, half_depth=half_depth, exclude=exclude)
        if not choice.success:
            return fail(PlanningStatus.NO_PREGRASP, choice.message)
        out.update(rule=choice.rule, pregrasp=choice.pregrasp_pose, grasp=choice.grasp_pose,
                   approach=list(choice.candidate.approach),
                   q_pregrasp=list(choice.q_pregrasp), head_pan=choice.head_pan, tag=choice.tag)
        if preempted():
            return fail(PlanningStatus.PREEMPTED, "preempted before planning")

        say("planning", "RRT-Connect to the pregrasp")
        try:
            q0 = self.arm.joint_positions()
        except RuntimeError as e:
            return fail(PlanningStatus.EXECUTION_FAILED, str(e))
        if len(occ) and not self.checker.is_valid(q0):
            occ = self._clear_around_arm(q0, occ, reply.resolution)
        # the map near the target is left out: plan to a point behind the pregrasp and go the
        # last centimetres straight along the approach, so the open fingers never sweep sideways
        # into the object
        retract = self.params.execution.approach_retract
        q_goal, approach = choice.q_pregrasp, None
        if retract > 0.0:
            behind = self.selector.behind(choice, retract)
            if behind is not None:
                q_goal, approach = behind
            else:
                rospy.logwarn("pregrasp_planner: no free configuration %.2f m behind the "
                              "pregrasp; planning straight to it", retract)
        plan = self.planner.plan(q0, q_goal)
        out["planning_time"] = plan.planning_time
        if not plan.success:
            return fail(PlanningStatus.PLANNING_FAILED, plan.message)
        out["trajectory_duration"] = plan.trajectory.duration
        out["q_pregrasp"] = list(plan.trajectory.goal) if approach is None else \
            list(choice.q_pregrasp)
        if not req.execute:
            out["message"] = "%s; planned %s (%.2f s), not executed" % (
                choice.message, plan.message, plan.trajectory.duration)
            return out
        if preempted():
            return fail(PlanningStatus.PREEMPTED, "preempted before execution")

        say("executing", "moving to the pregrasp (%.1f s)" % plan.trajectory.duration)
        if self.aim_head:
            self.head_pub.publish(Float64(choice.head_pan))
        outcome = self.arm.execute(plan.trajectory,
                                   goal_tolerance=self.params.execution.goal_tolerance,
                                   preempted=preempted)
        if preempted():
            return fail(PlanningStatus.PREEMPTED, "preempted while moving; the arm was stopped")
        rospy.sleep(0.2)
        arrival = plan.trajectory.goal
        if outcome.success and approach is not None:
            outcome = self.arm.move_eef_relative(*approach, preempted=preempted)
            if preempted():
                return fail(PlanningStatus.PREEMPTED, "preempted while moving; the arm was "
                            "stopped")
            arrival = choice.q_pregrasp
        err = self._arrival_error(arrival)
        out["final_error"] = err
        if not outcome.success:
            return fail(PlanningStatus.EXECUTION_FAILED, "trajectory action: %s" % outcome.message)
        if err > self.params.execution.arrival_tolerance:
            return fail(PlanningStatus.EXECUTION_FAILED, "arm stopped %.3f rad from the pregrasp"
                        % err)
        out["message"] = "%s; executed %s, arrived within %.4f rad" % (choice.message,
                                                                      plan.message, err)
        return out

    def _arrival_error(self, q_goal):
        """Largest joint distance (rad) from /joint_states to q_goal, whole turns of the
        continuous joints ignored; inf without joint states."""
        try:
            q = self.arm.joint_positions()
        except RuntimeError:
            return float("inf")
        return float(np.max(np.abs(q - shortest_goal(q, q_goal, self.arm.continuous))))

    def _clear_around_arm(self, q0, occ, resolution):
        keep = self.checker.voxels_away_from(q0, occ, resolution)
        rospy.logwarn("pregrasp_planner: the start configuration is in collision with the map; "
                      "ignoring the %d voxels next to the arm", int(np.sum(~keep)))
        occ = occ[keep]
        self.checker.set_obstacles(occ, resolution)
        return occ

    def _locked(self, req, **kw):
        if not self.busy.acquire(blocking=False):
            return {"code": PlanningStatus.INVALID_REQUEST, "message": "busy with another request",
                    "rule": "", "pregrasp": None, "grasp": None, "approach": [], "q_pregrasp": [],
                    "head_pan": 0.0, "tag": -1, "planning_time": 0.0,
                    "trajectory_duration": 0.0, "final_error": 0.0}
        try:
            return self.run(req, **kw)
        finally:
            self.busy.release()

    @staticmethod
    def _pose(m):
        ps = PoseStamped()
        ps.header.frame_id = FRAME
        ps.header.stamp = rospy.Time.now()
        if m is not None:
            ps.pose = matrix_to_pose(m)
        return ps

    def on_plan(self, req):
        r = self._locked(req)
        return PlanPregraspResponse(
            status=PlanningStatus(code=r["code"], message=r["message"]), rule=r["rule"],
            pregrasp=self._pose(r["pregrasp"]), grasp=self._pose(r["grasp"]),
            approach=r["approach"], q_pregrasp=r["q_pregrasp"], head_pan=r["head_pan"],
            tag=r["tag"], planning_time=r["planning_time"], trajectory_duration=r["trajectory_duration"],
            final_error=r["final_error"])

    def on_action(self, goal):
        def feedback(state, message):
            self.action.publish_feedback(PlanAndExecutePregraspFeedback(state=state,
                                                                         message=message))
        r = self._locked(goal, feedback=feedback, preempted=self.action.is_preempt_requested)
        result = PlanAndExecutePregraspResult(
            status=PlanningStatus(code=r["code"], message=r["message"]), rule=r["rule"],
            pregrasp=self._pose(r["pregrasp"]), grasp=self._pose(r["grasp"]),
            approach=r["approach"], q_pregrasp=r["q_pregrasp"],
            head_pan=r["head_pan"], tag=r["tag"], planning_time=r["planning_time"],
            trajectory_duration=r["trajectory_duration"], final_error=r["final_error"])
        if r["code"] == PlanningStatus.PREEMPTED:
            self.action.set_preempted(result, r["message"])
        elif r["code"] == PlanningStatus.SUCCESS:
            self.action.set_succeeded(result, r["message"])
        else:
            self.action.set_aborted(result, r["message"])


def main():
    rospy.init_node("pregrasp_planner")
    try:
        PregraspPlannerNode()
    except (ValueError, KeyError) as e:
        rospy.logfatal("pregrasp_planner: bad parameters: %s" % e)
        raise SystemExit(2)
    rospy.spin()
