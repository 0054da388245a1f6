"""`rosrun vs_grasping soak`: N grasps in one running stack, the stack's health per episode.

  rosrun vs_grasping soak --episodes N [--mode respawn|no-reset] [--object bottle ...] --out DIR

One benchmark worker (`bench.benchmark_worker.Worker`: its own master on --port, the simulated
robot and grasp stack from `sim_grasp.launch`, `real_time_factor:=0`) runs the episodes in turn,
each a benchmark trial scored from the simulator's ground truth (lift > `success_lift`):
  respawn   every episode resets the scene and spawns the object (the --object list in turn) at
            --position;
  no-reset  the object is spawned once (again only after a stack restart); every later episode
            grasps it where the previous one put it back, as a person clearing a table would.
The stack is started once and restarted only when it died or an episode got no answer within
--timeout (such an episode is `stuck`).

Recorded per episode (`EPISODE_KEYS`): outcome (code, code name, scored success), the time to
answer (s wall, the /grasp_object call; the reply's sim duration too), each node's RSS (MB), open
file descriptors and thread count read from /proc (`node_pids`: the launch's processes, named by
their `__name:=` argument, and the master), the object where it stood at the episode's start,
where it was when it left the table (`pickup`), where it ended and the put-back error (m,
horizontal, end to start; ground truth, read by scoring only); the episode log, plot and
ground_truth.csv under DIR/trials/.

DIR/soak.json ({"config", "episodes", "summary"}) is rewritten whole after every episode
(vs_grasping.atomic_file), so an interrupted soak keeps what it measured; the summary
(`soak_summary`: success rate with the benchmark's 95% Wilson interval, stuck episodes, RSS / fd /
thread growth per node from episode --growth-from to the last, put-back error statistics) is in
it, and its headline figures (`short_summary`) are printed as one JSON line at the end.
DIR/stack/ has the master's and the stack's logs; progress lines go to stderr.
Exit status: 0 when every episode was run, 1 when the soak stopped early (the stack would not
start, or Ctrl-C), 2 for bad arguments.

The bookkeeping (process table, growth, summary) is plain Python, tested without ROS.
"""
import argparse
import csv
import json
import math
import os
import signal
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

from vs_grasping.atomic_file import write_json
from vs_grasping.bench.benchmark_worker import Aborted, Worker
from vs_grasping.bench.result_store import json_safe
from vs_grasping.bench.scoring import make_result, wilson_interval
from vs_grasping.bench.trial import StackConfig, Trial
from vs_grasping.sim.objects import OBJECTS

MODES = ("respawn", "no-reset")
SOAK_FILE = "soak.json"
MASTER = "rosmaster"            # the master's entry in an episode's `nodes`
MAX_START_FAILURES = 3          # stack start failures in a row before the soak gives up
PICKUP_RISE = 0.005             # m: the object's centre this much above its start has left the table
TIPPED_DROP = 0.02              # m: the centre this much below its start: the object fell over
PUT_BACK_TOLERANCE = 0.005      # m, the target for the put-back error

# Keys of every episode record (the rostest checks them).
EPISODE_KEYS = ("episode", "mode", "object", "class", "placed", "stack_launched", "success",
                "reported_success", "code", "code_name", "message", "stuck", "aborted",
                "answer_time_s", "episode_time_s", "wall_time_s", "lift_height", "start",
                "pickup", "final", "put_back_error_m", "pickup_shift_m", "toward_robot_m",
                "tipped", "estimate", "estimate_error_m", "log", "plot", "ground_truth",
                "nodes")
NODE_KEYS = ("pid", "rss_mb", "fds", "threads")


@dataclass
class SoakConfig:
    """What a soak runs (validated; units in the comments)."""
    episodes: int
    out: str
    mode: str = "respawn"
    objects: Tuple[str, ...] = ("water_bottle",)     # catalogue ids, taken in turn
    position: Tuple[float, float] = (0.0, 0.10)     # m, the benchmark's table grid frame
    yaw: float = 0.0                                # rad
    table_height: float = 0.74                      # m
    timeout: float = 600.0                          # s wall: no answer by then = stuck
    settle_time: float = 0.5                        # s sim, after a spawn
    success_lift: float = 0.02                      # m, the benchmark's criterion
    growth_from: int = 20                           # 1-based episode growth is measured from
    port: int = 12100                               # the soak's ROS master
    launch: str = "sim_grasp.launch"
    launch_args: Tuple[str, ...] = ()
    startup_timeout: float = 300.0                  # s wall for the stack to come up
    seed: int = 0

    def validate(self):
        def check(ok, what):
            if not ok:
                raise ValueError(what)
        check(self.episodes >= 1, "--episodes must be >= 1, got %d" % self.episodes)
        check(self.mode in MODES, "--mode must be one of %s, got %r" % (", ".join(MODES),
                                                                         self.mode))
        check(len(self.objects) >= 1, "--object: at least one object")
        for o in self.objects:
            check(o in OBJECTS, "--object: unknown object %r (known: %s)"
                  % (o, ", ".join(sorted(OBJECTS))))
        check(self.mode != "no-reset" or len(set(self.objects)) == 1,
              "--mode no-reset grasps the one object it puts back: give one --object")
        check(all(math.isfinite(v) and abs(v) <= 1.0 for v in self.position),
              "--position must be within 1 m of the grid origin")
        check(math.isfinite(self.yaw), "--yaw must be finite")
        check(0.55 <= self.table_height <= 0.90, "--table-height must be in [0.55, 0.90] m")
        check(10.0 <= self.timeout <= 7200.0, "--timeout must be in [10, 7200] s")
        check(0.0 <= self.settle_time <= 30.0, "--settle-time must be in [0, 30] s")
        check(0.0 < self.success_lift < 0.2, "--success-lift must be in (0, 0.2) m")
        check(self.growth_from >= 1, "--growth-from must be >= 1")
        check(1024 <= self.port <= 65535, "--port must be in [1024, 65535]")
        check(self.startup_timeout > 0.0, "--startup-timeout must be > 0 s")
        return self


def object_id(name: str) -> str:
    """A catalogue id, or a class name -> the first benchmark object of that class
    ('bottle' -> 'water_bottle'); unknown names are returned as given (validate refuses them)."""
    if name in OBJECTS:
        return name
    for oid, spec in OBJECTS.items():
        if spec.class_name == name:
            return oid
    return name


# ------------------------------------------------------------------------------ /proc
def process_table(proc="/proc") -> Dict[int, Tuple[int, List[str]]]:
    """{pid: (parent pid, argv)} of the processes readable in `proc`."""
    out = {}
    for entry in os.listdir(proc):
        if not entry.isdigit():
            continue
        try:
            with open(os.path.join(proc, entry, "stat")) as f:
                stat = f.read()
            with open(os.path.join(proc, entry, "cmdline"), "rb") as f:
                argv = [a.decode("utf-8", "replace") for a in f.read().split(b"\0") if a]
        except OSError:                       # gone meanwhile
            continue
        # "pid (comm) state ppid ...": comm may hold spaces and parentheses
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        out[int(entry)] = (ppid, argv)
    return out


def node_name(argv: Sequence[str]) -> Optional[str]:
    """The ROS node name roslaunch gave a process (its `__name:=NAME` argument), or None."""
    for a in argv:
        if a.startswith("__name:="):
            return a[len("__name:="):]
    return None


def node_pids(roots: Sequence[int], table: Dict[int, Tuple[int, List[str]]]) -> Dict[str, int]:
    """{node name: pid} of the processes below the `roots` (e.g. roslaunch and roscore): nodes by
    their `__name:=`, the master (`rosmaster` in its argv) as MASTER. Where a wrapper and its
    child both carry the name, the deeper process (the node itself) wins."""
    children: Dict[int, List[int]] = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    out: Dict[str, int] = {}
    queue = [r for r in roots if r in table]
    seen = set()
    while queue:                              # breadth first: deeper processes come later
        pid = queue.pop(0)
        if pid in seen:
            continue
        seen.add(pid)
        argv = table[pid][1]
        name = node_name(argv)
        if name is None and any(os.path.basename(a) == "rosmaster" for a in argv[:2]):
            name = MASTER
        if name is not None:
            out[name] = pid
        queue.extend(sorted(children.get(pid, [])))
    return out


def process_stats(pid: int, proc="/proc") -> Optional[dict]:
    """RSS (MB), open file descriptors and threads of one process, or None when it is gone."""
    base = os.path.join(proc, str(pid))
    try:
        rss_kb = threads = None
        with open(os.path.join(base, "status")) as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    rss_kb = int(line.split()[1])
                elif line.startswith("Threads:"):
                    threads = int(line.split()[1])
        fds = len(os.listdir(os.path.join(base, "fd")))
    except (OSError, ValueError):
        return None
    if rss_kb is None or threads is None:
        return None
    return {"pid": pid, "rss_mb": rss_kb / 1024.0, "fds": fds, "threads": threads}


def stack_stats(roots: Sequence[int], proc="/proc") -> Dict[str, dict]:
    """{node: process_stats} for every node below `roots` (see node_pids)."""
    out = {}
    for name, pid in sorted(node_pids(roots, process_table(proc)).items()):
        s = process_stats(pid, proc)
        if s is not None:
            out[name] = s
    return out


# ------------------------------------------------------------------------------ ground truth
def read_ground_truth(path: str) -> List[Tuple[float, ...]]:
    """Rows of a trial's ground_truth.csv (scoring.write_ground_truth_csv): sim_time s, x, y,
    z m (the object's bottom centre, base_link), centre z m, hand to centre m."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return [tuple(float(v) for v in r) for r in rows[1:] if r]


def put_back(samples: Sequence[Sequence[float]]) -> dict:
    """Where the object stood, left the table and ended, from one episode's ground-truth
    samples (the first: settled before the grasp; see read_ground_truth): start, pickup, final
    ([x, y] m, base_link; pickup None when it never rose PICKUP_RISE), put_back_error_m
    (horizontal, final to start), pickup_shift_m (start to pickup: pushed before the lift),
    toward_robot_m (how much closer to the robot's base it ended: |start| - |final|, m) and
    tipped (the centre fell TIPPED_DROP below its start)."""
    if not samples:
        return {"start": None, "pickup": None, "final": None, "put_back_error_m": None,
                "pickup_shift_m": None, "toward_robot_m": None, "tipped": None}
    start, final = list(samples[0][1:3]), list(samples[-1][1:3])
    z0 = samples[0][4]
    pickup = None
    for prev, s in zip(samples, samples[1:]):
        if s[4] - z0 > PICKUP_RISE:
            pickup = list(prev[1:3])
            break
    dist = lambda a, b: math.hypot(a[0] - b[0], a[1] - b[1])
    return {"start": start, "pickup": pickup, "final": final,
            "put_back_error_m": dist(final, start),
            "pickup_shift_m": None if pickup is None else dist(pickup, start),
            "toward_robot_m": math.hypot(*start) - math.hypot(*final),
            "tipped": bool(z0 - samples[-1][4] > TIPPED_DROP)}


# ------------------------------------------------------------------------------ records
def episode_record(episode: int, mode: str, trial: Trial, raw: dict, placed: bool,
                   launched: bool, answer_time: Optional[float], nodes: Dict[str, dict],
                   out_dir: str, estimate: Optional[Sequence[float]] = None) -> dict:
    """One soak episode (EPISODE_KEYS) from the worker's raw measurements (scored by
    scoring.make_result, as a benchmark trial), the time the /grasp_object call took (s wall,
    None when none was made), the nodes' process stats after it, its ground_truth.csv and the
    reply's object_position (`estimate`: the stack's grasp point, m, base_link; its horizontal
    distance from where the object stood is `estimate_error_m`)."""
    r = make_result(trial, raw)
    gt = {}
    if r["ground_truth"]:
        try:
            gt = put_back(read_ground_truth(os.path.join(out_dir, r["ground_truth"])))
        except (OSError, ValueError):
            gt = {}
    rec = {"episode": episode, "mode": mode, "object": trial.object, "class": trial.class_name,
           "placed": placed, "stack_launched": launched, "success": r["success"],
           "reported_success": r["reported_success"], "code": r["code"],
           "code_name": r["code_name"], "message": r["message"],
           "stuck": bool(raw.get("timed_out", False)),
           "aborted": r["aborted_by_benchmark"], "answer_time_s": answer_time,
           "episode_time_s": r["episode_time"], "wall_time_s": r["wall_time"],
           "lift_height": r["lift_height"], "log": r["log"], "plot": r["plot"],
           "ground_truth": r["ground_truth"], "nodes": nodes,
           "final_error": r["final_error"], "recoveries": r["recoveries"]}
    for k in ("start", "pickup", "final", "put_back_error_m", "pickup_shift_m",
              "toward_robot_m", "tipped"):
        rec[k] = gt.get(k)
    ok = estimate is not None and all(math.isfinite(v) for v in estimate) and rec["start"]
    rec["estimate"] = list(estimate) if ok else None
    rec["estimate_error_m"] = (math.hypot(estimate[0] - rec["start"][0],
                                          estimate[1] - rec["start"][1]) if ok else None)
    return rec


def growth(episodes: Sequence[dict], node: str, key: str, start: int) -> Optional[dict]:
    """How `key` (rss_mb, fds, threads) of `node` changed from episode `start` (1-based, or the
    first episode that has the node after it) to the last episode that has it: {from_episode,
    to_episode, from, to, growth_pct, per_episode (least-squares slope over those episodes),
    restarted (its pid changed in between: the figures span two processes)}; None when fewer
    than two episodes have it."""
    pts = [(e["episode"], e["nodes"][node]) for e in episodes
           if e["episode"] >= start and node in (e.get("nodes") or {})]
    if len(pts) < 2:
        return None
    (e0, a), (e1, b) = pts[0], pts[-1]
    xs = [p[0] for p in pts]
    ys = [float(p[1][key]) for p in pts]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else 0.0
    v0, v1 = float(a[key]), float(b[key])
    return {"from_episode": e0, "to_episode": e1, "from": v0, "to": v1,
            "growth_pct": 100.0 * (v1 - v0) / v0 if v0 else None, "per_episode": slope,
            "restarted": len({p[1]["pid"] for p in pts}) > 1}


def _stats(values):
    v = sorted(x for x in values if x is not None)
    if not v:
        return {"n": 0, "mean": None, "median": None, "p95": None, "max": None}
    return {"n": len(v), "mean": statistics.fmean(v), "median": statistics.median(v),
            "p95": v[min(len(v) - 1, int(math.ceil(0.95 * len(v))) - 1)], "max": v[-1]}


def soak_summary(episodes: Sequence[dict], growth_from: int = 20) -> dict:
    """The soak's figures: n_episodes, n_success, success_rate, success_rate_ci95 (Wilson, the
    benchmark's), outcome_codes, stuck (episode numbers without an answer in time), aborted,
    answer_time_s and episode_time_s stats, growth per node (`growth` of rss_mb, fds, threads
    from episode growth_from, or from the first when there are no more than growth_from
    episodes; growth_from_episode says which), put_back (over the successful episodes, m: the
    error from where the object stood to where it ended, how many within PUT_BACK_TOLERANCE, the
    mean drift toward the robot, the pickup shift (moved before it left the table: the closing
    fingers) and the set-down error (from where it left the table to where it ended), the
    stack's estimate error; the episodes where it fell over)."""
    episodes = list(episodes)
    n = len(episodes)
    k = sum(1 for e in episodes if e["success"])
    lo, hi = wilson_interval(k, n)
    codes = {}
    for e in episodes:
        codes[e["code_name"]] = codes.get(e["code_name"], 0) + 1
    last = max((e["episode"] for e in episodes), default=0)
    start = growth_from if last > growth_from else (episodes[0]["episode"] if episodes else 1)
    names = sorted({name for e in episodes for name in (e.get("nodes") or {})})
    node_growth = {}
    for name in names:
        node_growth[name] = {key: growth(episodes, name, key, start)
                             for key in ("rss_mb", "fds", "threads")}
    ok = [e for e in episodes if e["success"]]
    errors = [e["put_back_error_m"] for e in ok]
    set_down = [set_down_error(e) for e in ok]
    return {
        "n_episodes": n, "n_success": k, "success_rate": k / n if n else None,
        "success_rate_ci95": [lo, hi], "outcome_codes": codes,
        "stuck": [e["episode"] for e in episodes if e["stuck"]],
        "aborted": [e["episode"] for e in episodes if e["aborted"]],
        "answer_time_s": _stats(e["answer_time_s"] for e in episodes),
        "episode_time_s": _stats(e["episode_time_s"] for e in episodes),
        "growth_from_episode": start, "growth": node_growth,
        "max_rss_growth_pct": _max_growth(node_growth, "rss_mb"),
        "max_fds_growth_pct": _max_growth(node_growth, "fds"),
        "put_back": dict(
            _stats(errors),
            within_5mm=sum(1 for x in errors if x is not None and x <= PUT_BACK_TOLERANCE),
            mean_toward_robot_m=_stats(e["toward_robot_m"] for e in ok)["mean"],
            pickup_shift=_stats(e["pickup_shift_m"] for e in ok),
            set_down=dict(_stats(set_down), within_5mm=sum(
                1 for x in set_down if x is not None and x <= PUT_BACK_TOLERANCE)),
            estimate_error=_stats(e.get("estimate_error_m") for e in ok),
            tipped=[e["episode"] for e in episodes if e["tipped"]]),
    }


def short_summary(summary: dict) -> dict:
    """The soak_summary's headline figures (what `soak` prints): rates, stuck, each node's RSS,
    fd and thread growth (%) and the put-back error (mm)."""
    pb = summary["put_back"]
    mm = lambda v: None if v is None else round(1e3 * v, 1)
    pct = lambda g: None if g is None or g["growth_pct"] is None else round(g["growth_pct"], 1)
    return {
        "episodes": summary["n_episodes"], "successes": summary["n_success"],
        "success_rate": summary["success_rate"],
        "success_rate_ci95": summary["success_rate_ci95"],
        "outcome_codes": summary["outcome_codes"], "stuck": summary["stuck"],
        "answer_time_s_median": summary["answer_time_s"]["median"],
        "answer_time_s_max": summary["answer_time_s"]["max"],
        "growth_from_episode": summary["growth_from_episode"],
        "growth_pct": {name: {k: pct(g[k]) for k in ("rss_mb", "fds", "threads")}
                       for name, g in summary["growth"].items()},
        "put_back_error_mm": {"median": mm(pb["median"]), "p95": mm(pb["p95"]),
                              "max": mm(pb["max"]), "within_5mm": pb["within_5mm"], "n": pb["n"]},
        "mean_toward_robot_mm": mm(pb["mean_toward_robot_m"]),
        "pickup_shift_mm_median": mm(pb["pickup_shift"]["median"]),
        "set_down_error_mm": {"median": mm(pb["set_down"]["median"]),
                              "max": mm(pb["set_down"]["max"]),
                              "within_5mm": pb["set_down"]["within_5mm"]},
    }


def set_down_error(e: dict) -> Optional[float]:
    """m, horizontal, from where an episode's object left the table to where it ended (what the
    lift-and-lower and the release moved it; None when it was never lifted)."""
    if not e.get("pickup") or not e.get("final"):
        return None
    return math.hypot(e["final"][0] - e["pickup"][0], e["final"][1] - e["pickup"][1])


def _max_growth(node_growth, key):
    """(node, %) of the largest growth of `key` among the nodes, or None."""
    best = None
    for name, g in node_growth.items():
        v = g.get(key)
        if v is not None and v["growth_pct"] is not None and (
                best is None or v["growth_pct"] > best[1]):
            best = (name, v["growth_pct"])
    return None if best is None else {"node": best[0], "growth_pct": best[1]}


# ------------------------------------------------------------------------------ running
class _SoakLink:
    """The worker's ROS link (nodes/benchmark_worker.RosLink) as the soak uses it: reset and
    spawn skipped while `keep_scene` is set (no-reset mode), the /grasp_object call timed."""

    def __init__(self, ros):
        self.ros = ros
        self.keep_scene = False
        self.answer_time = None
        self.object_position = None       # the reply's (the stack's estimate, m, base_link)

    def __getattr__(self, name):
        return getattr(self.ros, name)

    def reset(self, **kw):
        return (0, "kept (no-reset)") if self.keep_scene else self.ros.reset(**kw)

    def spawn(self, **kw):
        return (0, "kept (no-reset)") if self.keep_scene else self.ros.spawn(**kw)

    def grasp(self, object_class):
        t0 = time.monotonic()
        self.object_position = None
        try:
            reply = self.ros.grasp(object_class)
        finally:
            self.answer_time = time.monotonic() - t0
        p = reply.get("object_position")
        if p is not None:                     # geometry_msgs/Point or a sequence
            self.object_position = [float(v) for v in (
                (p.x, p.y, p.z) if hasattr(p, "x") else p)]
        return reply


class SoakWorker(Worker):
    """The benchmark's worker, run in the soak's own process: there is no runner whose exit it
    must follow (a soak left running under nohup goes on when its shell is gone)."""

    parent = property(lambda self: os.getppid(), lambda self, _value: None)


def make_trial(cfg: SoakConfig, index: int) -> Trial:
    """Episode `index` (0-based) as a benchmark trial."""
    oid = cfg.objects[index % len(cfg.objects)]
    return Trial(index=index, group=cfg.mode, repetition=index, seed=cfg.seed + index,
                 object=oid, class_name=OBJECTS[oid].class_name, position=tuple(cfg.position),
                 yaw=cfg.yaw, distractors=(), stack=StackConfig(),
                 success_lift=cfg.success_lift, settle_time=cfg.settle_time,
                 trial_timeout=cfg.timeout, table_height=cfg.table_height)


@dataclass
class Soak:
    """A soak's state: its config, its worker and the episodes recorded so far."""
    cfg: SoakConfig
    worker: Worker
    link: _SoakLink
    say: object = print
    episodes: List[dict] = field(default_factory=list)
    stopped: Optional[str] = None

    def document(self) -> dict:
        return {"config": asdict(self.cfg), "complete": len(self.episodes) == self.cfg.episodes,
                "stopped": self.stopped, "episodes": self.episodes,
                "summary": soak_summary(self.episodes, self.cfg.growth_from)}

    def write(self) -> dict:
        doc = json_safe(self.document())
        write_json(os.path.join(self.cfg.out, SOAK_FILE), doc, indent=1)
        return doc

    def roots(self):
        return [p.pid for p in (self.worker.master, self.worker.stack) if p is not None]

    def run(self):
        """Start the master, then run the episodes (the record written after each)."""
        self.worker.start_master()
        start_failures = 0
        for index in range(len(self.episodes), self.cfg.episodes):
            trial = make_trial(self.cfg, index)
            self.link.answer_time = self.link.object_position = None
            try:
                launched = self.worker.ensure_stack(trial)
            except Aborted as e:                 # recorded as an aborted episode
                start_failures += 1
                launched, placed = False, False
                raw = {"abort": str(e), "stack_start_failed": True, "worker": "soak"}
            else:
                start_failures = 0
                placed = self.cfg.mode == "respawn" or launched or not self.episodes
                self.link.keep_scene = not placed
                raw = self.worker.run_trial(trial)
            rec = episode_record(index + 1, self.cfg.mode, trial, raw, placed, launched,
                                 self.link.answer_time, stack_stats(self.roots()),
                                 self.cfg.out, self.link.object_position)
            self.episodes.append(rec)
            self.write()
            self.say(_progress(rec, self.cfg.episodes))
            if start_failures >= MAX_START_FAILURES:
                self.stopped = "the grasp stack failed to start %d times in a row: %s" % (
                    start_failures, raw["abort"])
                return


def _progress(e, total):
    gm = (e["nodes"] or {}).get("grasp_manager")
    pb = e["put_back_error_m"]
    return ("[%d/%d] %s %s%s in %s s wall (%s s sim); put back %s; grasp_manager %s"
            % (e["episode"], total, "OK  " if e["success"] else "FAIL", e["code_name"],
               " STUCK" if e["stuck"] else "",
               "n/a" if e["answer_time_s"] is None else "%.0f" % e["answer_time_s"],
               "n/a" if e["episode_time_s"] is None else "%.1f" % e["episode_time_s"],
               "n/a" if pb is None else "%.1f mm off" % (1e3 * pb),
               "n/a" if gm is None else "%.1f MB, %d fds, %d threads"
               % (gm["rss_mb"], gm["fds"], gm["threads"]))
            + ("" if e["success"] or not e["message"] else " -- " + e["message"][:200]))


def parse_args(argv=None) -> SoakConfig:
    ap = argparse.ArgumentParser(prog="soak", description=__doc__.split("\n")[0],
                                 epilog="Outputs: see `pydoc vs_grasping.bench.soak`.")
    ap.add_argument("--episodes", type=int, required=True, help="number of grasps")
    ap.add_argument("--out", required=True, help="output folder (soak.json, trials/, stack/)")
    ap.add_argument("--mode", default="respawn", choices=MODES,
                    help="respawn: a fresh scene each episode; no-reset: grasp what was put "
                         "back (default respawn)")
    ap.add_argument("--object", nargs="+", default=["water_bottle"], metavar="OBJECT",
                    help="catalogue ids or classes (bottle = water_bottle), taken in turn")
    ap.add_argument("--position", nargs=2, type=float, default=[0.0, 0.10], metavar=("X", "Y"),
                    help="m, table grid frame (default 0 0.10)")
    ap.add_argument("--yaw", type=float, default=0.0, help="rad")
    ap.add_argument("--timeout", type=float, default=600.0,
                    help="s wall for an answer; later = stuck, the stack restarted (600)")
    ap.add_argument("--growth-from", type=int, default=20,
                    help="episode the growth figures start at (default 20)")
    ap.add_argument("--port", type=int, default=12100, help="the soak's master port (12100)")
    ap.add_argument("--launch", default="sim_grasp.launch",
                    help="launch file of vs_grasping (or an absolute path)")
    ap.add_argument("--launch-arg", action="append", default=[], metavar="NAME:=VALUE",
                    help="extra launch argument (repeatable)")
    ap.add_argument("--startup-timeout", type=float, default=300.0,
                    help="s wall for the stack to come up (300)")
    a = ap.parse_args(argv)
    try:
        return SoakConfig(episodes=a.episodes, out=os.path.abspath(a.out), mode=a.mode,
                          objects=tuple(object_id(o) for o in a.object),
                          position=tuple(a.position), yaw=a.yaw, timeout=a.timeout,
                          growth_from=a.growth_from, port=a.port, launch=a.launch,
                          launch_args=tuple(a.launch_arg),
                          startup_timeout=a.startup_timeout).validate()
    except ValueError as e:
        ap.error(str(e))


def worker_args(cfg: SoakConfig) -> argparse.Namespace:
    """The benchmark worker's arguments (bench.benchmark_worker.parse_args) for this soak."""
    return argparse.Namespace(port=cfg.port, out=cfg.out, name="soak",
                              work_dir=os.path.join(cfg.out, "stack"), launch=cfg.launch,
                              launch_arg=list(cfg.launch_args), real_time_factor=0.0,
                              startup_timeout=cfg.startup_timeout)


def main(argv=None, ros=None) -> int:
    """Command line entry point; `ros` replaces the worker's ROS link (tests)."""
    cfg = parse_args(argv)
    os.makedirs(os.path.join(cfg.out, "stack"), exist_ok=True)
    if ros is None:
        from vs_grasping.loopback import loopback_env
        # this process is the soak's only client: its own master, everything on loopback
        os.environ.update(loopback_env(dict(
            os.environ, ROS_MASTER_URI="http://localhost:%d" % cfg.port,
            ROS_HOME=os.path.join(cfg.out, "stack", "ros_home")), force=True))
        os.environ.pop("ROS_HOSTNAME", None)
        from vs_grasping.nodes.benchmark_worker import RosLink
        ros = RosLink()
    say = lambda m: print(m, file=sys.stderr, flush=True)
    link = _SoakLink(ros)
    soak = Soak(cfg, SoakWorker(worker_args(cfg), link), link, say)

    def on_term(signum, _frame):
        raise KeyboardInterrupt
    old = signal.signal(signal.SIGTERM, on_term)
    say("soak: %d episodes, %s mode, %s -> %s (master port %d)"
        % (cfg.episodes, cfg.mode, ", ".join(cfg.objects), cfg.out, cfg.port))
    try:
        soak.run()
    except KeyboardInterrupt:
        soak.stopped = "interrupted"
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        soak.worker.shutdown()
        signal.signal(signal.SIGTERM, old)
    doc = soak.write()
    print(json.dumps(short_summary(doc["summary"])), flush=True)
    if soak.stopped:
        say("soak: stopped: %s" % soak.stopped)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
