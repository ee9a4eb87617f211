#!/usr/bin/env python3
"""Times aod's FCOS-style detector in PyTorch on CPU: a reference for the Rust (burn) numbers.

Run by hand (`pip install torch`, then `python tools/torch_fcos_step.py [--threads 2]`);
CI never runs it and aod does not depend on Python. It rebuilds, layer for layer, the
detector of src/detector/ with the default `DetectorConfig` (backbone channels
[16, 32, 64, 96, 128], FPN 64 channels, 2 head convs, GroupNorm 8 groups, 4 classes) and
replays the setup of the Rust bench `detector/train_step_batch8` in benches/detector.rs:

- one synthetic 160 x 128 image (R = 3x mod 256, G = 5y mod 256, B = 90), repeated 8 times;
- FCOS targets for one box [x 40, y 50, w 20, h 14] of class 0 per image, centre sampling
  radius 1.5, assigned once before timing (the bench assigns them outside its timed closure);
- timed per step, as the bench's closure: image-to-tensor normalisation, forward (BatchNorm
  in training mode), the FCOS losses (one-hot and positive gather built from the targets),
  backward, and an Adam step at lr 1e-3 with burn's defaults (betas 0.9 / 0.999, eps 1e-5,
  no weight decay, no clipping: the bench calls `AdamConfig::new()`).

`--as-train` adds what `aod train` (src/detector/train.rs) does on top of the bench: weight
decay 1e-4 and gradient clipping at norm 10 (per parameter tensor, as burn's
`GradientClippingConfig::Norm`), and reading the four loss scalars every step.

Inference (eval mode, no autograd, batch 1 and batch 8) is timed too: normalisation and
forward only (the Rust bench's `detect` also decodes and runs NMS).

The ratio to report is (Rust step time) / (the PyTorch step time printed here), both on
the same machine and thread count (`RAYON_NUM_THREADS=N cargo bench --bench detector` vs
`--threads N`). The last line printed is a one-line JSON summary.
"""

import argparse
import json
import math
import platform
import statistics
import warnings

# A CPU-only environment without numpy: torch warns about it on import; nothing here uses numpy.
warnings.filterwarnings("ignore", message="Failed to initialize NumPy")

import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from timing import cpu_name, time_calls  # noqa: E402  (tools/timing.py, beside this script)

# DetectorConfig::default() (src/config.rs), which benches/detector.rs uses.
BACKBONE_CHANNELS = [16, 32, 64, 96, 128]
FPN_CHANNELS = 64
HEAD_CONVS = 2
GROUP_NORM_GROUPS = 8
N_CLASSES = 4
WIDTH, HEIGHT, BATCH = 160, 128, 8
FOCAL_ALPHA, FOCAL_GAMMA = 0.25, 2.0
CENTER_SAMPLING_RADIUS = 1.5
LEARNING_RATE = 1e-3
ADAM_EPS = 1e-5  # burn's AdamConfig default (PyTorch's is 1e-8)
WEIGHT_DECAY = 1e-4  # --as-train only
GRAD_CLIP_NORM = 10.0  # --as-train only

# src/detector/model.rs
IMAGENET_MEAN = [0.485, 0.456, 0.406]
IMAGENET_STD = [0.229, 0.224, 0.225]

# src/detector/levels.rs
P3_STRIDE = 8
N_LEVELS = 5
FCOS_RANGE_EDGES_800 = [64.0, 128.0, 256.0, 512.0]


# ---------------------------------------------------------------------------------------------
# The network. PyTorch's default conv init (kaiming_uniform with a = sqrt(5), bias uniform in
# +-1/sqrt(fan_in)) is the same distribution as burn's Conv2d default (KaimingUniform, gain
# 1/sqrt(3)). BatchNorm and GroupNorm: eps 1e-5, momentum 0.1, affine, as burn's defaults.
# ---------------------------------------------------------------------------------------------


class ConvBnRelu(nn.Module):
    """3x3 conv (no bias), BatchNorm, ReLU: `ConvBnRelu` in src/detector/backbone.rs."""

    def __init__(self, c_in, c_out, stride):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False)
        self.norm = nn.BatchNorm2d(c_out, eps=1e-5, momentum=0.1)

    def forward(self, x):
        return F.relu(self.norm(self.conv(x)))


class Backbone(nn.Module):
    """Stem (stride 2) and four stages of a stride-2 then a stride-1 block (strides 4 to 32);
    the last three stages are C3, C4, C5. As src/detector/backbone.rs."""

    def __init__(self, channels):
        super().__init__()
        self.stem = ConvBnRelu(3, channels[0], 2)
        self.stages = nn.ModuleList(
            nn.Sequential(ConvBnRelu(channels[i - 1], channels[i], 2), ConvBnRelu(channels[i], channels[i], 1))
            for i in range(1, 5)
        )

    def forward(self, x):
        x = self.stem(x)
        out = []
        for i, stage in enumerate(self.stages):
            x = stage(x)
            if i >= 1:
                out.append(x)
        return out


class Fpn(nn.Module):
    """Lateral 1x1 convs, nearest top-down upsampling, 3x3 output convs, P6 from P5 and P7
    from relu(P6) by stride-2 3x3 convs; all convs with bias. As src/detector/fpn.rs."""

    def __init__(self, backbone, channels):
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, channels, 1) for c in backbone)
        self.output = nn.ModuleList(nn.Conv2d(channels, channels, 3, padding=1) for _ in range(3))
        self.p6 = nn.Conv2d(channels, channels, 3, stride=2, padding=1)
        self.p7 = nn.Conv2d(channels, channels, 3, stride=2, padding=1)

    def forward(self, c):
        c3, c4, c5 = c
        l5 = self.lateral[2](c5)
        l4 = self.lateral[1](c4)
        l4 = F.interpolate(l5, size=l4.shape[-2:], mode="nearest") + l4
        l3 = self.lateral[0](c3)
        l3 = F.interpolate(l4, size=l3.shape[-2:], mode="nearest") + l3
        p5 = self.output[2](l5)
        p6 = self.p6(p5)
        p7 = self.p7(F.relu(p6))
        return [self.output[0](l3), self.output[1](l4), p5, p6, p7]


class ConvGnRelu(nn.Module):
    """3x3 conv (with bias), GroupNorm, ReLU: `ConvGnRelu` in src/detector/head.rs."""

    def __init__(self, channels, groups):
        super().__init__()
        self.conv = nn.Conv2d(channels, channels, 3, padding=1)
        self.norm = nn.GroupNorm(groups, channels, eps=1e-5, affine=True)

    def forward(self, x):
        return F.relu(self.norm(self.conv(x)))


class FcosHead(nn.Module):
    """The shared head of src/detector/head.rs: a cls tower and a box tower; class logits from
    the first, softplus(x) * stride distances and centerness logits from the second; outputs
    flattened per level to [b, h*w, c] and concatenated over levels."""

    def __init__(self, channels, convs, groups, n_classes):
        super().__init__()
        self.cls_tower = nn.Sequential(*(ConvGnRelu(channels, groups) for _ in range(convs)))
        self.box_tower = nn.Sequential(*(ConvGnRelu(channels, groups) for _ in range(convs)))
        self.cls_logits = nn.Conv2d(channels, n_classes, 3, padding=1)
        self.bbox_reg = nn.Conv2d(channels, 4, 3, padding=1)
        self.centerness = nn.Conv2d(channels, 1, 3, padding=1)
        with torch.no_grad():  # FCOS's prior, as head.rs
            self.cls_logits.bias.fill_(-math.log((1.0 - 0.01) / 0.01))

    def forward(self, levels, strides):
        def flat(x):  # [b, c, h, w] -> [b, h*w, c], as head.rs's `flat`
            b, c, h, w = x.shape
            return x.reshape(b, c, h * w).transpose(1, 2)

        cls, reg, ctr = [], [], []
        for x, stride in zip(levels, strides):
            c = self.cls_tower(x)
            r = self.box_tower(x)
            cls.append(flat(self.cls_logits(c)))
            reg.append(flat(F.softplus(self.bbox_reg(r), beta=1.0) * float(stride)))
            ct = flat(self.centerness(r))
            ctr.append(ct.reshape(ct.shape[0], ct.shape[1]))
        return torch.cat(cls, 1), torch.cat(reg, 1), torch.cat(ctr, 1)


class Fcos(nn.Module):
    """Backbone, FPN, head: `Fcos` in src/detector/model.rs."""

    def __init__(self):
        super().__init__()
        c = BACKBONE_CHANNELS
        self.backbone = Backbone(c)
        self.fpn = Fpn([c[2], c[3], c[4]], FPN_CHANNELS)
        self.head = FcosHead(FPN_CHANNELS, HEAD_CONVS, GROUP_NORM_GROUPS, N_CLASSES)
        self.strides = [P3_STRIDE << level for level in range(N_LEVELS)]

    def forward(self, images):
        features = self.fpn(self.backbone(images))
        return self.head(features, self.strides), features


# ---------------------------------------------------------------------------------------------
# Levels and targets (src/detector/levels.rs and targets.rs), in plain Python, run once.
# ---------------------------------------------------------------------------------------------


def level_specs(width, height):
    """(stride, height, width, (range_min, range_max)) of P3 to P7, as levels.rs."""
    scale = min(width, height) / 800.0
    edges = [e * scale for e in FCOS_RANGE_EDGES_800]
    h, w = height, width
    for _ in range(3):
        h, w = -(-h // 2), -(-w // 2)
    specs = []
    for level in range(N_LEVELS):
        lo = 0.0 if level == 0 else edges[level - 1]
        hi = math.inf if level + 1 == N_LEVELS else edges[level]
        specs.append((P3_STRIDE << level, h, w, (lo, hi)))
        h, w = -(-h // 2), -(-w // 2)
    return specs


def assign_targets(levels, boxes, classes, center_radius):
    """FCOS targets of one image as `assign_targets` in targets.rs: per location (levels
    concatenated, row-major) the class or -1, the ltrb distances and the centerness target."""
    labels, ltrbs, ctrs = [], [], []
    valid = [k for k, b in enumerate(boxes) if b[2] > 0 and b[3] > 0 and not any(math.isnan(v) for v in b)]
    for stride, height, width, (lo, hi) in levels:
        radius_px = center_radius * stride
        half = stride // 2
        for row in range(height):
            for col in range(width):
                x, y = col * stride + half, row * stride + half
                best = None  # (area, k, ltrb); the first box wins equal areas
                for k in valid:
                    bx, by, bw, bh = boxes[k]
                    ltrb = [x - bx, y - by, bx + bw - x, by + bh - y]  # decode.rs's encode_box
                    inside_box = all(d > 0 for d in ltrb)
                    in_range = lo <= max(ltrb) < hi
                    cx, cy = bx + bw / 2, by + bh / 2
                    x0, x1 = max(cx - radius_px, bx), min(cx + radius_px, bx + bw)
                    y0, y1 = max(cy - radius_px, by), min(cy + radius_px, by + bh)
                    in_center = x0 < x < x1 and y0 < y < y1
                    if inside_box and in_range and in_center and (best is None or bw * bh < best[0]):
                        best = (bw * bh, k, ltrb)
                if best is None:
                    labels.append(-1)
                    ltrbs.append([0.0] * 4)
                    ctrs.append(0.0)
                else:
                    l, t, r, b = best[2]
                    labels.append(classes[best[1]])
                    ltrbs.append([float(v) for v in best[2]])
                    ctrs.append(math.sqrt(min(l, r) / max(l, r) * (min(t, b) / max(t, b))))
    return torch.tensor(labels, dtype=torch.int64), torch.tensor(ltrbs), torch.tensor(ctrs)


# ---------------------------------------------------------------------------------------------
# Losses: the formulas of src/detector/loss.rs written with the same elementwise ops (not
# PyTorch's fused BCE or torchvision's focal loss), each sum divided by the positive count.
# ---------------------------------------------------------------------------------------------


def focal_loss_sum(logits, targets, alpha, gamma):
    p = torch.sigmoid(logits)
    bce = F.softplus(logits) - logits * targets  # log(1 + e^x) - x t
    p_t = p * targets + (1.0 - p) * (1.0 - targets)
    alpha_t = targets * alpha + (1.0 - targets) * (1.0 - alpha)
    return (alpha_t * bce * (1.0 - p_t).pow(gamma)).sum()


def giou_loss_sum(pred, target):
    pl, pt, pr, pb = (pred.narrow(1, i, 1) for i in range(4))
    tl, tt, tr, tb = (target.narrow(1, i, 1) for i in range(4))
    area_p = (pl + pr) * (pt + pb)
    area_t = (tl + tr) * (tt + tb)
    w_i = torch.minimum(pl, tl) + torch.minimum(pr, tr)
    h_i = torch.minimum(pt, tt) + torch.minimum(pb, tb)
    inter = w_i * h_i
    union = area_p + area_t - inter + 1e-7
    iou = inter / union
    w_c = torch.maximum(pl, tl) + torch.maximum(pr, tr)
    h_c = torch.maximum(pt, tt) + torch.maximum(pb, tb)
    enclosing = w_c * h_c + 1e-7
    giou = iou - (enclosing - union) / enclosing
    return (1.0 - giou).sum()


def bce_with_logits_sum(logits, targets):
    return (F.softplus(logits) - logits * targets).sum()


def fcos_loss(head_out, targets, alpha, gamma):
    """`fcos_loss` of loss.rs: the one-hot class targets and the positive locations' box and
    centerness targets are built from the per-image targets here, inside the step, as there."""
    cls_logits, ltrb, centerness = head_out
    b, n, k = cls_logits.shape
    labels = torch.stack([t[0] for t in targets]).reshape(b * n)
    pos = (labels >= 0).nonzero().squeeze(1)  # flat indices i * n + j, ascending as loss.rs
    n_pos = float(max(pos.numel(), 1))
    one_hot = torch.zeros(b * n, k)
    one_hot[pos, labels[pos]] = 1.0
    cls = focal_loss_sum(cls_logits, one_hot.reshape(b, n, k), alpha, gamma) / n_pos
    if pos.numel() == 0:
        bbox = centerness_loss = torch.zeros(1)
    else:
        target_ltrb = torch.cat([t[1] for t in targets]).index_select(0, pos)
        target_ctr = torch.cat([t[2] for t in targets]).index_select(0, pos)
        pred = ltrb.reshape(b * n, 4).index_select(0, pos)
        ctr_pred = centerness.reshape(b * n).index_select(0, pos)
        bbox = giou_loss_sum(pred, target_ltrb) / n_pos
        centerness_loss = bce_with_logits_sum(ctr_pred, target_ctr) / n_pos
    return cls + bbox + centerness_loss, cls, bbox, centerness_loss


# ---------------------------------------------------------------------------------------------
# Inputs, steps, timing.
# ---------------------------------------------------------------------------------------------


def bench_image():
    """benches/detector.rs's image: RGB (x * 3 as u8, y * 5 as u8, 90), [h, w, 3] uint8."""
    xs = (torch.arange(WIDTH) * 3) % 256
    ys = (torch.arange(HEIGHT) * 5) % 256
    r = xs.expand(HEIGHT, WIDTH)
    g = ys[:, None].expand(HEIGHT, WIDTH)
    b = torch.full((HEIGHT, WIDTH), 90)
    return torch.stack([r, g, b], dim=2).to(torch.uint8)


MEAN = torch.tensor(IMAGENET_MEAN).reshape(1, 3, 1, 1)
STD = torch.tensor(IMAGENET_STD).reshape(1, 3, 1, 1)


def images_to_tensor(images):
    """`images_to_tensor` of model.rs: uint8 HWC images -> normalised [b, 3, h, w] float32."""
    x = torch.stack(images).permute(0, 3, 1, 2).to(torch.float32) / 255.0
    return ((x - MEAN) / STD).contiguous()


def clip_per_parameter(params, max_norm):
    """burn's GradientClipping::Norm: each parameter's gradient scaled to an L2 norm of at most
    `max_norm` on its own (not PyTorch's clip_grad_norm_ over all parameters at once)."""
    tiny = torch.finfo(torch.float32).tiny
    for p in params:
        if p.grad is not None:
            coef = (max_norm / (p.grad.norm() + tiny)).clamp(max=1.0)
            p.grad.mul_(coef)


def make_train_step(model, images, targets, as_train):
    params = [p for p in model.parameters() if p.requires_grad]
    optim = torch.optim.Adam(
        params, lr=LEARNING_RATE, betas=(0.9, 0.999), eps=ADAM_EPS, weight_decay=WEIGHT_DECAY if as_train else 0.0
    )

    def step():
        # The closure of `detector/train_step_batch8`: images_to_tensor, forward, fcos_loss,
        # backward (fresh gradients each step, as GradientsParams::from_grads), Adam step.
        out, _ = model(images_to_tensor(images))
        total, cls, bbox, ctr = fcos_loss(out, targets, FOCAL_ALPHA, FOCAL_GAMMA)
        parts = None
        if as_train:  # train.rs reads the four scalars (and checks the total is finite)
            parts = [total.item(), cls.item(), bbox.item(), ctr.item()]
        optim.zero_grad(set_to_none=True)
        total.backward()
        if as_train:
            clip_per_parameter(params, GRAD_CLIP_NORM)
        optim.step()
        return parts

    def losses():
        with torch.no_grad():
            out, _ = model(images_to_tensor(images))
            return [v.item() for v in fcos_loss(out, targets, FOCAL_ALPHA, FOCAL_GAMMA)]

    return step, losses


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2)")
    ap.add_argument("--steps", type=int, default=20, help="timed training steps (default 20)")
    ap.add_argument("--warmup", type=int, default=3, help="untimed steps before timing (default 3)")
    ap.add_argument("--infer-steps", type=int, default=20, help="timed forward passes per batch size (default 20)")
    ap.add_argument("--as-train", action="store_true", help="add train.rs's weight decay, clipping and loss reads")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    image = bench_image()
    levels = level_specs(WIDTH, HEIGHT)
    n_locations = sum(h * w for _, h, w, _ in levels)
    targets = [assign_targets(levels, [[40.0, 50.0, 20.0, 14.0]], [0], CENTER_SAMPLING_RADIUS) for _ in range(BATCH)]
    n_positive = sum(int((t[0] >= 0).sum()) for t in targets)

    print(f"torch {torch.__version__}, python {platform.python_version()}, {cpu_name()}")
    print(f"threads: intra-op {torch.get_num_threads()}, inter-op {torch.get_num_interop_threads()}")
    print(f"images {WIDTH}x{HEIGHT}, batch {BATCH}, {N_CLASSES} classes, {n_locations} locations per image, "
          f"{n_positive} positive locations in the batch")

    # Inference first, on its own fresh model (as the bench: `model` on the plain device).
    infer_model = Fcos().eval()
    n_params = sum(p.numel() for p in infer_model.parameters())
    print(f"parameters: {n_params}")
    infer = {}
    with torch.inference_mode():
        for b in (1, BATCH):
            batch = [image] * b
            t = time_calls(lambda: infer_model(images_to_tensor(batch)), args.warmup, args.infer_steps)
            infer[b] = (statistics.mean(t), statistics.median(t))
            print(f"infer batch {b}: mean {infer[b][0] * 1e3:.2f} ms, median {infer[b][1] * 1e3:.2f} ms "
                  f"-> {b / infer[b][1]:.1f} images/s (median)")

    # Training, on another fresh model in training mode (BatchNorm on batch statistics).
    train_model = Fcos().train()
    step, losses = make_train_step(train_model, [image] * BATCH, targets, args.as_train)
    first = losses()
    print("first losses (total, cls, bbox, centerness): " + ", ".join(f"{v:.4f}" for v in first))
    t = time_calls(step, args.warmup, args.steps)
    mean, median = statistics.mean(t), statistics.median(t)
    last = losses()
    print("losses after the timed steps: " + ", ".join(f"{v:.4f}" for v in last))
    mode = "as train.rs (wd 1e-4, clip 10 per parameter, loss reads)" if args.as_train else "as the bench"
    print(f"train step batch {BATCH} ({mode}): mean {mean:.4f} s, median {median:.4f} s, "
          f"min {min(t):.4f} s, max {max(t):.4f} s over {args.steps} steps ({args.warmup} warm-up)")

    summary = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "as_train": args.as_train,
        "batch": BATCH,
        "width": WIDTH,
        "height": HEIGHT,
        "parameters": n_params,
        "steps": args.steps,
        "warmup": args.warmup,
        "train_step_mean_s": round(mean, 5),
        "train_step_median_s": round(median, 5),
        "infer_batch1_images_per_s": round(1 / infer[1][1], 2),
        "infer_batch8_images_per_s": round(BATCH / infer[BATCH][1], 2),
        "infer_batch1_median_s": round(infer[1][1], 6),
        "infer_batch8_median_s": round(infer[BATCH][1], 6),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
