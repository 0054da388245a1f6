"""object_localizer: YOLO detector + registered depth -> target point g of a requested class.

Thin node over vs_grasping.perception.detector (ONNX Runtime) and .localizer (depth percentile,
ray, approach handling); see those modules for the algorithm. Parameters are private, read once
and validated at start (config/object_localizer.yaml documents each with its unit); a missing or
malformed model stops the node with a fatal message.

Subscribes (relative names, remappable):
  camera/rgb/image_raw               sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8)
  camera/depth_registered/image_raw  sensor_msgs/Image (32FC1 m or 16UC1 mm), registered to RGB
  camera/rgb/camera_info             sensor_msgs/CameraInfo
  object_localizer/target_class      std_msgs/String: class to localize ("" stops); the grasp
                                     manager's "start localizer for class X"
  tf                                 the hand's pose (~hand_frames) for occlusion / approach
Publishes:
  object_localizer/detection         vs_grasping/ObjectDetection, one per processed image
  object_localizer/target_point      geometry_msgs/PointStamped, g in the camera optical frame
                                     (the image's frame and stamp), whenever a point exists
  tf  <camera optical frame> -> target_object  (same point, identity rotation)
  object_localizer/debug_image       sensor_msgs/Image rgb8, annotated (~publish_debug_image)
"""
import threading
import time
from dataclasses import dataclass, field, fields
from typing import List

import cv2
import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Point, PointStamped, Pose, Quaternion, TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

from vs_grasping import PACKAGE_ROOT
from vs_grasping.msg import ObjectDetection
from vs_grasping.nodes.conversions import pose_to_matrix
from vs_grasping.perception import localizer as loc
from vs_grasping.perception.detector import Detector, ModelError
from vs_grasping.perception.image_codec import depth_from_msg, rgb_from_msg, rgb_to_msg_fields

TARGET_FRAME = "target_object"


@dataclass
class LocalizerParams:
    """Node parameters (private, read once); see config/object_localizer.yaml for units."""
    model: str = "models/vs_grasping_yolo.onnx"
    metadata: str = ""
    target_class: str = ""
    score_threshold: float = 0.25
    nms_iou: float = 0.45
    threads: int = 1
    central_fraction: float = 0.5
    depth_percentile: float = 25.0
    min_depth_pixels: int = 20
    min_depth: float = 0.1
    max_depth: float = 10.0
    target_tracking: bool = False
    approach_distance: float = 0.15
    gate_distance: float = 0.04
    occlusion_limit: float = 0.25
    reacquire_frames: int = 10
    hold_timeout: float = 2.0
    hand_frames: List[str] = field(default_factory=lambda: ["hand_visual", "hand_tool"])
    hand_spheres: List[List[float]] = field(default_factory=lambda: [
        [0.0, 0.0, 0.0, 0.08], [0.0, 0.0, -0.10, 0.07], [0.0, 0.0, -0.20, 0.06]])
    hand_max_age: float = 0.5
    publish_debug_image: bool = False
    max_rate: float = 0.0

    @classmethod
    def from_ros(cls):
        d = cls()
        values = {f.name: rospy.get_param("~" + f.name, getattr(d, f.name)) for f in fields(cls)}
        p = cls(**values)
        p.validate()
        return p

    def model_path(self):
        import os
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
        if not isinstance(self.hand_frames, list) or not all(isinstance(f, str) for f in self.hand_frames):
            raise ValueError("~hand_frames must be a list of frame names")
        if not isinstance(self.hand_spheres, list) or not all(
                isinstance(s, list) and len(s) == 4 and s[3] > 0 for s in self.hand_spheres):
            raise ValueError("~hand_spheres must be a list of [x, y, z, radius] (m, radius > 0)")
        if self.hand_max_age <= 0 or self.max_rate < 0:
            raise ValueError("~hand_max_age must be > 0 s and ~max_rate >= 0 Hz")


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


class ObjectLocalizerNode:
    def __init__(self, params: LocalizerParams):
        self.p = params
        self.detector = Detector(params.model_path(), params.metadata or None, params.threads,
                                 params.score_threshold, params.nms_iou)
        self.core = loc.ObjectLocalizer(self.detector.class_names, params.localizer_config(),
                                        logger=_RosLogger())
        rospy.loginfo("object_localizer: model %s (%s, input %dx%d), %d thread(s), "
                      "target_tracking %s", params.model_path(), ", ".join(self.detector.class_names),
                      self.detector.input_hw[1], self.detector.input_hw[0], params.threads,
                      params.target_tracking)
        # the grasp pipeline answers UNKNOWN_CLASS from this without waiting for an image
        rospy.set_param("~class_names", list(self.detector.class_names))
        self.lock = threading.Lock()
        self.cv = threading.Condition(self.lock)
        self.rgb, self.depth = {}, {}          # stamp (ns) -> msg, the last few of each
        self.info = None
        self.geometry = None
        self.target = None
        self._last_processed = 0.0
        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.tf_pub = tf2_ros.TransformBroadcaster()
        self.det_pub = rospy.Publisher("object_localizer/detection", ObjectDetection, queue_size=5)
        self.point_pub = rospy.Publisher("object_localizer/target_point", PointStamped, queue_size=5)
        self.debug_pub = (rospy.Publisher("object_localizer/debug_image", Image, queue_size=1)
                          if params.publish_debug_image else None)
        self._set_target(params.target_class)
        rospy.Subscriber("camera/rgb/camera_info", CameraInfo, self._on_info, queue_size=1)
        rospy.Subscriber("camera/rgb/image_raw", Image, self._on_rgb, queue_size=2,
                         buff_size=2 ** 24)
        rospy.Subscriber("camera/depth_registered/image_raw", Image, self._on_depth, queue_size=2,
                         buff_size=2 ** 24)
        rospy.Subscriber("object_localizer/target_class", String,
                         lambda m: self._set_target(m.data), queue_size=5)

    # ------------------------------------------------------------------ callbacks
    def _set_target(self, name):
        with self.lock:
            ok, message = self.core.set_target(name)
        (rospy.loginfo if ok else rospy.logwarn)("object_localizer: %s", message)

    def _on_info(self, msg):
        with self.lock:
            if self.info is None or list(msg.K) != list(self.info.K) or list(msg.D) != list(self.info.D):
                try:
                    self.geometry = loc.CameraGeometry.from_camera_info(msg)
                except ValueError as e:
                    rospy.logwarn_throttle(5.0, "object_localizer: camera_info refused: %s" % e)
                    return
            self.info = msg

    def _store(self, table, msg):
        with self.cv:
            table[msg.header.stamp.to_nsec()] = msg
            while len(table) > 4:
                del table[min(table)]
            self.cv.notify()

    def _on_rgb(self, msg):
        self._store(self.rgb, msg)

    def _on_depth(self, msg):
        self._store(self.depth, msg)

    def _take_pair(self):
        """The newest RGB + depth pair with the same stamp (older ones dropped), or None."""
        common = sorted(set(self.rgb) & set(self.depth))
        if not common:
            return None
        t = common[-1]
        pair = self.rgb[t], self.depth[t]
        for table in (self.rgb, self.depth):
            for k in [k for k in table if k <= t]:
                del table[k]
        return pair

    # ------------------------------------------------------------------ processing
    def spin(self):
        while not rospy.is_shutdown():
            with self.cv:
                pair = self._take_pair()
                if pair is None:
                    self.cv.wait(0.1)
                    continue
                geometry, info = self.geometry, self.info
            if self.p.max_rate > 0:
                now = time.monotonic()
                if now - self._last_processed < 1.0 / self.p.max_rate:
                    continue
                self._last_processed = now
            try:
                self.process(pair[0], pair[1], geometry, info)
            except Exception as e:           # keep running; say why once a second
                rospy.logerr_throttle(1.0, "object_localizer: %s: %s" % (type(e).__name__, e))

    def _hand(self, frame, stamp):
        for child in self.p.hand_frames:
            try:
                t = self.tf_buffer.lookup_transform(frame, child, rospy.Time(0))
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException,
                    tf2_ros.ExtrapolationException):
                continue
            if abs((stamp - t.header.stamp).to_sec()) > self.p.hand_max_age:
                continue
            tr, q = t.transform.translation, t.transform.rotation
            m = pose_to_matrix(Pose(Point(tr.x, tr.y, tr.z), Quaternion(q.x, q.y, q.z, q.w)))
            return loc.hand_spheres(m, self.p.hand_spheres)
        return None

    def process(self, rgb_msg, depth_msg, geometry, info):
        stamp = rgb_msg.header.stamp
        frame = rgb_msg.header.frame_id or (info.header.frame_id if info else "")
        out = ObjectDetection()
        out.header.stamp, out.header.frame_id = stamp, frame
        out.target_tracking = self.p.target_tracking
        if geometry is None:
            out.status, out.message = ObjectDetection.NO_CAMERA_INFO, "no camera_info received yet"
            out.class_name = self.core.target
            self.det_pub.publish(out)
            return
        try:
            rgb, depth = rgb_from_msg(rgb_msg), depth_from_msg(depth_msg)
            if rgb.shape[:2] != depth.shape or rgb.shape[:2] != (geometry.height, geometry.width):
                raise ValueError("image %dx%d, depth %dx%d and camera_info %dx%d differ" % (
                    rgb.shape[1], rgb.shape[0], depth.shape[1], depth.shape[0], geometry.width,
                    geometry.height))
        except ValueError as e:
            out.status, out.message = ObjectDetection.BAD_INPUT, str(e)
            self.det_pub.publish(out)
            return
        with self.lock:
            target = self.core.target
        dets = []
        if target and target in self.detector.class_ids:
            dets = self.detector.detect(rgb, classes=[target])
            out.detector_ms = self.detector.last_timing.total_ms
        hand = self._hand(frame, stamp)
        with self.lock:
            res = self.core.update(dets, depth, geometry, stamp.to_sec(), hand)
        out.status, out.message, out.class_name = res.status, res.message, res.class_name
        out.score = res.score
        if res.box is not None:
            out.bbox = [float(v) for v in res.box]
        out.depth = res.depth if np.isfinite(res.depth) else 0.0
        out.depth_pixels = res.depth_pixels
        out.held, out.point_age = res.held, res.point_age
        out.hand_occluding, out.occluded_fraction = res.hand_occluding, res.occluded_fraction
        if res.point is not None:
            out.has_point = True
            out.point.x, out.point.y, out.point.z = (float(v) for v in res.point)
            ps = PointStamped()
            ps.header = out.header
            ps.point = out.point
            self.point_pub.publish(ps)
            t = TransformStamped()
            t.header = out.header
            t.child_frame_id = TARGET_FRAME
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = \
                out.point.x, out.point.y, out.point.z
            t.transform.rotation.w = 1.0
            self.tf_pub.sendTransform(t)
        self.det_pub.publish(out)
        if self.debug_pub is not None and self.debug_pub.get_num_connections() > 0:
            mask = loc.hand_mask(geometry, hand, depth.shape) if hand else None
            img = debug_image(rgb, dets, res, mask, self.p.central_fraction)
            msg = Image(**rgb_to_msg_fields(img))
            msg.header = out.header
            self.debug_pub.publish(msg)


class _RosLogger:
    """The core's logger, through rosconsole."""

    def debug(self, msg, *a):
        rospy.logdebug(msg % a if a else msg)

    def info(self, msg, *a):
        rospy.loginfo(msg % a if a else msg)

    def warning(self, msg, *a):
        rospy.logwarn(msg % a if a else msg)


def main():
    rospy.init_node("object_localizer")
    try:
        params = LocalizerParams.from_ros()
        node = ObjectLocalizerNode(params)
    except (ModelError, ValueError, TypeError) as e:
        rospy.logfatal("object_localizer: %s" % e)
        raise SystemExit(1)
    node.spin()
