"""The chosen grasps hold the objects, in the simulator's contact physics (no ROS master): for
every benchmark placement (5 objects x 3x3 grid), the pregrasp selector's choice, followed by the
straight approach, closing the fingers and a 6 cm lift, raises the object with the hand; and the
wrist tag the selector counts on is found by the tag detector in the head camera's image there.

This isolates the grasp geometry (depth, height, approach, wrist flip) from perception and
servoing: the arm is placed at the pregrasp and moved along the believed = true kinematics."""
import cv2
import numpy as np
import pytest

from vs_grasping.perception.tag_detector import TagDetector
from vs_grasping.planning.pregrasp import PregraspConfig, PregraspSelector
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.sim.objects import BENCHMARK_OBJECTS, OBJECTS, TableSpec, visible_surface_point
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig, Simulator
from vs_grasping.robot.trajectory import JointTrajectory

GRID = [(x, y) for x in (-0.125, 0.0, 0.125) for y in (0.0, 0.10, 0.20)]
LIFT = 0.06          # m, hand lift
SPEED = 0.3          # fraction of the joint speed limits


@pytest.fixture(scope="module")
def world(urdf):
    sim = Simulator(SimConfig(), urdf_xml=urdf)
    # IK restarts bounded by count, not time: the same choice however busy the machine is
    selector = PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(ik_time_budget=1.0),
                                seeds=[load_named_poses()["ready"]])
    yield sim, selector
    sim.close()


def move(sim, kin, q_goal):
    traj = JointTrajectory.linear(sim.arm_positions(), q_goal, kin.max_velocity * SPEED)
    sim.follow_trajectory(traj)
    sim.run(traj.duration + 0.05)


def grasp_and_lift(sim, selector, object_id, gx, gy):
    """(object rise in m, finger closures, choice message)."""
    spec, kin = OBJECTS[object_id], selector.kin
    g = visible_surface_point(object_id, sim.grid_to_base(gx, gy)[:2], selector.head.pan_axis_xy,
                              TableSpec().height)
    choice = selector.select(g, half_depth=spec.width / 2)
    assert choice.success, "%s at %s: %s" % (object_id, (gx, gy), choice.message)
    sim.reset(arm_positions=choice.q_pregrasp, remove_objects=True)
    sim.run(0.2)
    sim.spawn_object(object_id, gx, gy)
    sim.run(0.2)
    z0 = sim.body_pose(object_id)[2, 3]
    q = choice.q_pregrasp
    for s in np.linspace(0.0, 1.0, 6)[1:]:                 # straight line to the grasp
        pose = choice.pregrasp_pose.copy()
        pose[:3, 3] = (1 - s) * choice.pregrasp_pose[:3, 3] + s * choice.grasp_pose[:3, 3]
        q = kin.ik(pose, seed=q).q
        move(sim, kin, q)
    sim.set_fingers([100.0, 100.0, 100.0])
    sim.run(1.5)
    closures = sim.finger_positions().copy()
    up = choice.grasp_pose.copy()
    up[2, 3] += LIFT
    move(sim, kin, kin.ik(up, seed=q).q)
    sim.run(0.5)
    return sim.body_pose(object_id)[2, 3] - z0, closures, choice.message


@pytest.mark.parametrize("object_id", sorted(BENCHMARK_OBJECTS))
def test_the_chosen_grasp_lifts_the_object_at_every_grid_position(world, object_id):
    sim, selector = world
    failures = []
    for gx, gy in GRID:
        rise, closures, message = grasp_and_lift(sim, selector, object_id, gx, gy)
        if rise < LIFT - 0.02:
            failures.append("(%+.3f, %.2f): rose %.3f m, fingers %s, %s"
                            % (gx, gy, rise, np.round(closures), message))
        else:   # held between the fingers, not closed on nothing
            assert max(closures) < 90.0, (object_id, gx, gy, closures)
    assert not failures, "%s: %s" % (object_id, "; ".join(failures))


def test_the_wrist_tag_counted_on_is_detected_at_every_chosen_pregrasp(world):
    sim, selector = world
    detector = TagDetector(ids=[0, 1, 2])
    missed = []
    for object_id in sorted(BENCHMARK_OBJECTS):
        for gx, gy in GRID:
            g = visible_surface_point(object_id, sim.grid_to_base(gx, gy)[:2],
                                      selector.head.pan_axis_xy, TableSpec().height)
            choice = selector.select(g, half_depth=OBJECTS[object_id].width / 2)
            assert choice.success, choice.message
            sim.reset(arm_positions=choice.q_pregrasp, remove_objects=True)
            sim.spawn_object(object_id, gx, gy)
            sim.set_head_pan(choice.head_pan)
            sim.run(0.5)
            rgb, _, _ = sim.render()
            seen = [d.tag_id for d in detector.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))]
            if choice.tag not in seen:
                missed.append("%s (%+.3f, %.2f): tag %d predicted, seen %s (%s)"
                              % (object_id, gx, gy, choice.tag, seen, choice.message))
    assert not missed, "; ".join(missed)
