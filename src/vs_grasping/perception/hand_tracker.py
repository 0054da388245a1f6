"""Hand tracker: the pose of the hand point h (`hand_tool`) in the camera optical frame, from the
wrist's AprilTag bundle in one RGB (+ registered depth) image.

    tracker = HandTracker(TagBundle.from_urdf(urdf, 0.04), camera_matrix=K)
    result = tracker.process(rgb, depth=depth, stamp=t)
    if result.ok:
        result.pose          # 4x4 pose of hand_tool in the camera optical frame, m

Frames and units: poses are 4x4 homogeneous matrices in the camera optical frame (z forward,
x right, y down; m). Pixels follow sensor_msgs/CameraInfo (top-left pixel centre at (0, 0)).
Depth images are float metres along the optical axis, NaN (or 0) where invalid (REP-118),
registered to the RGB image.

One pose from every visible tag: each tag's corners give two planar (IPPE) pose hypotheses of the
bundle; every hypothesis is refined by Levenberg-Marquardt over the corners of *all* visible tags
(cv2.solvePnPRefineLM with the bundle geometry) and the best one that shows every visible tag from
its front wins. With two or more tags the wrong ("flipped") hypotheses cannot fit both tags. With a
single tag the two hypotheses fit its four corners almost equally well (the well-known planar
ambiguity: the plate tilted towards or away from the camera by the same angle); they are told
apart, in this order, by
  1. the registered depth: a plane fitted to the depth pixels inside the tag gives the plate's
     normal, and the hypothesis whose tag normal is closer to it is kept (if it is within
     `max_depth_normal_error` and at most half as far off as the other);
  2. the previous pose (if it is at most `prior_max_age` s old): the hypothesis whose rotation
     is nearer to it is kept (if at most half as far as the other's);
  3. the reprojection errors, only if the worse one is `ambiguity_ratio` times the better.
If none decides and the two hypotheses put the hand point more than `ambiguity_tolerance` apart,
the frame is REJECTED rather than risking a flipped pose.
With depth, the plates' measured depth must agree with the chosen pose within
`max_depth_discrepancy` (else REJECTED), and (`depth_refine`) the pose is moved along the viewing
ray of the visible plates so that their predicted depth matches the measured one (median ratio):
this removes most of the range error of small tags and makes h consistent with object points
measured by the same depth sensor. A pose is returned only for the frame it was measured in:
never a stale or NaN pose. With a recent pose (`roi_tracking`), tags are first searched in a
window around its projection (several times faster), then in the whole image.

No ROS here: perception.hand_stream (the marker_tracker node's per-image core) wraps this class.
Log through the injected logger.
"""
import logging
import math
import time
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import cv2
import numpy as np

from vs_grasping.perception.tag_bundle import TagBundle, square_corners
from vs_grasping.perception.tag_detector import (BACKENDS, FAMILIES, REFINEMENTS, TagDetection,
                                                 TagDetector)


class TrackingStatus:
    """Status codes (same values as vs_grasping/HandTracking's constants)."""
    OK = 0
    NOT_SEEN = 1          # no tag of the bundle in the image
    REJECTED = -1         # tags seen but no trustworthy pose; the message says why
    INVALID_INPUT = -2    # malformed image (size, type) or camera model

    NAMES = {0: "OK", 1: "NOT_SEEN", -1: "REJECTED", -2: "INVALID_INPUT"}


@dataclass
class HandTrackerConfig:
    """Settings of the hand tracker (SI units, px where named). Validated by `validate()`.

    tag_family: AprilTag family of the bundle's tags ("36h11").
    tag_backend: the tag detector's quad finder and decoder, "aruco" (OpenCV) or "apriltag"
        (the AprilTag 3 library, python3-apriltag; where it cannot be imported, aruco is used
        with one warning). See perception.tag_detector: apriltag at decimate 2 searches a whole
        frame in about 0.7 of aruco's time but misses tags seen more than ~65 deg off face-on,
        so aruco stays the default (README, issue 18).
    apriltag_decimate: the AprilTag library's quad_decimate (quads found on the image shrunk by
        this factor, decoded at full size; 1 = full size), apriltag backend only.
    corner_refinement: "edges" (sub-pixel edge fit), "subpix" (cv2.cornerSubPix) or "none".
    min_tag_side_px: tags smaller than this in the image are ignored, px.
    min_tag_aspect: tags more foreshortened than this (~cos of the viewing angle) are ignored.
    threshold_window_min_px, threshold_window_max_px: adaptive threshold windows of the aruco
        backend, tried in 10 px steps, px.
    max_view_angle: a pose hypothesis that shows a detected tag from behind or more obliquely
        than this is impossible, rad.
    max_reprojection_error: RMS reprojection error above which the pose is REJECTED, px.
    use_depth_for_flip: resolve the single-tag ambiguity with the depth image when available.
    min_depth_points: depth pixels needed inside a tag for the plane fit.
    max_plane_residual: RMS distance of those pixels from their plane above which the depth
        is not trusted for the flip test, m.
    max_depth_normal_error: the depth plane settles the flip only if the chosen hypothesis's
        tag normal is within this angle of the plane's normal, rad.
    prior_max_age: previous pose older than this is not used (flip test, search window), s.
    ambiguity_ratio: without depth or prior, accept the better single-tag hypothesis only if
        the other's reprojection error is at least this many times larger.
    ambiguity_tolerance: hypotheses whose hand points are closer than this are not ambiguous, m.
    depth_refine: correct the range of the pose with the registered depth.
    max_depth_discrepancy: when the depth measured on the visible plates differs from the
        pose's prediction by more than this (median), the pose is REJECTED, m.
    roi_tracking: search first in a window around the previous pose's projection.
    roi_margin: the window is the projected bundle's box grown by this fraction on each side.
    first_pass_decimate: aruco backend: a whole-image search first looks for tag-like
        quadrilaterals in the image shrunk by this factor, then decodes only around them at full
        size (1 = off; see perception.tag_detector). Off by default: with OpenCV on one thread it
        measured no faster on the rendered wrist views (README, issue 18).
    """
    tag_family: str = "36h11"
    tag_backend: str = "aruco"
    apriltag_decimate: float = 2.0
    corner_refinement: str = "edges"
    min_tag_side_px: float = 10.0
    min_tag_aspect: float = 0.3
    threshold_window_min_px: int = 5
    threshold_window_max_px: int = 15
    max_view_angle: float = math.radians(85.0)
    max_reprojection_error: float = 1.5
    use_depth_for_flip: bool = True
    min_depth_points: int = 20
    max_plane_residual: float = 0.004
    max_depth_normal_error: float = math.radians(20.0)
    prior_max_age: float = 0.5
    ambiguity_ratio: float = 4.0
    ambiguity_tolerance: float = 0.005
    depth_refine: bool = True
    max_depth_discrepancy: float = 0.03
    roi_tracking: bool = True
    roi_margin: float = 0.6
    first_pass_decimate: int = 1

    def validate(self):
        if self.tag_family not in FAMILIES:
            raise ValueError("tag_family must be one of %s, got %r" % (sorted(FAMILIES),
                                                                      self.tag_family))
        if self.tag_backend not in BACKENDS:
            raise ValueError("tag_backend must be one of %s, got %r" % (BACKENDS,
                                                                       self.tag_backend))
        if self.corner_refinement not in REFINEMENTS:
            raise ValueError("corner_refinement must be one of %s, got %r"
                             % (REFINEMENTS, self.corner_refinement))
        if not (isinstance(self.threshold_window_min_px, int)
                and isinstance(self.threshold_window_max_px, int)
                and 3 <= self.threshold_window_min_px <= self.threshold_window_max_px <= 101):
            raise ValueError("threshold_window_min_px / _max_px must be integers with 3 <= min "
                             "<= max <= 101, got %r / %r" % (self.threshold_window_min_px,
                                                             self.threshold_window_max_px))
        checks = [("min_tag_side_px", 4.0, 1000.0), ("min_tag_aspect", 0.0, 1.0),
                  ("max_view_angle", 0.1, math.pi / 2), ("max_reprojection_error", 0.01, 50.0),
                  ("min_depth_points", 3, 100000), ("max_plane_residual", 1e-5, 0.1),
                  ("max_depth_normal_error", 0.01, math.pi / 2),
                  ("prior_max_age", 0.0, 60.0), ("ambiguity_ratio", 1.0, 1000.0),
                  ("ambiguity_tolerance", 0.0, 1.0), ("max_depth_discrepancy", 0.0, 1.0),
                  ("roi_margin", 0.0, 10.0), ("first_pass_decimate", 1, 4),
                  ("apriltag_decimate", 1.0, 4.0)]
        for name, lo, hi in checks:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError("%s must be in [%g, %g], got %r" % (name, lo, hi, v))
        return self


@dataclass
class HandTrackingResult:
    """Outcome for one image.

    status: TrackingStatus code; message: human-readable reason or summary.
    pose: 4x4 pose of hand_tool in the camera optical frame (m) when status is OK, else None.
    bundle_pose: 4x4 pose of the bundle frame (tag 0) in the camera optical frame, or None.
    tag_ids: ids of the tags used. n_corners: corners used (4 per tag).
    reprojection_error: RMS over those corners, px (NaN when no pose was solved).
    flip_check: how the planar ambiguity was settled: "multi_tag", "depth", "prior",
        "reprojection", "unambiguous", or "" when no pose was solved.
    depth_correction: range change applied by depth refinement, m (0 when not applied).
    stamp: the image's time stamp as given to process(), s. time_ms: processing time (wall
        clock), ms; cpu_ms: CPU time of the calling thread in it, ms.
    searched_roi: whether the tags were found in the window around the previous pose.
    """
    status: int
    message: str
    pose: Optional[np.ndarray] = None
    bundle_pose: Optional[np.ndarray] = None
    tag_ids: List[int] = field(default_factory=list)
    n_corners: int = 0
    reprojection_error: float = float("nan")
    flip_check: str = ""
    depth_correction: float = 0.0
    stamp: float = 0.0
    time_ms: float = 0.0
    cpu_ms: float = 0.0
    searched_roi: bool = False

    @property
    def ok(self):
        return self.status == TrackingStatus.OK

    @property
    def status_name(self):
        return TrackingStatus.NAMES.get(self.status, str(self.status))


def _pose_from_rt(rvec, tvec):
    t = np.eye(4)
    t[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))[0]
    t[:3, 3] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return t


def _rt_from_pose(t):
    return cv2.Rodrigues(t[:3, :3])[0], t[:3, 3].reshape(3, 1).copy()


def _to_gray(image):
    """Grey uint8 image of an RGB(A) or grey one (crops with row strides are fine)."""
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    code = cv2.COLOR_RGB2GRAY if image.shape[2] == 3 else cv2.COLOR_RGBA2GRAY
    return cv2.cvtColor(image, code)


def rotation_distance(r1, r2):
    """Angle between two rotation matrices, rad."""
    c = (np.trace(r1.T @ r2) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


class HandTracker:
    """Tracks the tag bundle in a stream of images of one camera (keeps the last good pose as a
    prior, so use one instance per camera; reset() forgets it).

    bundle: TagBundle (tag geometry, tool offset). camera_matrix: 3x3 K (px).
    dist_coeffs: distortion coefficients of the image (OpenCV order; None = rectified).
    config: HandTrackerConfig. logger: logging.Logger-like (debug/info/warning).
    """

    def __init__(self, bundle: TagBundle, camera_matrix, dist_coeffs=None,
                 config: Optional[HandTrackerConfig] = None, logger=None):
        self.bundle = bundle
        self.config = (config or HandTrackerConfig()).validate()
        self.log = logger if logger is not None else logging.getLogger(__name__)
        self.detector = TagDetector(bundle.ids, family=self.config.tag_family,
                                    refinement=self.config.corner_refinement,
                                    min_side_px=self.config.min_tag_side_px,
                                    min_aspect=self.config.min_tag_aspect,
                                    threshold_windows_px=(self.config.threshold_window_min_px,
                                                          self.config.threshold_window_max_px),
                                    decimate=int(self.config.first_pass_decimate),
                                    backend=self.config.tag_backend,
                                    apriltag_decimate=float(self.config.apriltag_decimate),
                                    logger=self.log)
        self._square = square_corners(bundle.tag_size)
        # bundle geometry used for every frame (bundle frame, m)
        self._corners_in_bundle = {i: bundle.object_points(i) for i in bundle.ids}
        self._plate_in_bundle = {i: bundle.plate_points(i, 0.8, 5) for i in bundle.ids}
        self._bundle_in_tag = {i: np.linalg.inv(bundle.tag_pose(i)) for i in bundle.ids}
        self._all_corners = np.concatenate(list(self._corners_in_bundle.values()))
        self._cos_view = math.cos(self.config.max_view_angle)
        self.set_camera(camera_matrix, dist_coeffs)
        self.reset()

    def set_camera(self, camera_matrix, dist_coeffs=None):
        """Change the intrinsics (3x3 K px, distortion coefficients or None)."""
        k = np.asarray(camera_matrix, dtype=np.float64).reshape(3, 3)
        if not (np.all(np.isfinite(k)) and k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] == 1.0):
            raise ValueError("camera_matrix must be a finite 3x3 K with fx, fy > 0, got %s"
                             % (k.tolist(),))
        d = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64)
        if not np.all(np.isfinite(d)):
            raise ValueError("distortion coefficients must be finite")
        self.K, self.D = k, d.reshape(-1)
        self._distorted = bool(np.any(self.D != 0.0))

    def reset(self):
        """Forget the previous pose (prior and search window)."""
        self._prev_pose = None      # bundle pose in the camera frame
        self._prev_stamp = None

    # ------------------------------------------------------------------ main entry
    def process(self, image, depth=None, stamp=None) -> HandTrackingResult:
        """Track the hand in one image.

        image: HxWx3 uint8 RGB or HxW uint8 grey. depth: HxW float metres (NaN/0 invalid),
        registered to the image, or None. stamp: the image's time, s (default: monotonic clock).
        """
        t0, c0 = time.perf_counter(), time.thread_time()
        stamp = time.monotonic() if stamp is None else float(stamp)
        result = self._process(image, depth, stamp)
        result.stamp = stamp
        result.time_ms = (time.perf_counter() - t0) * 1000.0
        result.cpu_ms = (time.thread_time() - c0) * 1000.0
        if result.ok:
            self._prev_pose, self._prev_stamp = result.bundle_pose, stamp
        return result

    def _prior(self, stamp):
        if (self._prev_pose is None
                or not 0.0 <= stamp - self._prev_stamp <= self.config.prior_max_age):
            return None
        return self._prev_pose

    def _process(self, image, depth, stamp):
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim not in (2, 3) or (
                image.ndim == 3 and image.shape[2] not in (3, 4)) or min(image.shape[:2]) < 16:
            return HandTrackingResult(TrackingStatus.INVALID_INPUT,
                                      "image must be HxW or HxWx3 uint8 (at least 16 px), got %s %s"
                                      % (image.dtype, image.shape))
        h, w = image.shape[:2]
        if depth is not None:
            depth = np.asarray(depth)
            if depth.shape != (h, w):
                self.log.warning("hand tracker: depth %s does not match the image %s; ignored"
                                 % (depth.shape, (h, w)))
                depth = None
        prior = self._prior(stamp)
        detections, in_roi = [], False
        if prior is not None and self.config.roi_tracking:
            roi = self._search_window(prior, (h, w))
            if roi is not None:
                x0, y0, x1, y1 = roi
                crop = _to_gray(image[y0:y1, x0:x1])
                detections = self.detector.detect(crop, offset=(x0, y0), image_size=(w, h))
                in_roi = bool(detections)
        if not detections:
            detections = self.detector.detect(_to_gray(image))
        if not detections:
            return HandTrackingResult(TrackingStatus.NOT_SEEN, "no tag of the bundle in the image")
        result = self.estimate(detections, depth, prior)
        result.searched_roi = in_roi
        return result

    # ------------------------------------------------------------------ pose
    def estimate(self, detections: Sequence[TagDetection], depth=None, prior=None):
        """Bundle and hand pose from tag detections (the steps after detection; see module doc).
        prior: 4x4 bundle pose in the camera frame to prefer in the flip test, or None."""
        ids = [d.tag_id for d in detections]
        obj = np.concatenate([self._corners_in_bundle[d.tag_id] for d in detections])
        img = np.concatenate([d.corners for d in detections]).astype(np.float64)
        base = dict(tag_ids=ids, n_corners=len(img))
        # (bundle pose, refine over all corners?): a single tag's two IPPE solutions are already
        # its best fits; with several tags every solution seeds a fit to all corners
        hypotheses = []
        for d in detections:
            ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(self._square, d.corners.astype(np.float64),
                                                      self.K, self.D,
                                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if not ok:
                continue
            tag_in_bundle_inv = self._bundle_in_tag[d.tag_id]
            for r, t in zip(rvecs, tvecs):
                hypotheses.append((_pose_from_rt(r, t) @ tag_in_bundle_inv, len(detections) > 1))
        if prior is not None:
            hypotheses.append((prior.copy(), True))
        candidates = []                                   # (rms px, pose)
        for pose, refine in hypotheses:
            if refine:
                rvec, tvec = _rt_from_pose(pose)
                rvec, tvec = cv2.solvePnPRefineLM(obj, img, self.K, self.D, rvec, tvec)
                pose = _pose_from_rt(rvec, tvec)
            if not np.all(np.isfinite(pose)) or not self._faces_camera(pose, ids):
                continue
            candidates.append((self._rms(pose, obj, img), pose))
        if not candidates:
            return HandTrackingResult(TrackingStatus.REJECTED, "no pose shows the tags %s from "
                                      "the front" % ids, **base)
        candidates.sort(key=lambda c: c[0])
        candidates = self._distinct(candidates)
        if len(detections) > 1 or len(candidates) == 1:
            rms, pose = candidates[0]
            check = "multi_tag" if len(detections) > 1 else "unambiguous"
        else:
            chosen = self._resolve_flip(candidates, detections[0], depth, prior)
            if isinstance(chosen, str):
                return HandTrackingResult(TrackingStatus.REJECTED, chosen, **base)
            (rms, pose), check = chosen
        correction = 0.0
        if depth is not None:
            measured = self._depth_ratio(pose, ids, depth)
            if measured is not None:
                ratio, centroid = measured
                correction = (ratio - 1.0) * float(np.linalg.norm(centroid))
                if abs(correction) > self.config.max_depth_discrepancy:
                    base.update(reprojection_error=rms, flip_check=check)
                    return HandTrackingResult(
                        TrackingStatus.REJECTED, "the depth image puts the tags %.0f mm %s than "
                        "their pose" % (abs(correction) * 1000, "farther" if correction > 0
                                        else "nearer"), **base)
                if self.config.depth_refine:
                    # move the bundle (rotation kept) so that the visible plates' centroid
                    # slides along its viewing ray to the measured depth
                    pose = pose.copy()
                    pose[:3, 3] += (ratio - 1.0) * centroid
                    rms = self._rms(pose, obj, img)
                else:
                    correction = 0.0
        base.update(reprojection_error=rms, flip_check=check, depth_correction=correction,
                    bundle_pose=pose)
        if rms > self.config.max_reprojection_error:
            return HandTrackingResult(TrackingStatus.REJECTED,
                                      "reprojection error %.2f px > %.2f px"
                                      % (rms, self.config.max_reprojection_error), **base)
        tool = pose @ self.bundle.tool_pose
        if not np.all(np.isfinite(tool)) or tool[2, 3] <= 0.0:
            return HandTrackingResult(TrackingStatus.REJECTED, "pose is not finite or behind the "
                                      "camera", **base)
        return HandTrackingResult(TrackingStatus.OK, "tags %s, %.2f px, %s"
                                  % (ids, rms, check), pose=tool, **base)

    def _faces_camera(self, pose, ids):
        for i in ids:
            t = pose @ self.bundle.tag_pose(i)
            to_cam = -t[:3, 3]
            dist = np.linalg.norm(to_cam)
            if t[2, 3] <= 0.0 or dist == 0.0 or t[:3, 2] @ to_cam / dist < self._cos_view:
                return False
        return True

    def _rms(self, pose, obj, img):
        rvec, tvec = _rt_from_pose(pose)
        proj, _ = cv2.projectPoints(obj, rvec, tvec, self.K, self.D)
        return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))

    def _tool_position(self, pose):
        return (pose @ self.bundle.tool_pose)[:3, 3]

    def _distinct(self, candidates):
        """Drop candidates that are the same pose as a better one (hand point within the
        ambiguity tolerance and rotation within 1 deg)."""
        out = []
        for rms, pose in candidates:
            if all(np.linalg.norm(self._tool_position(pose) - self._tool_position(p)) >
                   self.config.ambiguity_tolerance or
                   rotation_distance(pose[:3, :3], p[:3, :3]) > math.radians(1.0)
                   for _, p in out):
                out.append((rms, pose))
        return out

    def _resolve_flip(self, candidates, det, depth, prior):
        """Pick among single-tag hypotheses; returns ((rms, pose), method) or a reject reason."""
        cfg = self.config
        best, second = candidates[0], candidates[1]
        spread = np.linalg.norm(self._tool_position(best[1]) - self._tool_position(second[1]))
        if spread <= cfg.ambiguity_tolerance:
            return best, "unambiguous"
        if depth is not None and cfg.use_depth_for_flip:
            normal = self.depth_normal(det, depth)
            if normal is not None:
                def angle(c):
                    n = (c[1] @ self.bundle.tag_pose(det.tag_id))[:3, 2]
                    return math.acos(max(-1.0, min(1.0, float(n @ normal))))
                near, far = sorted(candidates[:2], key=angle)
                if angle(near) <= cfg.max_depth_normal_error and angle(near) < 0.5 * angle(far):
                    return near, "depth"
                self.log.debug("hand tracker: depth normal does not settle the flip (%.0f vs "
                               "%.0f deg)" % (math.degrees(angle(near)), math.degrees(angle(far))))
        if prior is not None:
            def turn(c):
                return rotation_distance(c[1][:3, :3], prior[:3, :3])
            near, far = sorted(candidates[:2], key=turn)
            if turn(near) < 0.5 * turn(far):
                return near, "prior"
        if second[0] >= cfg.ambiguity_ratio * max(best[0], 1e-3):
            return best, "reprojection"
        return ("ambiguous single-tag pose (tag %d; reprojection %.2f vs %.2f px, hand points "
                "%.0f mm apart; no depth, no recent pose)"
                % (det.tag_id, best[0], second[0], spread * 1000.0))

    # ------------------------------------------------------------------ depth
    def _rays(self, pixels):
        """Unit-z rays (x/z, y/z, 1) of Nx2 pixels, undistorted."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if self._distorted:
            xy = cv2.undistortPoints(pts, self.K, self.D).reshape(-1, 2)
        else:
            xy = (pts.reshape(-1, 2) - self.K[:2, 2]) / [self.K[0, 0], self.K[1, 1]]
        return np.c_[xy, np.ones(len(xy))]

    def depth_normal(self, det: TagDetection, depth):
        """Unit normal (camera frame, pointing towards the camera) of the plane fitted to the
        valid depth pixels inside the tag's black square (shrunk by 15%), or None if there are
        too few pixels or they are not planar within max_plane_residual."""
        c = det.corners
        centre = c.mean(axis=0)
        inner = centre + 0.85 * (c - centre)
        x0, y0 = np.floor(inner.min(axis=0)).astype(int)
        x1, y1 = np.ceil(inner.max(axis=0)).astype(int)
        h, w = depth.shape
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
        if x1 <= x0 or y1 <= y0:
            return None
        mask = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
        cv2.fillConvexPoly(mask, np.round(inner - [x0, y0]).astype(np.int32), 1)
        d = depth[y0:y1 + 1, x0:x1 + 1].astype(np.float64)
        with np.errstate(invalid="ignore"):
            ys, xs = np.nonzero(mask.astype(bool) & (d > 0))       # NaN compares False
        if len(xs) < self.config.min_depth_points:
            return None
        z = d[ys, xs]
        pts = self._rays(np.c_[xs + x0, ys + y0]) * z[:, None]
        centroid = pts.mean(axis=0)
        r = pts - centroid
        evals, evecs = np.linalg.eigh(r.T @ r)                # ascending: [:, 0] = normal
        if math.sqrt(max(evals[0], 0.0) / len(pts)) > self.config.max_plane_residual:
            return None
        n = evecs[:, 0]
        return -n if n @ centroid > 0 else n

    def _depth_ratio(self, pose, ids, depth):
        """(median of measured / predicted depth, centroid in the camera frame (m)) over points on
        the visible plates, or None when fewer than 5 of them have a valid depth."""
        pts = np.concatenate([self._plate_in_bundle[i] for i in ids])
        cam = pts @ pose[:3, :3].T + pose[:3, 3]
        zero = np.zeros(3)
        uv, _ = cv2.projectPoints(cam, zero, zero, self.K, self.D)
        uv = np.round(uv.reshape(-1, 2)).astype(int)
        h, w = depth.shape
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        if inside.sum() < 5:
            return None
        measured = depth[uv[inside, 1], uv[inside, 0]].astype(np.float64)
        valid = np.isfinite(measured) & (measured > 0)
        if valid.sum() < 5:
            return None
        used = cam[inside][valid]
        return float(np.median(measured[valid] / used[:, 2])), used.mean(axis=0)

    def _search_window(self, prior, shape):
        """(x0, y0, x1, y1) px around the projection of all bundle tags at the prior pose."""
        pts = self._all_corners
        cam = pts @ prior[:3, :3].T + prior[:3, 3]
        if np.any(cam[:, 2] <= 0.01):
            return None
        rvec = np.zeros(3)
        uv, _ = cv2.projectPoints(cam, rvec, rvec, self.K, self.D)
        uv = uv.reshape(-1, 2)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        grow = self.config.roi_margin * (hi - lo) + 2.0 * self.config.min_tag_side_px
        lo, hi = lo - grow, hi + grow
        h, w = shape
        x0, y0 = int(max(0, lo[0])), int(max(0, lo[1]))
        x1, y1 = int(min(w, hi[0])), int(min(h, hi[1]))
        if x1 - x0 < 16 or y1 - y0 < 16:
            return None
        return x0, y0, x1, y1
