"""grasp_manager: the grasp pipeline behind one service and one action.

Thin node: the states are vs_grasping.executive.grasp_states, the robot calls
vs_grasping.nodes.grasp_robot.RosGraspRobot. One request at a time; a second one during a grasp
answers BUSY at once.

Interfaces (relative names, remappable):
  service grasp_object   vs_grasping/GraspObject         the whole grasp, reply when done
  action  grasp          vs_grasping/GraspObjectAction   the same; feedback = active state,
                         servo error, message; cancel stops the arm at once (PREEMPTED)
  topic   ~state         vs_grasping/GraspState (latched) every state change
  topic   ~servo_target  geometry_msgs/PointStamped      the servo's goal (camera frame)
Parameters (private, read once, validated): the pipeline keys of config/grasp.yaml (see
GraspConfig) plus ~log_dir (episode logs and plots; "" = none), ~log_rate (Hz),
~arm_speed_fraction, ~action_timeout (s).
"""
import math
import os
import threading
import time

import numpy as np
import rospy
import actionlib
import tf2_ros

from vs_grasping.executive.episode_log import EpisodeLog
from vs_grasping.executive.grasp_states import (BUSY, CODE_NAMES, GraspConfig, PREEMPTED,
                                                SUCCESS, UNKNOWN_CLASS, build_grasp_machine,
                                                new_userdata, result_code)
from vs_grasping.msg import (GraspObjectAction, GraspObjectFeedback, GraspObjectResult,
                             GraspState, ServoStatus)
from vs_grasping.nodes.grasp_robot import BASE, HAND, RosGraspRobot
from vs_grasping.srv import GraspObject, GraspObjectResponse

NODE_KEYS = ("log_dir", "log_rate", "arm_speed_fraction", "action_timeout")


class _Logger:
    """logging.Logger-like facade over rosconsole for the ROS-free core."""

    def debug(self, msg, *a):
        rospy.logdebug("grasp_manager: " + msg, *a)

    def info(self, msg, *a):
        rospy.loginfo("grasp_manager: " + msg, *a)

    def warning(self, msg, *a):
        rospy.logwarn("grasp_manager: " + msg, *a)

    def error(self, msg, *a):
        rospy.logerr("grasp_manager: " + msg, *a)

    exception = error


class GraspManagerNode:
    def __init__(self):
        params = rospy.get_param("~", {})
        pipeline = {k: v for k, v in params.items() if k in GraspConfig.__dataclass_fields__}
        self.config = GraspConfig.from_dict(pipeline)
        self.log_dir = os.path.expanduser(str(params.get("log_dir", "")))
        self.log_rate = float(params.get("log_rate", 20.0))
        if not 0.0 < self.log_rate <= 100.0:
            raise ValueError("~log_rate = %r: must be in (0, 100] Hz" % self.log_rate)
        speed = float(params.get("arm_speed_fraction", 0.8))
        self.logger = _Logger()
        self.robot = RosGraspRobot(arm_speed_fraction=speed,
                                   action_timeout=float(params.get("action_timeout", 60.0)))
        self.busy = threading.Lock()
        self.machine = None
        self.episode = None
        self.userdata = None
        self.state_name = ""
        self.servo_error = math.nan
        self.feedback = None
        self.state_pub = rospy.Publisher("~state", GraspState, queue_size=10, latch=True)
        self._publish_state(False, "", "", "", "", "idle", 0)
        rospy.Subscriber("servo_status", ServoStatus, self._on_servo, queue_size=1)
        rospy.Service("grasp_object", GraspObject, self.on_service)
        self.action = actionlib.ActionServer("grasp", GraspObjectAction, self.on_goal,
                                             self.on_cancel, auto_start=False)
        self.action.start()
        rospy.Timer(rospy.Duration(1.0 / self.log_rate), self._sample)
        rospy.loginfo("grasp_manager ready (visual_feedback %s, use_rotation %s, logs in %s)",
                      self.config.visual_feedback, self.config.use_rotation,
                      self.log_dir or "nowhere")

    # ------------------------------------------------------------------ inputs
    def _on_servo(self, msg):
        self.servo_error = msg.error_norm if msg.active else math.nan

    def _sample(self, _event):
        episode, ud = self.episode, self.userdata
        if episode is None:
            return
        try:
            eef = self.robot.believed_hand_position()
        except tf2_ros.TransformException:
            eef = None
        target = None
        if ud is not None and ud.get("target") is not None:
            target = np.asarray(ud["target"], float)
            if ud.get("grasp_pose") is not None:
                target = np.asarray(ud["grasp_pose"])[:3, 3]
        q, qd = self.robot.arm.latest_arm_state()
        episode.sample(rospy.get_time(), self.state_name, eef=eef, target=target,
                       servo_error=self.servo_error, q=q, qd=qd)

    # ------------------------------------------------------------------ requests
    def on_service(self, req):
        r = self.run(req.object_class)
        return GraspObjectResponse(**r)

    def on_goal(self, gh):
        object_class = gh.get_goal().object_class
        if not self.busy.acquire(blocking=False):
            gh.set_rejected(GraspObjectResult(**self._reply(BUSY, "busy with another grasp",
                                                            0.0)), "busy")
            return
        gh.set_accepted()
        threading.Thread(target=self._run_goal, args=(gh, object_class), daemon=True).start()

    def _run_goal(self, gh, object_class):
        def feedback(state, message):
            gh.publish_feedback(GraspObjectFeedback(state=state, servo_error=self.servo_error,
                                                    message=message))
        self.feedback = feedback
        try:
            r = self.run(object_class, locked=True)
        finally:
            self.feedback = None
        result = GraspObjectResult(**r)
        if r["code"] == PREEMPTED:
            gh.set_canceled(result, r["message"])
        elif r["success"]:
            gh.set_succeeded(result, r["message"])
        else:
            gh.set_aborted(result, r["message"])

    def on_cancel(self, gh):
        machine = self.machine
        if machine is not None:
            rospy.logwarn("grasp_manager: cancel requested; stopping the arm")
            machine.request_preempt()
            self.robot.stop_arm()

    @staticmethod
    def _reply(code, message, duration, ud=None):
        ud = ud or {}
        return dict(success=code == SUCCESS, code=code, code_name=CODE_NAMES.get(code, str(code)),
                    message=message, final_error=float(ud.get("final_error", math.nan)),
                    duration=duration, servo_time=float(ud.get("servo_time", 0.0)),
                    recoveries=len(ud.get("recoveries", [])),
                    recovery_log=list(ud.get("recoveries", [])), log="", plot="")

    def run(self, object_class, locked=False):
        """Serve one request (service or action thread); returns the reply fields."""
        t_start = rospy.get_time()
        if not locked and not self.busy.acquire(blocking=False):
            return self._reply(BUSY, "busy with another grasp", 0.0)
        try:
            return self._run_locked(object_class, t_start)
        finally:
            self.busy.release()

    def _run_locked(self, object_class, t_start):
        object_class = (object_class or "").strip()
        known = self.robot.known_classes()
        if object_class not in known:
            return self._reply(UNKNOWN_CLASS, "unknown object class '%s' (the detector knows: "
                               "%s)" % (object_class, ", ".join(known) or "nothing yet: is "
                                        "object_localizer running?"), 0.0)
        wall0 = time.monotonic()
        ud = new_userdata(object_class)
        self.userdata = ud
        self.episode = EpisodeLog(t_start)
        machine = build_grasp_machine(self.robot, self.config, clock=rospy.get_time,
                                      sleep=rospy.sleep, logger=self.logger)
        machine.set_transition_callback(self._on_transition)
        self.machine = machine
        rospy.loginfo("grasp_manager: grasping a %s", object_class)
        try:
            outcome = machine.execute(ud)
        except Exception as e:      # a bug must not leave the arm moving or the node wedged
            rospy.logerr("grasp_manager: pipeline error: %r", e)
            outcome, ud["code"], ud["message"] = "aborted", -14, "internal error: %r" % e
        finally:
            self.machine = None
        code, message = result_code(outcome, ud)
        if code != SUCCESS:
            self.robot.stop_arm()
        self.robot.stop_localizer()
        self.robot.set_servo_goal_offset(None)
        duration = rospy.get_time() - t_start
        reply = self._reply(code, message, duration, ud)
        self.episode.event(rospy.get_time(), "result", CODE_NAMES.get(code, str(code)), message)
        reply["log"], reply["plot"] = self._write_episode(object_class, reply)
        self.episode, self.userdata, self.state_name = None, None, ""
        self._publish_state(False, object_class, "", outcome, "", message, reply["recoveries"])
        (rospy.loginfo if code == SUCCESS else rospy.logwarn)(
            "grasp_manager: %s %s in %.1f s (%.1f s wall): %s; final error %.4f m, %d "
            "recoveries", object_class, reply["code_name"], duration, time.monotonic() - wall0,
            message, reply["final_error"], reply["recoveries"])
        return reply

    def _on_transition(self, from_state, outcome, to_state, ud):
        ud_dict = ud.as_dict() if hasattr(ud, "as_dict") else dict(ud)
        self.state_name = to_state or ""
        message = "%s -> %s" % (outcome, to_state) if from_state else "start"
        if self.episode is not None:
            self.episode.event(rospy.get_time(), "state", to_state or "", message)
        self._publish_state(True, ud_dict.get("object_class", ""), to_state or "",
                            from_state or "", outcome or "", message,
                            len(ud_dict.get("recoveries", [])))
        if self.feedback is not None:
            self.feedback(to_state or "", message)

    def _publish_state(self, active, object_class, state, previous, outcome, message,
                       recoveries):
        msg = GraspState(active=active, object_class=object_class, state=state,
                         previous_state=previous, previous_outcome=outcome, message=message,
                         recoveries=recoveries)
        msg.header.stamp = rospy.Time.now()
        self.state_pub.publish(msg)

    def _write_episode(self, object_class, reply):
        if not self.log_dir or self.episode is None:
            return "", ""
        stem = "%s_%s_%d" % (time.strftime("%Y%m%d_%H%M%S"), object_class,
                             int(rospy.get_time() * 1000) % 100000)
        try:
            csv_path, _ = self.episode.write(self.log_dir, stem)
            title = "%s: %s (%s), %.1f s" % (object_class, reply["code_name"],
                                            "visual servoing" if self.config.visual_feedback
                                            else "open loop", reply["duration"])
            plot = self.episode.plot(os.path.join(self.log_dir, stem + ".png"), title=title,
                                     stopping_distance=self.config.stopping_distance)
            return csv_path, plot
        except (OSError, ValueError, RuntimeError) as e:
            rospy.logwarn("grasp_manager: episode log not written: %s", e)
            return "", ""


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
