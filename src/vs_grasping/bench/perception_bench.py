"""bench_perception: accuracy and speed of the perception cores on rendered images, one JSON object.

Object detector and localizer: the detector_* and localizer keys of
vs_grasping.bench.detector_bench.measure_detector (documented there), merged in.

Hand tracker (vs_grasping.perception.hand_tracker with config/hand_tracker.yaml) over a fixed set
of pregrasp-like views (`pregrasp_views`): the hand horizontal, 8 cm behind each of the 9 grid
positions and 7 cm above the table, approaching along base x or turned 35 deg to the left (as a
diagonal pregrasp would be), wrist rolled in 20 deg steps through a full turn (324 views), the
head panned towards the grid position. Truth is the simulator's hand_tool pose in its camera
frame. Depth has the simulator's structured-light noise.

Keys (units in the names):
  hand_views                          number of rendered views
  hand_tag_facing_views               views in which some tag faces the camera (< 60 deg off its
                                      normal, fully in the image, not occluded)
  hand_detection_rate_facing          fraction of those views with an OK pose
  hand_ok_rate                        fraction of all views with an OK pose
  hand_false_pose_rate                fraction of views with an OK pose > 15 mm off the truth
  hand_position_error_mm_median/_p95/_max   |h measured - h true|, mm, over OK views
  hand_rotation_error_deg_median/_p95       angle of R_measured^T R_true, deg
  hand_track_ms_640x480_full_median/_p95    tracker time per frame (wall clock) searching the
                                            whole image: detection + pose + depth checks, ms
  hand_track_cpu_ms_640x480_full_median     CPU time of that (less sensitive to other load), ms
  hand_track_ms_640x480_roi_median/_p95     same when the previous pose gives a search window
  hand_track_cpu_ms_640x480_roi_median      (the steady state of a stream), ms
  hand_detect_ms_640x480_median       tag detection alone (quads, decoding, edge refinement),
                                      whole image, ms
  hand_tag_backend                    the tag detector backend in use (config/hand_tracker.yaml's
                                      tracker.tag_backend, or aruco where apriltag is missing)
  hand_tag_corner_error_px_median/_p95  per detected facing tag, the largest of its 4 corners'
                                      distances from the projected true corners, px (whole image)
  hand_node_latency_ms_median/_p95    the node's callback path without transport: Image
                                      messages -> arrays (nodes.ros_io) -> HandStream (the
                                      node's per-image core) -> PoseStamped/status, in a
                                      stream (search window from the previous frame), ms
Tag backends (--tag-backends, default aruco,apriltag): the same views through one tracker per
backend (config/hand_tracker.yaml with tracker.tag_backend replaced), interleaved view by view:
  tag_<backend>_in_use                the backend that ran (aruco where apriltag is missing)
  tag_<backend>_detect_ms_640x480_median, _track_ms_640x480_full_median,
  _track_cpu_ms_640x480_full_median, _track_ms_640x480_roi_median, _track_cpu_ms_640x480_roi_median,
  _detection_rate_facing, _ok_rate, _false_pose_rate, _position_error_mm_median/_p95,
  _rotation_error_deg_median, _corner_error_px_median/_p95     as the hand_* keys above
  tag_apriltag_over_aruco_detect_ratio_median, _track_cpu_full_ratio_median   median over the
                                      views of the per-view time ratio (both ran on it back to back)
  tag_apriltag_over_aruco_track_cpu_roi_ratio   ratio of the search-window CPU medians
Times: each view is run --repeats times and its fastest run kept (other load on the machine only
adds time); medians and p95s are over the views.
  opencv_threads                      OpenCV threads during the timings (--threads, default 1)
  load_average_1min                   the machine's 1-minute load average when timing started
                                      (2 cores: above ~1.5 other work inflates the times)
Usage: rosrun vs_grasping bench_perception [--repeats N] [--threads N] [--hand-only]
                                           [--tag-backends aruco,apriltag]
"""
import argparse
import json
import math
import os
import time
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

from vs_grasping import PACKAGE_ROOT

HAND_CONFIG = os.path.join(PACKAGE_ROOT, "config", "hand_tracker.yaml")
GRID_X = (-0.125, 0.0, 0.125)          # m, table grid frame
GRID_Y = (0.0, 0.10, 0.20)
# Hand horizontal, approaching along +x of base_link, fingers closing along base y.
HORIZONTAL_GRASP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
FACING_ANGLE = math.radians(60.0)


@dataclass
class HandView:
    """One arm configuration to render: grid position (m), wrist roll added to joint 6 (rad),
    joint positions (rad), head pan (rad) and the approach's turn from base x (rad)."""
    grid: tuple
    roll: float
    q: np.ndarray
    pan: float
    approach_yaw: float = 0.0


def load_hand_stream(urdf_xml, path=HAND_CONFIG, logger=None, **overrides):
    """The marker_tracker node's HandStream (no camera yet), built as the node builds it: its
    parameters read from config/hand_tracker.yaml by the same reader, the bundle from a URDF;
    `overrides` replace fields of the tracker section."""
    from vs_grasping.params import fill_dataclass
    from vs_grasping.perception.hand_stream import HandStream, MarkerTrackerParams, load_bundle
    with open(path) as f:
        cfg = yaml.safe_load(f)
    cfg["tracker"] = dict(cfg.get("tracker") or {}, **overrides)
    params = fill_dataclass(MarkerTrackerParams, cfg, os.path.basename(path))
    return HandStream(load_bundle(params, urdf_xml, logger), params.tracker, logger)


def load_hand_tracker(urdf_xml, camera_matrix, path=HAND_CONFIG, logger=None, **overrides):
    """HandTracker built like the node builds it (load_hand_stream), for a rectified camera
    with matrix K (3x3, px)."""
    stream = load_hand_stream(urdf_xml, path, logger, **overrides)
    stream.set_camera(camera_matrix)
    return stream.tracker


def head_pan_towards(sim, point):
    """Head pan (rad) that centres base_link point (3,) horizontally in the camera image (as
    turn_head_to_object would). Leaves the head at pan 0."""
    sim.client.resetJointState(sim.robot, sim.head_idx, 0.0)
    head = sim.link_pose("head_pan_link")
    cam = sim.camera_pose()
    rel_point = np.linalg.inv(head) @ np.r_[point, 1.0]
    rel_cam = np.linalg.inv(head) @ cam
    # the camera sits off the pan axis: aim its optical axis, not the pan link's x, at the point
    a = math.atan2(rel_point[1], rel_point[0])
    for _ in range(3):
        ca, sa = math.cos(a), math.sin(a)
        cx = ca * rel_cam[0, 3] - sa * rel_cam[1, 3]
        cy = sa * rel_cam[0, 3] + ca * rel_cam[1, 3]
        a = math.atan2(rel_point[1] - cy, rel_point[0] - cx)
    return float(np.clip(a, -1.5, 1.5))


def pregrasp_views(sim, kin, rolls_deg=range(-180, 180, 20), approach_yaws_deg=(0.0, 35.0),
                   behind=0.08, above_table=0.07, seed_q=None):
    """The fixed set of pregrasp-like hand views (see the module doc): for every grid position
    and approach yaw (deg, about base z; 0 = along base x), the hand point `behind` m back along
    the approach from the position and `above_table` m over the table, every wrist roll in
    `rolls_deg` (added to joint 6). kin: ArmKinematics base_link -> hand_tool.
    Raises RuntimeError if IK fails for a pregrasp."""
    from vs_grasping.robot.poses import load_named_poses
    seed = load_named_poses()["ready"] if seed_q is None else seed_q
    table = sim.config.table.height
    views = []
    for yaw_deg in approach_yaws_deg:
        yaw = math.radians(yaw_deg)
        rz = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                       [0.0, 0.0, 1.0]])
        for gx in GRID_X:
            for gy in GRID_Y:
                bx, by = sim.grid_to_base(gx, gy)
                target = np.eye(4)
                target[:3, :3] = rz @ HORIZONTAL_GRASP
                target[:3, 3] = np.array([bx, by, table + above_table]) - behind * rz[:, 0]
                ik = kin.ik(target, seed=seed, prefer="distance", rng=np.random.default_rng(0))
                if not ik.success:
                    raise RuntimeError("no IK for the pregrasp behind grid (%g, %g), yaw %g deg: "
                                       "%s" % (gx, gy, yaw_deg, ik.message))
                pan = head_pan_towards(sim, np.array([bx, by, table + above_table]))
                for roll in rolls_deg:
                    q = ik.q.copy()
                    q[5] += math.radians(roll)
                    views.append(HandView((gx, gy), math.radians(roll), q, pan, yaw))
    return views


def render_view(sim, view):
    """Pose the arm and head for `view` and render: (rgb, depth, truth) where truth is a dict
    with 'tool' (4x4 hand_tool in the camera optical frame, m), 'tags' ({id: 4x4 in the camera
    frame}) and 'facing' (ids of tags facing the camera, fully in view and not occluded)."""
    sim.reset(view.q)
    sim.set_head_pan(view.pan)
    sim.client.resetJointState(sim.robot, sim.head_idx, view.pan)
    rgb, depth, _ = sim.render()
    cam_inv = np.linalg.inv(sim.camera_pose())
    tool = cam_inv @ sim.link_pose("hand_tool")
    tags = {i: cam_inv @ sim.link_pose("wrist_tag_%d" % i) for i in range(3)}
    k = sim.config.camera
    facing = []
    h = 0.02
    square = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    # the centre, corners and edge midpoints (just inside) of the black square must be visible
    probe = np.array([[0, 0, 0], [-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0], [0, h, 0],
                      [h, 0, 0], [0, -h, 0], [-h, 0, 0]]) * [0.97, 0.97, 0]
    for i, t in tags.items():
        to_cam = -t[:3, 3] / np.linalg.norm(t[:3, 3])
        if t[:3, 2] @ to_cam < math.cos(FACING_ANGLE):
            continue
        corners = square @ t[:3, :3].T + t[:3, 3]
        uv = k.project(corners)
        if not np.all((uv > 4) & (uv < [k.width - 5, k.height - 5])):
            continue
        pts = probe @ t[:3, :3].T + t[:3, 3]
        puv = np.round(k.project(pts)).astype(int)
        seen = depth[puv[:, 1], puv[:, 0]]
        if np.all(np.isfinite(seen) & (np.abs(seen - pts[:, 2]) < 0.01)):
            facing.append(i)
    return rgb, depth, {"tool": tool, "tags": tags, "facing": facing}


def pose_errors(measured, truth):
    """(position error m, rotation error rad) between two 4x4 poses."""
    from vs_grasping.robot.geometry import rotation_angle
    return (float(np.linalg.norm(measured[:3, 3] - truth[:3, 3])),
            rotation_angle(measured[:3, :3].T @ truth[:3, :3]))


def _node_latency(stream, frames, repeats):
    """Time the node's per-image work without a master: Image messages -> numpy -> HandStream ->
    messages, as marker_tracker's callback does it, in a stream (each view repeated, so the
    previous pose gives the search window). stream: a HandStream with its camera set."""
    import genpy
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Header
    from vs_grasping.nodes.ros_io import hand_tracking_to_msg, image_to_numpy, numpy_to_image
    from vs_grasping.robot.names import CAMERA_OPTICAL_FRAME

    def header(stamp):
        return Header(stamp=genpy.Time.from_sec(stamp), frame_id=CAMERA_OPTICAL_FRAME)

    msgs = [(numpy_to_image(rgb, "rgb8", header(i * 0.066)),
             numpy_to_image(depth.astype(np.float32), "32FC1", header(i * 0.066)))
            for i, (rgb, depth) in enumerate(frames)]
    best = []
    for rgb_msg, depth_msg in msgs:
        stream.tracker.reset()
        stamp = rgb_msg.header.stamp.to_sec()
        stream.process((image_to_numpy(rgb_msg), image_to_numpy(depth_msg)), stamp=stamp)
        times = []
        for rep in range(repeats):                 # a stream: the previous frame's pose helps
            stamp += 0.066
            rgb_msg.header.stamp = genpy.Time.from_sec(stamp)
            t0 = time.perf_counter()
            result = stream.process(lambda: (image_to_numpy(rgb_msg), image_to_numpy(depth_msg)),
                                    stamp=rgb_msg.header.stamp.to_sec())
            status = hand_tracking_to_msg(result, rgb_msg.header)
            if result.ok:
                PoseStamped(header=rgb_msg.header, pose=status.pose).serialize(_Sink())
            status.serialize(_Sink())
            times.append(time.perf_counter() - t0)
        best.append(min(times))
    return np.array(best) * 1000.0


class _Sink:
    def write(self, data):
        pass


def tag_corners_truth(camera, tag_pose, tag_size=0.04):
    """4x2 px: the true black-square corners (aruco order) of a tag at `tag_pose` (4x4 in the
    camera optical frame, m), projected by `camera` (sim CameraConfig)."""
    from vs_grasping.perception.tag_bundle import square_corners
    pts = square_corners(tag_size) @ tag_pose[:3, :3].T + tag_pose[:3, 3]
    return camera.project(pts)


def _tracker_stats(trackers, rendered, camera, repeats):
    """Accuracy and timings of each tracker in `trackers` ({name: HandTracker}) over the same
    rendered views, interleaved view by view (so that other load on the machine hits them
    alike). Returns {name: dict of per-view lists and counts}."""
    stats = {name: dict(pos=[], rot=[], ok=0, facing_ok=0, false_pose=0, full_ms=[],
                        full_cpu=[], roi_ms=[], roi_cpu=[], detect_ms=[], corner_px=[])
             for name in trackers}
    grays = [cv2.cvtColor(r[0], cv2.COLOR_RGB2GRAY) for r in rendered]
    for i, (rgb, depth, truth) in enumerate(rendered):
        for name, tracker in trackers.items():
            st = stats[name]
            tracker.reset()
            result = tracker.process(rgb, depth, stamp=float(i))
            if result.ok:
                st["ok"] += 1
                st["facing_ok"] += bool(truth["facing"])
                e_pos, e_rot = pose_errors(result.pose, truth["tool"])
                st["pos"].append(e_pos * 1000.0)
                st["rot"].append(math.degrees(e_rot))
                st["false_pose"] += e_pos > 0.015
            # Timings: `repeats` runs, keeping the fastest (other load only ever adds time)
            wall, cpu = [], []
            for _ in range(repeats):
                tracker.reset()
                result = tracker.process(rgb, depth, stamp=float(i))
                wall.append(result.time_ms)
                cpu.append(result.cpu_ms)
            st["full_ms"].append(min(wall))
            st["full_cpu"].append(min(cpu))
            if truth["facing"] and result.ok:
                # steady state: the same view again right after, searched around the last pose
                wall, cpu = [], []
                for _ in range(repeats):
                    again = tracker.process(rgb, depth, stamp=float(i) + 0.066)
                    if again.searched_roi:
                        wall.append(again.time_ms)
                        cpu.append(again.cpu_ms)
                if wall:
                    st["roi_ms"].append(min(wall))
                    st["roi_cpu"].append(min(cpu))
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                found = tracker.detector.detect(grays[i])
                times.append((time.perf_counter() - t0) * 1000.0)
            st["detect_ms"].append(min(times))
            for det in found:
                if det.tag_id in truth["facing"]:
                    err = det.corners - tag_corners_truth(camera, truth["tags"][det.tag_id])
                    st["corner_px"].append(float(np.linalg.norm(err, axis=1).max()))
    return stats


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def hand_tracker_figures(repeats=3, tag_backends=("aruco", "apriltag")):
    """The hand-tracker keys of the benchmark (see the module doc): the hand_* keys with the
    configured tag backend, the tag_<backend>_* keys for each of `tag_backends`, measured in
    the same pass."""
    from vs_grasping.planning.kinematics import ArmKinematics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.sim.simulator import SimConfig, Simulator

    urdf = load_robot_urdf()
    kin = ArmKinematics(urdf, root="base_link", tip="hand_tool")
    with Simulator(SimConfig(depth_noise=True, seed=1), urdf_xml=urdf) as sim:
        views = pregrasp_views(sim, kin)
        rendered = [render_view(sim, v) for v in views]
        camera = sim.config.camera
    k = camera.matrix()
    stream = load_hand_stream(urdf)
    stream.set_camera(k)
    configured = stream.tracker.config.tag_backend
    trackers = {configured: stream.tracker}
    for backend in tag_backends:
        if backend not in trackers:
            trackers[backend] = load_hand_tracker(urdf, k, tag_backend=backend)
    load = os.getloadavg()[0]
    stats = _tracker_stats(trackers, rendered, camera, repeats)
    latency = _node_latency(stream, [(r[0], r[1]) for r in rendered if r[2]["facing"]], repeats)
    n = len(rendered)
    facing = sum(bool(r[2]["facing"]) for r in rendered)
    st = stats[configured]
    pos, rot = st["pos"], st["rot"]
    out = {
        "hand_views": n,
        "hand_tag_facing_views": facing,
        "hand_tag_backend": stream.tracker.detector.backend,
        "hand_detection_rate_facing": st["facing_ok"] / max(facing, 1),
        "hand_ok_rate": st["ok"] / n,
        "hand_false_pose_rate": st["false_pose"] / n,
        "hand_position_error_mm_median": _pct(pos, 50),
        "hand_position_error_mm_p95": _pct(pos, 95),
        "hand_position_error_mm_max": float(np.max(pos)) if pos else float("nan"),
        "hand_rotation_error_deg_median": _pct(rot, 50),
        "hand_rotation_error_deg_p95": _pct(rot, 95),
        "hand_tag_corner_error_px_median": _pct(st["corner_px"], 50),
        "hand_tag_corner_error_px_p95": _pct(st["corner_px"], 95),
        "hand_track_ms_640x480_full_median": _pct(st["full_ms"], 50),
        "hand_track_ms_640x480_full_p95": _pct(st["full_ms"], 95),
        "hand_track_cpu_ms_640x480_full_median": _pct(st["full_cpu"], 50),
        "hand_track_ms_640x480_roi_median": _pct(st["roi_ms"], 50),
        "hand_track_ms_640x480_roi_p95": _pct(st["roi_ms"], 95),
        "hand_track_cpu_ms_640x480_roi_median": _pct(st["roi_cpu"], 50),
        "hand_detect_ms_640x480_median": _pct(st["detect_ms"], 50),
        "hand_node_latency_ms_median": _pct(latency, 50),
        "hand_node_latency_ms_p95": _pct(latency, 95),
    }
    for backend in tag_backends:
        st = stats[backend]
        key = "tag_%s_" % backend
        out.update({
            key + "in_use": trackers[backend].detector.backend,
            key + "detect_ms_640x480_median": _pct(st["detect_ms"], 50),
            key + "track_ms_640x480_full_median": _pct(st["full_ms"], 50),
            key + "track_cpu_ms_640x480_full_median": _pct(st["full_cpu"], 50),
            key + "track_ms_640x480_roi_median": _pct(st["roi_ms"], 50),
            key + "track_cpu_ms_640x480_roi_median": _pct(st["roi_cpu"], 50),
            key + "detection_rate_facing": st["facing_ok"] / max(facing, 1),
            key + "ok_rate": st["ok"] / n,
            key + "false_pose_rate": st["false_pose"] / n,
            key + "position_error_mm_median": _pct(st["pos"], 50),
            key + "position_error_mm_p95": _pct(st["pos"], 95),
            key + "rotation_error_deg_median": _pct(st["rot"], 50),
            key + "corner_error_px_median": _pct(st["corner_px"], 50),
            key + "corner_error_px_p95": _pct(st["corner_px"], 95),
        })
    if "aruco" in stats and "apriltag" in stats:
        # the same views ran on both back to back: per-view time ratios, then their median
        a, b = stats["apriltag"], stats["aruco"]
        for what, name in (("detect_ms", "detect"), ("full_cpu", "track_cpu_full")):
            out["tag_apriltag_over_aruco_%s_ratio_median" % name] = _pct(
                np.asarray(a[what]) / np.asarray(b[what]), 50)
        # (the search-window views can differ: the ratio of the medians)
        out["tag_apriltag_over_aruco_track_cpu_roi_ratio"] = (
            _pct(a["roi_cpu"], 50) / _pct(b["roi_cpu"], 50))
    out.update({"opencv_threads": cv2.getNumThreads(), "load_average_1min": load})
    return out


def measure(repeats=3, threads=1, hand_only=False, tag_backends=("aruco", "apriltag")):
    result = {}
    if not hand_only:
        from vs_grasping.bench.detector_bench import measure_detector
        result.update(measure_detector())
    cv2.setNumThreads(threads)
    result.update(hand_tracker_figures(repeats, tag_backends))
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in result.items()}


def main(argv=None):
    from vs_grasping.perception.tag_detector import BACKENDS
    parser = argparse.ArgumentParser(description="Perception benchmark (JSON on stdout).")
    parser.add_argument("--repeats", type=int, default=3, help="timing passes over the views")
    parser.add_argument("--threads", type=int, default=1,
                        help="OpenCV threads (negative: OpenCV's default)")
    parser.add_argument("--hand-only", action="store_true",
                        help="only the hand tracker's keys (skip the object detector's)")
    parser.add_argument("--tag-backends", default=",".join(BACKENDS[::-1]),
                        help="comma-separated tag detector backends to compare (tag_<backend>_* "
                             "keys; %s)" % " | ".join(BACKENDS))
    args, _ = parser.parse_known_args(argv)
    if args.threads == 0:
        parser.error("--threads must be >= 1 (or negative for OpenCV's default)")
    backends = tuple(b for b in args.tag_backends.split(",") if b)
    unknown = [b for b in backends if b not in BACKENDS]
    if unknown:
        parser.error("unknown --tag-backends %s (known: %s)" % (unknown, ", ".join(BACKENDS)))
    print(json.dumps(measure(max(1, args.repeats), args.threads, args.hand_only, backends)))
