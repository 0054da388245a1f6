#!/usr/bin/env python3
"""rostest node for test/ros/soak_smoke.test: `soak --mode no-reset` for a few episodes.

The soak runs as a subprocess with its own master port (~port), so it never talks to this
rostest's master; the test only reads what it writes (soak.json, the trial files) and prints.
"""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import rospy
import rostest

from vs_grasping.bench.scoring import CODE_NAMES
from vs_grasping.bench.soak import EPISODE_KEYS, MASTER, NODE_KEYS, SOAK_FILE

NUMBER = (int, float)
STACK_NODES = ("grasp_manager", "servo_node", "pybullet_bridge", "object_localizer",
               "marker_tracker", "pregrasp_planner", "octomap_builder", MASTER)


class TestSoakSmoke(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rt_soak_smoke")
        port = int(rospy.get_param("~port", 12130))
        cls.n = int(rospy.get_param("~episodes", 2))
        cls.out = tempfile.mkdtemp(prefix="soak_smoke_")
        cls.proc = subprocess.run(
            [sys.executable, "-m", "vs_grasping.bench.soak", "--episodes", str(cls.n),
             "--mode", "no-reset", "--object", "bottle", "--timeout", "300",
             "--out", cls.out, "--port", str(port)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=840)
        rospy.loginfo("soak output:\n%s\n%s", cls.proc.stderr[-4000:], cls.proc.stdout)
        with open(os.path.join(cls.out, SOAK_FILE)) as f:
            cls.doc = json.load(f)

    def test_completed_and_printed_a_summary(self):
        self.assertEqual(self.proc.returncode, 0, self.proc.stderr[-2000:])
        self.assertTrue(self.doc["complete"])
        self.assertIsNone(self.doc["stopped"])
        printed = json.loads(self.proc.stdout.strip().splitlines()[-1])
        self.assertEqual(printed["episodes"], self.n)
        self.assertEqual(printed["stuck"], [])
        for name in ("grasp_manager", MASTER):
            self.assertIn(name, printed["growth_pct"])
            self.assertIsInstance(printed["growth_pct"][name]["rss_mb"], NUMBER)

    def test_every_episode_answered_with_every_field(self):
        eps = self.doc["episodes"]
        self.assertEqual([e["episode"] for e in eps], list(range(1, self.n + 1)))
        # no-reset: placed once, then it grasps what it put back
        self.assertEqual([e["placed"] for e in eps], [True] + [False] * (self.n - 1))
        for e in eps:
            for k in EPISODE_KEYS:
                self.assertIn(k, e)
            self.assertFalse(e["stuck"], e["message"])
            self.assertFalse(e["aborted"], e["message"])     # the harness got an answer
            self.assertIn(e["code_name"], CODE_NAMES.values())
            self.assertIsInstance(e["success"], bool)
            self.assertIsInstance(e["answer_time_s"], NUMBER)
            self.assertGreater(e["answer_time_s"], 0.0)
            self.assertIsInstance(e["episode_time_s"], NUMBER)
            for k in ("start", "final"):
                self.assertEqual(len(e[k]), 2)
            self.assertIsInstance(e["put_back_error_m"], NUMBER)
            self.assertGreaterEqual(e["put_back_error_m"], 0.0)
            for name in STACK_NODES:
                self.assertIn(name, e["nodes"], sorted(e["nodes"]))
                stats = e["nodes"][name]
                self.assertEqual(sorted(stats), sorted(NODE_KEYS))
                self.assertGreater(stats["rss_mb"], 1.0)
                self.assertGreater(stats["fds"], 2)
                self.assertGreaterEqual(stats["threads"], 1)
            # every episode's log, plot and ground truth are in the trial folder
            for k in ("log", "plot", "ground_truth"):
                self.assertTrue(e[k], (k, e["episode"]))
                self.assertTrue(os.path.isfile(os.path.join(self.out, e[k])), e[k])
            with open(os.path.join(self.out, e["plot"]), "rb") as f:
                self.assertEqual(f.read(4), b"\x89PNG")
        # one process per node throughout (nothing died and respawned meanwhile)
        pids = {name: {e["nodes"][name]["pid"] for e in eps} for name in STACK_NODES}
        self.assertEqual({n: len(p) for n, p in pids.items()}, {n: 1 for n in STACK_NODES})

    def test_summary(self):
        s = self.doc["summary"]
        self.assertEqual(s["n_episodes"], self.n)
        self.assertEqual(s["stuck"], [])
        lo, hi = s["success_rate_ci95"]
        self.assertTrue(0.0 <= lo <= s["success_rate"] <= hi <= 1.0)
        self.assertEqual(s["growth_from_episode"], 1)            # fewer than 20 episodes
        g = s["growth"]["grasp_manager"]["rss_mb"]
        self.assertEqual((g["from_episode"], g["to_episode"]), (1, self.n))
        self.assertEqual(sum(s["outcome_codes"].values()), self.n)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "soak_smoke", TestSoakSmoke)
