"""octomap_builder: registered depth + tf -> scene OctoMap (thin node over mapping.octomap_core).

Subscribes (relative names, remappable):
  camera/depth_registered/image_raw    sensor_msgs/Image 32FC1 (m, NaN invalid) or 16UC1 (mm, 0)
  camera/depth_registered/camera_info  sensor_msgs/CameraInfo (K; D undistorts the pixels)
  tf: the optical frame and every robot link with a collision shape, in ~octomap/frame_id, at the
      image stamp (self filter: the robot's own body never enters the map).
Publishes:
  ~occupied_cells   visualization_msgs/MarkerArray (CUBE_LIST of occupied voxel centres)
  ~support_surface  vs_grasping/SupportSurface, latched: the table top fitted to the depth points
                    since the last clear (largest near-horizontal plane; code + message say why
                    when there is none), at most at ~octomap/marker_rate after new frames
                    (after every frame when that is 0), and after each clear
  ~support_surface_marker  visualization_msgs/Marker, latched (TRIANGLE_LIST over its extent)
  /diagnostics      "octomap_builder: depth" (depth image and camera_info ages and rates, whether
                    the map integrates or not), "octomap_builder: map" (integrating or paused,
                    frames, integration time against ~diagnostics/latency_*), "clock"
Services (all reply with vs_grasping/PlanningStatus):
  ~clear   vs_grasping/OctomapClear      empty the tree (rebuilt per grasp by the caller)
  ~get     vs_grasping/OctomapGet        binary tree (.bt format) + occupied voxel centres (the
                                         centres with the exclusions are kept until the map
                                         changes: the leaf walk takes seconds under load)
  ~save    vs_grasping/OctomapSave       write a .bt file (octovis)
  ~exclude vs_grasping/OctomapExclude    sphere around the target left out of the map
  ~enable  std_srvs/SetBool              pause / resume integrating depth frames; a pause
                                         (the sweep's end) fits the support surface and
                                         collects the occupied centres at once, for the planner
  ~get_support_surface vs_grasping/GetSupportSurface  the support surface, optionally the one just
                                         below a point (e.g. the object point: the table, not
                                         the floor); from the fit of the current depth
                                         points (mapping.surface_cache: one RANSAC fit per
                                         map state, made when integration is paused or at the
                                         first query after new frames or a clear)
Parameters: the `octomap` section of config/planning.yaml (each key documented there, with its
unit) in the private namespace, read once into planning.params.OctomapSection (the map's
mapping.octomap_core.OctomapConfig with its `support_surface` subsection, plus the node's
frame_id, integrate_every, marker_rate, tf_timeout, save_path); unknown or mistyped keys are
refused by name; ~diagnostics/* (vs_grasping.diagnostics.DiagnosticsParams, s).
robot_description gives the link shapes of the self filter.
"""
import threading
import time

import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import Point
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import SetBool, SetBoolResponse
from visualization_msgs.msg import Marker, MarkerArray

from vs_grasping import diagnostics as diag
from vs_grasping.mapping import support_surface
from vs_grasping.mapping.octomap_core import OctomapCore
from vs_grasping.mapping.surface_cache import KeptUntilChanged, SupportSurfaceCache
from vs_grasping.msg import PlanningStatus, SupportSurface
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.nodes.ros_io import (RosLogger, depth_from_image, point_in_frame, read_params,
                                      support_surface_marker, support_surface_to_msg,
                                      transform_to_matrix, voxel_markers)
from vs_grasping.planning.params import OctomapSection
from vs_grasping.srv import (GetSupportSurface, GetSupportSurfaceResponse, OctomapClear,
                             OctomapClearResponse, OctomapExclude, OctomapExcludeResponse,
                             OctomapGet, OctomapGetResponse, OctomapSave, OctomapSaveResponse)


TF_ERRORS = (tf2_ros.LookupException, tf2_ros.ExtrapolationException,
             tf2_ros.ConnectivityException)


def status(code, message):
    return PlanningStatus(code=code, message=message)


class OctomapBuilderNode:
    def __init__(self):
        self.params = read_params(OctomapSection, "~octomap")    # an OctomapConfig + the node's
        self.core = OctomapCore(self.params, urdf_xml=rospy.get_param("robot_description"),
                                logger=RosLogger("octomap_builder"))
        self.lock = threading.Lock()
        self.enabled = True
        self.cleared_at = None           # ROS time of the last clear: older depth frames are dropped
        self.frame_count = 0
        self.info = None
        self.dist = None
        self.dirty = True
        self.support_dirty = True        # new depth points (or a clear) since the last publish
        self.last_stamp = None           # stamp and optical frame of the last integrated frame
        self.optical_frame = ""
        self.integration_time = None     # s (wall clock) the last frame took to integrate
        self.surface_cache = SupportSurfaceCache(self.fit_support_surface,
                                                 self.core.config.support_surface)
        # the occupied centres with the exclusions applied (~get's and the markers'), kept until
        # the map changes; read and invalidated under self.lock only
        self.occupied = KeptUntilChanged(self.core.occupied_centres)
        self._diagnostics(read_diagnostics_params())
        self.tf_buffer = tf2_ros.Buffer(rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.marker_pub = rospy.Publisher("~occupied_cells", MarkerArray, queue_size=1, latch=True)
        self.support_pub = rospy.Publisher("~support_surface", SupportSurface, queue_size=1,
                                           latch=True)
        self.support_marker_pub = rospy.Publisher("~support_surface_marker", Marker, queue_size=1,
                                                  latch=True)
        rospy.Service("~clear", OctomapClear, self.on_clear)
        rospy.Service("~get", OctomapGet, self.on_get)
        rospy.Service("~save", OctomapSave, self.on_save)
        rospy.Service("~exclude", OctomapExclude, self.on_exclude)
        rospy.Service("~enable", SetBool, self.on_enable)
        rospy.Service("~get_support_surface", GetSupportSurface, self.on_get_support_surface)
        rospy.Subscriber("camera/depth_registered/camera_info", CameraInfo, self.on_info,
                         queue_size=1)
        rospy.Subscriber("camera/depth_registered/image_raw", Image, self.on_depth, queue_size=1,
                         buff_size=2 ** 24)
        if self.params.marker_rate > 0:
            rospy.Timer(rospy.Duration(1.0 / self.params.marker_rate), self.publish_markers)

    def _diagnostics(self, params):
        self.diag = NodeDiagnostics(params)
        limits = params.limits("image_age")
        self.depth_monitor = diag.InputMonitor("depth", limits)
        self.info_monitor = diag.InputMonitor("camera_info", limits)
        self.diag.add("depth", lambda: diag.merge([m.report(rospy.get_time()) for m in
                                                   (self.depth_monitor, self.info_monitor)]))
        latency = params.limits("latency")

        def map_status():
            with self.lock:
                frames = self.core.frames_inserted
            r = diag.latency_report("integration time", self.integration_time, latency)
            r.message = "%s, %d frames; %s" % ("integrating" if self.enabled else "paused",
                                               frames, r.message)
            r.values.update({"integrating": str(self.enabled), "frames": str(frames)})
            return r
        self.diag.add("map", map_status)

    # --- input ------------------------------------------------------------------------------------
    def on_info(self, msg):
        self.info_monitor.tick(rospy.get_time())
        self.dist = np.array(msg.D, dtype=float) if len(msg.D) else None
        self.info = np.array(msg.K, dtype=float).reshape(3, 3)

    def on_depth(self, msg):
        self.depth_monitor.tick(rospy.get_time())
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
        except TF_ERRORS as e:
            rospy.logwarn_throttle(5.0, "octomap_builder: skipping a depth frame: %s" % e)
            return
        try:
            depth = depth_from_image(msg)
        except ValueError as e:
            rospy.logerr_throttle(5.0, "octomap_builder: %s" % e)
            return
        with self.lock:
            if self.cleared_at is not None and stamp < self.cleared_at:
                # taken before the clear (it waited in the queue or its transforms): the world
                # may have changed since (a table rebuilt at another height put a second table
                # into the new map, and the plane under the object was the old one)
                return
            t0 = time.monotonic()
            stats = self.core.integrate_depth(depth, self.info, cam, links, self.dist)
            self.integration_time = time.monotonic() - t0
            self._map_changed()
            self.last_stamp, self.optical_frame = stamp, msg.header.frame_id
        rospy.logdebug("octomap_builder: %s", stats)
        if self.params.marker_rate == 0:
            self.publish_support_surface()

    def _map_changed(self, support=True):
        """Under self.lock: what was kept from the map is stale (the markers, the occupied
        centres and, with `support`, the support surface's fit and message)."""
        self.dirty = True
        self.occupied.invalidate()
        if support:
            self.support_dirty = True
            self.surface_cache.invalidate()

    # --- services ---------------------------------------------------------------------------------
    def on_clear(self, req):
        with self.lock:
            self.cleared_at = rospy.Time.now()
            self.core.clear()
            if not req.keep_exclusions:
                self.core.clear_exclusions()
            self._map_changed()
        self.publish_markers()
        return OctomapClearResponse(status(PlanningStatus.SUCCESS, "map cleared"))

    def on_get(self, req):
        t0 = time.monotonic()
        with self.lock:
            frames, kept = self.core.frames_inserted, self.occupied.fresh
            occ = (self.occupied.get() if req.with_exclusions
                   else self.core.occupied_centres(apply_exclusions=False))
            t1 = time.monotonic()
            data = self.core.to_bytes()
        t2 = time.monotonic()
        # Python floats (tolist) make the Points about twice as fast as numpy scalars do
        points = [Point(x, y, z) for x, y, z in occ.tolist()]
        t3 = time.monotonic()
        code = PlanningStatus.SUCCESS if frames else PlanningStatus.NO_MAP
        msg = ("%d occupied voxels from %d frames" % (len(occ), frames) if frames
               else "no depth frame integrated yet")
        # wall times of the parts (issue 18: what the planner's map fetch waits for)
        rospy.loginfo("octomap_builder: get: %d voxels; centres %.0f ms (%s), tree %.0f ms "
                      "(%d B), points %.0f ms", len(occ), (t1 - t0) * 1e3,
                      "kept" if kept and req.with_exclusions else "computed",
                      (t2 - t1) * 1e3, len(data), (t3 - t2) * 1e3)
        return OctomapGetResponse(status=status(code, msg), frame_id=self.params.frame_id,
                                  resolution=self.core.config.resolution, frames=frames,
                                  data=data, occupied=points)

    def on_save(self, req):
        path = req.path or self.params.save_path
        try:
            with self.lock:
                self.core.save(path)
                n = len(self.core.occupied_centres(apply_exclusions=False))
        except (IOError, OSError) as e:
            return OctomapSaveResponse(status(PlanningStatus.IO_ERROR, str(e)), path, 0)
        return OctomapSaveResponse(status(PlanningStatus.SUCCESS, "saved %s" % path), path, n)

    def point_in_map(self, point_stamped):
        """(3,) of a PointStamped in the map frame (empty frame_id = the map's); raises TF_ERRORS."""
        return point_in_frame(self.tf_buffer, point_stamped, self.params.frame_id)

    def on_exclude(self, req):
        p = req.center.point
        if (not np.all(np.isfinite([p.x, p.y, p.z])) or req.radius < 0
                or (req.radius == 0 and not req.clear)):
            return OctomapExcludeResponse(status(PlanningStatus.INVALID_REQUEST,
                                                 "need a finite centre and a radius > 0 m"))
        try:
            centre = self.point_in_map(req.center)
        except TF_ERRORS as e:
            return OctomapExcludeResponse(status(PlanningStatus.INVALID_REQUEST, str(e)))
        with self.lock:
            if req.clear:
                self.core.clear_exclusions()
            if req.radius > 0:
                self.core.exclude_sphere(centre, req.radius)
            self._map_changed(support=False)    # the support surface ignores the exclusions
        return OctomapExcludeResponse(status(PlanningStatus.SUCCESS, "excluding %.3f m around "
                                             "(%.3f, %.3f, %.3f)" % (req.radius, *centre)))

    def on_get_support_surface(self, req):
        header = Header(frame_id=self.params.frame_id, stamp=self.last_stamp or rospy.Time.now())
        below = None
        if req.has_below:
            try:
                below = self.point_in_map(req.below)
            except TF_ERRORS as e:
                fit = support_surface.SurfaceFit(support_surface.INVALID_QUERY,
                                                 "query point's frame: %s" % e)
                return GetSupportSurfaceResponse(
                    status(PlanningStatus.INVALID_REQUEST, fit.message),
                    support_surface_to_msg(fit, header))
        t0, cached = time.monotonic(), self.surface_cache.fresh
        fit, (frames, cam) = self.surface_cache.query(below)
        rospy.loginfo("octomap_builder: get_support_surface: %s in %.0f ms (wall)",
                      "the kept fit" if cached else "a fit of new depth",
                      (time.monotonic() - t0) * 1e3)
        msg = support_surface_to_msg(fit, header, frames, cam, self.optical_frame, query=below)
        code = {support_surface.SUCCESS: PlanningStatus.SUCCESS,
                support_surface.INVALID_QUERY: PlanningStatus.INVALID_REQUEST}.get(
                    fit.code, PlanningStatus.NO_MAP)
        return GetSupportSurfaceResponse(
            status(code, "%s (%d depth frames since the clear)" % (fit.message, frames)), msg)

    def fit_support_surface(self):
        """(SurfaceFit of the whole cloud, (frames fed, last camera pose)): surface_cache's
        compute. The fit runs outside the lock (up to a few hundred ms): the estimator rebinds
        its cloud on every change and never edits it in place, so a fit reads one consistent
        cloud while frames keep coming."""
        with self.lock:
            frames, cam = self.core.support.frames, self.core.support.base_t_camera
        return self.core.support_surface(), (frames, cam)

    def on_enable(self, req):
        self.enabled = bool(req.data)
        if not self.enabled:
            # the sweep is over: fit now, so that the pregrasp request's query finds it ready
            # (the caller does not wait for the fit; a query during it waits for its result)
            threading.Thread(target=self.prepare_for_planning, daemon=True).start()
        return SetBoolResponse(True, "integration %s" % ("on" if self.enabled else "paused"))

    def prepare_for_planning(self):
        """After the sweep (integration paused): fit the support surface and collect the
        occupied centres now, so that the planner's queries find them ready."""
        self.surface_cache.refresh()
        with self.lock:
            self.occupied.get()

    # --- output -----------------------------------------------------------------------------------
    def publish_support_surface(self):
        if not self.support_dirty:
            return
        self.support_dirty = False
        fit, (frames, cam) = self.surface_cache.query()
        stamp = self.last_stamp or rospy.Time.now()
        header = Header(frame_id=self.params.frame_id, stamp=stamp)
        self.support_pub.publish(support_surface_to_msg(fit, header, frames, cam,
                                                        self.optical_frame))
        self.support_marker_pub.publish(support_surface_marker(fit.surface, self.params.frame_id,
                                                               stamp))

    def publish_markers(self, _event=None):
        self.publish_support_surface()
        if not self.dirty:
            return
        with self.lock:
            occ = self.occupied.get()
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
