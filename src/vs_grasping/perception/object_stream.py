"""The object_localizer node's per-image work, without ROS: its parameters, the watch on RGB +
depth pairing (the node pairs them with an approximate stamp synchronizer), one image pair ->
Localization (detector + localizer, the node's status codes for missing camera_info and unusable
images) and the annotated debug image. The node
(nodes/object_localizer.py) converts messages, looks up the hand's pose and publishes.

    params = fill_dataclass(LocalizerParams, yaml.safe_load(open("config/object_localizer.yaml")))
    stream = ObjectStream(params)
    stream.set_target("bottle")
    frame = stream.process((rgb, depth), CameraGeometry.from_camera_info(info), stamp=t)
    frame.localization.point        # g in the camera optical frame, m (or None)

Frames and units as in perception.localizer: g in the camera optical frame (m); images HxWx3
uint8 RGB, depth HxW float32 m registered to it (NaN or 0 invalid).
"""
import os
import threading
from collections import deque
from dataclasses import dataclass, field, fields
from typing import List, Optional

import cv2
import numpy as np

from vs_grasping import PACKAGE_ROOT
from vs_grasping.perception import localizer as loc
from vs_grasping.perception.detector import Detector
from vs_grasping.robot.names import HAND_FRAME

MAX_SYNC_SLOP = 0.5   # s; a larger slop would pair images of different moments at any frame rate


@dataclass
class LocalizerParams:
    """The object_localizer node's parameters (private, read once); see
    config/object_localizer.yaml for units."""
    model: str = "models/vs_grasping_yolo.onnx"
    metadata: str = ""
    target_class: str = ""
    score_threshold: float = 0.25
    nms_iou: float = 0.45
    threads: int = 1
    central_fraction: float = 0.5
    depth_percentile: float = 25.0
    near_side: bool = True
    near_side_percentile: float = 10.0
    near_side_band: float = 0.25
    min_depth_pixels: int = 20
    min_depth: float = 0.1
    max_depth: float = 10.0
    target_tracking: bool = False
    approach_distance: float = 0.15
    gate_distance: float = 0.04
    occlusion_limit: float = 0.25
    reacquire_frames: int = 10
    hold_timeout: float = 2.0
    association_distance: float = 0.06
    switch_margin: float = 0.03
    switch_frames: int = 3
    self_filter_fraction: float = 0.5
    class_vote_fraction: float = 0.5
    hand_frames: List[str] = field(default_factory=lambda: ["hand_visual", HAND_FRAME])
    hand_spheres: List[List[float]] = field(default_factory=lambda: [
        [0.0, 0.0, 0.0, 0.08], [0.0, 0.0, -0.10, 0.07], [0.0, 0.0, -0.20, 0.06]])
    hand_max_age: float = 0.5
    publish_debug_image: bool = False
    max_rate: float = 0.0
    sync_slop: float = 0.02

    def model_path(self):
        return self.model if os.path.isabs(self.model) else os.path.join(PACKAGE_ROOT, self.model)

    def localizer_config(self):
        names = {f.name for f in fields(loc.LocalizerConfig)}
        return loc.LocalizerConfig(**{k: getattr(self, k) for k in names}).validate()

    def validate(self):
        self.localizer_config()
        if not 1 <= int(self.threads) <= 64:
            raise ValueError("~threads must be in [1, 64], got %r" % self.threads)
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError("~score_threshold must be in [0, 1], got %r" % self.score_threshold)
        if not 0.0 < self.nms_iou <= 1.0:
            raise ValueError("~nms_iou must be in (0, 1], got %r" % self.nms_iou)
        if not isinstance(self.hand_frames, list) or not all(isinstance(f, str)
                                                             for f in self.hand_frames):
            raise ValueError("~hand_frames must be a list of frame names")
        if not isinstance(self.hand_spheres, list) or not all(
                isinstance(s, list) and len(s) == 4 and s[3] > 0 for s in self.hand_spheres):
            raise ValueError("~hand_spheres must be a list of [x, y, z, radius] (m, radius > 0)")
        if self.hand_max_age <= 0 or self.max_rate < 0:
            raise ValueError("~hand_max_age must be > 0 s and ~max_rate >= 0 Hz")
        if not 0.0 <= self.sync_slop <= MAX_SYNC_SLOP:
            raise ValueError("~sync_slop must be in [0, %g] s (RGB and depth stamps of one pair "
                             "differ by at most this), got %r" % (MAX_SYNC_SLOP, self.sync_slop))
        return self


class PairWatch:
    """Says when no RGB + depth pair has come for `timeout` s, and why: the approximate stamp
    synchronizer drops, without a word, images whose stamps differ by more than `slop` s.

    Feed it every image (`image("rgb" | "depth", stamp)`, stamp in s) and every pair (`pair(now)`,
    wall time in s); `check(now)` returns a warning once per silence (None otherwise), naming
    what did arrive. `names`: how the warning calls the two streams (the node: topic names).
    Not thread-safe (the node holds a lock)."""

    def __init__(self, timeout=2.0, slop=0.02, names=("RGB", "depth")):
        self.timeout, self.slop, self.names = float(timeout), float(slop), names
        self.since = None             # start of the current silence (wall s)
        self.warned = False
        self._reset()

    def _reset(self):
        self.counts = {"rgb": 0, "depth": 0}
        # the last few stamps of each: the nearest two say what slop would have paired them
        self.stamps = {"rgb": deque(maxlen=10), "depth": deque(maxlen=10)}

    def image(self, kind, stamp):
        self.counts[kind] += 1
        self.stamps[kind].append(float(stamp))

    def pair(self, now):
        self.since, self.warned = now, False
        self._reset()

    def check(self, now):
        if self.since is None:
            self.since = now
        if self.warned or now - self.since < self.timeout:
            return None
        self.warned = True
        (n_rgb, n_depth), (rgb, depth) = self.counts.values(), self.names
        if not n_rgb and not n_depth:
            return "no image on %s or %s for %.1f s (camera driver running? remapped?)" % (
                rgb, depth, self.timeout)
        if not n_rgb or not n_depth:
            missing, present, n = (rgb, depth, n_depth) if not n_rgb else (depth, rgb, n_rgb)
            return "no image on %s for %.1f s, while %d came on %s" % (
                missing, self.timeout, n, present)
        gap = min(abs(a - b) for a in self.stamps["rgb"] for b in self.stamps["depth"])
        return ("%d images on %s and %d on %s in %.1f s, but no pair: their nearest stamps "
                "differ by %.3f s, more than ~sync_slop %.3f s allows (raise it, or check the "
                "driver's clocks)" % (n_rgb, rgb, n_depth, depth, self.timeout, gap, self.slop))


@dataclass
class LocalizedFrame:
    """One image pair's outcome: the Localization, the detector's boxes of the requested class,
    the detector's time on it (ms, 0 when it did not run), and the decoded images and hand
    spheres it used (None when the pair was refused)."""
    localization: loc.Localization
    detections: list = field(default_factory=list)
    detector_ms: float = 0.0
    rgb: Optional[np.ndarray] = None
    depth: Optional[np.ndarray] = None
    hand: Optional[list] = None


class ObjectStream:
    """Detector + stateful localizer of the requested class, one image pair at a time.
    set_target() may be called from another thread than process()."""

    def __init__(self, params: LocalizerParams, logger=None, detector=None):
        self.params = params
        self.detector = detector or Detector(params.model_path(), params.metadata or None,
                                             params.threads, params.score_threshold,
                                             params.nms_iou)
        self.core = loc.ObjectLocalizer(self.detector.class_names, params.localizer_config(),
                                        logger=logger)
        self.lock = threading.Lock()

    def set_target(self, name):
        """Start localizing class `name` ("" stops): (ok, message)."""
        with self.lock:
            return self.core.set_target(name)

    @property
    def target(self):
        with self.lock:
            return self.core.target

    def process(self, images, geometry, stamp, hand=None, base_from_camera=None) -> LocalizedFrame:
        """Localize the target in one RGB + registered depth pair.

        images: (rgb, depth) arrays, or a callable returning them (called only with a camera
        model; its ValueError, e.g. an unusable encoding, gives BAD_INPUT). geometry:
        localizer.CameraGeometry, None before the first camera_info (NO_CAMERA_INFO). stamp: the
        image's time, s. hand: the hand's spheres (localizer.hand_spheres, camera frame), or a
        callable returning them (called after detection), or None. base_from_camera: 4x4 of the
        camera optical frame in base_link at the image's stamp (or a callable returning it, or
        None): the choice among several boxes of the class (localizer's module doc)."""
        tracking = self.params.target_tracking
        if geometry is None:
            return LocalizedFrame(loc.Localization(
                loc.NO_CAMERA_INFO, "no camera_info received yet", self.target,
                target_tracking=tracking))
        try:
            rgb, depth = images() if callable(images) else images
            if rgb.shape[:2] != depth.shape or rgb.shape[:2] != (geometry.height, geometry.width):
                raise ValueError("image %dx%d, depth %dx%d and camera_info %dx%d differ" % (
                    rgb.shape[1], rgb.shape[0], depth.shape[1], depth.shape[0], geometry.width,
                    geometry.height))
        except ValueError as e:
            return LocalizedFrame(loc.Localization(loc.BAD_INPUT, str(e),
                                                   target_tracking=tracking))
        target = self.target
        dets, detector_ms = [], 0.0
        if target and target in self.detector.class_ids:
            dets = self.detector.detect(rgb, classes=[target])
            detector_ms = self.detector.last_timing.total_ms
        spheres = hand() if callable(hand) else hand
        base = base_from_camera() if callable(base_from_camera) else base_from_camera
        with self.lock:
            res = self.core.update(dets, depth, geometry, stamp, spheres, base)
        return LocalizedFrame(res, dets, detector_ms, rgb, depth, spheres)

    def debug_image(self, frame, geometry):
        """The annotated image of a processed frame (see `debug_image`), hand region tinted."""
        mask = loc.hand_mask(geometry, frame.hand, frame.depth.shape) if frame.hand else None
        return debug_image(frame.rgb, frame.detections, frame.localization, mask,
                           self.params.central_fraction)


def debug_image(rgb, dets, result, hand_mask=None, fraction=0.5):
    """Annotated copy of the image: all boxes of the class (thin), the used box (thick) with its
    sampled central region, the hand region tinted, status and g."""
    img = rgb.copy()
    if hand_mask is not None and hand_mask.any():
        img[hand_mask] = (0.5 * img[hand_mask] + [0, 0, 110]).astype(np.uint8)
    for d in dets:
        x1, y1, x2, y2 = (int(round(v)) for v in d.box)
        cv2.rectangle(img, (x1, y1), (x2, y2), (255, 255, 0), 1)
    colour = {loc.DETECTED: (0, 220, 0), loc.HELD: (255, 160, 0), loc.LOCKED: (0, 160, 255)}.get(
        result.status, (255, 0, 0))
    if result.box is not None:
        x1, y1, x2, y2 = (int(round(v)) for v in result.box)
        cv2.rectangle(img, (x1, y1), (x2, y2), colour, 2)
        rows, cols = loc.central_region(result.box, fraction, rgb.shape[:2])
        cv2.rectangle(img, (cols.start, rows.start), (cols.stop - 1, rows.stop - 1), colour, 1)
        cv2.putText(img, "%s %.2f" % (result.class_name, result.score), (x1, max(12, y1 - 4)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    text = result.status_name
    if result.point is not None:
        text += "  g = (%.3f, %.3f, %.3f) m" % tuple(result.point)
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.putText(img, result.message[:90], (6, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1,
                cv2.LINE_AA)
    return img
