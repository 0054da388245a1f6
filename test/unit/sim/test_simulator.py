"""Simulator core (no ROS master): model, camera, contact grasp, wrist tags, refused commands."""
import math

import cv2
import numpy as np
import pytest

from vs_grasping.sim.objects import OBJECTS
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.robot.names import ARM_JOINTS
from vs_grasping.sim.simulator import SimConfig, Simulator
from vs_grasping.sim.tag_textures import apriltag_dictionary
from vs_grasping.robot.trajectory import JointTrajectory

POSES = load_named_poses()
# Hand horizontal, approaching along +x of base_link, fingers closing along base y.
HORIZONTAL_GRASP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def sim(urdf):
    s = Simulator(SimConfig(), urdf_xml=urdf)
    yield s
    s.close()


@pytest.fixture(autouse=True)
def fresh(sim):
    sim.reset(remove_objects=True)


def base_to_grid(sim, x, y):
    gx, gy = sim.config.grid_origin
    return y - gy, x - gx


def hand_target(position):
    t = np.eye(4)
    t[:3, :3] = HORIZONTAL_GRASP
    t[:3, 3] = position
    return t


def detect_tags(rgb):
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    dictionary = apriltag_dictionary()
    if hasattr(cv2.aruco, "ArucoDetector"):
        corners, ids, _ = cv2.aruco.ArucoDetector(dictionary).detectMarkers(gray)
    else:
        corners, ids, _ = cv2.aruco.detectMarkers(gray, dictionary)
    return ([] if ids is None else ids.ravel().tolist()), corners


def test_model_joints_and_limits(sim):
    lo, hi = sim._lower, sim._upper
    assert math.degrees(lo["j2s6s300_joint_2"]) == pytest.approx(47, abs=0.01)
    assert math.degrees(hi["j2s6s300_joint_3"]) == pytest.approx(341, abs=0.01)
    assert math.degrees(lo["j2s6s300_joint_5"]) == pytest.approx(30, abs=0.01)
    assert lo["j2s6s300_joint_1"] > hi["j2s6s300_joint_1"]     # continuous: no limit in PyBullet
    np.testing.assert_allclose(np.degrees(sim.arm_max_velocity), [36, 36, 36, 48, 48, 48], atol=1e-6)
    assert hi["head_pan_joint"] == pytest.approx(1.5)
    cam = sim.camera_pose()
    assert 1.1 <= cam[2, 3] <= 1.2                               # camera height, m
    assert cam[2, 2] < -0.4                                       # optical axis tilted down


def test_simulator_forward_kinematics_matches_kdl(sim, kin):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = kin.random_q(rng, margin=0.2)
        sim.reset(q)
        np.testing.assert_allclose(sim.hand_tool_pose(), kin.fk(q), atol=1e-6)


def test_camera_projection_and_depth_match_geometry(sim):
    """A sphere's pixel centroid and depth agree with the pinhole model of camera_info."""
    name = sim.spawn_object("orange", 0.125, 0.10)
    sim.run(0.3)
    rgb, depth, seg = sim.render(segmentation=True)
    k = sim.config.camera
    assert rgb.shape == (k.height, k.width, 3) and depth.dtype == np.float32
    centre = sim.body_pose(name)[:3, 3] + [0, 0, 0.0375]
    p = (np.linalg.inv(sim.camera_pose()) @ np.r_[centre, 1.0])[:3]
    u, v = k.project(p)[0]
    ys, xs = np.nonzero(seg == sim.bodies[name])
    assert abs(xs.mean() - u) < 1.0 and abs(ys.mean() - v) < 1.0
    nearest_surface = np.linalg.norm(p) - 0.0375          # along the ray, m
    expected_depth = nearest_surface * p[2] / np.linalg.norm(p)
    assert depth[int(round(v)), int(round(u))] == pytest.approx(expected_depth, abs=0.003)
    assert np.isnan(depth[0, 0]) or depth[0, 0] > 0.35    # invalid is NaN, never 0


def test_bottle_rises_with_the_hand_by_contact_alone(sim, kin):
    spec = OBJECTS["water_bottle"]
    grasp_point = np.array([0.60, -0.225, sim.config.table.height + 0.06])
    start = kin.ik(hand_target(grasp_point), seed=POSES["ready"], prefer="distance")
    assert start.success, start.message
    sim.reset(start.q)
    name = sim.spawn_object("water_bottle", *base_to_grid(sim, grasp_point[0], grasp_point[1]))
    sim.run(0.3)
    z0 = sim.body_pose(name)[2, 3]
    sim.set_fingers([100, 100, 100])
    sim.run(2.0)
    assert np.all(sim.finger_positions() < 90)            # stopped on the bottle, not closed
    lift = kin.ik(hand_target(grasp_point + [0, 0, 0.10]), seed=sim.arm_positions())
    assert lift.success
    sim.follow_trajectory(JointTrajectory.linear(sim.arm_positions(), lift.q,
                                                 sim.arm_max_velocity * 0.5))
    sim.run(3.0)
    assert sim.hand_tool_pose()[2, 3] == pytest.approx(grasp_point[2] + 0.10, abs=0.005)
    rise = sim.body_pose(name)[2, 3] - z0
    assert rise > 0.09, "bottle rose %.3f m" % rise
    assert sim.client.getNumConstraints() == 0            # nothing but contacts holds it
    assert len(sim.contacts("robot", name)) >= 2
    assert spec.class_name == "bottle"


def test_wrist_tags_found_by_opencv_at_pregrasp_pose(sim, kin):
    start = kin.ik(hand_target([0.50, -0.20, 0.82]), seed=POSES["ready"], prefer="distance")
    assert start.success
    cam = sim.camera_pose()[:3, 3]
    best = None
    for turn in np.linspace(-math.pi, math.pi, 37):         # roll the wrist: a tag towards the camera
        q = start.q.copy()
        q[5] += turn
        sim.reset(q)
        for i in range(3):
            tag = sim.link_pose("wrist_tag_%d" % i)
            to_cam = (cam - tag[:3, 3]) / np.linalg.norm(cam - tag[:3, 3])
            if best is None or tag[:3, 2] @ to_cam > best[0]:
                best = (tag[:3, 2] @ to_cam, q, i)
    sim.reset(best[1])
    sim.run(0.1)
    rgb, _, _ = sim.render()
    ids, corners = detect_tags(rgb)
    assert best[2] in ids, "tag %d not detected (found %s)" % (best[2], ids)
    # The detected corners lie where the true tag corners project (texture orientation, camera).
    tag = sim.link_pose("wrist_tag_%d" % best[2])
    half = 0.02
    pts = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
    world = (tag[:3, :3] @ pts.T).T + tag[:3, 3]
    optical = (np.linalg.inv(sim.camera_pose()) @ np.c_[world, np.ones(4)].T).T[:, :3]
    detected = corners[ids.index(best[2])].reshape(4, 2)
    assert np.abs(detected - sim.config.camera.project(optical)).max() < 2.0


def test_bad_commands_are_refused_and_the_arm_does_not_move(sim):
    q0 = sim.arm_positions()
    with pytest.raises(ValueError):
        sim.set_arm_velocity([0.1] * 5)
    with pytest.raises(ValueError):
        sim.set_arm_velocity([0.1, float("nan"), 0, 0, 0, 0])
    with pytest.raises(ValueError):
        sim.set_fingers([0, 101, 0])
    with pytest.raises(ValueError):
        sim.set_head_pan(2.0)
    below_j2 = q0.copy()
    below_j2[1] = math.radians(40)
    with pytest.raises(ValueError, match="joint_2"):
        sim.follow_trajectory(JointTrajectory([0.0, 2.0], [q0, below_j2]))
    jump = q0 + 0.5
    with pytest.raises(ValueError, match="away from the current position"):
        sim.follow_trajectory(JointTrajectory([0.0, 2.0], [jump, jump]))
    with pytest.raises(ValueError, match="speed limits"):
        sim.follow_trajectory(JointTrajectory([0.0, 0.1], [q0, q0 + [0.5, 0, 0, 0, 0, 0]]))
    with pytest.raises(KeyError):
        sim.spawn_object("teapot", 0.0, 0.0)
    with pytest.raises(ValueError, match="off the table"):
        sim.spawn_object("orange", 0.0, 2.0)
    sim.run(0.5)
    assert np.abs(sim.arm_positions() - q0).max() < math.radians(0.2)


def test_velocity_command_is_scaled_as_a_whole_and_expires(sim):
    sim.reset(POSES["ready"])
    wanted = np.array([2.0, -1.0, 0.5, 0.0, 0.0, 0.0])   # j1 at 2 rad/s > 36 deg/s
    sim.set_arm_velocity(wanted)
    sim.run(0.06)
    measured = sim.joint_state().velocity[:6]
    expected = wanted / (2.0 / sim.arm_max_velocity[0])
    np.testing.assert_allclose(measured[:3], expected[:3], atol=0.02)
    sim.run(0.3)                                          # past the 0.1 s watchdog
    assert np.abs(sim.joint_state().velocity[:6]).max() < 0.01


def test_named_pose_path_is_clear_of_body_and_table(sim):
    """go_to_pose moves in joint space: the resting <-> ready line must not touch anything."""
    c = sim.client
    for s in np.linspace(0.0, 1.0, 30):
        q = np.array(POSES["resting"]) + s * (np.array(POSES["ready"]) - POSES["resting"])
        sim.reset(q)
        near_table = c.getClosestPoints(sim.robot, sim.bodies["table"], 0.04)
        assert not near_table, "arm within 4 cm of the table at s=%.2f" % s
        for link in range(sim.joint_index["j2s6s300_joint_2"], c.getNumJoints(sim.robot)):
            assert not c.getClosestPoints(sim.robot, sim.robot, 0.02, linkIndexA=link,
                                          linkIndexB=-1), "link %d near the body" % link


def test_save_and_restore_state(sim):
    name = sim.spawn_object("tall_mug", 0.0, 0.1)
    sim.run(0.2)
    snap = sim.save_state()
    pose = sim.body_pose(name)
    sim.set_arm_velocity([0.3, 0, 0, 0, 0, 0])
    sim.run(0.1)
    sim.restore_state(snap)
    np.testing.assert_allclose(sim.body_pose(name), pose, atol=1e-9)
    assert sim.arm_positions() == pytest.approx(np.array(POSES["resting"]), abs=1e-3)


def test_joint_names_are_the_kinova_ones(sim):
    assert list(ARM_JOINTS) == ["j2s6s300_joint_%d" % i for i in range(1, 7)]
    assert sim.joint_state().names[-1] == "head_pan_joint"


def box_pose(centre, yaw=0.0):
    t = np.eye(4)
    t[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    t[:3, 3] = centre
    return t


def test_spawn_box_is_static_seen_by_the_camera_and_removed(sim):
    x, y = sim.grid_to_base(0.0, 0.10)
    centre = np.array([x, y, 0.74 + 0.08])
    _, empty, _ = sim.render()
    assert sim.spawn_box("box", (0.04, 0.04, 0.08), box_pose(centre, 0.3)) == "box"
    assert sim.box_names() == ["box"] and sim.object_names() == []
    sim.run(0.5)                                   # static: gravity does not move it
    np.testing.assert_allclose(sim.body_pose("box"), box_pose(centre, 0.3), atol=1e-6)
    # the camera sees it: at the box centre's pixel the depth is the box's, nearer than the table
    k, cam = sim.config.camera, sim.camera_pose()
    p = np.linalg.inv(cam) @ np.r_[centre, 1.0]
    u, v = int(k.fx * p[0] / p[2] + k.cx), int(k.fy * p[1] / p[2] + k.cy)
    _, depth, _ = sim.render()
    assert depth[v, u] < empty[v, u] - 0.05
    assert abs(depth[v, u] - p[2]) < 0.06          # within the box's half width of its centre
    # names are unique across objects and boxes; bad boxes are refused
    with pytest.raises(ValueError, match="exists"):
        sim.spawn_box("box", (0.1, 0.1, 0.1), box_pose(centre))
    with pytest.raises(ValueError, match="exists"):
        sim.spawn_object("water_bottle", 0.0, 0.0, name="box")
    for half in ((0.1, 0.1), (0.1, 0.0, 0.1), (0.1, float("nan"), 0.1)):
        with pytest.raises(ValueError, match="half extents"):
            sim.spawn_box("bad", half, box_pose(centre))
    skew = box_pose(centre)
    skew[0, 1] = 0.5
    with pytest.raises(ValueError, match="rotation"):
        sim.spawn_box("bad", (0.1, 0.1, 0.1), skew)
    with pytest.raises(ValueError, match="name"):
        sim.spawn_box("", (0.1, 0.1, 0.1), box_pose(centre))
    assert "bad" not in sim.bodies
    sim.remove_object("box")
    assert "box" not in sim.bodies and sim.box_names() == []
    with pytest.raises(KeyError):
        sim.remove_object("box")
    sim.spawn_box("box2", (0.04, 0.04, 0.08), box_pose(centre))
    sim.spawn_object("water_bottle", 0.125, 0.2)
    sim.reset(remove_objects=True)
    assert sim.box_names() == [] and sim.object_names() == []
    assert set(sim.bodies) == {"floor", "robot", "table"}


def test_contact_record_names_the_links_that_touched(sim, kin):
    sim.clear_contacts()
    sim.run(0.5)                                   # resting arm: touches nothing
    assert sim.contact_record() == []
    # a box around the wrist: the wrist link and the hand touch it
    wrist = sim.link_pose("j2s6s300_link_6")[:3, 3]
    sim.spawn_box("box", (0.05, 0.05, 0.05), box_pose(wrist))
    sim.step(5)
    record = sim.contact_record(["box"])
    links = {c.link for c in record}
    assert "j2s6s300_link_6" in links or any(n.startswith("j2s6s300_link_finger") for n in links)
    assert all(c.body == "box" for c in record)
    assert all(c.samples >= 1 and c.min_distance <= 0.0 and c.max_force >= 0.0 for c in record)
    assert max(c.max_force for c in record) > 0.0
    assert sim.contact_record(["table", "floor"]) == []
    # the record accumulates until cleared, even after the body is gone
    sim.remove_object("box")
    sim.step(5)
    assert sim.contact_record(["box"], clear=True) == record
    assert sim.contact_record() == []
    sim.step(5)
    assert sim.contact_record() == []
    # the hand put into the table top shows up as table contacts, with their sim time
    low = kin.ik([0.6, -0.1, 0.72], seed=POSES["ready"], position_only=True, rng=0)
    assert low.success
    sim.reset(low.q)
    start = sim.time
    sim.step(3)
    touched = sim.contact_record(["table"])
    assert touched and all(start < c.first_time <= c.last_time <= sim.time for c in touched)
    assert {c.body for c in sim.contact_record()} >= {"table"}


@pytest.mark.parametrize("height", [0.55, 0.90])
def test_tables_of_any_height_carry_objects_and_stay_in_view(sim, height):
    """set_table rebuilds the table (0.55 and 0.90 m, a smaller top): a spawned object stands on
    it (its bottom at the table height), the grid frame keeps its xy, the head camera sees the
    table and the object; changes with objects present or out of range are refused."""
    from vs_grasping.robot.camera import CameraIntrinsics
    origin = sim.config.grid_origin
    try:
        t = sim.set_table(height=height, width=0.9, depth=0.7)
        assert (t.height, t.width, t.depth) == (height, 0.9, 0.7) and sim.config.table == t
        assert sim.config.grid_origin == origin
        name = sim.spawn_object("water_bottle", 0.0, 0.10, 0.3)
        sim.run(0.5)
        pose = sim.body_pose(name)
        assert pose[2, 3] == pytest.approx(height, abs=2e-3)
        assert pose[:2, 3] == pytest.approx(np.array(sim.grid_to_base(0.0, 0.10)), abs=2e-3)
        _, _, seg = sim.render(CameraIntrinsics().scaled(80, 60), segmentation=True)
        ids = seg & ((1 << 24) - 1)
        assert (ids == sim.bodies["table"]).sum() > 200 and (ids == sim.bodies[name]).sum() > 5
        with pytest.raises(ValueError, match="no objects on it"):
            sim.set_table(height=0.74)
        sim.reset(remove_objects=True)
        with pytest.raises(ValueError, match=r"table height 0.54 m outside \[0.55, 0.90\]"):
            sim.set_table(height=0.54)
        assert sim.config.table == t                       # unchanged by the refusal
    finally:
        sim.reset(remove_objects=True)
        sim.set_table(height=0.74, width=1.20, depth=0.80)
