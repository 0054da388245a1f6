"""The soak's bookkeeping without ROS (vs_grasping.bench.soak): the process table and the nodes'
/proc figures, the put-back error from ground truth, growth and the summary, the episode loop on
a fake ROS link (no-reset mode spawns once), and the episode plot that grasp_manager's memory
grew by."""
import gc
import json
import math
import os
import subprocess
import time

import numpy as np
import pytest

from vs_grasping.bench.benchmark_worker import GroundTruth
from vs_grasping.bench.scoring import wilson_interval
from vs_grasping.bench.soak import (EPISODE_KEYS, MASTER, NODE_KEYS, SOAK_FILE, Soak, SoakConfig,
                                    SoakWorker,
                                    _SoakLink, growth, node_name, node_pids, object_id,
                                    process_stats, process_table, put_back, short_summary,
                                    soak_summary,
                                    worker_args)
from vs_grasping.executive.episode_log import EpisodeLog


# ------------------------------------------------------------------------------ /proc
def test_node_pids_names_the_launchs_nodes_and_the_master():
    table = {
        100: (1, ["python3", "/opt/ros/bin/roslaunch", "vs_grasping", "sim_grasp.launch"]),
        101: (100, ["python3", "/x/scripts/grasp_manager", "__name:=grasp_manager",
                    "__log:=/tmp/g.log"]),
        102: (100, ["/x/lib/servo_node", "__name:=servo_node"]),
        103: (100, ["sh", "-c", "wrapper", "__name:=pybullet_bridge"]),   # a wrapper ...
        104: (103, ["python3", "bridge", "__name:=pybullet_bridge"]),     # ... and the node
        105: (101, ["python3", "-c", "a helper thread process"]),
        200: (1, ["python3", "/opt/ros/bin/roscore", "-p", "12100"]),
        201: (200, ["/usr/bin/python3", "/opt/ros/bin/rosmaster", "--core", "-p", "12100"]),
        202: (200, ["/opt/ros/lib/rosout/rosout", "__name:=rosout"]),
        300: (1, ["python3", "x", "__name:=someone_elses_node"]),
    }
    assert node_pids([100, 200], table) == {"grasp_manager": 101, "servo_node": 102,
                                           "pybullet_bridge": 104, MASTER: 201, "rosout": 202}
    assert node_pids([100], table)["pybullet_bridge"] == 104
    assert node_pids([999], table) == {}
    assert node_name(["a", "__name:=x"]) == "x" and node_name(["a"]) is None


def test_process_table_reads_parents_past_odd_command_names(tmp_path):
    for pid, stat, argv in ((7, "7 (we(ird) na)me) S 3 7 7 0", b"python3\0node\0__name:=a\0"),
                            (8, "8 (sh) S 7 7 7 0", b"sh\0")):
        d = tmp_path / str(pid)
        d.mkdir()
        (d / "stat").write_text(stat)
        (d / "cmdline").write_bytes(argv)
    (tmp_path / "self").mkdir()
    assert process_table(str(tmp_path)) == {7: (3, ["python3", "node", "__name:=a"]),
                                            8: (7, ["sh"])}


def test_process_stats_of_this_process_and_of_a_gone_one():
    s = process_stats(os.getpid())
    assert set(s) == set(NODE_KEYS) and s["pid"] == os.getpid()
    assert s["rss_mb"] > 5.0 and s["fds"] >= 3 and s["threads"] >= 1
    gone = subprocess.Popen(["true"])
    gone.wait()
    assert process_stats(gone.pid) is None
    assert node_pids([os.getppid()], process_table()) is not None     # the real /proc parses


# ------------------------------------------------------------------------------ put-back
def gt_rows(start=(0.55, -0.10), pushed=(0.0, 0.0), end=(0.0, 0.0), tipped=False):
    """Ground-truth rows (t, x, y, z, centre z, hand): stands, pushed, lifted 6 cm, put down."""
    x0, y0 = start
    rows = [(0.0, x0, y0, 0.74, 0.845, 0.3), (1.0, x0 + pushed[0], y0 + pushed[1], 0.74, 0.845,
                                              0.01)]
    for k in range(1, 7):
        rows.append((1.0 + k, x0 + pushed[0], y0 + pushed[1], 0.74 + 0.01 * k,
                     0.845 + 0.01 * k, 0.01))
    rows.append((9.0, x0 + end[0], y0 + end[1], 0.74, 0.76 if tipped else 0.845, 0.2))
    return rows


def test_put_back_error_pickup_shift_and_drift_toward_the_robot():
    p = put_back(gt_rows(pushed=(-0.004, 0.0), end=(-0.012, 0.0)))
    assert p["start"] == [0.55, -0.10] and p["pickup"] == pytest.approx([0.546, -0.10])
    assert p["put_back_error_m"] == pytest.approx(0.012)
    assert p["pickup_shift_m"] == pytest.approx(0.004)
    r0, r1 = math.hypot(0.55, -0.10), math.hypot(0.538, -0.10)
    assert p["toward_robot_m"] == pytest.approx(r0 - r1) and p["toward_robot_m"] > 0.01
    assert not p["tipped"]
    assert put_back(gt_rows(tipped=True))["tipped"]
    never_lifted = put_back(gt_rows()[:2])
    assert never_lifted["pickup"] is None and never_lifted["pickup_shift_m"] is None
    assert put_back([])["put_back_error_m"] is None


# ------------------------------------------------------------------------------ summary
def episode(n, success=True, rss=100.0, fds=40, pid=11, stuck=False, code="SUCCESS",
            error=0.002, answer=30.0):
    return {"episode": n, "success": success, "stuck": stuck, "aborted": stuck,
            "code_name": code, "answer_time_s": answer, "episode_time_s": 25.0,
            "put_back_error_m": error, "toward_robot_m": error, "pickup_shift_m": 0.001,
            "tipped": False, "pickup": [0.6, -0.1], "final": [0.6, -0.098],
            "nodes": {"grasp_manager": {"pid": pid, "rss_mb": rss, "fds": fds, "threads": 9},
                      MASTER: {"pid": 5, "rss_mb": 20.0, "fds": 12, "threads": 4}}}


def test_growth_from_an_episode_to_the_last():
    eps = [episode(n, rss=200.0 + n) for n in range(1, 31)]
    g = growth(eps, "grasp_manager", "rss_mb", 20)
    assert (g["from_episode"], g["to_episode"]) == (20, 30)
    assert g["from"] == 220.0 and g["to"] == 230.0
    assert g["growth_pct"] == pytest.approx(100.0 * 10 / 220)
    assert g["per_episode"] == pytest.approx(1.0) and not g["restarted"]
    assert growth(eps, "grasp_manager", "fds", 20)["growth_pct"] == 0.0
    assert growth(eps, "nobody", "rss_mb", 1) is None
    assert growth(eps[:1], "grasp_manager", "rss_mb", 1) is None
    eps[-1]["nodes"]["grasp_manager"]["pid"] = 12                  # respawned
    assert growth(eps, "grasp_manager", "rss_mb", 20)["restarted"]


def test_soak_summary_counts_rates_stuck_growth_and_put_back():
    eps = [episode(n, rss=100.0 + (n >= 25) * 20.0, error=0.001 * n) for n in range(1, 31)]
    eps[3].update(success=False, code_name="GRASP_FAILED", put_back_error_m=0.05)
    eps[4].update(success=False, stuck=True, aborted=True, code_name="ABORTED",
                  answer_time_s=None, put_back_error_m=None)
    s = soak_summary(eps, growth_from=20)
    assert (s["n_episodes"], s["n_success"]) == (30, 28)
    assert s["success_rate_ci95"] == list(wilson_interval(28, 30))
    assert s["outcome_codes"] == {"SUCCESS": 28, "GRASP_FAILED": 1, "ABORTED": 1}
    assert s["stuck"] == [5] and s["aborted"] == [5]
    assert s["growth_from_episode"] == 20
    assert s["growth"]["grasp_manager"]["rss_mb"]["growth_pct"] == pytest.approx(20.0)
    assert s["max_rss_growth_pct"] == {"node": "grasp_manager", "growth_pct": pytest.approx(20.0)}
    assert s["growth"][MASTER]["fds"]["growth_pct"] == 0.0
    assert s["answer_time_s"]["n"] == 29
    pb = s["put_back"]                           # over the 28 successes only
    assert pb["n"] == 28 and pb["max"] == pytest.approx(0.030)
    assert pb["within_5mm"] == 3                 # episodes 1, 2, 3 (4 and 5 failed)
    assert pb["set_down"]["n"] == 28 and pb["set_down"]["max"] == pytest.approx(0.002)
    json.dumps(s)
    short = soak_summary(eps[:5], growth_from=20)    # too few episodes: growth from the first
    assert short["growth_from_episode"] == 1
    assert short["growth"]["grasp_manager"]["rss_mb"]["from_episode"] == 1
    empty = soak_summary([])
    assert empty["n_episodes"] == 0 and empty["success_rate"] is None


def test_config_is_validated():
    cfg = SoakConfig(episodes=5, out="/tmp/x", mode="no-reset").validate()
    assert worker_args(cfg).work_dir == "/tmp/x/stack" and worker_args(cfg).port == 12100
    assert object_id("bottle") == "water_bottle" and object_id("tall_mug") == "tall_mug"
    for bad, what in ((dict(episodes=0), "--episodes"), (dict(mode="reset"), "--mode"),
                      (dict(objects=("mug",)), "unknown object"),
                      (dict(mode="no-reset", objects=("water_bottle", "orange")), "one --object"),
                      (dict(timeout=1.0), "--timeout"), (dict(growth_from=0), "--growth-from"),
                      (dict(position=(0.0, math.nan)), "--position")):
        with pytest.raises(ValueError, match=what):
            SoakConfig(**dict(dict(episodes=5, out="/tmp/x"), **bad)).validate()


# ------------------------------------------------------------------------------ the loop
class FakeRos:
    """The worker's ROS link without ROS: each grasp lifts the bottle 6 cm and sets it down 12 mm
    closer to the robot (the drift the soak measures); sim time advances 0.1 s per read."""

    SERVICES = ()

    def __init__(self):
        self.t, self.calls, self.x, self.lifted = 100.0, [], 0.55, False

    def reset(self, **kw):
        self.calls.append("reset")
        return 0, ""

    def spawn(self, **kw):
        self.calls.append("spawn")
        self.x = 0.55
        return 0, ""

    def ground_truth_reader(self):
        def read(names):
            self.t += 0.1
            z = 0.74 + (0.06 if self.lifted else 0.0)
            return [GroundTruth(0, "", self.t, (self.x, -0.1, z), (0, 0, 0, 1),
                                (self.x, -0.1, z + 0.1))]
        return read

    def grasp(self, object_class):
        self.calls.append("grasp")
        time.sleep(0.15)
        self.lifted = True
        time.sleep(0.15)
        self.lifted, self.x = False, self.x - 0.012
        time.sleep(0.15)
        return {"success": True, "code": 0, "code_name": "SUCCESS", "message": "held",
                "final_error": 0.004, "duration": 20.0, "servo_time": 5.0, "recoveries": 0,
                "recovery_log": [], "log": "", "plot": "",
                "object_position": (self.x + 0.012 + 0.003, -0.1, 0.845)}


def test_the_soaks_worker_follows_no_parent(tmp_path):
    cfg = SoakConfig(episodes=1, out=str(tmp_path)).validate()
    w = SoakWorker(worker_args(cfg), _SoakLink(FakeRos()))
    assert w.parent == os.getppid()             # so the worker's "runner gone" check never fires


class StandInWorker(SoakWorker):
    """A benchmark worker whose master and stack are `sleep` processes (no ROS)."""

    def start_master(self):
        self.master = subprocess.Popen(["sleep", "60"])

    def ensure_stack(self, trial):
        if self.stack_alive():
            return False
        self.stack, self.stack_config = subprocess.Popen(["sleep", "60"]), trial.stack
        return True

    def shutdown(self):
        for p in (self.stack, self.master):
            p.kill()
            p.wait()


@pytest.mark.parametrize("mode", ["no-reset", "respawn"])
def test_soak_runs_episodes_on_one_stack_and_writes_every_record(tmp_path, mode):
    cfg = SoakConfig(episodes=3, out=str(tmp_path), mode=mode, settle_time=0.2).validate()
    ros = FakeRos()
    link = _SoakLink(ros)
    soak = Soak(cfg, StandInWorker(worker_args(cfg), link), link, say=lambda m: None)
    try:
        soak.run()
    finally:
        soak.worker.shutdown()
    if mode == "no-reset":       # placed once, then it grasps what it put back
        assert ros.calls == ["reset", "spawn", "grasp", "grasp", "grasp"]
        assert [e["placed"] for e in soak.episodes] == [True, False, False]
    else:
        assert ros.calls == ["reset", "spawn", "grasp"] * 3
    with open(tmp_path / SOAK_FILE) as f:
        doc = json.load(f)
    assert doc["complete"] and len(doc["episodes"]) == 3
    for e in doc["episodes"]:
        assert set(EPISODE_KEYS) <= set(e)
        assert e["success"] and not e["stuck"] and 0.4 < e["answer_time_s"] < 5.0
        assert e["put_back_error_m"] == pytest.approx(0.012, abs=1e-6)
        assert e["toward_robot_m"] > 0.011
        assert e["estimate_error_m"] == pytest.approx(0.003, abs=1e-6)
        assert os.path.isfile(tmp_path / e["ground_truth"])
        assert {MASTER} <= set(e["nodes"]) or e["nodes"] == {}     # `sleep` has no __name
    starts = [e["start"][0] for e in doc["episodes"]]
    if mode == "no-reset":        # the drift adds up: each episode starts where the last ended
        assert starts == pytest.approx([0.55, 0.538, 0.526])
    else:
        assert starts == pytest.approx([0.55] * 3)
    assert doc["summary"]["n_success"] == 3
    short = short_summary(doc["summary"])
    assert short["successes"] == 3 and short["put_back_error_mm"]["median"] == 12.0
    assert short["put_back_error_mm"]["within_5mm"] == 0 and short["stuck"] == []
    # the fake moves the bottle while it is up: it leaves the table at one place, lands 12 mm off
    assert short["set_down_error_mm"]["median"] == 12.0


class NeverStartsWorker(StandInWorker):
    def ensure_stack(self, trial):
        from vs_grasping.bench.benchmark_worker import Aborted
        raise Aborted("the grasp stack exited (code 1) while starting")


def test_a_stack_that_never_starts_is_recorded_and_stops_the_soak(tmp_path):
    cfg = SoakConfig(episodes=10, out=str(tmp_path)).validate()
    link = _SoakLink(FakeRos())
    soak = Soak(cfg, NeverStartsWorker(worker_args(cfg), link), link, say=lambda m: None)
    try:
        soak.run()
    finally:
        soak.worker.master.kill()
        soak.worker.master.wait()
    assert [e["episode"] for e in soak.episodes] == [1, 2, 3]      # MAX_START_FAILURES
    assert all(e["aborted"] and e["code_name"] == "ABORTED" and not e["stuck"]
               for e in soak.episodes)
    assert "failed to start 3 times" in soak.stopped
    assert not soak.document()["complete"]


# ------------------------------------------------------------------------------ the plot
def test_episode_plot_frees_its_figure_at_once(tmp_path):
    """grasp_manager's RSS rose about 1 MB per grasp: each episode's matplotlib Figure (reference
    cycles only the cyclic collector frees) stayed until a rare full collection. plot() must
    leave no Figure behind even with the automatic collector off."""
    from matplotlib.figure import Figure
    log = EpisodeLog(0.0)
    for k in range(100):
        log.sample(0.05 * k, "VISUAL_SERVO", (0.5, 0.0, 0.8), (0.5, 0.0, 0.81), 0.01,
                   np.zeros(6), np.zeros(6))
    log.event(0.0, "state", "VISUAL_SERVO")
    log.event(5.0, "result", "SUCCESS", "held")
    gc.collect()
    before = sum(isinstance(o, Figure) for o in gc.get_objects())
    gc.disable()
    try:
        for k in range(3):
            log.plot(str(tmp_path / ("ep%d.png" % k)), title="bottle", stopping_distance=0.005)
        alive = sum(isinstance(o, Figure) for o in gc.get_objects())
    finally:
        gc.enable()
    assert alive == before
    assert (tmp_path / "ep2.png").read_bytes()[:4] == b"\x89PNG"


def test_release_free_memory_returns_a_threads_freed_heap():
    """The rest of that growth: memory a grasp's thread (one per service call or action goal)
    allocated in its own malloc arena and freed stayed in the RSS until malloc_trim."""
    import ctypes
    import threading
    from vs_grasping.executive.grasp_session import release_free_memory
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]

    def rss_mb():
        return process_stats(os.getpid())["rss_mb"]

    def grasp_like():
        blocks = [libc.malloc(1000) for _ in range(30000)]
        for b in blocks:
            ctypes.memset(b, 1, 1000)
        for b in blocks[:-1]:          # the last one pins the arena's top: free alone keeps it
            libc.free(b)
    t = threading.Thread(target=grasp_like)
    t.start()
    t.join()
    before = rss_mb()
    assert release_free_memory()
    assert before - rss_mb() > 15.0     # of the 30 MB freed
