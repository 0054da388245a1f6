#!/usr/bin/env python3
"""rostest node for test/ros/planning_box.test: the pregrasp motion around a box, by ground truth.

Scene (as test/unit/planning/test_motion_planner_sim.py builds it on the Simulator class): the water bottle at grid
(0, 0.10) m and a 8 x 10 x 18 cm box standing on the table between the resting arm and it,
spawned through sim/spawn_box. The head sweep builds the OctoMap; the map must hold the table and
the box but not the arm; pregrasp_planner/plan (execute) must succeed and arrive, and
sim/get_contacts must report no robot link touching the box or the table during the motion.
"""
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from geometry_msgs.msg import Point, PointStamped, Pose, Quaternion
from std_msgs.msg import Float64

from vs_grasping.msg import PlanningStatus, SimStatus
from vs_grasping.sim.objects import visible_surface_point
from vs_grasping.srv import (GetContacts, GetGroundTruth, OctomapClear, OctomapGet, PlanPregrasp,
                             SpawnBox, SpawnObject)

SWEEP = (-0.6, -0.3, 0.0, 0.3)             # rad, head pans of the sweep
BOX_SIZE = (0.08, 0.10, 0.18)              # m, full edges
BOX_CENTRE = (0.44, -0.27, 0.74 + 0.09)    # m, base_link: on the table between arm and object
ARM_LINKS = ["j2s6s300_link_%d" % i for i in (2, 3, 5, 6)]


class TestPlanningBox(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_planning_box")
        for name in ("sim/spawn_box", "sim/get_contacts", "sim/spawn_object",
                     "octomap_builder/get", "pregrasp_planner/plan"):
            rospy.wait_for_service(name, timeout=300)
        cls.head = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
        cls.tf = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf)
        cls.contacts = rospy.ServiceProxy("sim/get_contacts", GetContacts)
        spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        r = spawn(object_id="water_bottle", name="", x=0.0, y=0.10, yaw=0.0)
        assert r.status.code == SimStatus.SUCCESS, r.status.message
        box = rospy.ServiceProxy("sim/spawn_box", SpawnBox)
        r = box(name="box", size=BOX_SIZE,
                pose=Pose(position=Point(*BOX_CENTRE), orientation=Quaternion(0, 0, 0, 1)))
        assert r.status.code == SimStatus.SUCCESS, r.status.message
        rospy.sleep(0.5)
        # the head sweep builds the map the planner uses
        rospy.ServiceProxy("octomap_builder/clear", OctomapClear)(keep_exclusions=False)
        for pan in SWEEP:
            cls.head.publish(Float64(pan))
            rospy.sleep(1.5)          # sim time: the head moves at 1.5 rad/s, frames integrate
        got = rospy.ServiceProxy("octomap_builder/get", OctomapGet)(with_exclusions=True)
        assert got.status.code == PlanningStatus.SUCCESS, got.status.message
        cls.occupied = np.array([[p.x, p.y, p.z] for p in got.occupied]).reshape(-1, 3)

    def test_1_spawn_box_and_contacts_services_refuse_bad_requests(self):
        box = rospy.ServiceProxy("sim/spawn_box", SpawnBox)
        pose = Pose(position=Point(0.6, 0.3, 0.9), orientation=Quaternion(0, 0, 0, 1))
        taken = box(name="box", size=(0.1, 0.1, 0.1), pose=pose)
        self.assertEqual(taken.status.code, SimStatus.INVALID_REQUEST, taken.status.message)
        self.assertIn("exists", taken.status.message)
        flat = box(name="flat", size=(0.1, 0.0, 0.1), pose=pose)
        self.assertEqual(flat.status.code, SimStatus.INVALID_REQUEST, flat.status.message)
        pose.orientation = Quaternion(0, 0, 0, 0)
        bad_q = box(name="bad_q", size=(0.1, 0.1, 0.1), pose=pose)
        self.assertEqual(bad_q.status.code, SimStatus.INVALID_REQUEST, bad_q.status.message)
        unknown = self.contacts(bodies=["no_such_body"], clear=False)
        self.assertEqual(unknown.status.code, SimStatus.NOT_FOUND, unknown.status.message)
        # the bottle, the box and the table stand on the floor / table; the arm rests untouched
        ok = self.contacts(bodies=["box", "table"], clear=False)
        self.assertEqual(ok.status.code, SimStatus.SUCCESS, ok.status.message)
        self.assertEqual(list(ok.robot_links), [], ok.status.message)

    def test_2_map_holds_table_and_box_not_arm(self):
        occ = self.occupied
        table = np.sum((np.abs(occ[:, 2] - 0.7325) < 0.016) & (occ[:, 0] > 0.36))
        self.assertGreater(table, 2000, "only %d table-top voxels" % table)
        lo = np.array(BOX_CENTRE) - np.array(BOX_SIZE) / 2 - 0.02
        hi = np.array(BOX_CENTRE) + np.array(BOX_SIZE) / 2 + 0.02
        at_box = int(np.sum(np.all((occ >= lo) & (occ <= hi), axis=1)))
        # above the table top only: the box's own voxels, not the table's under it
        above = int(np.sum(np.all((occ >= lo) & (occ <= hi), axis=1) & (occ[:, 2] > 0.76)))
        self.assertGreater(above, 50, "only %d voxels at the box (%d with the table)"
                           % (above, at_box))
        for link in ARM_LINKS:
            p = self.tf.lookup_transform("base_link", link, rospy.Time(0),
                                         rospy.Duration(2.0)).transform.translation
            near = int(np.sum(np.linalg.norm(occ - [p.x, p.y, p.z], axis=1) < 0.06))
            self.assertEqual(near, 0, "%d voxels on %s" % (near, link))

    def target(self):
        gt = rospy.ServiceProxy("sim/get_ground_truth", GetGroundTruth)(names=["water_bottle"])
        self.assertEqual(gt.status.code, SimStatus.SUCCESS, gt.status.message)
        p, cam = gt.object_poses[0].position, gt.camera_pose.position
        t = PointStamped()
        t.header.frame_id = "base_link"
        t.point.x, t.point.y, t.point.z = visible_surface_point(
            "water_bottle", (p.x, p.y), (cam.x, cam.y), table_height=p.z)
        return t

    def test_3_pregrasp_motion_never_touches_box_or_table(self):
        cleared = self.contacts(bodies=[], clear=True)
        self.assertEqual(cleared.status.code, SimStatus.SUCCESS, cleared.status.message)
        plan = rospy.ServiceProxy("pregrasp_planner/plan", PlanPregrasp)
        r = plan(target=self.target(), object_class="bottle", execute=True)
        self.assertEqual(r.status.code, PlanningStatus.SUCCESS, r.status.message)
        rospy.loginfo("planned: %s (RRT-Connect %.3f s, motion %.2f s)", r.status.message,
                      r.planning_time, r.trajectory_duration)
        # the box blocks the straight joint-space line: RRT-Connect had to find a detour
        self.assertGreater(r.planning_time, 0.0, "the direct line was free: no detour tested")
        # arrived: joints and hand where the plan put them
        self.assertLess(r.final_error, 0.03)
        hand = self.tf.lookup_transform("base_link", "hand_tool", rospy.Time(0),
                                        rospy.Duration(2.0)).transform.translation
        want = r.pregrasp.pose.position
        self.assertLess(np.linalg.norm([hand.x - want.x, hand.y - want.y, hand.z - want.z]),
                        0.02)
        # ground truth: nothing of the robot touched the box or the table all along
        touched = self.contacts(bodies=["box", "table"], clear=False)
        self.assertEqual(touched.status.code, SimStatus.SUCCESS, touched.status.message)
        self.assertEqual(list(zip(touched.robot_links, touched.bodies)), [],
                         touched.status.message)
        self.assertEqual(touched.max_force, 0.0)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "planning_box", TestPlanningBox)
