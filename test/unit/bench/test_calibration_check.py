"""check_calibration against the truth: a perfect estimate is exact, a known extra error in the
estimate shows up as that error, camera errors fold into the one transform."""
import json

import numpy as np
import pytest

from vs_grasping.bench.calibration_check import TruthModel, check, main, transform_error
from vs_grasping.robot import arm_calibration as cal
from vs_grasping.robot.chain import fixed_transform
from vs_grasping.robot.model import load_robot_urdf
from vs_grasping.robot.names import ARM_ROOT_FRAME, BASE_FRAME, CAMERA_OPTICAL_FRAME
from vs_grasping.planning.kinematics import ArmKinematics

MODEL = TruthModel()
PAN = -0.6


def perfect_estimate(arm_error, camera_error, extra=np.eye(4)):
    """What calibrate_arm_mount finds with perfect data (mount_error of the believed model),
    the measured camera -> arm root spoiled by `extra` (applied in the camera frame)."""
    true = load_robot_urdf()
    believed = load_robot_urdf(arm_mount_error=arm_error, camera_mount_error=camera_error)
    cam = lambda u: ArmKinematics(u, root=BASE_FRAME, tip=CAMERA_OPTICAL_FRAME).fk(
        np.array([PAN]))
    camera_T_root = np.linalg.inv(cam(true)) @ fixed_transform(true, BASE_FRAME, ARM_ROOT_FRAME)
    return list(cal.mount_error(fixed_transform(believed, BASE_FRAME, ARM_ROOT_FRAME),
                                cam(believed), extra @ camera_T_root))


def record(group, arm_error, camera_error, estimate, success=True, duration=60.0, file="a"):
    return {"group": group, "success": success, "arm_mount_error": arm_error,
            "camera_mount_error": camera_error,
            "calibration": {"code": 0, "message": "ok", "head_pan": PAN, "file": file,
                            "arm_mount_error_estimate": estimate, "duration": duration,
                            "poses_used": 12, "poses_rejected": [], "residual_mm_median": 0.2}}


@pytest.mark.parametrize("arm, camera", [([0, -0.08, 0, 0, 0, 0], [0] * 6),
                                         ([0.05, -0.04, 0.03, 0.05, -0.03, 0.1], [0] * 6),
                                         ([0] * 6, [0, 0, 0, 0, 0.0524, 0]),
                                         ([0] * 6, [0, 0.02, 0, 0, 0, 0])])
def test_a_perfect_estimate_is_exact_and_an_error_in_it_is_measured(arm, camera):
    exact = check([record("g", arm, camera, perfect_estimate(arm, camera))], model=MODEL)
    row = exact["calibrations"][0]
    assert row["translation_mm"] < 1e-3 and row["rotation_deg"] < 1e-4
    assert exact["all_within_limits"] and row["grasps"] == "1/1"
    off = np.eye(4)
    off[:3, :3] = cal.Rotation.from_euler("z", 0.5, degrees=True).as_matrix()
    off[:3, 3] = [0.0, 0.0, 0.005]                        # 5 mm, 0.5 deg in the camera frame
    row = check([record("g", arm, camera, perfect_estimate(arm, camera, off))],
                model=MODEL)["calibrations"][0]
    assert row["rotation_deg"] == pytest.approx(0.5, abs=1e-3)
    true = MODEL.camera_T_arm_root(PAN)
    t, a = transform_error(true, off @ true)        # the rotation also swings the arm root
    assert row["translation_mm"] == pytest.approx(1e3 * t, abs=1e-3) and t > 0.003
    assert not row["within_limits"]                       # 0.5 deg > 0.3 deg


def test_stacks_group_their_grasps_and_limits_apply(tmp_path, capsys):
    arm = [0, -0.08, 0, 0, 0, 0]
    est = perfect_estimate(arm, [0] * 6)
    rows = [record("a", arm, [0] * 6, est), record("b", arm, [0] * 6, est, success=False),
            record("c", [0] * 6, [0] * 6, est, duration=120.0, file="b"),
            {"group": "plain", "success": True, "calibration": None}]
    rep = check(rows, model=MODEL)
    assert rep["n"] == 2
    first, second = rep["calibrations"]
    assert first["groups"] == ["a", "b"] and first["grasps"] == "1/2" and first["within_limits"]
    assert not second["within_limits"]                   # 120 s and an 80 mm wrong estimate
    assert second["translation_mm"] > 70
    (tmp_path / "results.json").write_text(json.dumps({"trials": rows}))
    assert main([str(tmp_path)]) == 1
    assert json.loads(capsys.readouterr().out)["n"] == 2
    (tmp_path / "results.json").write_text(json.dumps({"trials": rows[:2]}))
    assert main([str(tmp_path)]) == 0
    (tmp_path / "results.json").write_text(json.dumps({"trials": rows[3:]}))
    assert main([str(tmp_path)]) == 2
    assert main([str(tmp_path / "missing")]) == 2
