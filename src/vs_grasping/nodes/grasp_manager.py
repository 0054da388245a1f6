"""grasp_manager: the grasp pipeline behind one service and one action.

Thin node: the states are vs_grasping.executive.grasp_states, serving a request is
executive.grasp_session.GraspSession, the robot calls vs_grasping.nodes.grasp_robot.RosGraspRobot.
One request at a time; a second one during a grasp answers BUSY at once.

Interfaces (relative names, remappable):
  service grasp_object   vs_grasping/GraspObject         the whole grasp, reply when done
  action  grasp          vs_grasping/GraspObjectAction   the same; feedback = active state,
                         servo error, message; cancel stops the arm at once (PREEMPTED)
  topic   ~state         vs_grasping/GraspState (latched) every state change
  topic   ~servo_target  geometry_msgs/PointStamped      the servo's goal (camera frame)
  topic   /diagnostics   "grasp_manager: grasp" (state, last outcome; a failed request WARN),
                         "grasp_manager: calibration" (the wrist tags' hand against the arm
                         model's at the last pregrasp; WARN from ~calibration_warning m;
                         the last online arm correction as values),
                         "grasp_manager: inputs" (/joint_states and servo_status ages and rates,
                         ~diagnostics/joint_state_age_*), "grasp_manager: clock"
Parameters (private, read once, validated): the pipeline keys of config/grasp.yaml (see
GraspConfig) plus ~log_dir (episode logs and plots; "" = none), ~log_rate (Hz),
~arm_speed_fraction, ~action_timeout (s), ~camera_frame (the head camera's optical frame: the
servo target's frame and the camera <- base_link transform; a URDF link below the head pan
joint; default camera_rgb_optical_frame) (GraspManagerParams); ~diagnostics/* (s,
vs_grasping.diagnostics.DiagnosticsParams).
"""
import math
import os
import threading
from dataclasses import dataclass, fields

import rospy
import actionlib
import tf2_ros
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState

from vs_grasping import diagnostics as diag

from vs_grasping.executive.grasp_session import GraspSession
from vs_grasping.executive.grasp_states import PREEMPTED, GraspConfig
from vs_grasping.msg import (GraspObjectAction, GraspObjectFeedback, GraspObjectResult,
                             GraspState, ServoStatus)
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.nodes.grasp_robot import RosGraspRobot
from vs_grasping.nodes.ros_io import RosLogger, read_params
from vs_grasping.planning.params import check_frame_name
from vs_grasping.robot.names import CAMERA_OPTICAL_FRAME
from vs_grasping.srv import GraspObject, GraspObjectResponse


@dataclass
class GraspManagerParams:
    """The node's own keys (the others of its namespace are GraspConfig's)."""
    log_dir: str = ""                   # episode logs and plots; "" = none (~ expanded)
    log_rate: float = 20.0              # Hz, episode log samples
    arm_speed_fraction: float = 0.8     # of the joint speed limits, the pipeline's arm motions
    action_timeout: float = 60.0        # s, wait for the other nodes' actions; slack per motion
    camera_frame: str = CAMERA_OPTICAL_FRAME   # the head camera's optical frame (URDF link)

    def validate(self):
        if not 0.0 < self.log_rate <= 100.0:
            raise ValueError("~log_rate = %r: must be in (0, 100] Hz" % self.log_rate)
        check_frame_name("~camera_frame", self.camera_frame)
        self.log_dir = os.path.expanduser(self.log_dir)
        return self


NODE_KEYS = tuple(f.name for f in fields(GraspManagerParams)) + ("diagnostics",)


class GraspManagerNode:
    def __init__(self):
        self.config = read_params(GraspConfig, exclude=NODE_KEYS)
        node = read_params(GraspManagerParams, exclude=[f.name for f in fields(GraspConfig)]
                           + ["diagnostics"])
        self._diagnostics(read_diagnostics_params())
        self.log_rate = node.log_rate
        self.robot = RosGraspRobot(arm_speed_fraction=node.arm_speed_fraction,
                                   action_timeout=node.action_timeout,
                                   camera_frame=node.camera_frame)
        self.servo_error = math.nan
        self.state_pub = rospy.Publisher("~state", GraspState, queue_size=10, latch=True)
        self.session = GraspSession(self.robot, self.config, clock=rospy.get_time,
                                    sleep=rospy.sleep, publish_state=self._publish_state,
                                    log_dir=node.log_dir, logger=RosLogger("grasp_manager"))
        self.session.check_log_dir()       # an unwritable ~log_dir: one clear error at start
        self.diag.add("calibration", lambda: diag.calibration_report(
            self.session.hand_model_error, self.config.calibration_warning,
            self.session.arm_correction))
        self._publish_state(False, "", "", "", "", "idle", 0)
        rospy.Subscriber("servo_status", ServoStatus, self._on_servo, queue_size=1)
        rospy.Service("grasp_object", GraspObject, self.on_service)
        self.action = actionlib.ActionServer("grasp", GraspObjectAction, self.on_goal,
                                             self.on_cancel, auto_start=False)
        self.action.start()
        rospy.Timer(rospy.Duration(1.0 / self.log_rate), self._sample)
        rospy.loginfo("grasp_manager ready (visual_feedback %s, use_rotation %s, logs in %s)",
                      self.config.visual_feedback, self.config.use_rotation,
                      node.log_dir or "nowhere")

    def _diagnostics(self, params):
        self.last_state = None                # GraspState of the last change
        self.diag = NodeDiagnostics(params)
        self.joint_monitor = diag.InputMonitor("joint_states", params.limits("joint_state_age"))
        # servo_status comes at 100 Hz from servo_node, also when idle
        self.servo_monitor = diag.InputMonitor("servo_status", params.limits("joint_state_age"))
        rospy.Subscriber("/joint_states", JointState,
                         lambda _m: self.joint_monitor.tick(rospy.get_time()), queue_size=1)
        self.diag.add("inputs", lambda: diag.merge([m.report(rospy.get_time()) for m in
                                                    (self.joint_monitor, self.servo_monitor)]))

        def grasp():
            s = self.last_state
            if s is None:
                return diag.Report(diag.OK, "starting")
            # at the end of a request: state "", previous_state = the machine's outcome
            failed = not s.active and s.previous_state not in ("", "succeeded")
            text = ("%s %s" % (s.object_class, s.state)) if s.active else "idle"
            return diag.Report(diag.WARN if failed else diag.OK, "%s (%s)" % (text, s.message),
                               {"active": str(s.active), "state": s.state,
                                "message": s.message, "recoveries": str(s.recoveries)})
        self.diag.add("grasp", grasp)

    # ------------------------------------------------------------------ inputs
    def _on_servo(self, msg):
        self.servo_monitor.tick(rospy.get_time())
        self.servo_error = msg.error_norm if msg.active else math.nan

    def _hand_position(self):
        try:
            return self.robot.believed_hand_position()
        except tf2_ros.TransformException:
            return None

    def _sample(self, _event):
        self.session.sample(self.servo_error, self._hand_position,
                            self.robot.arm.latest_arm_state)

    # ------------------------------------------------------------------ requests
    @staticmethod
    def _fields(reply):
        """The session's reply dict -> message fields (object_position: (x, y, z) -> Point)."""
        out = dict(reply)
        out["object_position"] = Point(*out.get("object_position", (math.nan,) * 3))
        return out

    def on_service(self, req):
        return GraspObjectResponse(**self._fields(self.session.run(req.object_class,
                                                                   fixed_base=req.fixed_base)))

    def on_goal(self, gh):
        goal = gh.get_goal()
        if not self.session.try_begin():
            gh.set_rejected(GraspObjectResult(**self._fields(self.session.busy_reply())), "busy")
            return
        gh.set_accepted()
        threading.Thread(target=self._run_goal, args=(gh, goal.object_class, goal.fixed_base),
                         daemon=True).start()

    def _run_goal(self, gh, object_class, fixed_base):
        def feedback(state, message):
            gh.publish_feedback(GraspObjectFeedback(state=state, servo_error=self.servo_error,
                                                    message=message))
        r = self.session.run(object_class, locked=True, feedback=feedback,
                             fixed_base=fixed_base)
        result = GraspObjectResult(**self._fields(r))
        if r["code"] == PREEMPTED:
            gh.set_canceled(result, r["message"])
        elif r["success"]:
            gh.set_succeeded(result, r["message"])
        else:
            gh.set_aborted(result, r["message"])

    def on_cancel(self, gh):
        self.session.cancel()

    def _publish_state(self, active, object_class, state, previous, outcome, message,
                       recoveries):
        msg = GraspState(active=active, object_class=object_class, state=state,
                         previous_state=previous, previous_outcome=outcome, message=message,
                         recoveries=recoveries)
        msg.header.stamp = rospy.Time.now()
        self.last_state = msg
        self.state_pub.publish(msg)


def main():
    rospy.init_node("grasp_manager")
    try:
        GraspManagerNode()
    except (ValueError, KeyError) as e:
        rospy.logfatal("grasp_manager: bad parameters: %s" % e)
        raise SystemExit(2)
    except RuntimeError as e:
        rospy.logfatal("grasp_manager: %s" % e)
        raise SystemExit(1)
    rospy.spin()
