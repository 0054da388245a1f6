"""Serving grasp requests (ROS-free): what grasp_manager does with one /grasp_object request
around the state machine of grasp_states.

One request at a time (a second one meanwhile is answered BUSY at once); the object class is
checked against the detector's classes first (UNKNOWN_CLASS at once); the machine runs with a
fresh blackboard and an EpisodeLog; a pipeline error ends the request ABORTED (the arm stopped)
instead of leaving the node wedged; every failure stops the arm; the localizer and the servo goal
are always released; the episode log and plot are written to `log_dir` ("" = none), each file
whole or not at all; a log directory that cannot be written (read-only, full disk) is reported
once as an error and the grasps go on without logs.
The reply is a dict of vs_grasping/GraspObject's response fields (codes: grasp_states', i.e. the
generated classes' constants; object_position an (x, y, z) tuple, m, base_link, that the node
turns into a geometry_msgs/Point).

Injected: the robot (grasp_states.GraspRobot), the robot's clock (s; ROS time = sim time in
simulation) and sleep, a logging.Logger-like logger, and publish_state(active, object_class,
state, previous_state, previous_outcome, message, recoveries), called at each transition and at
the end of a request (the node publishes vs_grasping/GraspState).
"""
import ctypes
import logging
import math
import os
import tempfile
import threading
import time

import numpy as np

from vs_grasping.executive.episode_log import EpisodeLog
from vs_grasping.executive.grasp_states import (ABORTED, BUSY, CODE_NAMES, SUCCESS, UNKNOWN_CLASS,
                                                build_grasp_machine, new_userdata, object_position,
                                                result_code, shown_name)


_MALLOC_TRIM = []       # [glibc's malloc_trim or None], looked up once


def release_free_memory():
    """Hand the C heap's free pages back to the system (glibc's malloc_trim(0); nothing where
    there is no such call); True when it released some. A node serves each service call and
    action goal in a thread of its own, and glibc gives threads malloc arenas of their own: what
    a grasp allocated there and freed stayed in the process's RSS (grasp_manager rose about
    4 MB per grasp in the soak, 11.5 of 25 MB of it given back by one malloc_trim)."""
    if not _MALLOC_TRIM:
        try:
            _MALLOC_TRIM.append(ctypes.CDLL(None).malloc_trim)
        except (OSError, AttributeError):
            _MALLOC_TRIM.append(None)
    trim = _MALLOC_TRIM[0]
    return bool(trim(0)) if trim is not None else False


def grasp_reply(code, message, duration, ud=None):
    """The GraspObject response fields of a finished (or refused) request."""
    ud = ud or {}
    return dict(success=code == SUCCESS, code=code, code_name=CODE_NAMES.get(code, str(code)),
                message=message, final_error=float(ud.get("final_error", math.nan)),
                duration=duration, servo_time=float(ud.get("servo_time", 0.0)),
                recoveries=len(ud.get("recoveries", [])),
                recovery_log=list(ud.get("recoveries", [])), log="", plot="",
                object_position=object_position(ud))


class GraspSession:
    def __init__(self, robot, config, clock, sleep, publish_state, log_dir="", logger=None,
                 wall_clock=time.monotonic):
        self.robot, self.config = robot, config
        self.clock, self.sleep, self.wall_clock = clock, sleep, wall_clock
        self.publish_state = publish_state
        self.log_dir = log_dir
        self.log = logger or logging.getLogger(__name__)
        self._log_dir_failed = False        # reported the unwritable log_dir already
        self.busy = threading.Lock()
        self.machine = None
        self.episode = None
        self.userdata = None
        self.state_name = ""
        self.hand_model_error = math.nan    # m, the last calibration check's (CHECK_TAGS)
        self.arm_correction = None          # the last online correction measured (CHECK_TAGS):
                                            # {"applied": bool, "pose": [x y z roll pitch yaw]}
        self.feedback = None

    # ------------------------------------------------------------------ requests
    def try_begin(self):
        """Take the one request slot (True) or report it busy (False); run(..., locked=True)
        releases it."""
        return self.busy.acquire(blocking=False)

    def busy_reply(self):
        return grasp_reply(BUSY, "busy with another grasp", 0.0)

    def run(self, object_class, locked=False, feedback=None, fixed_base=False):
        """Serve one request; returns the reply fields. locked: try_begin() succeeded already.
        feedback(state, message): called at each transition. fixed_base: never move the base."""
        t_start = self.clock()
        if not locked and not self.try_begin():
            return self.busy_reply()
        self.feedback = feedback
        try:
            return self._run_locked(object_class, t_start, fixed_base)
        finally:
            self.feedback = None
            self.busy.release()

    def cancel(self):
        """Preempt the running request (if any) and stop the arm at once."""
        machine = self.machine
        if machine is not None:
            self.log.warning("cancel requested; stopping the arm")
            machine.request_preempt()
            self.robot.stop_arm()

    def _run_locked(self, object_class, t_start, fixed_base=False):
        object_class = (object_class or "").strip()
        known = self.robot.known_classes()
        if object_class not in known:
            return grasp_reply(UNKNOWN_CLASS, "unknown object class '%s' (the detector knows: "
                               "%s)" % (shown_name(object_class), ", ".join(known) or
                                        "nothing yet: is object_localizer running?"), 0.0)
        wall0 = self.wall_clock()
        ud = new_userdata(object_class, fixed_base)
        self.userdata = ud
        self.episode = EpisodeLog(t_start)
        machine = build_grasp_machine(self.robot, self.config, clock=self.clock,
                                      sleep=self.sleep, logger=self.log)
        machine.set_transition_callback(self._on_transition)
        self.machine = machine
        self.log.info("grasping a %s", object_class)
        try:
            outcome = machine.execute(ud)
        except Exception as e:      # a bug must not leave the arm moving or the node wedged
            self.log.error("pipeline error: %r", e)
            outcome, ud["code"], ud["message"] = "aborted", ABORTED, "internal error: %r" % e
        finally:
            self.machine = None
        code, message = result_code(outcome, ud)
        if code != SUCCESS:
            self.robot.stop_arm()
        self.robot.stop_localizer()
        self.robot.set_servo_goal_offset(None)
        duration = self.clock() - t_start
        reply = grasp_reply(code, message, duration, ud)
        self.episode.event(self.clock(), "result", CODE_NAMES.get(code, str(code)), message)
        reply["log"], reply["plot"] = self._write_episode(object_class, reply)
        self.episode, self.userdata, self.state_name = None, None, ""
        release_free_memory()        # the episode's log, plot and machine are garbage now
        self.publish_state(False, object_class, "", outcome, "", message, reply["recoveries"])
        (self.log.info if code == SUCCESS else self.log.warning)(
            "%s %s in %.1f s (%.1f s wall): %s; final error %.4f m, %d recoveries",
            object_class, reply["code_name"], duration, self.wall_clock() - wall0, message,
            reply["final_error"], reply["recoveries"])
        return reply

    def _on_transition(self, from_state, outcome, to_state, ud):
        ud_dict = ud.as_dict() if hasattr(ud, "as_dict") else dict(ud)
        self.state_name = to_state or ""
        message = "%s -> %s" % (outcome, to_state) if from_state else "start"
        if self.episode is not None:
            self.episode.event(self.clock(), "state", to_state or "", message)
            error = ud_dict.get("hand_model_error", math.nan)
            if from_state == "CHECK_TAGS" and outcome == "visible" and math.isfinite(error):
                self.hand_model_error = error
                self.episode.event(self.clock(), "calibration", "HAND_MODEL_ERROR",
                                   "wrist tags' hand %.1f mm from the arm model's" % (1000 * error))
            correction = ud_dict.get("arm_correction")
            measured = (from_state, outcome) in (("CHECK_TAGS", "visible"), ("SHOW_TAGS", "shown"))
            if measured and correction:
                pose = correction["pose"]
                self.arm_correction = correction
                self.episode.event(self.clock(), "calibration", "ARM_CORRECTION",
                                   "online arm correction %s: x y z %s mm, roll pitch yaw %s deg"
                                   % ("applied" if correction["applied"] else
                                      "NOT applied (%s)" % correction.get("why", ""),
                                      " ".join("%.1f" % (1000 * v) for v in pose[:3]),
                                      " ".join("%.2f" % math.degrees(v) for v in pose[3:])))
        self.publish_state(True, ud_dict.get("object_class", ""), to_state or "",
                           from_state or "", outcome or "", message,
                           len(ud_dict.get("recoveries", [])))
        if self.feedback is not None:
            self.feedback(to_state or "", message)

    # ------------------------------------------------------------------ episode log
    def sample(self, servo_error, hand_position, arm_state):
        """One episode-log sample while a request runs. hand_position() -> the believed hand
        position (m, base_link) or None; arm_state() -> (q, qd) or (None, None); the target is
        the servo's goal: the grasp point once chosen, else g."""
        episode, ud = self.episode, self.userdata
        if episode is None:
            return
        eef = hand_position()
        target = None
        if ud is not None and ud.get("target") is not None:
            target = np.asarray(ud["target"], float)
            if ud.get("grasp_pose") is not None:
                target = np.asarray(ud["grasp_pose"])[:3, 3]
        q, qd = arm_state()
        episode.sample(self.clock(), self.state_name, eef=eef, target=target,
                       servo_error=servo_error, q=q, qd=qd)

    def check_log_dir(self):
        """Create log_dir and try a file in it; False (reported once as an error) if episode
        logs cannot be written there. True when it is writable or there is none."""
        if not self.log_dir:
            return True
        try:
            os.makedirs(self.log_dir, exist_ok=True)
            with tempfile.TemporaryFile(dir=self.log_dir):
                pass
        except OSError as e:
            self._log_dir_unwritable(e)
            return False
        return True

    def _log_dir_unwritable(self, error):
        if self._log_dir_failed:
            self.log.debug("episode log not written: %s", error)
            return
        self._log_dir_failed = True
        self.log.error("episode logs cannot be written to %s (%s); grasps go on without logs "
                       "and plots (reported once; set ~log_dir to a writable folder)",
                       self.log_dir, getattr(error, "strerror", None) or error)

    def _write_episode(self, object_class, reply):
        if not self.log_dir or self.episode is None:
            return "", ""
        stem = "%s_%s_%d" % (time.strftime("%Y%m%d_%H%M%S"), object_class,
                             int(self.clock() * 1000) % 100000)
        try:
            csv_path, _ = self.episode.write(self.log_dir, stem)
            title = "%s: %s (%s), %.1f s" % (object_class, reply["code_name"],
                                            "visual servoing" if self.config.visual_feedback
                                            else "open loop", reply["duration"])
            plot = self.episode.plot(os.path.join(self.log_dir, stem + ".png"), title=title,
                                     stopping_distance=self.config.stopping_distance)
        except OSError as e:       # full disk, read-only or vanished folder: not the grasp's fault
            self._log_dir_unwritable(e)
            return "", ""
        except Exception as e:     # a bug in the log or plot must not cost the reply either
            self.log.error("episode log not written: %r", e)
            return "", ""
        self._log_dir_failed = False      # writable again: a later failure is reported anew
        return csv_path, plot
