#!/usr/bin/env python3
"""rostest node for test/ros/fault_bridge_restart.test: the simulator (pybullet_bridge) dies
with SIGKILL, as a crash ends it, while a grasp moves the arm to the pregrasp.

The stack reports it (a node's /diagnostics "clock" task at ERROR while /clock stands still),
the grasp in progress answers a defined code, sim.launch respawns the bridge, whose clock
resumes after the last time it had published (ROS time never runs back), and a grasp of a bottle
spawned anew succeeds without relaunching the stack. Waits while the bridge is down count wall
time: sim time stands still then.
"""
import os
import signal
import sys
import threading
import time
import xmlrpc.client

import rosgraph
import rosnode
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph_msgs.msg import Clock

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fault_stack import FaultStackCase  # noqa: E402  (the fault rostests' shared stack case)
from vs_grasping.msg import GraspObjectGoal  # noqa: E402
from vs_grasping.srv import GraspObjectResponse as R  # noqa: E402

BRIDGE = "/pybullet_bridge"
REPORT_WITHIN = 10.0      # s wall from the kill to a clock ERROR on /diagnostics
RESPAWN_WITHIN = 120.0    # s wall for the new bridge's first /clock
ANSWER_WITHIN = 240.0     # s sim after the restart for the interrupted grasp's answer (its
                          # recoveries run in the new scene, which has no bottle)
FAILURE_CODES = {v for k, v in vars(R).items() if k.isupper() and isinstance(v, int)} - {
    R.SUCCESS, R.BUSY}


def node_pid(name):
    """pid of ROS node `name` (its XML-RPC getPid), None when it does not answer."""
    try:
        uri = rosnode.get_api_uri(rosgraph.Master("/rt_fault_bridge"), name, skip_cache=True)
        return xmlrpc.client.ServerProxy(uri).getPid("/rt_fault_bridge")[2] if uri else None
    except Exception:
        return None


class BridgeRestart(FaultStackCase):
    node_name = "rt_fault_bridge"

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.clock_log, cls.clock_errors, cls.clock_lock = [], [], threading.Lock()
        rospy.Subscriber("/clock", Clock, cls._on_clock, queue_size=1000)
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls._on_diagnostics, queue_size=100)

    @classmethod
    def _on_clock(cls, msg):
        with cls.clock_lock:
            cls.clock_log.append((time.monotonic(), msg.clock.to_sec()))

    @classmethod
    def _on_diagnostics(cls, msg):
        for s in msg.status:
            if s.level == DiagnosticStatus.ERROR and "clock" in s.name:
                with cls.clock_lock:
                    cls.clock_errors.append((time.monotonic(), s.name, s.message))

    def wait_wall(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline and not rospy.is_shutdown():
            time.sleep(0.05)
        return predicate()

    def test_the_simulator_killed_and_respawned_the_stack_grasps_again(self):
        self.place_bottle()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        self.assertTrue(self.wait_for(lambda: self.state == "MOVE_TO_PREGRASP", 240.0),
                        "the grasp never reached MOVE_TO_PREGRASP (state %s)" % self.state)
        pid = node_pid(BRIDGE)
        self.assertIsNotNone(pid, "no pid for %s" % BRIDGE)
        os.kill(pid, signal.SIGKILL)
        t_kill = time.monotonic()
        with self.clock_lock:
            last_before = self.clock_log[-1][1]
        # the stack reports the dead simulator
        self.assertTrue(self.wait_wall(lambda: any(t > t_kill for t, _, _ in self.clock_errors),
                                       REPORT_WITHIN),
                        "no /diagnostics clock ERROR within %.0f s of the kill" % REPORT_WITHIN)
        with self.clock_lock:
            first_error = next(e for e in self.clock_errors if e[0] > t_kill)
        print("rt_fault_bridge: %.1f s wall after the kill: %s ERROR '%s'"
              % (first_error[0] - t_kill, first_error[1], first_error[2]))
        # respawned: a new process, its clock after the last time the old one published
        self.assertTrue(self.wait_wall(lambda: node_pid(BRIDGE) not in (None, pid),
                                       RESPAWN_WITHIN), "pybullet_bridge did not respawn")
        self.assertTrue(self.wait_wall(lambda: self.clock_log[-1][0] > t_kill + 0.5,
                                       RESPAWN_WITHIN), "no /clock from the new bridge")
        with self.clock_lock:
            resumed = [c for w, c in self.clock_log if w > t_kill + 0.5]
            stamps = [c for _, c in self.clock_log]
        print("rt_fault_bridge: clock %.3f s before the kill, %.3f s at the restart (%.1f s wall "
              "later)" % (last_before, resumed[0], self.clock_log[-1][0] - t_kill))
        self.assertGreater(resumed[0], last_before, "the clock ran back after the restart")
        backwards = [(a, b) for a, b in zip(stamps, stamps[1:]) if b < a]
        self.assertFalse(backwards, "/clock ran back: %s" % backwards[:3])
        # the interrupted grasp answers a defined code, the arm still
        self.assertTrue(self.action.wait_for_result(rospy.Duration(ANSWER_WITHIN)),
                        "no answer for the interrupted grasp (state %s)" % self.state)
        result = self.action.get_result()
        print("rt_fault_bridge: the interrupted grasp: %s %r" % (result.code_name, result.message))
        self.assertIn(result.code, FAILURE_CODES, "%s %r" % (result.code_name, result.message))
        self.assertTrue(result.message)
        # the stack grasps in the new simulator without a relaunch
        self.wait_for(lambda: self.state in ("", "IDLE"), 30.0)
        self.place_bottle()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        self.assertTrue(self.action.wait_for_result(rospy.Duration(300)), "no second result")
        result = self.action.get_result()
        self.assertEqual(result.code, R.SUCCESS, "after the restart: %s '%s'"
                         % (result.code_name, result.message))


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "fault_bridge_restart", BridgeRestart)
