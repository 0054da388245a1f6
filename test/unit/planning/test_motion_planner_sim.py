"""End to end on the Simulator class (no ROS master): head sweep -> OctoMap -> pregrasp choice ->
RRT-Connect -> executed trajectory, with a box obstacle between the resting arm and the object.

The same scenario through ROS (bridge services sim/spawn_box and sim/get_contacts, the
octomap_builder and pregrasp_planner nodes) is test/ros/planning_box.test; this one checks the cores
directly, with the closest distances along the motion as well.
"""
import numpy as np
import pytest

from vs_grasping.mapping.octomap_core import OctomapConfig, OctomapCore
from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.planning.motion_planner import JointSpacePlanner, PlannerConfig
from vs_grasping.planning.pregrasp import PregraspConfig, PregraspSelector
from vs_grasping.sim.objects import OBJECTS
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig, Simulator

POSES = load_named_poses()
BOX_HALF = (0.04, 0.05, 0.09)          # m
BOX_CENTRE = (0.44, -0.27, 0.74 + 0.09)  # m, base_link: on the table between arm and object
SWEEP = (-0.6, -0.3, 0.0, 0.3)         # rad, head pans of the sweep


@pytest.fixture(scope="module")
def scene(urdf):
    sim = Simulator(SimConfig(), urdf_xml=urdf)
    pose = np.eye(4)
    pose[:3, 3] = BOX_CENTRE
    sim.spawn_box("box", BOX_HALF, pose, rgba=(0.2, 0.6, 0.2, 1.0))
    sim.spawn_object("water_bottle", 0.0, 0.10)
    sim.run(0.5)
    yield sim
    sim.close()


def link_poses(sim, core):
    poses = {name: sim.link_pose(name) for name in core.shapes if name in sim.link_index}
    poses["base_link"] = np.eye(4)
    return poses


@pytest.fixture(scope="module")
def octomap(scene, urdf):
    sim = scene
    core = OctomapCore(OctomapConfig(), urdf_xml=urdf)
    for pan in SWEEP:
        sim.set_head_pan(pan)
        sim.run(0.8)
        _, depth, _ = sim.render()
        core.integrate_depth(depth, sim.config.camera.matrix(), sim.camera_pose(),
                             link_poses(sim, core))
    return core


def count_near_box(occ, pad=0.02):
    lo = np.array(BOX_CENTRE) - BOX_HALF - pad
    hi = np.array(BOX_CENTRE) + BOX_HALF + pad
    return int(np.sum(np.all((occ >= lo) & (occ <= hi), axis=1)))


def test_sweep_map_holds_table_and_box_not_arm(scene, octomap):
    occ = octomap.occupied_centres()
    table = np.sum((np.abs(occ[:, 2] - 0.7325) < 0.016) & (occ[:, 0] > 0.36))
    assert table > 2000, "only %d table-top voxels" % table
    assert count_near_box(occ) > 50
    # No voxel on the arm: every arm link's shape region is empty.
    for name in ("j2s6s300_link_2", "j2s6s300_link_3", "j2s6s300_link_5", "j2s6s300_link_6"):
        p = scene.link_pose(name)[:3, 3]
        assert np.sum(np.linalg.norm(occ - p, axis=1) < 0.06) == 0, name


def test_planned_pregrasp_motion_never_touches_box_or_table(scene, octomap, urdf):
    sim = scene
    spec = OBJECTS["water_bottle"]
    centre = sim.body_pose("water_bottle")[:3, 3]
    # What the perception gives: the visible surface point at the object's centre height.
    cam = sim.camera_pose()[:3, 3]
    d = centre[:2] - cam[:2]
    d /= np.linalg.norm(d)
    g = np.array([*(centre[:2] - d * spec.width / 2), centre[2] + spec.height / 2])
    octomap.clear_exclusions()
    octomap.exclude_sphere(centre + [0, 0, spec.height / 2], 0.13)
    checker = ArmCollisionChecker(urdf)
    checker.set_obstacles(octomap.occupied_centres(), octomap.config.resolution)
    selector = PregraspSelector(urdf, sim.config.camera, PregraspConfig(), checker=checker,
                                seeds=[POSES["ready"]])
    choice = selector.select(g, half_depth=spec.width / 2)
    assert choice.success, choice.message
    kin = ArmKinematics(urdf, tip="hand_tool")
    planner = JointSpacePlanner(kin, checker, PlannerConfig(timeout=5.0))
    q0 = sim.arm_positions()
    # The straight line from rest to the pregrasp is blocked by the box: the planner must detour.
    goal = planner.unwrap_goal(q0, choice.q_pregrasp)
    assert not checker.edge_valid(q0, goal), "scene too easy: the direct line is free"
    result = planner.plan(q0, choice.q_pregrasp)
    assert result.success, result.message
    traj = result.trajectory
    traj.check_velocity(kin.max_velocity)
    sim.set_head_pan(choice.head_pan)
    sim.clear_contacts()
    sim.follow_trajectory(traj)
    steps = int((traj.duration + 1.5) / sim.config.time_step)
    min_table = min_box = 1.0
    for i in range(steps):
        sim.step()
        if i % 4 == 0:
            for body in ("table", "box"):
                pts = sim.client.getClosestPoints(sim.robot, sim.bodies[body], 0.05)
                d = min([p[8] for p in pts], default=0.05)
                if body == "table":
                    min_table = min(min_table, d)
                else:
                    min_box = min(min_box, d)
            assert not sim.contacts("robot", "table"), "robot touched the table at %d" % i
            assert not sim.contacts("robot", "box"), "robot touched the box at %d" % i
    assert min_table > 0.0 and min_box > 0.0
    assert sim.contact_record(["box", "table"]) == [], "the contact record saw a touch"
    # Arrived: the joints and the hand are where the plan put them.
    assert np.max(np.abs(sim.arm_positions() - traj.goal)) < 0.02
    hand = sim.hand_tool_pose()[:3, 3]
    assert np.linalg.norm(hand - choice.pregrasp_pose[:3, 3]) < 0.02
    # The chosen tag is visible where the selector said (ground truth check of its model).
    tag = sim.link_pose("wrist_tag_%d" % choice.tag)
    to_cam = sim.camera_pose()[:3, 3] - tag[:3, 3]
    assert tag[:3, 2] @ to_cam / np.linalg.norm(to_cam) > 0.3
