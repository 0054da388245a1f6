#!/usr/bin/env python3
"""rostest node for test/ros/fault_manager_death.test: an action client dies with its goal running.

Processes are killed with SIGKILL (no shutdown hook runs: nothing of theirs can cancel the goal);
the pid comes from the node's XML-RPC getPid. Times are sim time: the kill's from this node's
clock, the stop's from /joint_states' and the action status' stamps.
"""
import os
import signal
import subprocess
import sys
import threading
import xmlrpc.client

import actionlib
import rosgraph
import rosnode
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus, GoalStatusArray

from vs_grasping.msg import GraspObjectAction, GraspObjectGoal
from vs_grasping.srv import GraspObjectResponse as R

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fault_stack import FaultStackCase  # noqa: E402  (the fault rostests' shared stack case)
STOP_WITHIN = 0.5        # s (sim) from the kill to the goal stopped / the arm still
STILL_SPEED = 0.02       # rad/s, largest arm joint speed that counts as stopped
MOVING_SPEED = 0.05      # rad/s: the trajectory is under way


class Statuses:
    """(stamp s, goal id, status) of an action's status topic."""

    def __init__(self, ns):
        self.items, self.lock = [], threading.Lock()
        rospy.Subscriber(ns + "/status", GoalStatusArray, self._cb, queue_size=200)

    def _cb(self, msg):
        with self.lock:
            for s in msg.status_list:
                self.items.append((msg.header.stamp.to_sec(), s.goal_id.id, s.status))

    def first(self, prefix, states, after=-1.0):
        """(stamp, id, status) of the first status of a goal whose id starts with prefix."""
        with self.lock:
            return next(((t, g, s) for t, g, s in self.items if g.startswith(prefix) and
                         s in states and t > after), None)


def kill9(node):
    uri = rosnode.get_api_uri(rosgraph.Master("/rt_fault_manager"), node)
    code, _, pid = xmlrpc.client.ServerProxy(uri).getPid("/rt_fault_manager")
    assert code == 1, "no pid of %s" % node
    os.kill(pid, signal.SIGKILL)
    return pid


class ManagerDeath(FaultStackCase):
    node_name = "rt_fault_manager"

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.traj = Statuses("arm/follow_joint_trajectory")
        cls.fingers = Statuses("arm/finger_positions")

    def test_1_finger_client_killed(self):
        self.place_bottle()
        t0 = rospy.get_time()
        child = subprocess.Popen([sys.executable, os.path.join(os.path.dirname(__file__),
                                                               "rt_fault_finger_client.py")])
        try:
            prefix = "/rt_fault_finger_client-"
            self.assertTrue(self.wait_for(lambda: self.fingers.first(
                prefix, (GoalStatus.ACTIVE,), t0), 120.0), "the finger goal never ran")
            os.kill(child.pid, signal.SIGKILL)
            t_kill = rospy.get_time()
        finally:
            child.kill()
            child.wait()
        ended = (GoalStatus.PREEMPTED, GoalStatus.SUCCEEDED, GoalStatus.ABORTED)
        self.assertTrue(self.wait_for(lambda: self.fingers.first(prefix, ended, t0), 30.0),
                        "the finger goal never ended")
        t, _, status = self.fingers.first(prefix, ended, t0)
        print("rt_fault_manager: finger goal %s %.3f s (sim) after its client was killed"
              % ({GoalStatus.PREEMPTED: "PREEMPTED"}.get(status, status), t - t_kill), flush=True)
        self.assertEqual(status, GoalStatus.PREEMPTED, "the finger goal ran on to its end")
        self.assertLessEqual(t - t_kill, STOP_WITHIN)

    def test_2_grasp_manager_killed_during_the_pregrasp_trajectory(self):
        self.place_bottle()
        t0 = rospy.get_time()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        prefix = "/pregrasp_planner-"
        self.assertTrue(self.wait_for(lambda: self.state == "MOVE_TO_PREGRASP" and
                                      self.traj.first(prefix, (GoalStatus.ACTIVE,), t0) and
                                      self.speed_now() > MOVING_SPEED, 300.0),
                        "no pregrasp trajectory under way (state %s)" % self.state)
        pid = kill9("/grasp_manager")
        t_kill = rospy.get_time()
        ended = (GoalStatus.PREEMPTED, GoalStatus.SUCCEEDED, GoalStatus.ABORTED)
        self.assertTrue(self.wait_for(lambda: self.traj.first(prefix, ended, t0), 60.0),
                        "the trajectory never ended")
        t_end, _, status = self.traj.first(prefix, ended, t0)
        self.assertTrue(self.wait_for(lambda: self.speed_now() < STILL_SPEED, 10.0),
                        "the arm still moves")
        with self.lock:
            t_still = next(t for t, s in self.speeds if t > t_kill and s < STILL_SPEED)
        print("rt_fault_manager: grasp_manager (pid %d) killed; trajectory %s %.3f s, arm still "
              "%.3f s after (sim)" % (pid, {GoalStatus.PREEMPTED: "PREEMPTED"}.get(status, status),
                                      t_end - t_kill, t_still - t_kill), flush=True)
        self.assertEqual(status, GoalStatus.PREEMPTED, "the trajectory ran on to its end")
        self.assertLessEqual(t_still - t_kill, STOP_WITHIN)
        rospy.sleep(1.0)
        self.assertLess(self.speed_now(), STILL_SPEED)
        # grasp_manager respawns and answers (the object is not moved: an UNKNOWN_CLASS request
        # is answered at once, without motion)
        client = actionlib.SimpleActionClient("grasp", GraspObjectAction)
        self.assertTrue(client.wait_for_server(rospy.Duration(120)), "grasp_manager not back")
        client.send_goal(GraspObjectGoal(object_class="no_such_class"))
        self.assertTrue(client.wait_for_result(rospy.Duration(60)), "no answer after respawn")
        self.assertEqual(client.get_result().code, R.UNKNOWN_CLASS)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "fault_manager_death", ManagerDeath)
