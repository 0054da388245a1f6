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


def _recorded_sweeps():
    """{name: case} of the recorded sweep maps (test/data/centre_bench_maps.npz: the map the
    stack's sweep made and the localizer's g, 8 objects x 3 table places x yaws 0 and 2.1)."""
    raw = np.load(os.path.join(PACKAGE_ROOT, "test", "data", "centre_bench_maps.npz"))
    cases = {}
    for key in raw.files:
        name, field = key.split("/")
        cases.setdefault(name, {})[field] = raw[key]
    return cases


def _measure_recorded(case, config=None):
    from vs_grasping.planning.pregrasp import centre_height_from_map
    plane = Plane(case["normal"], float(case["offset"]))
    occ, res, prior = case["occupied"].astype(float), float(case["resolution"]), float(case["prior"])
    g = case["g_near_side"].copy()
    sight = g[:2] - case["pan_axis_xy"]
    sight /= np.linalg.norm(sight)
    height = centre_height_from_map(occ, g + prior * np.r_[sight, 0.0], prior + 0.02, plane, res)
    if height is not None and abs(height - g[2]) > 0.005:
        g[2] = height                              # as the pregrasp pipeline does
    return measure_object_shape(occ, g, plane, sight, prior, res, config)


def test_no_handle_on_a_sphere_at_any_grid_phase_or_place():
    """A sphere's pole layers change radius within one voxel layer: cells there lie outside
    their own layer's circle though never outside the body. With min_handle_points 2 and no
    extent test, 33 of 240 orange maps (5 grid phases x 4 places x 12 yaws) had a 'handle'."""
    phases = [(0, 0, 0), (0.004, 0.011, 0.002), (0.0075, 0.0075, 0.0075), (0.011, 0.003, 0.01)]
    for phase in phases:
        for centre in ((0.62, -0.12), (0.5, -0.225), (0.7, 0.025)):
            for yaw in YAWS[::2]:
                shape, _ = measure("orange", yaw, centre=centre, offset=phase)
                assert shape.measured and shape.handle is None, (phase, centre, yaw,
                                                                 shape.message)


def test_the_old_handle_rule_finds_a_false_handle_on_a_sphere():
    """The test above can fail: without the extent test and with 2 points, a sphere's map gets
    a handle (the orange at grid phase 0 at (0.5, -0.225))."""
    loose = ObjectShapeConfig(min_handle_points=2, min_handle_extent=-0.05)
    hits = 0
    for phase in [(0, 0, 0), (0.004, 0.011, 0.002), (0.0075, 0.0075, 0.0075),
                  (0.011, 0.003, 0.01), (0.002, 0.007, 0.013)]:
        for centre in ((0.62, -0.12), (0.5, -0.225), (0.7, 0.025), (0.6, -0.1)):
            c = np.asarray(centre, float)
            for yaw in YAWS:
                pts = object_voxels("orange", c, yaw, 0.74, resolution=0.015, offset=phase)
                g = visible_surface_point("orange", c, VIEW, 0.74)
                s = measure_object_shape(pts, g, TABLE, c - VIEW, 0.0375, 0.015, loose)
                hits += s.handle is not None
    assert hits > 0


@pytest.mark.parametrize("object_id", ["tall_mug", "short_mug"])
def test_a_mugs_handle_is_found_at_its_bearing_at_every_grid_phase(object_id):
    """The robust rule keeps the mugs' handles: at the map's 1.5 cm voxels, most yaws at every
    grid phase, none at a wrong bearing, and each sticking out of the body."""
    for phase in [(0, 0, 0), (0.004, 0.011, 0.002), (0.0075, 0.0075, 0.0075)]:
        found = 0
        for yaw in YAWS:
            shape, _ = measure(object_id, yaw, offset=phase)
            if shape.handle is None:
                continue
            err = (shape.handle.angle - yaw + math.pi) % (2 * math.pi) - math.pi
            assert abs(err) < 0.4, (phase, yaw, shape.message)
            assert shape.handle.points >= 4 and shape.handle.extent >= 0.003, shape.message
            found += 1
        assert found >= 9, (phase, found)


def test_recorded_sweeps_a_handle_only_on_the_mugs_and_at_their_bearing():
    """On the maps the stack's sweep made: no handle on the round objects (the orange at
    (0.125, 0.20) had one of 2-3 voxels with min_handle_points 2), the mugs' handles where the
    sweep saw them (yaw 2.1: the handle on the robot's side) at their true bearing."""
    cases = _recorded_sweeps()
    mugs = 0
    for name, case in sorted(cases.items()):
        object_id = name.split("_+")[0].split("_-")[0]
        yaw = float(name.rsplit("_", 1)[1])
        shape = _measure_recorded(case)
        assert shape.measured, (name, shape.message)
        if object_id not in ("tall_mug", "short_mug"):
            assert shape.handle is None, (name, shape.message)
            continue
        if shape.handle is not None:
            err = (shape.handle.angle - yaw + math.pi) % (2 * math.pi) - math.pi
            assert abs(err) < 0.4, (name, shape.message)
            mugs += 1
    assert mugs >= 5, mugs
    loose = ObjectShapeConfig(min_handle_points=2, min_handle_extent=-0.05)
    assert _measure_recorded(cases["orange_+0.125_0.20_0.0"], loose).handle is not None
