"""The ONNX detector loader (no master, no torch): YOLOv8-layout models, metadata, failures.

Uses the tiny fake models in test/data (made by test/data/make_fake_yolo_onnx.py): a constant
[1, 84, 6] table with COCO names in the ONNX metadata, as an ultralytics export carries them.
"""
import os

import numpy as np
import pytest
import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.perception.detector import (Detector, ModelError, average_precision, box_iou,
                                             letterbox_params, match_detections, nms, parse_names)

DATA = os.path.join(PACKAGE_ROOT, "test", "data")
COCO_MODEL = os.path.join(DATA, "fake_yolov8_coco.onnx")
SHIPPED = os.path.join(PACKAGE_ROOT, "models", "vs_grasping_yolo.onnx")


def test_coco_export_metadata_gives_names_and_input_size():
    det = Detector(COCO_MODEL, score_threshold=0.25)
    assert len(det.class_names) == 80
    assert det.class_names[39] == "bottle" and det.class_names[41] == "cup"
    assert det.class_names[49] == "orange"
    assert det.input_hw == (64, 64)


def test_decode_letterbox_nms_and_class_filter():
    det = Detector(COCO_MODEL, score_threshold=0.25, nms_iou=0.45)
    rgb = np.zeros((96, 128, 3), np.uint8)          # 128x96 -> scale 0.5, 64x48, 8 px pad rows
    dets = det.detect(rgb)
    # best first; the overlapping 0.6 cup is suppressed, the 0.1 orange is under the threshold
    assert [(d.class_name, round(d.score, 2)) for d in dets] == [
        ("cup", 0.9), ("bottle", 0.5), ("cup", 0.3)]
    # input box cx 32, cy 16, w 20, h 10 -> (22, 11, 42, 21) -> minus pad, / scale
    np.testing.assert_allclose(dets[0].box, [44.0, 6.0, 84.0, 26.0], atol=1e-4)
    np.testing.assert_allclose(dets[1].box, [12.0, 48.0, 28.0, 80.0], atol=1e-4)
    only = det.detect(rgb, classes=["bottle"])
    assert [d.class_name for d in only] == ["bottle"]
    t = det.last_timing
    assert t.pre_ms >= 0 and t.inference_ms > 0 and t.post_ms >= 0


def test_each_prediction_has_its_best_class_and_one_object_one_box():
    det = Detector(COCO_MODEL, score_threshold=0.25, nms_iou=0.45)
    bottle, cup = det.class_ids["bottle"], det.class_ids["cup"]
    raw = np.zeros((4 + len(det.class_names), 3), np.float32)
    raw[:4, 0] = [20, 20, 10, 20]                  # cx, cy, w, h: a bottle, cup 0.3 as well
    raw[4 + bottle, 0], raw[4 + cup, 0] = 0.9, 0.3
    raw[:4, 1] = [50, 20, 10, 10]                  # a cup elsewhere
    raw[4 + cup, 1] = 0.8
    raw[:4, 2] = [20, 21, 10, 19]                  # the bottle again, guessed a cup (IoU 0.95)
    raw[4 + cup, 2], raw[4 + bottle, 2] = 0.5, 0.1
    lb = letterbox_params(64, 64, 64, 64)
    boxes = lambda ds: [(d.class_name, round(d.score, 2)) for d in ds]
    assert boxes(det.postprocess(raw, lb, (64, 64))) == [("bottle", 0.9), ("cup", 0.8)]
    assert boxes(det.postprocess(raw, lb, (64, 64), [cup])) == [("cup", 0.8)]
    assert boxes(det.postprocess(raw, lb, (64, 64), [bottle])) == [("bottle", 0.9)]
    keep_all = Detector(COCO_MODEL, score_threshold=0.25, nms_iou=0.45, cross_class_iou=1.0)
    assert boxes(keep_all.postprocess(raw, lb, (64, 64), [cup])) == [("cup", 0.8), ("cup", 0.5)]


def test_nms_off_keeps_overlapping_boxes():
    det = Detector(COCO_MODEL, score_threshold=0.25, nms_iou=1.0)
    scores = [round(d.score, 2) for d in det.detect(np.zeros((64, 64, 3), np.uint8), ["cup"])]
    assert scores == [0.9, 0.6, 0.3]


def test_sidecar_yaml_supplies_names_when_the_model_has_none(tmp_path):
    nometa = os.path.join(DATA, "fake_yolov8_nometa.onnx")
    with pytest.raises(ModelError, match="no class names"):
        Detector(nometa)
    side = tmp_path / "names.yaml"
    names = ["c%d" % i for i in range(80)]
    names[41] = "mug"
    side.write_text(yaml.safe_dump({"names": names, "imgsz": [64, 64]}))
    det = Detector(nometa, metadata_path=str(side))
    assert det.detect(np.zeros((64, 64, 3), np.uint8))[0].class_name == "mug"


def test_missing_model_fails_with_a_clear_message(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        Detector(str(tmp_path / "nothing.onnx"))


def test_malformed_model_fails_with_a_clear_message(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"this is not a protobuf" * 10)
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        Detector(str(bad))


def test_wrong_output_layout_fails_at_load():
    with pytest.raises(ModelError, match=r"\[1, 4 \+ nc, N\]"):
        Detector(os.path.join(DATA, "fake_wrong_layout.onnx"))


def test_malformed_sidecar_fails_at_load(tmp_path):
    side = tmp_path / "m.yaml"
    side.write_text("names: [unclosed")
    with pytest.raises(ModelError, match="not valid YAML"):
        Detector(COCO_MODEL, metadata_path=str(side))
    side.write_text(yaml.safe_dump({"names": ["a", "b"]}))     # 2 names, 80 score rows
    with pytest.raises(ModelError, match="nc = 2"):
        Detector(COCO_MODEL, metadata_path=str(side))


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        Detector(COCO_MODEL, threads=0)
    with pytest.raises(ValueError):
        Detector(COCO_MODEL, score_threshold=1.5)


def test_parse_names_forms():
    assert parse_names("{0: 'person', 1: 'cup'}") == {0: "person", 1: "cup"}
    assert parse_names(["a", "b"]) == {0: "a", 1: "b"}
    with pytest.raises(ValueError):
        parse_names({0: "a", 2: "b"})
    with pytest.raises(ValueError):
        parse_names("__import__('os')")


def test_letterbox_nms_iou_helpers():
    lb = letterbox_params(640, 480, 320, 256)
    assert lb.scale == 0.5 and (lb.new_w, lb.new_h) == (320, 240) and lb.pad_y == 8.0
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30]], float)
    assert nms(boxes, np.array([0.5, 0.9, 0.7]), 0.5) == [1, 2]
    assert box_iou(boxes[:1], boxes[1:2])[0, 0] == pytest.approx(90 / 110)


def test_average_precision_and_matching():
    class D:
        def __init__(self, box, score):
            self.box, self.score = np.array(box, float), score
    gt = np.array([[0, 0, 10, 10], [20, 0, 30, 10]], float)
    dets = [D([0, 0, 10, 10], 0.9), D([50, 50, 60, 60], 0.8), D([20, 0, 30, 10], 0.7),
            D([100, 0, 110, 10], 0.6)]
    scores, tp = match_detections(dets, gt, np.array([[99, 0, 111, 11]]))
    assert tp == [True, False, True]                  # the last one lies on an ignore box
    # precision 1, 1/2, 2/3 at recall .5, .5, 1 -> AP = .5 * 1 + .5 * 2/3
    assert average_precision(scores, tp, 2) == pytest.approx(0.5 + 0.5 * 2 / 3)
    assert average_precision([], [], 3) == 0.0


def test_shipped_model_loads_with_its_metadata():
    det = Detector(SHIPPED)
    assert det.class_names == ["bottle", "cup", "orange"]
    assert os.path.getsize(SHIPPED) < 15e6
    with open(os.path.splitext(SHIPPED)[0] + ".yaml") as f:
        meta = yaml.safe_load(f)
    assert list(det.input_hw) == meta["imgsz"]
    for key in ("command", "train_minutes"):
        assert key in meta["training"]
    assert meta["dataset"]["train_images"] > 1000
    assert meta["heldout_metrics"]["mAP50"] >= 0.95
