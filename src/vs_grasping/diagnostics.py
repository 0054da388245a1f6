"""Health rules of the nodes' /diagnostics: input ages and rates, processing latency, status
codes -> OK / WARN / ERROR with a short message. ROS-free (the nodes wire it to
diagnostic_updater in nodes.diagnostics_ros); every time is in seconds of the caller's clock
(the ROS clock in the nodes, i.e. sim time under use_sim_time).

Levels are diagnostic_msgs/DiagnosticStatus's bytes: OK 0, WARN 1, ERROR 2 (STALE 3 unused).
"""
import collections
import math
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}


@dataclass
class Limits:
    """A value (age or latency, s) at or above `warn` is WARN, at or above `error` ERROR."""
    warn: float
    error: float

    def validate(self, name="limits"):
        if not (0.0 < self.warn <= self.error) or not math.isfinite(self.error):
            raise ValueError("%s: need 0 < warn <= error (finite, s), got warn %r, error %r"
                             % (name, self.warn, self.error))
        return self

    def level(self, value):
        if value is None or not math.isfinite(value) or value >= self.error:
            return ERROR
        return WARN if value >= self.warn else OK


@dataclass
class DiagnosticsParams:
    """The nodes' ~diagnostics/* parameters (every one in seconds; each node uses the limits of
    its own inputs). Ages are since a message ARRIVED, on the ROS clock."""
    period: float = 0.5                # s of wall time between /diagnostics messages
    image_age_warn: float = 0.5        # s since the last camera image: WARN (15 Hz = 0.067 s)
    image_age_error: float = 1.0       # s: ERROR, and the node reports "no camera image"
    joint_state_age_warn: float = 0.1  # s since the last /joint_states (100 Hz = 0.01 s)
    joint_state_age_error: float = 0.5
    hand_pose_age_warn: float = 0.5    # s since the last hand pose (servo_node's input)
    hand_pose_age_error: float = 2.0
    latency_warn: float = 0.3          # s of processing per image (detector, tracker): WARN
    latency_error: float = 1.0         # s: ERROR
    clock_stall: float = 3.0           # s of wall time without the ROS clock moving: ERROR

    def validate(self):
        if not 0.05 <= self.period <= 10.0:
            raise ValueError("~diagnostics/period = %r: must be in [0.05, 10] s" % self.period)
        if not self.clock_stall > 0.0:
            raise ValueError("~diagnostics/clock_stall = %r: must be > 0 s" % self.clock_stall)
        for name in ("image_age", "joint_state_age", "hand_pose_age", "latency"):
            self.limits(name)
        return self

    def limits(self, name) -> Limits:
        """Limits of `name` ("image_age", "joint_state_age", "hand_pose_age", "latency")."""
        return Limits(getattr(self, name + "_warn"), getattr(self, name + "_error")).validate(
            "~diagnostics/%s_warn, _error" % name)


@dataclass
class Report:
    """One diagnostic status: level, message and key/value pairs (values as strings)."""
    level: int
    message: str
    values: Dict[str, str] = field(default_factory=dict)


def worst(levels: Sequence[int]) -> int:
    return max(levels, default=OK)


def fmt(value, unit=""):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "none"
    return ("%.3f %s" % (value, unit)).strip()


class InputMonitor:
    """Arrivals of one input stream: age of the newest, rate over the last `window` s, and the
    age's level against `limits`. Thread-safe enough for one writer and one reader (deque)."""

    def __init__(self, name: str, limits: Limits, window: float = 2.0):
        self.name, self.limits, self.window = name, limits.validate(name), float(window)
        self.arrivals = collections.deque(maxlen=512)

    def tick(self, now: float):
        self.arrivals.append(float(now))

    def age(self, now: float) -> Optional[float]:
        """s since the newest arrival (None: nothing yet); a clock that jumped back gives 0."""
        if not self.arrivals:
            return None
        return max(0.0, now - self.arrivals[-1])

    def rate(self, now: float) -> float:
        """Hz: arrivals in the last `window` s (0 when fewer than 2)."""
        recent = [t for t in list(self.arrivals) if now - self.window < t <= now]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / max(recent[-1] - recent[0], 1e-9)

    def report(self, now: float) -> Report:
        age = self.age(now)
        level = self.limits.level(age)
        if age is None:
            message = "%s: none received yet" % self.name
        elif level == OK:
            message = "%s: %.1f Hz" % (self.name, self.rate(now))
        else:
            message = "%s: none for %.2f s" % (self.name, age)
        return Report(level, message, {self.name + " age (s)": fmt(age),
                                       self.name + " rate (Hz)": "%.2f" % self.rate(now)})


class ClockWatch:
    """Says when the ROS clock stopped (no /clock: the simulator died): its time has not moved
    for `stall` s of wall time."""

    def __init__(self, stall: float):
        self.stall = float(stall)
        self.last_ros, self.moved_wall = None, None

    def report(self, ros_now: float, wall_now: float) -> Report:
        if self.last_ros is None or ros_now != self.last_ros:
            self.last_ros, self.moved_wall = ros_now, wall_now
        still = wall_now - self.moved_wall
        if still >= self.stall:
            return Report(ERROR, "the ROS clock has not moved for %.1f s (no /clock?)" % still,
                          {"clock still (s, wall)": "%.1f" % still})
        return Report(OK, "clock running", {"clock still (s, wall)": "%.1f" % still})


def latency_report(name: str, latency: Optional[float], limits: Limits) -> Report:
    """Processing time of the last item (s; None: none yet, reported OK: nothing to judge)."""
    if latency is None:
        return Report(OK, "%s: nothing processed yet" % name, {name + " (s)": "none"})
    level = limits.level(latency)
    return Report(level, "%s %.3f s%s" % (name, latency, "" if level == OK else " (slow)"),
                  {name + " (s)": fmt(latency)})


def code_report(name: str, code: Optional[int], code_name: str, message: str,
                warn_codes: Sequence[int] = (), error_codes: Sequence[int] = ()) -> Report:
    """A node's last status code -> level: in error_codes ERROR, in warn_codes WARN, else OK
    (None: no status yet, OK)."""
    if code is None:
        return Report(OK, "%s: no result yet" % name, {name: "none"})
    level = ERROR if code in error_codes else WARN if code in warn_codes else OK
    text = "%s %s" % (name, code_name) + (": %s" % message if message else "")
    return Report(level, text, {name: "%s (%d)" % (code_name, code)})


def calibration_report(hand_model_error: float, warning: float, correction=None) -> Report:
    """The last calibration check (m between the wrist tags' hand and the arm model's at a
    pregrasp; NaN: none yet, OK): at or above `warning` m WARN (the mounts moved). correction:
    the grasp pipeline's last online correction ({"applied": bool, "pose": x y z roll pitch yaw
    m, rad}) or None, shown as values."""
    values = {}
    if correction:
        values["online correction (x y z m, roll pitch yaw rad)"] = " ".join(
            "%.4f" % v for v in correction["pose"])
        values["online correction applied"] = str(bool(correction["applied"]))
    if not math.isfinite(hand_model_error):
        return Report(OK, "calibration: not checked yet", dict(values, **{
            "hand model error (m)": "none"}))
    drifted = hand_model_error >= warning
    return Report(WARN if drifted else OK, "calibration: the wrist tags put the hand %.1f mm "
                  "from the arm model's%s" % (1000 * hand_model_error,
                                              " (drifted: measure the arm and camera mounts, "
                                              "rosrun vs_grasping calibrate_arm_mount --execute)"
                                              if drifted else ""),
                  dict(values, **{"hand model error (m)": fmt(hand_model_error)}))


def merge(reports: Sequence[Report]) -> Report:
    """One status of several: the worst level; the message of the worst ones joined (all of
    them when everything is OK); every value."""
    level = worst([r.level for r in reports])
    values: Dict[str, str] = {}
    for r in reports:
        values.update(r.values)
    message = "; ".join(r.message for r in reports if r.level == level)
    return Report(level, message, values)


def constant_names(msg_class) -> Dict[int, str]:
    """{value: name} of a generated message class's integer constants (its status codes)."""
    return {v: k for k, v in vars(msg_class).items() if k.isupper() and isinstance(v, int)}


def level_name(level: int) -> str:
    return LEVEL_NAMES.get(level, str(level))

