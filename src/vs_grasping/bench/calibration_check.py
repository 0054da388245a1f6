"""check_calibration: calibrate_arm_mount's estimates in a benchmark run against the injected truth.

    rosrun vs_grasping check_calibration OUT [--max-mm 3] [--max-deg 0.3] [--max-duration 90]

Reads OUT/results.json of a scenario with `calibrate: true` (config/scenarios/calibration.yaml):
each record carries the JSON of the calibration its stack ran (`calibration`) and the errors the
stack's model was given. The simulator runs the true robot, so the truth is known here (scoring,
not the stack, reads it). What the calibration measures is one transform, camera -> arm root;
for each stack it compares the estimated transform with the true one:

    true:      inv(true base_T_camera(pan)) @ true base_T_arm_root
    estimated: inv(believed base_T_camera(pan)) @ inv(T(estimate)) @ believed base_T_arm_root

(T(estimate): arm_mount_error_estimate as a transform, its convention in robot.arm_calibration
.mount_error; pan: the head pan the calibration ran at). A camera error folds into that one
transform, so it is checked the same way. Prints one JSON object: per stack the injected errors,
translation_mm and rotation_deg of the estimated transform's error, duration (s sim), poses
used and rejected, the grasps its corrected model made (successes / trials), and whether it
meets the limits; `all_within_limits`. Exit status 0 when every calibration meets them, 1 if
not, 2 when OUT has no calibrated records.
"""
import argparse
import json
import os
import sys

import numpy as np

from vs_grasping.robot.arm_calibration import matrix_from_pose6
from vs_grasping.robot.model import load_robot_urdf
from vs_grasping.robot.names import ARM_ROOT_FRAME, BASE_FRAME, CAMERA_OPTICAL_FRAME


def transform_error(a, b):
    """(translation m, rotation rad) of inv(a) @ b for 4x4 poses."""
    d = np.linalg.inv(a) @ b
    angle = np.arccos(np.clip((np.trace(d[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))
    return float(np.linalg.norm(d[:3, 3])), float(angle)


class TruthModel:
    """Camera -> arm root of the true robot and the estimate's, for models with given errors."""

    def __init__(self):
        from vs_grasping.planning.kinematics import ArmKinematics     # deferred: KDL
        from vs_grasping.robot.chain import fixed_transform
        self._kin, self._fixed, self._cache = ArmKinematics, fixed_transform, {}
        self.true = self._model((0.0,) * 6, (0.0,) * 6)

    def _model(self, arm_error, camera_error):
        key = (tuple(arm_error), tuple(camera_error))
        if key not in self._cache:
            urdf = load_robot_urdf(arm_mount_error=list(arm_error),
                                   camera_mount_error=list(camera_error))
            self._cache[key] = (self._fixed(urdf, BASE_FRAME, ARM_ROOT_FRAME),
                                self._kin(urdf, root=BASE_FRAME, tip=CAMERA_OPTICAL_FRAME))
        return self._cache[key]

    def camera_T_arm_root(self, pan, arm_error=(0.0,) * 6, camera_error=(0.0,) * 6,
                          estimate=None):
        """True (estimate None) or estimated camera -> arm root for a model with the errors."""
        base_T_root, camera_kin = self._model(arm_error, camera_error)
        base_T_camera = camera_kin.fk(np.array([pan]))
        if estimate is not None:
            base_T_root = np.linalg.inv(matrix_from_pose6(estimate)) @ base_T_root
        return np.linalg.inv(base_T_camera) @ base_T_root


def check(results, max_mm=3.0, max_deg=0.3, max_duration=90.0, model=None) -> dict:
    """The report (see the module docstring) of results.json's records."""
    model = model or TruthModel()
    stacks = {}
    for r in results:
        cal = r.get("calibration")
        if not cal:
            continue
        key = (cal.get("file", ""), json.dumps(cal.get("arm_mount_error_estimate")))
        s = stacks.setdefault(key, {"groups": set(), "calibration": cal,
                                                    "arm_mount_error": r["arm_mount_error"],
                                                    "camera_mount_error": r["camera_mount_error"],
                                                    "grasps": [0, 0]})
        s["groups"].add(r["group"])
        s["grasps"][0] += int(bool(r["success"]))
        s["grasps"][1] += 1
    out = []
    for s in stacks.values():
        cal = s["calibration"]
        row = {"groups": sorted(s["groups"]), "arm_mount_error": s["arm_mount_error"],
               "camera_mount_error": s["camera_mount_error"],
               "arm_mount_error_estimate": cal.get("arm_mount_error_estimate"),
               "duration_s": cal.get("duration"), "poses_used": cal.get("poses_used"),
               "poses_rejected": cal.get("poses_rejected"),
               "residual_mm_median": cal.get("residual_mm_median"),
               "grasps": "%d/%d" % tuple(s["grasps"])}
        if cal.get("code") != 0 or cal.get("arm_mount_error_estimate") is None:
            row.update(within_limits=False, problem=cal.get("message", "no estimate"))
        else:
            pan = cal["head_pan"]
            truth = model.camera_T_arm_root(pan)
            est = model.camera_T_arm_root(pan, s["arm_mount_error"], s["camera_mount_error"],
                                          cal["arm_mount_error_estimate"])
            t, a = transform_error(truth, est)
            row.update(translation_mm=round(1e3 * t, 3), rotation_deg=round(np.degrees(a), 4))
            row["within_limits"] = bool(1e3 * t <= max_mm and np.degrees(a) <= max_deg and
                                        (row["duration_s"] or 1e9) <= max_duration)
        out.append(row)
    return {"limits": {"translation_mm": max_mm, "rotation_deg": max_deg,
                       "duration_s": max_duration},
            "calibrations": out, "n": len(out),
            "all_within_limits": bool(out) and all(r["within_limits"] for r in out)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="check_calibration", description=__doc__.split("\n")[0])
    ap.add_argument("out", help="a benchmark output folder (its results.json)")
    ap.add_argument("--max-mm", type=float, default=3.0)
    ap.add_argument("--max-deg", type=float, default=0.3)
    ap.add_argument("--max-duration", type=float, default=90.0, help="s of sim time")
    args = ap.parse_args(argv)
    path = os.path.join(args.out, "results.json")
    try:
        with open(path) as f:
            results = json.load(f)["trials"]
    except (OSError, ValueError, KeyError) as e:
        sys.stderr.write("check_calibration: %s: %s\n" % (path, e))
        return 2
    report = check(results, args.max_mm, args.max_deg, args.max_duration)
    print(json.dumps(report, indent=1))
    if not report["n"]:
        sys.stderr.write("check_calibration: no record in %s has a calibration\n" % path)
        return 2
    return 0 if report["all_within_limits"] else 1
