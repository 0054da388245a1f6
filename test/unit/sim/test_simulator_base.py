"""The mobile base inside the Simulator and the SimDriver's move_base (issue 19; no ROS master):
the robot body moves with the base while the arm keeps its joint states, world-frame ground
truth stays the table's, steps into the table / a box / an object are refused and counted,
reset homes the base, save/restore keep it; move_base results as the bridge reports them."""
import math
import threading

import numpy as np
import pytest

from vs_grasping.msg import SimStatus
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.base import PoseControllerParams
from vs_grasping.sim.driver import BridgeParams, SimDriver, start_simulator
from vs_grasping.sim.simulator import SimConfig, Simulator

POSES = load_named_poses()


@pytest.fixture(scope="module")
def sim(urdf):
    s = Simulator(SimConfig(renderer="tiny", camera=CameraIntrinsics().scaled(64, 48)),
                  urdf_xml=urdf)
    yield s
    s.close()


@pytest.fixture(autouse=True)
def fresh(sim):
    sim.reset(remove_objects=True)


def drive(sim, vx, vy, wz, seconds):
    for _ in range(int(round(seconds / sim.config.time_step))):
        sim.command_base(vx, vy, wz)
        sim.step()


def test_the_base_carries_the_robot_and_the_arm_keeps_its_joints(sim):
    q0 = sim.arm_positions()
    hand_in_base = sim.link_pose_in_base("hand_tool")
    np.testing.assert_allclose(hand_in_base, sim.hand_tool_pose(), atol=1e-9)   # at home
    table0 = sim.body_pose("table")
    drive(sim, -0.2, 0.1, 0.3, 2.0)
    x, y, yaw = sim.base_pose()
    assert x < -0.2 and y != 0.0 and yaw == pytest.approx(0.3 * 2.0 - 0.5 * 0.3 * 0.2, abs=0.01)
    assert np.max(np.abs(sim.arm_positions() - q0)) < 1e-4
    # the links ride along: the same pose in base_link, moved in world by world_T_base
    np.testing.assert_allclose(sim.link_pose_in_base("hand_tool"), hand_in_base, atol=2e-4)
    np.testing.assert_allclose(sim.hand_tool_pose(), sim.world_T_base() @ hand_in_base,
                               atol=2e-4)
    assert sim.camera_pose()[0, 3] < -0.1        # the camera moved back with the base
    np.testing.assert_allclose(sim.body_pose("table"), table0)   # world stays the table's
    st = sim.base_status()
    assert st.moving and st.collisions == 0 and st.pose == (x, y, yaw)


def test_the_command_timeout_brakes_the_base(sim):
    drive(sim, 0.0, 0.3, 0.0, 1.0)
    sim.run(sim.config.base.cmd_timeout - 0.05)
    assert sim.base_status().twist[1] == pytest.approx(0.3)
    sim.run(0.05 + 0.3 / sim.config.base.max_linear_accel + 0.02)
    assert not sim.base_status().moving
    y = sim.base_pose()[1]
    sim.run(0.5)
    assert sim.base_pose()[1] == y


def test_a_push_into_the_table_is_refused_and_nothing_penetrates(sim):
    sim.clear_contacts()
    drive(sim, 0.3, 0.0, 0.0, 3.0)
    st = sim.base_status()
    assert st.collisions > 0 and st.last_collision_body == "table" and not st.moving
    # the resting wrist is the robot's front at the table's height: stopped 1 cm short
    assert 0.15 < st.pose[0] < 0.36 - 0.11
    assert sim.contact_record(["table"]) == []
    # backing away is not refused
    drive(sim, -0.2, 0.0, 0.0, 0.5)
    assert sim.base_pose()[0] < st.pose[0] - 0.05
    sim.reset()
    assert sim.base_pose() == (0.0, 0.0, 0.0) and sim.base_status().collisions == 0
    assert sim.base_status().last_collision_time == -1.0


def test_a_box_and_an_object_stop_the_base_and_a_close_box_can_be_left(sim):
    # a box 5 cm behind the base's 0.25 m radius
    sim.spawn_box("wall", [0.05, 0.5, 0.5], _at(-0.35, 0.0, 0.5))
    drive(sim, -0.3, 0.0, 0.0, 1.0)
    st = sim.base_status()
    assert st.last_collision_body == "wall" and -0.05 <= st.pose[0] < -0.02
    # a box spawned within the margin: moving away from it still works
    sim.reset(remove_objects=True)
    sim.spawn_box("close", [0.05, 0.5, 0.5], _at(-0.305, 0.0, 0.5))
    drive(sim, 0.2, 0.0, 0.0, 0.3)
    assert sim.base_pose()[0] > 0.02 and sim.base_status().collisions == 0
    # objects: only the base's own body counts (the hand's contacts are the grasp's)
    sim.reset(remove_objects=True)
    name = sim.spawn_object("water_bottle", 0.0, 0.05)
    assert sim.body_pose(name)[0, 3] > 0.36
    drive(sim, 0.0, 0.3, 0.0, 1.0)
    assert sim.base_status().collisions == 0 and sim.base_pose()[1] > 0.2


def test_save_and_restore_keep_the_base(sim):
    drive(sim, 0.0, 0.2, 0.0, 1.0)
    snap = sim.save_state()
    pose = sim.base_pose()
    drive(sim, 0.0, -0.3, 0.5, 1.0)
    sim.restore_state(snap)
    assert sim.base_pose() == pose
    np.testing.assert_allclose(sim.body_pose("robot")[:2, 3], pose[:2], atol=1e-9)


def test_non_finite_base_command_refused(sim):
    with pytest.raises(ValueError):
        sim.command_base(float("nan"), 0.0, 0.0)
    sim.run(0.5)
    assert sim.base_pose() == (0.0, 0.0, 0.0)


def test_bridge_params_base_section_validated():
    BridgeParams().validate()
    with pytest.raises(ValueError):
        BridgeParams(base=type(BridgeParams().base)(odom_rate=0.0)).validate()


def _at(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


@pytest.fixture(scope="module")
def driver():
    s, _ = start_simulator(BridgeParams(renderer="tiny", camera_width=64, camera_height=48),
                           POSES)
    stop = threading.Event()
    d = SimDriver(s, is_shutdown=stop.is_set)
    loop = threading.Thread(target=d.spin, args=(0.0, lambda now: None), daemon=True)
    loop.start()
    yield d
    stop.set()
    loop.join(10.0)


def test_move_base_results(driver):
    params = PoseControllerParams()
    assert driver.reset(POSES, remove_objects=True)[0] == SimStatus.SUCCESS
    seen = []
    r = driver.move_base("base_link", -0.3, -0.2, 0.0, params, feedback=seen.append)
    assert r.code == SimStatus.SUCCESS and r.final_error <= params.xy_tolerance, r.message
    x, y, yaw = driver.sim.base_pose()
    assert math.hypot(x + 0.3, y + 0.2) <= params.xy_tolerance and len(seen) > 10
    # relative to the base where it stands
    r = driver.move_base("base_footprint", 0.0, 0.1, 0.0, params)
    assert r.code == SimStatus.SUCCESS
    assert driver.sim.base_pose()[1] == pytest.approx(y + 0.1, abs=params.xy_tolerance)
    # into the table
    r = driver.move_base("odom", 0.6, 0.0, 0.0, params)
    assert r.code == SimStatus.TOLERANCE_VIOLATED and "collision with the table" in r.message
    assert not driver.base_status().moving
    # bad goals change nothing
    pose = driver.sim.base_pose()
    for frame, x in (("map", 0.0), ("odom", float("inf"))):
        r = driver.move_base(frame, x, 0.0, 0.0, params)
        assert r.code == SimStatus.INVALID_REQUEST
    assert driver.sim.base_pose() == pose
    # timeout
    r = driver.move_base("base_link", -1.0, 0.0, 0.0, PoseControllerParams(timeout=0.5))
    assert r.code == SimStatus.TOLERANCE_VIOLATED and r.message.startswith("timeout")
    assert not driver.base_status().moving
    # preempted: stopped at once, and cmd_vel is refused while a goal drives the base
    t0 = driver.time()
    refused = []

    def preempted():
        try:
            driver.command_base(0.1, 0.0, 0.0, goal_active=lambda: True)
        except ValueError as e:
            refused.append(str(e))
        return driver.time() > t0 + 1.0
    r = driver.move_base("base_link", -0.5, 0.0, 0.0, params, preempted=preempted)
    assert r.code == SimStatus.PREEMPTED and not driver.base_status().moving
    assert refused and "move_base goal" in refused[0]
    x = driver.sim.base_pose()[0]
    driver.wait(0.3)
    assert driver.sim.base_pose()[0] == x
    # a reset during a move ends it: the base stays home
    done = []
    mover = threading.Thread(target=lambda: done.append(
        driver.move_base("base_link", -0.5, 0.0, 0.0, params)), daemon=True)
    mover.start()
    driver.wait(0.5)
    assert driver.reset(POSES)[0] == SimStatus.SUCCESS
    mover.join(10.0)
    assert done and done[0].code == SimStatus.TOLERANCE_VIOLATED and "reset" in done[0].message
    driver.wait(0.3)
    assert driver.sim.base_pose() == (0.0, 0.0, 0.0)
