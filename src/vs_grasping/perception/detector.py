"""YOLO-family object detector run with ONNX Runtime on the CPU (no rospy, no torch).

Reads any single-stage model with the ultralytics YOLOv8 / YOLO11 ONNX export layout:
  input   one tensor [1, 3, H, W], RGB float32 in [0, 1] (letterboxed, pad value 114);
  output  one tensor [1, 4 + nc, N]: rows cx, cy, w, h in input pixels, then nc class scores
          in [0, 1] (already sigmoid; no objectness row).
The shipped model (models/vs_grasping_yolo.onnx, trained by train_detector) and a user's COCO
export (`yolo export format=onnx`) both load.

Class names and input size come from, in order: a sidecar YAML given explicitly or next to the
model (<model>.yaml with `names` and `imgsz`), else the ONNX metadata_props that ultralytics
writes ('names' = "{0: 'person', ...}", 'imgsz' = "[640, 640]"), else the input's static shape
(names then required). A missing or malformed file raises ModelError with the reason, at load.

Boxes are in continuous pixel coordinates of the original image: x from its left edge, y from its
top edge (a ROS pixel coordinate is x - 0.5).

Each prediction has one class, its best-scoring one, also when only some classes are asked for:
a bottle predicted with bottle 0.9 and cup 0.3 is a bottle, never a 0.3 cup (asking for cups
alone used to make it one, and the localizer then took an unseen small bottle for the nearest
cup). After the per-class NMS, a box that overlaps a better-scored box of another class by
`cross_class_iou` or more is dropped too: one object, two class guesses, the better one kept.
"""
import ast
import os
import time
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

import cv2
import numpy as np
import yaml


class ModelError(RuntimeError):
    """The detector model or its metadata cannot be used (message says why)."""


@dataclass
class Detection:
    class_id: int
    class_name: str
    score: float
    box: np.ndarray            # (x1, y1, x2, y2), px, continuous coordinates of the input image

    @property
    def centre(self):
        """Box centre (x, y), continuous px."""
        return 0.5 * (self.box[0] + self.box[2]), 0.5 * (self.box[1] + self.box[3])


@dataclass
class Timing:
    pre_ms: float = 0.0
    inference_ms: float = 0.0
    post_ms: float = 0.0

    @property
    def total_ms(self):
        return self.pre_ms + self.inference_ms + self.post_ms


@dataclass(frozen=True)
class Letterbox:
    """Map from original-image to network-input coordinates: x_in = x * scale + pad_x."""
    scale: float
    pad_x: float
    pad_y: float
    new_w: int
    new_h: int


def parse_names(value) -> Dict[int, str]:
    """Class names from a list, a {index: name} dict, or their string form (ultralytics writes
    str(dict) into the ONNX metadata). Raises ValueError when malformed."""
    if isinstance(value, str):
        value = ast.literal_eval(value)          # literals only: never evaluates code
    if isinstance(value, (list, tuple)):
        value = dict(enumerate(value))
    if not isinstance(value, dict) or not value:
        raise ValueError("names must be a non-empty list or {index: name} mapping")
    names = {int(k): str(v) for k, v in value.items()}
    if sorted(names) != list(range(len(names))):
        raise ValueError("class indices must be 0..%d" % (len(names) - 1))
    return names


def parse_imgsz(value):
    """(H, W) from an int, [H, W] or its string form."""
    if isinstance(value, str):
        value = ast.literal_eval(value)
    if isinstance(value, (int, float)):
        value = [value, value]
    h, w = (int(v) for v in value)
    if h < 32 or w < 32:
        raise ValueError("imgsz %r too small" % (value,))
    return h, w


def letterbox_params(width, height, in_w, in_h):
    r = min(in_w / width, in_h / height)
    nw, nh = int(round(width * r)), int(round(height * r))
    return Letterbox(r, (in_w - nw) / 2.0, (in_h - nh) / 2.0, nw, nh)


def nms(boxes, scores, iou_threshold):
    """Indices kept by greedy non-maximum suppression, best first. boxes [K, 4] xyxy."""
    order = np.argsort(-scores, kind="stable")
    keep = []
    x1, y1, x2, y2 = boxes.T
    areas = (x2 - x1).clip(0) * (y2 - y1).clip(0)
    while order.size:
        i = order[0]
        keep.append(int(i))
        rest = order[1:]
        iw = (np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest])).clip(0)
        ih = (np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest])).clip(0)
        inter = iw * ih
        iou = inter / (areas[i] + areas[rest] - inter + 1e-9)
        order = rest[iou <= iou_threshold]
    return keep


def box_iou(a, b):
    """IoU matrix [len(a), len(b)] of xyxy boxes."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    iw = (np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])).clip(0)
    ih = (np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])).clip(0)
    inter = iw * ih
    area = lambda x: (x[:, 2] - x[:, 0]).clip(0) * (x[:, 3] - x[:, 1]).clip(0)
    return inter / (area(a)[:, None] + area(b)[None, :] - inter + 1e-9)


class Detector:
    """An ONNX YOLO detector.

    model_path: .onnx file. metadata_path: sidecar YAML (default: <model stem>.yaml if present).
    threads: ONNX Runtime intra-op threads (>= 1). score_threshold: minimum class score in
    [0, 1]. nms_iou: IoU above which a lower-scored box of the same class is suppressed.
    cross_class_iou: IoU above which a lower-scored box of another class is suppressed (high:
    two different objects rarely overlap that much; 1.0 keeps them all).
    max_detections: boxes kept per image (best first).
    Raises ModelError for a missing or malformed model or metadata; ValueError for bad settings.
    """

    def __init__(self, model_path, metadata_path=None, threads=1, score_threshold=0.25,
                 nms_iou=0.45, max_detections=100, cross_class_iou=0.7):
        import onnxruntime as ort

        if not 1 <= int(threads) <= 64:
            raise ValueError("threads must be in [1, 64], got %r" % (threads,))
        if not 0.0 <= score_threshold <= 1.0 or not 0.0 < nms_iou <= 1.0:
            raise ValueError("score_threshold must be in [0, 1] and nms_iou in (0, 1]")
        self.model_path = model_path
        if not 0.0 < cross_class_iou <= 1.0:
            raise ValueError("cross_class_iou must be in (0, 1]")
        self.score_threshold, self.nms_iou = float(score_threshold), float(nms_iou)
        self.cross_class_iou = float(cross_class_iou)
        self.max_detections = int(max_detections)
        self.threads = int(threads)
        if not os.path.isfile(model_path):
            raise ModelError("detector model '%s' does not exist (see models/ and "
                             "config/object_localizer.yaml)" % model_path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = self.threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(model_path, sess_options=opts,
                                                providers=["CPUExecutionProvider"])
        except Exception as e:     # ORT raises several exception types for unreadable files
            raise ModelError("detector model '%s' is not a loadable ONNX model: %s"
                             % (model_path, str(e).strip().splitlines()[0][:300])) from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise ModelError("detector model '%s': expected one 4-D image input [1, 3, H, W], got %s"
                             % (model_path, [(i.name, i.shape) for i in inputs]))
        if len(outputs) < 1:
            raise ModelError("detector model '%s' has no output" % model_path)
        self.input_name, self.output_name = inputs[0].name, outputs[0].name
        meta = self._metadata(model_path, metadata_path)
        onnx_meta = self.session.get_modelmeta().custom_metadata_map or {}
        for key in ("names", "imgsz"):
            if key not in meta and key in onnx_meta:
                meta[key] = onnx_meta[key]
        self.metadata = meta
        names = meta.get("names")
        if names is None:
            raise ModelError("detector model '%s': no class names (give a sidecar YAML with "
                             "'names', or an ONNX export with 'names' metadata)" % model_path)
        try:
            self.names = parse_names(names)
        except (ValueError, SyntaxError, TypeError) as e:
            raise ModelError("detector model '%s': malformed class names: %s" % (model_path, e))
        shape = inputs[0].shape
        static = [d if isinstance(d, int) else None for d in shape]
        if static[1] not in (None, 3):
            raise ModelError("detector model '%s': input has %s channels, expected 3 (RGB)"
                             % (model_path, static[1]))
        try:
            imgsz = parse_imgsz(meta["imgsz"]) if "imgsz" in meta else None
        except (ValueError, SyntaxError, TypeError) as e:
            raise ModelError("detector model '%s': malformed imgsz: %s" % (model_path, e))
        if static[2] and static[3]:
            if imgsz is not None and imgsz != (static[2], static[3]):
                raise ModelError("detector model '%s': metadata imgsz %s disagrees with the input "
                                 "shape %s" % (model_path, list(imgsz), shape))
            imgsz = (static[2], static[3])
        if imgsz is None:
            raise ModelError("detector model '%s': dynamic input size and no 'imgsz' metadata"
                             % model_path)
        self.input_hw = imgsz
        self.class_ids = {n: i for i, n in self.names.items()}
        self.last_timing = Timing()
        # one run now: a model whose output does not fit fails here, at start
        probe = self.session.run([self.output_name],
                                 {self.input_name: np.zeros((1, 3) + imgsz, np.float32)})[0]
        nc = len(self.names)
        if probe.ndim != 3 or probe.shape[0] != 1 or probe.shape[1] != 4 + nc:
            raise ModelError("detector model '%s': output shape %s is not the YOLOv8 layout "
                             "[1, 4 + nc, N] for nc = %d class names"
                             % (model_path, list(probe.shape), nc))
        self.num_anchors = probe.shape[2]

    @staticmethod
    def _metadata(model_path, metadata_path):
        """The sidecar YAML's mapping ({} when there is none)."""
        sidecar = metadata_path or os.path.splitext(model_path)[0] + ".yaml"
        if metadata_path and not os.path.isfile(metadata_path):
            raise ModelError("detector metadata '%s' does not exist" % metadata_path)
        if os.path.isfile(sidecar):
            try:
                with open(sidecar) as f:
                    data = yaml.safe_load(f)
            except yaml.YAMLError as e:
                raise ModelError("detector metadata '%s' is not valid YAML: %s" % (sidecar, e))
            if not isinstance(data, dict):
                raise ModelError("detector metadata '%s' must be a mapping with 'names'" % sidecar)
            return data
        return {}

    @property
    def class_names(self) -> List[str]:
        return [self.names[i] for i in range(len(self.names))]

    # -------------------------------------------------------------------------------- stages
    def preprocess(self, rgb):
        """RGB HxWx3 uint8 -> (input blob [1, 3, H, W] float32, Letterbox)."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError("expected an HxWx3 uint8 RGB image, got %s %s" % (rgb.shape, rgb.dtype))
        in_h, in_w = self.input_hw
        lb = letterbox_params(rgb.shape[1], rgb.shape[0], in_w, in_h)
        if (lb.new_w, lb.new_h) != (rgb.shape[1], rgb.shape[0]):
            interp = cv2.INTER_AREA if lb.scale < 1.0 else cv2.INTER_LINEAR
            img = cv2.resize(rgb, (lb.new_w, lb.new_h), interpolation=interp)
        else:
            img = rgb
        canvas = np.full((in_h, in_w, 3), 114, np.uint8)
        top, left = int(round(lb.pad_y - 0.1)), int(round(lb.pad_x - 0.1))
        canvas[top:top + lb.new_h, left:left + lb.new_w] = img
        lb = Letterbox(lb.scale, float(left), float(top), lb.new_w, lb.new_h)
        blob = canvas.transpose(2, 0, 1)[None].astype(np.float32) * np.float32(1.0 / 255.0)
        return blob, lb

    def infer(self, blob):
        """Raw output [4 + nc, N]."""
        return self.session.run([self.output_name], {self.input_name: blob})[0][0]

    def postprocess(self, raw, lb, image_size, classes: Optional[Sequence[int]] = None):
        """Detections in original-image coordinates, best first. classes: only these ids."""
        scores = raw[4:]
        wanted = None if classes is None else set(int(c) for c in classes)
        if wanted is not None and not wanted:
            return []
        best = scores.argmax(0)                    # each prediction's one class
        conf = scores[best, np.arange(scores.shape[1])]
        keep = conf >= self.score_threshold
        if not keep.any():
            return []
        cls = best[keep]
        conf = conf[keep]
        cx, cy, w, h = raw[:4, keep]
        boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1).astype(np.float64)
        # class-aware NMS: offset boxes by class so that classes never suppress each other
        off = cls[:, None] * 4096.0
        kept = nms(boxes + off, conf, self.nms_iou)
        if self.cross_class_iou < 1.0 and len(kept) > 1:
            kb = boxes[kept]
            iou = box_iou(kb, kb)
            better = conf[kept][None, :] > conf[kept][:, None]        # [i, j]: j beats i
            other = cls[kept][None, :] != cls[kept][:, None]
            beaten = np.any((iou >= self.cross_class_iou) & better & other, axis=1)
            kept = [k for k, b in zip(kept, beaten) if not b]
        if wanted is not None:
            kept = [k for k in kept if int(cls[k]) in wanted]
        kept = kept[:self.max_detections]
        out = []
        width, height = image_size
        for i in kept:
            b = boxes[i].copy()
            b[[0, 2]] = ((b[[0, 2]] - lb.pad_x) / lb.scale).clip(0, width)
            b[[1, 3]] = ((b[[1, 3]] - lb.pad_y) / lb.scale).clip(0, height)
            out.append(Detection(int(cls[i]), self.names[int(cls[i])], float(conf[i]), b))
        return out

    def detect(self, rgb, classes: Optional[Sequence] = None) -> List[Detection]:
        """Detections in `rgb` (HxWx3 uint8 RGB), best first; classes: names or ids to keep.
        Sets `last_timing` (pre-process, inference, post-process, ms)."""
        ids = None
        if classes is not None:
            ids = [self.class_ids[c] if isinstance(c, str) else int(c) for c in classes]
        t0 = time.perf_counter()
        blob, lb = self.preprocess(rgb)
        t1 = time.perf_counter()
        raw = self.infer(blob)
        t2 = time.perf_counter()
        dets = self.postprocess(raw, lb, (rgb.shape[1], rgb.shape[0]), ids)
        t3 = time.perf_counter()
        self.last_timing = Timing((t1 - t0) * 1e3, (t2 - t1) * 1e3, (t3 - t2) * 1e3)
        return dets


# ------------------------------------------------------------------------------ evaluation
def match_detections(dets, gt_boxes, ignore_boxes=None, iou_threshold=0.5):
    """Greedy matching of one image's detections of one class (best first) to ground truth.
    Returns (scores, true-positive flags); detections matching no ground truth but lying on an
    ignore box (IoU >= iou_threshold, or >= 70 % inside it) are dropped (neither TP nor FP)."""
    scores, tp = [], []
    used = np.zeros(len(gt_boxes), bool)
    ious = box_iou([d.box for d in dets], gt_boxes) if len(dets) and len(gt_boxes) else None
    for i, d in enumerate(sorted(range(len(dets)), key=lambda j: -dets[j].score)):
        det = dets[d]
        if ious is not None:
            cand = np.where(~used, ious[d], -1.0)
            j = int(cand.argmax())
            if cand[j] >= iou_threshold:
                used[j] = True
                scores.append(det.score)
                tp.append(True)
                continue
        if ignore_boxes is not None and len(ignore_boxes):
            ib = np.asarray(ignore_boxes, float).reshape(-1, 4)
            b = det.box
            iw = (np.minimum(b[2], ib[:, 2]) - np.maximum(b[0], ib[:, 0])).clip(0)
            ih = (np.minimum(b[3], ib[:, 3]) - np.maximum(b[1], ib[:, 1])).clip(0)
            inside = iw * ih / max(1e-9, (b[2] - b[0]) * (b[3] - b[1]))
            if np.any(box_iou([b], ib)[0] >= iou_threshold) or np.any(inside >= 0.7):
                continue
        scores.append(det.score)
        tp.append(False)
    return scores, tp


def average_precision(scores, tp, n_gt):
    """All-point interpolated AP (area under the monotone precision-recall curve)."""
    if n_gt == 0:
        return float("nan")
    if not scores:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    tps = np.asarray(tp, dtype=float)[order]
    ctp, cfp = np.cumsum(tps), np.cumsum(1.0 - tps)
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + cfp, 1e-9)
    mrec = np.r_[0.0, recall, 1.0]
    mpre = np.r_[1.0, precision, 0.0]
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    idx = np.where(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))
