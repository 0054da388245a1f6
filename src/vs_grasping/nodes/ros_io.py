"""The one place where ROS messages meet the ROS-free cores: message <-> numpy converters, the
cores' logger over rosconsole, and the parameter reader. Nodes import from here; nothing below
`nodes/` imports rospy.

Frames and units are the messages' own: poses and transforms in m, images as numpy arrays
(RGB HxWx3 uint8, mono HxW uint8, depth HxW float32 in m with NaN where invalid, REP-118).
"""
import math
import time
import traceback

import numpy as np
import rospy
from cv_bridge import CvBridge, CvBridgeError
from geometry_msgs.msg import Point, Pose, Quaternion, Transform, Vector3
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from vs_grasping.msg import HandTracking, ObjectDetection, SupportSurface
from vs_grasping.params import fill_dataclass
from vs_grasping.robot.camera import CameraIntrinsics, check_depth_encoding, depth_in_metres
from vs_grasping.robot.geometry import matrix_to_position_quaternion, position_quaternion_to_matrix

_bridge = CvBridge()
_COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")


# ----------------------------------------------------------------------------- poses
def matrix_to_pose(m):
    """geometry_msgs/Pose of a 4x4 transform (m)."""
    p, q = matrix_to_position_quaternion(m)
    return Pose(position=Point(*p.tolist()), orientation=Quaternion(*q.tolist()))


def yaw_quaternion(yaw):
    """geometry_msgs/Quaternion of a turn by yaw (rad) about z."""
    return Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def pose_to_matrix(pose):
    """4x4 transform (m) of a geometry_msgs/Pose."""
    o, p = pose.orientation, pose.position
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])


def transform_to_matrix(tf_msg):
    """4x4 transform (m) of a geometry_msgs/TransformStamped (or Transform)."""
    t = getattr(tf_msg, "transform", tf_msg)
    return position_quaternion_to_matrix([t.translation.x, t.translation.y, t.translation.z],
                                         [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w])


def matrix_to_transform(m):
    """geometry_msgs/Transform of a 4x4 transform (m)."""
    p, q = matrix_to_position_quaternion(m)
    return Transform(translation=Vector3(*p.tolist()), rotation=Quaternion(*q.tolist()))


def point_in_frame(tf_buffer, point_stamped, frame, timeout=1.0):
    """(3,) of a geometry_msgs/PointStamped in `frame` (m), through the latest transform of a
    tf2_ros.Buffer; an empty frame_id means `frame`. Raises the tf2 lookup errors."""
    p = point_stamped.point
    point = np.array([p.x, p.y, p.z])
    source = point_stamped.header.frame_id or frame
    if source == frame:
        return point
    t = transform_to_matrix(tf_buffer.lookup_transform(frame, source, rospy.Time(0),
                                                       rospy.Duration(timeout)))
    return t[:3, :3] @ point + t[:3, 3]


# ----------------------------------------------------------------------------- images
def rgb_from_image(msg):
    """HxWx3 uint8 RGB of a colour (rgb8, bgr8, rgba8, bgra8) or mono8 Image; ValueError
    naming the encoding for anything else."""
    _check_encoding(msg, _COLOUR_ENCODINGS, "colour")
    return _to_numpy(msg, "rgb8")


def mono_from_image(msg):
    """HxW uint8 of a mono8 (or colour, converted to grey) Image."""
    _check_encoding(msg, _COLOUR_ENCODINGS, "grey")
    return _to_numpy(msg, "mono8")


def depth_from_image(msg):
    """HxW float32 depth in m of a 32FC1 (m) or 16UC1 / mono16 (mm) Image; 0 and NaN (no
    reading) become NaN."""
    check_depth_encoding(msg.encoding)      # before cv_bridge, which would decode an RGB one
    return depth_in_metres(_to_numpy(msg, "passthrough"), msg.encoding)


def image_to_numpy(msg):
    """The tracker's input: RGB for colour images, grey for mono8, depth in m for 32FC1/16UC1."""
    enc = msg.encoding.lower()
    if enc == "mono8":
        return mono_from_image(msg)
    if enc in ("32fc1", "16uc1", "mono16"):
        return depth_from_image(msg)
    return rgb_from_image(msg)


def numpy_to_image(array, encoding, header=None):
    """sensor_msgs/Image of a numpy array: "rgb8" (HxWx3 uint8), "mono8", "32FC1" (m)."""
    msg = _bridge.cv2_to_imgmsg(np.ascontiguousarray(array), encoding=encoding)
    if header is not None:
        msg.header = header
    return msg


def _to_numpy(msg, encoding):
    try:
        return np.asarray(_bridge.imgmsg_to_cv2(_unpadded(msg), desired_encoding=encoding))
    except (CvBridgeError, TypeError, AttributeError) as e:
        raise ValueError("cannot convert a '%s' image (%dx%d) to %s: %s"
                         % (msg.encoding, msg.width, msg.height, encoding, e)) from None


def _check_encoding(msg, allowed, what):
    if msg.encoding.lower() not in allowed:
        raise ValueError("unsupported %s encoding '%s' (%s)"
                         % (what, msg.encoding, ", ".join(allowed)))


def _unpadded(msg):
    """msg, or a copy without its row padding (step > width x pixel size): cv_bridge reads the
    rows as packed. ValueError when the data is shorter than step x height."""
    dtype, channels = _bridge.encoding_to_dtype_with_channels(msg.encoding)
    row = msg.width * channels * np.dtype(dtype).itemsize
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise ValueError("image data too short (step and size do not fit): %d bytes for a %dx%d "
                         "%s image, step %d" % (len(msg.data), msg.width, msg.height, msg.encoding,
                                                msg.step))
    if msg.step == row:
        return msg
    rows = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(
        msg.height, msg.step)[:, :row]
    return Image(header=msg.header, height=msg.height, width=msg.width, encoding=msg.encoding,
                 is_bigendian=msg.is_bigendian, step=row, data=rows.tobytes())


# ----------------------------------------------------------------------------- camera
def intrinsics_from_camera_info(info, min_range=CameraIntrinsics.min_range,
                                max_range=CameraIntrinsics.max_range):
    """robot.camera.CameraIntrinsics of a sensor_msgs/CameraInfo (its projection matrix P:
    the rectified image's, which is what a registered RGB-D driver publishes)."""
    p = info.P if any(info.P) else [info.K[0], 0, info.K[2], 0, 0, info.K[4], info.K[5], 0, 0, 0, 1, 0]
    if not (info.width > 0 and info.height > 0 and p[0] > 0 and p[5] > 0):
        raise ValueError("camera_info without a valid size or focal length (%dx%d, fx %g, fy %g)"
                         % (info.width, info.height, p[0], p[5]))
    return CameraIntrinsics(width=info.width, height=info.height, fx=p[0], fy=p[5], cx=p[2],
                            cy=p[6], min_range=min_range, max_range=max_range)


def camera_info_from_intrinsics(k, frame_id):
    """sensor_msgs/CameraInfo of a robot.camera.CameraIntrinsics (an ideal pinhole: plumb_bob
    with zero distortion, R identity, P = [K | 0]) in `frame_id`."""
    from sensor_msgs.msg import CameraInfo
    info = CameraInfo()
    info.header.frame_id = frame_id
    info.width, info.height = k.width, k.height
    info.distortion_model = "plumb_bob"
    info.D = [0.0] * 5
    info.K = k.matrix().reshape(-1).tolist()
    info.R = np.eye(3).reshape(-1).tolist()
    info.P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


# ----------------------------------------------------------------------------- perception, mapping
def hand_tracking_to_msg(result, header):
    """vs_grasping/HandTracking of a perception.hand_tracker.HandTrackingResult for the image
    with `header` (pose: hand_tool in the image's frame when OK, else identity)."""
    msg = HandTracking(header=header, code=result.status, message=result.message,
                       tag_ids=list(result.tag_ids), n_corners=result.n_corners,
                       reprojection_error=result.reprojection_error, flip_check=result.flip_check,
                       depth_correction=result.depth_correction,
                       processing_time=result.time_ms / 1000.0)
    if result.ok:
        msg.pose = matrix_to_pose(result.pose)
    else:
        msg.pose.orientation.w = 1.0
    return msg


def object_detection_to_msg(res, header, detector_ms=0.0):
    """vs_grasping/ObjectDetection of a perception.localizer.Localization for the image with
    `header`; detector_ms: the detector's time on that image (0 when it did not run)."""
    out = ObjectDetection(header=header, status=res.status, message=res.message,
                          class_name=res.class_name, score=res.score,
                          depth=res.depth if np.isfinite(res.depth) else 0.0,
                          depth_pixels=res.depth_pixels, target_tracking=res.target_tracking,
                          held=res.held, point_age=res.point_age,
                          hand_occluding=res.hand_occluding,
                          occluded_fraction=res.occluded_fraction, detector_ms=detector_ms)
    if res.box is not None:
        out.bbox = [float(v) for v in res.box]
    if res.point is not None:
        out.has_point = True
        out.point = Point(*(float(v) for v in res.point))
    return out


def voxel_markers(centres, resolution, frame_id, stamp, colour=(0.2, 0.5, 1.0, 0.8)):
    """visualization_msgs/MarkerArray of one CUBE_LIST (ns "occupied", id 0): cubes of edge
    `resolution` (m) at the voxel centres (N,3, m) in `frame_id`."""
    m = Marker(ns="occupied", id=0, type=Marker.CUBE_LIST, action=Marker.ADD,
               color=ColorRGBA(*colour), points=[Point(*p) for p in centres])
    m.header.frame_id, m.header.stamp = frame_id, stamp
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = resolution
    return MarkerArray(markers=[m])


def support_surface_to_msg(fit, header, frames=0, base_t_camera=None, optical_frame="",
                           query=None):
    """vs_grasping/SupportSurface of a mapping.support_surface.SurfaceFit in header.frame_id
    (the map frame). frames: depth frames fed since the clear. base_t_camera: 4x4 pose of the
    last frame's optical frame `optical_frame` in the map frame (None: no optical plane).
    query: the query point (3,) the fit was asked for, or None."""
    msg = SupportSurface(header=header, code=fit.code, message=fit.message, points=fit.points,
                         frames=frames, optical_frame=optical_frame if base_t_camera is not None
                         else "")
    if query is not None:
        msg.has_query, msg.query = True, Point(*(float(v) for v in query))
    s = fit.surface
    if s is None:
        return msg
    msg.normal, msg.offset, msg.tilt = Vector3(*s.normal.tolist()), s.offset, s.tilt
    msg.centroid, msg.height = Point(*s.centroid.tolist()), float(s.centroid[2])
    if query is not None:
        msg.height_at_query = s.height_at(query)
    msg.extent = [Point(*p) for p in s.hull.tolist()]
    msg.area = s.area
    msg.near_edge_start, msg.near_edge_end = (Point(*p) for p in s.near_edge.tolist())
    msg.near_edge_x, msg.inliers, msg.rms = s.near_edge_x, s.inliers, s.rms
    if base_t_camera is not None:
        normal, offset = s.in_frame(base_t_camera)
        msg.optical_normal, msg.optical_offset = Vector3(*normal.tolist()), offset
    return msg


def support_surface_from_msg(msg):
    """mapping.support_surface.SupportSurface (height_at, signed_distance, in_frame, ...) of a
    vs_grasping/SupportSurface, in its header's frame; None unless its code is SUCCESS."""
    from vs_grasping.mapping.support_surface import SupportSurface as Surface
    if msg.code != SupportSurface.SUCCESS:
        return None

    def xyz(p):
        return np.array([p.x, p.y, p.z], dtype=float)
    return Surface(normal=xyz(msg.normal), offset=msg.offset, inliers=msg.inliers, rms=msg.rms,
                   tilt=msg.tilt, centroid=xyz(msg.centroid),
                   hull=np.array([xyz(p) for p in msg.extent]).reshape(-1, 3), area=msg.area,
                   near_edge=np.array([xyz(msg.near_edge_start), xyz(msg.near_edge_end)]),
                   near_edge_x=msg.near_edge_x)


def support_surface_marker(surface, frame_id, stamp, colour=(0.1, 0.8, 0.3, 0.45)):
    """visualization_msgs/Marker (ns "support_surface", id 0) of a
    mapping.support_surface.SupportSurface: a TRIANGLE_LIST fan over its extent, 2 mm above the
    plane so that it shows over the mapped table; DELETE when surface is None."""
    m = Marker(ns="support_surface", id=0, type=Marker.TRIANGLE_LIST, color=ColorRGBA(*colour))
    m.header.frame_id, m.header.stamp = frame_id, stamp
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    if surface is None or len(surface.hull) < 3:
        m.action = Marker.DELETE
        return m
    m.action = Marker.ADD
    lift = 0.002 * surface.normal
    hull = surface.hull + lift
    centre = surface.centroid + lift
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        m.points += [Point(*centre.tolist()), Point(*a.tolist()), Point(*b.tolist())]
    return m


# ----------------------------------------------------------------------------- logging
class RosLogger:
    """logging.Logger-like facade over rosconsole for the ROS-free cores (debug, info, warning,
    error, exception), every line prefixed with the node's name. warn_throttle (s): at most one
    warning per that period (a core that warns per camera frame would flood the log)."""

    def __init__(self, prefix="", warn_throttle=0.0):
        self.prefix = prefix + ": " if prefix else ""
        self.warn_throttle = warn_throttle

    def _text(self, msg, args):
        return self.prefix + (msg % args if args else msg)

    def debug(self, msg, *args):
        rospy.logdebug(self._text(msg, args))

    def info(self, msg, *args):
        rospy.loginfo(self._text(msg, args))

    def warning(self, msg, *args):
        if self.warn_throttle > 0:
            rospy.logwarn_throttle(self.warn_throttle, self._text(msg, args))
        else:
            rospy.logwarn(self._text(msg, args))

    def error(self, msg, *args, exc_info=False):
        """exc_info (as logging's): True appends the exception being handled's traceback."""
        text = self._text(msg, args)
        if exc_info:
            text += "\n" + traceback.format_exc().rstrip()
        rospy.logerr(text)

    def exception(self, msg, *args):
        self.error(msg, *args, exc_info=True)


# ----------------------------------------------------------------------------- parameters
def read_params(cls, namespace="~", exclude=()):
    """The dataclass `cls` filled from the ROS parameters under `namespace` (default: the
    node's private ones) and validated; unknown or mistyped keys raise ValueError by name.
    exclude: keys under the namespace that belong to someone else (e.g. a nested section
    another reader takes)."""
    values = rospy.get_param(namespace, {}) if rospy.has_param(namespace) else {}
    values = {k: v for k, v in dict(values).items() if k not in exclude}
    return fill_dataclass(cls, values, rospy.resolve_name(namespace).rstrip("/"))


SERVER_SILENCE = 2.0   # s of sim time and SERVER_SILENCE_WALL of wall time: an action server
SERVER_SILENCE_WALL = 5.0  # whose status (5 Hz) stopped for both is gone (either alone can be
                           # load: a simulator faster than real time, a starved listener)


class GoalWatch:
    """Whether the server of an actionlib SimpleActionClient's current goal is still there: a
    dead server sends no status, a restarted one lists no goal it was not sent. `gone()` is ""
    while the goal was listed in a status within `silence` s of ROS time or `silence_wall` s of
    wall time (both must pass: either alone can be load), else why it is gone. Poll it in the
    goal's wait loop."""

    def __init__(self, client, silence=SERVER_SILENCE, silence_wall=SERVER_SILENCE_WALL):
        self.client, self.silence, self.silence_wall = client, silence, silence_wall
        self.goal_id = client.gh.comm_state_machine.action_goal.goal_id.id
        self.heard, self.heard_wall, self._last = rospy.get_time(), time.monotonic(), None

    def gone(self):
        now = rospy.get_time()
        status = self.client.action_client.last_status_msg
        if status is not None and status is not self._last:
            self._last = status
            if any(s.goal_id.id == self.goal_id for s in status.status_list):
                self.heard, self.heard_wall = now, time.monotonic()
        if now - self.heard > self.silence and \
                time.monotonic() - self.heard_wall > self.silence_wall:
            return "the action server stopped answering (no status of the goal for %.1f s)" \
                % (now - self.heard)
        return ""
