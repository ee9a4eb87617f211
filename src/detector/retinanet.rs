//! RetinaNet (Lin et al., "Focal Loss for Dense Object Detection", ICCV 2017) on our FPN, as
//! MMDetection's `retinanet_r50_fpn` defines it:
//!
//! - 9 anchors per location ([`AnchorSpec::retinanet`]: 3 scales x 3 aspect ratios, base 4
//!   strides, scaled to the image as the FCOS ranges are, [`super::anchors::size_scale`]);
//! - assignment by IoU (`MaxIoUAssigner`): an anchor whose best IoU with a ground-truth box is
//!   at least 0.5 is positive for that box, below 0.4 background, in between ignored; then each
//!   box takes the anchors of its highest IoU (all of them on a tie, `gt_max_assign_all`), so
//!   that no box is left without a positive (the later box wins an anchor two boxes share);
//! - sigmoid focal loss (alpha 0.25, gamma 2) over the anchors that are not ignored, and L1 on
//!   the `DeltaXYWH` offsets of the positives (means 0, standard deviations 1), both divided
//!   by the number of positives;
//! - decoding: per level the best `top_k_per_level` (anchor, class) pairs scoring above the
//!   threshold (score `sigmoid(cls)`), their boxes decoded and clipped, class-wise NMS.
//!
//! Deviations from MMDetection's: the towers are `detector.head_convs` convolutions of
//! `fpn_channels` with GroupNorm, the same towers as our FCOS head (MMDetection's RetinaNet
//! has 4 of 256 channels without normalisation; GroupNorm is what lets every head here train
//! from scratch at batch 8), and the NMS IoU is `detector.nms_iou` for every head (MMDetection's
//! RetinaNet uses 0.5, FCOS 0.6).

use super::anchors::{AnchorSpec, Anchors, Assigned, IouThresholds, decode_clipped, encode_deltas, max_iou_assign};
use super::decode::{DecodeConfig, sigmoid};
use super::head::{ConvGnRelu, conv3, run_tower, tower, with_prior};
use super::loss::focal_loss;
use super::nms::nms_classwise_capped;
use crate::metrics::Detection;
use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::tensor::{Device, Int, Tensor, TensorData};

/// IoU at or above which an anchor is positive (MMDetection's `pos_iou_thr`).
pub const POSITIVE_IOU: f32 = 0.5;
/// IoU below which an anchor is background (`neg_iou_thr`).
pub const NEGATIVE_IOU: f32 = 0.4;
/// Standard deviations of the box offsets (`DeltaXYWHBBoxCoder`'s `target_stds` for RetinaNet).
pub const DELTA_STDS: [f32; 4] = [1.0; 4];

/// The RetinaNet head, shared across levels.
#[derive(Module, Debug)]
pub struct RetinaHead {
    cls_tower: Vec<ConvGnRelu>,
    box_tower: Vec<ConvGnRelu>,
    cls_logits: Conv2d,
    bbox_reg: Conv2d,
}

/// The head's outputs for all anchors (level 0 first, row-major, the anchors of a location
/// consecutive, as [`Anchors`] orders them).
#[derive(Debug, Clone)]
pub struct RetinaOutput {
    /// Class logits `[b, n_anchors, classes]`.
    pub cls_logits: Tensor<3>,
    /// Box offsets `(dx, dy, dw, dh)` `[b, n_anchors, 4]`.
    pub deltas: Tensor<3>,
}

impl RetinaHead {
    /// A head with `anchors` anchors per location.
    pub fn new(
        channels: usize,
        convs: usize,
        groups: usize,
        n_classes: usize,
        anchors: usize,
        device: &Device,
    ) -> Self {
        Self {
            cls_tower: tower(convs, channels, groups, device),
            box_tower: tower(convs, channels, groups, device),
            cls_logits: with_prior(conv3(channels, anchors * n_classes, device), 0.01),
            bbox_reg: conv3(channels, anchors * 4, device),
        }
    }

    /// # Shapes
    /// levels `[b, c, h_l, w_l]` -> logits `[b, n_anchors, classes]`, deltas `[b, n_anchors, 4]`
    pub fn forward(&self, levels: &[Tensor<4>]) -> RetinaOutput {
        let (mut cls, mut reg) = (Vec::new(), Vec::new());
        // [b, a * m, h, w] -> [b, h * w * a, m]: the anchors of a location consecutive.
        let flat = |x: Tensor<4>, m: usize| {
            let [b, c, h, w] = x.dims();
            x.swap_dims(1, 2).swap_dims(2, 3).reshape([b, h * w * (c / m), m])
        };
        let k = self.cls_logits.weight.dims()[0] / (self.bbox_reg.weight.dims()[0] / 4);
        for x in levels {
            let c = run_tower(&self.cls_tower, x.clone());
            let r = run_tower(&self.box_tower, x.clone());
            cls.push(flat(self.cls_logits.forward(c), k));
            reg.push(flat(self.bbox_reg.forward(r), 4));
        }
        RetinaOutput { cls_logits: Tensor::cat(cls, 1), deltas: Tensor::cat(reg, 1) }
    }
}

/// What an anchor is trained as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnchorLabel {
    /// Background: every class's target is 0.
    Background,
    /// Between the thresholds: no loss at all.
    Ignored,
    /// Positive for a box of this class.
    Object(usize),
}

/// Per-anchor training targets of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct RetinaTargets {
    /// One per anchor.
    pub labels: Vec<AnchorLabel>,
    /// The offsets onto the assigned box for positives, zeros elsewhere.
    pub deltas: Vec<[f32; 4]>,
    /// Number of positive anchors.
    pub n_positive: usize,
}

/// Assigns `anchors` to `boxes` (`[x, y, w, h]`, class `classes[k]`) by IoU, as the module
/// doc says. Boxes with w or h <= 0 or a NaN coordinate are skipped.
///
/// # Panics
/// When `boxes` and `classes` differ in length (a caller bug).
pub fn assign_retinanet(anchors: &Anchors, boxes: &[[f32; 4]], classes: &[usize]) -> RetinaTargets {
    assert_eq!(boxes.len(), classes.len(), "assign_retinanet: {} boxes but {} classes", boxes.len(), classes.len());
    let thresholds = IouThresholds { positive: POSITIVE_IOU, negative: NEGATIVE_IOU, low_quality: Some(0.0) };
    let assigned = max_iou_assign(&anchors.boxes, boxes, thresholds);
    let n = anchors.boxes.len();
    let (mut labels, mut deltas, mut n_positive) = (vec![AnchorLabel::Background; n], vec![[0.0; 4]; n], 0);
    for (i, a) in assigned.into_iter().enumerate() {
        match a {
            Assigned::Box(k) => {
                labels[i] = AnchorLabel::Object(classes[k]);
                deltas[i] = encode_deltas(anchors.boxes[i], boxes[k], DELTA_STDS);
                n_positive += 1;
            }
            Assigned::Ignored => labels[i] = AnchorLabel::Ignored,
            Assigned::Background => {}
        }
    }
    RetinaTargets { labels, deltas, n_positive }
}

/// The RetinaNet losses of a batch: `(cls, bbox)`, each divided by the batch's positives
/// (at least 1).
pub fn retinanet_loss<T: std::borrow::Borrow<RetinaTargets>>(
    out: &RetinaOutput,
    targets: &[T],
    alpha: f32,
    gamma: f32,
    device: &Device,
) -> (Tensor<1>, Tensor<1>) {
    let [b, n, k] = out.cls_logits.dims();
    assert_eq!(targets.len(), b, "one target set per image");
    let mut one_hot = vec![0.0f32; b * n * k];
    let mut weight = vec![1.0f32; b * n];
    let (mut pos, mut deltas) = (Vec::new(), Vec::new());
    for (i, t) in targets.iter().map(std::borrow::Borrow::borrow).enumerate() {
        assert_eq!(t.labels.len(), n, "targets cover every anchor");
        for (j, label) in t.labels.iter().enumerate() {
            match *label {
                AnchorLabel::Object(c) => {
                    one_hot[(i * n + j) * k + c] = 1.0;
                    pos.push((i * n + j) as i64);
                    deltas.extend_from_slice(&t.deltas[j]);
                }
                AnchorLabel::Ignored => weight[i * n + j] = 0.0,
                AnchorLabel::Background => {}
            }
        }
    }
    let n_pos = pos.len().max(1) as f32;
    let one_hot = Tensor::<3>::from_data(TensorData::new(one_hot, [b, n, k]), device);
    let weight = Tensor::<3>::from_data(TensorData::new(weight, [b, n, 1]), device);
    let cls = (focal_loss(out.cls_logits.clone(), one_hot, alpha, gamma) * weight).sum() / n_pos;
    let bbox = if pos.is_empty() {
        Tensor::<1>::zeros([1], device)
    } else {
        let p = pos.len();
        let idx = Tensor::<1, Int>::from_data(TensorData::new(pos, [p]), device);
        let pred = out.deltas.clone().reshape([b * n, 4]).select(0, idx);
        let target = Tensor::<2>::from_data(TensorData::new(deltas, [p, 4]), device);
        (pred - target).abs().sum() / n_pos
    };
    (cls, bbox)
}

/// Turns one image's head outputs into detections, best first: `cls_logits` is
/// `n_anchors x n_classes` row-major, `deltas` `n_anchors x 4`.
///
/// # Panics
/// When the slice lengths do not match `anchors` and `n_classes` (a caller bug).
#[allow(clippy::too_many_arguments)]
pub fn decode_retinanet(
    anchors: &Anchors,
    n_levels: usize,
    cls_logits: &[f32],
    deltas: &[f32],
    n_classes: usize,
    image_w: f32,
    image_h: f32,
    cfg: &DecodeConfig,
) -> Vec<Detection> {
    let n = anchors.boxes.len();
    assert_eq!(cls_logits.len(), n * n_classes, "decode_retinanet: cls_logits must hold {n} anchors x {n_classes}");
    assert_eq!(deltas.len(), n * 4, "decode_retinanet: deltas must hold {n} anchors x 4");
    let mut dets = Vec::new();
    let mut start = 0;
    for level in 0..n_levels {
        let end = start + anchors.level[start..].iter().take_while(|&&l| l == level).count();
        let mut candidates: Vec<(usize, usize, f32)> = Vec::new();
        for i in start..end {
            for (class, &logit) in cls_logits[i * n_classes..(i + 1) * n_classes].iter().enumerate() {
                let score = sigmoid(logit);
                if score > cfg.score_threshold {
                    candidates.push((i, class, score));
                }
            }
        }
        candidates.sort_by(|a, b| b.2.total_cmp(&a.2));
        candidates.truncate(cfg.top_k_per_level);
        for (i, class, score) in candidates {
            let d = [deltas[4 * i], deltas[4 * i + 1], deltas[4 * i + 2], deltas[4 * i + 3]];
            if let Some(bbox) = decode_clipped(anchors.boxes[i], d, DELTA_STDS, image_w, image_h) {
                dets.push(Detection { class, bbox: bbox.map(f64::from), score: f64::from(score) });
            }
        }
        start = end;
    }
    nms_classwise_capped(dets, cfg.nms_iou, cfg.max_detections)
}

/// RetinaNet's anchors for `levels` at `size_scale`.
pub fn retinanet_anchors(levels: &[super::levels::LevelSpec], size_scale: f32) -> Anchors {
    AnchorSpec::retinanet().anchors(levels, size_scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::anchors::{decode_deltas, iou, size_scale};
    use crate::detector::levels::level_specs;

    fn anchors() -> Anchors {
        retinanet_anchors(&level_specs(160, 128), size_scale(160, 128, 2.0))
    }

    #[test]
    fn an_anchor_like_box_is_positive_on_its_anchor_and_ignores_the_middle_band() {
        let a = anchors();
        // The square anchor of scale 1 at P4's location (2, 3): centre (56, 40), side 20.48.
        let i = 9 * 320 + 9 * (2 * 10 + 3) + 3;
        let b = a.boxes[i];
        assert!((b[2] - 4.0 * 16.0 * 0.32).abs() < 1e-4);
        let t = assign_retinanet(&a, &[b], &[2]);
        assert_eq!(t.labels[i], AnchorLabel::Object(2));
        assert_eq!(t.deltas[i], [0.0; 4]);
        for (j, l) in t.labels.iter().enumerate() {
            let o = iou(a.boxes[j], b);
            let want = if o >= 0.5 {
                AnchorLabel::Object(2)
            } else if o >= 0.4 {
                AnchorLabel::Ignored
            } else {
                AnchorLabel::Background
            };
            assert_eq!(*l, want, "anchor {j}, IoU {o}");
        }
        assert!(t.labels.contains(&AnchorLabel::Ignored), "the test needs an anchor in the middle band");
        assert_eq!(t.n_positive, t.labels.iter().filter(|l| matches!(l, AnchorLabel::Object(_))).count());
    }

    #[test]
    fn a_box_no_anchor_overlaps_by_half_still_gets_its_best_anchor() {
        let a = anchors();
        // 4 x 30 px: the thinnest anchor (ratio 2, 7 x 14 px at P3) overlaps it by well under 0.5.
        let b = [70.0, 40.0, 4.0, 30.0];
        let best = a.boxes.iter().map(|&x| iou(x, b)).fold(0.0f32, f32::max);
        assert!(best < 0.5 && best > 0.0, "{best}");
        let t = assign_retinanet(&a, &[b], &[1]);
        assert!(t.n_positive >= 1);
        for (j, l) in t.labels.iter().enumerate() {
            if let AnchorLabel::Object(c) = l {
                assert_eq!(*c, 1);
                assert_eq!(iou(a.boxes[j], b), best);
                let back = decode_deltas(a.boxes[j], t.deltas[j], DELTA_STDS);
                assert!(back.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3), "{back:?}");
            }
        }
    }

    #[test]
    fn an_anchor_goes_to_the_box_it_overlaps_most() {
        let a = anchors();
        // Two squares on P4's location (2, 3): anchor i (scale 1) and anchor j (scale 2^(1/3)),
        // IoU 2^(-2/3) = 0.63 with each other: both boxes claim anchor i, the exact one wins.
        let i = 9 * 320 + 9 * (2 * 10 + 3) + 3;
        let j = i + 1;
        let (exact, larger) = (a.boxes[i], a.boxes[j]);
        assert!((iou(exact, larger) - 2f32.powf(-2.0 / 3.0)).abs() < 1e-4);
        for (boxes, classes, want_i, want_j) in [([exact, larger], [0, 1], 0, 1), ([larger, exact], [1, 0], 0, 1)] {
            let t = assign_retinanet(&a, &boxes, &classes);
            assert_eq!(t.labels[i], AnchorLabel::Object(want_i));
            assert_eq!(t.labels[j], AnchorLabel::Object(want_j));
        }
    }

    #[test]
    fn no_box_means_every_anchor_is_background() {
        let t = assign_retinanet(&anchors(), &[], &[]);
        assert_eq!(t.n_positive, 0);
        assert!(t.labels.iter().all(|l| *l == AnchorLabel::Background));
    }

    fn device() -> Device {
        Device::flex()
    }

    #[test]
    fn the_loss_is_least_at_the_targets_and_ignored_anchors_do_not_count() {
        let dev = device();
        let a = anchors();
        let i = 9 * 320 + 9 * (2 * 10 + 3) + 3;
        let b = a.boxes[i];
        let t = assign_retinanet(&a, &[[b[0] + 1.0, b[1] - 1.0, b[2] * 1.1, b[3]]], &[1]);
        let n = a.boxes.len();
        let k = 2;
        let logits_for = |ignored: f32| -> Vec<f32> {
            let mut v = vec![-12.0f32; n * k];
            for (j, l) in t.labels.iter().enumerate() {
                match l {
                    AnchorLabel::Object(c) => v[j * k + c] = 12.0,
                    AnchorLabel::Ignored => v[j * k] = ignored,
                    AnchorLabel::Background => {}
                }
            }
            v
        };
        let out = |logits: Vec<f32>, deltas: Vec<f32>| RetinaOutput {
            cls_logits: Tensor::<3>::from_data(TensorData::new(logits, [1, n, k]), &dev),
            deltas: Tensor::<3>::from_data(TensorData::new(deltas, [1, n, 4]), &dev),
        };
        let exact: Vec<f32> = t.deltas.iter().flatten().copied().collect();
        let loss = |o: &RetinaOutput| -> (f32, f32) {
            let (c, b) = retinanet_loss(o, std::slice::from_ref(&t), 0.25, 2.0, &dev);
            (c.into_scalar(), b.into_scalar())
        };
        let (c0, b0) = loss(&out(logits_for(-12.0), exact.clone()));
        assert!(c0 < 1e-4 && b0 < 1e-6, "{c0} {b0}");
        // An ignored anchor scoring high costs nothing.
        let (c1, _) = loss(&out(logits_for(12.0), exact.clone()));
        assert!((c1 - c0).abs() < 1e-6, "{c1} vs {c0}");
        // Moved offsets cost their L1 distance over the positives.
        let moved: Vec<f32> = exact.iter().map(|d| d + 0.1).collect();
        let (_, b1) = loss(&out(logits_for(-12.0), moved));
        assert!((b1 - 0.4).abs() < 1e-4, "{b1}");
    }

    #[test]
    fn decoding_finds_the_box_an_anchor_encodes() {
        let a = anchors();
        let n = a.boxes.len();
        let i = 9 * 320 + 9 * (2 * 10 + 3) + 3;
        let target = [40.0, 30.0, 24.0, 18.0];
        let mut cls = vec![-20.0f32; n * 3];
        cls[i * 3 + 2] = 3.0;
        let mut deltas = vec![0.0f32; n * 4];
        deltas[4 * i..4 * i + 4].copy_from_slice(&encode_deltas(a.boxes[i], target, DELTA_STDS));
        let dets = decode_retinanet(&a, 5, &cls, &deltas, 3, 160.0, 128.0, &DecodeConfig::default());
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].class, 2);
        assert!((dets[0].score - f64::from(sigmoid(3.0))).abs() < 1e-6);
        for (x, y) in dets[0].bbox.iter().zip(target) {
            assert!((x - f64::from(y)).abs() < 1e-3);
        }
    }
}
