"""ROS-free cache of the support-surface fit: one RANSAC fit per map state (issue 18).

Why: octomap_builder used to refit the table plane (mapping.support_surface, up to a few hundred
ms of CPU) on every `~get_support_surface` query and on every latched publish, although the
cloud only changes when a depth frame is integrated or the map is cleared. The pregrasp request
waited for that fit (0.15-0.9 s of sim time per grasp). Here the fit of the whole cloud (no query
point) is kept until `invalidate()` says the cloud changed; a query under a point chooses from the
kept fit's candidate patches by the rule of `fit_support_surface`'s step 4 (the highest patch
below the point whose hull, grown by `query_margin`, holds its xy), which does not depend on the
RANSAC steps before it. `refresh()` fits ahead of a query (octomap_builder: when integration is
paused at the sweep's end), so that the query answers at once.

`KeptUntilChanged` keeps any other value of the map the same way (octomap_builder: the occupied
voxel centres of `~get`, whose leaf walk in octomap-python took 2.6-5.4 s of wall time per fetch
in a loaded smoke run, against 40-90 ms for the binary tree and 90-125 ms for the Points).

Threads (SupportSurfaceCache): `invalidate()` may come from the depth callback while a fit runs; that fit's result is
then kept for nobody (its version is old) and the next query fits again. Fits are serialised: a
query that arrives during a fit waits for it instead of starting a second one.
"""
import threading

import numpy as np

from vs_grasping.mapping.support_surface import (INVALID_QUERY, SUCCESS, SupportSurfaceConfig,
                                                 SurfaceFit, choose_patch)


def choose_below(fit, below, config):
    """The SurfaceFit under the query point `below` ((3,) base_link, m) from `fit`, the fit of
    the whole cloud: fit_support_surface's step 4 on its candidates (codes and messages as
    fit_support_surface(points, config, below) gives them for the same cloud)."""
    q = np.asarray(below, float).reshape(-1)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        return SurfaceFit(INVALID_QUERY, "query point must be 3 finite numbers (m), got %r"
                          % (q.tolist(),), points=fit.points)
    if fit.code != SUCCESS:       # NO_POINTS / NO_PLANE: no patch at all, whatever the point
        return fit
    return choose_patch(fit.candidates, q, config, fit.points)


class SupportSurfaceCache:
    """The whole-cloud fit, kept until the cloud changes.

    compute: () -> (SurfaceFit of the whole cloud, context), e.g. octomap_builder's fit with the
    frame count and camera pose read with it; context is handed back with every answer.
    config: the SupportSurfaceConfig of the fit (distance_threshold, query_margin)."""

    def __init__(self, compute, config=None):
        self._compute = compute
        self.config = (config or SupportSurfaceConfig()).validate()
        self._lock = threading.Lock()         # version and kept result
        self._fit_lock = threading.Lock()     # one fit at a time
        self._version = 0                     # bumped by every change of the cloud
        self._kept = None                     # (version, SurfaceFit, context) or None
        self.fits = 0                         # fits computed (for tests and diagnostics)

    def invalidate(self):
        """The cloud changed (a depth frame integrated, the map cleared): the next query fits."""
        with self._lock:
            self._version += 1

    @property
    def fresh(self):
        """True while the kept fit is of the current cloud."""
        with self._lock:
            return self._kept is not None and self._kept[0] == self._version

    def refresh(self):
        """(SurfaceFit of the whole cloud, context), fitting only when the cloud changed since
        the kept fit."""
        with self._fit_lock:
            with self._lock:
                version, kept = self._version, self._kept
            if kept is not None and kept[0] == version:
                return kept[1], kept[2]
            fit, context = self._compute()
            self.fits += 1
            with self._lock:
                # a frame that came during the fit leaves this result stale (version moved on)
                self._kept = (version, fit, context)
            return fit, context

    def query(self, below=None):
        """(SurfaceFit, context): the whole cloud's surface (below None) or the one under the
        point `below` ((3,) base_link, m)."""
        fit, context = self.refresh()
        if below is None:
            return fit, context
        return choose_below(fit, below, self.config), context


class KeptUntilChanged:
    """A value computed from the map (e.g. its occupied voxel centres: octomap-python's leaf
    walk takes seconds of wall time under load), kept until `invalidate()` says the map changed.
    Not locked itself: the caller serialises get() and invalidate() (octomap_builder: under its
    map lock, which also keeps the value and the tree it was computed from in step)."""

    def __init__(self, compute):
        self._compute = compute
        self._value, self._stale = None, True
        self.computes = 0

    def invalidate(self):
        self._stale = True

    @property
    def fresh(self):
        return not self._stale

    def get(self):
        if self._stale:
            self._value, self._stale = self._compute(), False
            self.computes += 1
        return self._value
