#!/usr/bin/env python3
"""rostest node for test/ros/benchmark_smoke.test: `benchmark --scenario smoke` with one worker.

The runner is started as a subprocess with its own master port (~base_port), so it never talks
to this rostest's master; the test only reads the files it writes.
"""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import rospy
import rostest

from vs_grasping.bench.scoring import RESULT_KEYS

NUMBER = (int, float)


class TestBenchmarkSmoke(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_benchmark_smoke")
        port = int(rospy.get_param("~base_port", 11931))
        cls.out = tempfile.mkdtemp(prefix="bench_smoke_")
        cls.proc = subprocess.run(
            [sys.executable, "-m", "vs_grasping.bench.benchmark_runner", "--scenario", "smoke",
             "--out", cls.out, "--workers", "1", "--base-port", str(port)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=1700)
        rospy.loginfo("benchmark output:\n%s", cls.proc.stdout[-4000:])
        with open(os.path.join(cls.out, "results.json")) as f:
            cls.doc = json.load(f)

    def test_runner_completed(self):
        self.assertEqual(self.proc.returncode, 0, self.proc.stdout[-2000:])
        self.assertTrue(self.doc["complete"])

    def test_results_schema_and_types(self):
        doc = self.doc
        self.assertEqual(doc["scenario"], "smoke")
        self.assertEqual(len(doc["trials"]), 3)
        self.assertEqual([r["index"] for r in doc["trials"]], [0, 1, 2])
        for r in doc["trials"]:
            for k in RESULT_KEYS:
                self.assertIn(k, r)
            self.assertIsInstance(r["success"], bool)
            self.assertIsInstance(r["visual_feedback"], bool)
            self.assertIsInstance(r["code"], int)
            self.assertIsInstance(r["recoveries"], int)
            self.assertIsInstance(r["object"], str)
            self.assertIsInstance(r["class"], str)
            self.assertIsInstance(r["log"], str)
            self.assertEqual(len(r["position"]), 2)
            self.assertTrue(all(isinstance(v, NUMBER) for v in r["position"]))
            self.assertEqual(len(r["arm_mount_error"]), 6)
            self.assertIsInstance(r["yaw"], NUMBER)
            self.assertIsInstance(r["lift_height"], NUMBER)
            for k in ("final_error", "servo_time", "episode_time"):
                self.assertTrue(r[k] is None or isinstance(r[k], NUMBER), (k, r[k]))
            # a trial the harness aborted means the stack died or hung: the wiring is broken
            self.assertFalse(r["aborted_by_benchmark"], r["message"])
            self.assertGreater(r["sim_time"], 0.0)
            self.assertTrue(os.path.isfile(os.path.join(self.out, r["ground_truth"])))
            if r["log"]:
                self.assertTrue(os.path.isfile(os.path.join(self.out, r["log"])))
        s = doc["summary"]
        for k in ("success_rate", "by_position", "by_object", "success_rate_3cm"):
            self.assertIn(k, s)
        self.assertEqual(s["n_trials"], 3)
        self.assertTrue(0.0 <= s["success_rate"] <= 1.0)
        self.assertEqual(sum(v["n"] for v in s["by_position"].values()), 3)
        self.assertEqual(sum(v["n"] for v in s["by_object"].values()), 3)
        self.assertGreater(s["wall_time_s"], 0.0)
        self.assertGreater(s["real_time_factor"], 0.0)

    def test_summary_and_heatmap_written(self):
        with open(os.path.join(self.out, "summary.md")) as f:
            md = f.read()
        self.assertIn("# Benchmark `smoke`", md)
        self.assertIn("| y (m) \\ x (m) |", md)
        self.assertIn("| water_bottle | tall_mug | coffee_cup |", md)
        with open(os.path.join(self.out, "grid_heatmap.png"), "rb") as f:
            self.assertEqual(f.read(4), b"\x89PNG")


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "benchmark_smoke", TestBenchmarkSmoke)
