#!/usr/bin/env python3
"""rostest node for calibrate_arm_mount.test: runs the command as a user would (rosrun, with
--execute and --out) against sim_grasp.launch with the arm mount believed 8 cm off, and checks
its JSON and YAML against the injected error."""
import json
import math
import os
import subprocess
import tempfile
import unittest

import rospy
import rostest
import yaml

INJECTED = [0.0, -0.08, 0.0, 0.0, 0.0, 0.0]     # m, rad: the launch's arm_mount_error


class CalibrateArmMount(unittest.TestCase):
    def test_the_injected_mount_error_is_measured(self):
        rospy.init_node("rt_calibrate_arm_mount")
        rospy.wait_for_service("grasp_object", timeout=240)     # the whole stack is up
        out = os.path.join(tempfile.mkdtemp(prefix="vs_grasping_calib_"), "arm_mount.yaml")
        run = subprocess.run(["rosrun", "vs_grasping", "calibrate_arm_mount", "--execute",
                              "--out", out], capture_output=True, text=True, timeout=800)
        lines = [ln for ln in run.stdout.splitlines() if ln.startswith("{")]
        self.assertTrue(lines, "no JSON line; stderr: %s" % run.stderr[-2000:])
        result = json.loads(lines[-1])
        rospy.loginfo("calibrate_arm_mount: %s", result)
        self.assertEqual(run.returncode, 0, result)
        self.assertEqual(result["code"], 0, result["message"])
        self.assertGreaterEqual(result["poses_used"], 6)
        est = result["arm_mount_error_estimate"]
        position_mm = 1000 * math.sqrt(sum((a - b) ** 2 for a, b in zip(est[:3], INJECTED[:3])))
        angle_deg = math.degrees(max(abs(a - b) for a, b in zip(est[3:], INJECTED[3:])))
        self.assertLess(position_mm, 3.0, result)
        self.assertLess(angle_deg, 0.3, result)
        with open(out) as f:
            written = yaml.safe_load(f)
        for a, b in zip([float(v) for v in written["arm_mount_error"].split()], est):
            self.assertAlmostEqual(a, b, places=4)
        # the correction undoes the error: for this pure offset, its negative
        correction = [float(v) for v in written["arm_mount_correction"].split()]
        for a, b in zip(correction, est):
            self.assertAlmostEqual(a, -b, places=3)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "rt_calibrate_arm_mount", CalibrateArmMount)
