"""The tag detector's apriltag backend (the AprilTag 3 library, python3-apriltag): its corners in
aruco order (tag image top-left, top-right, bottom-right, bottom-left) in the pixel-centre
convention, the ids it reports, and the hand tracker on rendered wrist views with either backend.
Needs python3-apriltag (Debian 12, Python 3.11) and PyKDL (the hand tracker)."""
import logging

import cv2
import numpy as np
import pytest

from test_tag_detector import (MessageRecorder, make_apriltag_unimportable, rotated_square,
                               synthetic_scene)
from vs_grasping.bench.perception_bench import (load_hand_tracker, pose_errors, pregrasp_views,
                                                render_view, tag_corners_truth)
from vs_grasping.perception.hand_tracker import HandTracker, HandTrackerConfig
from vs_grasping.perception.tag_bundle import TagBundle
from vs_grasping.perception.tag_detector import BACKENDS, TagDetector
from vs_grasping.sim.simulator import SimConfig, Simulator

ROTATIONS_DEG = [0.0, 90.0, 180.0, 270.0, 33.0, -128.0]


def test_the_library_is_installed():
    import apriltag
    assert hasattr(apriltag, "apriltag")
    assert TagDetector([0], backend="apriltag").backend == "apriltag"


@pytest.mark.parametrize("angle_deg", ROTATIONS_DEG)
def test_apriltag_corners_are_in_aruco_order_at_any_rotation(angle_deg):
    corners = rotated_square((320.0, 240.0), 44.0, angle_deg, skew=0.06)
    gray = synthetic_scene([(2, corners)])
    # the library's own corners, only reordered and shifted (-0.5 px): about a tenth of a pixel
    raw = TagDetector([2], backend="apriltag", refinement="none").detect(gray)
    assert [d.tag_id for d in raw] == [2] and not raw[0].refined
    raw_err = np.linalg.norm(raw[0].corners - corners, axis=1).max()
    # refined by the edge fit, as the hand tracker uses them
    found = TagDetector([2], backend="apriltag").detect(gray)
    err = np.linalg.norm(found[0].corners - corners, axis=1).max()
    print("rotation %.0f deg: corner error %.3f px raw, %.3f px refined" % (angle_deg, raw_err,
                                                                             err))
    assert raw_err < 0.3                   # a wrong order is ~40 px off, no shift ~0.7 px
    assert found[0].refined and err < 0.15


@pytest.mark.parametrize("decimate", [1.0, 2.0])
def test_apriltag_reports_only_the_wanted_ids(decimate):
    tag0 = np.array([[200.3, 150.2], [241.1, 156.7], [236.4, 198.9], [195.2, 191.6]])
    tag5 = tag0 + [220.0, 90.0]
    tag2 = rotated_square((430.0, 330.0), 36.0, 200.0)
    tag1 = rotated_square((110.0, 390.0), 30.0, -70.0)
    gray = synthetic_scene([(0, tag0), (5, tag5), (2, tag2), (1, tag1)])
    detector = TagDetector([0, 1, 2], backend="apriltag", apriltag_decimate=decimate)
    found = detector.detect(gray)
    assert [d.tag_id for d in found] == [0, 1, 2]                 # id 5 is not ours
    for det, truth in zip(found, (tag0, tag1, tag2)):
        assert np.linalg.norm(det.corners - truth, axis=1).max() < 0.15
    # the same tags as aruco, and nothing in an empty frame
    assert [d.tag_id for d in TagDetector([0, 1, 2]).detect(gray)] == [0, 1, 2]
    assert detector.detect(np.full_like(gray, 128)) == []


def test_apriltag_in_a_window_and_a_crop_gives_full_image_pixels():
    corners = rotated_square((400.0, 180.0), 40.0, 15.0)
    gray = synthetic_scene([(1, corners)])
    detector = TagDetector([1], backend="apriltag")
    in_roi = detector.detect(gray, roi=(340, 120, 470, 250))
    crop = np.ascontiguousarray(gray[120:250, 340:470])
    in_crop = detector.detect(crop, offset=(340, 120), image_size=(640, 480))
    for found in (in_roi, in_crop):
        assert [d.tag_id for d in found] == [1]
        assert np.linalg.norm(found[0].corners - corners, axis=1).max() < 0.15
    assert detector.detect(gray, roi=(0, 0, 200, 200)) == []      # the tag is elsewhere


# ---------------------------------------------------------------------------- hand tracker
@pytest.fixture(scope="module")
def rendered(urdf, kin):
    """27 rendered pregrasp views (turned approach, rolls that show one or two tags):
    (rgb, depth, truth), and the camera model."""
    with Simulator(SimConfig(depth_noise=True, seed=3), urdf_xml=urdf) as sim:
        views = pregrasp_views(sim, kin, rolls_deg=(-140, -20, 100), approach_yaws_deg=(35.0,))
        return [render_view(sim, v) for v in views], sim.config.camera


@pytest.mark.parametrize("backend", ["aruco", "apriltag"])
def test_hand_tracker_with_either_backend(urdf, rendered, backend):
    views, camera = rendered
    tracker = load_hand_tracker(urdf, camera.matrix(), tag_backend=backend)
    assert tracker.detector.backend == backend
    facing = facing_ok = in_window = 0
    pos, corner = [], []
    for i, (rgb, depth, truth) in enumerate(views):
        tracker.reset()
        result = tracker.process(rgb, depth, stamp=float(i))
        facing += bool(truth["facing"])
        if not result.ok:
            continue
        facing_ok += bool(truth["facing"])
        pos.append(pose_errors(result.pose, truth["tool"])[0] * 1000.0)
        again = tracker.process(rgb, depth, stamp=float(i) + 0.066)   # tracked: the window
        assert again.ok, again.message
        in_window += again.searched_roi
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        for det in tracker.detector.detect(gray):
            if det.tag_id in truth["facing"]:
                err = det.corners - tag_corners_truth(camera, truth["tags"][det.tag_id])
                corner.append(np.linalg.norm(err, axis=1).max())
    print("\n%s: %d/%d facing views tracked, position error median %.2f mm, max %.2f mm, "
          "corner error median %.3f px, %d tracked in the window"
          % (backend, facing_ok, facing, np.median(pos), max(pos), np.median(corner), in_window))
    assert facing >= 10 and facing_ok == facing          # every facing tag found
    assert in_window >= facing                        # and tracked in its window
    assert np.median(pos) < 1.0 and max(pos) < 3.0
    assert np.median(corner) < 0.06 and max(corner) < 0.3


def test_hand_tracker_config_fallback_and_validation(monkeypatch):
    """Without the library the hand tracker asks for apriltag and gets aruco, with a warning
    through its logger."""
    make_apriltag_unimportable(monkeypatch)
    log, seen = logging.getLogger("test_tag_detector_apriltag"), MessageRecorder()
    monkeypatch.setattr(log, "handlers", [seen])         # only for this test
    config = HandTrackerConfig(tag_backend="apriltag")
    tracker = HandTracker(TagBundle(0.04, {0: np.eye(4)}, np.eye(4)),
                          np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]), config=config,
                          logger=log)
    assert tracker.detector.backend == "aruco" and len(seen.messages) == 1
    assert HandTrackerConfig().tag_backend in BACKENDS
    with pytest.raises(ValueError, match="tag_backend"):
        HandTrackerConfig(tag_backend="visp").validate()
    with pytest.raises(ValueError, match="apriltag_decimate"):
        HandTrackerConfig(apriltag_decimate=0.5).validate()
