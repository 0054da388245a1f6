#!/usr/bin/env python3
"""rostest node for test/ros/sim_base.test: the simulated mobile base through its ROS interface
(issue 19): cmd_vel moves odom within the speed limit and stops after the 0.5 s command timeout;
move_base goals relative to base_link and in odom SUCCEED within tolerance with tf odom ->
base_footprint agreeing with odom; a goal into the table ABORTS naming the collision and nothing
touches the table; bad goals ABORT naming the cause; cancel stops the base at once; sim/reset
brings it home."""
import math
import threading
import unittest

import actionlib
import rospy
import rostest
import tf2_ros
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import Twist, Vector3
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from nav_msgs.msg import Odometry

from vs_grasping.srv import GetContacts, ResetSim

MAX_V = 0.3                  # m/s, config/sim.yaml base/limits
ACCEL = 0.5                  # m/s^2
CMD_TIMEOUT = 0.5            # s
XY_TOL, YAW_TOL = 0.01, 0.02  # m, rad: base/controller tolerances


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def goal(frame, x, y, yaw):
    g = MoveBaseGoal()
    g.target_pose.header.frame_id = frame
    g.target_pose.pose.position.x, g.target_pose.pose.position.y = x, y
    g.target_pose.pose.orientation.z = math.sin(0.5 * yaw)
    g.target_pose.pose.orientation.w = math.cos(0.5 * yaw)
    return g


class TestSimBase(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_sim_base")
        rospy.wait_for_service("sim/reset", timeout=300)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.contacts = rospy.ServiceProxy("sim/get_contacts", GetContacts)
        cls.cmd_pub = rospy.Publisher("cmd_vel", Twist, queue_size=1)
        cls.move_base = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        assert cls.move_base.wait_for_server(rospy.Duration(60.0)), "no move_base server"
        cls.tf = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf)
        cls.lock = threading.Lock()
        cls.odom = []                          # [(stamp s, x, y, yaw, vx, vy, wz)]
        rospy.Subscriber("odom", Odometry, cls._on_odom, queue_size=None)
        deadline = rospy.Time.now() + rospy.Duration(30.0)
        while not cls.odom and rospy.Time.now() < deadline:
            rospy.sleep(0.1)

    @classmethod
    def _on_odom(cls, msg):
        assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_footprint"
        p, t = msg.pose.pose, msg.twist.twist
        with cls.lock:
            cls.odom.append((msg.header.stamp.to_sec(), p.position.x, p.position.y,
                             yaw_of(p.orientation), t.linear.x, t.linear.y, t.angular.z))

    def latest(self):
        with self.lock:
            return self.odom[-1]

    def since(self, t0):
        with self.lock:
            return [o for o in self.odom if o[0] >= t0]

    def home(self):
        r = self.reset(remove_objects=True)
        self.assertEqual(r.status.code, 0, r.status.message)
        rospy.sleep(0.1)
        x, y, yaw = self.latest()[1:4]
        self.assertLess(math.hypot(x, y) + abs(yaw), 1e-6, (x, y, yaw))

    def send(self, g, timeout=40.0):
        self.move_base.send_goal(g)
        self.assertTrue(self.move_base.wait_for_result(rospy.Duration(timeout)), "no result")
        return self.move_base.get_state(), self.move_base.get_goal_status_text()

    def test_1_cmd_vel_speed_limit_and_timeout(self):
        self.home()
        start = rospy.get_time()
        while rospy.get_time() < start + 2.0:      # 2 s above the limit, backwards and sideways
            self.cmd_pub.publish(Twist(linear=Vector3(-0.6, 0.2, 0.0)))
            rospy.sleep(0.05)
        last = rospy.get_time()
        rospy.sleep(CMD_TIMEOUT + MAX_V / ACCEL + 0.5)
        track = self.since(start)
        self.assertGreater(len(track), 50)
        speeds = [math.hypot(o[4], o[5]) for o in track]
        self.assertLessEqual(max(abs(o[4]) for o in track), MAX_V + 1e-6)
        # scaled as a whole: 0.6 -> 0.3 forward, 0.2 -> 0.1 sideways
        self.assertAlmostEqual(max(speeds), math.hypot(0.3, 0.1), delta=1e-3)
        # the speed from the poses, too (odom's pose, not only its twist)
        for a, b in zip(track, track[1:]):
            if b[0] - a[0] > 0.015:
                self.assertLessEqual(math.hypot(b[1] - a[1], b[2] - a[2]) / (b[0] - a[0]),
                                     math.hypot(0.3, 0.1) + 0.01)
        self.assertLess(track[-1][1], -0.4)        # it went backwards (the table is in front)
        # still at full speed shortly after the last command, then braking once it is 0.5 s old:
        # at rest within the timeout plus the braking time (0.63 s at 0.5 m/s^2)
        after = [o for o in track if o[0] > last]
        cruising = [o for o in after if o[0] < last + CMD_TIMEOUT - 0.1]
        self.assertTrue(cruising and all(math.hypot(o[4], o[5]) > 0.3 for o in cruising))
        stop_by = last + CMD_TIMEOUT + math.hypot(0.3, 0.1) / ACCEL + 0.1
        resting = [o for o in after if o[0] >= stop_by]
        self.assertTrue(resting)
        self.assertTrue(all(o[4:] == (0.0, 0.0, 0.0) for o in resting), resting[:3])
        self.assertLess(abs(resting[-1][1] - resting[0][1]), 1e-9)
        self.__class__.measured_stop = min(o[0] for o in after if o[4:] == (0.0, 0.0, 0.0)) - last
        rospy.loginfo("rt_sim_base: at rest %.3f s after the last cmd_vel", self.measured_stop)

    def test_2_move_base_relative_and_tf(self):
        self.home()
        t0 = rospy.get_time()
        state, text = self.send(goal("base_link", -0.3, -0.2, 0.0))
        self.assertEqual(state, GoalStatus.SUCCEEDED, text)
        rospy.sleep(0.2)
        stamp, x, y, yaw = self.latest()[:4]
        self.assertLess(math.hypot(x + 0.3, y + 0.2), XY_TOL, (x, y))
        self.assertLess(abs(yaw), YAW_TOL)
        rospy.loginfo("rt_sim_base: step back 0.3 m, 0.2 m right in %.2f s sim, error %.4f m: %s",
                      stamp - t0, math.hypot(x + 0.3, y + 0.2), text)
        track = self.since(t0)
        self.assertLessEqual(max(math.hypot(o[4], o[5]) for o in track), MAX_V + 1e-6)
        # tf agrees with odom, and the tree reaches base_link (static) and the arm (URDF)
        tf = self.tf.lookup_transform("odom", "base_footprint", rospy.Time(0), rospy.Duration(2.0))
        self.assertAlmostEqual(tf.transform.translation.x, x, delta=1e-4)
        self.assertAlmostEqual(tf.transform.translation.y, y, delta=1e-4)
        self.assertAlmostEqual(yaw_of(tf.transform.rotation), yaw, delta=1e-4)
        fp = self.tf.lookup_transform("base_footprint", "base_link", rospy.Time(0),
                                      rospy.Duration(2.0)).transform
        self.assertEqual((fp.translation.x, fp.translation.y, fp.translation.z, fp.rotation.w),
                         (0.0, 0.0, 0.0, 1.0))
        hand = self.tf.lookup_transform("odom", "hand_tool", rospy.Time(0), rospy.Duration(2.0))
        self.assertLess(hand.transform.translation.x, 0.1)     # the hand came back with the base
        # a turn, then a step forward in the turned base frame
        state, text = self.send(goal("base_footprint", 0.0, 0.0, 0.5))
        self.assertEqual(state, GoalStatus.SUCCEEDED, text)
        state, text = self.send(goal("base_link", 0.1, 0.0, 0.0))
        self.assertEqual(state, GoalStatus.SUCCEEDED, text)
        rospy.sleep(0.1)
        x1, y1, yaw1 = self.latest()[1:4]
        self.assertLess(math.hypot(x1 - (x + 0.1 * math.cos(yaw + 0.5)),
                                   y1 - (y + 0.1 * math.sin(yaw + 0.5))), 2 * XY_TOL)
        self.assertAlmostEqual(yaw1, yaw + 0.5, delta=2 * YAW_TOL)
        # home through a goal in odom
        state, text = self.send(goal("odom", 0.0, 0.0, 0.0))
        self.assertEqual(state, GoalStatus.SUCCEEDED, text)
        rospy.sleep(0.1)
        self.assertLess(math.hypot(*self.latest()[1:3]), XY_TOL)

    def test_3_goal_into_the_table_aborts(self):
        self.home()
        self.contacts(bodies=[], clear=True)
        state, text = self.send(goal("base_link", 0.5, 0.0, 0.0))
        self.assertEqual(state, GoalStatus.ABORTED, text)
        self.assertIn("collision with the table", text)
        rospy.loginfo("rt_sim_base: into the table: %s", text)
        rospy.sleep(0.3)
        x, y = self.latest()[1:3]
        self.assertTrue(0.1 < x < 0.36 - 0.11, x)   # moved, torso front (0.11 m) short of the edge
        self.assertEqual(self.latest()[4:], (0.0, 0.0, 0.0))
        touched = self.contacts(bodies=["table"], clear=False)
        self.assertEqual(list(touched.robot_links), [], touched.status.message)
        # a step back from there still works
        state, text = self.send(goal("base_link", -0.1, 0.0, 0.0))
        self.assertEqual(state, GoalStatus.SUCCEEDED, text)

    def test_4_bad_goals_abort_naming_the_cause(self):
        self.home()
        state, text = self.send(goal("map", 0.1, 0.0, 0.0))
        self.assertEqual(state, GoalStatus.ABORTED)
        self.assertIn("unknown goal frame 'map'", text)
        state, text = self.send(goal("base_link", float("nan"), 0.0, 0.0))
        self.assertEqual(state, GoalStatus.ABORTED)
        self.assertIn("not finite", text)
        g = goal("odom", 0.1, 0.0, 0.0)
        g.target_pose.pose.orientation.w = 0.0
        state, text = self.send(g)
        self.assertEqual(state, GoalStatus.ABORTED)
        self.assertIn("zero norm", text)
        self.assertLess(math.hypot(*self.latest()[1:3]), 1e-9)   # nothing moved

    def test_5_cancel_stops_at_once(self):
        self.home()
        self.move_base.send_goal(goal("base_link", -0.6, 0.0, 0.0))
        rospy.sleep(1.0)
        self.assertLess(self.latest()[4], -0.2)     # under way
        self.move_base.cancel_goal()
        self.assertTrue(self.move_base.wait_for_result(rospy.Duration(5.0)))
        self.assertEqual(self.move_base.get_state(), GoalStatus.PREEMPTED)
        rospy.sleep(0.1)
        x = self.latest()[1]
        self.assertEqual(self.latest()[4:], (0.0, 0.0, 0.0))
        rospy.sleep(0.5)
        self.assertEqual(self.latest()[1], x)

    def test_6_reset_homes_the_base(self):
        state, text = self.send(goal("base_link", -0.2, 0.15, 0.4))
        self.assertEqual(state, GoalStatus.SUCCEEDED, text)
        rospy.sleep(0.1)
        self.assertGreater(math.hypot(*self.latest()[1:3]), 0.2)
        self.home()
        tf = self.tf.lookup_transform("odom", "base_footprint", rospy.Time(0), rospy.Duration(2.0))
        self.assertLess(math.hypot(tf.transform.translation.x, tf.transform.translation.y), 1e-6)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "sim_base", TestSimBase)
