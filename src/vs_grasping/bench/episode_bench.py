"""bench_episode: how long a grasp takes, in sim time, split by state; printed as one JSON object.

    rosrun vs_grasping bench_episode [--scenario smoke] [--out DIR] [--workers 1] [--base-port P]
    rosrun vs_grasping bench_episode --read DIR [--baseline DIR]

Without --read it runs the scenario through the benchmark (`rosrun vs_grasping benchmark`, its
outputs in --out, default a new temporary folder) and reads what it wrote; with --read it reads a
finished benchmark folder. --baseline DIR reads a second folder (the same scenario on the code
before a change, run on the same machine) and adds the ratios this / baseline.

Keys (sim time, s, from the trial records and the episode logs under DIR/trials/*/):
  trials, successes              trial count, successes (object raised > success_lift)
  mean_time_to_lift_s            request -> the object's centre 2 cm above where it stood
                                 (ground truth; the records' time_to_lift, else computed from
                                 ground_truth.csv); trials that never lifted it are left out
  mean_episode_time_s            request -> reply (the grasp's own duration)
  mean_state_s                   {state: mean s spent in it per trial} (a state entered twice in a
                                 trial counts both; a state a trial never entered counts 0)
  wall_time_s                    the benchmark's wall time (results.json), when known
  baseline_*, ratio_*            with --baseline: its figures, and this run / baseline
"""
import argparse
import csv
import glob
import json
import math
import os
import subprocess
import sys
import tempfile

LIFT = 0.02          # m, the benchmark's success_lift (its default)


def state_durations(events_csv):
    """{state: s} of one episode's events CSV (episode_log's columns t, kind, name, message):
    each state lasts until the next state event; the terminal outcome ends the last one."""
    with open(events_csv, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["kind"] == "state"]
    out = {}
    for a, b in zip(rows, rows[1:]):
        out[a["name"]] = out.get(a["name"], 0.0) + float(b["t"]) - float(a["t"])
    return out


def time_to_lift_from_truth(truth_csv, episode_time, lift=LIFT):
    """s from the request to the first ground-truth sample with the object's centre `lift` m
    above the settled one, or None. The request's sim time is not in the CSV: it is taken as
    the last sample's time (polled right after the reply) less the episode's duration, so the
    figure is late by at most one poll period (0.05 s)."""
    with open(truth_csv, newline="") as f:
        rows = [(float(r["sim_time_s"]), float(r["centre_z_m"])) for r in csv.DictReader(f)]
    if len(rows) < 2 or episode_time is None:
        return None
    z0 = rows[1][1] if len(rows) > 1 else rows[0][1]      # rows[0] is before the settling
    t_request = rows[-1][0] - float(episode_time)
    for t, z in rows[1:]:
        if z - z0 > lift:
            return max(0.0, t - t_request)
    return None


def _mean(values):
    values = [v for v in values if v is not None and math.isfinite(v)]
    return sum(values) / len(values) if values else None


def read_run(out_dir):
    """The figures of one finished benchmark folder (see the module doc)."""
    with open(os.path.join(out_dir, "results.json")) as f:
        results = json.load(f)
    trials = results.get("trials", [])
    lifts, episodes, per_state = [], [], []
    for t in trials:
        episodes.append(t.get("episode_time"))
        ttl = t.get("time_to_lift", "missing")
        if ttl == "missing":
            gt = t.get("ground_truth")
            ttl = (time_to_lift_from_truth(os.path.join(out_dir, gt), t.get("episode_time"),
                                           float(results.get("success_lift", LIFT) or LIFT))
                   if gt and os.path.exists(os.path.join(out_dir, gt)) else None)
        lifts.append(ttl)
        log = t.get("log") or ""
        events = os.path.join(out_dir, log[:-4] + "_events.csv") if log.endswith(".csv") else ""
        if not events or not os.path.exists(events):
            found = glob.glob(os.path.join(out_dir, "trials", "%03d_*" % t.get("index", -1),
                                           "*_events.csv"))
            events = found[0] if found else ""
        per_state.append(state_durations(events) if events else {})
    states = []
    for d in per_state:
        states += [s for s in d if s not in states]
    n = max(1, len(per_state))
    summary = results.get("summary", {})
    return {
        "trials": len(trials),
        "successes": sum(1 for t in trials if t.get("success")),
        "mean_time_to_lift_s": _mean(lifts),
        "mean_episode_time_s": _mean(episodes),
        "mean_state_s": {s: round(sum(d.get(s, 0.0) for d in per_state) / n, 3) for s in states},
        "wall_time_s": summary.get("wall_time_s"),
    }


def with_baseline(now, base):
    """now's figures plus baseline_* and ratio_* (now / baseline) of the time figures."""
    out = dict(now)
    for key in ("mean_time_to_lift_s", "mean_episode_time_s", "wall_time_s", "successes"):
        out["baseline_" + key] = base.get(key)
        a, b = now.get(key), base.get(key)
        if key != "successes":
            out["ratio_" + key[:-2] if key.endswith("_s") else "ratio_" + key] = (
                round(a / b, 3) if a is not None and b else None)
    out["baseline_mean_state_s"] = base.get("mean_state_s", {})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--read", metavar="DIR", help="read a finished benchmark folder, run nothing")
    ap.add_argument("--scenario", default="smoke", help="scenario to run (default smoke)")
    ap.add_argument("--out", help="benchmark output folder (default: a new temporary one)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--base-port", type=int, default=11711)
    ap.add_argument("--baseline", metavar="DIR", help="a benchmark folder to compare with")
    args = ap.parse_args(argv)
    out_dir = args.read
    if out_dir is None:
        out_dir = args.out or tempfile.mkdtemp(prefix="bench_episode_")
        cmd = ["rosrun", "vs_grasping", "benchmark", "--scenario", args.scenario, "--out",
               out_dir, "--workers", str(args.workers), "--base-port", str(args.base_port)]
        rc = subprocess.call(cmd, stdout=sys.stderr)
        if rc != 0:
            sys.exit("bench_episode: the benchmark failed (rc %d); its outputs are in %s"
                     % (rc, out_dir))
    figures = read_run(out_dir)
    figures["out"] = out_dir
    if args.baseline:
        figures = with_baseline(figures, read_run(args.baseline))
    print(json.dumps(figures, sort_keys=True))
