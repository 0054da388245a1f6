"""Unit tests of vs_grasping.planning.kinematics and vs_grasping.robot.model (no ROS master).

Run: cd <repo> && . .venv/bin/activate && PYTHONPATH=src python -m pytest test/unit/planning/test_kinematics.py -q
The reference forward kinematics here is an independent numpy model written from the joint table
of the Kinova j2s6s300 (not from the URDF), so a wrong URDF conversion or model shows up.
"""
import math
import time

import numpy as np
import pytest

from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot.chain import urdf_to_chain
from vs_grasping.robot.geometry import rotation_angle
from vs_grasping.robot.model import load_robot_urdf

PI = math.pi
ARM_ROOT, ARM_EE = "j2s6s300_link_base", "j2s6s300_end_effector"
JOINTS = ["j2s6s300_joint_%d" % i for i in range(1, 7)]


# --- independent numpy model -------------------------------------------------------------------
def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_axis(axis, a):
    """Rodrigues: rotation by angle a about the unit vector axis."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx


def tf(xyz=(0, 0, 0), rot=np.eye(3)):
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, xyz
    return t


def origin(xyz, rpy):
    """URDF <origin>: translation, then fixed-axis roll-pitch-yaw = Rz(y) Ry(p) Rx(r)."""
    return tf(xyz, rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0]))


# Kinova j2s6s300 joint table (origin of each joint in its parent link; all rotate about local z).
KINOVA_TABLE = [((0, 0, 0.15675), (0, PI, 0)),
                ((0, 0.0016, -0.11875), (-PI / 2, 0, PI)),
                ((0, -0.410, 0), (0, PI, 0)),
                ((0, 0.2073, -0.0114), (-PI / 2, 0, PI)),
                ((0, 0, -0.10375), (PI / 2, 0, PI)),
                ((0, 0.10375, 0), (-PI / 2, 0, PI))]
KINOVA_EE = ((0, 0, -0.160), (PI, 0, PI / 2))
# Default arm mount of urdf/mbot_kinova.urdf.xacro (base_link -> j2s6s300_link_base).
ARM_MOUNT = ((0.06, -0.15, 0.76), (PI / 2, 0, 0))


def reference_frames(q):
    """Frames of link_1..link_6 and the end effector in j2s6s300_link_base (numpy only)."""
    t, frames = np.eye(4), []
    for (xyz, rpy), qi in zip(KINOVA_TABLE, q):
        t = t @ origin(xyz, rpy) @ tf(rot=rot_z(qi))
        frames.append(t)
    frames.append(t @ origin(*KINOVA_EE))
    return frames


def pose_close(a, b, tol=1e-9):
    return np.allclose(a, b, atol=tol, rtol=0)


# --- fixtures ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm(urdf):
    """The whole chain base_link -> hand_tool."""
    return ArmKinematics(urdf)


@pytest.fixture(scope="module")
def arm_only(urdf):
    return ArmKinematics(urdf, root=ARM_ROOT, tip=ARM_EE)


def random_qs(kin, n, seed, margin=0.05):
    rng = np.random.default_rng(seed)
    return [kin.random_q(rng, margin) for _ in range(n)]


# --- description --------------------------------------------------------------------------------
def test_joint_description(arm):
    assert arm.joint_names == tuple(JOINTS)
    assert arm.link_names[0] == "base_link" and arm.link_names[-1] == "hand_tool"
    assert list(arm.continuous) == [True, False, False, True, False, True]
    deg = PI / 180
    expected_lower = [-2 * PI, 47 * deg, 19 * deg, -2 * PI, 30 * deg, -2 * PI]
    expected_upper = [2 * PI, 313 * deg, 341 * deg, 2 * PI, 330 * deg, 2 * PI]
    np.testing.assert_allclose(arm.lower, expected_lower, atol=1e-9)
    np.testing.assert_allclose(arm.upper, expected_upper, atol=1e-9)
    np.testing.assert_allclose(arm.max_velocity, [36 * deg] * 3 + [48 * deg] * 3, atol=1e-9)


def test_within_limits(arm):
    mid = 0.5 * (arm.lower + arm.upper)
    assert arm.within_limits(mid)
    q = mid.copy()
    q[1] = arm.lower[1] + 0.01
    assert arm.within_limits(q) and not arm.within_limits(q, margin=0.02)
    q[1] = arm.lower[1] - 1e-6
    assert not arm.within_limits(q)
    with pytest.raises(ValueError):
        arm.within_limits(mid[:5])


# --- forward kinematics ------------------------------------------------------------------------
def test_fk_matches_independent_model(arm, arm_only):
    mount = origin(*ARM_MOUNT)
    for q in random_qs(arm, 20, seed=1) + [np.zeros(6), np.full(6, PI)]:
        ref = reference_frames(q)
        assert pose_close(arm_only.fk(q), ref[-1])
        assert pose_close(arm.fk(q), mount @ ref[-1])
        frames = arm.link_frames(q)
        for i in range(6):
            assert pose_close(frames["j2s6s300_link_%d" % (i + 1)], mount @ ref[i])
        assert pose_close(frames["hand_tool"], arm.fk(q))
        assert pose_close(arm.fk_frame(q, "j2s6s300_link_3"), mount @ ref[2])
        assert pose_close(arm.fk_frame(q, "base_link"), np.eye(4))


def test_fk_straight_arm_by_hand(arm_only):
    """j2 = j3 = j5 = pi stretches the arm along the j1 axis (z of link_base): the hand is
    the sum of the axial lengths above the root, offset sideways only by the two small link
    offsets (+0.0016 at j2, -0.0114 at j4, both along link_base y), pointing along +z."""
    t = arm_only.fk([0, PI, PI, 0, PI, 0])
    axial = 0.15675 + 0.11875 + 0.410 + 0.2073 + 0.10375 + 0.10375 + 0.160
    np.testing.assert_allclose(t[:3, 3], [0, 0.0016 - 0.0114, axial], atol=1e-9)
    np.testing.assert_allclose(t[:3, 2], [0, 0, 1], atol=1e-9)
    # turning j1 spins the hand about the axis and leaves the z height
    t1 = arm_only.fk([0.7, PI, PI, 0, PI, 0])
    assert abs(t1[2, 3] - axial) < 1e-9
    assert arm_only.manipulability([0, PI, PI, 0, PI, 0]) < 1e-9  # stretched = singular


def test_fk_frame_unknown_link(arm):
    with pytest.raises(ValueError, match="wrist_tag_0"):
        arm.fk_frame(np.zeros(6), "wrist_tag_0")


# --- Jacobian ----------------------------------------------------------------------------------
def numeric_jacobian(kin, q, h=1e-6):
    n = len(q)
    jac = np.zeros((6, n))
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = h
        tp, tm = kin.fk(q + dq), kin.fk(q - dq)
        jac[:3, i] = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
        w = tp[:3, :3] @ tm[:3, :3].T  # rotation over 2h, in root axes
        jac[3:, i] = np.array([w[2, 1] - w[1, 2], w[0, 2] - w[2, 0], w[1, 0] - w[0, 1]]) / (4 * h)
    return jac


def test_jacobian_matches_finite_differences(arm):
    for q in random_qs(arm, 20, seed=2):
        np.testing.assert_allclose(arm.jacobian(q), numeric_jacobian(arm, q), atol=1e-6)


def test_manipulability(arm):
    q = random_qs(arm, 1, seed=3)[0]
    j = arm.jacobian(q)
    assert arm.manipulability(q) == pytest.approx(math.sqrt(np.linalg.det(j @ j.T)))
    assert arm.manipulability(q) > 0


# --- URDF conversion on a synthetic chain with off-z axes and a prismatic joint ---------------
SYNTHETIC = """<robot name="t">
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <link name="lonely"/>
  <joint name="ja" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="1 1 0"/>
    <limit lower="-1" upper="1.5" velocity="2"/></joint>
  <joint name="jb" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0 0 0.5" rpy="0 0.5 0"/><axis xyz="0 2 0"/>
    <limit lower="0" upper="0.3" velocity="0.1"/></joint>
  <joint name="fixed_cd" type="fixed"><parent link="c"/><child link="d"/>
    <origin xyz="0.05 0 0" rpy="0 0 0.4"/></joint>
  <joint name="jc" type="continuous"><parent link="d"/><child link="e"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 0 -1"/></joint>
</robot>"""


def synthetic_fk(q):
    t = origin((0.1, 0.2, 0.3), (0.3, -0.2, 0.1)) @ tf(rot=rot_axis((1, 1, 0), q[0]))
    t = t @ origin((0, 0, 0.5), (0, 0.5, 0)) @ tf(xyz=(0, q[1], 0))
    t = t @ origin((0.05, 0, 0), (0, 0, 0.4))
    return t @ origin((0.2, 0, 0), (0, 0, 0)) @ tf(rot=rot_axis((0, 0, -1), q[2]))


def test_synthetic_chain_conversion():
    kin = ArmKinematics(SYNTHETIC, root="a", tip="e")
    assert kin.joint_names == ("ja", "jb", "jc")
    assert list(kin.continuous) == [False, False, True]
    np.testing.assert_allclose(kin.lower, [-1, 0, -2 * PI])
    np.testing.assert_allclose(kin.upper, [1.5, 0.3, 2 * PI])
    assert list(kin.max_velocity) == [2, 0.1, math.inf]
    for q in random_qs(kin, 10, seed=4, margin=0.0):
        assert pose_close(kin.fk(q), synthetic_fk(q))
        assert pose_close(kin.fk_frame(q, "d"), synthetic_fk(q) @ np.linalg.inv(
            origin((0.2, 0, 0), (0, 0, 0)) @ tf(rot=rot_axis((0, 0, -1), q[2]))))
        np.testing.assert_allclose(kin.jacobian(q), numeric_jacobian(kin, q), atol=1e-6)


def test_unconnected_links_raise_naming_the_link():
    with pytest.raises(ValueError, match="'lonely'"):
        urdf_to_chain(SYNTHETIC, "lonely", "e")
    with pytest.raises(ValueError, match="'nowhere'"):
        urdf_to_chain(SYNTHETIC, "a", "nowhere")
    with pytest.raises(ValueError, match="'c'"):
        urdf_to_chain(SYNTHETIC, "c", "b")  # reversed: c is below b


# --- inverse kinematics ------------------------------------------------------------------------
def test_ik_success_rate(arm):
    """>= 99 % of 500 reachable poses (FK of random joint sets, 0.05 rad inside the limits),
    from the default seed. time_budget=None keeps it deterministic (restarts bound it)."""
    qs = random_qs(arm, 500, seed=5)
    solved, times = 0, []
    for i, q in enumerate(qs):
        target = arm.fk(q)
        t0 = time.perf_counter()
        res = arm.ik(target, rng=i, time_budget=None)
        times.append(time.perf_counter() - t0)
        if not res.success:
            continue
        t = arm.fk(res.q)  # check independently of the solver's own report
        assert np.linalg.norm(t[:3, 3] - target[:3, 3]) <= 1e-4
        assert rotation_angle(t[:3, :3].T @ target[:3, :3]) <= 1e-3
        assert arm.within_limits(res.q)
        solved += 1
    print("\nIK full pose: %d/%d solved, mean %.2f ms, max %.2f ms per solve"
          % (solved, len(qs), 1e3 * np.mean(times), 1e3 * np.max(times)))
    assert solved / len(qs) >= 0.99


def test_ik_position_only(arm):
    qs = random_qs(arm, 50, seed=6)
    solved = 0
    for i, q in enumerate(qs):
        p = arm.fk(q)[:3, 3]
        res = arm.ik(p, position_only=True, rng=i, time_budget=None, limit_margin=0.02)
        if res.success:
            assert np.linalg.norm(arm.fk(res.q)[:3, 3] - p) <= 1e-4
            assert arm.within_limits(res.q, 0.02)
            solved += 1
    assert solved / len(qs) >= 0.98


def test_ik_keeps_the_turn_nearest_the_seed(arm):
    q = np.array([-1.0, 3.0, 2.5, 0.5, 2.0, 0.4])
    seed = q + np.array([2 * PI, 0.05, -0.05, 0.05, 0.05, -2 * PI])  # j1, j6 one turn away
    res = arm.ik(arm.fk(q), seed=seed, rng=0, time_budget=None, prefer="distance",
                 max_restarts=20)
    assert res.success
    np.testing.assert_allclose(res.q, q + [2 * PI, 0, 0, 0, 0, -2 * PI], atol=1e-3)


def test_ik_margin_and_limits(arm):
    # a pose reached with j2 just 0.02 rad inside its lower limit: a 0.1 rad margin must
    # keep every solution 0.1 rad inside, or fail
    q = np.array([0.3, arm.lower[1] + 0.02, 2.0, 0.5, 2.5, 0.2])
    res = arm.ik(arm.fk(q), limit_margin=0.1, rng=0, time_budget=None, max_restarts=30)
    assert (not res.success) or arm.within_limits(res.q, 0.1)


def test_ik_unreachable_fails_fast(arm):
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.8]
    res = arm.ik(far)
    assert not res.success and "unreachable" in res.message
    assert res.restarts == 0          # refused by the reach bound, no search
    # inside the reach sphere but out of the arm's reach (1.05 m from the j1 axis, which points
    # along -y of base_link; the arm spans 0.985 m from the shoulder, 0.119 m along that axis):
    # the time budget stops the search
    near = arm.link_frames(np.zeros(6))["j2s6s300_link_1"][:3, 3] + [1.05, 0.0, 0.0]
    t0 = time.process_time()    # this process's CPU time: other jobs on the machine do not count
    res = arm.ik(near, position_only=True, time_budget=0.02, rng=0)
    assert time.process_time() - t0 < 0.2
    assert not res.success and res.message and res.position_error > 1e-3


def test_ik_bad_input(arm):
    with pytest.raises(ValueError):
        arm.ik(np.zeros(3))  # a 3-vector needs position_only
    with pytest.raises(ValueError):
        arm.ik(np.eye(4), limit_margin=4.0)


# --- robot model: mount errors -----------------------------------------------------------------
def test_arm_mount_error_moves_the_arm_root(arm):
    err = (0.01, -0.08, 0.02, 0.03, -0.02, 0.1)
    believed = ArmKinematics(load_robot_urdf(arm_mount_error=" ".join(map(str, err))))
    offset = origin(err[:3], err[3:])  # applied in base_link axes before the arm mount
    for q in random_qs(arm, 5, seed=7):
        assert pose_close(believed.fk(q), offset @ arm.fk(q))
    # a pure translation error shifts every pose by exactly that vector
    shifted = ArmKinematics(load_robot_urdf(arm_mount_error=[0, -0.08, 0, 0, 0, 0]))
    q = random_qs(arm, 1, seed=8)[0]
    np.testing.assert_allclose(shifted.fk(q)[:3, 3] - arm.fk(q)[:3, 3], [0, -0.08, 0], atol=1e-12)
    np.testing.assert_allclose(shifted.fk(q)[:3, :3], arm.fk(q)[:3, :3], atol=1e-12)


def test_camera_mount_error_moves_the_camera(urdf, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)  # must not be needed
    true_cam = ArmKinematics(urdf, root="head_pan_link", tip="camera_rgb_optical_frame")
    err = (0.0, 0.01, -0.02, 0.0, 0.05, 0.0)
    cam = ArmKinematics(load_robot_urdf(camera_mount_error=err), root="head_pan_link",
                        tip="camera_rgb_optical_frame")
    assert cam.n_joints == 0
    assert pose_close(cam.fk([]), origin(err[:3], err[3:]) @ true_cam.fk([]))


def test_bad_mount_error_is_rejected():
    with pytest.raises(ValueError, match="arm_mount_error"):
        load_robot_urdf(arm_mount_error="0 0 0")
    with pytest.raises(ValueError, match="camera_mount_error"):
        load_robot_urdf(camera_mount_error="0 0 0 0 0 x")
