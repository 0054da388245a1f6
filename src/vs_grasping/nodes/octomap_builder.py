"""octomap_builder: registered depth + tf -> scene OctoMap (thin node over mapping.octomap_core).

Subscribes (relative names, remappable):
  camera/depth_registered/image_raw    sensor_msgs/Image 32FC1 (m, NaN invalid)
  camera/depth_registered/camera_info  sensor_msgs/CameraInfo
  tf: the optical frame and every robot link with a collision shape, in ~octomap/frame_id, at the
      image stamp (self filter: the robot's own body never enters the map).
Publishes:
  ~occupied_cells   visualization_msgs/MarkerArray (CUBE_LIST of occupied voxel centres)
Services (all reply with vs_grasping/PlanningStatus):
  ~clear   vs_grasping/OctomapClear      empty the tree (rebuilt per grasp by the caller)
  ~get     vs_grasping/OctomapGet        binary tree (.bt format) + occupied voxel centres
  ~save    vs_grasping/OctomapSave       write a .bt file (octovis)
  ~exclude vs_grasping/OctomapExclude    sphere around the target left out of the map
  ~enable  std_srvs/SetBool              pause / resume integrating depth frames
Parameters: the `octomap` section of config/planning.yaml in the private namespace, read once
and validated (planning.params.OctomapSection; unknown or mistyped keys are refused by name):
  ~octomap/resolution, max_range, stride, body_margin, bounds_min, bounds_max, prob_hit,
  prob_miss (the map, mapping.octomap_core.OctomapConfig), frame_id, integrate_every,
  marker_rate, tf_timeout, save_path (the node); robot_description for the link shapes.
"""
import threading

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Point
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import SetBool, SetBoolResponse
from visualization_msgs.msg import MarkerArray

from vs_grasping.mapping.octomap_core import OctomapCore
from vs_grasping.msg import PlanningStatus
from vs_grasping.nodes.ros_io import (RosLogger, depth_from_image, read_params,
                                      transform_to_matrix, voxel_markers)
from vs_grasping.planning.params import OctomapSection
from vs_grasping.srv import (OctomapClear, OctomapClearResponse, OctomapExclude,
                             OctomapExcludeResponse, OctomapGet, OctomapGetResponse, OctomapSave,
                             OctomapSaveResponse)


def status(code, message):
    return PlanningStatus(code=code, message=message)


class OctomapBuilderNode:
    def __init__(self):
        self.params = read_params(OctomapSection, "~octomap")    # an OctomapConfig + the node's
        self.core = OctomapCore(self.params, urdf_xml=rospy.get_param("robot_description"),
                                logger=RosLogger("octomap_builder"))
        self.lock = threading.Lock()
        self.enabled = True
        self.frame_count = 0
        self.info = None
        self.dirty = True
        self.tf_buffer = tf2_ros.Buffer(rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.marker_pub = rospy.Publisher("~occupied_cells", MarkerArray, queue_size=1, latch=True)
        rospy.Service("~clear", OctomapClear, self.on_clear)
        rospy.Service("~get", OctomapGet, self.on_get)
        rospy.Service("~save", OctomapSave, self.on_save)
        rospy.Service("~exclude", OctomapExclude, self.on_exclude)
        rospy.Service("~enable", SetBool, self.on_enable)
        rospy.Subscriber("camera/depth_registered/camera_info", CameraInfo, self.on_info,
                         queue_size=1)
        rospy.Subscriber("camera/depth_registered/image_raw", Image, self.on_depth, queue_size=1,
                         buff_size=2 ** 24)
        if self.params.marker_rate > 0:
            rospy.Timer(rospy.Duration(1.0 / self.params.marker_rate), self.publish_markers)

    # --- input ------------------------------------------------------------------------------------
    def on_info(self, msg):
        self.info = np.array(msg.K, dtype=float).reshape(3, 3)

    def on_depth(self, msg):
        if not self.enabled or self.info is None:
            return
        self.frame_count += 1
        if self.frame_count % self.params.integrate_every:
            return
        frame, stamp = self.params.frame_id, msg.header.stamp
        timeout = rospy.Duration(self.params.tf_timeout)
        try:
            cam = transform_to_matrix(self.tf_buffer.lookup_transform(
                frame, msg.header.frame_id, stamp, timeout))
            links = {}
            for link in self.core.shapes:
                links[link] = transform_to_matrix(self.tf_buffer.lookup_transform(
                    frame, link, stamp, timeout))
        except (tf2_ros.LookupException, tf2_ros.ExtrapolationException,
                tf2_ros.ConnectivityException) as e:
            rospy.logwarn_throttle(5.0, "octomap_builder: skipping a depth frame: %s" % e)
            return
        try:
            depth = depth_from_image(msg)
        except ValueError as e:
            rospy.logerr_throttle(5.0, "octomap_builder: %s" % e)
            return
        with self.lock:
            stats = self.core.integrate_depth(depth, self.info, cam, links)
            self.dirty = True
        rospy.logdebug("octomap_builder: %s", stats)

    # --- services ---------------------------------------------------------------------------------
    def on_clear(self, req):
        with self.lock:
            self.core.clear()
            if not req.keep_exclusions:
                self.core.clear_exclusions()
            self.dirty = True
        self.publish_markers()
        return OctomapClearResponse(status(PlanningStatus.SUCCESS, "map cleared"))

    def on_get(self, req):
        with self.lock:
            frames = self.core.frames_inserted
            occ = self.core.occupied_centres(apply_exclusions=req.with_exclusions)
            data = self.core.to_bytes()
        code = PlanningStatus.SUCCESS if frames else PlanningStatus.NO_MAP
        msg = ("%d occupied voxels from %d frames" % (len(occ), frames) if frames
               else "no depth frame integrated yet")
        return OctomapGetResponse(status=status(code, msg), frame_id=self.params.frame_id,
                                  resolution=self.core.config.resolution, frames=frames,
                                  data=data, occupied=[Point(*p) for p in occ])

    def on_save(self, req):
        path = req.path or self.params.save_path
        try:
            with self.lock:
                self.core.save(path)
                n = len(self.core.occupied_centres(apply_exclusions=False))
        except (IOError, OSError) as e:
            return OctomapSaveResponse(status(PlanningStatus.IO_ERROR, str(e)), path, 0)
        return OctomapSaveResponse(status(PlanningStatus.SUCCESS, "saved %s" % path), path, n)

    def on_exclude(self, req):
        p = req.center.point
        centre = np.array([p.x, p.y, p.z])
        if not np.all(np.isfinite(centre)) or req.radius < 0 or (req.radius == 0 and not req.clear):
            return OctomapExcludeResponse(status(PlanningStatus.INVALID_REQUEST,
                                                 "need a finite centre and a radius > 0 m"))
        frame = req.center.header.frame_id or self.params.frame_id
        if frame != self.params.frame_id:
            try:
                t = transform_to_matrix(self.tf_buffer.lookup_transform(
                    self.params.frame_id, frame, rospy.Time(0), rospy.Duration(1.0)))
            except (tf2_ros.LookupException, tf2_ros.ExtrapolationException,
                    tf2_ros.ConnectivityException) as e:
                return OctomapExcludeResponse(status(PlanningStatus.INVALID_REQUEST, str(e)))
            centre = t[:3, :3] @ centre + t[:3, 3]
        with self.lock:
            if req.clear:
                self.core.clear_exclusions()
            if req.radius > 0:
                self.core.exclude_sphere(centre, req.radius)
            self.dirty = True
        return OctomapExcludeResponse(status(PlanningStatus.SUCCESS, "excluding %.3f m around "
                                             "(%.3f, %.3f, %.3f)" % (req.radius, *centre)))

    def on_enable(self, req):
        self.enabled = bool(req.data)
        return SetBoolResponse(True, "integration %s" % ("on" if self.enabled else "paused"))

    # --- output -----------------------------------------------------------------------------------
    def publish_markers(self, _event=None):
        if not self.dirty:
            return
        with self.lock:
            occ = self.core.occupied_centres()
            self.dirty = False
        self.marker_pub.publish(voxel_markers(occ, self.core.config.resolution,
                                              self.params.frame_id, rospy.Time.now()))


def main():
    rospy.init_node("octomap_builder")
    try:
        OctomapBuilderNode()
    except (ValueError, KeyError) as e:
        rospy.logfatal("octomap_builder: bad parameters: %s" % e)
        raise SystemExit(2)
    rospy.spin()
