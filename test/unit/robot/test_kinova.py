"""robot.kinova (ROS-free): kinova-ros's units and names, the adapter's velocity watchdog and
trajectory tracking, the fake driver's DSP command buffer, and both nodes' parameters."""
import math

import numpy as np
import pytest

from vs_grasping.params import fill_dataclass
from vs_grasping.robot.fingers import FINGER_MAX_CLOSURE, FINGER_TIP_RATIO
from vs_grasping.robot.kinova import (
    DSP_PERIOD, DspCommandBuffer, FakeKinovaDriverParams, JointStateData, KinovaAdapterParams,
    TrajectoryTracker, VelocityStream, closure_to_counts, counts_to_closure,
    counts_to_driver_angle, deg_to_rad, driver_angle_to_counts, driver_names, driver_to_stack_state,
    from_kinova_joints, merge_states, rad_to_deg, select_joints, stack_to_driver_state,
    to_kinova_joints, trajectory_for_arm, velocity_command)
from vs_grasping.robot.names import ARM_JOINTS, FINGER_JOINTS, FINGER_TIP_JOINTS
from vs_grasping.robot.trajectory import JointTrajectory

MAX_V = np.radians([36.0] * 3 + [48.0] * 3)


# ----------------------------------------------------------------------------- units
def test_ten_degrees_per_second_is_0_1745_rad_per_second_and_back():
    assert deg_to_rad(10.0) == pytest.approx(0.174533, abs=1e-6)
    assert rad_to_deg(math.pi / 2) == pytest.approx(90.0)
    v = np.array([0.1, -0.2, 0.3, 0.0, 1.0, -1.5])
    np.testing.assert_allclose(deg_to_rad(rad_to_deg(v)), v)


def test_finger_closure_0_100_is_0_6800_counts_and_80_degrees():
    np.testing.assert_allclose(closure_to_counts([0, 50, 100]), [0, 3400, 6800])
    np.testing.assert_allclose(counts_to_closure([0, 3400, 6800, 7000, -5]), [0, 50, 100, 100, 0])
    assert math.degrees(counts_to_driver_angle(6800)) == pytest.approx(80.0)
    assert driver_angle_to_counts(math.radians(40.0)) == pytest.approx(3400.0)


def test_kinova_joint_fields_carry_six_values_and_a_zero_joint7():
    fields = to_kinova_joints([1, 2, 3, 4, 5, 6])
    assert fields == {"joint1": 1.0, "joint2": 2.0, "joint3": 3.0, "joint4": 4.0,
                      "joint5": 5.0, "joint6": 6.0, "joint7": 0.0}

    class Msg:
        pass
    m = Msg()
    for k, v in fields.items():
        setattr(m, k, v)
    np.testing.assert_allclose(from_kinova_joints(m), [1, 2, 3, 4, 5, 6])
    with pytest.raises(ValueError, match="expected 6"):
        to_kinova_joints([1, 2, 3])


# ----------------------------------------------------------------------------- names
@pytest.mark.parametrize("prefix", ["j2s6s300_", "j2n6s300_"])
def test_driver_names_follow_the_robot_prefix(prefix):
    n = driver_names(prefix)
    assert n.arm == tuple("%sjoint_%d" % (prefix, i) for i in range(1, 7))
    assert n.fingers == tuple("%sjoint_finger_%d" % (prefix, i) for i in range(1, 4))
    assert n.finger_tips[-1] == prefix + "joint_finger_tip_3"
    assert n.driver_namespace == "/%sdriver" % prefix
    assert len(n.all) == 12


@pytest.mark.parametrize("bad, why", [("j2s6s300", "robot type followed by"),
                                      ("", "robot type followed by"),
                                      ("kinova_", "robot type followed by"),
                                      ("j2s7s300_", "7-DoF with 3 fingers"),
                                      ("m1n6s200_", "6-DoF with 2 fingers")])
def test_prefixes_the_stack_cannot_drive_are_refused_by_name(bad, why):
    with pytest.raises(ValueError, match=why):
        driver_names(bad)


# ----------------------------------------------------------------------------- joint states
def sim_state(q, closure):
    proximal = np.asarray(closure, float) / 100.0 * FINGER_MAX_CLOSURE
    return JointStateData(list(ARM_JOINTS) + list(FINGER_JOINTS) + list(FINGER_TIP_JOINTS)
                          + ["head_pan_joint"],
                          list(q) + proximal.tolist() + (FINGER_TIP_RATIO * proximal).tolist() + [0.3],
                          [0.1] * 6 + [0.0] * 7, [1.0] * 6 + [0.0] * 7)


@pytest.mark.parametrize("prefix", ["j2s6s300_", "j2n6s300_"])
def test_joint_states_cross_both_ways_with_the_driver_finger_convention(prefix):
    names = driver_names(prefix)
    q = [5.05, 1.54, 5.69, 0.19, 2.23, 2.82]
    driver = stack_to_driver_state(sim_state(q, [100, 50, 0]), names)
    assert driver.name == list(names.all)
    np.testing.assert_allclose(driver.position[:6], q)
    # fingers as kinova-ros reports them: counts x 80/6800 deg, tips 0
    np.testing.assert_allclose(np.degrees(driver.position[6:9]), [80.0, 40.0, 0.0], atol=1e-9)
    assert driver.position[9:] == [0.0] * 3 and driver.velocity[6:] == [0.0] * 6
    stack = driver_to_stack_state(driver, names)
    assert stack.name == list(ARM_JOINTS) + list(FINGER_JOINTS) + list(FINGER_TIP_JOINTS)
    np.testing.assert_allclose(stack.position[:6], q)
    np.testing.assert_allclose(stack.position[6:9], [FINGER_MAX_CLOSURE, FINGER_MAX_CLOSURE / 2, 0])
    np.testing.assert_allclose(stack.position[9:], FINGER_TIP_RATIO * np.array(stack.position[6:9]))
    assert stack.velocity[:6] == [0.1] * 6 and stack.effort[:6] == [1.0] * 6


def test_a_driver_state_without_the_arm_is_no_stack_state():
    names = driver_names("j2s6s300_")
    assert driver_to_stack_state(JointStateData(["j2n6s300_joint_1"], [0.0]), names) is None
    only_arm = JointStateData(list(names.arm), [0.0] * 6)
    assert driver_to_stack_state(only_arm, names).name == list(ARM_JOINTS)


def test_head_joints_are_selected_and_merged_into_the_arm_state():
    head = select_joints(sim_state([0] * 6, [0] * 3), ["head_pan_joint"])
    assert head.name == ["head_pan_joint"] and head.position == [0.3]
    assert select_joints(head, ["nope"]) is None
    arm = JointStateData(list(ARM_JOINTS), [0.0] * 6, [0.0] * 6, [])
    merged = merge_states(arm, head)
    assert merged.name[-1] == "head_pan_joint" and merged.position[-1] == 0.3
    assert len(merged.velocity) == 7 and len(merged.effort) == 7
    assert merge_states(arm, None) is arm and merge_states(merged, head).name == merged.name


# ----------------------------------------------------------------------------- velocity
def test_velocity_commands_are_reordered_validated_and_scaled_as_a_whole():
    names = list(reversed(ARM_JOINTS))
    v = velocity_command(names, [1.2, 0, 0, 0, 0, 0.1], MAX_V)
    # joint 6 got 1.2 rad/s > 48 deg/s: both scaled by the same factor
    assert v[5] == pytest.approx(MAX_V[5]) and v[0] / v[5] == pytest.approx(0.1 / 1.2)
    np.testing.assert_allclose(velocity_command([], [0.1] * 6, MAX_V), [0.1] * 6)
    with pytest.raises(ValueError, match="six arm joints"):
        velocity_command(["a"] * 6, [0] * 6, MAX_V)
    with pytest.raises(ValueError, match="expected 6"):
        velocity_command([], [0] * 5, MAX_V)
    with pytest.raises(ValueError, match="finite"):
        velocity_command([], [0, 0, math.nan, 0, 0, 0], MAX_V)


def test_velocity_stream_stops_the_arm_after_the_watchdog_then_goes_quiet():
    s = VelocityStream(timeout=0.1, stop_cycles=2)
    assert s.command(0.0) is None                       # nothing ever commanded: nothing sent
    s.set([0.1] * 6, now=1.0)
    np.testing.assert_allclose(s.command(1.05), [0.1] * 6)
    np.testing.assert_allclose(s.command(1.09), [0.1] * 6)
    np.testing.assert_allclose(s.command(1.11), [0.0] * 6)   # stale: zeros ...
    np.testing.assert_allclose(s.command(1.12), [0.0] * 6)
    assert s.command(1.13) is None                      # ... then quiet
    s.set([0.2] * 6, now=2.0)
    s.clear()
    np.testing.assert_allclose(s.command(2.0), [0.0] * 6)    # cleared: stopped at once


# ----------------------------------------------------------------------------- trajectories
def run_tracker(tracker, q0, block=None, dt=DSP_PERIOD, limit=20.0):
    """Kinematic arm following the streamed velocities; block: joint index that cannot move."""
    q, t = np.array(q0, float), 0.0
    while t < limit:
        s = tracker.step(t, q)
        if s.outcome:
            return s, q
        v = s.velocity.copy()
        if block is not None:
            v[block] = 0.0
        assert np.all(np.abs(v) <= MAX_V + 1e-9)
        q += v * dt
        t += dt
    raise AssertionError("tracker never ended")


def test_a_streamed_trajectory_reaches_its_goal_within_tolerance():
    q0 = np.array([5.05, 1.54, 5.69, 0.19, 2.23, 2.82])
    q1 = q0 + [0.4, -0.3, 0.2, 0.5, -0.2, 0.6]
    traj = JointTrajectory.linear(q0, q1, MAX_V * 0.5)
    tracker = TrajectoryTracker(traj, 0.0, gain=2.0, max_velocity=MAX_V, goal_tolerance=0.0175,
                                settle=1.0, path_tolerance=0.25)
    step, q = run_tracker(tracker, q0)
    assert step.outcome == "succeeded", step.message
    assert np.max(np.abs(q - q1)) <= 0.0175 and step.final_error <= 0.0175
    np.testing.assert_allclose(step.velocity, 0.0)


def test_a_blocked_joint_ends_the_trajectory_as_deviated_or_missed():
    q0 = np.zeros(6)
    q1 = np.array([0.6, 0, 0, 0, 0, 0])
    traj = JointTrajectory.linear(q0, q1, MAX_V * 0.5)
    deviated, _ = run_tracker(TrajectoryTracker(traj, 0.0, 2.0, MAX_V, 0.0175, 1.0, 0.25), q0, block=0)
    assert deviated.outcome == "path_deviated" and "path_tolerance" in deviated.message
    missed, _ = run_tracker(TrajectoryTracker(traj, 0.0, 2.0, MAX_V, 0.0175, 1.0, 0.0), q0, block=0)
    assert missed.outcome == "goal_missed" and missed.final_error == pytest.approx(0.6)


def test_trajectory_goals_are_reordered_and_checked_like_the_bridge_does():
    q0 = np.zeros(6)
    names = list(reversed(ARM_JOINTS))
    traj = trajectory_for_arm(names, [(0.0, [0] * 6, []), (2.0, [0, 0, 0, 0, 0, 0.5], [])], q0,
                              0.05, MAX_V)
    np.testing.assert_allclose(traj.goal, [0.5, 0, 0, 0, 0, 0])        # reversed back
    late = trajectory_for_arm([], [(1.0, [0.2] * 6, [0.0] * 6)], q0, 0.05, MAX_V)
    assert late.times[0] == 0.0 and np.allclose(late.positions[0], q0)  # starts where the arm is
    with pytest.raises(ValueError, match="starts 0.300 rad away"):
        trajectory_for_arm([], [(0.0, [0.3] * 6, []), (5.0, [0.3] * 6, [])], q0, 0.05, MAX_V)
    with pytest.raises(ValueError, match="speed limits"):
        trajectory_for_arm([], [(0.0, [0] * 6, []), (0.1, [1.0] * 6, [])], q0, 0.05, MAX_V)
    with pytest.raises(ValueError, match="no points"):
        trajectory_for_arm([], [], q0, 0.05, MAX_V)


# ----------------------------------------------------------------------------- the DSP
def drive(buffer, rate, seconds, v=10.0, tail=0.3, loops=None):
    """Joint 1's travel (deg) when commands of v deg/s arrive at `rate` Hz for `seconds`, the
    driver's loop calling cycle() at the times `loops` (default every 10 ms) and the arm applying
    what it returns until the next call. Returns (travel, last velocity applied)."""
    end = seconds + tail
    if loops is None:
        loops = np.arange(0.0, end, DSP_PERIOD)
    angle, applied, t_prev, next_cmd = 0.0, 0.0, 0.0, 0.0
    for t in loops:
        angle += applied * (t - t_prev)
        while next_cmd <= t + 1e-9 and next_cmd < seconds - 1e-9:
            buffer.push([v, 0, 0, 0, 0, 0])
            next_cmd += 1.0 / rate
        out = buffer.cycle(t)
        if out is not None:
            applied = out[0]
        t_prev = t
    return angle, applied


def test_the_dsp_moves_10_degrees_for_one_second_of_10_deg_s_at_100_hz():
    angle, applied = drive(DspCommandBuffer(), 100.0, 1.0)
    assert angle == pytest.approx(10.0, abs=1e-3) and applied == 0.0   # and then stopped


def test_commands_at_50_hz_give_half_the_speed():
    angle, _ = drive(DspCommandBuffer(), 50.0, 1.0)
    assert angle == pytest.approx(5.0, abs=1e-3)


def test_the_travel_is_exact_whatever_the_driver_loops_jitter():
    rng = np.random.default_rng(3)
    loops = np.cumsum(rng.uniform(0.004, 0.035, size=200))     # 4 .. 35 ms between wakes
    angle, applied = drive(DspCommandBuffer(), 100.0, 1.0, loops=loops[loops < 1.5])
    assert angle == pytest.approx(10.0, abs=1e-3) and applied == 0.0


def test_the_dsp_goes_quiet_after_one_zero_and_keeps_at_most_capacity_commands():
    b = DspCommandBuffer(capacity=3)
    assert b.cycle(0.0) is None
    for _ in range(5):
        b.push([1, 0, 0, 0, 0, 0])
    assert len(b) == 3
    outs = [b.cycle(0.01 * k) for k in range(1, 40)]
    quiet = [o is None for o in outs].index(True)
    assert len(b) == 0 and quiet < 30 and all(o is None for o in outs[quiet:])
    assert outs[quiet - 1][0] == 0.0                      # one zero, then nothing
    travel = sum(o[0] * 0.01 for o in outs if o is not None)
    assert travel == pytest.approx(0.03, abs=1e-4)      # the 3 commands kept, 10 ms each
    b.push([1e3, 0, 0, 0, 0, 0])                         # far above the joint's 36 deg/s
    assert b.cycle(0.5)[0] <= 36.0


# ----------------------------------------------------------------------------- parameters
def test_adapter_params_defaults_and_refusals():
    p = fill_dataclass(KinovaAdapterParams, {})
    assert p.namespace == "/j2s6s300_driver" and p.stream_rate == 100.0
    np.testing.assert_allclose(p.max_velocity_rad, MAX_V)
    assert fill_dataclass(KinovaAdapterParams, {"robot_prefix": "j2n6s300_"}).names.arm[0] == \
        "j2n6s300_joint_1"
    assert fill_dataclass(KinovaAdapterParams, {"driver_namespace": "/arm/"}).namespace == "/arm"
    for bad, why in [({"robot_prefix": "j2s7s300_"}, "7-DoF"), ({"stream_rate": 10.0}, "stream_rate"),
                     ({"max_joint_velocity": [36.0] * 5}, "max_joint_velocity"),
                     ({"command_timeout": 0.0}, "command_timeout"),
                     ({"path_tolerance": -1.0}, "path_tolerance"),
                     ({"stream_rat": 100.0}, "unknown parameter")]:
        with pytest.raises(ValueError, match=why):
            fill_dataclass(KinovaAdapterParams, bad)


def test_fake_driver_params_defaults_and_refusals():
    p = fill_dataclass(FakeKinovaDriverParams, {})
    assert p.status_interval_seconds == 0.1 and p.command_buffer == 2000
    np.testing.assert_allclose(p.joint_angle_speeds(), [10, 10, 10, 20, 20, 20])
    for bad, why in [({"status_interval_seconds": 0.0}, "status_interval_seconds"),
                     ({"command_buffer": 0}, "command_buffer"),
                     ({"jointSpeedLimitParameter2": 500.0}, "jointSpeedLimitParameter2"),
                     ({"robot_prefix": "x"}, "robot type")]:
        with pytest.raises(ValueError, match=why):
            fill_dataclass(FakeKinovaDriverParams, bad)
