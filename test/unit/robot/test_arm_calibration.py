"""Arm-to-camera calibration solver (robot/arm_calibration.py, no ROS master): synthetic pose
sets with a known transform, noise and outlier poses, degenerate and short sets, and the robot's
own model: an arm mount believed 8 cm off, and a camera pitched 3 degrees, recovered from tag
observations at joint angles around the ready pose."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot import arm_calibration as cal
from vs_grasping.robot.chain import fixed_transform
from vs_grasping.robot.model import load_robot_urdf
from vs_grasping.robot.names import ARM_ROOT_FRAME, BASE_FRAME, CAMERA_OPTICAL_FRAME, WRIST_TAG_LINKS
from vs_grasping.robot.poses import load_named_poses

TAG_NOISE_M, TAG_NOISE_RAD = 0.0002, math.radians(0.05)   # about the tracker's


def random_transform(rng, angle, reach):
    return cal.transform(Rotation.random(random_state=rng).as_rotvec() * angle / math.pi,
                         rng.uniform(-reach, reach, 3))


def noisy(rng, t):
    """t with the tracker's noise: rotated and moved a little."""
    out = t.copy()
    out[:3, :3] = Rotation.from_rotvec(rng.normal(0, TAG_NOISE_RAD, 3)).as_matrix() @ t[:3, :3]
    out[:3, 3] += rng.normal(0, TAG_NOISE_M, 3)
    return out


def errors(a, b):
    """(mm, deg) between two transforms."""
    rel = a[:3, :3].T @ b[:3, :3]
    return (1000 * np.linalg.norm(a[:3, 3] - b[:3, 3]),
            math.degrees(np.linalg.norm(Rotation.from_matrix(rel).as_rotvec())))


def synthetic(rng, n=15):
    x = random_transform(rng, 1.0, 0.5)
    y = random_transform(rng, 0.5, 0.05)
    arm = [random_transform(rng, 1.2, 0.3) for _ in range(n)]
    obs = [noisy(rng, x @ a @ y) for a in arm]
    return x, y, arm, obs


def test_a_known_transform_is_recovered_and_outlier_poses_rejected():
    rng = np.random.default_rng(3)
    x, y, arm, obs = synthetic(rng)
    bad = (4, 11)
    for i in bad:        # a stale measurement, a flipped tag pose
        obs[i] = cal.transform([0.0, 0.0, 0.0], [0.03, -0.02, 0.01]) @ obs[i]
    res = cal.solve_arm_calibration(arm, obs)
    assert res.success, res.message
    assert sorted(res.rejected) == list(bad), res.message
    mm, deg = errors(res.camera_T_arm_root, x)
    assert mm < 1.0 and deg < 0.1, (mm, deg)
    mm, deg = errors(res.tag_link_T_tag, y)
    assert mm < 1.0 and deg < 0.1, (mm, deg)
    assert np.median(res.residual_mm) < 0.5 and len(res.residual_mm) == len(arm) - len(bad)


def test_different_pose_sets_agree():
    rng = np.random.default_rng(7)
    x = random_transform(rng, 1.0, 0.5)
    y = random_transform(rng, 0.5, 0.05)
    estimates = []
    for _ in range(5):
        arm = [random_transform(rng, 1.2, 0.3) for _ in range(12)]
        res = cal.solve_arm_calibration(arm, [noisy(rng, x @ a @ y) for a in arm])
        assert res.success, res.message
        estimates.append(res.camera_T_arm_root)
    for e in estimates[1:]:
        mm, deg = errors(e, estimates[0])
        assert mm < 2.0 and deg < 0.2, (mm, deg)


def test_degenerate_short_and_malformed_pose_sets_are_refused():
    rng = np.random.default_rng(1)
    x, y, arm, obs = synthetic(rng)
    one_axis = [cal.transform([0.0, 0.0, 0.1 * i], [0.1 * i, 0.0, 0.0]) for i in range(10)]
    res = cal.solve_arm_calibration(one_axis, [x @ a @ y for a in one_axis])
    assert res.code == cal.DEGENERATE and "not observable" in res.message
    res = cal.solve_arm_calibration(arm[:4], obs[:4])
    assert res.code == cal.NOT_ENOUGH_POSES and "at least 6" in res.message
    assert cal.solve_arm_calibration(arm, obs[:-1]).code == cal.INVALID_INPUT
    obs[2] = np.full((4, 4), np.nan)
    assert cal.solve_arm_calibration(arm, obs).code == cal.INVALID_INPUT
    with pytest.raises(ValueError, match="min_poses"):
        cal.ArmCalibrationConfig(min_poses=2).validate()


def test_pose6_round_trip_uses_the_urdf_rpy():
    pose = [0.01, -0.08, 0.05, 0.1, -0.2, 0.3]
    t = cal.matrix_from_pose6(pose)
    r = Rotation.from_euler("z", 0.3).as_matrix() @ Rotation.from_euler("y", -0.2).as_matrix() \
        @ Rotation.from_euler("x", 0.1).as_matrix()
    np.testing.assert_allclose(t[:3, :3], r, atol=1e-12)
    np.testing.assert_allclose(cal.pose6_from_matrix(t), pose, atol=1e-12)


@pytest.mark.parametrize("arm_error, camera_error", [
    ("0 -0.08 0 0 0 0", "0 0 0 0 0 0"),            # the reference's 8 cm
    ("0.10 0 0.05 0 0 0.1745", "0 0 0 0 0 0"),     # 10 cm forward, 5 cm up, 10 deg yaw
    ("0 0 0 0 0 0", "0 0 0 0 0.0524 0"),           # the camera pitched 3 deg
])
def test_the_robot_models_mount_errors_are_recovered(arm_error, camera_error):
    """The simulator's robot is the true model; the stack believes `arm_error` in its arm mount
    (or the true camera is pitched while the stack believes it straight). Tag observations at
    15 joint configurations around 'ready' give camera_T_arm_root within 3 mm and 0.3 deg of the
    truth, and the arm-mount error that explains it."""
    true_urdf = load_robot_urdf(camera_mount_error=camera_error)
    believed = load_robot_urdf(arm_mount_error=arm_error)
    arm = ArmKinematics(true_urdf, root=ARM_ROOT_FRAME, tip=WRIST_TAG_LINKS[0])
    base_T_root = fixed_transform(true_urdf, BASE_FRAME, ARM_ROOT_FRAME)
    base_T_cam = ArmKinematics(true_urdf, root=BASE_FRAME, tip=CAMERA_OPTICAL_FRAME).fk(
        np.zeros(1))
    true_x = cal._inverse(base_T_cam) @ base_T_root
    rng = np.random.default_rng(5)
    ready = np.asarray(load_named_poses()["ready"], float)
    qs = [ready + rng.uniform(-0.5, 0.5, 6) for _ in range(15)]
    a = [arm.fk(q) for q in qs]
    obs = [noisy(rng, true_x @ t) for t in a]          # the tag's frame is the link's
    res = cal.solve_arm_calibration(a, obs)
    assert res.success, res.message
    mm, deg = errors(res.camera_T_arm_root, true_x)
    assert mm < 3.0 and deg < 0.3, (mm, deg, res.message)
    error = cal.mount_error(fixed_transform(believed, BASE_FRAME, ARM_ROOT_FRAME),
                            ArmKinematics(believed, root=BASE_FRAME,
                                          tip=CAMERA_OPTICAL_FRAME).fk(np.zeros(1)),
                            res.camera_T_arm_root)
    expected = [float(v) for v in arm_error.split()]
    if camera_error.split() == ["0"] * 6:
        np.testing.assert_allclose(error[:3], expected[:3], atol=0.003)
        np.testing.assert_allclose(error[3:], expected[3:], atol=math.radians(0.3))
    else:        # a camera error folds into the arm's: not zero
        assert np.linalg.norm(error[:3]) > 0.01
