"""The support-surface cache (mapping.surface_cache), no ROS master: a query under a point gives
what a fresh fit under that point gives; one fit per cloud state (refit after new depth or a
clear, none otherwise, none kept from a fit that a change overtook)."""
import threading

import numpy as np

from test_support_surface import scene     # the synthetic table scene of the fit's tests
from vs_grasping.mapping.octomap_core import OctomapConfig, OctomapCore
from vs_grasping.mapping.support_surface import (INVALID_QUERY, NO_POINTS, NONE_BELOW, SUCCESS,
                                                 SupportSurfaceConfig, fit_support_surface)
from vs_grasping.mapping.surface_cache import KeptUntilChanged, SupportSurfaceCache, choose_below


def same_fit(a, b):
    assert (a.code, a.message, a.points) == (b.code, b.message, b.points)
    assert (a.surface is None) == (b.surface is None)
    if a.surface is not None:
        np.testing.assert_array_equal(a.surface.normal, b.surface.normal)
        assert a.surface.offset == b.surface.offset
        np.testing.assert_array_equal(a.surface.hull, b.surface.hull)


def test_query_under_a_point_equals_a_fresh_fit_under_it():
    cfg = SupportSurfaceConfig(min_height=-0.1)        # the floor in range: a second plane
    pts, obj, bottom = scene(0.74)
    whole = fit_support_surface(pts, cfg)
    tray = [1.0, 0.15, 0.74 + 0.05 + 0.04]
    beside_on_floor = [0.2, 0.8, 0.3]
    far_above_nothing = [0.2, 0.9, -0.5]               # below the floor: nothing under it
    for below in (obj, bottom, tray, beside_on_floor, far_above_nothing, [0.2, np.nan, 1.0]):
        same_fit(choose_below(whole, below, cfg), fit_support_surface(pts, cfg, below))
    codes = [choose_below(whole, b, cfg).code for b in (obj, tray, far_above_nothing,
                                                        [0.2, np.nan, 1.0])]
    assert codes == [SUCCESS, SUCCESS, NONE_BELOW, INVALID_QUERY]
    # no points at all: the whole fit's NO_POINTS whatever the point (a bad one is still bad)
    empty = fit_support_surface(np.zeros((0, 3)), cfg)
    for below in (obj, [np.inf, 0, 0]):
        same_fit(choose_below(empty, below, cfg),
                 fit_support_surface(np.zeros((0, 3)), cfg, below))


class CountingCloud:
    """A cloud that changes on demand and counts the fits of it."""

    def __init__(self):
        self.points = np.zeros((0, 3))
        self.calls = 0
        self.during_fit = None       # called inside the next fit (a frame arriving meanwhile)

    def compute(self):
        self.calls += 1
        pts = self.points
        if self.during_fit is not None:
            hook, self.during_fit = self.during_fit, None
            hook()
        return fit_support_surface(pts), len(pts)


def test_one_fit_per_cloud_state():
    cloud = CountingCloud()
    cache = SupportSurfaceCache(cloud.compute)
    assert not cache.fresh
    fit, n = cache.query()
    assert fit.code == NO_POINTS and n == 0 and cloud.calls == 1
    pts, obj, _ = scene(0.74)
    # new depth: the next query fits again, and later queries (any point) do not
    cloud.points = pts
    cache.invalidate()
    assert not cache.fresh
    fit, n = cache.query(obj)
    assert fit.code == SUCCESS and n == len(pts) and cloud.calls == 2
    for below in (None, obj, [1.0, 0.15, 0.84], obj):
        cache.query(below)
    assert cloud.calls == 2 and cache.fits == 2 and cache.fresh
    same_fit(cache.query(obj)[0], fit_support_surface(pts, below=obj))
    # refresh ahead of the query (integration paused): the query then reuses it
    cloud.points = pts[: len(pts) // 2]
    cache.invalidate()
    cache.refresh()
    assert cloud.calls == 3 and cache.fresh
    assert cache.query(obj)[1] == len(pts) // 2 and cloud.calls == 3
    # a clear: the empty cloud is fitted again
    cloud.points = np.zeros((0, 3))
    cache.invalidate()
    assert cache.query(obj)[0].code == NO_POINTS and cloud.calls == 4


def test_a_frame_during_the_fit_leaves_it_stale():
    cloud = CountingCloud()
    cache = SupportSurfaceCache(cloud.compute)
    pts, obj, _ = scene(0.74)
    cloud.points = pts

    def frame_arrives():
        cloud.points = pts[: len(pts) // 3]
        cache.invalidate()
    cloud.during_fit = frame_arrives
    cache.invalidate()
    _, n = cache.query(obj)
    assert n == len(pts)                 # the answer is of the cloud the fit read...
    assert not cache.fresh               # ...but it is not kept for the changed cloud
    _, n = cache.query(obj)
    assert n == len(pts) // 3 and cloud.calls == 2


def test_concurrent_queries_share_one_fit():
    started, release = threading.Event(), threading.Event()
    calls = []

    def slow_compute():
        calls.append(1)
        started.set()
        release.wait(5.0)
        return fit_support_surface(np.zeros((0, 3))), None
    cache = SupportSurfaceCache(slow_compute)
    results = []
    first = threading.Thread(target=lambda: results.append(cache.refresh()))
    first.start()
    assert started.wait(5.0)
    second = threading.Thread(target=lambda: results.append(cache.query()))
    second.start()
    release.set()
    first.join(5.0)
    second.join(5.0)
    assert len(results) == 2 and len(calls) == 1


def test_octomap_core_wiring_refits_after_depth_and_clear():
    """The node's rule on the real core: invalidate on integrate and clear, not on an exclusion
    (the exclusion regions do not apply to the support cloud)."""
    core = OctomapCore(OctomapConfig())
    cache = SupportSurfaceCache(lambda: (core.support_surface(), core.support.frames),
                                core.config.support_surface)
    pts, obj, _ = scene(0.74)
    core.support.add_points(pts)
    cache.invalidate()
    fit, frames = cache.query(obj)
    assert fit.code == SUCCESS and frames == 1
    core.exclude_sphere(obj, 0.1)         # the node does not invalidate here
    assert cache.query(obj)[0].surface is fit.surface and cache.fits == 1
    core.clear()
    cache.invalidate()
    fit, frames = cache.query(obj)
    assert fit.code == NO_POINTS and frames == 0 and cache.fits == 2


def test_occupied_centres_kept_until_the_map_changes():
    """The node's map-fetch rule on the real core: integrate, clear and exclude invalidate."""
    core = OctomapCore(OctomapConfig(resolution=0.05))
    kept = KeptUntilChanged(core.occupied_centres)
    assert len(kept.get()) == 0 and kept.computes == 1
    pts = np.array([[0.8, 0.0, 0.74], [0.9, 0.1, 0.74], [0.6, -0.2, 0.9]])
    core.insert_points(pts, np.array([0.0, 0.0, 1.4]), max_range=2.5)
    assert len(kept.get()) == 0 and kept.computes == 1       # not told: the old value
    kept.invalidate()
    assert len(kept.get()) == 3 and kept.computes == 2
    kept.get()
    assert kept.computes == 2 and kept.fresh
    core.exclude_sphere([0.6, -0.2, 0.9], 0.05)
    kept.invalidate()
    np.testing.assert_allclose(np.sort(kept.get()[:, 0]), [0.8, 0.9], atol=0.026)   # voxel centres
    core.clear()
    kept.invalidate()
    assert len(kept.get()) == 0 and kept.computes == 4
