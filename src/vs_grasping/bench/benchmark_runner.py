"""`rosrun vs_grasping benchmark`: run a grasping scenario on the simulated robot, score it.

  rosrun vs_grasping benchmark --scenario FILE|NAME --out DIR [--workers N] [--ray ADDRESS]

FILE is a scenario YAML (`vs_grasping.bench.scenario`); a bare NAME such as `erl_grasping` is
looked up in the package's config/scenarios/. Each worker is a subprocess
(`nodes/benchmark_worker`) with its own ROS master (port --base-port + k, skipping ports in
use), its own simulator and grasp stack; trials that share a stack configuration (mount errors,
visual feedback, target tracking, stopping distance, servo gain) run on one launched stack.
Workers take the next trial with their current configuration first, so stacks restart rarely.

Outputs in DIR: results.json (DESIGN.md schema + extra keys), trials.jsonl (one line per
finished trial, appended at once), summary.md (the reference's two tables with 95% Wilson
intervals, failure codes, errors and times), grid_heatmap.png, scenario.yaml (the input),
trials/<index>_<object>_<x>_<y>/ (episode log, plot, ground_truth.csv) and workers/<name>/
(roscore, stack and worker logs). Results are ordered by trial index whatever the number of
workers; each trial's seed depends only on the scenario seed and its index.

Rerunning with the same --out resumes: finished trials are kept and skipped (--retry-aborted
also reruns the ones the harness aborted). Ctrl-C (or SIGTERM) stops the workers; finished
trials stay.
A worker or stack that dies marks its trial ABORTED (code -14, message "benchmark: ...") and is
restarted.

With --ray ADDRESS (`auto`, or host:port of a `ray start --head`) the workers are the same
`benchmark_worker` subprocesses, each owned by a Ray actor (`ray_pool.StackSlot`, --ray-cpus-per-stack
CPUs, so a node gets no more stacks than its cores carry) on whichever node Ray places it; this
process keeps the scheduling, the store and resume, and receives each result (and, when the node
does not see DIR, the trial's files). A Ray worker or node that dies has its trial run again on
another slot (up to ray_pool.MAX_RESCHEDULES times), not lost. Ray is imported only with --ray.

Progress: a line when a worker starts and for each event its stack reports (launching, up after
N s, calibrating), and after each trial the count, the running success rate and an estimated
time to finish. Exit status: 0 when every planned trial (of --trials, if given) has a result, 1
otherwise, 2 for a bad scenario or arguments, 130 after Ctrl-C.
"""
import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

from vs_grasping.bench.result_store import RESULTS_FILE, ResultStore
from vs_grasping.bench.scenario import load_scenario, resolve_scenario, short_message
from vs_grasping.bench.scoring import make_result
from vs_grasping.loopback import loopback_env

WORKER_MODULE = "vs_grasping.nodes.benchmark_worker"
MAX_START_FAILURES = 3         # consecutive stack start failures before the run gives up


def parse_indices(spec, n):
    """'0-4,9' -> {0, 1, 2, 3, 4, 9}; ValueError for indices outside [0, n)."""
    out = set()
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        a, _, b = part.partition("-")
        lo, hi = int(a), int(b) if b else int(a)
        if not 0 <= lo <= hi < n:
            raise ValueError("--trials: %r is outside 0-%d" % (part, n - 1))
        out.update(range(lo, hi + 1))
    return out


def port_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


class Ports:
    """Hands out master ports from `base`, never the same twice in a run, skipping busy ones."""

    def __init__(self, base):
        self.next, self.lock = base, threading.Lock()

    def take(self):
        with self.lock:
            while not port_free(self.next):
                self.next += 1
            port, self.next = self.next, self.next + 1
            return port


class Scheduler:
    """Pending trials; a worker prefers the lowest-index trial of its current stack config."""

    def __init__(self, trials):
        self.pending = list(trials)
        self.lock = threading.Lock()

    def claim(self, stack):
        with self.lock:
            if not self.pending:
                return None
            same = [t for t in self.pending if t.stack == stack]
            t = same[0] if same else self.pending[0]
            self.pending.remove(t)
            return t

    def put_back(self, trial):
        """A claimed trial to be run again (its Ray worker died), in index order."""
        with self.lock:
            self.pending.append(trial)
            self.pending.sort(key=lambda t: t.index)

    def empty(self):
        with self.lock:
            return not self.pending


class SlotLost(Exception):
    """The process that owned a worker is gone (a Ray actor or its node died): the trial it ran
    is to be rescheduled, not scored."""


class WorkerProcess:
    """One `benchmark_worker` subprocess and its JSON-lines pipes."""

    def __init__(self, name, port, out, argv, worker_args, on_event=None):
        self.name, self.port = name, port
        self.on_event = on_event or (lambda text: None)     # the worker's progress events
        wdir = os.path.join(out, "workers", name)
        os.makedirs(wdir, exist_ok=True)
        # each worker's master and stack on loopback only (ROS 1 has no authentication), the
        # user's ROS_IP/ROS_HOSTNAME notwithstanding: nothing outside talks to a worker
        env = loopback_env(dict(os.environ, ROS_MASTER_URI="http://localhost:%d" % port,
                                ROS_HOME=os.path.join(wdir, "ros_home")), force=True)
        self.log = open(os.path.join(wdir, "worker.log"), "a")
        self.proc = subprocess.Popen(
            argv + ["--port", str(port), "--out", out, "--name", name, "--work-dir", wdir]
            + worker_args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
            env=env, text=True, bufsize=1, start_new_session=True)
        self.stack = None               # StackConfig of the last trial sent
        self.terminated = False

    def alive(self):
        return self.proc.poll() is None

    def send(self, msg):
        self.proc.stdin.write(json.dumps(msg) + "\n")
        self.proc.stdin.flush()

    def receive(self, kind):
        """Next message of type `kind`; None at EOF (the worker died). Events on the way
        ({"type": "event", "text": ...}) go to on_event; other types are skipped."""
        for line in self.proc.stdout:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if not isinstance(msg, dict):
                continue
            if msg.get("type") == kind:
                return msg
            if msg.get("type") == "event":
                self.on_event(str(msg.get("text", "")))
        return None

    def start(self):
        """Wait for the worker's ready message; RuntimeError if it does not come."""
        if self.receive("ready") is None:
            self.stop(5)
            raise RuntimeError("worker %s did not start; see %s" % (self.name, self.log.name))

    def run(self, trial):
        """Run one trial: the worker's raw measurements, or, when the worker died, an abort
        naming its exit code (the caller scores either with make_result)."""
        self.stack = trial.stack
        try:
            self.send({"cmd": "trial", "trial": trial.to_dict()})
            msg = self.receive("result")
        except (BrokenPipeError, OSError):
            msg = None
        if msg is not None:
            return msg["raw"]
        code = self.proc.wait()
        return {"abort": "worker %s died (exit code %s); see %s" % (self.name, code, self.log.name),
                "worker": self.name, "worker_died": True}

    def terminate(self):
        """SIGTERM once: the worker shuts its stack and master down, then exits."""
        if self.alive() and not self.terminated:
            self.terminated = True
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass

    def stop(self, grace=60.0):
        """Ask the worker to quit (or terminate it) and wait up to `grace` s, then kill it."""
        if self.alive():
            try:
                self.send({"cmd": "quit"})
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.terminate()
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(5)
        self.log.close()


class LocalPool:
    """Workers as subprocesses of this process (the default): master ports from --base-port."""
    prefix = "w"

    def __init__(self, base_port, out, worker_argv, worker_args, say):
        self.ports, self.out, self.say = Ports(base_port), out, say
        self.worker_argv, self.worker_args = worker_argv, worker_args

    def slots(self, wanted):
        return wanted

    def new_worker(self, name, give_up):
        """A started worker (RuntimeError if it does not start); `give_up` is for pools whose
        workers may wait for room (Ray), unused here."""
        w = WorkerProcess(name, self.ports.take(), self.out, self.worker_argv, self.worker_args,
                          on_event=lambda text: self.say("[%s] %s" % (name, text)))
        self.say("[%s] worker started: ROS master port %d, logs in %s"
                 % (name, w.port, os.path.dirname(w.log.name)))
        w.start()
        return w

    def close(self):
        pass


class Progress:
    """After each trial: the count, the running success rate and an estimated time to finish
    (wall time so far per finished trial times the trials left; all workers together)."""

    def __init__(self, total, clock=time.monotonic):
        self.total, self.clock, self.t0 = total, clock, clock()
        self.done = self.successes = 0

    def add(self, success):
        self.done += 1
        self.successes += bool(success)

    def line(self):
        elapsed = self.clock() - self.t0
        left = self.total - self.done
        text = "%d/%d done, success %d/%d (%.0f%%)" % (
            self.done, self.total, self.successes, self.done,
            100.0 * self.successes / max(1, self.done))
        if left <= 0:
            return text + ", finished in %s" % _duration(elapsed)
        eta = elapsed / max(1, self.done) * left
        return text + ", %s left, about %s to go (done at %s)" % (
            "%d trial%s" % (left, "" if left == 1 else "s"), _duration(eta),
            time.strftime("%H:%M", time.localtime(time.time() + eta)))


def _duration(seconds):
    seconds = int(round(seconds))
    if seconds < 90:
        return "%d s" % seconds
    if seconds < 5400:
        return "%d min" % round(seconds / 60.0)
    return "%.1f h" % (seconds / 3600.0)


class Run:
    def __init__(self, scenario, store, n_workers, pool, say):
        self.scenario, self.store, self.say = scenario, store, say
        self.n_workers, self.pool = n_workers, pool
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.start_failures = 0
        self.gave_up = None
        self.workers = {}
        self.done = 0
        self.reschedules = {}                   # trial index -> times its worker was lost

    def _new_worker(self, name, sched):
        w = self.pool.new_worker(name, give_up=lambda: self.stop.is_set() or sched.empty())
        if w is not None:
            with self.lock:
                self.workers[name] = w
        return w

    def _lost(self, name, trial, sched, why):
        """The worker's owner died mid-trial: run the trial again elsewhere, or give it up as
        ABORTED once it has been lost MAX_RESCHEDULES times (returns that raw, else None)."""
        from_pool = getattr(self.pool, "max_reschedules", 0)
        with self.lock:
            n = self.reschedules[trial.index] = self.reschedules.get(trial.index, 0) + 1
        if n <= from_pool:
            self.say("[%s] lost during trial #%03d (%s): rescheduled (%d of at most %d)"
                     % (name, trial.index, why, n, from_pool))
            sched.put_back(trial)
            return None
        return {"abort": "the worker was lost %d times during this trial (%s)" % (n, why),
                "worker": name}

    def worker_loop(self, name, sched):
        w = None
        try:
            while not self.stop.is_set():
                if sched.empty():
                    break
                if w is None or not w.alive():
                    w = self._new_worker(name, sched)
                    if w is None:
                        break                            # nothing left for it, or stopped
                trial = sched.claim(w.stack)
                if trial is None:
                    break
                try:
                    raw = w.run(trial)
                except SlotLost as e:
                    w.stop(1)
                    w = None
                    if self.stop.is_set():
                        break
                    raw = self._lost(name, trial, sched, e)
                    if raw is None:
                        continue
                if raw.pop("worker_died", False):
                    if self.stop.is_set():
                        break                            # interrupted: the trial is not kept
                    w.stop(1)
                    w = None
                result = make_result(trial, raw)
                with self.lock:
                    self.start_failures = (self.start_failures + 1
                                           if raw.get("stack_start_failed") else 0)
                    if self.start_failures >= MAX_START_FAILURES:
                        self.gave_up = ("the grasp stack failed to start %d times in a row (%s)"
                                        % (self.start_failures, raw.get("abort")))
                        self.stop.set()
                        break                            # not recorded: rerun resumes it
                    self.store.record(result)
                    self.done += 1
                    self.progress.add(result["success"])
                    self.say(_progress(result, self.done, self.total))
                    self.say("    " + self.progress.line())
        except Exception as e:                           # noqa: BLE001: report, stop the run
            self.gave_up = "worker %s: %s" % (name, e)
            self.stop.set()
        finally:
            if w is not None:
                w.stop()

    def execute(self, trials):
        """Run `trials` on up to n_workers workers; returns when all are done. On Ctrl-C the
        workers are stopped (their cleanup awaited) and KeyboardInterrupt is re-raised."""
        self.total = len(trials)
        self.progress = Progress(self.total)
        sched = Scheduler(trials)
        n = max(1, min(self.n_workers, len(trials)))
        finished = []

        def loop(name):
            try:
                self.worker_loop(name, sched)
            finally:
                finished.append(name)
        threads = [threading.Thread(target=loop, args=("%s%d" % (self.pool.prefix, k),),
                                    daemon=True)
                   for k in range(n)]
        for t in threads:
            t.start()
        # Sleep-polling, not Thread.join: a join interrupted by KeyboardInterrupt can leave the
        # thread looking finished (CPython), and the workers' cleanup would not be awaited.
        try:
            while len(finished) < n:
                time.sleep(0.2)
        except KeyboardInterrupt:
            self.say("interrupted: stopping the workers (finished trials are kept)")
            self.stop.set()
            with self.lock:
                workers = list(self.workers.values())
            for w in workers:
                w.terminate()
            deadline = time.monotonic() + 90.0
            while len(finished) < n and time.monotonic() < deadline:
                try:
                    time.sleep(0.2)
                except KeyboardInterrupt:
                    self.say("still stopping the workers (at most 90 s)")
            raise


def _progress(r, done, total):
    fe = r["final_error"]
    return ("[%d/%d] #%03d %s (%.3f, %.3f)%s: %s %s, lift %.0f mm, final error %s, episode %s s"
            " sim, %.0f s wall (%s)" % (
                done, total, r["index"], r["object"], r["position"][0], r["position"][1],
                "" if r["visual_feedback"] else " open-loop",
                "OK  " if r["success"] else "FAIL", r["code_name"], 1e3 * r["lift_height"],
                "n/a" if fe is None else "%.1f mm" % (1e3 * fe),
                "n/a" if r["episode_time"] is None else "%.1f" % r["episode_time"],
                r["wall_time"], r["worker"])
            + (" (distractor disturbed: %s)" % ", ".join(r["disturbed_distractors"])
               if r.get("distractor_disturbed") else "")
            + ("" if r["success"] or not r["message"] else " -- " + r["message"]))


def main(argv=None, worker_argv=None):
    """Command line entry point. `worker_argv` replaces the worker command (tests)."""
    ap = argparse.ArgumentParser(prog="benchmark", description=__doc__.split("\n")[0],
                                 epilog="Outputs and resume: see the module docstring.")
    ap.add_argument("--scenario", required=True, help="scenario YAML, or a built-in name")
    ap.add_argument("--out", required=True, help="output folder (reuse it to resume)")
    ap.add_argument("--workers", type=int, default=1,
                    help="parallel workers, each its own master + simulator (default 1)")
    ap.add_argument("--base-port", type=int, default=11711,
                    help="first ROS master port of the workers (default 11711)")
    ap.add_argument("--trials", help="only these trial indices, e.g. '0-4,9'")
    ap.add_argument("--retry-aborted", action="store_true",
                    help="also rerun finished trials that the harness aborted")
    ap.add_argument("--launch", default="sim_grasp.launch",
                    help="launch file of vs_grasping (or an absolute path) for the stack")
    ap.add_argument("--launch-arg", action="append", default=[], metavar="NAME:=VALUE",
                    help="extra argument for the launch file (repeatable)")
    ap.add_argument("--real-time-factor", type=float, default=0.0,
                    help="simulator real-time factor (default 0 = as fast as possible)")
    ap.add_argument("--startup-timeout", type=float, default=300.0,
                    help="s wall for a stack to come up (default 300)")
    ap.add_argument("--dry-run", action="store_true",
                    help="validate and list the trials, run nothing")
    ap.add_argument("--ray", metavar="ADDRESS",
                    help="run the workers on a Ray cluster: 'auto' or HOST:PORT of its head "
                         "(README: Benchmark campaigns on Ray)")
    ap.add_argument("--ray-cpus-per-stack", type=float, default=1.0,
                    help="CPUs Ray reserves for each worker's stack (default 1): a node with C "
                         "CPUs runs at most C / this many stacks")
    args = ap.parse_args(argv)
    say = lambda m: print(m, flush=True)
    workers_given = any(a == "--workers" or a.startswith("--workers=")
                        for a in (argv if argv is not None else sys.argv[1:]))
    if args.workers < 1:
        ap.error("--workers must be >= 1")
    if args.ray_cpus_per_stack <= 0:
        ap.error("--ray-cpus-per-stack must be > 0")
    try:
        path = resolve_scenario(args.scenario)
        scenario = load_scenario(path)
        subset = parse_indices(args.trials, len(scenario.trials)) if args.trials else None
    except ValueError as e:            # one short line, never a traceback (rc 2)
        print("benchmark: %s" % short_message(e), file=sys.stderr)
        return 2
    if args.dry_run:
        for t in scenario.trials:
            say("#%03d %-10s %-12s %-6s (%.3f, %.3f) yaw %.3f table %.2f m %.2fx%.2f "
                "distractors [%s]  %s" % (
                    t.index, t.group, t.object, t.class_name, t.position[0], t.position[1],
                    t.yaw, t.table_height, t.table_size[0], t.table_size[1],
                    ", ".join("%s (%.3f, %.3f)" % (d.object, *d.position)
                              for d in t.distractors), " ".join(t.stack.launch_args())))
        return 0
    out = os.path.abspath(args.out)
    store = ResultStore(out, scenario, args.retry_aborted, logger=say)
    pending = [t for t in store.pending() if subset is None or t.index in subset]
    worker_args = ["--launch", args.launch, "--real-time-factor", str(args.real_time_factor),
                   "--startup-timeout", str(args.startup_timeout)]
    for a in args.launch_arg:
        worker_args += ["--launch-arg", a]
    if args.ray:
        from vs_grasping.bench import ray_pool      # only here: Ray is an optional dependency
        try:
            pool = ray_pool.RayPool(args.ray, args.ray_cpus_per_stack, args.base_port, out,
                                    worker_argv, worker_args, say)
        except ray_pool.RayUnavailable as e:
            print("benchmark: --ray: %s" % short_message(e), file=sys.stderr)
            return 2
        n_workers = pool.slots(args.workers if workers_given else None)
        ray_description = pool.describe()
    else:
        pool = LocalPool(args.base_port, out, worker_argv or [sys.executable, "-m", WORKER_MODULE],
                         worker_args, say)
        n_workers = args.workers
    n_used = min(n_workers, max(1, len(pending)))
    say("benchmark %s: %d trials, %d finished before, %d to run with %d worker(s)%s -> %s"
        % (scenario.name, len(scenario.trials), len(store.results), len(pending), n_used,
           " on Ray (%s)" % ray_description if args.ray else "", out))
    previous = store.previous_runs()
    run = Run(scenario, store, n_workers, pool, say)
    def on_term(_signum, _frame):
        raise KeyboardInterrupt                      # SIGTERM: stop like Ctrl-C
    main_thread = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, on_term) if main_thread else None
    t0 = time.monotonic()
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    interrupted = False
    try:
        if pending:
            run.execute(pending)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old_term)
        pool.close()
    wall = time.monotonic() - t0
    this_run = {"started": started, "wall_time_s": round(wall, 1), "workers": n_used,
                "trials_run": run.done, "interrupted": interrupted}
    if args.ray:
        this_run.update(ray=ray_description, rescheduled=sum(run.reschedules.values()))
    runs = previous + [this_run]
    doc = store.write_outputs(run_info=_run_info(runs, store))
    s = doc["summary"]
    if s["n_trials"]:
        say("%s: %d/%d successful (%.1f%%), 3 cm: %.1f%%; median final error %s; mean episode "
            "%s s sim; wall %.0f s, real-time factor %.2f -> %s" % (
                scenario.name, s["n_success"], s["n_trials"], 100 * s["success_rate"],
                100 * s["success_rate_3cm"],
                "n/a" if s["median_final_error_m"] is None else
                "%.1f mm" % (1e3 * s["median_final_error_m"]),
                "n/a" if s["mean_episode_time_s"] is None else "%.1f" % s["mean_episode_time_s"],
                s["wall_time_s"], s["real_time_factor"] or 0.0,
                os.path.join(out, RESULTS_FILE)))
    if run.gave_up:
        print("benchmark: stopped: %s" % run.gave_up, file=sys.stderr)
    if interrupted:
        return 130
    wanted = [t.index for t in scenario.trials if subset is None or t.index in subset]
    return 0 if all(i in store.results for i in wanted) else 1


def _run_info(runs, store):
    wall = sum(r["wall_time_s"] for r in runs)
    sim = sum(r["sim_time"] for r in store.results.values())
    trial_wall = sum(r["wall_time"] for r in store.results.values())
    return {"runs": runs, "wall_time_s": wall, "workers": runs[-1]["workers"],
            "sim_time_s": sim,
            "real_time_factor": sim / wall if wall > 0 else None,
            "trial_real_time_factor": sim / trial_wall if trial_wall > 0 else None,
            "cpu_count": os.cpu_count()}


if __name__ == "__main__":
    sys.exit(main())
