"""One benchmark worker: its own ROS master, its own simulated robot + grasp stack, trials in turn.

This module is the ROS-free part (processes, trial orchestration, the protocol); the ROS side
(the master and the service calls) is `nodes/benchmark_worker.RosLink`. The runner
(`benchmark_runner`) starts that node module as a subprocess, with ROS_MASTER_URI and ROS_HOME set
for this worker; rospy can init once per process with one master, hence one process per worker.
It starts `roscore -p PORT` (which outlives stack restarts, so this process stays registered),
then launches the grasp stack (`sim_grasp.launch` with the trial's stack configuration,
`real_time_factor:=0`, episode logs into WORKDIR/episodes) and relaunches it when a trial needs
another configuration or the stack died.

Protocol, one JSON object per line: the runner writes `{"cmd": "trial", "trial": {...}}` (a
`trial.Trial` as dict) or `{"cmd": "quit"}` on stdin; the worker answers
`{"type": "result", "index": i, "raw": {...}}` (raw measurements for `scoring.make_result`)
on the protocol stream (the original stdout; everything else printed goes to stderr), and
before it any number of `{"type": "event", "text": "..."}` progress lines (a stack launching,
up after N s, a calibration and its outcome) that the runner shows.

A stack whose configuration has `calibrate: true` is calibrated once when it is launched:
`calibrate_arm_mount --execute --out WORKDIR/calibration_<time>_NN.yaml` against it, then the stack is
relaunched with `arm_mount_correction:=` that file, and every trial it runs records the
calibration's JSON (`raw["calibration"]`). A failed calibration aborts the trial (the next one
tries again).

A trial (scoring reads ground truth, like a motion-capture referee; the stack never does):
sim/reset(remove_objects, the trial's table) -> spawn the target (+ distractors) -> settle
`settle_time` s of sim time -> record the initial ground truth of every object -> /grasp_object(class)
while a thread polls sim/get_ground_truth at ~20 Hz for every object's height -> lift heights
(every object: which one was grasped), the distractors' final poses -> copy the episode log and
plot named in the reply (and files beside the log that share its name, e.g. <log>_events.csv)
into DIR/trials/<index>_<object>_<x>_<y>/, with ground_truth.csv (the polled samples).

Usage (normally only through the runner):
  python -m vs_grasping.nodes.benchmark_worker --port 11711 --out DIR --name w0
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Optional, Tuple

from vs_grasping.atomic_file import copy_file
from vs_grasping.bench.scoring import (center_height, ground_truth_measurements,
                                       ground_truth_sample, write_ground_truth_csv)
from vs_grasping.bench.trial import Trial

POLL_PERIOD = 0.05          # s wall, ground-truth polling during a grasp (~20 Hz)


class ServiceFailure(Exception):
    """A call to the simulator or the grasp stack failed (the ROS side raises it)."""


@dataclass(frozen=True)
class GroundTruth:
    """sim/get_ground_truth for one object, as plain numbers (m, the world frame: base_link at
    the mobile base's start pose)."""
    status_code: int                                    # 0 = ok
    status_message: str = ""
    sim_time: float = 0.0                               # s
    position: Optional[Tuple[float, float, float]] = None         # the object's bottom centre
    orientation: Optional[Tuple[float, float, float, float]] = None   # quaternion x, y, z, w
    hand_position: Optional[Tuple[float, float, float]] = None    # true hand_tool origin


def distractor_name(index, object_id):
    """Body name of a trial's distractor number `index` (0-based)."""
    return "distractor%d_%s" % (index, object_id)


def _log(msg):
    sys.stderr.write("[worker %s] %s\n" % (time.strftime("%H:%M:%S"), msg))
    sys.stderr.flush()


class Aborted(Exception):
    """The trial cannot be scored (stack died, timeout, simulator refused a request)."""


def _stat_fields(pid):
    """/proc/PID/stat's fields after the name (state, ppid, ...), or None."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            stat = f.read()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2:].split()               # the name may hold spaces


def descendants(pid):
    """(pid, start time) of every process below `pid` (from /proc; empty without /proc)."""
    children = {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else []:
        fields = _stat_fields(int(entry)) if entry.isdigit() else None
        if fields:
            children.setdefault(int(fields[1]), []).append((int(entry), fields[19]))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child[0])
    return out


def stop_process_group(proc, grace=15.0, first_signal=signal.SIGINT):
    """`first_signal` (SIGINT: roslaunch shuts its nodes down) to the process group of `proc`,
    SIGKILL after `grace` s; then SIGKILL whatever of its process tree is left (roslaunch starts
    each node in a session of its own, and a roslaunch killed while it shuts down leaves its
    nodes behind)."""
    if proc is None or proc.poll() is not None:
        return
    tree = descendants(proc.pid)
    try:
        os.killpg(proc.pid, first_signal)
        proc.wait(grace)
    except subprocess.TimeoutExpired:
        pass
    except ProcessLookupError:
        return
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        proc.wait(5.0)
    except subprocess.TimeoutExpired:
        pass
    for pid, started in tree:
        fields = _stat_fields(pid)
        if fields and fields[19] == started:          # the same process, not a reused PID
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


class Worker:
    """Runs trials on its own master and grasp stack. `ros` is the ROS side (see
    nodes/benchmark_worker.RosLink): master_online(), init_node(name), SERVICES,
    wait_for_service(name, timeout) -> bool, reset(table_height, table_width, table_depth) and
    spawn(...) -> (status code, message), ground_truth_reader() -> read(names) -> [GroundTruth]
    (one per name, one call), grasp(object_class) -> the reply's fields as a dict; its calls
    raise ServiceFailure."""

    def __init__(self, args, ros, event=None):
        self.args, self.ros = args, ros
        self.event = event or _log          # progress lines for the runner (and the log)
        self.work_dir = os.path.abspath(args.work_dir)
        self.out = os.path.abspath(args.out)
        self.episodes = os.path.join(self.work_dir, "episodes")
        os.makedirs(self.episodes, exist_ok=True)
        self.master = None
        self.stack = None
        self.stack_config = None
        self.stack_log = None
        self.n_launches = 0
        self.calibration = None             # calibrate_arm_mount's JSON for the running stack
        self.parent = os.getppid()

    # ------------------------------------------------------------------ processes
    def start_master(self):
        log = open(os.path.join(self.work_dir, "roscore.log"), "a")
        self.master = subprocess.Popen(["roscore", "-p", str(self.args.port)], stdout=log,
                                       stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       start_new_session=True)
        t0 = time.monotonic()
        while not self.ros.master_online():
            if self.master.poll() is not None or time.monotonic() - t0 > 60:
                raise RuntimeError("roscore -p %d did not start (see %s)"
                                   % (self.args.port, log.name))
            time.sleep(0.2)
        # Before any launch sets /use_sim_time: this process keeps wall time (it needs none).
        self.ros.init_node("benchmark_worker_%s" % self.args.name)

    def stack_alive(self):
        return self.stack is not None and self.stack.poll() is None

    def stop_stack(self):
        if self.stack is not None:
            stop_process_group(self.stack)
            _log("stack stopped (exit code %s)" % self.stack.returncode)
        self.stack, self.stack_config = None, None

    def ensure_stack(self, trial):
        """A running stack with the trial's configuration (relaunched if needed; calibrated
        first when the configuration asks for it). True when it was (re)launched."""
        if self.stack_alive() and self.stack_config == trial.stack:
            return False
        self.stop_stack()
        self.calibration = None
        self._launch(trial.stack, [])
        if trial.stack.calibrate:
            # named by the time too: a resumed run's worker counts its launches from 1 again
            path = os.path.join(self.work_dir, "calibration_%s_%02d.yaml" % (
                time.strftime("%Y%m%d-%H%M%S"), self.n_launches))
            result = self._calibrate(path)
            self.stop_stack()
            self._launch(trial.stack, ["arm_mount_correction:=%s" % path])
            self.calibration = result
        self.stack_config = trial.stack
        return True

    def _launch(self, stack, extra_args):
        self.n_launches += 1
        self.stack_log = os.path.join(self.work_dir, "stack_%02d.log" % self.n_launches)
        if os.path.isabs(self.args.launch):
            cmd = ["roslaunch", self.args.launch]
        else:
            cmd = ["roslaunch", "vs_grasping", self.args.launch]
        cmd += stack.launch_args() + extra_args + [
            "log_dir:=%s" % self.episodes, "real_time_factor:=%g" % self.args.real_time_factor]
        cmd += self.args.launch_arg
        _log("launching: %s" % " ".join(cmd))
        self.event("stack %d launching (%s)" % (self.n_launches, " ".join(
            stack.launch_args() + extra_args)))
        with open(self.stack_log, "w") as log:
            self.stack = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                          stdin=subprocess.DEVNULL, start_new_session=True)
        t0 = time.monotonic()
        for name in self.ros.SERVICES:
            while True:
                if not self.stack_alive():
                    code = self.stack.returncode
                    self.stack, self.stack_config = None, None
                    raise Aborted("the grasp stack exited (code %s) while starting; see %s"
                                  % (code, self.stack_log))
                if time.monotonic() - t0 > self.args.startup_timeout:
                    self.stop_stack()
                    raise Aborted("the grasp stack did not offer %s within %.0f s; see %s"
                                  % (name, self.args.startup_timeout, self.stack_log))
                if self.ros.wait_for_service(name, timeout=1.0):
                    break
        self.event("stack %d up in %.1f s" % (self.n_launches, time.monotonic() - t0))

    def _calibrate(self, path) -> dict:
        """calibrate_arm_mount --execute --out `path` against the running stack: its JSON, or
        Aborted (the stack is stopped)."""
        log_path = os.path.splitext(path)[0] + ".log"
        self.event("stack %d: calibrating the arm mount (calibrate_arm_mount --execute)"
                   % self.n_launches)
        t0 = time.monotonic()
        with open(log_path, "w") as log:
            proc = subprocess.Popen(
                ["rosrun", "vs_grasping", "calibrate_arm_mount", "--execute", "--out", path],
                stdout=subprocess.PIPE, stderr=log, stdin=subprocess.DEVNULL, text=True,
                start_new_session=True)
            try:
                out, _ = proc.communicate(timeout=self.args.calibration_timeout)
            except subprocess.TimeoutExpired:
                stop_process_group(proc, grace=5.0)
                self.stop_stack()
                raise Aborted("calibrate_arm_mount gave no answer within %.0f s (wall); see %s"
                              % (self.args.calibration_timeout, log_path))
        result = None
        for line in reversed(out.splitlines()):
            try:
                result = json.loads(line)
                break
            except ValueError:
                continue
        if proc.returncode != 0 or not isinstance(result, dict) or not os.path.isfile(path):
            self.stop_stack()
            raise Aborted("calibrate_arm_mount failed (exit code %s): %s; see %s" % (
                proc.returncode, (result or {}).get("message", "no JSON reply"), log_path))
        result["wall_time"] = time.monotonic() - t0
        result["file"] = path
        self.event("stack %d calibrated in %.0f s wall: arm_mount_error_estimate %s, residual "
                   "median %.2f mm, %d poses used" % (
                       self.n_launches, result["wall_time"],
                       " ".join("%.4f" % v for v in result["arm_mount_error_estimate"]),
                       result["residual_mm_median"], result["poses_used"]))
        return result

    def shutdown(self):
        self.stop_stack()
        stop_process_group(self.master, grace=10.0)

    # ------------------------------------------------------------------ a trial
    def _call(self, which, call, **kw):
        try:
            return call(**kw)
        except ServiceFailure as e:
            raise Aborted("%s call failed: %s%s" % (which, e, "" if self.stack_alive() else
                                                    " (the grasp stack died; see %s)"
                                                    % self.stack_log))

    @staticmethod
    def _truths(read, names):
        """GroundTruth of each named object (one service call), or Aborted."""
        gts = read(list(names))
        for gt in gts:
            if gt.status_code != 0:
                raise Aborted("sim/get_ground_truth: %s" % gt.status_message)
        return gts

    def run_trial(self, trial: Trial) -> dict:
        wall0 = time.monotonic()
        raw = {"worker": self.args.name, "abort": None, "grasp": None}
        try:
            raw["stack_launched"] = self.ensure_stack(trial)
        except Aborted as e:
            raw.update(abort=str(e), stack_start_failed=True,
                       wall_time=time.monotonic() - wall0)
            return raw
        raw["calibration"] = self.calibration
        try:
            self._run(trial, raw)
        except Aborted as e:
            raw["abort"] = str(e)
        except Exception as e:                              # noqa: BLE001: keep the worker up
            _log("trial %d: internal error\n%s" % (trial.index, traceback.format_exc()))
            raw["abort"] = "internal error in the worker: %r" % e
        if raw["abort"] and self.stack_alive() and raw.get("timed_out"):
            self.stop_stack()
        raw["wall_time"] = time.monotonic() - wall0
        return raw

    def _run(self, trial, raw):
        code, message = self._call("reset", self.ros.reset, table_height=trial.table_height,
                                   table_width=trial.table_size[0],
                                   table_depth=trial.table_size[1])
        if code != 0:
            raise Aborted("sim/reset: %s" % message)
        target = trial.object
        placements = [(trial.object, target, trial.position, trial.yaw)] + [
            (d.object, distractor_name(i, d.object), d.position, d.yaw)
            for i, d in enumerate(trial.distractors)]
        for oid, name, (x, y), yaw in placements:
            code, message = self._call("spawn", self.ros.spawn, object_id=oid, name=name, x=x,
                                       y=y, yaw=yaw)
            if code != 0:
                raise Aborted("sim/spawn_object %s at (%.3f, %.3f): %s" % (oid, x, y, message))
        names = [p[1] for p in placements]
        object_ids = [p[0] for p in placements]
        truth = self.ros.ground_truth_reader()

        def sample(gts):
            """(target's ground_truth_sample, centre height of every object, m)."""
            g = gts[0]
            heights = [center_height(t.position, t.orientation, oid)
                       for t, oid in zip(gts, object_ids)]
            return (ground_truth_sample(g.sim_time, g.position, g.orientation, g.hand_position,
                                        trial.object), heights)
        try:
            s0, _ = sample(self._truths(truth, names))
            t_settle = time.monotonic()
            while True:                                     # settle in sim time
                gts = self._truths(truth, names)
                s, heights = sample(gts)
                if s[0] >= s0[0] + trial.settle_time:
                    break
                if time.monotonic() - t_settle > 120.0 or not self.stack_alive():
                    raise Aborted("the simulator did not advance %.1f s of sim time"
                                  % trial.settle_time)
                time.sleep(0.02)
        except ServiceFailure as e:
            raise Aborted("sim/get_ground_truth failed: %s" % e)
        sim_start = s0[0]
        raw["initial_position"] = list(s[1:4])
        raw["object_names"] = names
        raw["distractors_initial"] = [list(g.position) + list(g.orientation) for g in gts[1:]]
        samples = [s]
        settled_heights = list(heights)
        top_heights = list(heights)
        stop = threading.Event()

        def poll():
            read = self.ros.ground_truth_reader()            # its own proxy, in this thread
            while not stop.is_set():
                try:
                    smp, hs = sample(self._truths(read, names))
                    samples.append(smp)
                    for i, h in enumerate(hs):
                        top_heights[i] = max(top_heights[i], h)
                except Exception:                           # the stack died: the main loop sees it
                    pass
                stop.wait(POLL_PERIOD)

        reply = {}

        def grasp():
            try:
                reply["response"] = self.ros.grasp(trial.class_name)
            except Exception as e:                          # noqa: BLE001 (reported as abort)
                reply["error"] = e

        poller = threading.Thread(target=poll, daemon=True)
        caller = threading.Thread(target=grasp, daemon=True)
        poller.start()
        caller.start()
        t_call = time.monotonic()
        while caller.is_alive():
            caller.join(0.2)
            if not self.stack_alive():
                caller.join(2.0)
                if caller.is_alive() or "error" in reply:
                    stop.set()
                    raise Aborted("the grasp stack died during the grasp (exit code %s); see %s"
                                  % (self.stack.returncode if self.stack else "?",
                                     self.stack_log))
            if time.monotonic() - t_call > trial.trial_timeout:
                stop.set()
                raw["timed_out"] = True
                raise Aborted("no reply from /grasp_object within %.0f s (wall); the stack is "
                              "restarted" % trial.trial_timeout)
            if os.getppid() != self.parent:
                raise SystemExit("runner gone")
        stop.set()
        poller.join(2.0)
        if "error" in reply:
            t_err = time.monotonic()                        # roslaunch may be shutting down
            while self.stack_alive() and time.monotonic() - t_err < 20.0:
                time.sleep(0.2)
            if not self.stack_alive():
                raise Aborted("the grasp stack died during the grasp (see %s): /grasp_object: %s"
                              % (self.stack_log, reply["error"]))
            raise Aborted("/grasp_object failed: %s" % reply["error"])
        final = None
        try:
            final = self._truths(truth, names)
            smp, hs = sample(final)
            samples.append(smp)
            for i, h in enumerate(hs):
                top_heights[i] = max(top_heights[i], h)
        except Exception:                                   # noqa: BLE001
            pass
        raw["object_lifts"] = {n: max(0.0, top - z0)
                               for n, top, z0 in zip(names, top_heights, settled_heights)}
        raw["distractors_final"] = ([list(g.position) + list(g.orientation) for g in final[1:]]
                                    if final is not None else None)
        resp = reply["response"]
        raw["grasp"] = {"success": bool(resp["success"]), "code": int(resp["code"]),
                        "code_name": resp["code_name"], "message": resp["message"],
                        "final_error": float(resp["final_error"]),
                        "duration": float(resp["duration"]),
                        "servo_time": float(resp["servo_time"]),
                        "recoveries": int(resp["recoveries"]),
                        "recovery_log": list(resp["recovery_log"])}
        raw.update(ground_truth_measurements(samples, sim_start, trial.success_lift))
        trial_dir = os.path.join(self.out, "trials", trial.dirname)
        os.makedirs(trial_dir, exist_ok=True)
        gt_path = os.path.join(trial_dir, "ground_truth.csv")
        write_ground_truth_csv(gt_path, samples)
        raw["ground_truth"] = os.path.relpath(gt_path, self.out)
        for key, src in (("log", resp["log"]), ("plot", resp["plot"])):
            raw[key] = ""
            if src and os.path.isfile(src):
                dst = os.path.join(trial_dir, os.path.basename(src))
                copy_file(src, dst)
                raw[key] = os.path.relpath(dst, self.out)
        if resp["log"] and os.path.isfile(resp["log"]):    # sidecars: <log stem>_events.csv, ...
            folder, stem = os.path.split(os.path.splitext(resp["log"])[0])
            for f in sorted(os.listdir(folder)):
                dst = os.path.join(trial_dir, f)
                if f.startswith(stem + "_") and not os.path.exists(dst):
                    copy_file(os.path.join(folder, f), dst)


def parse_args(argv=None):
    """The worker's command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", type=int, required=True, help="this worker's ROS master port")
    ap.add_argument("--out", required=True, help="the run's output folder (trial files)")
    ap.add_argument("--name", default="w0", help="worker name (logs, node name)")
    ap.add_argument("--work-dir", help="this worker's folder (default OUT/workers/NAME)")
    ap.add_argument("--launch", default="sim_grasp.launch",
                    help="launch file of vs_grasping, or an absolute path")
    ap.add_argument("--launch-arg", action="append", default=[], metavar="NAME:=VALUE",
                    help="extra launch argument (repeatable)")
    ap.add_argument("--real-time-factor", type=float, default=0.0,
                    help="sim s per wall s for the simulator (0 = as fast as possible)")
    ap.add_argument("--startup-timeout", type=float, default=300.0,
                    help="s wall for the stack to offer its services")
    ap.add_argument("--calibration-timeout", type=float, default=1800.0,
                    help="s wall for calibrate_arm_mount on a stack that asks for it")
    args = ap.parse_args(argv)
    args.work_dir = args.work_dir or os.path.join(args.out, "workers", args.name)
    os.makedirs(args.work_dir, exist_ok=True)
    return args


def serve(args, ros) -> int:
    """Start the master, then answer the runner's trials on stdin until quit or EOF."""
    # The protocol gets the real stdout; anything else printed (PyBullet, rospy) goes to stderr.
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr

    def on_term(signum, _frame):
        raise SystemExit(128 + signum)
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)

    def event(text):
        _log(text)
        proto.write(json.dumps({"type": "event", "text": text}) + "\n")

    w = Worker(args, ros, event)
    try:
        w.start_master()
        proto.write(json.dumps({"type": "ready", "port": args.port}) + "\n")
        for line in sys.stdin:
            msg = json.loads(line)
            if msg.get("cmd") == "quit":
                break
            trial = Trial.from_dict(msg["trial"])
            _log("trial %d: %s at (%.3f, %.3f)" % (trial.index, trial.object, *trial.position))
            raw = w.run_trial(trial)
            proto.write(json.dumps({"type": "result", "index": trial.index, "raw": raw}) + "\n")
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)      # let the cleanup finish
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        w.shutdown()
    return 0
