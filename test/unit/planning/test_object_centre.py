"""The grasp centre from recorded sweeps (no simulator, no master): the map around each object and
the localizer's g, as bench_object_centre recorded them (test/data/centre_bench_maps.npz: 8
objects x 3 table positions x 2 yaws; the occupied voxel centres near the object, the support
plane, g measured with the near-side statistic and with the reference z percentile, and the
truth, which only the test reads).

The centre is what PregraspSelector.object_centre makes of it: g moved by the measured body
radius along the horizontal line of sight from the head's pan axis. Before this measurement
(z-percentile g, each layer's smallest crossing radius) the water bottle's centre lay 12 mm
short of its axis (the soak's 12-18 mm), the tall mug's 8 mm.
"""
import os
from collections import defaultdict

import numpy as np
import pytest

from vs_grasping import PACKAGE_ROOT
from vs_grasping.planning.object_shape import measure_object_shape
from vs_grasping.planning.pregrasp import Plane, centre_height_from_map

DATA = os.path.join(PACKAGE_ROOT, "test", "data", "centre_bench_maps.npz")


def load():
    raw = np.load(DATA)
    cases = defaultdict(dict)
    for key in raw.files:
        name, field = key.split("/")
        cases[name][field] = raw[key]
    return cases


def centre_errors(case, g_key="g_near_side"):
    """(along, across, radius error) m: the grasp centre minus the true axis along and across
    the line of sight, the measured radius minus the true one."""
    plane = Plane(case["normal"], float(case["offset"]))
    occ, res, prior = case["occupied"].astype(float), float(case["resolution"]), float(case["prior"])
    g = case[g_key].copy()
    sight = g[:2] - case["pan_axis_xy"]
    sight /= np.linalg.norm(sight)
    height = centre_height_from_map(occ, g + prior * np.r_[sight, 0.0], prior + 0.02, plane, res)
    if height is not None and abs(height - g[2]) > 0.005:
        g[2] = height                              # as the pregrasp pipeline does
    shape = measure_object_shape(occ, g, plane, sight, prior, res)
    assert shape.measured, shape.message
    centre = g[:2] + shape.radius * sight
    off = centre - case["truth"][:2]
    return (float(off @ sight), float(off @ np.array([-sight[1], sight[0]])),
            shape.radius - float(case["true_radius"]))


@pytest.fixture(scope="module")
def per_object():
    out = defaultdict(list)
    for name, case in sorted(load().items()):
        out[name.split("_+")[0].split("_-")[0]].append((centre_errors(case),
                                                        centre_errors(case, "g_z_percentile")))
    return out


def test_every_object_class_was_recorded(per_object):
    assert sorted(per_object) == sorted(["water_bottle", "tall_mug", "coffee_cup", "espresso_cup",
                                         "orange", "small_bottle", "short_mug", "paper_cup"])
    assert all(len(v) == 6 for v in per_object.values())


def test_the_grasp_centre_lies_within_a_few_millimetres_along_the_line_of_sight(per_object):
    for name, recs in per_object.items():
        along = np.array([r[0][0] for r in recs])
        assert abs(np.median(along)) <= 0.004, (name, np.round(1000 * along, 1))
        assert np.max(np.abs(along)) <= 0.0075, (name, np.round(1000 * along, 1))
    bottles = np.array([r[0][0] for r in per_object["water_bottle"]])
    assert abs(np.median(bottles)) <= 0.002 and np.max(np.abs(bottles)) <= 0.003, bottles


def test_the_body_radius_is_not_biased_small(per_object):
    """Each layer's radius is the middle of those crossing its cells (the smallest, before, took
    the bottle's 32.5 mm for 28-31 mm)."""
    radius = np.array([r[0][2] for recs in per_object.values() for r in recs])
    assert abs(np.median(radius)) <= 0.0015, np.round(1000 * radius, 1)
    bottles = np.array([r[0][2] for r in per_object["water_bottle"]])
    assert np.all(np.abs(bottles) <= 0.002), np.round(1000 * bottles, 1)


def test_the_reference_z_percentile_puts_the_bottles_centre_a_centimetre_short(per_object):
    """The part the localizer's near side removes: with the recorded z-percentile g the same
    maps and fit put the bottle's centre ~1 cm towards the robot."""
    before = np.array([r[1][0] for r in per_object["water_bottle"]])
    after = np.array([r[0][0] for r in per_object["water_bottle"]])
    assert np.median(before) < -0.007, np.round(1000 * before, 1)
    assert abs(np.median(after)) < abs(np.median(before)) / 4, (before, after)
