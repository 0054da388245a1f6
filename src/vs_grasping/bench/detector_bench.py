"""Object detector and localizer speed on this machine, as one flat dict / JSON object.

measure_detector() keys (units in the names; per 640x480 frame, median over the frames):
  detector_model                      model file name
  detector_input_hw                   network input [H, W] px
  detector_pre_ms_1thread             letterbox + normalise, ms, ONNX Runtime with 1 thread
  detector_inference_ms_1thread       ONNX Runtime session.run, ms, 1 intra-op thread
  detector_post_ms_1thread            decode + score threshold + NMS, ms
  detector_total_ms_1thread           sum of the three
  detector_*_ms_2threads              the same with 2 intra-op threads
  detector_torch_eager_inference_ms_1thread   the same network in PyTorch eager (eval, no_grad,
                                      1 thread; weights random, the timing does not depend on
                                      them); null when torch is not installed
  detector_onnx_speedup_vs_torch_1thread      torch eager / ONNX Runtime inference time; null
                                      without torch
  localizer_ms                        depth percentile + ray + bookkeeping, ms
  object_localizer_core_ms_1thread    image and depth bytes -> target point (message decoding
                                      as in the node, detection at 1 thread, localization), ms
  frames                              frames timed per setting
Frames are the benchmark scenes (a bottle, a cup, an orange on the grid) rendered by the
simulator. Usage: python -m vs_grasping.bench.detector_bench [--frames N] [--model PATH]

measure_accuracy() keys (`--accuracy`; `rosrun vs_grasping bench_detector --accuracy`): detection
quality, AP at IoU 0.5 (all-point interpolated; detections through the runtime Detector at score
threshold 0.001, NMS IoU 0.6, on 640x480 frames; deterministic for the seeds):
  map50_unseen, ap50_unseen_<class>   the unseen-instance set (dataset.unseen_scenes: the
                                      evaluation-only objects, never in training; `--unseen N`
                                      scenes, seed `--seed`): mean over its classes (bottle, cup)
  ap50_unseen_<object>                per evaluation-only object, on the scenes showing it alone
                                      ('alone' and 'distractors' kinds)
  map50_unseen_<kind>                 per scene kind (alone, distractors, mixed)
  recall_unseen_<object>              fraction of that object's labels found at the localizer's
                                      score threshold (config/object_localizer.yaml), IoU >= 0.5
  unseen_scenes, unseen_labels, unseen_table_height_min / _max
  map50_heldout, ap50_heldout_<class> train_detector's held-out set (the benchmark objects
                                      on the simulator's table; rendered into `--data` if missing)
  map50_heldout_random                its held-out set of randomised instances
  benchmark_scene_detection_rate      the 45 benchmark scenes (each benchmark object alone at
                                      each grid position, yaw 0, settled, head turned toward it):
                                      fraction where the localizer's detector (its score threshold
                                      and NMS) gives a box of the object's class with IoU >= 0.5
                                      to the object's visible box
  benchmark_scenes_detected, benchmark_scenes, benchmark_scene_min_score (lowest best-box score
  of the right class over the scenes, 0 when none), benchmark_scene_wrong_class (scenes with a
  box of another class over the threshold), benchmark_scene_extra_boxes (boxes of the object's
  class over the threshold that are not the object: the localizer takes the box of its class
  nearest to the robot, so one such box can take its place), benchmark_detected_<object> (of 9)
  pregrasp_scenes_clean               the perception rostest's scene for each benchmark object
                                      (alone at grid (0, 0.10), the arm at the pregrasp the
                                      selector picks, the head turned as the pipeline turns it:
                                      the hand and its wrist tag next to the object): scenes where
                                      the object is found and no other box of its class is over
                                      the threshold; pregrasp_scenes, pregrasp_extra_boxes,
                                      pregrasp_clean_<object> (0 / 1)
  score_threshold, nms_iou (the localizer's)
"""
import argparse
import json
import os
import time

import numpy as np

from vs_grasping import PACKAGE_ROOT

DEFAULT_MODEL = os.path.join(PACKAGE_ROOT, "models", "vs_grasping_yolo.onnx")
LOCALIZER_CONFIG = os.path.join(PACKAGE_ROOT, "config", "object_localizer.yaml")
DEFAULT_DATA = "/tmp/vs_grasping_detector_data"


def _frames():
    from vs_grasping.training import dataset as ds
    from vs_grasping.sim.simulator import SimConfig, Simulator
    out = []
    with Simulator(SimConfig()) as sim:
        for scene in (ds.BenchmarkScene("water_bottle", 0.0, 0.10),
                      ds.BenchmarkScene("coffee_cup", 0.125, 0.0),
                      ds.BenchmarkScene("orange", -0.125, 0.20)):
            ds.setup_benchmark_scene(sim, scene)
            rgb, depth, _ = sim.render()
            out.append((scene.class_name, rgb, depth, sim.config.camera))
    return out


def _time_detector(model, frames, threads, n):
    from vs_grasping.perception.detector import Detector
    det = Detector(model, threads=threads)
    for _, rgb, _, _ in frames:
        det.detect(rgb)                                   # warm-up
    pre, inf, post = [], [], []
    for i in range(n):
        det.detect(frames[i % len(frames)][1])
        t = det.last_timing
        pre.append(t.pre_ms)
        inf.append(t.inference_ms)
        post.append(t.post_ms)
    return det, float(np.median(pre)), float(np.median(inf)), float(np.median(post))


def _time_torch(meta, input_hw, n):
    try:
        import torch
    except ImportError:
        return None
    from vs_grasping.training.yolo_model import TinyYolo
    arch = meta.get("architecture", {})
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = TinyYolo(len(meta["names"]), tuple(arch.get("widths", (8, 16, 32, 48, 64))),
                     head_convs=arch.get("head_convs", 2)).eval()
    x = torch.rand(1, 3, *input_hw)
    ts = []
    with torch.no_grad():
        for _ in range(3):
            model(x)
        for _ in range(n):
            t0 = time.perf_counter()
            model(x)
            ts.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(ts))


def measure_detector(model=DEFAULT_MODEL, n_frames=60):
    import yaml
    from vs_grasping.perception import localizer as loc

    frames = _frames()
    result = {"detector_model": os.path.basename(model)}
    det = None
    for threads, tag in ((1, "1thread"), (2, "2threads")):
        det, pre, inf, post = _time_detector(model, frames, threads, n_frames)
        result["detector_pre_ms_" + tag] = round(pre, 3)
        result["detector_inference_ms_" + tag] = round(inf, 3)
        result["detector_post_ms_" + tag] = round(post, 3)
        result["detector_total_ms_" + tag] = round(pre + inf + post, 3)
    result["detector_input_hw"] = list(det.input_hw)
    meta_path = os.path.splitext(model)[0] + ".yaml"
    torch_ms = None
    if os.path.isfile(meta_path) and os.path.basename(model) == os.path.basename(DEFAULT_MODEL):
        with open(meta_path) as f:
            torch_ms = _time_torch(yaml.safe_load(f), det.input_hw, n_frames)
    result["detector_torch_eager_inference_ms_1thread"] = (
        None if torch_ms is None else round(torch_ms, 3))
    result["detector_onnx_speedup_vs_torch_1thread"] = (
        None if torch_ms is None else round(torch_ms / result["detector_inference_ms_1thread"], 2))

    # localization alone, and the node's path from message bytes to the point (1 thread)
    from types import SimpleNamespace
    from vs_grasping.perception.detector import Detector
    from vs_grasping.nodes.ros_io import (depth_from_image as depth_from_msg,
                                          rgb_from_image as rgb_from_msg)
    det1 = Detector(model, threads=1)
    k = frames[0][3]
    cam = loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height)
    msgs = []
    for name, rgb, depth, _ in frames:
        h, w = depth.shape
        msgs.append((name, SimpleNamespace(height=h, width=w, encoding="rgb8", is_bigendian=0,
                                           step=w * 3, data=rgb.tobytes()),
                     SimpleNamespace(height=h, width=w, encoding="32FC1", is_bigendian=0,
                                     step=w * 4, data=depth.astype(np.float32).tobytes())))
    t_loc, t_all = [], []
    for i in range(n_frames):
        name, rgb_msg, depth_msg = msgs[i % len(msgs)]
        core = loc.ObjectLocalizer(det1.class_names)
        core.set_target(name)
        t0 = time.perf_counter()
        rgb, depth = rgb_from_msg(rgb_msg), depth_from_msg(depth_msg)
        dets = det1.detect(rgb, [name])
        t1 = time.perf_counter()
        res = core.update(dets, depth, cam, 0.0)
        t2 = time.perf_counter()
        if res.point is None:
            raise RuntimeError("bench frame without a point: %s" % res.message)
        t_loc.append((t2 - t1) * 1e3)
        t_all.append((t2 - t0) * 1e3)
    result["localizer_ms"] = round(float(np.median(t_loc)), 3)
    result["object_localizer_core_ms_1thread"] = round(float(np.median(t_all)), 3)
    result["frames"] = n_frames
    return result


# ------------------------------------------------------------------------------ accuracy
def _localizer_thresholds():
    import yaml
    with open(LOCALIZER_CONFIG) as f:
        cfg = yaml.safe_load(f)
    return float(cfg["score_threshold"]), float(cfg["nms_iou"])


class _APAccumulator:
    """Scores and TP flags of one class over images, for average_precision."""

    def __init__(self):
        self.scores, self.tp, self.n_gt = [], [], 0

    def add(self, dets, gt, ignore, iou_threshold=0.5):
        from vs_grasping.perception.detector import match_detections
        gt = np.asarray(gt, float).reshape(-1, 4)
        scores, tp = match_detections(dets, gt, np.asarray(ignore, float).reshape(-1, 4),
                                      iou_threshold)
        self.scores += scores
        self.tp += tp
        self.n_gt += len(gt)

    def ap(self):
        from vs_grasping.perception.detector import average_precision
        return average_precision(self.scores, self.tp, self.n_gt)


def _recall_at(dets, gt, threshold, iou_threshold=0.5):
    """Labels of `gt` matched (greedy, best first) by detections scoring >= threshold."""
    from vs_grasping.perception.detector import box_iou
    dets = sorted((d for d in dets if d.score >= threshold), key=lambda d: -d.score)
    gt = np.asarray(gt, float).reshape(-1, 4)
    if not len(dets) or not len(gt):
        return 0
    ious = box_iou([d.box for d in dets], gt)
    used = np.zeros(len(gt), bool)
    for i in range(len(dets)):
        cand = np.where(~used, ious[i], -1.0)
        j = int(cand.argmax())
        if cand[j] >= iou_threshold:
            used[j] = True
    return int(used.sum())


def unseen_metrics(detector, scenes, score_threshold):
    """AP50 keys of the unseen-instance set (see the module docstring) from dataset.unseen_scenes
    records, through `detector` (a low score threshold: AP needs the whole ranking)."""
    from vs_grasping.training import dataset as ds
    names = ds.CLASS_NAMES
    per_class = {c: _APAccumulator() for c in range(len(names))}
    per_kind = {k: {c: _APAccumulator() for c in range(len(names))} for k in ds.UNSEEN_KINDS}
    objects = sorted({o for s in scenes for o in s["objects"]},
                     key=lambda o: list(ds.EVALUATION_ONLY).index(o)
                     if o in ds.EVALUATION_ONLY else 99)
    per_object = {o: _APAccumulator() for o in objects}
    found = {o: [0, 0] for o in objects}
    for s in scenes:
        dets = detector.detect(s["rgb"])
        present = set(s["objects"])
        for c in per_class:
            dc = [d for d in dets if d.class_id == c]
            gt = [l[1:] for l in s["labels"] if l[0] == c]
            per_class[c].add(dc, gt, s["ignore"])
            per_kind[s["kind"]][c].add(dc, gt, s["ignore"])
        for o in present:
            c = names.index(ds.OBJECT_CLASS[o])
            dc = [d for d in dets if d.class_id == c]
            gt = [l[1:] for l, lo in zip(s["labels"], s["objects"]) if lo == o]
            found[o][0] += _recall_at(dc, gt, score_threshold)
            found[o][1] += len(gt)
            if len(present) == 1 and s["kind"] != "mixed":
                per_object[o].add(dc, gt, s["ignore"])
    out = {}
    aps = []
    for c, acc in per_class.items():
        if acc.n_gt:
            out["ap50_unseen_" + names[c]] = round(acc.ap(), 4)
            aps.append(acc.ap())
    out["map50_unseen"] = round(float(np.mean(aps)), 4) if aps else None
    for o in objects:
        out["ap50_unseen_" + o] = round(per_object[o].ap(), 4) if per_object[o].n_gt else None
        out["recall_unseen_" + o] = round(found[o][0] / found[o][1], 4) if found[o][1] else None
    for k, accs in per_kind.items():
        aps = [a.ap() for a in accs.values() if a.n_gt]
        out["map50_unseen_" + k] = round(float(np.mean(aps)), 4) if aps else None
    out["unseen_scenes"] = len(scenes)
    out["unseen_labels"] = int(sum(len(s["labels"]) for s in scenes))
    if scenes:
        out["unseen_table_height_min"] = min(s["table_height"] for s in scenes)
        out["unseen_table_height_max"] = max(s["table_height"] for s in scenes)
    return out


def benchmark_scene_metrics(model, score_threshold, nms_iou, threads=1):
    """Detection of the 45 benchmark scenes at the localizer's settings (module docstring)."""
    from vs_grasping.perception.detector import Detector, box_iou
    from vs_grasping.sim.simulator import SimConfig, Simulator
    from vs_grasping.training import dataset as ds
    det = Detector(model, threads=threads, score_threshold=score_threshold, nms_iou=nms_iou)
    detected, wrong, best_scores, extra = {}, 0, [], 0
    scenes = ds.benchmark_scenes()
    with Simulator(SimConfig()) as sim:
        for scene in scenes:
            name = ds.setup_benchmark_scene(sim, scene)
            rgb, _, seg = sim.render(segmentation=True)
            gt = ds.visible_box(seg, sim.bodies[name])
            dets = det.detect(rgb)
            mine = [d for d in dets if d.class_name == scene.class_name]
            wrong += any(d.class_name != scene.class_name for d in dets)
            hit = bool(gt is not None and mine
                       and box_iou([mine[0].box], [gt[:4]])[0, 0] >= 0.5)
            extra += _extra_boxes(mine, gt)
            best_scores.append(mine[0].score if mine else 0.0)
            detected[scene.object_id] = detected.get(scene.object_id, 0) + int(hit)
    n = sum(detected.values())
    out = {"benchmark_scene_detection_rate": round(n / len(scenes), 4),
           "benchmark_scenes_detected": n, "benchmark_scenes": len(scenes),
           "benchmark_scene_min_score": round(float(min(best_scores)), 4),
           "benchmark_scene_wrong_class": int(wrong),
           "benchmark_scene_extra_boxes": int(extra)}
    for o, k in detected.items():
        out["benchmark_detected_" + o] = k
    return out


def _extra_boxes(dets, gt):
    """Boxes among `dets` (one class) that are not the object's (IoU < 0.5 with its visible box
    `gt`; all of them when it is unseen)."""
    from vs_grasping.perception.detector import box_iou
    if gt is None:
        return len(dets)
    return int(sum(box_iou([d.box], [gt[:4]])[0, 0] < 0.5 for d in dets))


def pregrasp_scene_metrics(model, score_threshold, nms_iou, threads=1):
    """Each benchmark object with the hand beside it (module docstring: pregrasp_*)."""
    from vs_grasping.perception.detector import Detector, box_iou
    from vs_grasping.planning.pregrasp import PregraspSelector
    from vs_grasping.robot.camera import CameraIntrinsics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.sim.objects import BENCHMARK_OBJECTS, OBJECTS
    from vs_grasping.sim.simulator import SimConfig, Simulator
    from vs_grasping.training import dataset as ds
    det = Detector(model, threads=threads, score_threshold=score_threshold, nms_iou=nms_iou)
    selector = PregraspSelector(load_robot_urdf(), CameraIntrinsics())
    out, clean, extra, n = {}, 0, 0, 0
    with Simulator(SimConfig()) as sim:
        for oid in BENCHMARK_OBJECTS:
            spec = OBJECTS[oid]
            sim.reset(remove_objects=True)
            sim.spawn_object(oid, 0.0, 0.10, 0.0, name="obj")
            sim.run(0.2)
            centre = sim.body_pose("obj")[:3, 3] + [0.0, 0.0, spec.height / 2]
            choice = selector.select(centre, half_depth=min(0.04, spec.width / 2))
            if not choice.success:
                out["pregrasp_clean_" + oid] = None
                continue
            sim.reset(choice.q_pregrasp)
            ds.aim_head(sim, choice.head_pan)
            sim.run(0.1)
            rgb, _, seg = sim.render(segmentation=True)
            gt = ds.visible_box(seg, sim.bodies["obj"])
            mine = [d for d in det.detect(rgb) if d.class_name == spec.class_name]
            found = bool(gt is not None and any(box_iou([d.box], [gt[:4]])[0, 0] >= 0.5
                                                for d in mine))
            e = _extra_boxes(mine, gt)
            ok = found and e == 0
            out["pregrasp_clean_" + oid] = int(ok)
            clean += ok
            extra += e
            n += 1
    out.update(pregrasp_scenes=n, pregrasp_scenes_clean=clean, pregrasp_extra_boxes=extra)
    return out


def heldout_metrics(detector, data_dir=DEFAULT_DATA):
    """map50 of train_detector's held-out sets (default arguments; rendered if missing)."""
    from vs_grasping.training import train_detector as td
    args = td.parse_args(["--out", data_dir, "--data", data_dir])
    td.data_stage(args, which=("heldout", "heldout_random"))
    out = {}
    m = td.evaluate(detector, td.load_split(args, td.HELDOUT_SHARDS))
    out["map50_heldout"] = m["mAP50"]
    for k, v in m["AP50_per_class"].items():
        out["ap50_heldout_" + k] = v
    out["heldout_images"] = m["images"]
    recs = td.load_split(args, td.HELDOUT_RANDOM_SHARDS)
    out["map50_heldout_random"] = td.evaluate(detector, recs)["mAP50"] if recs else None
    out["heldout_random_images"] = len(recs)
    return out


def measure_accuracy(model=DEFAULT_MODEL, n_unseen=300, seed=100, heldout=True,
                     data_dir=DEFAULT_DATA, threads=1, benchmark=True):
    """The accuracy keys of the module docstring, one flat dict."""
    import hashlib
    from vs_grasping.perception.detector import Detector
    from vs_grasping.training import dataset as ds
    score_threshold, nms_iou = _localizer_thresholds()
    with open(model, "rb") as f:
        sha = hashlib.sha256(f.read()).hexdigest()
    result = {"detector_model": os.path.basename(model), "model_sha256": sha[:16],
              "score_threshold": score_threshold, "nms_iou": nms_iou,
              "unseen_seed": seed}
    det = Detector(model, threads=threads, score_threshold=0.001, nms_iou=0.6)
    if n_unseen > 0:
        result.update(unseen_metrics(det, ds.unseen_scenes(n_unseen, seed), score_threshold))
    if heldout:
        result.update(heldout_metrics(det, data_dir))
    if benchmark:
        result.update(benchmark_scene_metrics(model, score_threshold, nms_iou, threads))
        result.update(pregrasp_scene_metrics(model, score_threshold, nms_iou, threads))
    return result


def _main(argv=None):
    ap = argparse.ArgumentParser(description="detector / localizer speed, or with --accuracy "
                                             "detection quality (one JSON object)")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--model", default=DEFAULT_MODEL)
    ap.add_argument("--accuracy", action="store_true",
                    help="AP50 on unseen instances, held-out sets and the 45 benchmark scenes")
    ap.add_argument("--unseen", type=int, default=300, help="unseen-instance scenes (--accuracy)")
    ap.add_argument("--seed", type=int, default=100, help="seed of the unseen-instance scenes")
    ap.add_argument("--data", default=DEFAULT_DATA,
                    help="train_detector data folder holding (or receiving) the held-out sets")
    ap.add_argument("--no-heldout", action="store_true", help="skip the held-out sets")
    ap.add_argument("--no-benchmark", action="store_true", help="skip the 45 benchmark scenes")
    a = ap.parse_args(argv)
    if a.accuracy:
        print(json.dumps(measure_accuracy(a.model, a.unseen, a.seed, not a.no_heldout, a.data,
                                          benchmark=not a.no_benchmark)))
    else:
        print(json.dumps(measure_detector(a.model, a.frames)))


if __name__ == "__main__":
    _main()
