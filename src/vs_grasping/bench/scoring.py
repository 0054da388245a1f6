"""Benchmark scoring (ROS-free): ground truth -> trial record -> summary statistics.

Scoring is a motion-capture referee: the object's lift height is the highest rise of its centre
(the middle of its axis, so an object that tips over does not count as lifted) above its settled
height, from ground truth polled during the grasp; success when it exceeds `success_lift` (2 cm);
`success_3cm` is the ERL referee box's 3 cm criterion. The grasp stack's own verdict is kept as
`reported_success`; result codes are GraspObject's (srv/GraspObject.srv).

Clutter: a distractor is disturbed when, between its placement (settled) and the end of the
trial, its bottom centre moved more than DISTRACTOR_MOVED (3 cm), its axis tipped more than
DISTRACTOR_TIPPED (30 deg), or it was lifted more than `success_lift`. `success_raw` is the target
lifted; `success` (the benchmark's rate) is the target lifted AND no distractor disturbed.
`grasped` says which object was lifted: "target" (the requested class's object nearest to the
robot, what the stack must pick), "distractor" (`grasped_object` names it) or "none".
"""
import csv
import math
import statistics
from dataclasses import asdict
from typing import Iterable, Sequence, Tuple

from vs_grasping.atomic_file import atomic_write
from vs_grasping.bench.trial import Trial
from vs_grasping.sim.objects import OBJECTS
from vs_grasping.srv import GraspObjectResponse

# Result codes by value -> constant name, read from the generated service class.
CODE_NAMES = {getattr(GraspObjectResponse, name): name
              for name in dir(GraspObjectResponse) if name.isupper()}
SUCCESS = GraspObjectResponse.SUCCESS
ABORTED = GraspObjectResponse.ABORTED   # harness failures (stack died, timeout) use it too
ERL_LIFT = 0.03                        # m, the ERL referee box script's criterion
DISTRACTOR_MOVED = 0.03                # m, a distractor moved farther was pushed
DISTRACTOR_TIPPED = math.radians(30.0)  # rad, a distractor tipped farther was knocked over
Z95 = 1.959963984540054                # two-sided 95% normal quantile

# Result record keys required by DESIGN.md (more are added).
RESULT_KEYS = ("object", "class", "position", "yaw", "visual_feedback", "arm_mount_error",
               "success", "code", "lift_height", "final_error", "servo_time", "episode_time",
               "recoveries", "log")


def center_point(position, quaternion_xyzw, object_id) -> Tuple[float, float, float]:
    """Middle of the object's axis (m, in the ground truth's world frame: odom, the table's, =
    base_link at the robot's start pose) from the pose of its bottom-centre frame."""
    qx, qy, qz, qw = quaternion_xyzw
    axis = (2.0 * (qx * qz + qy * qw), 2.0 * (qy * qz - qx * qw), 1.0 - 2.0 * (qx * qx + qy * qy))
    half = OBJECTS[object_id].height / 2.0
    return tuple(float(p) + a * half for p, a in zip(position, axis))


def center_height(position, quaternion_xyzw, object_id) -> float:
    """Height (m, world z = base_link z: the base moves in the plane) of the middle of the
    object's axis, given the pose of its bottom-centre frame: tipping over lowers it, lifting
    raises it."""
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
    world = odom, the table's frame; base_link at the start pose), its centre's height (m)
    and the distance (m) from the true hand point (hand_tool) to its centre."""
    c = center_point(position, quaternion_xyzw, object_id)
    hand = math.sqrt(sum((h - ci) ** 2 for h, ci in zip(hand_position, c)))
    return (sim_time,) + tuple(float(p) for p in position) + (c[2], hand)


def time_to_lift(samples, threshold: float):
    """s of sim time from the first sample (the settled object, taken as the grasp request
    went out) to the first in which the object's centre rose MORE than `threshold` (m) above
    it; None if it never did."""
    for s in samples:
        if s[4] is not None and math.isfinite(s[4]) and s[4] - samples[0][4] > threshold:
            return s[0] - samples[0][0]
    return None


def ground_truth_measurements(samples, sim_start: float, lift_threshold: float = 0.02) -> dict:
    """The raw keys of one grasp that `make_result` reads, from its ground-truth samples (see
    ground_truth_sample; the first is the settled object, the lift is measured from it), the
    sim time (s) at which the trial's objects were first seen (before settling) and the rise
    (m) that counts as lifted for time_to_lift."""
    return {"lift_height": lift_height([s[4] for s in samples], samples[0][4]),
            "time_to_lift": time_to_lift(samples, lift_threshold),
            "sim_time": samples[-1][0] - sim_start,
            "n_ground_truth_samples": len(samples),
            "min_hand_object_distance": min(s[5] for s in samples),
            "final_position": list(samples[-1][1:4])}


def write_ground_truth_csv(path: str, samples: Sequence[Sequence[float]]):
    """ground_truth.csv of a trial: one row per sample (see ground_truth_sample), whole or not
    at all."""
    with atomic_write(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(["sim_time_s", "x_m", "y_m", "z_m", "centre_z_m", "hand_to_centre_m"])
        for row in samples:
            w.writerow(["%.4f" % row[0]] + ["%.5f" % v for v in row[1:]])


def axis_angle_between(q0, q1) -> float:
    """Angle (rad) between the vertical axes (body z) of two orientations (quaternions x y z w)."""
    def axis(q):
        qx, qy, qz, qw = q
        return (2.0 * (qx * qz + qy * qw), 2.0 * (qy * qz - qx * qw),
                1.0 - 2.0 * (qx * qx + qy * qy))
    a, b = axis(q0), axis(q1)
    dot = sum(x * y for x, y in zip(a, b)) / math.sqrt(sum(x * x for x in a) * sum(y * y for y in b))
    return math.acos(max(-1.0, min(1.0, dot)))


def distractor_motion(initial, final, lift=0.0, success_lift=0.02) -> dict:
    """How one distractor moved: initial / final poses [x, y, z, qx, qy, qz, qw] (bottom centre,
    m, world = odom); lift: its highest rise (m). Returns moved_m, tipped_deg, lift_m, disturbed."""
    moved = math.sqrt(sum((a - b) ** 2 for a, b in zip(initial[:3], final[:3])))
    tipped = axis_angle_between(initial[3:7], final[3:7])
    lift = float(lift or 0.0)
    return {"moved_m": moved, "tipped_deg": math.degrees(tipped), "lift_m": lift,
            "disturbed": bool(moved > DISTRACTOR_MOVED or tipped > DISTRACTOR_TIPPED
                              or lift > success_lift)}


def clutter_outcome(trial: Trial, raw: dict) -> dict:
    """distractor_disturbed, disturbed_distractors (body names), distractor_motion (one entry
    per distractor), grasped ("target", "distractor", "none"), grasped_object (body name or "")
    and lifted_objects of one trial, from the worker's raw object_names, distractors_initial,
    distractors_final and object_lifts (missing: nothing disturbed, grasp judged by the target's
    lift_height alone)."""
    names = list(raw.get("object_names") or [])
    lifts = dict(raw.get("object_lifts") or {})
    init, final = raw.get("distractors_initial"), raw.get("distractors_final")
    motion, disturbed = [], []
    if names and init is not None and final is not None:
        for name, d, p0, p1 in zip(names[1:], trial.distractors, init, final):
            m = dict(distractor_motion(p0, p1, lifts.get(name, 0.0), trial.success_lift),
                     name=name, object=d.object)
            motion.append(m)
            if m["disturbed"]:
                disturbed.append(name)
    target_name = names[0] if names else trial.object
    lifted = [n for n, h in sorted(lifts.items(), key=lambda kv: -kv[1])
              if is_lifted(h, trial.success_lift)]
    target_lift = _finite_or_none(raw.get("lift_height"))
    if target_name not in lifts and target_lift is not None \
            and is_lifted(target_lift, trial.success_lift):
        lifted.insert(0, target_name)
    if target_name in lifted:
        grasped, grasped_object = "target", target_name
    elif lifted:
        grasped, grasped_object = "distractor", lifted[0]
    else:
        grasped, grasped_object = "none", ""
    return {"distractor_disturbed": bool(disturbed), "disturbed_distractors": disturbed,
            "distractor_motion": motion, "grasped": grasped, "grasped_object": grasped_object,
            "lifted_objects": lifted}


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
    lift_height (m), time_to_lift (s sim), initial_position (m, world = odom = base_link at
    the start pose), sim_time and wall_time (s), log and plot (paths relative to DIR), worker,
    calibration (the stack's calibrate_arm_mount JSON or None). Success is decided here, from
    the lift alone."""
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
        "online_correction": trial.stack.online_correction,
        "base_motion": trial.stack.base_motion,
        "stopping_distance": trial.stack.stopping_distance,
        "table_height": trial.table_height, "table_size": list(trial.table_size),
        "success_raw": bool(scored and is_lifted(lift, trial.success_lift)),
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
        # s sim, request -> the target's centre success_lift above its settled height
        "time_to_lift": _finite_or_none(raw.get("time_to_lift")) if scored else None,
        "recoveries": int(g.get("recoveries", 0)),
        "recovery_log": list(g.get("recovery_log", [])),
        "log": raw.get("log", ""), "plot": raw.get("plot", ""),
        "ground_truth": raw.get("ground_truth", ""),
        "initial_position": raw.get("initial_position"),
        "min_hand_object_distance": _finite_or_none(raw.get("min_hand_object_distance")),
        "sim_time": _finite_or_none(raw.get("sim_time")) or 0.0,
        "wall_time": _finite_or_none(raw.get("wall_time")) or 0.0,
        "worker": raw.get("worker"),
        "calibration": raw.get("calibration"),   # calibrate_arm_mount's JSON (calibrate: true)
    }
    r.update(clutter_outcome(trial, raw) if scored else {
        "distractor_disturbed": False, "disturbed_distractors": [], "distractor_motion": [],
        "grasped": "none", "grasped_object": "", "lifted_objects": []})
    clean = not r["distractor_disturbed"]
    r["success"] = r["success_raw"] and clean
    r["success_3cm"] = bool(scored and is_lifted(lift, ERL_LIFT)) and clean
    return r


# ---------------------------------------------------------------------------------- summary
def _rate(results, key="success"):
    n, k = len(results), sum(1 for r in results if r.get(key, r["success"]))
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


def table_key(height) -> str:
    """'0.740' (m): the key of by_table_height."""
    return "%.3f" % height


def failure_entry(r: dict) -> dict:
    """One row of the summary's failure list (index, code_name, object, yaw rad, table height
    m and size [width, depth] m, grasped, disturbed distractors, message)."""
    code = r["code_name"]
    if code == CODE_NAMES[SUCCESS]:
        code = "SUCCESS_NOT_LIFTED" if not r.get("success_raw", r["success"]) else \
            "DISTRACTOR_DISTURBED"
    return {"index": r["index"], "code_name": code, "object": r["object"], "yaw": r["yaw"],
            "position": r["position"], "table_height": r.get("table_height"),
            "table_size": r.get("table_size"), "grasped": r.get("grasped", ""),
            "disturbed_distractors": r.get("disturbed_distractors", []),
            "message": r["message"]}


def summarize(results: Sequence[dict], with_groups: bool = True) -> dict:
    """Aggregate trial records (see make_result): rates with 95% Wilson intervals overall (the
    benchmark's `success`: target lifted and no distractor disturbed; and `success_raw`: target
    lifted), by position (keys 'x,y' m), by object, by table height (keys '0.740' m) and (when
    there are several) by group; disturbed-distractor and grasped-object counts; failure codes
    and the failure list; mean/median final error (m, trials with a finite one); mean servo and
    episode time (s)."""
    results = list(results)
    overall = _rate(results)
    raw_rate = _rate(results, "success_raw")
    by_table = {}
    for r in results:
        by_table.setdefault(table_key(r.get("table_height", 0.74)), []).append(r)
    grasped = {"target": 0, "distractor": 0, "none": 0}
    for r in results:
        g = r.get("grasped", "none")
        grasped[g] = grasped.get(g, 0) + 1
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
            name = failure_entry(r)["code_name"]
            failures[name] = failures.get(name, 0) + 1
    s = {
        "n_trials": overall["n"], "n_success": overall["successes"],
        "success_rate": overall["success_rate"],
        "success_rate_ci95": [overall["ci95_low"], overall["ci95_high"]],
        "success_rate_raw": raw_rate["success_rate"],
        "n_success_raw": raw_rate["successes"],
        "success_rate_raw_ci95": [raw_rate["ci95_low"], raw_rate["ci95_high"]],
        "n_with_distractors": sum(1 for r in results if r.get("distractors")),
        "n_distractor_disturbed": sum(1 for r in results if r.get("distractor_disturbed")),
        "grasped": grasped,
        "success_rate_3cm": k3 / len(results) if results else None,
        "success_rate_3cm_ci95": [lo3, hi3],
        "by_position": {k: dict(_rate(v), x=v[0]["position"][0], y=v[0]["position"][1])
                        for k, v in sorted(by_position.items(),
                                           key=lambda kv: (kv[1][0]["position"][1],
                                                           kv[1][0]["position"][0]))},
        "by_object": {k: dict(_rate(v), **{"class": v[0]["class"]})
                      for k, v in by_object.items()},
        "by_table_height": {k: dict(_rate(v), table_height=float(k),
                                    n_distractor_disturbed=sum(
                                        1 for r in v if r.get("distractor_disturbed")))
                            for k, v in sorted(by_table.items())},
        "failure_codes": failures,
        "failures": [failure_entry(r) for r in results if not r["success"]],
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
