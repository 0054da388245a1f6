"""marker_tracker: the hand point h from the wrist tag bundle, in the camera optical frame.

Thin ROS wrapper around vs_grasping.perception.hand_stream.HandStream (camera_info + images ->
result, over perception.hand_tracker.HandTracker: all vision is there).

Subscribes:
  camera/rgb/image_raw (sensor_msgs/Image: rgb8, bgr8 or mono8)
  camera/depth_registered/image_raw (sensor_msgs/Image: 32FC1 m or 16UC1 mm; if ~use_depth)
  camera/rgb/camera_info (sensor_msgs/CameraInfo; intrinsics through image_geometry)
Publishes:
  marker_tracker/hand_pose (geometry_msgs/PoseStamped): hand_tool in the image's frame, with the
      image's stamp; only for images where the pose is valid (never stale, never NaN)
  marker_tracker/status (vs_grasping/HandTracking): one per processed image, whatever the outcome;
      while no camera image has come for ~diagnostics/image_age_error s, INVALID_INPUT "no camera
      image for N s" every ~diagnostics/period s (stamp: now)
  /diagnostics: "marker_tracker: camera" (RGB, depth and camera_info ages and rates; ERROR after
      ~diagnostics/image_age_error s without an RGB image), "marker_tracker: tracking" (last
      status code: REJECTED WARN, INVALID_INPUT ERROR; processing time against
      ~diagnostics/latency_*), "marker_tracker: clock"
  tf <image frame> -> ~child_frame (hand_visual), same stamp, only when the pose is valid
  marker_tracker/debug_image (sensor_msgs/Image rgb8), only if ~debug_image
Parameters (private, read once; units and defaults in config/hand_tracker.yaml; unknown or
mistyped keys are refused by name):
  ~tag_size, ~tag_family, ~tag_links, ~mount_link, ~tool_link, ~bundle_file, ~use_depth,
  ~sync_slop, ~publish_tf, ~child_frame, ~debug_image, ~tracker/* (HandTrackerConfig fields);
  ~diagnostics/* (vs_grasping.diagnostics.DiagnosticsParams, s).
The tag bundle is read from robot_description (the fixed joints mount_link -> tags, -> tool)
unless ~bundle_file names a bundle YAML.
"""
import threading

import rospy
import message_filters
import tf2_ros
from geometry_msgs.msg import PoseStamped, TransformStamped
from sensor_msgs.msg import CameraInfo, Image

from vs_grasping import diagnostics as diag
from vs_grasping.msg import HandTracking
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.nodes.ros_io import (RosLogger, hand_tracking_to_msg, image_to_numpy,
                                      matrix_to_transform, numpy_to_image, read_params)
from vs_grasping.perception.hand_stream import HandStream, MarkerTrackerParams, load_bundle

NODE_NS = "marker_tracker"


def decode(rgb_msg, depth_msg=None):
    """(image, depth or None) arrays of the tracker's input messages (ValueError if unusable)."""
    return image_to_numpy(rgb_msg), (image_to_numpy(depth_msg) if depth_msg is not None else None)


class MarkerTrackerNode:
    def __init__(self, params: MarkerTrackerParams, diagnostics: diag.DiagnosticsParams):
        self.p = params
        self.last_status = None                 # (code, message, processing time s)
        self.frame_id = ""
        self._diagnostics(diagnostics)
        log = RosLogger(warn_throttle=5.0)
        description = rospy.get_param("robot_description", None) if not params.bundle_file else None
        self.bundle = load_bundle(params, description, log)
        self.stream = HandStream(self.bundle, params.tracker, log)   # tracker: 1st camera_info
        self.lock = threading.Lock()
        self.pose_pub = rospy.Publisher(NODE_NS + "/hand_pose", PoseStamped, queue_size=5)
        self.status_pub = rospy.Publisher(NODE_NS + "/status", HandTracking, queue_size=5)
        self.debug_pub = (rospy.Publisher(NODE_NS + "/debug_image", Image, queue_size=1)
                          if params.debug_image else None)
        self.tf = tf2_ros.TransformBroadcaster() if params.publish_tf else None
        rospy.Subscriber("camera/rgb/camera_info", CameraInfo, self._on_info, queue_size=1)
        big = 2 ** 24
        if params.use_depth:
            rgb = message_filters.Subscriber("camera/rgb/image_raw", Image, queue_size=2,
                                             buff_size=big)
            depth = message_filters.Subscriber("camera/depth_registered/image_raw", Image,
                                               queue_size=2, buff_size=big)
            self.sync = message_filters.ApproximateTimeSynchronizer(
                [rgb, depth], queue_size=4, slop=max(params.sync_slop, 1e-6))
            self.sync.registerCallback(self._on_images)
            # say so when RGB images come but never find a depth partner
            self._last_rgb = self._last_pair = None
            rgb.registerCallback(self._on_rgb_seen)
            depth.registerCallback(lambda _m: self.depth_monitor.tick(rospy.get_time()))
            rospy.Timer(rospy.Duration(2.0), self._check_pairs)
        else:
            rospy.Subscriber("camera/rgb/image_raw", Image, self._on_images, queue_size=1,
                             buff_size=big)
        rospy.loginfo("marker_tracker: tags %s (%s, %.3f m), tool %s, depth %s",
                      list(self.bundle.ids), params.tag_family, self.bundle.tag_size,
                      params.tool_link, "on" if params.use_depth else "off")

    def _diagnostics(self, params):
        self.diag = NodeDiagnostics(params)
        limits = params.limits("image_age")
        self.rgb_monitor = diag.InputMonitor("rgb", limits)
        self.depth_monitor = diag.InputMonitor("depth", limits)
        self.info_monitor = diag.InputMonitor("camera_info", limits)
        self.image_age_error = limits.error
        inputs = [self.rgb_monitor, self.info_monitor] + ([self.depth_monitor]
                                                          if self.p.use_depth else [])
        self.diag.add("camera", lambda: diag.merge([m.report(rospy.get_time())
                                                    for m in inputs]))
        latency = params.limits("latency")
        names = diag.constant_names(HandTracking)

        def tracking():
            code, message, seconds = self.last_status or (None, "", None)
            return diag.merge([
                diag.code_report("tracker", code, names.get(code, str(code)), message,
                                 warn_codes=(HandTracking.REJECTED,),
                                 error_codes=(HandTracking.INVALID_INPUT,)),
                diag.latency_report("processing time", seconds, latency)])
        self.diag.add("tracking", tracking)
        self.diag.before_update.append(self._report_no_images)

    def _report_no_images(self):
        """No RGB image for image_age_error s (after some came): say so on the status topic."""
        age = self.rgb_monitor.age(rospy.get_time())
        if age is None or age < self.image_age_error:
            return
        status = HandTracking(code=HandTracking.INVALID_INPUT,
                              message="no camera image for %.1f s (%s)"
                              % (age, rospy.resolve_name("camera/rgb/image_raw")))
        status.header.stamp, status.header.frame_id = rospy.Time.now(), self.frame_id
        status.reprojection_error = float("nan")
        self.last_status = (status.code, status.message, None)
        self.status_pub.publish(status)

    def _on_info(self, msg):
        self.info_monitor.tick(rospy.get_time())
        with self.lock:
            try:
                self.stream.set_camera_info(msg)
            except ValueError as e:
                rospy.logerr_throttle(5.0, "marker_tracker: bad camera_info: %s" % e)

    def _on_rgb_seen(self, msg):
        self._last_rgb = rospy.get_time()
        self.rgb_monitor.tick(self._last_rgb)

    def _check_pairs(self, _event):
        now = rospy.get_time()
        if (self._last_rgb is not None and now - self._last_rgb < 2.0
                and (self._last_pair is None or now - self._last_pair > 2.0)):
            rospy.logwarn_throttle(10.0, "marker_tracker: RGB images arrive but no depth image "
                                   "within %.3f s of them: nothing is tracked (check the depth "
                                   "topic, ~sync_slop, or set ~use_depth false)" % self.p.sync_slop)

    def _on_images(self, rgb_msg, depth_msg=None):
        if depth_msg is not None:
            self._last_pair = rospy.get_time()
        else:
            self.rgb_monitor.tick(rospy.get_time())
        header = rgb_msg.header
        self.frame_id = header.frame_id
        with self.lock:
            result = self.stream.process(lambda: decode(rgb_msg, depth_msg),
                                         stamp=header.stamp.to_sec())
            image = self.stream.image
        status = hand_tracking_to_msg(result, header)
        if result.ok:
            self.pose_pub.publish(PoseStamped(header=header, pose=status.pose))
            if self.tf is not None:
                self.tf.sendTransform(TransformStamped(
                    header=header, child_frame_id=self.p.child_frame,
                    transform=matrix_to_transform(result.pose)))
        self.last_status = (status.code, status.message, status.processing_time)
        self.status_pub.publish(status)
        if (image is not None and self.debug_pub is not None
                and self.debug_pub.get_num_connections() > 0):
            self.debug_pub.publish(numpy_to_image(self.stream.debug_image(result, image), "rgb8",
                                                  header))


def main():
    rospy.init_node("marker_tracker")
    try:
        MarkerTrackerNode(read_params(MarkerTrackerParams, exclude=("diagnostics",)),
                          read_diagnostics_params())
    except (ValueError, TypeError, OSError) as e:
        rospy.logfatal("marker_tracker: %s" % e)
        raise SystemExit(1)
    rospy.spin()
