"""`benchmark --ray` on a real Ray head (loopback, 2 CPUs, ports 16479+): the same results as a
local run, events and progress lines, a killed Ray worker's trial rerun, and the file transport
of a node that does not see the output folder.

The benchmark worker is this file run as a fake worker (`--fake-worker`, the protocol of
benchmark_worker without ROS: synthetic measurements from the trial seed), so each run takes
seconds. The head is started once for the module (`ray start --head --block` in its own process
group, its own temp folder) and stopped at the end, even when a test fails.
"""
import argparse
import base64
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from vs_grasping.bench import benchmark_runner, ray_pool
from vs_grasping.bench.benchmark_worker import stop_process_group
from vs_grasping.bench.trial import Trial

HEAD_PORT = 16479                  # never Ray's default 6379 (nor README's example 16379)
WORKER_PORTS = (16500, 16599)      # Ray's own worker ports (its default range holds 16479)
BASE_PORT = 11460                  # ROS master ports of the fake workers (none is started)
HERE = os.path.abspath(__file__)


def fake_raw(trial, worker):
    lifted = trial.seed % 4 != 0
    return {"worker": worker, "abort": None, "lift_height": 0.06 if lifted else 0.004,
            "time_to_lift": 10.0 + trial.seed % 3 if lifted else None,
            "grasp": {"success": lifted, "code": 0 if lifted else -8,
                      "code_name": "SUCCESS" if lifted else "GRASP_FAILED", "message": "fake",
                      "final_error": 0.001 * (trial.seed % 7), "duration": 20.0 + trial.seed % 5,
                      "servo_time": 3.0, "recoveries": trial.seed % 2, "recovery_log": []},
            "sim_time": 21.0, "wall_time": 0.01, "log": "", "plot": "",
            "ground_truth": "trials/%s/ground_truth.csv" % trial.dirname}


def _fake_worker(argv):
    """benchmark_worker's protocol without ROS. Its own options come in its command line (a Ray
    worker has the node's environment, not the runner's): --fake-log FILE appends each trial's
    index; --fake-kill-owner-on I: on trial I, the first time (--fake-mark FILE absent), SIGKILL
    the process that started this worker (the Ray actor: a Ray worker dying as with its node)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--name")
    ap.add_argument("--out")
    ap.add_argument("--fake-log")
    ap.add_argument("--fake-kill-owner-on")
    ap.add_argument("--fake-mark", default="")
    ap.add_argument("--fake-sigmask")
    args, _ = ap.parse_known_args(argv)
    if args.fake_sigmask:                    # the signals blocked in this worker (a stack's too)
        with open(args.fake_sigmask, "w") as f:
            f.write(" ".join(str(int(s)) for s in signal.pthread_sigmask(signal.SIG_BLOCK, [])))
    out = sys.stdout
    send = lambda m: (out.write(json.dumps(m) + "\n"), out.flush())
    send({"type": "event", "text": "launching the stack"})
    send({"type": "ready"})
    for line in sys.stdin:
        msg = json.loads(line)
        if msg["cmd"] == "quit":
            break
        t = Trial.from_dict(msg["trial"])
        if args.fake_log:
            with open(args.fake_log, "a") as f:
                f.write("%d\n" % t.index)
        mark = args.fake_mark
        if str(t.index) == args.fake_kill_owner_on and not os.path.exists(mark):
            open(mark, "w").close()
            os.kill(os.getppid(), signal.SIGKILL)
            os._exit(9)
        send({"type": "event", "text": "stack up in 0.1 s"})
        folder = os.path.join(args.out, "trials", t.dirname)
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, "ground_truth.csv"), "w") as f:
            f.write("t,x\n0,%d\n" % t.seed)
        send({"type": "result", "index": t.index, "raw": fake_raw(t, args.name)})


if __name__ == "__main__" and "--fake-worker" in sys.argv:
    _fake_worker(sys.argv[1:])
    sys.exit(0)


def _stop_group(proc, grace=10.0):
    # ray start --block drains on SIGTERM, then exits; whatever of the head is left is killed
    stop_process_group(proc, grace, signal.SIGTERM)


def _start_head(temp):
    """`ray start --head --block` on loopback; (process, log path) once it is up, or None when
    it failed (Ray gives its raylet a fixed 30 s to register: a loaded machine can miss it)."""
    env = dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_USAGE_STATS_ENABLED="0")
    log_path = os.path.join(temp, "head.log")
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [os.path.join(os.path.dirname(sys.executable), "ray"), "start", "--head", "--block",
             "--port", str(HEAD_PORT), "--num-cpus", "2", "--include-dashboard=false",
             "--node-ip-address", "127.0.0.1", "--min-worker-port", str(WORKER_PORTS[0]),
             "--max-worker-port", str(WORKER_PORTS[1]), "--node-manager-port", "16481",
             "--object-manager-port", "16482", "--temp-dir", temp, "--disable-usage-stats"],
            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    t0 = time.monotonic()
    while "Ray runtime started" not in open(log_path).read():
        if proc.poll() is not None or time.monotonic() - t0 > 120:
            _stop_group(proc)
            return None
        time.sleep(0.5)
    return proc, log_path


@pytest.fixture(scope="module")
def ray_head():
    """A Ray head on 127.0.0.1:16479 with 2 CPUs (up to 3 tries); yields its address.
    Token authentication stays on (Ray 2.61's `ray start` refuses to start without a token):
    the head and every client here (the runner, its subprocesses) read the same token file
    through RAY_AUTH_TOKEN_PATH, as a cluster's nodes share one (README, Campaigns)."""
    import secrets
    temp = tempfile.mkdtemp(prefix="vsray_", dir="/tmp")    # short: Ray's socket paths
    token_path = os.path.join(temp, "auth_token")
    with open(token_path, "w") as f:
        f.write(secrets.token_hex(32))
    os.chmod(token_path, 0o600)
    saved = {k: os.environ.get(k) for k in ("RAY_AUTH_TOKEN_PATH", "RAY_AUTH_TOKEN")}
    os.environ["RAY_AUTH_TOKEN_PATH"] = token_path
    os.environ.pop("RAY_AUTH_TOKEN", None)
    head = None
    try:
        for _ in range(3):
            head = _start_head(temp)
            if head is not None:
                break
        assert head is not None, "the Ray head did not start in 3 tries:\n" + \
            open(os.path.join(temp, "head.log")).read()[-3000:]
        yield "127.0.0.1:%d" % HEAD_PORT
    finally:
        if head is not None:
            _stop_group(head[0])
        shutil.rmtree(temp, ignore_errors=True)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _run(out, extra=(), env=None, scenario="smoke", fake=()):
    """The runner in a subprocess (Ray's driver state and signals stay out of pytest), the fake
    worker with options `fake`; returns (exit code, output)."""
    code = ("import sys; from vs_grasping.bench import benchmark_runner as r; "
            "sys.exit(r.main(sys.argv[1:], worker_argv=[sys.executable, %r, '--fake-worker'] + %r))"
            % (HERE, list(fake)))
    proc = subprocess.run(
        [sys.executable, "-c", code, "--scenario", scenario, "--out", str(out),
         "--base-port", str(BASE_PORT)] + list(extra),
        env=dict(os.environ, **(env or {})), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, timeout=300)
    return proc.returncode, proc.stdout


def _content(doc):
    drop = ("wall_time", "worker")
    return [{k: v for k, v in r.items() if k not in drop} for r in doc["trials"]]


RUN_KEYS = ("runs", "wall_time_s", "workers", "real_time_factor", "trial_real_time_factor")


def test_ray_run_of_smoke_equals_a_local_run(ray_head, tmp_path):
    code, local_out = _run(tmp_path / "local")
    assert code == 0, local_out
    code, out = _run(tmp_path / "ray", ["--ray", ray_head])
    assert code == 0, out
    a = json.loads((tmp_path / "local" / "results.json").read_text())
    b = json.loads((tmp_path / "ray" / "results.json").read_text())
    assert b["complete"] and len(b["trials"]) == 3
    assert _content(a) == _content(b)
    assert set(a) == set(b)
    assert set(a["summary"]) | {"ray", "rescheduled"} >= set(b["summary"])
    assert {k: v for k, v in a["summary"].items() if k not in RUN_KEYS} == \
        {k: v for k, v in b["summary"].items() if k not in RUN_KEYS}
    assert {r["worker"] for r in b["trials"]} <= {"r0", "r1"}
    run = b["summary"]["runs"][-1]
    assert run["workers"] == 2 and run["rescheduled"] == 0 and "1 node(s), 2 CPUs" in run["ray"]
    assert b["summary"]["mean_time_to_lift"] == a["summary"]["mean_time_to_lift"]
    for r in b["trials"]:                # the worker's files are in the folder, as locally
        assert (tmp_path / "ray" / r["ground_truth"]).read_text().startswith("t,x")
    # progress: the slots' start lines, their stacks' events, count / rate / time to finish
    assert "on Ray (127.0.0.1:%d, 1 node(s), 2 CPUs, 1 CPU(s) per stack)" % HEAD_PORT in out
    assert "worker started on node" in out
    assert "] launching the stack" in out and "] stack up in 0.1 s" in out
    assert "3/3 done, success" in out and "finished in" in out
    assert "1/3 done" in out and "about" in out and "to go" in out
    assert not (tmp_path / "ray" / ray_pool.TOKEN_FILE).exists()
    # resumable as today: a rerun through Ray runs nothing
    log = tmp_path / "ran.txt"
    code, out = _run(tmp_path / "ray", ["--ray", ray_head], fake=["--fake-log", str(log)])
    assert code == 0 and not log.exists(), out
    assert "3 finished before, 0 to run" in out
    (tmp_path / "ray" / "trials.jsonl").write_text(                 # forget trial 1
        "".join(line for line in (tmp_path / "ray" / "trials.jsonl").read_text().splitlines(True)
                if json.loads(line)["index"] != 1))
    code, out = _run(tmp_path / "ray", ["--ray", ray_head], fake=["--fake-log", str(log)])
    assert code == 0 and log.read_text().split() == ["1"], out
    assert _content(json.loads((tmp_path / "ray" / "results.json").read_text())) == _content(a)


def test_a_killed_ray_worker_has_its_trial_rerun(ray_head, tmp_path):
    log, mark = tmp_path / "ran.txt", tmp_path / "killed"
    code, out = _run(tmp_path / "run", ["--ray", ray_head, "--workers", "1"],
                     fake=["--fake-log", str(log), "--fake-kill-owner-on", "1",
                           "--fake-mark", str(mark)])
    assert code == 0, out
    assert mark.exists(), "the fake worker did not kill its Ray actor"
    assert log.read_text().split() == ["0", "1", "1", "2"], out   # trial 1 ran again
    doc = json.loads((tmp_path / "run" / "results.json").read_text())
    assert doc["complete"] and [r["index"] for r in doc["trials"]] == [0, 1, 2]
    assert not any(r["aborted_by_benchmark"] for r in doc["trials"])
    assert doc["summary"]["runs"][-1]["rescheduled"] == 1
    assert "lost during trial #001" in out and "rescheduled (1 of at most 3)" in out


def test_a_ray_slots_worker_gets_sigint(ray_head, tmp_path):
    """Ray's threads block SIGINT; the worker (and the stack it launches) must not inherit
    that, or a stack never shuts down on SIGINT and its nodes outlive it."""
    mask = tmp_path / "mask.txt"
    code, out = _run(tmp_path / "run", ["--ray", ray_head, "--workers", "1", "--trials", "0"],
                     fake=["--fake-sigmask", str(mask)])
    assert code == 0, out
    assert str(int(signal.SIGINT)) not in mask.read_text().split()
    assert str(int(signal.SIGTERM)) not in mask.read_text().split()


def test_unreachable_ray_address_is_one_line_and_exit_2(tmp_path):
    code, out = _run(tmp_path / "run", ["--ray", "127.0.0.1:16399"])
    assert code == 2
    assert "benchmark: --ray: cannot connect to the Ray cluster at '127.0.0.1:16399'" in out
    code, out = _run(tmp_path / "run", ["--ray", "nowhere"])
    assert code == 2 and "'nowhere' is not 'auto' or HOST:PORT" in out


# ------------------------------------------------------------------ without a cluster
def test_slot_ports_never_collide_between_slots():
    busy = {11460, 11462}
    free = lambda p: p not in busy
    assert ray_pool.slot_port(11460, 0, 2, free) == 11464
    assert ray_pool.slot_port(11460, 1, 2, free) == 11461
    assert ray_pool.slot_port(11460, 2, 3, free) == 11462 + 3
    with pytest.raises(RuntimeError):
        ray_pool.slot_port(11460, 0, 1, lambda p: False)


def test_a_slot_off_the_output_folder_sends_the_trial_files_back(tmp_path):
    """StackSlot without Ray, on an output folder whose token it cannot read (another node):
    the worker writes under the node's temp folder, run() returns the files, the runner writes
    them into DIR; a path out of DIR is refused."""
    from vs_grasping.bench.scenario import load_scenario, resolve_scenario
    trial = load_scenario(resolve_scenario("smoke")).trials[0]
    out = tmp_path / "out"
    out.mkdir()
    slot = ray_pool.StackSlot("r0", 0, 1, BASE_PORT, str(out), "token-not-in-out",
                              [sys.executable, HERE, "--fake-worker"], [])
    try:
        assert not slot.shared and slot.out.startswith(tempfile.gettempdir())
        info = slot.start()
        assert info["port"] >= BASE_PORT and not info["shared_out"]
        reply = slot.run(trial.to_dict())
        assert slot.take_events() == ["launching the stack", "stack up in 0.1 s"]
    finally:
        slot.stop(5)
        shutil.rmtree(slot.out, ignore_errors=True)
    rel = "trials/%s/ground_truth.csv" % trial.dirname
    assert list(reply["files"]) == [rel] and reply["raw"]["ground_truth"] == rel
    ray_pool.write_trial_files(str(out), reply["files"])
    assert (out / rel).read_text() == "t,x\n0,%d\n" % trial.seed
    with pytest.raises(ValueError, match="outside the output folder"):
        ray_pool.write_trial_files(str(out), {"../escape.txt": base64.b64encode(b"x").decode()})
    assert not (tmp_path / "escape.txt").exists()


def test_the_runner_does_not_import_ray_without_the_option(tmp_path):
    """A plain run in a process where `import ray` fails works as before."""
    blocker = tmp_path / "noray"
    blocker.mkdir()
    (blocker / "ray.py").write_text("raise ImportError('ray blocked by the test')\n")
    code = ("import sys; sys.path.insert(0, %r); from vs_grasping.bench import benchmark_runner as r; "
            "rc = r.main(sys.argv[1:], worker_argv=[sys.executable, %r, '--fake-worker']); "
            "assert 'ray' not in sys.modules or not hasattr(sys.modules['ray'], 'init'); "
            "sys.exit(rc)" % (str(blocker), HERE))
    proc = subprocess.run([sys.executable, "-c", code, "--scenario", "smoke", "--out",
                           str(tmp_path / "out"), "--base-port", str(BASE_PORT)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout
    assert "[w0] worker started: ROS master port" in proc.stdout
    assert "[w0] launching the stack" in proc.stdout
    proc = subprocess.run([sys.executable, "-c", code, "--scenario", "smoke", "--out",
                           str(tmp_path / "out2"), "--ray", "auto"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120)
    assert proc.returncode == 2 and "benchmark: --ray: Ray is not installed" in proc.stdout


def test_progress_estimates_the_time_to_finish():
    now = [100.0]
    p = benchmark_runner.Progress(4, clock=lambda: now[0])
    now[0] += 60.0
    p.add(True)
    assert p.line().startswith("1/4 done, success 1/1 (100%), 3 trials left, about 3 min to go")
    now[0] += 60.0
    p.add(False)
    assert p.line().startswith("2/4 done, success 1/2 (50%), 2 trials left, about 2 min to go")
    p.add(True)
    p.add(True)
    assert p.line() == "4/4 done, success 3/4 (75%), finished in 2 min"


def test_a_slot_takes_its_nodes_priority_not_rays_worker_niceness():
    """Ray starts its workers at nice 15; the slot takes its parent's (the raylet's) priority,
    or, where it may not raise its priority, says how to start the node instead."""
    code = ("import os; os.nice(7); from vs_grasping.bench.ray_pool import match_parent_priority; "
            "print(repr(match_parent_priority())); print(os.getpriority(os.PRIO_PROCESS, 0))")
    out = subprocess.run([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         check=True, timeout=60).stdout.splitlines()
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    if out[0] == "None":
        assert int(out[1]) == mine
    else:
        assert "RAY_worker_niceness=0" in out[0] and int(out[1]) == min(19, mine + 7)
