#!/usr/bin/env python3
"""rostest node for test/ros/planning.test: octomap_builder + pregrasp_planner against the simulator."""
import os
import tempfile
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import PointStamped
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

import actionlib
from vs_grasping.msg import PlanAndExecutePregraspAction, PlanAndExecutePregraspGoal, PlanningStatus
from vs_grasping.sim.objects import visible_surface_point
from vs_grasping.srv import (GetGroundTruth, OctomapClear, OctomapGet, OctomapSave, PlanPregrasp,
                             SpawnObject)

SWEEP = (-0.6, -0.3, 0.0, 0.3)


class TestPlanning(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_planning")
        for name in ("sim/spawn_object", "octomap_builder/get", "pregrasp_planner/plan"):
            rospy.wait_for_service(name, timeout=300)
        cls.head = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        cls.tf = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf)
        spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        r = spawn(object_id="water_bottle", name="", x=0.0, y=0.10, yaw=0.0)
        assert r.status.code == 0, r.status.message
        rospy.sleep(0.5)

    def sweep(self):
        rospy.ServiceProxy("octomap_builder/clear", OctomapClear)(keep_exclusions=False)
        for pan in SWEEP:
            self.head.publish(Float64(pan))
            rospy.sleep(1.5)          # sim time: head moves at 1.5 rad/s, then frames integrate

    def test_1_map_services(self):
        self.sweep()
        got = rospy.ServiceProxy("octomap_builder/get", OctomapGet)(with_exclusions=True)
        self.assertEqual(got.status.code, PlanningStatus.SUCCESS, got.status.message)
        occ = np.array([[p.x, p.y, p.z] for p in got.occupied])
        self.assertGreater(np.sum(np.abs(occ[:, 2] - 0.7325) < 0.016), 2000)   # the table top
        self.assertGreater(len(got.data), 1000)
        markers = rospy.wait_for_message("octomap_builder/occupied_cells", MarkerArray, 10.0)
        self.assertGreater(len(markers.markers[0].points), 1000)
        path = os.path.join(tempfile.mkdtemp(), "scene.bt")
        saved = rospy.ServiceProxy("octomap_builder/save", OctomapSave)(path=path)
        self.assertEqual(saved.status.code, PlanningStatus.SUCCESS, saved.status.message)
        self.assertTrue(os.path.getsize(path) > 1000)
        bad = rospy.ServiceProxy("octomap_builder/save", OctomapSave)(path="/nonexistent/x.bt")
        self.assertEqual(bad.status.code, PlanningStatus.IO_ERROR)

    def target(self):
        gt = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)(names=["water_bottle"])
        p, cam = gt.object_poses[0].position, gt.camera_pose.position
        t = PointStamped()
        t.header.frame_id = "base_link"
        t.point.x, t.point.y, t.point.z = visible_surface_point(
            "water_bottle", (p.x, p.y), (cam.x, cam.y), table_height=p.z)
        return t

    def test_2_plan_and_execute_pregrasp(self):
        self.sweep()
        plan = rospy.ServiceProxy("pregrasp_planner/plan", PlanPregrasp)
        origin = plan(target=PointStamped(), object_class="bottle", execute=False)  # in the body
        self.assertEqual(origin.status.code, PlanningStatus.NO_PREGRASP, origin.status.message)
        self.assertTrue(origin.status.message)
        bad_t = self.target()
        bad_t.point.x = 3.0
        far = plan(target=bad_t, object_class="bottle", execute=False)
        self.assertEqual(far.status.code, PlanningStatus.NO_PREGRASP, far.status.message)
        r = plan(target=self.target(), object_class="bottle", execute=True)
        self.assertEqual(r.status.code, PlanningStatus.SUCCESS, r.status.message)
        self.assertLess(r.final_error, 0.03)
        hand = self.tf.lookup_transform("base_link", "hand_tool", rospy.Time(0),
                                        rospy.Duration(2.0)).transform.translation
        want = r.pregrasp.pose.position
        self.assertLess(np.linalg.norm([hand.x - want.x, hand.y - want.y, hand.z - want.z]), 0.02)
        self.assertIn(r.rule, ("reference-horizontal", "reference-angled", "candidate"))

    def test_3_action_plans_only(self):
        client = actionlib.SimpleActionClient("pregrasp_planner/plan_and_execute",
                                              PlanAndExecutePregraspAction)
        self.assertTrue(client.wait_for_server(rospy.Duration(10)))
        client.send_goal(PlanAndExecutePregraspGoal(target=self.target(), object_class="bottle",
                                                    execute=False))
        self.assertTrue(client.wait_for_result(rospy.Duration(60)))
        res = client.get_result()
        self.assertEqual(res.status.code, PlanningStatus.SUCCESS, res.status.message)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "planning", TestPlanning)
