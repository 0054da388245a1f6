"""The nodes' /diagnostics: vs_grasping.diagnostics' rules (ROS-free) behind diagnostic_updater.

NodeDiagnostics(params) makes one diagnostic_updater.Updater; each task is a callable returning a
diagnostics.Report, evaluated on the ROS clock. The statuses go out every ~diagnostics/period s of
WALL time from a thread of their own (a stopped /clock must not stop the report that says so),
always with a "clock" task (ClockWatch); `before_update` callables run first (e.g. a node's
"no camera image" status). Status names: "<node>: <task>".
Parameters: ~diagnostics/* (vs_grasping.diagnostics.DiagnosticsParams, seconds).
"""
import threading
import time

import diagnostic_updater
import rospy

from vs_grasping.diagnostics import ClockWatch, DiagnosticsParams, InputMonitor
from vs_grasping.nodes.ros_io import read_params

NAMESPACE = "~diagnostics"


def read_diagnostics_params() -> DiagnosticsParams:
    return read_params(DiagnosticsParams, NAMESPACE)


class NodeDiagnostics:
    def __init__(self, params: DiagnosticsParams, hardware_id="vs_grasping"):
        self.p = params
        self.before_update = []            # callables run (wall thread) before each update
        self.updater = diagnostic_updater.Updater()
        self.updater.setHardwareID(hardware_id)
        clock = ClockWatch(params.clock_stall)
        self.add("clock", lambda: clock.report(rospy.get_time(), time.monotonic()))
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def add(self, name, report):
        """Task `name`: report() -> diagnostics.Report, called at each update."""
        def run(stat):
            r = report()
            stat.summary(r.level, r.message)
            for k, v in r.values.items():
                stat.add(k, v)
            return stat
        self.updater.add(name, run)

    def monitor(self, task, input_name, limits_name):
        """An InputMonitor (ticked by the caller with rospy.get_time()) reported as `task`."""
        m = InputMonitor(input_name, self.p.limits(limits_name))
        self.add(task, lambda: m.report(rospy.get_time()))
        return m

    def _loop(self):
        while not rospy.is_shutdown():
            try:
                for fn in self.before_update:
                    fn()
                self.updater.force_update()
            except Exception as e:          # a closing publisher at shutdown; say anything else
                if not rospy.is_shutdown():
                    rospy.logwarn_throttle(10.0, "diagnostics: %s: %s" % (type(e).__name__, e))
            time.sleep(self.p.period)
