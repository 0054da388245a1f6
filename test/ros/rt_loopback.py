#!/usr/bin/env python3
"""rostest node for test/ros/loopback.test: no process of the stack listens on a non-loopback
address. The processes are rostest's own (it runs roslaunch in-process, with the master and
every node as its children; its master runs inside it) and each node's pid as the master knows
it (getPid), so a node started some other way is not missed; their LISTEN sockets come from
/proc (vs_grasping.loopback)."""
import os
import time
import unittest
import urllib.parse
import xmlrpc.client

import rosgraph
import rospy
import rostest

from vs_grasping.loopback import listening_sockets, names_loopback, process_tree

WAIT_S = 420.0          # s wall for the whole stack to come up on a loaded machine


class TestLoopback(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_loopback")
        cls.nodes = ["/" + n.lstrip("/") for n in rospy.get_param("~nodes")]
        # the last node to offer its interfaces: once it answers, the others are up too
        rospy.wait_for_service("grasp_object", timeout=WAIT_S)
        cls.master = rosgraph.Master("/rt_loopback")
        deadline = time.monotonic() + WAIT_S
        cls.pids = {}
        while time.monotonic() < deadline:
            for n in cls.nodes:
                if n not in cls.pids:
                    try:
                        uri = cls.master.lookupNode(n)
                        cls.pids[n] = xmlrpc.client.ServerProxy(uri).getPid("/rt_loopback")[2]
                    except Exception:       # not registered (or not answering) yet
                        pass
            if len(cls.pids) == len(cls.nodes):
                break
            time.sleep(1.0)

    def test_every_listening_socket_of_the_stack_is_on_loopback(self):
        missing = sorted(set(self.nodes) - set(self.pids))
        self.assertEqual(missing, [], "nodes never came up: %s" % missing)
        pids = set(process_tree(os.getppid())) | set(self.pids.values())
        # the roscpp nodes open their TCPROS server at start, rospy at the first advertisement
        # (done by now); look a few times in case a late server opens
        seen = set()
        for _ in range(3):
            seen |= set(listening_sockets(sorted(pids)))
            time.sleep(1.0)
        names = {s.name for s in seen}
        for must in ("rosout", "servo_node", "robot_state_pub"):      # roscpp, ours and Debian's
            self.assertIn(must, names, "saw no socket of %s: %s" % (must, sorted(names)))
        master_port = urllib.parse.urlparse(rosgraph.get_master_uri()).port
        self.assertIn(master_port, {s.port for s in seen}, "the master's port is not seen")
        self.assertGreaterEqual(len(seen), 2 * len(self.nodes))   # XML-RPC + TCPROS each
        open_ = sorted(s for s in seen if not s.loopback())
        hint = ("" if names_loopback(os.environ) else
                " (ROS_IP=%r, ROS_HOSTNAME=%r: not loopback; env.sh defaults ROS_IP=127.0.0.1)"
                % (os.environ.get("ROS_IP"), os.environ.get("ROS_HOSTNAME")))
        if open_:
            self.fail("%d of %d listening sockets are not on loopback%s:\n  %s"
                      % (len(open_), len(seen), hint, "\n  ".join(map(str, open_))))
        rospy.loginfo("loopback: %d listening sockets in %d processes, all on loopback",
                      len(seen), len({s.pid for s in seen}))


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "loopback", TestLoopback)
