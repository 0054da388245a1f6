"""Benchmark scoring (ROS-free): ground truth -> trial record -> summary statistics.

Scoring is a motion-capture referee: the object's lift height is the highest rise of its centre
(the middle of its axis, so an object that tips over does not count as lifted) above its settled
height, from ground truth polled during the grasp; success when it exceeds `success_lift` (2 cm);
`success_3cm` is the ERL referee box's 3 cm criterion. The grasp stack's own verdict is kept as
`reported_success`; result codes are GraspObject's (srv/GraspObject.srv).
"""
import csv
import math
import statistics
from dataclasses import asdict
from typing import Iterable, Sequence, Tuple

from vs_grasping.bench.trial import Trial
from vs_grasping.sim.objects import OBJECTS
from vs_grasping.srv import GraspObjectResponse

# Result codes by value -> constant name, read from the generated service class.
CODE_NAMES = {getattr(GraspObjectResponse, name): name
              for name in dir(GraspObjectResponse) if name.isupper()}
SUCCESS = GraspObjectResponse.SUCCESS
ABORTED = GraspObjectResponse.ABORTED   # harness failures (stack died, timeout) use it too
ERL_LIFT = 0.03                        # m, the ERL referee box script's criterion
Z95 = 1.959963984540054                # two-sided 95% normal quantile

# Result record keys required by DESIGN.md (more are added).
RESULT_KEYS = ("object", "class", "position", "yaw", "visual_feedback", "arm_mount_error",
               "success", "code", "lift_height", "final_error", "servo_time", "episode_time",
               "recoveries", "log")


def center_point(position, quaternion_xyzw, object_id) -> Tuple[float, float, float]:
    """Middle of the object's axis (m, base_link) from the pose of its bottom-centre frame."""
    qx, qy, qz, qw = quaternion_xyzw
    axis = (2.0 * (qx * qz + qy * qw), 2.0 * (qy * qz - qx * qw), 1.0 - 2.0 * (qx * qx + qy * qy))
    half = OBJECTS[object_id].height / 2.0
    return tuple(float(p) + a * half for p, a in zip(position, axis))


def center_height(position, quaternion_xyzw, object_id) -> float:
    """Height (m, base_link z) of the middle of the object's axis, given the pose of its
    bottom-centre frame: tipping over lowers it, lifting raises it."""
    return center_point(position, quaternion_xyzw, object_id)[2]


def lift_height(z_series: Iterable[float], z0: float) -> float:
    """Highest rise (m) of a height series above the settled height z0 (0 if it never rose)."""
    zs = [z for z in z_series if z is not None and math.isfinite(z)]
    return max([0.0] + [z - z0 for z in zs])


def is_lifted(lift: float, threshold: float) -> bool:
    """RSBB criterion: the object's height increased by MORE than `threshold` (m)."""
    return lift is not None and math.isfinite(lift) and lift > threshold


def ground_truth_sample(sim_time, position, quaternion_xyzw, hand_position, object_id):
    """One ground-truth sample of the target: sim_time (s), its bottom centre x, y, z (m,
    base_link), its centre's height (m) and the distance (m) from the true hand point (hand_tool)
    to its centre."""
    c = center_point(position, quaternion_xyzw, object_id)
    hand = math.sqrt(sum((h - ci) ** 2 for h, ci in zip(hand_position, c)))
    return (sim_time,) + tuple(float(p) for p in position) + (c[2], hand)


def ground_truth_measurements(samples, sim_start: float) -> dict:
    """The raw keys of one grasp that `make_result` reads, from its ground-truth samples (see
    ground_truth_sample; the first is the settled object, the lift is measured from it) and the
    sim time (s) at which the trial's objects were first seen (before settling)."""
    return {"lift_height": lift_height([s[4] for s in samples], samples[0][4]),
            "sim_time": samples[-1][0] - sim_start,
            "n_ground_truth_samples": len(samples),
            "min_hand_object_distance": min(s[5] for s in samples),
            "final_position": list(samples[-1][1:4])}


def write_ground_truth_csv(path: str, samples: Sequence[Sequence[float]]):
    """ground_truth.csv of a trial: one row per sample (see ground_truth_sample)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["sim_time_s", "x_m", "y_m", "z_m", "centre_z_m", "hand_to_centre_m"])
        for row in samples:
            w.writerow(["%.4f" % row[0]] + ["%.5f" % v for v in row[1:]])


def wilson_interval(successes: int, n: int, z: float = Z95) -> Tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default); (0, 1) when n = 0."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


def _finite_or_none(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def make_result(trial: Trial, raw: dict) -> dict:
    """The results.json record of one trial from the worker's raw measurements `raw`:

    grasp (the /grasp_object response as a dict, or None), abort (harness message or None),
    lift_height (m), initial_position (m, base_link), sim_time and wall_time (s), log and plot
    (paths relative to DIR), worker. Success is decided here, from the lift alone."""
    g = raw.get("grasp") or {}
    abort = raw.get("abort")
    lift = _finite_or_none(raw.get("lift_height"))
    scored = abort is None and lift is not None
    r = {
        "index": trial.index, "group": trial.group, "repetition": trial.repetition,
        "seed": trial.seed, "key": trial.key(),
        "object": trial.object, "class": trial.class_name, "position": list(trial.position),
        "yaw": trial.yaw, "distractors": [asdict(d) for d in trial.distractors],
        "visual_feedback": trial.stack.visual_feedback,
        "arm_mount_error": list(trial.stack.arm_mount_error),
        "camera_mount_error": list(trial.stack.camera_mount_error),
        "target_tracking": trial.stack.target_tracking,
        "stopping_distance": trial.stack.stopping_distance,
        "success": bool(scored and is_lifted(lift, trial.success_lift)),
        "success_3cm": bool(scored and is_lifted(lift, ERL_LIFT)),
        "code": int(g.get("code", ABORTED)) if abort is None else ABORTED,
        "code_name": str(g.get("code_name", CODE_NAMES[ABORTED])) if abort is None
                     else CODE_NAMES[ABORTED],
        "message": str(g.get("message", "")) if abort is None else "benchmark: %s" % abort,
        "reported_success": bool(g.get("success", False)),
        "aborted_by_benchmark": abort is not None,
        "lift_height": lift if lift is not None else 0.0,
        "final_error": _finite_or_none(g.get("final_error")),
        "servo_time": _finite_or_none(g.get("servo_time")),
        "episode_time": _finite_or_none(g.get("duration")),
        "recoveries": int(g.get("recoveries", 0)),
        "recovery_log": list(g.get("recovery_log", [])),
        "log": raw.get("log", ""), "plot": raw.get("plot", ""),
        "ground_truth": raw.get("ground_truth", ""),
        "initial_position": raw.get("initial_position"),
        "min_hand_object_distance": _finite_or_none(raw.get("min_hand_object_distance")),
        "sim_time": _finite_or_none(raw.get("sim_time")) or 0.0,
        "wall_time": _finite_or_none(raw.get("wall_time")) or 0.0,
        "worker": raw.get("worker"),
    }
    return r


# ---------------------------------------------------------------------------------- summary
def _rate(results):
    n, k = len(results), sum(1 for r in results if r["success"])
    lo, hi = wilson_interval(k, n)
    return {"n": n, "successes": k, "success_rate": k / n if n else None,
            "ci95_low": lo, "ci95_high": hi}


def _mean(values):
    v = [x for x in values if x is not None]
    return statistics.fmean(v) if v else None


def _median(values):
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def position_key(position) -> str:
    """'x,y' with 3 decimals (m): the key of by_position."""
    return "%.3f,%.3f" % (position[0], position[1])


def summarize(results: Sequence[dict], with_groups: bool = True) -> dict:
    """Aggregate trial records (see make_result): rates with 95% Wilson intervals overall, by
    position (keys 'x,y' m), by object and (when there are several) by group; failure codes;
    mean/median final error (m, trials with a finite one); mean servo and episode time (s)."""
    results = list(results)
    overall = _rate(results)
    k3 = sum(1 for r in results if r["success_3cm"])
    lo3, hi3 = wilson_interval(k3, len(results))
    by_position, by_object = {}, {}
    for r in results:
        by_position.setdefault(position_key(r["position"]), []).append(r)
        by_object.setdefault(r["object"], []).append(r)
    failures, outcomes = {}, {}
    for r in results:
        outcomes[r["code_name"]] = outcomes.get(r["code_name"], 0) + 1
        if not r["success"]:
            name = (r["code_name"] if r["code_name"] != CODE_NAMES[SUCCESS]
                    else "SUCCESS_NOT_LIFTED")
            failures[name] = failures.get(name, 0) + 1
    s = {
        "n_trials": overall["n"], "n_success": overall["successes"],
        "success_rate": overall["success_rate"],
        "success_rate_ci95": [overall["ci95_low"], overall["ci95_high"]],
        "success_rate_3cm": k3 / len(results) if results else None,
        "success_rate_3cm_ci95": [lo3, hi3],
        "by_position": {k: dict(_rate(v), x=v[0]["position"][0], y=v[0]["position"][1])
                        for k, v in sorted(by_position.items(),
                                           key=lambda kv: (kv[1][0]["position"][1],
                                                           kv[1][0]["position"][0]))},
        "by_object": {k: dict(_rate(v), **{"class": v[0]["class"]})
                      for k, v in by_object.items()},
        "failure_codes": failures,
        "outcome_codes": outcomes,
        "reported_vs_scored_disagreements": sum(
            1 for r in results if r["reported_success"] != r["success"]),
        "aborted_by_benchmark": sum(1 for r in results if r["aborted_by_benchmark"]),
        "mean_final_error_m": _mean(r["final_error"] for r in results),
        "median_final_error_m": _median(r["final_error"] for r in results),
        "mean_lift_height_m": _mean(r["lift_height"] for r in results),
        "median_min_hand_object_distance_m": _median(r.get("min_hand_object_distance")
                                                     for r in results),
        "mean_servo_time_s": _mean(r["servo_time"] for r in results),
        "mean_episode_time_s": _mean(r["episode_time"] for r in results),
        "median_episode_time_s": _median(r["episode_time"] for r in results),
        "trial_sim_time_s": sum(r["sim_time"] for r in results),
        "trial_wall_time_s": sum(r["wall_time"] for r in results),
    }
    groups = list(dict.fromkeys(r["group"] for r in results))
    if with_groups and len(groups) > 1:
        s["by_group"] = {g: summarize([r for r in results if r["group"] == g], False)
                         for g in groups}
    return s
