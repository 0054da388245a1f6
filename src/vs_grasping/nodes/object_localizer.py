"""object_localizer: YOLO detector + registered depth -> target point g of a requested class.

Thin node over vs_grasping.perception.object_stream (the per-image work: detector through ONNX
Runtime, then perception.localizer's depth percentile, ray and approach handling); see those
modules for the algorithm. Parameters are private, read once and validated at start
(config/object_localizer.yaml documents each with its unit; unknown or mistyped keys are refused
by name); a missing or malformed model stops the node with a fatal message.

Subscribes (relative names, remappable):
  camera/rgb/image_raw               sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8)
  camera/depth_registered/image_raw  sensor_msgs/Image (32FC1 m or 16UC1 mm), registered to RGB;
                                     paired with RGB by stamps within ~sync_slop s (a warning
                                     once when no pair has come for 2 s, saying what came)
  camera/rgb/camera_info             sensor_msgs/CameraInfo
  object_localizer/target_class      std_msgs/String: class to localize ("" stops); the grasp
                                     manager's "start localizer for class X"
  tf                                 the hand's pose (~hand_frames) for occlusion / approach;
                                     base_link <- camera at the image stamp (the choice among
                                     several boxes of the class: nearest to the robot, kept)
Publishes:
  object_localizer/detection         vs_grasping/ObjectDetection, one per processed image; while
                                     no camera image has come for ~diagnostics/image_age_error
                                     s, BAD_INPUT "no camera image for N s" every
                                     ~diagnostics/period s (stamp: now)
  /diagnostics                       "object_localizer: camera" (RGB, depth, camera_info ages
                                     and rates: ERROR after ~diagnostics/image_age_error s),
                                     "object_localizer: detector" (last status: NO_VALID_DEPTH
                                     WARN; UNKNOWN_CLASS, NO_CAMERA_INFO, BAD_INPUT ERROR;
                                     detector time against ~diagnostics/latency_*), "clock"
  object_localizer/target_point      geometry_msgs/PointStamped, g in the camera optical frame
                                     (the image's frame and stamp), whenever a point exists
  tf  <camera optical frame> -> target_object  (same point, identity rotation)
  object_localizer/debug_image       sensor_msgs/Image rgb8, annotated (~publish_debug_image)
  ~class_names                       (parameter) the model's classes, set at start
Parameters (private): ~model, ~metadata, ~target_class, ~score_threshold, ~nms_iou, ~threads,
  ~central_fraction, ~depth_percentile, ~min_depth_pixels, ~min_depth, ~max_depth,
  ~target_tracking, ~approach_distance, ~gate_distance, ~occlusion_limit, ~reacquire_frames,
  ~hold_timeout, ~association_distance, ~switch_margin, ~switch_frames, ~hand_frames,
  ~hand_spheres, ~hand_max_age, ~publish_debug_image, ~max_rate, ~sync_slop
  (perception.object_stream.LocalizerParams); ~diagnostics/* (vs_grasping.diagnostics.
  DiagnosticsParams, s).
"""
import threading
import time

import message_filters
import rospy
import tf2_ros
from geometry_msgs.msg import PointStamped, TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header, String

from vs_grasping import diagnostics as diag
from vs_grasping.msg import ObjectDetection
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.nodes.ros_io import (RosLogger, depth_from_image, numpy_to_image,
                                      object_detection_to_msg, read_params, rgb_from_image,
                                      transform_to_matrix)
from vs_grasping.perception import localizer as loc
from vs_grasping.perception.detector import ModelError
from vs_grasping.perception.object_stream import LocalizerParams, ObjectStream, PairWatch
from vs_grasping.robot.names import BASE_FRAME, TARGET_FRAME

BASE_TF_WAIT = 0.1     # s, wait for base_link <- camera at the image stamp (the head may be turning)
NO_PAIR_WARN = 2.0     # s without an RGB + depth pair before the node says why (once)
SYNC_QUEUE = 5         # images of each stream the synchronizer keeps to find a partner
RGB_TOPIC, DEPTH_TOPIC = "camera/rgb/image_raw", "camera/depth_registered/image_raw"

RGB_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")


def decode(rgb_msg, depth_msg):
    """(RGB HxWx3 uint8, depth HxW float32 m) of an image pair; ValueError for an encoding the
    detector does not take."""
    if rgb_msg.encoding.lower() not in RGB_ENCODINGS:
        raise ValueError("unsupported colour encoding '%s' (%s)" % (rgb_msg.encoding,
                                                                   ", ".join(RGB_ENCODINGS)))
    return rgb_from_image(rgb_msg), depth_from_image(depth_msg)


class ObjectLocalizerNode:
    def __init__(self, params: LocalizerParams, diagnostics: diag.DiagnosticsParams):
        self.p = params
        self.stream = ObjectStream(params, logger=RosLogger())
        self.last_status = None             # (code, message, detector time s) of the last image
        self.frame_id = ""
        self._diagnostics(diagnostics)
        detector = self.stream.detector
        rospy.loginfo("object_localizer: model %s (%s, input %dx%d), %d thread(s), "
                      "target_tracking %s", params.model_path(), ", ".join(detector.class_names),
                      detector.input_hw[1], detector.input_hw[0], params.threads,
                      params.target_tracking)
        # the grasp pipeline answers UNKNOWN_CLASS from this without waiting for an image
        rospy.set_param("~class_names", list(detector.class_names))
        self.cv = threading.Condition(threading.Lock())
        self.pair = None                       # the newest (rgb, depth) not processed yet
        self.watch = PairWatch(NO_PAIR_WARN, params.sync_slop,
                               (rospy.resolve_name(RGB_TOPIC), rospy.resolve_name(DEPTH_TOPIC)))
        self.info = None
        self.geometry = None
        self._last_processed = 0.0
        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.tf_pub = tf2_ros.TransformBroadcaster()
        self.det_pub = rospy.Publisher("object_localizer/detection", ObjectDetection, queue_size=5)
        self.point_pub = rospy.Publisher("object_localizer/target_point", PointStamped,
                                         queue_size=5)
        self.debug_pub = (rospy.Publisher("object_localizer/debug_image", Image, queue_size=1)
                          if params.publish_debug_image else None)
        self._set_target(params.target_class)
        rospy.Subscriber("camera/rgb/camera_info", CameraInfo, self._on_info, queue_size=1)
        # real drivers stamp RGB and depth apart by up to a frame (openni2), so exact stamps
        # would pair nothing
        rgb = message_filters.Subscriber(RGB_TOPIC, Image, queue_size=2, buff_size=2 ** 24)
        depth = message_filters.Subscriber(DEPTH_TOPIC, Image, queue_size=2, buff_size=2 ** 24)
        rgb.registerCallback(lambda m: self._on_image("rgb", m))
        depth.registerCallback(lambda m: self._on_image("depth", m))
        self.sync = message_filters.ApproximateTimeSynchronizer([rgb, depth], SYNC_QUEUE,
                                                                params.sync_slop)
        self.sync.registerCallback(self._on_pair)
        rospy.Subscriber("object_localizer/target_class", String,
                         lambda m: self._set_target(m.data), queue_size=5)

    def _diagnostics(self, params):
        self.diag = NodeDiagnostics(params)
        limits = params.limits("image_age")
        self.image_age_error = limits.error
        self.monitors = {k: diag.InputMonitor(k, limits) for k in ("rgb", "depth", "camera_info")}
        self.diag.add("camera", lambda: diag.merge([m.report(rospy.get_time())
                                                    for m in self.monitors.values()]))
        latency = params.limits("latency")
        names = diag.constant_names(ObjectDetection)

        def detector():
            code, message, seconds = self.last_status or (None, "", None)
            return diag.merge([
                diag.code_report("localizer", code, names.get(code, str(code)), message,
                                 warn_codes=(ObjectDetection.NO_VALID_DEPTH,),
                                 error_codes=(ObjectDetection.UNKNOWN_CLASS,
                                              ObjectDetection.NO_CAMERA_INFO,
                                              ObjectDetection.BAD_INPUT)),
                diag.latency_report("detector time", seconds, latency)])
        self.diag.add("detector", detector)
        self.diag.before_update.append(self._report_no_images)

    def _report_no_images(self):
        """No RGB image for image_age_error s (after some came): say so on the detection topic."""
        age = self.monitors["rgb"].age(rospy.get_time())
        if age is None or age < self.image_age_error:
            return
        out = ObjectDetection(status=ObjectDetection.BAD_INPUT,
                              message="no camera image for %.1f s (%s)" % (age, rospy.resolve_name(
                                  RGB_TOPIC)), class_name=self.stream.target or "")
        out.header.stamp, out.header.frame_id = rospy.Time.now(), self.frame_id
        self.last_status = (out.status, out.message, None)
        self.det_pub.publish(out)

    # ------------------------------------------------------------------ callbacks
    def _set_target(self, name):
        ok, message = self.stream.set_target(name)
        (rospy.loginfo if ok else rospy.logwarn)("object_localizer: %s", message)

    def _on_info(self, msg):
        self.monitors["camera_info"].tick(rospy.get_time())
        with self.cv:
            if (self.info is None or list(msg.K) != list(self.info.K)
                    or list(msg.D) != list(self.info.D)):
                try:
                    self.geometry = loc.CameraGeometry.from_camera_info(msg)
                except ValueError as e:
                    rospy.logwarn_throttle(5.0, "object_localizer: camera_info refused: %s" % e)
                    return
            self.info = msg

    def _on_image(self, kind, msg):
        self.monitors[kind].tick(rospy.get_time())
        self.frame_id = msg.header.frame_id or self.frame_id
        with self.cv:
            self.watch.image(kind, msg.header.stamp.to_sec())

    def _on_pair(self, rgb_msg, depth_msg):
        with self.cv:
            self.pair = (rgb_msg, depth_msg)
            self.watch.pair(time.monotonic())
            self.cv.notify()

    # ------------------------------------------------------------------ processing
    def spin(self):
        while not rospy.is_shutdown():
            with self.cv:
                pair, self.pair = self.pair, None
                if pair is None:
                    warning = self.watch.check(time.monotonic())
                    if warning:
                        rospy.logwarn("object_localizer: %s", warning)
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
        """Hand spheres (camera frame) from the first fresh tf of ~hand_frames, or None."""
        for child in self.p.hand_frames:
            try:
                t = self.tf_buffer.lookup_transform(frame, child, rospy.Time(0))
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException,
                    tf2_ros.ExtrapolationException):
                continue
            if abs((stamp - t.header.stamp).to_sec()) > self.p.hand_max_age:
                continue
            return loc.hand_spheres(transform_to_matrix(t), self.p.hand_spheres)
        return None

    def _base_from_camera(self, frame, stamp):
        """4x4 of the camera frame in base_link at the image stamp, or None (then the localizer
        cannot tell a chosen object from the others in this image, and says so)."""
        try:
            return transform_to_matrix(self.tf_buffer.lookup_transform(
                BASE_FRAME, frame, stamp, rospy.Duration(BASE_TF_WAIT)))
        except tf2_ros.TransformException:
            return None

    def process(self, rgb_msg, depth_msg, geometry, info):
        stamp = rgb_msg.header.stamp
        header = Header(stamp=stamp, frame_id=rgb_msg.header.frame_id
                        or (info.header.frame_id if info else ""))
        frame = self.stream.process(lambda: decode(rgb_msg, depth_msg), geometry,
                                    stamp.to_sec(), hand=lambda: self._hand(header.frame_id, stamp),
                                    base_from_camera=lambda: self._base_from_camera(
                                        header.frame_id, stamp))
        out = object_detection_to_msg(frame.localization, header, frame.detector_ms)
        if out.has_point:
            self.point_pub.publish(PointStamped(header=out.header, point=out.point))
            t = TransformStamped(header=out.header, child_frame_id=TARGET_FRAME)
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = \
                out.point.x, out.point.y, out.point.z
            t.transform.rotation.w = 1.0
            self.tf_pub.sendTransform(t)
        self.last_status = (out.status, out.message, frame.detector_ms / 1000.0
                            if frame.detector_ms else None)
        self.det_pub.publish(out)
        if (frame.rgb is not None and self.debug_pub is not None
                and self.debug_pub.get_num_connections() > 0):
            self.debug_pub.publish(numpy_to_image(self.stream.debug_image(frame, geometry),
                                                  "rgb8", out.header))


def main():
    rospy.init_node("object_localizer")
    try:
        # ~class_names is this node's own output (left by an earlier run in this namespace)
        params = read_params(LocalizerParams, exclude=("class_names", "diagnostics"))
        node = ObjectLocalizerNode(params, read_diagnostics_params())
    except (ModelError, ValueError, TypeError) as e:
        rospy.logfatal("object_localizer: %s" % e)
        raise SystemExit(1)
    node.spin()
