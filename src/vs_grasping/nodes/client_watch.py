"""Does an action goal's client still run? An action server's goal must not run on to its end
when the node that sent it died (nothing would cancel it).

actionlib names each goal "<caller node>-<n>-<stamp>" (rospy's and roscpp's GoalIDGenerator).
ClientWatch looks the caller up at the master when the goal starts, then asks its XML-RPC
server for its pid every `interval` s of wall time: the client is gone when the master no longer
knows it, knows it at another URI (it was restarted: the new process did not send this goal), or
its URI does not answer (killed: the master still lists a dead URI).
"""
import socket
import time
import xmlrpc.client

import rosgraph
import rospy

RPC_TIMEOUT = 1.0     # s, a live node's getPid answers within this (a dead port refuses at once)


def caller_of(goal_id):
    """The node name in an actionlib goal id ('' when the id is not in actionlib's format)."""
    parts = goal_id.rsplit("-", 2)
    return parts[0] if len(parts) == 3 and parts[0].startswith("/") else ""


class _Timeout(xmlrpc.client.Transport):
    def make_connection(self, host):
        conn = super().make_connection(host)
        conn.timeout = RPC_TIMEOUT
        return conn


class ClientWatch:
    def __init__(self, interval=0.2):
        self.interval = interval
        self.master = rosgraph.Master(rospy.get_name())
        self.goal = self.caller = self.uri = None
        self.checked, self.gone_why = 0.0, ""

    def _lookup(self, caller):
        try:
            return self.master.lookupNode(caller)
        except (rosgraph.MasterError, OSError):
            return None

    def start(self, goal_id):
        """A new goal: remember who sent it."""
        self.goal, self.caller = goal_id, caller_of(goal_id)
        self.uri = self._lookup(self.caller) if self.caller else None
        self.checked, self.gone_why = time.monotonic(), ""

    def gone(self, goal_id):
        """Why the client of goal `goal_id` is gone ('' while it runs or cannot be told)."""
        if goal_id != self.goal:
            self.start(goal_id)
        if self.gone_why or not self.uri or time.monotonic() - self.checked < self.interval:
            return self.gone_why
        self.checked = time.monotonic()
        uri = self._lookup(self.caller)
        if uri is None:
            self.gone_why = "client %s left the master" % self.caller
        elif uri != self.uri:
            self.gone_why = "client %s was restarted" % self.caller
        else:
            try:
                xmlrpc.client.ServerProxy(uri, transport=_Timeout()).getPid(rospy.get_name())
            except (OSError, socket.timeout, xmlrpc.client.Error) as e:
                self.gone_why = "client %s does not answer (%s)" % (self.caller,
                                                                   type(e).__name__)
        return self.gone_why


def watched_preempt(server, watch, label):
    """`server.is_preempt_requested` (a SimpleActionServer's) that is also True once the current
    goal's client is gone (logged once)."""
    def preempted():
        if server.is_preempt_requested():
            return True
        goal = server.current_goal
        if goal is None or goal.goal is None:
            return False
        why = watch.gone(goal.get_goal_id().id)
        if why and not getattr(preempted, "said", None) == goal.get_goal_id().id:
            preempted.said = goal.get_goal_id().id
            rospy.logwarn("%s: %s; the goal is stopped" % (label, why))
        return bool(why)
    return preempted
