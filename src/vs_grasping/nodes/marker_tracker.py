"""marker_tracker: the hand point h from the wrist tag bundle, in the camera optical frame.

Thin ROS wrapper around vs_grasping.perception.hand_tracker.HandTracker (all vision is there).

Subscribes:
  camera/rgb/image_raw (sensor_msgs/Image: rgb8, bgr8 or mono8)
  camera/depth_registered/image_raw (sensor_msgs/Image: 32FC1 m or 16UC1 mm; if ~use_depth)
  camera/rgb/camera_info (sensor_msgs/CameraInfo; intrinsics through image_geometry)
Publishes:
  marker_tracker/hand_pose (geometry_msgs/PoseStamped): hand_tool in the image's frame, with the
      image's stamp; only for images where the pose is valid (never stale, never NaN)
  marker_tracker/status (vs_grasping/HandTracking): one per processed image, whatever the outcome
  tf <image frame> -> ~child_frame (hand_visual), same stamp, only when the pose is valid
  marker_tracker/debug_image (sensor_msgs/Image rgb8), only if ~debug_image
Parameters (private, read once; units and defaults in config/hand_tracker.yaml):
  ~tag_size, ~tag_family, ~tag_links, ~mount_link, ~tool_link, ~bundle_file, ~use_depth,
  ~sync_slop, ~publish_tf, ~child_frame, ~debug_image, ~tracker/* (HandTrackerConfig fields).
The tag bundle is read from robot_description (the fixed joints mount_link -> tags, -> tool)
unless ~bundle_file names a bundle YAML.
"""
import math
import threading
from dataclasses import dataclass, field, fields
from typing import List

import cv2
import numpy as np
import rospy
import message_filters
import tf2_ros
from geometry_msgs.msg import PoseStamped, TransformStamped
from image_geometry import PinholeCameraModel
from sensor_msgs.msg import CameraInfo, Image

from vs_grasping.msg import HandTracking
from vs_grasping.nodes.conversions import matrix_to_pose
from vs_grasping.perception.hand_tracker import HandTracker, HandTrackerConfig, TrackingStatus
from vs_grasping.perception.image_codec import depth_from_msg, mono_from_msg, rgb_from_msg
from vs_grasping.perception.tag_bundle import TagBundle

NODE_NS = "marker_tracker"


@dataclass
class MarkerTrackerParams:
    """The node's parameters (see config/hand_tracker.yaml for units and meaning)."""
    tag_size: float = 0.04
    tag_family: str = "36h11"
    tag_links: List[str] = field(default_factory=lambda: ["wrist_tag_0", "wrist_tag_1",
                                                           "wrist_tag_2"])
    mount_link: str = "j2s6s300_link_6"
    tool_link: str = "hand_tool"
    bundle_file: str = ""
    use_depth: bool = True
    sync_slop: float = 0.02
    publish_tf: bool = True
    child_frame: str = "hand_visual"
    debug_image: bool = False
    tracker: HandTrackerConfig = field(default_factory=HandTrackerConfig)

    @classmethod
    def from_ros(cls):
        defaults = cls()
        values = {f.name: rospy.get_param("~" + f.name, getattr(defaults, f.name))
                  for f in fields(cls) if f.name != "tracker"}
        tracker = rospy.get_param("~tracker", {})
        if not isinstance(tracker, dict):
            raise ValueError("~tracker must be a mapping of HandTrackerConfig fields")
        values["tracker"] = HandTrackerConfig.from_dict(tracker)
        return cls(**values).validate()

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


def image_to_numpy(msg):
    """HxWx3 uint8 RGB, HxW uint8 (mono8) or HxW float32 m depth of a sensor_msgs/Image
    (16UC1 zeros, i.e. no reading, become NaN); ValueError for encodings the tracker does not take."""
    enc = msg.encoding.lower()
    if enc == "mono8":
        return mono_from_msg(msg)
    if enc in ("32fc1", "16uc1"):
        depth = depth_from_msg(msg)
        if enc == "16uc1":
            depth[depth == 0] = np.nan
        return depth
    if enc not in ("rgb8", "bgr8"):
        raise ValueError("unsupported image encoding %r" % msg.encoding)
    return rgb_from_msg(msg)


def load_bundle(params, robot_description=None):
    if params.bundle_file:
        bundle = TagBundle.from_yaml(params.bundle_file)
        if abs(bundle.tag_size - params.tag_size) > 1e-9:
            rospy.logwarn("marker_tracker: bundle file tag size %.4f m overrides ~tag_size %.4f m",
                          bundle.tag_size, params.tag_size)
        return bundle
    if robot_description is None:
        raise ValueError("no robot_description to read the tag bundle from (or set ~bundle_file)")
    return TagBundle.from_urdf(robot_description, params.tag_size,
                               tag_links=dict(enumerate(params.tag_links)),
                               mount_link=params.mount_link, tool_link=params.tool_link)


class _RosLogger:
    def debug(self, msg, *args):
        rospy.logdebug(msg, *args)

    def info(self, msg, *args):
        rospy.loginfo(msg, *args)

    def warning(self, msg, *args):
        rospy.logwarn_throttle(5.0, msg % args if args else msg)


class MarkerTrackerNode:
    def __init__(self, params: MarkerTrackerParams):
        self.p = params
        description = rospy.get_param("robot_description", None) if not params.bundle_file else None
        self.bundle = load_bundle(params, description)
        self.tracker = None                       # made on the first camera_info
        self.camera = PinholeCameraModel()
        self._camera_key = None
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
            rospy.Timer(rospy.Duration(2.0), self._check_pairs)
        else:
            rospy.Subscriber("camera/rgb/image_raw", Image, self._on_images, queue_size=1,
                             buff_size=big)
        rospy.loginfo("marker_tracker: tags %s (%s, %.3f m), tool %s, depth %s",
                      list(self.bundle.ids), params.tag_family, self.bundle.tag_size,
                      params.tool_link, "on" if params.use_depth else "off")

    def _on_info(self, msg):
        key = (tuple(msg.K), tuple(msg.D), msg.width, msg.height)
        if key == self._camera_key:
            return
        with self.lock:
            self.camera.fromCameraInfo(msg)
            k = np.asarray(self.camera.intrinsicMatrix(), dtype=np.float64)
            d = np.asarray(self.camera.distortionCoeffs(), dtype=np.float64).reshape(-1)
            try:
                if self.tracker is None:
                    self.tracker = HandTracker(self.bundle, k, d, self.p.tracker, _RosLogger())
                else:
                    self.tracker.set_camera(k, d)
                self._camera_key = key
            except ValueError as e:
                rospy.logerr_throttle(5.0, "marker_tracker: bad camera_info: %s" % e)

    def _on_rgb_seen(self, msg):
        self._last_rgb = rospy.get_time()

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
        status = HandTracking(header=rgb_msg.header)
        with self.lock:
            if self.tracker is None:
                status.code, status.message = HandTracking.INVALID_INPUT, "no camera_info yet"
                status.reprojection_error = math.nan
                self.status_pub.publish(status)
                return
            try:
                image = image_to_numpy(rgb_msg)
                depth = image_to_numpy(depth_msg) if depth_msg is not None else None
                if image.dtype != np.uint8 or (depth is not None and depth.ndim != 2):
                    raise ValueError("RGB must be rgb8/bgr8/mono8 and depth 32FC1/16UC1")
            except ValueError as e:
                status.code, status.message = HandTracking.INVALID_INPUT, str(e)
                status.reprojection_error = math.nan
                self.status_pub.publish(status)
                return
            result = self.tracker.process(image, depth, stamp=rgb_msg.header.stamp.to_sec())
        status.code = result.status
        status.message = result.message
        status.tag_ids = list(result.tag_ids)
        status.n_corners = result.n_corners
        status.reprojection_error = result.reprojection_error
        status.flip_check = result.flip_check
        status.depth_correction = result.depth_correction
        status.processing_time = result.time_ms / 1000.0
        if result.status == TrackingStatus.OK:
            status.pose = matrix_to_pose(result.pose)
            self.pose_pub.publish(PoseStamped(header=rgb_msg.header, pose=status.pose))
            if self.tf is not None:
                t = TransformStamped(header=rgb_msg.header, child_frame_id=self.p.child_frame)
                p, q = status.pose.position, status.pose.orientation
                t.transform.translation.x, t.transform.translation.y = p.x, p.y
                t.transform.translation.z = p.z
                t.transform.rotation = q
                self.tf.sendTransform(t)
        else:
            status.pose.orientation.w = 1.0
        self.status_pub.publish(status)
        if self.debug_pub is not None and self.debug_pub.get_num_connections() > 0:
            self.debug_pub.publish(self._debug_image(rgb_msg, image, result))

    def _debug_image(self, rgb_msg, image, result):
        img = np.ascontiguousarray(np.dstack([image] * 3) if image.ndim == 2 else image.copy())
        colour = (0, 200, 0) if result.ok else (220, 0, 0)
        if result.bundle_pose is not None:
            k, d = self.tracker.K, self.tracker.D
            for i in result.tag_ids:
                pts = self.bundle.object_points(i)
                cam = pts @ result.bundle_pose[:3, :3].T + result.bundle_pose[:3, 3]
                uv, _ = cv2.projectPoints(cam, np.zeros(3), np.zeros(3), k, d)
                cv2.polylines(img, [np.round(uv).astype(np.int32)], True, colour, 1)
        if result.ok:
            r, _ = cv2.Rodrigues(result.pose[:3, :3])
            cv2.drawFrameAxes(img, self.tracker.K, self.tracker.D, r, result.pose[:3, 3], 0.03)
        cv2.putText(img, "%s %s" % (result.status_name, result.message[:60]), (5, 15),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)
        out = Image(header=rgb_msg.header, height=img.shape[0], width=img.shape[1],
                    encoding="rgb8", is_bigendian=0, step=img.shape[1] * 3)
        out.data = img.tobytes()
        return out


def main():
    rospy.init_node("marker_tracker")
    try:
        params = MarkerTrackerParams.from_ros()
        MarkerTrackerNode(params)
    except (ValueError, TypeError, OSError) as e:
        rospy.logfatal("marker_tracker: %s" % e)
        raise SystemExit(1)
    rospy.spin()
