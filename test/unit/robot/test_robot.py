"""robot/: the robot as data (names, finger mapping, chains, named poses, camera, trajectories)."""
import math

import numpy as np
import pytest

from vs_grasping.robot import names
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.chain import fixed_transform, urdf_to_chain
from vs_grasping.robot.fingers import (FINGER_MAX_CLOSURE, FINGER_TIP_RATIO, angle_to_closure,
                                       closure_to_angles)
from vs_grasping.robot.geometry import (matrix_to_position_quaternion,
                                        position_quaternion_to_matrix, rotation_angle)
from vs_grasping.robot.model import format_pose_error, load_robot_urdf
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.robot.trajectory import JointTrajectory


@pytest.fixture(scope="module")
def urdf():
    return load_robot_urdf()


def test_names_are_the_urdfs(urdf):
    for name in names.ARM_JOINTS + names.FINGER_JOINTS + names.FINGER_TIP_JOINTS + (names.HEAD_JOINT,):
        assert 'joint name="%s"' % name in urdf
    for link in (names.BASE_FRAME, names.ARM_ROOT_FRAME, names.HAND_FRAME, names.CAMERA_OPTICAL_FRAME,
                 names.END_EFFECTOR_FRAME) + names.WRIST_TAG_LINKS + names.FINGER_LINKS:
        assert 'link name="%s"' % link in urdf


def test_finger_mapping_round_trip_and_limits():
    proximal, tip = closure_to_angles([0.0, 50.0, 100.0])
    np.testing.assert_allclose(proximal, [0.0, FINGER_MAX_CLOSURE / 2, FINGER_MAX_CLOSURE])
    np.testing.assert_allclose(tip, FINGER_TIP_RATIO * proximal)
    np.testing.assert_allclose(angle_to_closure(proximal), [0.0, 50.0, 100.0])
    assert angle_to_closure(-0.1) == 0.0 and angle_to_closure(2.0) == 100.0


def test_chain_and_fixed_transforms(urdf):
    chain = urdf_to_chain(urdf, names.BASE_FRAME, names.HAND_FRAME)
    assert [j.name for j in chain.joints] == list(names.ARM_JOINTS)
    tag = fixed_transform(urdf, "j2s6s300_link_6", names.WRIST_TAG_LINKS[0], rigid=True)
    hand = fixed_transform(urdf, "j2s6s300_link_6", names.HAND_FRAME, rigid=True)
    assert 0.05 < np.linalg.norm(hand[:3, 3] - tag[:3, 3]) < 0.3   # the hand point near the tag
    with pytest.raises(ValueError, match="not rigid"):
        fixed_transform(urdf, names.BASE_FRAME, names.HAND_FRAME, rigid=True)
    with pytest.raises(ValueError, match="not in the URDF"):
        urdf_to_chain(urdf, names.BASE_FRAME, "no_such_link")


def test_believed_model_carries_the_mount_error(urdf):
    moved = load_robot_urdf(arm_mount_error="0.08 0 0 0 0 0")
    a = fixed_transform(urdf, names.BASE_FRAME, names.ARM_ROOT_FRAME)
    b = fixed_transform(moved, names.BASE_FRAME, names.ARM_ROOT_FRAME)
    np.testing.assert_allclose(b[:3, 3] - a[:3, 3], [0.08, 0, 0], atol=1e-9)
    with pytest.raises(ValueError, match="6 finite numbers"):
        format_pose_error("0 0 0", "arm_mount_error")


def test_named_poses():
    poses = load_named_poses()
    assert {"resting", "ready"} <= set(poses) and all(len(q) == 6 for q in poses.values())


def test_geometry_round_trip():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    m = position_quaternion_to_matrix([1, 2, 3], q)
    p, q2 = matrix_to_position_quaternion(m)
    np.testing.assert_allclose(p, [1, 2, 3])
    assert abs(abs(np.dot(q, q2)) - 1.0) < 1e-12
    assert abs(rotation_angle(m[:3, :3]) - 2 * math.acos(abs(q[3]))) < 1e-9


def test_camera_model_projects_and_scales():
    k = CameraIntrinsics()
    uv = k.project(np.array([[0.0, 0.0, 1.0], [0.1, -0.05, 0.5]]))
    np.testing.assert_allclose(uv[0], [k.cx, k.cy])
    np.testing.assert_allclose(uv[1], [k.cx + k.fx * 0.2, k.cy - k.fy * 0.1])
    half = k.scaled(320, 240)
    assert half.fx == pytest.approx(k.fx / 2) and half.matrix().shape == (3, 3)


def test_trajectory_sampling_and_limits():
    traj = JointTrajectory.linear(np.zeros(6), np.full(6, 0.5), max_velocity=np.full(6, 1.0))
    assert traj.duration == pytest.approx(0.75)             # 1.5 x the mean speed's duration
    q, v = traj.sample(traj.duration / 2)
    np.testing.assert_allclose(q, 0.25)
    assert np.all(v > 0)
    np.testing.assert_allclose(traj.sample(10.0)[0], 0.5)
    with pytest.raises(ValueError, match="speed limits"):
        JointTrajectory([0.0, 0.1], [np.zeros(6), np.ones(6)]).check_velocity(np.ones(6))
    with pytest.raises(ValueError, match="strictly increasing"):
        JointTrajectory([0.0, 0.0], [np.zeros(6), np.ones(6)])
