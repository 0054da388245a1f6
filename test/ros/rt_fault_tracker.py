#!/usr/bin/env python3
"""rostest node for test/ros/fault_tracker_death.test: marker_tracker dies while a grasp servos.

Timing from servo_node's own stamps (sim time): its commands' and its servo_status's, where
stamp - hand_age is when the last hand pose ARRIVED at servo_node (its staleness clock).
marker_tracker is killed with rosnode, as a crash would end it; marker_tracker.launch respawns it.
"""
import os
import sys
import threading

import rosnode
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from vs_grasping.msg import GraspObjectGoal, ServoStatus
from vs_grasping.srv import GraspObjectResponse as R

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fault_stack import FaultStackCase  # noqa: E402  (the fault rostests' shared stack case)
STALE = 0.1              # s, servo_node's measurement_timeout (config/servo.yaml)
PERIOD = 0.01            # s, one control period (100 Hz)
CLOCK_STEP = 1.0 / 240   # s, the ROS clock moves in physics steps
MAX_STARVATION = 0.5     # s, latest zero when servo_node sent nothing at all in between:
                         # a process starved of CPU sends nothing at all for a while (0.10 s
                         # sim seen with two test runs beside each other on 2 cores), and the
                         # arm's own watchdog stops it 0.1 s after the last command anyway;
                         # later than this the servo hangs
LOST_ABORT = 2.0         # s, servo_node's lost_abort_time: the run ends MARKER_LOST then
STILL_SPEED = 0.01       # rad/s
ANSWER_WITHIN = 120.0    # s (sim) from the kill to the grasp's result


class Recorder:
    """(stamp s, arrival s, message) of every message on a topic."""

    def __init__(self, topic, msg_type):
        self.items, self.lock = [], threading.Lock()
        rospy.Subscriber(topic, msg_type, self._cb, queue_size=2000, tcp_nodelay=True)

    def _cb(self, msg):
        stamp = msg.header.stamp.to_sec() if hasattr(msg, "header") else rospy.get_time()
        with self.lock:
            self.items.append((stamp, rospy.get_time(), msg))

    def between(self, t0, t1=float("inf")):
        with self.lock:
            return [(t, m) for t, _, m in self.items if t0 < t <= t1]

    def arrived_after(self, t0):
        with self.lock:
            return [(a, m) for _, a, m in self.items if a > t0]


def moving(cmd):
    return any(abs(v) > 0.0 for v in cmd.velocity)


class TrackerDeath(FaultStackCase):
    node_name = "rt_fault_tracker"

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.commands = Recorder("arm/joint_velocity_command", JointState)
        cls.status = Recorder("servo_status", ServoStatus)
        cls.poses = Recorder("marker_tracker/hand_pose", PoseStamped)
        cls.diag = []
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls._on_diag, queue_size=100)

    @classmethod
    def _on_diag(cls, msg):
        with cls.lock:
            cls.diag += [(msg.header.stamp.to_sec(), s.name, s.level, s.message)
                         for s in msg.status if s.name.startswith("servo_node: ")]

    def servo_diag(self, t0, name, level, text):
        with self.lock:
            return [d for d in self.diag if d[0] > t0 and d[1] == name and d[2] >= level
                    and text in d[3]]

    def test_marker_tracker_killed_while_servoing(self):
        self.place_bottle()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        self.assertTrue(self.wait_for(lambda: self.state == "VISUAL_SERVO", 300.0),
                        "the grasp never reached VISUAL_SERVO (state %s)" % self.state)
        t_servo = rospy.get_time()
        self.assertTrue(self.wait_for(lambda: any(moving(m) for _, m in
                                                  self.commands.between(t_servo)), 5.0),
                        "the servo never moved the arm")
        killed = rosnode.kill_nodes(["/marker_tracker"])
        self.assertEqual(killed[0], ["/marker_tracker"], "marker_tracker not killed: %s"
                         % (killed,))
        t_kill = rospy.get_time()
        # the servo run ends MARKER_LOST (lost_abort_time after the last pose)
        self.assertTrue(self.wait_for(lambda: any(
            m.code == ServoStatus.MARKER_LOST and not m.active
            for _, m in self.status.between(t_kill)), LOST_ABORT + 10.0),
            "the servo run did not end MARKER_LOST: %s" % sorted(
                {m.code_name for _, m in self.status.between(t_kill)}))
        # the last hand pose's arrival at servo_node, from its own status
        lost = [(t, m) for t, m in self.status.between(t_kill - 0.5) if m.active]
        self.assertTrue(lost)
        t_arr = max(t - m.hand_age for t, m in lost if m.hand_age < 10.0)
        deadline = t_arr + STALE
        after = self.commands.between(t_arr)
        zeros = [t for t, m in after if not moving(m)]
        self.assertTrue(zeros, "no zero command after the hand pose went stale")
        t_zero = zeros[0]
        back = self.poses.arrived_after(t_kill + 0.2)         # the respawned tracker's first
        t_back = back[0][0] if back else float("inf")
        late = ["%+.4f" % (t - t_arr) for t, m in after
                if deadline + 1e-6 < t < t_back and moving(m)]
        print("rt_fault_tracker: last hand pose arrived %.3f s (sim) after the kill was sent; "
              "first zero command %.4f s after that arrival (stale at %.3f s); %d non-zero "
              "after it" % (t_arr - t_kill, t_zero - t_arr, STALE, len(late)), flush=True)
        self.assertFalse(late, "non-zero commands on a stale hand pose, at %s s" % late[:5])
        # within one control period (+ a clock step) of going stale, unless servo_node was not
        # scheduled at all in between (CPU starvation: no command of any kind; as servo_node.test)
        if t_zero > deadline + PERIOD + CLOCK_STEP + 1e-6:
            between = [t for t, _ in after if deadline < t < t_zero]
            self.assertFalse(between, "the zero command %.4f s after the hand pose arrived (due "
                             "%.3f), commands in between at %s" % (
                                 t_zero - t_arr, STALE + PERIOD,
                                 ["%+.4f" % (t - t_arr) for t in between]))
            self.assertLess(t_zero - deadline, MAX_STARVATION, "zero command %.4f s late"
                            % (t_zero - deadline))
            print("rt_fault_tracker: servo_node silent (CPU starvation), then the zero %.4f s "
                  "after it was due" % (t_zero - deadline), flush=True)
        # the arm still while the tracker is gone (the servo's zero, no other motion)
        t_end_lost = min(t_back, rospy.get_time())
        with self.lock:
            speeds = [s for t, s in self.speeds if t_zero + 0.3 < t < t_end_lost]
        self.assertTrue(speeds)
        self.assertLess(max(speeds), STILL_SPEED, "the arm moved while the tracker was gone")
        # servo_node's /diagnostics said so: the hand pose's age WARN or worse during the run,
        # the run's end MARKER_LOST WARN
        self.assertTrue(self.wait_for(lambda: self.servo_diag(
            t_kill, "servo_node: servo", DiagnosticStatus.WARN, "MARKER_LOST"), 10.0),
            "no servo_node diagnostics WARN MARKER_LOST")
        self.assertTrue(self.servo_diag(t_kill, "servo_node: inputs", DiagnosticStatus.WARN,
                                        "hand_pose"), "servo_node diagnostics: hand_pose age?")
        # marker_tracker respawns; the grasp answers a defined code
        self.assertTrue(self.wait_for(lambda: "/marker_tracker" in rosnode.get_node_names(),
                                      60.0), "marker_tracker did not respawn")
        self.assertTrue(self.action.wait_for_result(rospy.Duration(ANSWER_WITHIN)),
                        "no grasp result %.0f s after the kill (state %s)" % (ANSWER_WITHIN,
                                                                              self.state))
        result = self.action.get_result()
        back = self.poses.arrived_after(t_kill + 0.2)         # the respawned tracker's first
        t_back = back[0][0] if back else float("inf")
        print("rt_fault_tracker: answered %.1f s (sim) after the kill: %s %r; recoveries %s; "
              "tracker back %.1f s after the kill" % (
                  rospy.get_time() - t_kill, result.code_name, result.message,
                  list(result.recovery_log), t_back - t_kill), flush=True)
        self.assertIn(result.code, (R.MARKER_LOST, R.SUCCESS), "%s %s" % (result.code_name,
                                                                        result.message))
        self.assertTrue(any("MARKER_LOST" in line or "marker" in line.lower()
                            for line in result.recovery_log) or result.code == R.MARKER_LOST,
                        "the tracker's death is in neither the code nor the recoveries: %s"
                        % list(result.recovery_log))


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "fault_tracker_death", TrackerDeath)
