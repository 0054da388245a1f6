"""bench_grasp_hold's synthetic map and tallies (bench/grasp_hold_bench.py, no simulator): the
map is OctoMap's grid as the stack keys it (voxel faces at multiples of the resolution in
base_link), and the per-direction counts."""
import numpy as np
import pytest

from vs_grasping.bench.grasp_hold_bench import MAP_OFFSET, _tally, object_voxels, offset_name
from vs_grasping.planning.object_shape import measure_object_shape
from vs_grasping.planning.pregrasp import HorizontalPlane
from vs_grasping.sim.objects import OBJECTS, visible_surface_point

TABLE = 0.74
CENTRE = np.array([0.6, -0.1])
VIEW = np.array([-0.05, 0.0])


def espresso_top(offset):
    vox = object_voxels("espresso_cup", CENTRE, 0.0, TABLE, 0.015, offset=offset)
    g = visible_surface_point("espresso_cup", CENTRE, VIEW, TABLE)
    shape = measure_object_shape(vox, g, HorizontalPlane(TABLE), CENTRE - VIEW, 0.03, 0.015)
    return shape.top - TABLE


def test_the_synthetic_map_is_keyed_as_octomap_keys_the_stacks_map():
    """OctoMap puts voxel faces at multiples of the resolution in the map frame (base_link):
    the espresso cup's rim (0.795 m) lies on a face, and the map's top (its top voxel's lower
    face) is the rim. The grid moved by 2 mm in z (the bench's old offset) put the rim inside
    a voxel whose lower face is 13 mm lower: every candidate's table-clearance raise then came
    above top - top_margin (fingers_hit_table: 432) and the bench held the cup 0 of 28 times,
    where the stack grasps it."""
    assert tuple(MAP_OFFSET) == (0.0, 0.0, 0.0)
    vox = object_voxels("water_bottle", CENTRE, 0.0, TABLE, 0.015)
    faces = (vox - 0.0075) / 0.015
    assert np.allclose(faces, np.round(faces), atol=1e-6)
    assert espresso_top(MAP_OFFSET) == pytest.approx(OBJECTS["espresso_cup"].height, abs=0.002)
    assert espresso_top((0.004, 0.011, 0.002)) < OBJECTS["espresso_cup"].height - 0.01


def test_offsets_are_named_and_tallied_by_direction():
    assert offset_name(np.zeros(3), 0.007) == "none"
    assert offset_name(np.array([0.0, -0.007, 0.0]), 0.007) == "-y"
    assert offset_name(np.array([0.0, 0.0, 0.007]), 0.007) == "+z"
    by = {}
    _tally(by, np.array([0.007, 0.0, 0.0]), 0.007, True)
    _tally(by, np.array([0.007, 0.0, 0.0]), 0.007, False)
    _tally(by, np.zeros(3), 0.007, True)
    assert by == {"+x": [1, 2], "none": [1, 1]}
