"""train_detector: render a labelled data set with the simulator, train the detector, export ONNX.

One command, deterministic for given arguments (fixed seeds, single-process data rendering per
shard, torch deterministic algorithms, fixed thread count):

    rosrun vs_grasping train_detector --out models/ [--data DIR] [--epochs N] ...
    python -m vs_grasping.training.train_detector --out models/ ...

Stages (all by default): `data` renders the training set (randomised instances of the benchmark
objects' classes on tables of random height: dataset.randomised_spec; never the evaluation-only
objects) and two held-out sets from unseen seeds -- the benchmark objects themselves on the
simulator's table (`heldout_*`, as before) and randomised instances (`heldout_random`) -- into
--data (kept: a later run with the same data arguments reuses it); `train` trains
`yolo_model.TinyYolo` on the training set; `export` writes <out>/<name>.onnx (output
[1, 4 + nc, N], ultralytics layout, with 'names' and 'imgsz' in the ONNX metadata) and
<out>/<name>.yaml (class names, input size, training command, data set size, held-out metrics
computed by the runtime detector, i.e. ONNX Runtime on 640x480 frames; and, unless
--no-bench, bench/detector_bench's unseen-instance and benchmark-scene numbers).

--init PATH warm-starts from an exported model of the same architecture (the shipped one:
yolo_model.load_exported_onnx; BatchNorms stay the identity), recorded in the metadata with its
sha256; on a shared machine it reaches in minutes what training from scratch needs an hour for.

Needs PyTorch (requirements-train.txt); not part of `make test`. CPU only.
"""
import argparse
import json
import logging
import math
import os
import shlex
import sys
import time

import numpy as np

from vs_grasping.training import dataset as ds

LOG = logging.getLogger("train_detector")

# (shard name, renderer, seed offset, fraction of the set, randomised instances): two renderers
# for variety
TRAIN_SHARDS = (("train_egl", "auto", 1, 0.75, True), ("train_tiny", "tiny", 2, 0.25, True))
HELDOUT_SHARDS = (("heldout_egl", "auto", 3, 0.75, False), ("heldout_tiny", "tiny", 4, 0.25, False))
HELDOUT_RANDOM_SHARDS = (("heldout_random", "auto", 5, 1.0, True),)
DATA_VERSION = 2          # bump when the rendering changes: shards of another version re-render


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--out", required=True, help="folder for <name>.onnx and <name>.yaml")
    ap.add_argument("--name", default="vs_grasping_yolo", help="model file name stem")
    ap.add_argument("--data", default="/tmp/vs_grasping_detector_data",
                    help="data set folder (rendered if missing)")
    ap.add_argument("--stages", default="data,train,export", help="comma list of data,train,export")
    ap.add_argument("--train-images", type=int, default=3200)
    ap.add_argument("--heldout-images", type=int, default=320)
    ap.add_argument("--heldout-random-images", type=int, default=160,
                    help="held-out images of randomised instances (0: none)")
    ap.add_argument("--no-bench", action="store_true",
                    help="export without the unseen-instance / benchmark-scene numbers")
    ap.add_argument("--seed", type=int, default=0, help="base seed of data, init and batches")
    ap.add_argument("--workers", type=int, default=2, help="processes rendering data shards")
    ap.add_argument("--imgsz", type=int, nargs=2, default=(256, 320), metavar=("H", "W"),
                    help="network input, px (multiples of 32); 640x480 frames letterbox into it")
    ap.add_argument("--widths", type=int, nargs=5, default=(8, 16, 32, 48, 64),
                    help="channels of the stem and the four backbone stages")
    ap.add_argument("--head-convs", type=int, default=1, help="3x3 convs per head branch")
    ap.add_argument("--epochs", type=int, default=14)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=3e-3, help="AdamW peak learning rate")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch intra-op threads (1: on a shared 2-core machine more is slower)")
    ap.add_argument("--init", default="",
                    help="warm start from this exported model (an ONNX of the same architecture, "
                         "e.g. the shipped one): its weights, BatchNorms frozen as the identity, "
                         "a 20-iteration warm-up; '' = train from scratch")
    ap.add_argument("--time-limit", type=float, default=0.0,
                    help="minutes of training after which the schedule is cut short (0: none); "
                         "makes the run machine dependent, recorded in the metadata")
    return ap.parse_args(argv)


# ------------------------------------------------------------------------------------ data stage
def _render_shard(job):
    name, renderer, seed, n, data_dir, full, randomise = job
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    out = os.path.join(data_dir, name)
    ds.generate(out, n, seed, renderer, store_size=None if full else ds.STORE_SIZE, prefix=name,
                log_every=200, randomise=randomise)
    return name


def shard_jobs(args, which=("train", "heldout", "heldout_random")):
    """(name, renderer, seed, images, data dir, full size, randomise) of the shards `which`."""
    jobs = []
    sets = {"train": (TRAIN_SHARDS, args.train_images, False),
            "heldout": (HELDOUT_SHARDS, args.heldout_images, True),
            "heldout_random": (HELDOUT_RANDOM_SHARDS, args.heldout_random_images, True)}
    for key in which:
        shards, total, full = sets[key]
        for name, renderer, off, frac, randomise in shards:
            n = int(round(total * frac))
            if n > 0:
                jobs.append((name, renderer, args.seed * 10 + off, n, args.data, full, randomise))
    return jobs


def data_stage(args, which=("train", "heldout", "heldout_random")):
    """Render the shards (of the sets `which`) that are missing or were made with other
    arguments or another DATA_VERSION."""
    os.makedirs(args.data, exist_ok=True)
    todo = []
    for job in shard_jobs(args, which):
        name, renderer, seed, n, _, full, randomise = job
        stamp = os.path.join(args.data, name, "params.json")
        want = dict(renderer=renderer, seed=seed, images=n, full=full, randomise=randomise,
                    version=DATA_VERSION)
        if os.path.isfile(stamp) and os.path.isfile(os.path.join(args.data, name, name + ".json")):
            with open(stamp) as f:
                if json.load(f) == want:
                    LOG.info("data: %s present (%d images)", name, n)
                    continue
        todo.append((job, stamp, want))
    # biggest first, so two workers finish together
    todo.sort(key=lambda t: -t[0][3] * (2.5 if t[0][1] == "tiny" else 1.0))
    if todo:
        LOG.info("data: rendering %s", ", ".join("%s (%d)" % (t[0][0], t[0][3]) for t in todo))
        t0 = time.time()
        if args.workers > 1 and len(todo) > 1:
            import multiprocessing as mp
            with mp.get_context("spawn").Pool(min(args.workers, len(todo))) as pool:
                list(pool.imap_unordered(_render_shard, [t[0] for t in todo]))
        else:
            for t in todo:
                _render_shard(t[0])
        for _, stamp, want in todo:
            with open(stamp, "w") as f:
                json.dump(want, f)
        minutes = (time.time() - t0) / 60
        LOG.info("data: rendered in %.1f min", minutes)
        with open(os.path.join(args.data, "render_minutes.json"), "w") as f:
            json.dump({"minutes": round(minutes, 1), "workers": args.workers,
                       "shards": [t[0][0] for t in todo]}, f)


def load_split(args, shards):
    recs = []
    for name, *_ in shards:
        if not os.path.isdir(os.path.join(args.data, name)):
            continue                          # a set of 0 images
        for r in ds.load_records(os.path.join(args.data, name), name):
            r["path"] = os.path.join(args.data, name, r["file"])
            recs.append(r)
    return recs


# ------------------------------------------------------------------------------ augmentation
def augment(img, labels, ignore, out_hw, rng, train=True):
    """Letterbox a stored image (its 640x480 frame shrunk by 0.5) into out_hw, randomly scaled,
    shifted, flipped and recoloured when `train`; boxes follow. Returns (image HxWx3 uint8,
    boxes [M, 5] (class, x1, y1, x2, y2), ignore [K, 4])."""
    import cv2
    h0, w0 = img.shape[:2]
    oh, ow = out_hw
    base = min(oh / h0, ow / w0)
    s = base * (rng.uniform(0.8, 1.25) if train else 1.0)
    tx = (ow - w0 * s) / 2 + (rng.uniform(-0.1, 0.1) * ow if train else 0.0)
    ty = (oh - h0 * s) / 2 + (rng.uniform(-0.1, 0.1) * oh if train else 0.0)
    flip = train and rng.random() < 0.5
    a = np.array([[s, 0, tx], [0, s, ty]], dtype=np.float64)
    if flip:
        a = np.array([[-s, 0, ow - tx], [0, s, ty]], dtype=np.float64)   # x -> ow - (s x + tx)
    a_pix = a.copy()           # the same map for pixel-centre coordinates (what OpenCV uses)
    a_pix[:, 2] += 0.5 * np.array([a[0, 0], a[1, 1]]) - 0.5
    out = cv2.warpAffine(img, a_pix, (ow, oh), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(114, 114, 114))
    def tf(b):
        b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
        xs = b[:, [0, 2]] * a[0, 0] + a[0, 2]
        ys = b[:, [1, 3]] * a[1, 1] + a[1, 2]
        return np.stack([xs.min(1), ys.min(1), xs.max(1), ys.max(1)], 1)
    lab = np.asarray(labels, dtype=np.float64).reshape(-1, 5)
    boxes = tf(lab[:, 1:])
    ign = [tf(ignore)] if len(ignore) else []
    clipped = boxes.copy()
    clipped[:, [0, 2]] = clipped[:, [0, 2]].clip(0, ow)
    clipped[:, [1, 3]] = clipped[:, [1, 3]].clip(0, oh)
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    carea = (clipped[:, 2] - clipped[:, 0]).clip(0) * (clipped[:, 3] - clipped[:, 1]).clip(0)
    keep = (carea > 0.45 * area) & (clipped[:, 2] - clipped[:, 0] > 3) & (clipped[:, 3] - clipped[:, 1] > 3)
    gone = (~keep) & (carea > 0)
    if gone.any():
        ign.append(clipped[gone])
    boxes = np.c_[lab[keep, :1], clipped[keep]]
    ign = np.concatenate(ign) if ign else np.zeros((0, 4))
    if train:
        out = _photometric(out, rng)
    return out, boxes, ign


def _photometric(img, rng):
    """Hue (small: hue tells an orange), saturation, value and contrast jitter through uint8
    look-up tables (light intensity: the renderers honour only the light's direction), sometimes
    a colour tint, a slight blur and sensor noise."""
    import cv2
    hue, sat, val = cv2.split(cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    x = np.arange(256, dtype=np.float32)
    lut_h = ((x + rng.uniform(-3, 3)) % 180).astype(np.uint8)
    lut_s = np.clip(x * rng.uniform(0.7, 1.3), 0, 255).astype(np.uint8)
    c, v = rng.uniform(0.75, 1.25), rng.uniform(0.65, 1.35)
    lut_v = np.clip((x * v - 128.0) * c + 128.0, 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v)))
    img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    if rng.random() < 0.5:        # light colour / white balance (the renderers ignore lightColor)
        gains = rng.uniform(0.85, 1.15, 3)
        img = np.clip(img.astype(np.float32) * (gains / gains.mean()), 0, 255).astype(np.uint8)
    if rng.random() < 0.3:
        img = cv2.GaussianBlur(img, (3, 3), rng.uniform(0.3, 1.0))
    if rng.random() < 0.5:
        noise = rng.normal(0.0, rng.uniform(1, 5), img.shape).astype(np.float32)
        img = np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)
    return img


def _batch_targets(boxes_list, ign_list):
    import torch
    b = len(boxes_list)
    m = max(1, max(len(x) for x in boxes_list))
    k = max(len(x) for x in ign_list)
    gb = torch.zeros(b, m, 4)
    gl = torch.zeros(b, m, dtype=torch.long)
    gm = torch.zeros(b, m, dtype=torch.bool)
    ib = torch.zeros(b, k, 4)
    im = torch.zeros(b, k, dtype=torch.bool)
    for i, (bx, ig) in enumerate(zip(boxes_list, ign_list)):
        if len(bx):
            gb[i, :len(bx)] = torch.as_tensor(bx[:, 1:], dtype=torch.float32)
            gl[i, :len(bx)] = torch.as_tensor(bx[:, 0], dtype=torch.long)
            gm[i, :len(bx)] = True
        if len(ig):
            ib[i, :len(ig)] = torch.as_tensor(ig, dtype=torch.float32)
            im[i, :len(ig)] = True
    return gb, gl, gm, ib, im


class ModelEMA:
    """Exponential moving average of the weights (decay ramps up from 0 over ~2000 updates)."""

    def __init__(self, model, decay=0.9995, tau=400.0):
        import copy
        self.ema = copy.deepcopy(model).eval()
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, 0

    def update(self, model):
        import torch
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        with torch.no_grad():
            msd = model.state_dict()
            for k, v in self.ema.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
                else:
                    v.copy_(msd[k])


def train_stage(args, ckpt_path, command=None):
    import cv2
    import torch
    from vs_grasping.training.yolo_model import (DetectionLoss, TinyYolo, freeze_batchnorm,
                                                 load_exported_onnx)

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed + 1000)
    recs = load_split(args, TRAIN_SHARDS)
    images = [cv2.imread(r["path"])[:, :, ::-1].copy() for r in recs]
    LOG.info("train: %d images, %d labels", len(recs), sum(len(r["labels"]) for r in recs))
    model = TinyYolo(len(ds.CLASS_NAMES), tuple(args.widths), head_convs=args.head_convs)
    init = _init_record(args.init)        # before export may overwrite that file
    if args.init:
        load_exported_onnx(model, args.init, tuple(args.imgsz))
        LOG.info("train: warm start from %s", args.init)
    model.train()
    if args.init:
        freeze_batchnorm(model)
    ema = ModelEMA(model)
    loss_fn = DetectionLoss(len(ds.CLASS_NAMES))
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (no_decay if p.ndim <= 1 else decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": 5e-4},
                             {"params": no_decay, "weight_decay": 0.0}], lr=args.lr,
                            betas=(0.9, 0.999))
    per_epoch = len(recs) // args.batch
    total = per_epoch * args.epochs
    warmup = min(20 if args.init else 300, total // 10)
    t0 = time.time()
    it = 0
    stop = False
    for epoch in range(args.epochs):
        order = rng.permutation(len(recs))
        sums = {}
        for bi in range(per_epoch):
            idx = order[bi * args.batch:(bi + 1) * args.batch]
            ims, bxs, igs = [], [], []
            for j in idx:
                im, bx, ig = augment(images[j], recs[j]["labels"], recs[j]["ignore"],
                                     args.imgsz, rng)
                ims.append(im)
                bxs.append(bx)
                igs.append(ig)
            x = torch.from_numpy(np.stack(ims)).permute(0, 3, 1, 2).float().div_(255.0)
            targets = _batch_targets(bxs, igs)
            progress = it / max(1, total)
            if args.time_limit > 0:
                progress = max(progress, (time.time() - t0) / (args.time_limit * 60))
            if it < warmup:
                lr = args.lr * (it + 1) / warmup
            else:
                lr = args.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))))
            for g in opt.param_groups:
                g["lr"] = lr
            dist, logits = model(x)
            loss, parts = loss_fn(dist, logits, args.imgsz, *targets)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            ema.update(model)
            it += 1
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v
            if it % 20 == 0:
                LOG.info("epoch %d it %d/%d lr %.5f loss %.3f (%s) %.1f min", epoch, it, total, lr,
                         float(loss), " ".join("%s %.3f" % kv for kv in parts.items()),
                         (time.time() - t0) / 60)
            if args.time_limit > 0 and time.time() - t0 > args.time_limit * 60:
                stop = True
                break
        LOG.info("epoch %d done: %s", epoch, " ".join("%s %.3f" % (k, v / max(1, per_epoch))
                                                     for k, v in sums.items()))
        torch.save({"model": ema.ema.state_dict(), "widths": list(args.widths),
                    "head_convs": args.head_convs, "epoch": epoch, "init": init,
                    "command": command,
                    "iterations": it, "train_minutes": (time.time() - t0) / 60}, ckpt_path)
        if stop:
            LOG.info("time limit reached after %d iterations", it)
            break


def export_stage(args, ckpt_path, command, elapsed_s, trained_here=True):
    """Export the checkpoint; `elapsed_s`: this run's time so far. When this run did not train
    (--stages export), the training's own minutes and command come from the checkpoint."""
    import hashlib

    import torch
    import yaml
    from vs_grasping.training.yolo_model import TinyYolo
    from vs_grasping.perception import detector as det

    state = torch.load(ckpt_path, map_location="cpu")
    t_export = time.time()
    model = TinyYolo(len(ds.CLASS_NAMES), tuple(state["widths"]), head_convs=state["head_convs"])
    model.load_state_dict(state["model"])
    model.eval()
    os.makedirs(args.out, exist_ok=True)
    onnx_path = os.path.join(args.out, args.name + ".onnx")
    h, w = args.imgsz
    torch.onnx.export(model, (torch.zeros(1, 3, h, w),), onnx_path, dynamo=False,
                      opset_version=17, input_names=["images"], output_names=["output0"],
                      do_constant_folding=True)
    import onnx
    m = onnx.load(onnx_path)
    names = {i: n for i, n in enumerate(ds.CLASS_NAMES)}
    for k, v in (("names", str(names)), ("imgsz", str([h, w])), ("stride", "32"),
                 ("task", "detect"), ("description", "vs_grasping TinyYolo (BSD-3-Clause)")):
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, onnx_path)
    sidecar = os.path.join(args.out, args.name + ".yaml")
    if os.path.exists(sidecar):
        os.remove(sidecar)        # the ONNX metadata serves until the new sidecar is written
    recs_train = load_split(args, TRAIN_SHARDS)
    recs_held = load_split(args, HELDOUT_SHARDS)
    detector = det.Detector(onnx_path, threads=args.threads, score_threshold=0.001, nms_iou=0.6)
    metrics = evaluate(detector, recs_held)
    LOG.info("held-out: %s", metrics)
    recs_held_random = load_split(args, HELDOUT_RANDOM_SHARDS)
    metrics_random = evaluate(detector, recs_held_random) if recs_held_random else None
    LOG.info("held-out, randomised instances: %s", metrics_random)
    bench = None
    if not args.no_bench:
        from vs_grasping.bench import detector_bench
        try:
            bench = detector_bench.measure_accuracy(onnx_path, heldout=False)
        except Exception as e:            # the model is trained: keep it, say what failed
            LOG.exception("bench failed")
            bench = {"error": repr(e)}
        LOG.info("bench: %s", bench)
    counts = lambda recs: {n: sum(1 for r in recs for l in r["labels"] if l[0] == i)
                           for i, n in enumerate(ds.CLASS_NAMES)}
    with open(onnx_path, "rb") as f:
        sha = hashlib.sha256(f.read()).hexdigest()
    train_export_min = (elapsed_s + time.time() - t_export) / 60
    if not trained_here:
        train_export_min = float(state["train_minutes"]) + (time.time() - t_export) / 60
    data_minutes = None            # rendering time of the data set (when this data dir made it)
    timing = os.path.join(args.data, "render_minutes.json")
    if os.path.isfile(timing):
        with open(timing) as f:
            data_minutes = json.load(f)["minutes"]
    meta = {
        "names": list(ds.CLASS_NAMES),
        "imgsz": [h, w],
        "input": "RGB, float32 in [0, 1], NCHW, letterboxed (pad 114), INTER_AREA when shrinking",
        "output": "[1, 4 + nc, N]: cx, cy, w, h (input px), class scores (sigmoid)",
        "architecture": {"family": "TinyYolo (vs_grasping.training.yolo_model)",
                         "widths": list(state["widths"]), "head_convs": state["head_convs"],
                         "strides": [8, 16, 32],
                         "parameters": int(sum(p.numel() for p in model.parameters()))},
        "licence": "BSD-3-Clause (trained by the package's own code on its own renders)",
        "sha256": sha,
        "training": {
            "command": state.get("command") or command,
            **({"export_command": command} if state.get("command") not in (None, command)
               else {}),
            "seed": args.seed, "epochs_run": int(state["epoch"]) + 1,
            "iterations": int(state["iterations"]), "batch": args.batch, "lr": args.lr,
            "threads": args.threads, "time_limit_min": args.time_limit,
            "init": state.get("init"),
            "data_minutes": data_minutes,
            "train_minutes": round(float(state["train_minutes"]), 1),
            "train_and_export_minutes": round(train_export_min, 1),
            "wall_minutes": round((data_minutes or 0.0) + train_export_min, 1),
            "torch": str(torch.__version__),
        },
        "dataset": {
            "train_images": len(recs_train), "heldout_images": len(recs_held),
            "train_labels": counts(recs_train), "heldout_labels": counts(recs_held),
            "renderers": {n: sum(1 for r in recs_train if r["renderer"] == n)
                          for n in ("egl", "tiny")},
            "seeds": {name: args.seed * 10 + off for name, _, off, *_ in
                      TRAIN_SHARDS + HELDOUT_SHARDS + HELDOUT_RANDOM_SHARDS},
            "heldout_random_images": len(recs_held_random),
            "randomised": "training and heldout_random: instances of the benchmark objects' "
                          "classes with random sizes, colours, bands, handles, tapering "
                          "(dataset.randomised_spec; 25%% the catalogue objects themselves), "
                          "table heights %.2f-%.2f m (35%% %.2f m); heldout: the benchmark "
                          "objects on the simulator's table" % (
                              ds.TRAIN_TABLE_HEIGHTS + (ds.DEFAULT_TABLE_HEIGHT,)),
            "data_version": DATA_VERSION,
            "excluded": "the 45 benchmark scenes (each object alone at each grid position, "
                        "yaw 0) and the evaluation-only objects (%s)" % ", ".join(ds.EVALUATION_ONLY),
        },
        "heldout_metrics": metrics,
        "heldout_random_metrics": metrics_random,
        "bench": bench,
    }
    with open(sidecar, "w") as f:
        f.write("# Detector metadata, written by train_detector (see its docstring).\n")
        yaml.safe_dump(meta, f, sort_keys=False, width=100)
    LOG.info("wrote %s (%.2f MB) and its metadata", onnx_path, os.path.getsize(onnx_path) / 1e6)


def _init_record(path):
    """What the weights started from: null (random init) or {file, sha256}."""
    if not path:
        return None
    import hashlib
    with open(path, "rb") as f:
        return {"file": os.path.basename(path), "sha256": hashlib.sha256(f.read()).hexdigest()}


def evaluate(detector, records, iou_threshold=0.5):
    """mAP50 per class on full-size held-out records, through the runtime detector."""
    import cv2
    from vs_grasping.perception.detector import average_precision, match_detections
    per_class = {i: {"scores": [], "tp": [], "n_gt": 0} for i in range(len(ds.CLASS_NAMES))}
    for r in records:
        rgb = cv2.imread(r["path"])[:, :, ::-1].copy()
        dets = detector.detect(rgb)
        for c in per_class:
            gt = np.array([l[1:] for l in r["labels"] if l[0] == c]).reshape(-1, 4)
            dc = [d for d in dets if d.class_id == c]
            scores, tp = match_detections(dc, gt, np.array(r["ignore"]).reshape(-1, 4),
                                          iou_threshold)
            per_class[c]["scores"] += scores
            per_class[c]["tp"] += tp
            per_class[c]["n_gt"] += len(gt)
    out = {}
    for c, v in per_class.items():
        out[ds.CLASS_NAMES[c]] = round(average_precision(v["scores"], v["tp"], v["n_gt"]), 4)
    out["mAP50"] = round(float(np.mean([out[n] for n in ds.CLASS_NAMES])), 4)
    return {"mAP50": out.pop("mAP50"), "AP50_per_class": out,
            "images": len(records), "iou_threshold": iou_threshold,
            "score_threshold": detector.score_threshold, "nms_iou": detector.nms_iou}


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    stages = set(args.stages.split(","))
    t0 = time.time()
    if "data" in stages:
        data_stage(args)
    ckpt = os.path.join(args.data, "%s_seed%d.pt" % (args.name, args.seed))
    if "train" in stages:
        train_stage(args, ckpt, _command_line(argv))
    if "export" in stages:
        export_stage(args, ckpt, _command_line(argv), time.time() - t0, "train" in stages)


def _command_line(argv):
    argv = sys.argv[1:] if argv is None else argv
    return "rosrun vs_grasping train_detector " + " ".join(shlex.quote(a) for a in argv)


if __name__ == "__main__":
    main()
