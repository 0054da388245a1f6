#!/usr/bin/env python3
"""Writes the tiny fake YOLOv8-layout ONNX models of test/test_detector_loader.py (run once by a
developer with `onnx` installed, e.g. from requirements-train.txt; the files are committed, so
`make test` needs neither onnx nor torch):

  fake_yolov8_coco.onnx   input images [1, 3, 64, 64]; output0 [1, 84, 6] = a constant table
                          (plus 0 * mean(images)), metadata_props 'names' (the 80 COCO classes,
                          as ultralytics writes str(dict)) and 'imgsz' ('[64, 64]')
  fake_yolov8_nometa.onnx the same graph without metadata (names must come from a sidecar)
  fake_wrong_layout.onnx  output [1, 6, 84] (transposed): not the YOLOv8 layout
"""
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

COCO = ["person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
        "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat",
        "dog", "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack",
        "umbrella", "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball",
        "kite", "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket",
        "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
        "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair",
        "couch", "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse",
        "remote", "keyboard", "cell phone", "microwave", "oven", "toaster", "sink",
        "refrigerator", "book", "clock", "vase", "scissors", "teddy bear", "hair drier",
        "toothbrush"]
BOTTLE, CUP, ORANGE = COCO.index("bottle"), COCO.index("cup"), COCO.index("orange")


def table():
    """[84, 6]: anchors (cx, cy, w, h in input px, class scores)."""
    t = np.zeros((84, 6), np.float32)
    rows = [  # cx, cy, w, h, class, score
        (32.0, 16.0, 20.0, 10.0, CUP, 0.90),     # the best cup
        (33.0, 16.0, 20.0, 10.0, CUP, 0.60),     # overlaps it (IoU ~0.9): removed by NMS
        (10.0, 40.0, 8.0, 16.0, BOTTLE, 0.50),
        (50.0, 50.0, 10.0, 10.0, ORANGE, 0.10),  # below a 0.25 threshold
        (50.0, 20.0, 6.0, 6.0, CUP, 0.30),       # a second, separate cup
    ]
    for j, (cx, cy, w, h, c, s) in enumerate(rows):
        t[:4, j] = cx, cy, w, h
        t[4 + c, j] = s
    return t


def model(transposed=False, metadata=True):
    t = table()
    if transposed:
        t = t.T.copy()
    const = numpy_helper.from_array(t[None], "table")
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("Add", ["table", "nothing"], ["output0"]),
    ]
    zero = numpy_helper.from_array(np.array(0.0, np.float32), "zero")
    graph = helper.make_graph(
        nodes, "fake_yolov8",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(t[None].shape))],
        initializer=[const, zero])
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)],
                          producer_name="vs_grasping test")
    m.ir_version = 8
    if metadata:
        for k, v in (("names", str(dict(enumerate(COCO)))), ("imgsz", "[64, 64]"),
                     ("task", "detect")):
            p = m.metadata_props.add()
            p.key, p.value = k, v
    onnx.checker.check_model(m)
    return m


if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    onnx.save(model(), os.path.join(here, "fake_yolov8_coco.onnx"))
    onnx.save(model(metadata=False), os.path.join(here, "fake_yolov8_nometa.onnx"))
    onnx.save(model(transposed=True), os.path.join(here, "fake_wrong_layout.onnx"))
