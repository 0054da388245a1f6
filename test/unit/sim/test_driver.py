"""The simulated robot's driver (sim/driver.py, no ROS master): the loop in a thread, trajectory
and finger supervision as the bridge's actions report them, the test services, the parameters."""
import os
import threading

import numpy as np
import pytest
import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.msg import SimStatus
from vs_grasping.params import fill_dataclass
from vs_grasping.robot.names import ARM_JOINTS
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.robot.trajectory import JointTrajectory
from vs_grasping.sim.driver import (FINGER_STALL_WINDOW, BridgeParams, FingerStall, SimDriver,
                                    arm_order, resume_time, start_simulator,
                                    trajectory_from_points)

POSES = load_named_poses()


@pytest.fixture(scope="module")
def driver():
    """A driver whose loop runs flat out in a thread (as the bridge's main thread runs it)."""
    sim, _ = start_simulator(BridgeParams(renderer="tiny", camera_width=64, camera_height=48),
                             POSES)
    stop = threading.Event()
    d = SimDriver(sim, is_shutdown=stop.is_set)
    ticks = []
    loop = threading.Thread(target=d.spin, args=(0.0, lambda now: None,
                                                 [(0.5, ticks.append)]), daemon=True)
    loop.start()
    d.ticks = ticks
    yield d
    stop.set()
    loop.join(10.0)


@pytest.fixture(autouse=True)
def fresh(driver):
    assert driver.reset(POSES, remove_objects=True)[0] == SimStatus.SUCCESS


def move(driver, delta, duration=1.0):
    q0 = driver.sim.arm_positions()
    return JointTrajectory([0.0, duration], [q0, q0 + delta])


def test_a_trajectory_reaches_its_goal_with_feedback(driver):
    seen = []
    r = driver.follow_trajectory(move(driver, [0.1, 0.0, 0.0, 0.0, 0.0, 0.1]),
                                 feedback=lambda t, q_des, q: seen.append(t))
    assert r.code == SimStatus.SUCCESS and r.final_error <= np.radians(1.0), r.message
    assert r.message.startswith("reached the goal within") and len(seen) > 10
    assert driver.ticks and driver.ticks[1] == pytest.approx(0.5, abs=0.01)   # periodic


def test_a_preempted_trajectory_stops_the_arm(driver):
    calls = []
    r = driver.follow_trajectory(move(driver, [0.3, 0, 0, 0, 0, 0], 3.0),
                                 preempted=lambda: calls.append(1) or len(calls) > 20)
    assert (r.code, r.message) == (SimStatus.PREEMPTED, "preempted")
    q = driver.sim.arm_positions()
    driver.wait(0.5)
    assert np.max(np.abs(driver.sim.arm_positions() - q)) < 0.01   # held where it stopped


def test_a_goal_out_of_reach_in_time_violates_the_tolerance(driver):
    r = driver.follow_trajectory(move(driver, [0.2, 0, 0, 0, 0, 0], 0.5), tolerance=1e-12,
                                 settle=1e-3)
    assert r.code == SimStatus.TOLERANCE_VIOLATED and "tolerance 0.0000 rad" in r.message


def test_a_jump_is_refused_before_anything_moves(driver):
    q0 = driver.sim.arm_positions()
    with pytest.raises(ValueError, match="away from the current position"):
        driver.follow_trajectory(JointTrajectory([0.0, 1.0], [q0 + 0.5, q0 + 0.5]))


def test_fingers_close_on_nothing_succeed_and_on_a_bottle_stall(driver, kin):
    r = driver.move_fingers([60.0, 60.0, 60.0])
    assert r.code == SimStatus.SUCCESS and np.all(np.abs(np.array(r.positions) - 60) < 2)
    assert driver.move_fingers([0.0, 0.0, 0.0]).code == SimStatus.SUCCESS
    r = driver.move_fingers([100.0, 100.0, 100.0], preempted=lambda: True)
    assert r.code == SimStatus.PREEMPTED and len(r.positions) == 3
    with pytest.raises(ValueError):
        driver.move_fingers([150.0, 0.0, 0.0])


def test_finger_stall_is_judged_over_the_window_against_the_free_speed():
    stall = FingerStall(free_speed=66.0, window=0.1, fraction=0.1)   # stalled: < 0.66 in 0.1 s
    assert not stall.stalled(0.0, [10, 10, 10])          # a start cannot be told from a stall
    assert not stall.stalled(0.05, [10, 10, 10])         # not a whole window yet
    assert stall.stalled(0.10, [10.3, 10.3, 10.5])       # 0.5 in 0.1 s: stopped on something
    creeping = FingerStall(free_speed=66.0, window=0.1, fraction=0.1)
    for i in range(11):                       # one finger still closing at 10 /s: 15 % of free
        assert not creeping.stalled(0.02 * i, [50, 50, 30 + 10 * 0.02 * i]) or i < 5
    assert not creeping.stalled(0.22, [50, 50, 32.2])
    assert creeping.stalled(0.34, [50, 50, 32.7])   # then 5 /s, under 10 %: it stopped
    moving = FingerStall(free_speed=66.0, window=0.1, fraction=0.1)
    assert not any(moving.stalled(0.02 * i, [66 * 0.02 * i] * 3) for i in range(20))


def test_fingers_closing_on_a_bottle_stall_soon_after_contact_and_keep_squeezing(driver, kin):
    """The reply comes as the fingers stop on the bottle (a free closing finger needs 1.5 s for
    the whole range at the URDF's 1 rad/s; the bottle stops them at about half), not 0.3 s of
    standing still later; the goal stays set, so the grip only tightens after it."""
    from vs_grasping.sim.simulator import Simulator
    horizontal = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    grasp = np.eye(4)
    grasp[:3, :3] = horizontal
    grasp[:3, 3] = [0.60, -0.225, driver.sim.config.table.height + 0.06]
    start = kin.ik(grasp, seed=POSES["ready"], prefer="distance")
    assert start.success, start.message
    assert driver.reset(POSES, arm_positions=list(start.q), remove_objects=True)[0] == \
        SimStatus.SUCCESS
    gx, gy = driver.sim.config.table.grid_origin
    assert driver.spawn_object("water_bottle", -0.225 - gy, 0.60 - gx, 0.0)[0] == \
        SimStatus.SUCCESS
    driver.wait(0.3)
    t0 = driver.time()
    r = driver.move_fingers([100.0, 100.0, 100.0])
    took = driver.time() - t0
    assert r.code == SimStatus.STALLED, r.message
    assert np.all(np.array(r.positions) < 90), r.positions          # on the bottle, not closed
    free_time = 1.51 / driver.sim.config.finger_speed * max(r.positions) / 100.0
    assert took < free_time + FINGER_STALL_WINDOW + 0.25, (took, free_time)
    assert isinstance(driver.sim, Simulator)
    np.testing.assert_allclose(driver.sim.finger_goals(), [100.0] * 3)   # still squeezing
    driver.wait(0.5)
    # squeezing on: no finger opens (the contact settles by up to ~1.2 of 100 after the reply,
    # seen in one run out of many, with the start from a wall-time-budgeted IK; opening would
    # take tens)
    assert np.all(driver.sim.finger_positions() >= np.array(r.positions) - 2.5)


def test_joint_orders_and_malformed_trajectories():
    names = list(reversed(ARM_JOINTS))
    assert arm_order(names) == [5, 4, 3, 2, 1, 0] and arm_order([]) == list(range(6))
    traj = trajectory_from_points(names, [(0.0, [1, 2, 3, 4, 5, 6], []),
                                          (1.0, [2, 3, 4, 5, 6, 7], [])])
    np.testing.assert_allclose(traj.goal, [7, 6, 5, 4, 3, 2])
    with pytest.raises(ValueError, match="six arm joints"):
        arm_order(["j1"])
    with pytest.raises(ValueError, match="no points"):
        trajectory_from_points([], [])
    with pytest.raises(ValueError, match="6 positions"):
        trajectory_from_points([], [(0.0, [1, 2], [])])


def test_services(driver):
    code, message = driver.reset(POSES, arm_pose="nowhere")
    assert (code, message) == (SimStatus.INVALID_REQUEST, "unknown pose 'nowhere'")
    code, message, name = driver.spawn_object("water_bottle", 0.0, 0.0, 0.0)
    assert code == SimStatus.SUCCESS and name == "water_bottle"
    assert driver.spawn_object("anvil", 0.0, 0.0, 0.0)[0] == SimStatus.UNKNOWN_OBJECT
    code, message, names, poses, hand, camera, t = driver.ground_truth([])
    assert code == SimStatus.SUCCESS and names == ["water_bottle"] and poses[0].shape == (4, 4)
    assert driver.ground_truth(["ghost"])[0] == SimStatus.NOT_FOUND
    assert driver.spawn_box("", [0.1] * 3, [0.5, 0.3, 1.0], [0, 0, 0, 1])[0] == \
        SimStatus.INVALID_REQUEST
    assert driver.spawn_box("box", [0.1] * 3, [0.5, 0.3, 1.0], [0, 0, 0, 0])[0] == \
        SimStatus.INVALID_REQUEST
    code, message = driver.spawn_box("box", [0.1] * 3, [0.5, 0.3, 1.0], [0, 0, 0, 2])
    assert code == SimStatus.SUCCESS and message == "spawned box box (0.100 x 0.100 x 0.100 m)"
    assert driver.contacts(["box"])[0] == SimStatus.SUCCESS
    assert driver.contacts(["ghost"])[0] == SimStatus.NOT_FOUND


def test_reset_rebuilds_the_table_or_says_why_not(driver):
    try:
        code, msg = driver.reset(POSES, remove_objects=True, table_height=0.6, table_depth=0.7)
        assert code == SimStatus.SUCCESS and "table top 0.600 m, 1.20 x 0.70 m" in msg
        assert driver.spawn_object("orange", 0.0, 0.1, 0.0)[0] == SimStatus.SUCCESS
        driver.wait(0.3)
        assert driver.ground_truth(["orange"])[3][0][2, 3] == pytest.approx(0.6, abs=2e-3)
        code, msg = driver.reset(POSES, remove_objects=False, table_height=0.8)
        assert code == SimStatus.INVALID_REQUEST and "needs remove_objects" in msg
        code, msg = driver.reset(POSES, remove_objects=True, table_height=0.95)
        assert code == SimStatus.INVALID_REQUEST and "table height 0.95 m outside" in msg
        code, msg = driver.reset(POSES, remove_objects=True, table_width=-1.0)
        assert code == SimStatus.INVALID_REQUEST and "table_width" in msg
        assert driver.sim.config.table.height == 0.6                 # refusals change nothing
        code, msg = driver.reset(POSES)                               # 0 = keep: no objects needed
        assert code == SimStatus.SUCCESS and "table top 0.600 m" in msg
    finally:
        assert driver.reset(POSES, remove_objects=True, table_height=0.74, table_width=1.2,
                            table_depth=0.8)[0] == SimStatus.SUCCESS


def test_velocity_commands_are_refused_during_a_trajectory(driver):
    with pytest.raises(ValueError, match="trajectory is being executed"):
        driver.set_arm_velocity(ARM_JOINTS, [0.0] * 6, trajectory_active=lambda: True)
    with pytest.raises(ValueError, match="expected 6 velocities"):
        driver.set_arm_velocity(ARM_JOINTS, [0.0] * 5)


def test_bridge_parameters_load_and_refuse_bad_keys():
    with open(os.path.join(PACKAGE_ROOT, "config", "sim.yaml")) as f:
        p = fill_dataclass(BridgeParams, yaml.safe_load(f), "pybullet_bridge")
    assert p.camera_rate == 15.0 and p.joint_state_rate == 100.0 and not p.depth_noise
    assert fill_dataclass(BridgeParams, {"real_time_factor": 0}).real_time_factor == 0.0
    with pytest.raises(ValueError, match="pybullet_bridge.camera_rat"):
        fill_dataclass(BridgeParams, {"camera_rat": 15.0}, "pybullet_bridge")
    with pytest.raises(ValueError, match="camera_width: expected an integer"):
        fill_dataclass(BridgeParams, {"camera_width": "wide"})
    with pytest.raises(ValueError, match="real_time_factor must be >= 0"):
        fill_dataclass(BridgeParams, {"real_time_factor": -1.0})
    with pytest.raises(ValueError, match="initial_pose 'nowhere'"):
        start_simulator(BridgeParams(initial_pose="nowhere"), POSES)
    with pytest.raises(ValueError, match=r"~table_height/~table_width/~table_depth: table height "
                                         r"0.5 m outside \[0.55, 0.90\]"):
        fill_dataclass(BridgeParams, {"table_height": 0.5})
    assert fill_dataclass(BridgeParams, {"table_height": 0.9}).table().height == 0.9


def test_a_restarted_bridge_resumes_the_clock_of_its_checkpoint():
    p = BridgeParams(clock_resume_margin=2.0).validate()
    assert resume_time(p, None) == 0.0                       # a first start
    assert resume_time(p, 123.5) == pytest.approx(125.5)     # after the checkpoint, never before
    assert resume_time(BridgeParams(resume_clock=False), 123.5) == 0.0
    for bad in ("soon", float("nan"), float("inf"), -1.0, [1.0]):
        with pytest.raises(ValueError, match="checkpoint"):
            resume_time(p, bad)
    with pytest.raises(ValueError, match="clock_resume_margin"):
        BridgeParams(clock_resume_margin=-0.5).validate()


def test_a_resumed_simulator_starts_at_its_time_and_runs_its_periodic_calls_from_there():
    sim, _ = start_simulator(BridgeParams(renderer="tiny", camera_width=64, camera_height=48),
                             POSES, start_time=500.0)
    stop = threading.Event()
    d = SimDriver(sim, is_shutdown=stop.is_set)
    ticks = []
    loop = threading.Thread(target=d.spin, args=(0.0, lambda now: None,
                                                 [(0.5, ticks.append)]), daemon=True)
    assert d.time() == pytest.approx(500.0)
    loop.start()
    try:
        d.wait(1.2)
    finally:
        stop.set()
        loop.join(10.0)
    # one call per period of the resumed clock: no burst catching up from 0
    assert ticks and ticks[0] == pytest.approx(500.0, abs=0.01)
    assert len(ticks) <= 4 and all(t >= 500.0 for t in ticks)


def test_a_start_time_must_be_a_finite_time():
    from vs_grasping.sim.simulator import SimConfig
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="start_time"):
            SimConfig(start_time=bad).validate()
