"""Object shape measurement (planning/object_shape.py, no ROS master): body radius, height and
handle from synthetic map voxels (the objects' collision shapes quantised to the map's 1.5 cm
voxels) and finer depth-like points, over yaws all around and on a tilted plane."""
import math
import os

import numpy as np
import pytest

from vs_grasping import PACKAGE_ROOT
from vs_grasping.bench.grasp_hold_bench import object_voxels
from vs_grasping.planning.object_shape import (SHAPE_INVALID, SHAPE_OK, SHAPE_PRIOR,
                                               ObjectShapeConfig, measure_object_shape)
from vs_grasping.planning.pregrasp import HorizontalPlane, Plane
from vs_grasping.sim.objects import OBJECTS, visible_surface_point

TABLE = HorizontalPlane(0.74)
VIEW = np.array([-0.05, 0.0])
YAWS = np.arange(12) * 2 * math.pi / 12


def measure(object_id, yaw, centre=(0.62, -0.12), res=0.015, offset=(0.004, 0.011, 0.002)):
    c = np.asarray(centre, float)
    pts = object_voxels(object_id, c, yaw, 0.74, resolution=res, offset=offset)
    g = visible_surface_point(object_id, c, VIEW, 0.74)
    return measure_object_shape(pts, g, TABLE, c - VIEW, OBJECTS[object_id].width / 2, res), c


@pytest.mark.parametrize("object_id", ["tall_mug", "short_mug"])
def test_the_handle_is_found_in_fine_points_at_every_yaw(object_id):
    for yaw in YAWS:
        shape, c = measure(object_id, yaw, res=0.005, offset=(0, 0, 0))
        assert shape.code == SHAPE_OK and shape.handle is not None, (yaw, shape.message)
        err = (shape.handle.angle - yaw + math.pi) % (2 * math.pi) - math.pi
        assert abs(err) < 0.3, (yaw, shape.message)
        assert shape.radius == pytest.approx(OBJECTS[object_id].width / 2, abs=0.005)
        assert shape.height == pytest.approx(OBJECTS[object_id].height, abs=0.01)
        assert np.linalg.norm(shape.centre[:2] - c) < 0.005


@pytest.mark.parametrize("object_id", ["tall_mug", "short_mug"])
def test_the_handle_is_mostly_found_in_the_maps_voxels(object_id):
    """At the map's 1.5 cm voxels the handle (1.2 cm thick) is near the resolution: most yaws,
    and the direction right when found."""
    found = 0
    for yaw in YAWS:
        shape, _ = measure(object_id, yaw)
        if shape.handle is not None:
            err = (shape.handle.angle - yaw + math.pi) % (2 * math.pi) - math.pi
            found += abs(err) < 0.4
    assert found >= 8, found


def test_a_handle_at_the_end_of_the_visible_arc_is_not_swallowed_by_the_body():
    """A simulated sweep's map (test/data/tall_mug_yaw2.1_map.npz: occupied voxel centres near a
    tall mug at yaw 2.1 rad on a 0.65 m table, seen from the head only from the robot's side):
    its handle sticks out at one end of the visible arc. A radius fitted to pass near every cell
    (0.048 m against the true 0.040) took the handle's cells into the body, no handle was found
    and the fingers closed on it (the mug slipped and fell in the lift)."""
    data = np.load(os.path.join(PACKAGE_ROOT, "test", "data", "tall_mug_yaw2.1_map.npz"))
    table = HorizontalPlane(float(data["table_height"]))
    g = data["object_point"]
    sight = g[:2] - data["camera_xy"]
    shape = measure_object_shape(data["occupied"], g, table, sight, 0.04,
                                 float(data["resolution"]))
    assert shape.code == SHAPE_OK and shape.handle is not None, shape.message
    true = math.atan2(data["true_handle"][1], data["true_handle"][0])
    err = (shape.handle.angle - true + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) < 0.3, shape.message
    # the body's radius is the middle of the radii crossing its cells (no longer their lower
    # end, which is biased small): 0.045 m here, where the fitted axis lies 3 mm off the true
    # one; below the 0.048 m of the fit that swallowed the handle
    assert shape.radius == pytest.approx(OBJECTS["tall_mug"].width / 2, abs=0.005), shape.message


@pytest.mark.parametrize("object_id", ["water_bottle", "coffee_cup", "small_bottle", "orange"])
def test_no_handle_on_round_objects(object_id):
    for yaw in YAWS[::3]:
        shape, _ = measure(object_id, yaw)
        assert shape.handle is None, (yaw, shape.message)
        assert shape.radius == pytest.approx(OBJECTS[object_id].width / 2, abs=0.006)


def test_heights_over_a_tilted_plane_and_the_prior_without_points():
    tilt = math.radians(3.0)
    plane = Plane.through([0.62, -0.12, 0.74], [math.sin(tilt), 0.0, math.cos(tilt)])
    c = np.array([0.62, -0.12])
    pts = object_voxels("tall_mug", c, 0.5, 0.74, resolution=0.005)
    g = visible_surface_point("tall_mug", c, VIEW, 0.74)
    shape = measure_object_shape(pts, g, plane, c - VIEW, 0.04, 0.005)
    assert shape.bottom == pytest.approx(plane.height_at(shape.centre), abs=1e-9)
    assert shape.height == pytest.approx(0.12, abs=0.01)
    prior = measure_object_shape(np.zeros((0, 3)), g, TABLE, c - VIEW, 0.04, 0.015)
    assert prior.code == SHAPE_PRIOR and not prior.measured and prior.handle is None
    assert prior.radius == 0.04 and "prior" in prior.message
    bad = measure_object_shape(pts, [np.nan, 0, 0], TABLE, c - VIEW, 0.04, 0.015)
    assert bad.code == SHAPE_INVALID
    with pytest.raises(ValueError, match="handle_margin"):
        ObjectShapeConfig(handle_margin=0.0).validate()
