"""The marker_tracker node's per-image work, without ROS: its parameters, the tag bundle they
name, and one camera stream's camera_info + images -> HandTrackingResult (status code, message,
hand pose) and debug drawing. The node (nodes/marker_tracker.py) converts messages and publishes;
the perception benchmark times the same path.

    params = fill_dataclass(MarkerTrackerParams, yaml.safe_load(open("config/hand_tracker.yaml")))
    stream = HandStream(load_bundle(params, urdf_xml), params.tracker)
    stream.set_camera_info(camera_info)       # sensor_msgs/CameraInfo (or its fields)
    result = stream.process((rgb, depth), stamp=t)

Frames and units as in perception.hand_tracker: the pose of hand_tool in the camera optical
frame (4x4, m); images HxWx3 uint8 RGB or HxW uint8 grey, depth HxW float32 m (NaN invalid).
"""
import logging
from dataclasses import dataclass, field
from typing import List

import cv2
import numpy as np

from vs_grasping.perception.hand_tracker import (HandTracker, HandTrackerConfig,
                                                 HandTrackingResult, TrackingStatus)
from vs_grasping.perception.tag_bundle import TagBundle
from vs_grasping.robot.names import HAND_FRAME, WRIST_TAG_LINKS


@dataclass
class MarkerTrackerParams:
    """The marker_tracker node's parameters (see config/hand_tracker.yaml for units and meaning)."""
    tag_size: float = 0.04
    tag_family: str = "36h11"
    tag_links: List[str] = field(default_factory=lambda: list(WRIST_TAG_LINKS))
    mount_link: str = "j2s6s300_link_6"
    tool_link: str = HAND_FRAME
    bundle_file: str = ""
    use_depth: bool = True
    sync_slop: float = 0.02
    publish_tf: bool = True
    child_frame: str = "hand_visual"
    debug_image: bool = False
    tracker: HandTrackerConfig = field(default_factory=HandTrackerConfig)

    def validate(self):
        if not (isinstance(self.tag_size, (int, float)) and 0.0 < self.tag_size < 1.0):
            raise ValueError("~tag_size must be in (0, 1) m, got %r" % (self.tag_size,))
        if (not isinstance(self.tag_links, list) or not self.tag_links
                or not all(isinstance(s, str) and s for s in self.tag_links)):
            raise ValueError("~tag_links must be a non-empty list of link names (index = tag id)")
        if not 0.0 <= self.sync_slop <= 1.0:
            raise ValueError("~sync_slop must be in [0, 1] s, got %r" % (self.sync_slop,))
        if not self.child_frame:
            raise ValueError("~child_frame must not be empty")
        self.tracker.tag_family = self.tag_family
        self.tracker.validate()
        return self


def load_bundle(params, robot_description=None, logger=None):
    """The TagBundle the parameters name: ~bundle_file if set, else the fixed joints of
    `robot_description` (URDF XML) from mount_link to the tag links and the tool link."""
    if params.bundle_file:
        bundle = TagBundle.from_yaml(params.bundle_file)
        if abs(bundle.tag_size - params.tag_size) > 1e-9:
            (logger or logging.getLogger(__name__)).warning(
                "marker_tracker: bundle file tag size %.4f m overrides ~tag_size %.4f m",
                bundle.tag_size, params.tag_size)
        return bundle
    if robot_description is None:
        raise ValueError("no robot_description to read the tag bundle from (or set ~bundle_file)")
    return TagBundle.from_urdf(robot_description, params.tag_size,
                               tag_links=dict(enumerate(params.tag_links)),
                               mount_link=params.mount_link, tool_link=params.tool_link)


class HandStream:
    """One camera stream of the hand tracker: the camera model from camera_info, then per image a
    HandTrackingResult; INVALID_INPUT before the first camera_info and for images the tracker
    cannot take. Not thread-safe (the node serialises its callbacks).

    bundle: TagBundle. config: HandTrackerConfig. logger: logging.Logger-like.
    tracker: the HandTracker, made on the first camera model (None before).
    image: the last image decoded by process() (what debug_image draws on).
    """

    def __init__(self, bundle, config=None, logger=None):
        self.bundle = bundle
        self.config = config or HandTrackerConfig()
        self.log = logger if logger is not None else logging.getLogger(__name__)
        self.tracker = None
        self.image = None
        self._camera_key = None

    def set_camera_info(self, info):
        """Take the intrinsics of a sensor_msgs/CameraInfo (or an object with its fields): K and D
        through image_geometry's PinholeCameraModel (binning and ROI applied). Returns False when
        K, D and the size are unchanged; ValueError for an unusable camera model (kept: the
        previous one)."""
        key = (tuple(info.K), tuple(info.D), info.width, info.height)
        if key == self._camera_key:
            return False
        from image_geometry import PinholeCameraModel
        model = PinholeCameraModel()
        model.fromCameraInfo(info)
        d = model.distortionCoeffs()
        self.set_camera(np.asarray(model.intrinsicMatrix(), dtype=np.float64),
                        None if d is None else np.asarray(d, dtype=np.float64).reshape(-1))
        self._camera_key = key
        return True

    def set_camera(self, camera_matrix, dist_coeffs=None):
        """Take a 3x3 K (px) and distortion coefficients (OpenCV order; None = rectified)."""
        if self.tracker is None:
            self.tracker = HandTracker(self.bundle, camera_matrix, dist_coeffs, self.config,
                                       self.log)
        else:
            self.tracker.set_camera(camera_matrix, dist_coeffs)

    def process(self, images, stamp=None) -> HandTrackingResult:
        """Track the hand in one image. images: (image, depth or None) as HandTracker.process
        takes them, or a callable returning that pair: it is called only once a camera model is
        known, and its ValueError (an image that cannot be decoded) gives INVALID_INPUT with
        that message. stamp: the image's time, s."""
        self.image = None
        if self.tracker is None:
            return HandTrackingResult(TrackingStatus.INVALID_INPUT, "no camera_info yet")
        try:
            image, depth = images() if callable(images) else images
            if image.dtype != np.uint8 or (depth is not None and depth.ndim != 2):
                raise ValueError("RGB must be rgb8/bgr8/mono8 and depth 32FC1/16UC1")
        except ValueError as e:
            return HandTrackingResult(TrackingStatus.INVALID_INPUT, str(e))
        self.image = image
        return self.tracker.process(image, depth, stamp=stamp)

    def debug_image(self, result, image=None):
        """HxWx3 uint8 RGB copy of `image` (default: the last one processed) with the seen tags'
        outlines at the bundle pose, the hand axes when OK, and the status written on it."""
        image = self.image if image is None else image
        img = np.ascontiguousarray(np.dstack([image] * 3) if image.ndim == 2 else image.copy())
        colour = (0, 200, 0) if result.ok else (220, 0, 0)
        k, d = self.tracker.K, self.tracker.D
        if result.bundle_pose is not None:
            for i in result.tag_ids:
                pts = self.bundle.object_points(i)
                cam = pts @ result.bundle_pose[:3, :3].T + result.bundle_pose[:3, 3]
                uv, _ = cv2.projectPoints(cam, np.zeros(3), np.zeros(3), k, d)
                cv2.polylines(img, [np.round(uv).astype(np.int32)], True, colour, 1)
        if result.ok:
            r, _ = cv2.Rodrigues(result.pose[:3, :3])
            cv2.drawFrameAxes(img, k, d, r, result.pose[:3, 3], 0.03)
        cv2.putText(img, "%s %s" % (result.status_name, result.message[:60]), (5, 15),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)
        return img

