"""A small YOLO-family single-stage detector in PyTorch, written for this package (BSD).

Imported only by training (`train_detector`) and by the PyTorch-vs-ONNX benchmark: the runtime
detector (`perception/detector.py`) runs the exported ONNX model and never imports torch.

Architecture (YOLOv8-like, anchor-free, decoupled head, no DFL):
  backbone  conv stem + four stride-2 stages with C2f blocks (CSP with split/concat) + SPPF;
  neck      PAN-FPN (top-down then bottom-up) giving feature maps at strides 8, 16, 32;
  head      per level a box branch (4 distances left, top, right, bottom from the cell centre, in
            units of the stride, softplus) and a class branch (one logit per class).
Export layout, the same as an ultralytics YOLOv8/YOLO11 ONNX export: output `[1, 4 + nc, N]`,
rows cx, cy, w, h in input pixels, then per-class scores in [0, 1] (sigmoid), N = sum over the
levels of (H / s) * (W / s) cells, ordered level by level, row-major.

Training: task-aligned assignment (TOOD / YOLOv8 style: metric = score^alpha * IoU^beta, top-k
candidates whose centre lies in the box, one box per anchor by highest IoU), BCE class loss with
IoU-aware soft targets, CIoU + L1 box loss. Anchors inside an "ignore" box (a heavily occluded
object) get no class loss when not assigned.
"""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

STRIDES = (8, 16, 32)


class Conv(nn.Module):
    """Conv2d (no bias) + BatchNorm + SiLU."""

    def __init__(self, c1, c2, k=1, s=1):
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c2, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU()

    def forward(self, x):
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    def __init__(self, c, shortcut=True):
        super().__init__()
        self.cv1, self.cv2 = Conv(c, c, 3), Conv(c, c, 3)
        self.add = shortcut

    def forward(self, x):
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C2f(nn.Module):
    """CSP block: 1x1 conv, split in two halves, n bottlenecks on one half, concat all, 1x1 conv."""

    def __init__(self, c1, c2, n=1, shortcut=True):
        super().__init__()
        self.c = c2 // 2
        self.cv1 = Conv(c1, 2 * self.c, 1)
        self.cv2 = Conv((2 + n) * self.c, c2, 1)
        self.m = nn.ModuleList(Bottleneck(self.c, shortcut) for _ in range(n))

    def forward(self, x):
        y = list(self.cv1(x).chunk(2, 1))
        for m in self.m:
            y.append(m(y[-1]))
        return self.cv2(torch.cat(y, 1))


class SPPF(nn.Module):
    def __init__(self, c, k=5):
        super().__init__()
        self.cv1 = Conv(c, c // 2, 1)
        self.cv2 = Conv(c // 2 * 4, c, 1)
        self.pool = nn.MaxPool2d(k, 1, k // 2)

    def forward(self, x):
        x = self.cv1(x)
        y1 = self.pool(x)
        y2 = self.pool(y1)
        return self.cv2(torch.cat([x, y1, y2, self.pool(y2)], 1))


class TinyYolo(nn.Module):
    """The detector. widths: channels of the stem and the four stages; depth: bottlenecks per C2f.

    forward(images) with images [B, 3, H, W] float RGB in [0, 1], H and W multiples of 32:
      training mode -> (box_dist [B, N, 4] in stride units, cls_logits [B, N, nc]);
      eval mode     -> [B, 4 + nc, N] export layout (see the module docstring).
    """

    def __init__(self, num_classes, widths=(8, 16, 32, 48, 64), depth=1, head_convs=1):
        super().__init__()
        w0, w1, w2, w3, w4 = widths
        self.nc = num_classes
        self.widths, self.depth, self.head_convs = tuple(widths), depth, head_convs
        self.stem = Conv(3, w0, 3, 2)
        # stride 4: a plain conv (a C2f at this resolution costs most of the training time on a CPU)
        self.s2 = Conv(w0, w1, 3, 2)
        self.s3 = nn.Sequential(Conv(w1, w2, 3, 2), C2f(w2, w2, depth))
        self.s4 = nn.Sequential(Conv(w2, w3, 3, 2), C2f(w3, w3, depth))
        self.s5 = nn.Sequential(Conv(w3, w4, 3, 2), C2f(w4, w4, 1), SPPF(w4))
        self.td4 = C2f(w4 + w3, w3, 1, shortcut=False)
        self.td3 = C2f(w3 + w2, w2, 1, shortcut=False)
        self.down3 = Conv(w2, w2, 3, 2)
        self.bu4 = C2f(w2 + w3, w3, 1, shortcut=False)
        self.down4 = Conv(w3, w3, 3, 2)
        self.bu5 = C2f(w3 + w4, w4, 1, shortcut=False)
        ch = (w2, w3, w4)
        cb = max(32, w2)
        cc = max(32, min(w2, 64))
        def branch(c, cm, n_out):
            convs = [Conv(c, cm, 3)] + [Conv(cm, cm, 3) for _ in range(head_convs - 1)]
            return nn.Sequential(*convs, nn.Conv2d(cm, n_out, 1))
        self.box_head = nn.ModuleList(branch(c, cb, 4) for c in ch)
        self.cls_head = nn.ModuleList(branch(c, cc, num_classes) for c in ch)
        self._init_bias()
        self._grid_cache = {}

    def _init_bias(self):
        for head, s in zip(self.cls_head, STRIDES):
            # prior: ~5 objects over a 640 px image at this stride (as in YOLOv5/v8)
            head[-1].bias.data.fill_(math.log(5 / self.nc / (640 / s) ** 2))
        for head in self.box_head:
            head[-1].bias.data.fill_(1.0)

    def features(self, x):
        p3 = self.s3(self.s2(self.stem(x)))
        p4 = self.s4(p3)
        p5 = self.s5(p4)
        up = F.interpolate
        n4 = self.td4(torch.cat([up(p5, scale_factor=2.0, mode="nearest"), p4], 1))
        n3 = self.td3(torch.cat([up(n4, scale_factor=2.0, mode="nearest"), p3], 1))
        o4 = self.bu4(torch.cat([self.down3(n3), n4], 1))
        o5 = self.bu5(torch.cat([self.down4(o4), p5], 1))
        return [n3, o4, o5]

    def forward(self, x):
        feats = self.features(x)
        dists, logits = [], []
        for f, bh, ch in zip(feats, self.box_head, self.cls_head):
            b = bh(f)
            c = ch(f)
            dists.append(b.flatten(2))
            logits.append(c.flatten(2))
        dist = F.softplus(torch.cat(dists, 2))          # [B, 4, N], stride units
        logit = torch.cat(logits, 2)                      # [B, nc, N]
        if self.training:
            return dist.transpose(1, 2), logit.transpose(1, 2)
        h, w = x.shape[2], x.shape[3]
        anchors, strides = anchor_points(h, w, x.device, x.dtype)   # [N, 2], [N, 1]
        a = anchors.t().unsqueeze(0)                     # [1, 2, N]
        s = strides.t().unsqueeze(0)                     # [1, 1, N]
        lt, rb = dist[:, :2] * s, dist[:, 2:] * s
        x1y1, x2y2 = a - lt, a + rb
        box = torch.cat([(x1y1 + x2y2) / 2, x2y2 - x1y1], 1)   # cx, cy, w, h px
        return torch.cat([box, logit.sigmoid()], 1)


def anchor_points(h, w, device=None, dtype=torch.float32):
    """Cell centres (px, [N, 2] as x, y) and strides ([N, 1]) for an h x w input, level by level."""
    pts, strides = [], []
    for s in STRIDES:
        ny, nx = h // s, w // s
        ys = (torch.arange(ny, device=device, dtype=dtype) + 0.5) * s
        xs = (torch.arange(nx, device=device, dtype=dtype) + 0.5) * s
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        pts.append(torch.stack([xx.reshape(-1), yy.reshape(-1)], 1))
        strides.append(torch.full((ny * nx, 1), float(s), device=device, dtype=dtype))
    return torch.cat(pts), torch.cat(strides)


# ------------------------------------------------------------------------------------------ loss
def box_iou_pairwise(a, b, eps=1e-7):
    """IoU of boxes a [..., 4] and b [..., 4] (x1, y1, x2, y2), broadcast."""
    iw = (torch.minimum(a[..., 2], b[..., 2]) - torch.maximum(a[..., 0], b[..., 0])).clamp(0)
    ih = (torch.minimum(a[..., 3], b[..., 3]) - torch.maximum(a[..., 1], b[..., 1])).clamp(0)
    inter = iw * ih
    area_a = (a[..., 2] - a[..., 0]).clamp(0) * (a[..., 3] - a[..., 1]).clamp(0)
    area_b = (b[..., 2] - b[..., 0]).clamp(0) * (b[..., 3] - b[..., 1]).clamp(0)
    return inter / (area_a + area_b - inter + eps)


def ciou(a, b, eps=1e-7):
    """Complete IoU of matching boxes a, b [K, 4] (x1, y1, x2, y2)."""
    iou = box_iou_pairwise(a, b, eps)
    cw = torch.maximum(a[:, 2], b[:, 2]) - torch.minimum(a[:, 0], b[:, 0])
    chh = torch.maximum(a[:, 3], b[:, 3]) - torch.minimum(a[:, 1], b[:, 1])
    c2 = cw ** 2 + chh ** 2 + eps
    rho2 = ((a[:, 0] + a[:, 2] - b[:, 0] - b[:, 2]) ** 2 +
            (a[:, 1] + a[:, 3] - b[:, 1] - b[:, 3]) ** 2) / 4
    wa, ha = a[:, 2] - a[:, 0], (a[:, 3] - a[:, 1]).clamp(min=eps)
    wb, hb = b[:, 2] - b[:, 0], (b[:, 3] - b[:, 1]).clamp(min=eps)
    v = (4 / math.pi ** 2) * (torch.atan(wb / hb) - torch.atan(wa / ha)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


class DetectionLoss:
    """Task-aligned assignment + BCE (soft IoU targets) + CIoU + L1 box loss.

    targets: gt_boxes [B, M, 4] px (x1, y1, x2, y2), gt_labels [B, M] long, gt_mask [B, M] bool,
    ignore_boxes [B, K, 4] px with ignore_mask [B, K] bool (K may be 0).
    """

    def __init__(self, num_classes, topk=10, alpha=0.5, beta=6.0, box_gain=7.5, cls_gain=0.5,
                 l1_gain=0.5):
        self.nc, self.topk, self.alpha, self.beta = num_classes, topk, alpha, beta
        self.box_gain, self.cls_gain, self.l1_gain = box_gain, cls_gain, l1_gain

    def __call__(self, dist, logits, image_hw, gt_boxes, gt_labels, gt_mask, ignore_boxes,
                 ignore_mask):
        b, n, _ = dist.shape
        anchors, strides = anchor_points(image_hw[0], image_hw[1], dist.device, dist.dtype)
        pred_boxes = torch.cat([anchors - dist[..., :2] * strides,
                                anchors + dist[..., 2:] * strides], -1)       # [B, N, 4] px
        scores = logits.sigmoid()
        with torch.no_grad():
            tgt_boxes, tgt_scores, fg = self.assign(scores.detach(), pred_boxes.detach(), anchors,
                                                    gt_boxes, gt_labels, gt_mask)
            weight = torch.ones_like(logits)
            if ignore_boxes.shape[1] > 0:
                inside = self._inside(anchors, ignore_boxes) & ignore_mask[:, :, None]   # [B,K,N]
                ign = inside.any(1) & ~fg
                weight[ign] = 0.0
        norm = tgt_scores.sum().clamp(min=1.0)
        loss_cls = (F.binary_cross_entropy_with_logits(logits, tgt_scores, reduction="none")
                    * weight).sum() / norm
        if fg.any():
            w = tgt_scores.sum(-1)[fg]
            loss_box = ((1.0 - ciou(pred_boxes[fg], tgt_boxes[fg])) * w).sum() / norm
            s = strides.expand(b, n, 1)[fg]
            a = anchors.expand(b, n, 2)[fg]
            tgt_dist = torch.cat([a - tgt_boxes[fg][:, :2], tgt_boxes[fg][:, 2:] - a], -1) / s
            loss_l1 = (F.smooth_l1_loss(dist[fg], tgt_dist, reduction="none").sum(-1) * w).sum() / norm
        else:
            loss_box = loss_l1 = dist.sum() * 0.0
        total = self.cls_gain * loss_cls + self.box_gain * loss_box + self.l1_gain * loss_l1
        return total, {"cls": float(loss_cls.detach()), "box": float(loss_box.detach()),
                       "l1": float(loss_l1.detach())}

    @staticmethod
    def _inside(anchors, boxes, eps=1e-6):
        """[B, M, N]: anchor centre strictly inside each box."""
        x, y = anchors[:, 0][None, None], anchors[:, 1][None, None]
        return ((x - boxes[..., 0:1] > eps) & (boxes[..., 2:3] - x > eps) &
                (y - boxes[..., 1:2] > eps) & (boxes[..., 3:4] - y > eps))

    def assign(self, scores, pred_boxes, anchors, gt_boxes, gt_labels, gt_mask, eps=1e-9):
        """Returns target boxes [B, N, 4], target scores [B, N, nc], foreground mask [B, N]."""
        b, n, nc = scores.shape
        m = gt_boxes.shape[1]
        if m == 0:
            return (torch.zeros_like(pred_boxes), torch.zeros_like(scores),
                    torch.zeros(b, n, dtype=torch.bool, device=scores.device))
        in_gt = self._inside(anchors, gt_boxes) & gt_mask[:, :, None]            # [B, M, N]
        overlaps = box_iou_pairwise(gt_boxes[:, :, None, :], pred_boxes[:, None, :, :])
        overlaps = overlaps * in_gt
        idx = gt_labels.clamp(min=0)[:, :, None].expand(b, m, n)
        box_scores = torch.gather(scores.transpose(1, 2), 1, idx)               # [B, M, N]
        align = box_scores.pow(self.alpha) * overlaps.pow(self.beta) * in_gt
        k = min(self.topk, n)
        top = align.topk(k, dim=-1).indices
        mask_topk = torch.zeros_like(in_gt).scatter_(-1, top, True)
        mask_pos = mask_topk & in_gt
        # an anchor claimed by several boxes keeps the one it overlaps most
        multi = mask_pos.sum(1, keepdim=True) > 1
        if multi.any():
            best = overlaps.argmax(1, keepdim=True)
            best_mask = torch.zeros_like(mask_pos).scatter_(1, best, True)
            mask_pos = torch.where(multi.expand_as(mask_pos), best_mask & in_gt, mask_pos)
        fg = mask_pos.any(1)                                                     # [B, N]
        gt_idx = mask_pos.float().argmax(1)                                      # [B, N]
        tgt_boxes = torch.gather(gt_boxes, 1, gt_idx[..., None].expand(b, n, 4))
        tgt_labels = torch.gather(gt_labels, 1, gt_idx)
        align = align * mask_pos
        pos_align_max = align.amax(-1, keepdim=True)
        pos_overlap_max = (overlaps * mask_pos).amax(-1, keepdim=True)
        norm_align = (align * pos_overlap_max / (pos_align_max + eps)).amax(1)   # [B, N]
        tgt_scores = F.one_hot(tgt_labels.clamp(min=0), nc).to(scores.dtype)
        tgt_scores = tgt_scores * (norm_align * fg)[..., None]
        return tgt_boxes, tgt_scores, fg


# ------------------------------------------------------------------------------ warm start
def load_exported_onnx(model, onnx_path, input_hw=(256, 320)):
    """Warm start: load the weights of an exported TinyYolo (our own ONNX export of the same
    architecture: every Conv + BatchNorm folded into one Conv with a bias) into `model`.

    Each Conv2d followed by a BatchNorm2d gets the folded weight, its BatchNorm the identity
    (running mean 0, variance 1 - eps, scale 1) and the folded bias; a plain Conv2d (the heads'
    last layers) its weight and bias. Convs pair up in execution order (forward hooks against
    the ONNX graph's node order), checked shape by shape; ValueError on any mismatch. The
    model then computes what the ONNX model computes (eval mode); train it with its BatchNorms
    in eval mode (`freeze_batchnorm`) so that they stay the identity."""
    import numpy as np
    import onnx
    from onnx import numpy_helper
    graph = onnx.load(onnx_path).graph
    inits = {i.name: np.array(numpy_helper.to_array(i)) for i in graph.initializer}
    onnx_convs = [(n.name, [inits[x] for x in n.input[1:] if x in inits])
                  for n in graph.node if n.op_type == "Conv"]
    order = []
    hooks = [m.register_forward_hook(lambda mod, i, o: order.append(mod))
             for m in model.modules() if isinstance(m, nn.Conv2d)]
    was_training = model.training
    model.eval()
    with torch.no_grad():
        model(torch.zeros(1, 3, *input_hw))
    for h in hooks:
        h.remove()
    if len(order) != len(onnx_convs):
        raise ValueError("%s has %d convs, the model %d" % (onnx_path, len(onnx_convs), len(order)))
    bn_after = {}
    for m in model.modules():
        if isinstance(m, Conv):
            bn_after[m.conv] = m.bn
    with torch.no_grad():
        for conv, (name, params) in zip(order, onnx_convs):
            w = params[0]
            b = params[1] if len(params) > 1 else np.zeros(w.shape[0], np.float32)
            if tuple(conv.weight.shape) != w.shape:
                raise ValueError("conv %s: %s in the ONNX, %s in the model"
                                 % (name, w.shape, tuple(conv.weight.shape)))
            conv.weight.copy_(torch.from_numpy(w))
            bn = bn_after.get(conv)
            if bn is not None:
                bn.weight.fill_(1.0)
                bn.bias.copy_(torch.from_numpy(b))
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            elif conv.bias is not None:
                conv.bias.copy_(torch.from_numpy(b))
            else:
                raise ValueError("conv %s has a bias the model has nowhere to put" % name)
    model.train(was_training)
    return model


def freeze_batchnorm(model):
    """Put every BatchNorm2d in eval mode (running statistics fixed; scale and shift still
    train): call after each model.train() when fine-tuning a warm-started model."""
    for m in model.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.eval()
    return model
