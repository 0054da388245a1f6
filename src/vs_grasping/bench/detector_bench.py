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
"""
import argparse
import json
import os
import time

import numpy as np

from vs_grasping import PACKAGE_ROOT

DEFAULT_MODEL = os.path.join(PACKAGE_ROOT, "models", "vs_grasping_yolo.onnx")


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


def _main():
    ap = argparse.ArgumentParser(description="detector / localizer speed (JSON)")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--model", default=DEFAULT_MODEL)
    a = ap.parse_args()
    print(json.dumps(measure_detector(a.model, a.frames)))


if __name__ == "__main__":
    _main()
