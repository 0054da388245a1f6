"""The arm's simple motions (planning/arm_motion.py) and their time-optimal timing
(robot/trajectory.py JointTrajectory.time_optimal, TOPP-RA): within the joint speed and
acceleration limits, faster than the cubic / slowed-down timing, straight in Cartesian space."""
import numpy as np
import pytest

from vs_grasping.planning.arm_motion import joint_move, straight_line
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot.names import BASE_FRAME, END_EFFECTOR_FRAME
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.robot.trajectory import JointTrajectory

POSES = load_named_poses()
SPEED = 0.95            # grasp.yaml's arm_speed_fraction
ACCEL_TIME = 0.25       # s to full speed (KinovaManipulation's default accel_time)


@pytest.fixture(scope="module")
def arm(urdf):
    return ArmKinematics(urdf, root=BASE_FRAME, tip=END_EFFECTOR_FRAME)


def limits(traj, n=2000):
    """Peak |velocity| (rad/s) and |acceleration| (rad/s^2, finite differences) per joint of
    the trajectory as the driver interpolates it (cubic Hermite between the points)."""
    t = np.linspace(0.0, traj.duration, n)
    q, v = zip(*(traj.sample(x) for x in t))
    v = np.array(v)
    return np.max(np.abs(v), axis=0), np.max(np.abs(np.diff(v, axis=0)) / (t[1] - t[0]), axis=0)


def test_time_optimal_point_to_point_keeps_the_limits_and_beats_the_cubic():
    vmax = np.radians([36, 36, 36, 48, 48, 48]) * SPEED
    amax = vmax / ACCEL_TIME
    q0, q1 = np.zeros(6), np.array([1.2, -0.6, 0.8, 1.5, -2.0, 0.4])
    traj = JointTrajectory.time_optimal([q0, q1], vmax, amax)
    cubic = JointTrajectory.linear(q0, q1, vmax)
    np.testing.assert_allclose(traj.positions[0], q0)
    np.testing.assert_allclose(traj.positions[-1], q1)
    assert np.all(traj.velocities[0] == 0) and np.all(traj.velocities[-1] == 0)
    v, a = limits(traj)
    assert np.all(v <= vmax * 1.02), v / vmax
    assert np.all(a <= amax * 1.1), a / amax
    # the bang-coast-bang profile of the slowest joint: d / v + v / a (the cubic: 1.5 d / v)
    slowest = np.max(np.abs(q1 - q0) / vmax) + ACCEL_TIME
    assert traj.duration == pytest.approx(slowest, rel=0.02)
    assert traj.duration < 0.85 * cubic.duration
    # the path is the straight segment in joint space
    for x in np.linspace(0, traj.duration, 17):
        q = traj.sample(x)[0]
        s = np.dot(q - q0, q1 - q0) / np.dot(q1 - q0, q1 - q0)
        assert np.max(np.abs(q - (q0 + s * (q1 - q0)))) < 1e-3


def test_joint_move_takes_the_short_way_and_is_time_optimal_given_an_acceleration(arm):
    vmax = arm.max_velocity * SPEED
    q0 = np.array(POSES["ready"], float)
    goal = np.array(POSES["resting"], float)
    slow, why = joint_move(arm, q0, goal, vmax)
    fast, why2 = joint_move(arm, q0, goal, vmax, vmax / ACCEL_TIME)
    assert slow is not None and fast is not None, (why, why2)
    np.testing.assert_allclose(fast.goal, slow.goal, atol=1e-9)
    assert fast.duration < slow.duration
    v, _ = limits(fast)
    assert np.all(v <= vmax * 1.02)


@pytest.mark.parametrize("offset", [[0.0, 0.0, 0.06], [0.10, 0.0, 0.0]])
def test_straight_line_timed_optimally_stays_straight_and_keeps_the_limits(arm, offset):
    """The verification lift (6 cm) and a retreat (10 cm). The old timing (IK points spaced at
    the limiting joint's speed, slowed by 1.5) starts and stops at once (15-27 rad/s^2 at the
    ends); with a bounded acceleration the short lift takes about as long, the retreat less."""
    q0 = np.array(POSES["ready"], float)
    vmax = arm.max_velocity * SPEED
    offset = np.array(offset)
    slow, why = straight_line(arm, q0, offset, vmax)
    fast, why2 = straight_line(arm, q0, offset, vmax, max_acceleration=vmax / ACCEL_TIME)
    assert slow is not None and fast is not None, (why, why2)
    assert fast.duration < (1.25 if offset[2] else 0.95) * slow.duration, \
        (fast.duration, slow.duration)
    start = arm.fk(q0)[:3, 3]
    for x in np.linspace(0.0, fast.duration, 25):
        p = arm.fk(fast.sample(x)[0])[:3, 3] - start
        off_line = np.linalg.norm(p - np.dot(p, offset) / np.dot(offset, offset) * offset)
        assert off_line < 0.001, "%.2f mm off the line at %.2f s" % (1000 * off_line, x)
    np.testing.assert_allclose(arm.fk(fast.goal)[:3, 3], start + offset, atol=1e-4)
    v, a = limits(fast)
    assert np.all(v <= vmax * 1.02)
    assert np.all(a <= vmax / ACCEL_TIME * 1.5), a / (vmax / ACCEL_TIME)
