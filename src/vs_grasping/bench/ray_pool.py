"""`benchmark --ray ADDRESS`: the benchmark's workers on a Ray cluster.

The runner (`benchmark_runner`) keeps the scheduling, the result store and resume; only the
transport changes. Each stack slot is a Ray actor (`StackSlot`, a threaded actor reserving
--ray-cpus-per-stack CPUs, so Ray puts no more stacks on a node than its cores carry, spread over
the nodes) that owns the same `benchmark_worker` subprocess as a local run
(`benchmark_runner.WorkerProcess`: one ROS master + simulator + stack, JSON lines on its pipes) on
the node Ray placed it on. Slot k of n takes the first free master port of
base_port + k, base_port + k + n, ... on its node, so two slots on one node never race for a port.

Files: when the node sees the run's output folder (the same machine, or a shared file system:
`StackSlot` checks a token file that the runner writes there), the worker writes into it as in a
local run; otherwise it writes under the node's temporary folder and each result carries its
trial's files (episode log, plot, ground_truth.csv) back to the runner, which writes them into
DIR/trials/<trial>/. The worker logs stay on the node (the slot's start line names the folder).

Failures: a worker or stack that dies is the local case (the trial is ABORTED, the worker
restarted). A slot whose actor or node dies (`ray.exceptions.RayActorError`) has its trial put back
in the queue (`benchmark_runner.SlotLost`), to be run by any slot, up to MAX_RESCHEDULES times per
trial, and a new actor is created for the slot (it waits for room on the cluster while trials are
left). Ray's own actor restarts are off: a restarted actor would hold the dead node's trial while
its slot's CPUs may no longer exist.

Loopback: Ray replaces 127.0.0.1 in an address by the machine's network address unless
RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 (`ray._private.services.resolve_ip_for_localhost`); for a
loopback ADDRESS the runner sets that variable before importing Ray, so a head started with
`--node-ip-address 127.0.0.1` is reached on loopback only (the tests do this).
"""
import base64
import os
import signal
import socket
import tempfile
import threading
import time
import uuid

from vs_grasping.atomic_file import atomic_write
from vs_grasping.bench.benchmark_runner import (WORKER_MODULE, SlotLost, WorkerProcess,
                                                port_free)
from vs_grasping.bench.trial import Trial

TOKEN_FILE = ".ray_run_token"     # in DIR: a slot that reads the same token shares DIR
MAX_RESCHEDULES = 3               # times one trial is rerun after its slot was lost
EVENT_POLL = 1.0                  # s between the runner's polls of a slot's events
MAX_PORT_TRIES = 100


class RayUnavailable(Exception):
    """Ray is not installed or the cluster cannot be reached."""


def is_loopback(address):
    host = address.rsplit(":", 1)[0].strip("[]")
    return host in ("localhost", "127.0.0.1", "::1") or host.startswith("127.")


def slot_port(base_port, slot, n_slots, free=port_free):
    """The first free master port of base_port + slot + j * n_slots (j = 0, 1, ...)."""
    for j in range(MAX_PORT_TRIES):
        port = base_port + slot + j * n_slots
        if free(port):
            return port
    raise RuntimeError("no free ROS master port in %d tries from %d (step %d)"
                       % (MAX_PORT_TRIES, base_port + slot, n_slots))


def _probe(address, timeout=10.0):
    """RayUnavailable unless something accepts a TCP connection at HOST:PORT."""
    host, _, port = address.rpartition(":")
    try:
        port = int(port)
    except ValueError:
        raise RayUnavailable("%r is not 'auto' or HOST:PORT" % address)
    try:
        socket.create_connection((host.strip("[]") or "127.0.0.1", port), timeout).close()
    except OSError as e:
        raise RayUnavailable("cannot connect to the Ray cluster at %r: nothing answers there "
                             "(%s); start one with `ray start --head` (README)"
                             % (address, e.strerror or e))


class StackSlot:
    """One stack slot (plain class; `RayPool` makes it a Ray actor). Owns a WorkerProcess on the
    node it runs on. Methods may run concurrently (a threaded actor): run() blocks for a trial
    while take_events() and terminate() answer."""

    def __init__(self, name, slot, n_slots, base_port, out, token, worker_argv, worker_args):
        self.name, self.slot, self.n_slots, self.base_port = name, slot, n_slots, base_port
        self.worker_argv = worker_argv or None
        self.worker_args = list(worker_args)
        self.token = token
        self.shared = _read_token(os.path.join(out, TOKEN_FILE)) == token
        self.out = out if self.shared else os.path.join(
            tempfile.gettempdir(), "vs_grasping_ray", token)
        os.makedirs(self.out, exist_ok=True)
        self.lock = threading.Lock()
        self.events = []
        self.worker = None

    def _event(self, text):
        with self.lock:
            self.events.append(text)

    def take_events(self):
        """The events (lines of text) since the last call."""
        with self.lock:
            out, self.events = self.events, []
        return out

    def start(self):
        """Start the worker (its master); a dict describing this slot's node."""
        import sys
        problem = match_parent_priority()
        if problem:
            self._event(problem)
        argv = self.worker_argv or [sys.executable, "-m", WORKER_MODULE]
        port = slot_port(self.base_port, self.slot, self.n_slots)
        # Ray's threads block SIGINT and a child inherits its thread's signal mask: the worker,
        # and through it roslaunch, would never see the SIGINT that shuts a stack down (its
        # nodes were left running after roslaunch was killed). Start it with none blocked.
        blocked = signal.pthread_sigmask(signal.SIG_SETMASK, [])
        try:
            self.worker = WorkerProcess(self.name, port, self.out, argv, self.worker_args,
                                        on_event=self._event)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        self.worker.start()
        return {"host": socket.gethostname(), "pid": os.getpid(), "port": port,
                "shared_out": self.shared, "logs": os.path.dirname(self.worker.log.name)}

    def run(self, trial_dict):
        """One trial: {"raw": ..., "files": {relative path: base64 text}} (files only when the
        node does not share DIR)."""
        trial = Trial.from_dict(trial_dict)
        raw = self.worker.run(trial)
        files = {} if self.shared or raw.get("worker_died") else self._take_files(trial)
        return {"raw": raw, "files": files}

    def _take_files(self, trial):
        folder = os.path.join(self.out, "trials", trial.dirname)
        files = {}
        if os.path.isdir(folder):
            for f in sorted(os.listdir(folder)):
                path = os.path.join(folder, f)
                if os.path.isfile(path):
                    with open(path, "rb") as fh:
                        files[os.path.relpath(path, self.out)] = \
                            base64.b64encode(fh.read()).decode("ascii")
                    os.remove(path)
        return files

    def alive(self):
        return self.worker is not None and self.worker.alive()

    def terminate(self):
        if self.worker is not None:
            self.worker.terminate()

    def stop(self, grace=60.0):
        if self.worker is not None:
            self.worker.stop(grace)
            self.worker = None


def match_parent_priority():
    """Take the priority of this process's parent (on a Ray node: the raylet, as niced as the
    `ray start` that started it) and return None, or say why not. Ray starts its workers at
    nice 15 (the raylet's worker_niceness) to keep itself responsive; a stack at nice 15 beside
    other work starves (measured: stack start and trials several times slower than the same run
    with --workers), where a local run's stack has the runner's priority."""
    target = None
    try:
        target = os.getpriority(os.PRIO_PROCESS, os.getppid())
        if os.getpriority(os.PRIO_PROCESS, 0) != target:
            os.setpriority(os.PRIO_PROCESS, 0, target)
        return None
    except OSError as e:
        return ("the stack runs at Ray's worker priority (nice %d), not the node's (nice %s): %s; "
                "start the node with RAY_worker_niceness=0 (README)"
                % (os.getpriority(os.PRIO_PROCESS, 0), target, e.strerror or e))


def _read_token(path):
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return None


def write_trial_files(out, files):
    """Write the files a remote slot sent back ({relative path: base64}) under `out`; a path
    that would leave `out` is refused (ValueError)."""
    root = os.path.realpath(out)
    for rel, data in files.items():
        path = os.path.realpath(os.path.join(root, rel))
        if os.path.commonpath([root, path]) != root:
            raise ValueError("a slot sent a file outside the output folder: %r" % rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with atomic_write(path, "wb") as f:
            f.write(base64.b64decode(data))


class RayWorker:
    """The runner's handle on one StackSlot actor (the interface of WorkerProcess that
    benchmark_runner.Run uses: stack, alive, run, terminate, stop)."""

    def __init__(self, pool, name, actor, info):
        self.pool, self.name, self.actor, self.info = pool, name, actor, info
        self.stack = None
        self.lost = False

    def alive(self):
        return not self.lost

    def _events(self):
        ray = self.pool.ray
        try:
            for text in ray.get(self.actor.take_events.remote(), timeout=30):
                self.pool.say("[%s] %s" % (self.name, text))
        except (ray.exceptions.RayError, ray.exceptions.GetTimeoutError):
            pass                    # a dead actor shows in run()'s result

    def run(self, trial):
        ray = self.pool.ray
        self.stack = trial.stack
        ref = self.actor.run.remote(trial.to_dict())
        while True:
            ready, _ = ray.wait([ref], timeout=EVENT_POLL)
            self._events()
            if ready:
                break
        try:
            reply = ray.get(ref)
        except ray.exceptions.RayActorError as e:
            self.lost = True
            raise SlotLost("Ray actor %s on %s died: %s" % (
                self.name, self.info.get("host", "?"), str(e).split("\n")[0][:200]))
        if reply["files"]:
            write_trial_files(self.pool.out, reply["files"])
        return reply["raw"]

    def terminate(self):
        if not self.lost:
            self.actor.terminate.remote()

    def stop(self, grace=60.0):
        ray = self.pool.ray
        if not self.lost:
            try:
                ray.get(self.actor.stop.remote(grace), timeout=grace + 30)
            except ray.exceptions.RayError:
                pass
        ray.kill(self.actor, no_restart=True)
        self.lost = True


class RayPool:
    """Stack slots as Ray actors on the cluster at `address` (see the module docstring)."""
    prefix = "r"
    max_reschedules = MAX_RESCHEDULES

    def __init__(self, address, cpus_per_stack, base_port, out, worker_argv, worker_args, say):
        if is_loopback(address):
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        try:
            import ray
        except ImportError as e:
            raise RayUnavailable("Ray is not installed (%s); `make venv` installs the pinned "
                                 "version from requirements.txt" % e)
        self.ray, self.say, self.out = ray, say, out
        self.address, self.cpus = address, float(cpus_per_stack)
        self.base_port, self.worker_argv, self.worker_args = base_port, worker_argv, worker_args
        if address != "auto":
            _probe(address)             # ray.init would retry an unreachable head for minutes
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise RayUnavailable("cannot connect to the Ray cluster at %r: %s"
                                 % (address, str(e).split("\n")[0]))
        self.token = uuid.uuid4().hex
        os.makedirs(out, exist_ok=True)
        with atomic_write(os.path.join(out, TOKEN_FILE)) as f:
            f.write(self.token + "\n")
        self.actor_class = ray.remote(max_concurrency=4, max_restarts=0,
                                      max_task_retries=0)(StackSlot)
        self.n_slots = 1

    def cluster_cpus(self):
        return float(self.ray.cluster_resources().get("CPU", 0.0))

    def slots(self, wanted):
        """How many slots: `wanted` (--workers), else as many as the cluster's CPUs carry."""
        fit = int(self.cluster_cpus() // self.cpus)
        self.n_slots = max(1, wanted if wanted else fit)
        if wanted and wanted > fit:
            self.say("ray: %d slots asked, the cluster's %g CPUs carry %d at %g CPU(s) each: "
                     "the others wait for room" % (wanted, self.cluster_cpus(), fit, self.cpus))
        return self.n_slots

    def describe(self):
        nodes = [n for n in self.ray.nodes() if n.get("Alive")]
        return "%s, %d node(s), %g CPUs, %g CPU(s) per stack" % (
            self.address, len(nodes), self.cluster_cpus(), self.cpus)

    def new_worker(self, name, give_up):
        """A started slot's handle, or None when `give_up()` turns true while the actor waits
        for room on the cluster."""
        ray = self.ray
        slot = int(name[len(self.prefix):])
        actor = self.actor_class.options(
            num_cpus=self.cpus, scheduling_strategy="SPREAD", name=None).remote(
            name, slot, self.n_slots, self.base_port, self.out, self.token, self.worker_argv,
            self.worker_args)
        ref = actor.start.remote()
        waited, said = time.monotonic(), False
        while True:
            ready, _ = ray.wait([ref], timeout=1.0)
            if ready:
                break
            if give_up():
                ray.kill(actor, no_restart=True)
                return None
            if not said and time.monotonic() - waited > 10.0:
                self.say("[%s] waiting for Ray to place and start it (%g CPU(s); the cluster "
                         "may be full)" % (name, self.cpus))
                said = True
        try:
            info = ray.get(ref)
        except ray.exceptions.RayActorError as e:
            ray.kill(actor, no_restart=True)
            raise RuntimeError("Ray actor %s died while starting: %s"
                               % (name, str(e).split("\n")[0]))
        except ray.exceptions.RayTaskError as e:
            ray.kill(actor, no_restart=True)
            raise RuntimeError("worker %s did not start on its Ray node: %s"
                               % (name, str(e).split("\n")[-1] or e))
        w = RayWorker(self, name, actor, info)
        self.say("[%s] worker started on node %s (actor pid %d): ROS master port %d, logs in %s%s"
                 % (name, info["host"], info["pid"], info["port"], info["logs"],
                    "" if info["shared_out"] else " (on that node; trial files come back)"))
        w._events()
        return w

    def close(self):
        try:
            os.remove(os.path.join(self.out, TOKEN_FILE))
        except OSError:
            pass
        self.ray.shutdown()
