"""The standing-pose count with the measured object shape (issue 19 stretch of issue 14): the
shape moves with the base, and a candidate whose fingers come near the handle does not count."""
import math

import numpy as np
import pytest

from vs_grasping.bench.grasp_hold_bench import object_voxels
from vs_grasping.planning import standing_pose
from vs_grasping.planning.object_shape import measure_object_shape
from vs_grasping.planning.pregrasp import (HorizontalPlane, PregraspConfig, PregraspSelector,
                                           centre_height_from_map)
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.objects import OBJECTS, TableSpec, visible_surface_point
from vs_grasping.sim.simulator import SimConfig

TABLE = TableSpec().height


@pytest.fixture(scope="module")
def selector(urdf):
    return PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(),
                            seeds=[load_named_poses()["ready"]])


def mug(selector, yaw):
    """(g at the map's centre height, measured shape) of the tall mug at grid (0, 0.10)."""
    go = SimConfig().grid_origin
    centre = np.array([go[0] + 0.10, go[1] + 0.0])
    plane = HorizontalPlane(TABLE)
    g = visible_surface_point("tall_mug", centre, selector.head.pan_axis_xy, TABLE)
    vox = object_voxels("tall_mug", centre, yaw, TABLE, 0.015, offset=(0.004, 0.011, 0.002))
    shape = measure_object_shape(vox, g, plane, centre - selector.head.pan_axis_xy,
                                 OBJECTS["tall_mug"].width / 2, 0.015)
    height = centre_height_from_map(vox, centre, 0.06, plane, 0.015)
    return np.r_[g[:2], height], shape


def test_the_shape_moves_with_the_base(selector):
    _, shape = mug(selector, 2.1)
    assert shape.handle is not None, shape.message
    pose = standing_pose.StandingPose(0.10, 0.20, 0.5)
    moved = standing_pose.transform_shape(shape, pose)
    err = (moved.handle.angle - (shape.handle.angle - 0.5) + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) < 1e-9
    assert np.allclose(moved.centre, standing_pose.transform_point(shape.centre, pose))
    assert moved.radius == shape.radius and moved.top == shape.top
    # the handle's box centre is inside both; a point beside the body stays beside it
    for p, inside in ((shape.handle.centre, True),
                      (shape.centre + [0.0, 0.0, 0.3], False)):
        assert shape.contains(p, 0.0)[0] == inside
        assert moved.contains(standing_pose.transform_point(p, pose), 0.0)[0] == inside
    assert standing_pose.transform_shape(None, pose) is None


def test_choose_standing_pose_passes_each_pose_its_shape(selector):
    g, shape = mug(selector, 2.1)
    seen = []

    def count(point, plane, moved):
        seen.append((point, moved))
        return 1
    standing_pose.choose_standing_pose(g, HorizontalPlane(TABLE), [0.36, -0.7], [0.36, 0.7],
                                       count, shape=shape)
    assert len(seen) > 1
    for point, moved in seen:
        # the object's point and its axis keep their offset whatever the pose
        assert np.allclose(np.linalg.norm((moved.centre - point)[:2]),
                           np.linalg.norm((shape.centre - g)[:2]))
    # without a shape the two-argument count is kept
    standing_pose.choose_standing_pose(g, HorizontalPlane(TABLE), [0.36, -0.7], [0.36, 0.7],
                                       lambda point, plane: 1)


def test_near_handle_candidates_do_not_count(selector):
    """Tall mug with its handle to the robot's right (yaw -1.8: only fallbacks here): none of
    the first 40 candidates counts with the shape, some do without it; with the handle
    behind the body (yaw 0) candidates count with the shape too."""
    plane = HorizontalPlane(TABLE)
    g, shape = mug(selector, -1.8)
    assert shape.handle is not None, shape.message
    with_shape = selector.count_qualifying(g, 0.04, plane, cap=5, max_evaluated=40,
                                           shape=shape)[0]
    without = selector.count_qualifying(g, 0.04, plane, cap=5, max_evaluated=40)[0]
    assert with_shape == 0 < without
    g, shape = mug(selector, 0.0)
    assert selector.count_qualifying(g, 0.04, plane, cap=5, max_evaluated=40,
                                     shape=shape)[0] > 0
