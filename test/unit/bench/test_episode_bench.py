"""bench_episode (bench/episode_bench.py): per-state times from the episode logs, time to lift
from the ground truth, means over a benchmark folder, ratios against a baseline."""
import csv
import json
import os

import pytest

from vs_grasping.bench.episode_bench import (read_run, state_durations, time_to_lift_from_truth,
                                             with_baseline)


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def fake_trial(out, index, states, lift_at, episode, record_ttl="missing"):
    """One trial's folder: events (states entered at the given times), ground truth sampled at
    20 Hz from 10 s of sim time (the request at 10.5 s), the object 3 cm up from `lift_at` s
    after the request (None: never)."""
    d = os.path.join(out, "trials", "%03d_x" % index)
    os.makedirs(d)
    stem = os.path.join(d, "20260101_000000_cup")
    write_csv(stem + "_events.csv", ["t", "kind", "name", "message"],
              [(t, "state", n, "") for t, n in states] + [(episode, "result", "SUCCESS", "")])
    t_request = 10.5
    rows = [(10.0, 0, 0, 0.74, 0.80, 0.5)]                  # before the settling
    t = 10.5
    while t <= t_request + episode + 1e-9:
        up = lift_at is not None and t - t_request >= lift_at
        rows.append((round(t, 3), 0, 0, 0.74, 0.83 if up else 0.80, 0.5))
        t += 0.05
    write_csv(os.path.join(d, "ground_truth.csv"),
              ["sim_time_s", "x_m", "y_m", "z_m", "centre_z_m", "hand_to_centre_m"], rows)
    rec = {"index": index, "success": lift_at is not None, "episode_time": episode,
           "log": os.path.relpath(stem + ".csv", out),
           "ground_truth": os.path.relpath(os.path.join(d, "ground_truth.csv"), out)}
    if record_ttl != "missing":
        rec["time_to_lift"] = record_ttl
    return rec


def test_state_durations_add_up_repeated_states(tmp_path):
    p = str(tmp_path / "e.csv")
    write_csv(p, ["t", "kind", "name", "message"],
              [(0.0, "state", "A", ""), (1.0, "state", "B", ""), (1.5, "recovery", "x", ""),
               (3.0, "state", "A", ""), (3.5, "state", "succeeded", ""),
               (3.5, "result", "SUCCESS", "")])
    assert state_durations(p) == {"A": pytest.approx(1.5), "B": pytest.approx(2.0)}


def test_read_run_means_and_ratios(tmp_path):
    base, now = str(tmp_path / "base"), str(tmp_path / "now")
    for out, scale in ((base, 2.0), (now, 1.0)):
        os.makedirs(out)
        states = [(0.0, "SWEEP_HEAD"), (2.0 * scale, "CLOSE_GRIPPER"),
                  (3.0 * scale, "GO_TO_RESTING"), (5.0 * scale, "succeeded")]
        trials = [fake_trial(out, 0, states, 2.5 * scale, 5.0 * scale),
                  fake_trial(out, 1, states, None, 5.0 * scale),         # never lifted
                  fake_trial(out, 2, states, 0, 5.0 * scale, record_ttl=1.0 * scale)]
        with open(os.path.join(out, "results.json"), "w") as f:
            json.dump({"trials": trials, "summary": {"wall_time_s": 100.0 * scale}}, f)
    r = read_run(now)
    assert (r["trials"], r["successes"]) == (3, 2)
    # 2.5 s from the ground truth (late by at most one 0.05 s poll), 1.0 s from the record
    assert r["mean_time_to_lift_s"] == pytest.approx((2.5 + 1.0) / 2, abs=0.03)
    assert r["mean_episode_time_s"] == pytest.approx(5.0)
    assert r["mean_state_s"] == {"SWEEP_HEAD": 2.0, "CLOSE_GRIPPER": 1.0, "GO_TO_RESTING": 2.0}
    both = with_baseline(r, read_run(base))
    assert both["ratio_mean_episode_time"] == pytest.approx(0.5)
    assert both["ratio_mean_time_to_lift"] == pytest.approx(0.5, abs=0.01)
    assert both["ratio_wall_time"] == pytest.approx(0.5)
    assert both["baseline_successes"] == 2


def test_time_to_lift_is_none_without_a_lift(tmp_path):
    out = str(tmp_path)
    rec = fake_trial(out, 0, [(0.0, "SWEEP_HEAD")], None, 4.0)
    assert time_to_lift_from_truth(os.path.join(out, rec["ground_truth"]), 4.0) is None
