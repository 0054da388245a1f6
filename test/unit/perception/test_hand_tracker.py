"""Hand tracker core (no ROS master): tag bundle, tag detector, pose from rendered images.

Accuracy is measured on images rendered by the simulator over pregrasp-like arm poses (the hand
8 cm behind each grid position, approaching straight or turned 35 deg, wrist rolled in 30 deg
steps, head turned to the position; vs_grasping.bench.perception_bench.pregrasp_views) and
compared with the simulator's true hand_tool pose in its camera frame. Every figure is printed
(pytest -s shows them) and asserted.
"""
import math

import cv2
import numpy as np
import pytest
import yaml

from vs_grasping.bench.perception_bench import (HAND_CONFIG, HandView, head_pan_towards,
                                                load_hand_stream, load_hand_tracker, pose_errors,
                                                pregrasp_views, render_view)
from vs_grasping.params import fill_dataclass
from vs_grasping.perception.hand_stream import MarkerTrackerParams
from vs_grasping.perception.hand_tracker import (HandTracker, HandTrackerConfig, TrackingStatus,
                                                 rotation_distance)
from vs_grasping.perception.tag_bundle import TagBundle, square_corners
from vs_grasping.perception.tag_detector import TagDetector
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig, Simulator
from test_tag_detector import synthetic_scene     # the same tag plates, ROS-free there

# 216 views: 9 grid positions x 2 approach yaws x 12 wrist rolls; the rolls include those
# (-140, -20, 100 deg) that show two tags at once on the turned approach.
ROLLS_DEG = range(-170, 190, 30)



@pytest.fixture(scope="module")
def sim(urdf):
    s = Simulator(SimConfig(depth_noise=True, seed=7), urdf_xml=urdf)   # sensor-like depth
    yield s
    s.close()


@pytest.fixture(scope="module")
def bundle(urdf):
    return TagBundle.from_urdf(urdf, 0.04)


@pytest.fixture(scope="module")
def camera(sim):
    return sim.config.camera.matrix()


@pytest.fixture(scope="module")
def rendered(sim, kin):
    """The pregrasp views, rendered once: [(view, rgb, depth, truth)]."""
    views = pregrasp_views(sim, kin, rolls_deg=ROLLS_DEG)
    return [(v,) + render_view(sim, v) for v in views]


def tracker_for(urdf, camera, **overrides):
    return load_hand_tracker(urdf, camera, **overrides)


def noisy(rgb, rng, sigma=3.0, blur=0.7):
    """A camera-like version of a clean render: slight blur plus Gaussian pixel noise."""
    img = cv2.GaussianBlur(rgb, (0, 0), blur).astype(np.float32)
    img += rng.normal(0.0, sigma, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def project(k, pts):
    return np.c_[k[0, 0] * pts[:, 0] / pts[:, 2] + k[0, 2],
                 k[1, 1] * pts[:, 1] / pts[:, 2] + k[1, 2]]


# ---------------------------------------------------------------------------- bundle
def test_bundle_matches_the_simulated_wrist(sim, kin, bundle):
    rng = np.random.default_rng(1)
    for _ in range(3):
        sim.reset(kin.random_q(rng, margin=0.2))
        tag0_inv = np.linalg.inv(sim.link_pose("wrist_tag_0"))
        for i in (0, 1, 2):
            np.testing.assert_allclose(tag0_inv @ sim.link_pose("wrist_tag_%d" % i),
                                       bundle.tag_pose(i), atol=1e-6)
        np.testing.assert_allclose(tag0_inv @ sim.link_pose("hand_tool"), bundle.tool_pose,
                                   atol=1e-6)
    # tags 120 deg apart around the wrist, hand point 11 cm along the fingers from tag 0
    assert math.degrees(rotation_distance(bundle.tag_pose(1)[:3, :3], np.eye(3))) == \
        pytest.approx(120.0, abs=1e-6)
    assert np.linalg.norm(bundle.tool_pose[:3, 3]) > 0.1


def test_bundle_file_round_trip_and_bad_bundles(tmp_path, urdf, bundle):
    path = tmp_path / "bundle.yaml"
    path.write_text(yaml.safe_dump(bundle.to_dict()))
    loaded = TagBundle.from_yaml(str(path))
    assert loaded.ids == (0, 1, 2) and loaded.tag_size == pytest.approx(0.04)
    for i in loaded.ids:
        np.testing.assert_allclose(loaded.object_points(i), bundle.object_points(i), atol=1e-9)
    np.testing.assert_allclose(loaded.tool_pose, bundle.tool_pose, atol=1e-9)
    with pytest.raises(ValueError, match="not rigid"):
        TagBundle.from_urdf(urdf, 0.04, mount_link="j2s6s300_link_5")
    with pytest.raises(ValueError, match="tag_size"):
        TagBundle.from_urdf(urdf, 0.0)
    with pytest.raises(ValueError, match="main tag"):
        TagBundle(0.04, {1: np.eye(4)}, np.eye(4))
    with pytest.raises(ValueError, match="malformed"):
        TagBundle.from_dict({"tag_size": 0.04, "tags": {}})


# ---------------------------------------------------------------------------- detector
def test_detector_reports_only_bundle_ids_with_subpixel_corners():
    tag0 = np.array([[200.3, 150.2], [241.1, 156.7], [236.4, 198.9], [195.2, 191.6]])
    tag5 = tag0 + [220.0, 90.0]
    tag2 = np.array([[420.6, 300.1], [452.2, 311.8], [447.5, 350.4], [415.9, 337.3]])
    gray = synthetic_scene([(0, tag0), (5, tag5), (2, tag2)])
    found = TagDetector([0, 1, 2]).detect(gray)
    assert [d.tag_id for d in found] == [0, 2]                  # id 5 is not ours
    for det, truth in zip(found, (tag0, tag2)):
        err = np.linalg.norm(det.corners - truth, axis=1).max()
        print("synthetic tag %d: corner error %.3f px" % (det.tag_id, err))
        assert err < 0.15
    # without refinement the corners are only pixel-accurate
    coarse = TagDetector([0, 1, 2], refinement="none").detect(gray)
    assert np.linalg.norm(coarse[0].corners - tag0, axis=1).max() > 0.15


def test_decimated_first_pass_finds_the_same_tags_with_the_same_corners():
    """decimate=2 looks for quadrilaterals at half size and decodes only around them: the same
    tags as the full-size search, corners identical (they are refined at full size); a frame
    without tags is answered by the small pass alone. (Its time is measured on rendered wrist
    views, README: four tags spread over the frame, as here, are four windows and gain nothing.)"""
    tag0 = np.array([[200.3, 150.2], [241.1, 156.7], [236.4, 198.9], [195.2, 191.6]])
    tag5 = tag0 + [220.0, 90.0]
    tag2 = np.array([[420.6, 300.1], [452.2, 311.8], [447.5, 350.4], [415.9, 337.3]])
    small = np.array([[100.2, 380.4], [126.9, 382.0], [125.7, 408.3], [99.1, 406.6]])  # 27 px
    gray = synthetic_scene([(0, tag0), (5, tag5), (2, tag2), (1, small)])
    full, decimated = TagDetector([0, 1, 2]), TagDetector([0, 1, 2], decimate=2)
    a, b = full.detect(gray), decimated.detect(gray)
    assert [d.tag_id for d in a] == [d.tag_id for d in b] == [0, 1, 2]
    for x, y in zip(a, b):
        np.testing.assert_allclose(x.corners, y.corners, atol=1e-9)
    windows = decimated._first_pass(gray)
    assert windows and sum((w[2] - w[0]) * (w[3] - w[1]) for w in windows) < 0.4 * gray.size
    assert decimated._first_pass(np.full_like(gray, 128)) == []        # nothing to decode
    assert decimated.detect(np.full_like(gray, 128)) == []

    with pytest.raises(ValueError, match="decimate"):
        TagDetector([0], decimate=0)


def test_detector_maps_a_plate_outline_to_its_black_square():
    square = np.array([[300.0, 200.0], [340.0, 204.0], [337.0, 243.0], [297.0, 240.0]])
    gray = synthetic_scene([(1, square)])
    centre = square.mean(axis=0)
    plate_outline = centre + (square - centre) * 10.0 / 8.0     # the white plate's outer edge
    det = TagDetector([1]).square_of(gray, plate_outline, 1)
    assert det is not None and det.from_plate
    assert np.linalg.norm(det.corners - square, axis=1).max() < 0.3


# ---------------------------------------------------------------------------- accuracy
def run_views(tracker, rendered, image_noise=None):
    rng = np.random.default_rng(11)
    stats = {"pos": [], "rot": [], "facing": 0, "facing_ok": 0, "ok": 0, "checks": {},
             "ids": set(), "multi": [], "false": 0}
    for i, (view, rgb, depth, truth) in enumerate(rendered):
        image = noisy(rgb, rng) if image_noise else rgb
        tracker.reset()                               # every view on its own: no prior
        result = tracker.process(image, depth, stamp=float(i))
        assert result.status in (TrackingStatus.OK, TrackingStatus.NOT_SEEN,
                                 TrackingStatus.REJECTED), result.message
        stats["facing"] += bool(truth["facing"])
        if not result.ok:
            assert result.pose is None
            continue
        assert np.all(np.isfinite(result.pose))
        stats["ok"] += 1
        stats["facing_ok"] += bool(truth["facing"])
        e_pos, e_rot = pose_errors(result.pose, truth["tool"])
        stats["pos"].append(e_pos * 1000.0)
        stats["rot"].append(math.degrees(e_rot))
        stats["false"] += e_pos > 0.015
        stats["checks"][result.flip_check] = stats["checks"].get(result.flip_check, 0) + 1
        stats["ids"].update(result.tag_ids)
        if len(result.tag_ids) > 1:
            stats["multi"].append(e_pos * 1000.0)
    return stats


@pytest.mark.parametrize("image_noise", [False, True], ids=["clean", "blur_noise"])
def test_hand_tool_accuracy_over_pregrasp_views(urdf, camera, rendered, image_noise):
    stats = run_views(tracker_for(urdf, camera), rendered, image_noise)
    pos, rot = np.array(stats["pos"]), np.array(stats["rot"])
    rate = stats["facing_ok"] / stats["facing"]
    print("\nhand tracker (%s): %d views, %d with a tag facing the camera, detection rate %.3f, "
          "OK %d; position error median %.2f mm, p95 %.2f mm, max %.2f mm; rotation error "
          "median %.2f deg, p95 %.2f deg; multi-tag views %d (max %.2f mm); flip checks %s"
          % ("noisy" if image_noise else "clean", len(rendered), stats["facing"], rate,
             stats["ok"], np.median(pos), np.percentile(pos, 95), pos.max(), np.median(rot),
             np.percentile(rot, 95), len(stats["multi"]), max(stats["multi"], default=0),
             stats["checks"]))
    assert stats["facing"] >= 0.5 * len(rendered)
    assert rate >= 0.95
    assert stats["ids"] == {0, 1, 2}                  # every tag carried some views
    assert len(stats["multi"]) >= 5                   # and tag pairs were solved together
    assert max(stats["multi"]) < 5.0
    assert np.median(pos) < 2.0 and np.percentile(pos, 95) < 5.0 and pos.max() < 15.0
    assert np.median(rot) < 1.0 and np.percentile(rot, 95) < 2.0
    assert stats["false"] == 0


# ---------------------------------------------------------------------------- no pose
def test_no_visible_tag_gives_not_seen(sim, urdf, camera):
    tracker = tracker_for(urdf, camera)
    sim.reset(load_named_poses()["resting"])          # hand folded beside the torso
    rgb, depth, _ = sim.render()
    result = tracker.process(rgb, depth, stamp=0.0)
    assert result.status == TrackingStatus.NOT_SEEN and result.pose is None
    assert result.status_name == "NOT_SEEN" and "no tag" in result.message


def test_corrupted_images_never_give_a_pose(urdf, camera, rendered):
    tracker = tracker_for(urdf, camera)
    view, rgb, depth, truth = next(r for r in rendered if r[3]["facing"])
    assert tracker.process(rgb, depth, stamp=0.0).ok
    black = np.zeros_like(rgb)
    result = tracker.process(black, depth, stamp=0.066)   # right after a good frame
    assert result.status == TrackingStatus.NOT_SEEN and result.pose is None
    rng = np.random.default_rng(3)
    static = rng.integers(0, 256, rgb.shape, dtype=np.uint8)
    assert tracker.process(static, None, stamp=0.133).status == TrackingStatus.NOT_SEEN
    nan_depth = np.full(depth.shape, np.nan, np.float32)
    assert tracker.process(black, nan_depth, stamp=0.2).status == TrackingStatus.NOT_SEEN
    for bad in (rgb.astype(np.float32), rgb[:8, :8], np.zeros((480, 640, 2), np.uint8)):
        result = tracker.process(bad, None, stamp=0.3)
        assert result.status == TrackingStatus.INVALID_INPUT and result.pose is None


def test_depth_that_disagrees_with_the_tags_is_rejected(urdf, camera, rendered):
    tracker = tracker_for(urdf, camera)
    view, rgb, depth, truth = next(r for r in rendered if r[3]["facing"])
    result = tracker.process(rgb, depth + 0.10, stamp=0.0)
    assert result.status == TrackingStatus.REJECTED and result.pose is None
    assert "depth" in result.message
    # without depth the same image is fine, and a depth image of another size is ignored
    tracker.reset()
    assert tracker.process(rgb, None, stamp=1.0).ok
    tracker.reset()
    assert tracker.process(rgb, depth[::2, ::2], stamp=2.0).ok


# ---------------------------------------------------------------------------- flips
@pytest.fixture(scope="module")
def flip_case(sim, kin, urdf, bundle, camera):
    """A single-tag view seen 15-25 deg off face-on, and a corner noise draw under which the
    flipped planar solution fits the corners better than the true one (the trap)."""
    yaw = math.radians(50.0)                 # approach turned left: a tag can face the camera
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0],
                   [0, 0, 1]])
    target = np.eye(4)
    target[:3, :3] = rz @ np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    target[:3, 3] = [0.55, -0.30, 0.85]
    ik = kin.ik(target, seed=load_named_poses()["ready"], prefer="distance",
                rng=np.random.default_rng(0))
    assert ik.success, ik.message
    pan = head_pan_towards(sim, target[:3, 3])
    detector = TagDetector([0, 1, 2])
    for roll in range(40, 100, 2):
        q = ik.q.copy()
        q[5] += math.radians(roll)
        rgb, depth, truth = render_view(sim, HandView((0, 0), math.radians(roll), q, pan))
        dets = detector.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
        if len(dets) != 1 or dets[0].tag_id not in truth["facing"]:
            continue
        tag = truth["tags"][dets[0].tag_id]
        off = math.degrees(math.acos(-tag[:3, 2] @ tag[:3, 3] / np.linalg.norm(tag[:3, 3])))
        if 15.0 <= off <= 25.0:
            break
    else:
        pytest.fail("no single-tag view 15-25 deg off face-on")
    det = dets[0]
    truth_bundle = tag @ np.linalg.inv(bundle.tag_pose(det.tag_id))
    rng = np.random.default_rng(2024)
    for _ in range(2000):
        noisy_det = type(det)(det.tag_id, det.corners + rng.normal(0, 0.35, (4, 2)), 100.0)
        ok, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            square_corners(bundle.tag_size), noisy_det.corners, camera, None,
            flags=cv2.SOLVEPNP_IPPE_SQUARE)
        best_t = tvecs[int(np.argmin(errs.ravel()))]
        best_r = cv2.Rodrigues(rvecs[int(np.argmin(errs.ravel()))])[0]
        if rotation_distance(best_r, tag[:3, :3]) > math.radians(10):   # best fit is the flip
            return dict(det=noisy_det, depth=depth, truth=truth, bundle_truth=truth_bundle,
                        off_deg=off, errs=errs.ravel())
    pytest.fail("no corner noise draw makes the flipped solution fit better")


def test_single_tag_flip_is_rejected_with_depth(urdf, camera, flip_case):
    c = flip_case
    tool_truth = c["truth"]["tool"]
    # the trap is real: trusting the best reprojection gives the flipped pose
    naive = tracker_for(urdf, camera, use_depth_for_flip=False, ambiguity_ratio=1.0,
                        depth_refine=False)
    wrong = naive.estimate([c["det"]], depth=None, prior=None)
    assert wrong.ok and wrong.flip_check == "reprojection"
    wrong_err = pose_errors(wrong.pose, tool_truth)
    # the depth plane normal picks the right one
    tracker = tracker_for(urdf, camera)
    right = tracker.estimate([c["det"]], depth=c["depth"], prior=None)
    assert right.ok and right.flip_check == "depth", right.message
    right_err = pose_errors(right.pose, tool_truth)
    print("\nflip case: tag %d seen %.1f deg off face-on, IPPE errors %s px; best-reprojection "
          "pose off by %.1f mm / %.1f deg, depth-checked pose off by %.1f mm / %.1f deg"
          % (c["det"].tag_id, c["off_deg"], np.round(c["errs"], 3), wrong_err[0] * 1000,
             math.degrees(wrong_err[1]), right_err[0] * 1000, math.degrees(right_err[1])))
    assert wrong_err[0] > 0.02 and math.degrees(wrong_err[1]) > 20.0
    assert right_err[0] < 0.006 and math.degrees(right_err[1]) < 5.0


def test_single_tag_flip_without_depth_uses_the_prior_or_refuses(urdf, camera, flip_case):
    c = flip_case
    tracker = tracker_for(urdf, camera)
    refused = tracker.estimate([c["det"]], depth=None, prior=None)
    assert refused.status == TrackingStatus.REJECTED and refused.pose is None
    assert "ambiguous" in refused.message
    # a recent pose a few degrees and millimetres away settles it
    prior = c["bundle_truth"].copy()
    prior[:3, :3] = prior[:3, :3] @ cv2.Rodrigues(np.radians([3.0, -2.0, 1.0]))[0]
    prior[:3, 3] += [0.004, -0.003, 0.005]
    result = tracker.estimate([c["det"]], depth=None, prior=prior)
    assert result.ok and result.flip_check == "prior", result.message
    assert pose_errors(result.pose, c["truth"]["tool"])[0] < 0.015


# ---------------------------------------------------------------------------- streams
def test_tracking_a_moving_hand_uses_the_search_window(sim, kin, urdf, camera, rendered):
    tracker = tracker_for(urdf, camera)
    start = next(r for r in rendered if len(r[3]["facing"]) == 1)[0]
    errors, in_window = [], []
    for k in range(12):                                # 0.8 s at 15 Hz, wrist and base turning
        q = start.q + np.radians([0.6, 0.0, 0.0, 0.0, 0.0, 1.5]) * k
        rgb, depth, truth = render_view(sim, HandView(start.grid, start.roll, q, start.pan,
                                                      start.approach_yaw))
        result = tracker.process(rgb, depth, stamp=k / 15.0)
        assert result.ok, (k, result.message)
        errors.append(pose_errors(result.pose, truth["tool"])[0] * 1000)
        in_window.append(result.searched_roi)
    assert not in_window[0] and all(in_window[1:])
    assert max(errors) < 3.0
    # a jump far outside the window (the head turned fast): found by the whole-image search
    for turn in (0.4, -0.4, 0.3, -0.3):
        far_view = HandView(start.grid, start.roll, start.q, start.pan + turn, start.approach_yaw)
        rgb, depth, far_truth = render_view(sim, far_view)
        shift = np.linalg.norm(project(camera, far_truth["tool"][None, :3, 3])
                               - project(camera, truth["tool"][None, :3, 3]))
        if far_truth["facing"] and shift > 150.0:
            break
    else:
        pytest.fail("no head turn shows the tag far from where it was")
    result = tracker.process(rgb, depth, stamp=12 / 15.0)
    assert result.ok and not result.searched_roi
    assert pose_errors(result.pose, far_truth["tool"])[0] < 0.003
    # an old pose is neither a prior nor a window
    result = tracker.process(rgb, depth, stamp=100.0)
    assert result.ok and not result.searched_roi


# ---------------------------------------------------------------------------- settings
def test_settings_are_validated_and_documented():
    with pytest.raises(ValueError, match="max_reprojection_error"):
        HandTrackerConfig(max_reprojection_error=-1.0).validate()
    with pytest.raises(ValueError, match="corner_refinement"):
        HandTrackerConfig(corner_refinement="magic").validate()
    with pytest.raises(ValueError, match="tracker.max_reprojection_eror"):
        fill_dataclass(HandTrackerConfig, {"max_reprojection_eror": 1.0}, "tracker")
    with pytest.raises(ValueError, match="camera_matrix"):
        HandTracker(TagBundle(0.04, {0: np.eye(4)}, np.eye(4)), np.zeros((3, 3)))
    with open(HAND_CONFIG) as f:
        lines = [l for l in f if l.strip() and not l.lstrip().startswith("#")]
    undocumented = [l.strip() for l in lines if ":" in l and "#" not in l and
                    not l.rstrip().endswith(":")]
    assert not undocumented, "hand_tracker.yaml keys without a unit comment: %s" % undocumented
    with open(HAND_CONFIG) as f:
        params = fill_dataclass(MarkerTrackerParams, yaml.safe_load(f), "marker_tracker")
    assert params.tracker.corner_refinement == "edges" and params.tag_links[0] == "wrist_tag_0"


def test_node_image_conversion_without_a_master():
    """The node's input (nodes.ros_io.image_to_numpy over cv_bridge): RGB, grey, depth in m."""
    from sensor_msgs.msg import Image
    from vs_grasping.nodes.ros_io import image_to_numpy
    rgb = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    padded = np.zeros((4, 16), np.uint8)
    padded[:, :15] = rgb.reshape(4, 15)
    msg = Image(height=4, width=5, encoding="rgb8", step=16, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_numpy(msg), rgb)
    msg = Image(height=4, width=5, encoding="bgr8", step=15, data=rgb[:, :, ::-1].tobytes())
    np.testing.assert_array_equal(image_to_numpy(msg), rgb)
    grey = rgb[:, :, 0].copy()
    msg = Image(height=4, width=5, encoding="mono8", step=5, data=grey.tobytes())
    out = image_to_numpy(msg)
    assert out.shape == (4, 5) and out.dtype == np.uint8
    np.testing.assert_array_equal(out, grey)
    mm = np.array([[0, 1000], [1500, 65535]], np.uint16)
    msg = Image(height=2, width=2, encoding="16UC1", step=4, data=mm.tobytes())
    out = image_to_numpy(msg)
    assert np.isnan(out[0, 0]) and out[1, 0] == pytest.approx(1.5)
    metres = np.array([[0.5, np.nan]], np.float32)
    msg = Image(height=1, width=2, encoding="32FC1", step=8, data=metres.tobytes())
    np.testing.assert_array_equal(image_to_numpy(msg), metres)
    with pytest.raises(ValueError, match="encoding"):
        image_to_numpy(Image(height=1, width=1, encoding="yuv422", step=2, data=b"\0\0"))
    with pytest.raises(ValueError, match="do not fit"):
        image_to_numpy(Image(height=2, width=2, encoding="rgb8", step=6, data=b"\0" * 6))


def test_node_parameters_are_validated_without_a_master():
    from vs_grasping.msg import HandTracking
    for name in ("OK", "NOT_SEEN", "REJECTED", "INVALID_INPUT"):       # one set of codes
        assert getattr(HandTracking, name) == getattr(TrackingStatus, name)
    params = MarkerTrackerParams().validate()
    assert params.tracker.tag_family == "36h11" and params.child_frame == "hand_visual"
    with pytest.raises(ValueError, match="tag_size"):
        MarkerTrackerParams(tag_size=-0.04).validate()
    with pytest.raises(ValueError, match="tag_links"):
        MarkerTrackerParams(tag_links=[]).validate()
    with pytest.raises(ValueError, match="tag_family"):
        MarkerTrackerParams(tag_family="42h0").validate()
    with pytest.raises(ValueError, match="sync_slop"):
        MarkerTrackerParams(sync_slop=5.0).validate()
    # the node's reader refuses unknown and mistyped keys by name, at any depth
    with pytest.raises(ValueError, match="marker_tracker.tag_sise"):
        fill_dataclass(MarkerTrackerParams, {"tag_sise": 0.04}, "marker_tracker")
    with pytest.raises(ValueError, match="marker_tracker.use_depth"):
        fill_dataclass(MarkerTrackerParams, {"use_depth": "yes"}, "marker_tracker")
    with pytest.raises(ValueError, match="marker_tracker.tracker.roi_margn"):
        fill_dataclass(MarkerTrackerParams, {"tracker": {"roi_margn": 0.5}}, "marker_tracker")
    p = fill_dataclass(MarkerTrackerParams, {"tag_family": "25h9", "tracker": {"roi_margin": 1}})
    assert p.tracker.tag_family == "25h9" and p.tracker.roi_margin == 1.0


# ---------------------------------------------------------------------------- the node's core
def camera_info(k, width=640, height=480, d=(0.0, 0.0, 0.0, 0.0, 0.0)):
    from sensor_msgs.msg import CameraInfo
    p = np.c_[k, np.zeros(3)]
    return CameraInfo(width=width, height=height, distortion_model="plumb_bob", D=list(d),
                      K=k.reshape(-1).tolist(), R=np.eye(3).reshape(-1).tolist(),
                      P=p.reshape(-1).tolist())


def test_hand_stream_reports_missing_camera_and_unusable_images(urdf, camera):
    stream = load_hand_stream(urdf)
    rgb = np.zeros((480, 640, 3), np.uint8)

    def undecodable():
        raise ValueError("unsupported colour encoding 'yuv422'")

    for images in ((rgb, None), undecodable):               # no camera_info: nothing decoded
        result = stream.process(images, stamp=1.0)
        assert result.status == TrackingStatus.INVALID_INPUT
        assert result.message == "no camera_info yet" and math.isnan(result.reprojection_error)
    assert stream.set_camera_info(camera_info(camera)) and stream.tracker is not None
    assert not stream.set_camera_info(camera_info(camera))          # unchanged: kept
    np.testing.assert_array_equal(stream.tracker.K, camera)
    result = stream.process(undecodable, stamp=1.0)
    assert result.status == TrackingStatus.INVALID_INPUT and "yuv422" in result.message
    result = stream.process((rgb, np.zeros((480, 640, 3), np.float32)), stamp=1.0)
    assert result.status == TrackingStatus.INVALID_INPUT and "depth" in result.message
    result = stream.process((rgb.astype(np.float32), None), stamp=1.0)
    assert result.status == TrackingStatus.INVALID_INPUT and stream.image is None
    result = stream.process((rgb, None), stamp=1.0)
    assert result.status == TrackingStatus.NOT_SEEN
    with pytest.raises(ValueError, match="camera_matrix"):
        stream.set_camera_info(camera_info(np.zeros((3, 3))))
    np.testing.assert_array_equal(stream.tracker.K, camera)        # the bad one is not taken
    # a new calibration reaches the tracker (distortion included), an empty D is rectified
    assert stream.set_camera_info(camera_info(camera, d=(0.1, 0.0, 0.0, 0.0, 0.0)))
    assert stream.tracker.D[0] == pytest.approx(0.1)
    assert stream.set_camera_info(camera_info(camera, d=()))
    assert not np.any(stream.tracker.D)


def test_hand_stream_tracks_like_the_tracker_and_draws(urdf, camera, rendered):
    view, rgb, depth, truth = next(r for r in rendered if r[3]["facing"])
    stream = load_hand_stream(urdf)
    stream.set_camera_info(camera_info(camera))
    result = stream.process(lambda: (rgb, depth), stamp=2.0)
    direct = tracker_for(urdf, camera).process(rgb, depth, stamp=2.0)
    assert result.ok and direct.ok
    np.testing.assert_allclose(result.pose, direct.pose, atol=1e-9)
    assert pose_errors(result.pose, truth["tool"])[0] < 0.01
    img = stream.debug_image(result)
    assert img.shape == rgb.shape and img.dtype == np.uint8 and np.any(img != rgb)
    grey = stream.debug_image(result, rgb[:, :, 0])
    assert grey.shape == rgb.shape


def test_hand_tracking_message_of_a_result():
    """nodes.ros_io.hand_tracking_to_msg: every field of the status; identity pose unless OK."""
    from std_msgs.msg import Header
    from vs_grasping.nodes.ros_io import hand_tracking_to_msg, pose_to_matrix
    from vs_grasping.perception.hand_tracker import HandTrackingResult
    header = Header(frame_id="camera_rgb_optical_frame")
    msg = hand_tracking_to_msg(HandTrackingResult(TrackingStatus.INVALID_INPUT, "no camera_info "
                                                  "yet"), header)
    assert msg.code == TrackingStatus.INVALID_INPUT and msg.message == "no camera_info yet"
    assert math.isnan(msg.reprojection_error) and msg.pose.orientation.w == 1.0
    assert msg.header.frame_id == "camera_rgb_optical_frame" and msg.processing_time == 0.0
    pose = np.eye(4)
    pose[:3, :3] = cv2.Rodrigues(np.array([0.1, -0.2, 0.3]))[0]
    pose[:3, 3] = [0.1, -0.05, 0.6]
    ok = HandTrackingResult(TrackingStatus.OK, "tags [1]", pose=pose, tag_ids=[1], n_corners=4,
                            reprojection_error=0.4, flip_check="depth", depth_correction=0.002,
                            time_ms=12.0)
    msg = hand_tracking_to_msg(ok, header)
    assert list(msg.tag_ids) == [1] and msg.n_corners == 4 and msg.flip_check == "depth"
    assert msg.reprojection_error == 0.4 and msg.depth_correction == 0.002
    assert msg.processing_time == pytest.approx(0.012)
    np.testing.assert_allclose(pose_to_matrix(msg.pose), pose, atol=1e-12)
