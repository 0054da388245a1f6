"""Tag detector backends without the AprilTag library: the choice, its validation, and the
fallback to OpenCV's aruco when `import apriltag` fails (as on a Noetic machine without
python3-apriltag, or under Python 3.8). Needs neither the library nor PyKDL, but cv2.aruco
(opencv-contrib; not in the py38 venv's opencv-python-headless wheel). The AprilTag library's own
results and the hand tracker's use of the backends are in test_tag_detector_apriltag.py
(python3-apriltag, PyKDL)."""
import logging
import math
import sys
import types

import cv2
import numpy as np
import pytest

from vs_grasping.perception import tag_detector
from vs_grasping.perception.tag_detector import TagDetector
from vs_grasping.sim.tag_textures import tag_image


def synthetic_scene(placements, size=(640, 480), scale=4):
    """Dark grey image with tag plates (white margin) warped so that their black squares' corners
    (aruco order: top-left, top-right, bottom-right, bottom-left of the tag image) land on the
    given pixels (pixel-centre convention), rendered at `scale` x and area-averaged down.
    placements: [(tag id, 4x2 corners px)]."""
    w, h = size
    big = np.full((h * scale, w * scale), 40, np.uint8)
    for tag_id, corners in placements:
        plate = tag_image(tag_id, pixels_per_cell=32)          # 10 x 10 cells with the margin
        cell = plate.shape[0] / 10.0
        src = np.array([[cell, cell], [9 * cell, cell], [9 * cell, 9 * cell], [cell, 9 * cell]],
                       np.float32) - 0.5
        dst = ((np.asarray(corners, np.float32) + 0.5) * scale - 0.5).astype(np.float32)
        hmat = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(plate, hmat, (w * scale, h * scale), flags=cv2.INTER_LINEAR,
                                     borderValue=0)
        mask = cv2.warpPerspective(np.full_like(plate, 255), hmat, (w * scale, h * scale),
                                   flags=cv2.INTER_NEAREST, borderValue=0)
        big[mask > 0] = warped[mask > 0]
    return cv2.resize(big, size, interpolation=cv2.INTER_AREA)


def rotated_square(centre, side, angle_deg, skew=0.0):
    """Black-square corners (aruco order) of a tag of `side` px turned by `angle_deg` in the
    image (clockwise on screen, as y points down), slightly perspective-distorted by `skew`."""
    half = 0.5 * side
    base = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    base[1:3, 1] *= 1.0 + skew                   # right edge a little longer: not a square
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return np.asarray(centre, float) + base @ rot.T


class MessageRecorder(logging.Handler):
    def __init__(self):
        super().__init__()
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def make_apriltag_unimportable(monkeypatch):
    """`import apriltag` raises ImportError (a None entry in sys.modules), and the one-time
    fallback warning is armed again."""
    monkeypatch.setitem(sys.modules, "apriltag", None)
    monkeypatch.setattr(tag_detector, "_fallback_warned", False)


@pytest.fixture
def no_apriltag(monkeypatch):
    make_apriltag_unimportable(monkeypatch)


@pytest.fixture
def recorder():
    """(logger, handler): the handler keeps the messages logged."""
    log = logging.getLogger("test_tag_detector")
    handler = MessageRecorder()
    log.addHandler(handler)
    yield log, handler
    log.removeHandler(handler)


def test_apriltag_backend_falls_back_to_aruco_with_one_warning(no_apriltag, recorder):
    log, seen = recorder
    corners = rotated_square((300.0, 220.0), 40.0, 20.0)
    gray = synthetic_scene([(1, corners)])
    detector = TagDetector([0, 1, 2], backend="apriltag", logger=log)
    assert detector.backend == "aruco"
    assert len(seen.messages) == 1
    assert "import apriltag failed" in seen.messages[0] and "aruco" in seen.messages[0]
    found = detector.detect(gray)                       # and it still detects, with aruco
    assert [d.tag_id for d in found] == [1]
    assert np.linalg.norm(found[0].corners - corners, axis=1).max() < 0.15
    TagDetector([0], backend="apriltag", logger=log)    # a second detector: no second warning
    assert len(seen.messages) == 1


def test_a_foreign_apriltag_module_is_not_used(monkeypatch, recorder):
    """pip's `apriltag` package (apriltag.Detector, no apriltag.apriltag) is another API."""
    log, seen = recorder
    monkeypatch.setitem(sys.modules, "apriltag", types.ModuleType("apriltag"))
    monkeypatch.setattr(tag_detector, "_fallback_warned", False)
    assert TagDetector([0], backend="apriltag", logger=log).backend == "aruco"
    assert len(seen.messages) == 1 and "not the AprilTag 3 library" in seen.messages[0]


def test_a_family_the_library_lacks_falls_back(monkeypatch, recorder):
    log, seen = recorder
    monkeypatch.setattr(tag_detector, "_fallback_warned", False)
    assert TagDetector([0], family="36h10", backend="apriltag", logger=log).backend == "aruco"
    assert len(seen.messages) == 1 and "36h10" in seen.messages[0]


def test_backend_arguments_are_validated():
    with pytest.raises(ValueError, match="backend"):
        TagDetector([0], backend="visp")
    with pytest.raises(ValueError, match="apriltag_decimate"):
        TagDetector([0], backend="apriltag", apriltag_decimate=8)
    with pytest.raises(ValueError, match="max_hamming"):
        TagDetector([0], backend="apriltag", max_hamming=3)
    assert TagDetector([0]).backend == "aruco"          # the default needs no optional package


@pytest.mark.parametrize("angle_deg", [0.0, 90.0, 180.0, 270.0, 33.0])
def test_aruco_corners_follow_the_tag_image_at_any_rotation(angle_deg):
    """The convention the apriltag backend is mapped to: corner 0 is the tag image's top-left
    wherever the turn puts it on screen."""
    corners = rotated_square((320.0, 240.0), 44.0, angle_deg, skew=0.06)
    found = TagDetector([2]).detect(synthetic_scene([(2, corners)]))
    assert [d.tag_id for d in found] == [2]
    assert np.linalg.norm(found[0].corners - corners, axis=1).max() < 0.15
