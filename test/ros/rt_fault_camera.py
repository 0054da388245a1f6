#!/usr/bin/env python3
"""rostest node for test/ros/fault_camera_stop.test: the camera stream stops.

Times are sim time: the pause's from this node's clock when sim/pause_camera answered, the
reports' from their own stamps (/diagnostics' header, the status messages' headers).
"""
import threading
import unittest

import actionlib
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from vs_grasping.msg import GraspObjectAction, GraspObjectGoal, HandTracking, ObjectDetection
from vs_grasping.srv import GraspObjectResponse as R, ResetSim, SpawnObject

ARM = ["j2s6s300_joint_%d" % i for i in range(1, 7)]
REPORT_WITHIN = 2.0      # s (sim) from the pause to ERROR / the status saying so
CAMERA_TASKS = ("marker_tracker: camera", "object_localizer: camera")
STILL_SPEED = 0.01       # rad/s


class CameraStop(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_fault_camera")
        for srv in ("sim/reset", "sim/spawn_object", "sim/pause_camera"):
            rospy.wait_for_service(srv, timeout=300)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        cls.pause = rospy.ServiceProxy("sim/pause_camera", SetBool)
        cls.action = actionlib.SimpleActionClient("grasp", GraspObjectAction)
        assert cls.action.wait_for_server(rospy.Duration(300)), "grasp action not available"
        cls.lock = threading.Lock()
        cls.diag, cls.hand, cls.det, cls.max_speed = [], [], [], 0.0
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls._on_diag, queue_size=100)
        rospy.Subscriber("marker_tracker/status", HandTracking,
                         lambda m: cls._add(cls.hand, m), queue_size=100)
        rospy.Subscriber("object_localizer/detection", ObjectDetection,
                         lambda m: cls._add(cls.det, m), queue_size=100)
        rospy.Subscriber("/joint_states", JointState, cls._on_joints, queue_size=10)

    @classmethod
    def _add(cls, items, msg):
        with cls.lock:
            items.append((msg.header.stamp.to_sec(), msg))

    @classmethod
    def _on_diag(cls, msg):
        with cls.lock:
            for s in msg.status:
                if s.name in CAMERA_TASKS:
                    cls.diag.append((msg.header.stamp.to_sec(), s.name, s.level, s.message))

    @classmethod
    def _on_joints(cls, msg):
        if all(n in msg.name for n in ARM) and len(msg.velocity):
            speed = max(abs(msg.velocity[msg.name.index(n)]) for n in ARM)
            cls.max_speed = max(cls.max_speed, speed)

    def wait_for(self, predicate, timeout):
        deadline = rospy.get_time() + timeout
        while not predicate() and rospy.get_time() < deadline and not rospy.is_shutdown():
            rospy.sleep(0.05)
        return predicate()

    def levels_since(self, t0):
        """{task: [(stamp, level, message)]} of the camera tasks stamped after t0."""
        with self.lock:
            out = {name: [] for name in CAMERA_TASKS}
            for t, name, level, message in self.diag:
                if t > t0:
                    out[name].append((t, level, message))
            return out

    def first(self, t0, level, running=False):
        """{task: stamp of its first status at `level` after t0} (None: none yet); running: only
        statuses that report image rates (not "Node starting up", not "none received yet")."""
        return {name: next((t for t, lv, msg in items if lv == level and
                            (not running or "Hz" in msg)), None)
                for name, items in self.levels_since(t0).items()}

    def test_camera_paused(self):
        self.assertEqual(self.reset(arm_pose="", arm_positions=[], remove_objects=True)
                         .status.code, 0)
        self.assertEqual(self.spawn(object_id="water_bottle", name="", x=0.0, y=0.10,
                                    yaw=0.0).status.code, 0)
        # the camera runs: both nodes say OK (once their model / bundle has loaded)
        t_up = rospy.get_time()
        self.assertTrue(self.wait_for(lambda: all(self.first(t_up, DiagnosticStatus.OK, True).values()),
                                      300.0), "camera diagnostics never OK: %s"
                        % self.levels_since(t_up))
        t_ok = rospy.get_time()
        self.assertTrue(self.wait_for(lambda: all(self.first(t_ok, DiagnosticStatus.OK, True).values()),
                                      30.0))
        # pause
        self.assertTrue(self.pause(True).success)
        t0 = rospy.get_time()
        self.assertTrue(self.wait_for(lambda: all(self.first(t0, DiagnosticStatus.ERROR).values()),
                                      60.0), "no ERROR after the pause: %s" % self.levels_since(t0))
        for name, t in self.first(t0, DiagnosticStatus.ERROR).items():
            print("rt_fault_camera: %s ERROR %.2f s (sim) after the pause" % (name, t - t0), flush=True)
            self.assertLessEqual(t - t0, REPORT_WITHIN, name)
        for items, code, topic in ((self.hand, HandTracking.INVALID_INPUT, "marker_tracker/status"),
                                   (self.det, ObjectDetection.BAD_INPUT,
                                    "object_localizer/detection")):
            with self.lock:
                said = [(t, m) for t, m in items if t > t0 and
                        getattr(m, "code", getattr(m, "status", None)) == code and
                        "no camera image" in m.message]
            self.assertTrue(said, "%s never said 'no camera image'" % topic)
            print("rt_fault_camera: %s %r %.2f s after the pause" % (topic, said[0][1].message,
                                                                    said[0][0] - t0), flush=True)
            self.assertLessEqual(said[0][0] - t0, REPORT_WITHIN, topic)
        # a grasp answers a defined code without moving the arm
        self.max_speed = 0.0
        t_goal = rospy.get_time()
        self.action.send_goal(GraspObjectGoal(object_class="bottle"))
        self.assertTrue(self.action.wait_for_result(rospy.Duration(300)), "no grasp result")
        result = self.action.get_result()
        print("rt_fault_camera: grasp with the camera paused: %s %r after %.1f s" % (
            result.code_name, result.message, rospy.get_time() - t_goal), flush=True)
        self.assertEqual(result.code, R.NOT_DETECTED, "%s %s" % (result.code_name, result.message))
        self.assertLess(self.max_speed, STILL_SPEED, "the arm moved (%.3f rad/s)" % self.max_speed)
        # resume: OK again
        self.assertTrue(self.pause(False).success)
        t1 = rospy.get_time()
        self.assertTrue(self.wait_for(lambda: all(self.first(t1, DiagnosticStatus.OK, True).values()),
                                      60.0), "not OK after the camera resumed: %s"
                        % self.levels_since(t1))


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "fault_camera_stop", CameraStop)
