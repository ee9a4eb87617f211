//! Faster R-CNN (Ren et al., NeurIPS 2015) with FPN (Lin et al., CVPR 2017) on our backbone and
//! FPN, as MMDetection's `faster-rcnn_r50_fpn` defines it: a two-stage detector.
//!
//! - **RPN**: a 3x3 conv + ReLU shared over the levels, then per location 3 anchors
//!   ([`AnchorSpec::rpn`]: MMDetection's sizes scaled to our image as every head's are) with an
//!   objectness logit and `DeltaXYWH` offsets each. Assignment by IoU (positive >= 0.7,
//!   background < 0.3, each box's best anchors kept when their IoU is at least 0.3); 256
//!   anchors sampled per image, at most half positive; binary cross-entropy and L1, both
//!   divided by the anchors sampled.
//! - **Proposals**: per level the best 2000 (training) or 1000 (test) anchors by objectness,
//!   decoded and clipped, NMS at IoU 0.7 within each level, then the best
//!   [`TRAIN_PROPOSALS`] or `detector.test_proposals` of the image. They carry no gradient.
//! - **RoI head**: in training the ground-truth boxes join the proposals, each is assigned by
//!   IoU (positive >= 0.5, else background, no low-quality matches) and [`ROI_SAMPLES`] are
//!   sampled, at most a quarter positive. RoIAlign (`aligned`: pixel centres at +0.5; 2 x 2
//!   samples per bin) pools each to 7 x 7 on one of P3 to P6 chosen by its size
//!   ([`roi_level`]); two fully connected layers with ReLU, then class logits (the classes
//!   and background, softmax) and class-specific offsets (standard deviations 0.1, 0.1, 0.2,
//!   0.2). Cross-entropy over the sampled RoIs and L1 on the positives' offsets of their class,
//!   both divided by the RoIs sampled.
//! - **Decoding**: per RoI and class (not background) a box where the softmax score is above
//!   `score_threshold`, decoded, clipped, class-wise NMS, the best `max_detections`.
//!
//! Deviations from MMDetection's, for images about 50 times smaller than its 1333 x 800 and a
//! handful of vehicles each: the anchors sit on P3-P7 (our FPN has no P2; the sizes are
//! MMDetection's), RoIs are pooled from P3-P6 instead of P2-P5 (the same sizes go to the
//! same level, [`FINEST_SCALE_800`] scaled), [`ROI_SAMPLES`] 128 RoIs per image instead of 512,
//! `detector.test_proposals` 300 at test instead of 1000 (the original paper's 300), the two
//! fully connected layers [`ROI_HIDDEN_PER_CHANNEL`] times `fpn_channels` wide (1024 for
//! MMDetection's 256 channels), a fixed 2 x 2 samples per RoIAlign bin (MMDetection's
//! `sampling_ratio=0` adapts it to the RoI's size), and the NMS IoU `detector.nms_iou` as for
//! every head (MMDetection's R-CNN uses 0.5).

use super::anchors::{AnchorSpec, Anchors, Assigned, IouThresholds, decode_clipped, encode_deltas, max_iou_assign};
use super::decode::DecodeConfig;
use super::levels::LevelSpec;
use super::loss::bce_with_logits_sum;
use super::nms::nms_classwise_capped;
use super::targets::trainable_box;
use crate::metrics::Detection;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;

/// The RPN's IoU assignment (`rpn.assigner`).
pub const RPN_IOU: IouThresholds = IouThresholds { positive: 0.7, negative: 0.3, low_quality: Some(0.3) };
/// Anchors sampled per image for the RPN's losses.
pub const RPN_SAMPLES: usize = 256;
/// The most of them that are positive.
pub const RPN_POSITIVE_FRACTION: f32 = 0.5;
/// The RPN's offsets' standard deviations.
pub const RPN_DELTA_STDS: [f32; 4] = [1.0; 4];
/// Anchors per level kept before the proposals' NMS, in training.
pub const TRAIN_PRE_NMS: usize = 2000;
/// At test.
pub const TEST_PRE_NMS: usize = 1000;
/// The proposals' NMS IoU (within a level).
pub const PROPOSAL_NMS_IOU: f64 = 0.7;
/// Proposals kept per image in training (MMDetection's 1000).
pub const TRAIN_PROPOSALS: usize = 1000;
/// The RoIs' IoU assignment (`rcnn.assigner`: no low-quality matches).
pub const ROI_IOU: IouThresholds = IouThresholds { positive: 0.5, negative: 0.5, low_quality: None };
/// RoIs sampled per image for the box head's losses (MMDetection's 512).
pub const ROI_SAMPLES: usize = 128;
/// The most of them that are positive.
pub const ROI_POSITIVE_FRACTION: f32 = 0.25;
/// RoIAlign's output: `ROI_SIZE x ROI_SIZE` bins.
pub const ROI_SIZE: usize = 7;
/// Bilinear samples per bin along each axis.
pub const SAMPLING_RATIO: usize = 2;
/// The levels RoIs are pooled from: P3 to P6.
pub const ROI_LEVELS: usize = 4;
/// MMDetection's `finest_scale` (on an 800-pixel image): a RoI of `sqrt(w h)` under twice this
/// goes to the finest level, under four times to the next, and so on.
pub const FINEST_SCALE_800: f32 = 56.0;
/// The box head's offsets' standard deviations.
pub const RCNN_DELTA_STDS: [f32; 4] = [0.1, 0.1, 0.2, 0.2];
/// Width of the box head's two fully connected layers per FPN channel.
pub const ROI_HIDDEN_PER_CHANNEL: usize = 4;

/// The RPN head, shared across levels.
#[derive(Module, Debug)]
pub struct RpnHead {
    conv: Conv2d,
    objectness: Conv2d,
    deltas: Conv2d,
}

/// The box head on pooled RoIs.
#[derive(Module, Debug)]
pub struct RoiHead {
    fc1: Linear,
    fc2: Linear,
    cls: Linear,
    reg: Linear,
}

/// Both stages.
#[derive(Module, Debug)]
pub struct FasterRcnnHead {
    rpn: RpnHead,
    roi: RoiHead,
}

/// What the RPN and the sampling made of one training batch: the anchors and RoIs the losses
/// read, with the RoIs' targets.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampled {
    /// Per image, the anchors sampled (positives first).
    pub anchors: Vec<Vec<usize>>,
    /// Per RoI (in [`FasterRcnnOutput::rois`]'s order), its class; `None`: background.
    pub roi_labels: Vec<Option<usize>>,
    /// Per RoI, the offsets onto its box (zeros for background).
    pub roi_deltas: Vec<[f32; 4]>,
}

/// The two stages' outputs for a batch.
#[derive(Debug, Clone)]
pub struct FasterRcnnOutput {
    /// Objectness logits `[b, n_anchors]` (the anchors of [`AnchorSpec::rpn`], level 0 first).
    pub rpn_logits: Tensor<2>,
    /// The RPN's offsets `[b, n_anchors, 4]`.
    pub rpn_deltas: Tensor<3>,
    /// Per image its RoIs `[x, y, w, h]` (pixels): the proposals at test, the sampled RoIs in
    /// training.
    pub rois: Vec<Vec<[f32; 4]>>,
    /// Class logits of every RoI, image after image `[r, classes + 1]` (background last).
    pub roi_logits: Tensor<2>,
    /// Class-specific offsets `[r, 4 classes]`.
    pub roi_deltas: Tensor<2>,
    /// In training: what the losses read.
    pub sampled: Option<Sampled>,
}

/// One image's RPN targets and its boxes (the RoIs are assigned to them once proposed).
#[derive(Debug, Clone, PartialEq)]
pub struct FasterRcnnTargets {
    /// Per anchor: positive, background or ignored.
    pub anchors: Vec<Assigned>,
    /// Per anchor, the offsets onto its box (zeros where not positive).
    pub anchor_deltas: Vec<[f32; 4]>,
    /// Positive anchors.
    pub n_positive: usize,
    /// The image's boxes `[x, y, w, h]` (the valid ones).
    pub boxes: Vec<[f32; 4]>,
    /// Their classes.
    pub classes: Vec<usize>,
}

/// Everything the head needs of the image and its anchors.
#[derive(Debug, Clone, Copy)]
pub struct FasterRcnnPlan<'a> {
    /// The RPN's anchors.
    pub anchors: &'a Anchors,
    /// P3 to P7 (strides).
    pub levels: &'a [LevelSpec],
    /// MMDetection's sizes against ours ([`super::anchors::size_scale`]).
    pub size_scale: f32,
    /// Image width in pixels.
    pub width: f32,
    /// Image height in pixels.
    pub height: f32,
    /// Proposals kept per image at test (`detector.test_proposals`).
    pub test_proposals: usize,
}

fn normal(std: f64) -> Initializer {
    Initializer::Normal { mean: 0.0, std }
}

fn zero_bias(mut fc: Linear) -> Linear {
    fc.bias = fc.bias.map(|b| Param::from_tensor(b.val().zeros_like()));
    fc
}

impl FasterRcnnHead {
    /// A head for `channels`-wide FPN levels, `anchors` anchors per location and `n_classes`.
    pub fn new(channels: usize, anchors: usize, n_classes: usize, device: &Device) -> Self {
        let conv = |c_out: usize, k: usize| {
            let pad = k / 2;
            Conv2dConfig::new([channels, c_out], [k, k])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
                .with_initializer(normal(0.01))
                .init(device)
        };
        let hidden = ROI_HIDDEN_PER_CHANNEL * channels;
        let xavier = |i: usize, o: usize| {
            zero_bias(LinearConfig::new(i, o).with_initializer(Initializer::XavierUniform { gain: 1.0 }).init(device))
        };
        Self {
            rpn: RpnHead { conv: conv(channels, 3), objectness: conv(anchors, 1), deltas: conv(4 * anchors, 1) },
            roi: RoiHead {
                fc1: xavier(channels * ROI_SIZE * ROI_SIZE, hidden),
                fc2: xavier(hidden, hidden),
                cls: zero_bias(LinearConfig::new(hidden, n_classes + 1).with_initializer(normal(0.01)).init(device)),
                reg: zero_bias(LinearConfig::new(hidden, 4 * n_classes).with_initializer(normal(0.001)).init(device)),
            },
        }
    }

    /// The RPN on every level.
    ///
    /// # Shapes
    /// levels `[b, c, h_l, w_l]` -> logits `[b, n_anchors]`, offsets `[b, n_anchors, 4]`
    pub fn rpn(&self, levels: &[Tensor<4>]) -> (Tensor<2>, Tensor<3>) {
        let (mut cls, mut reg) = (Vec::new(), Vec::new());
        // [b, a * m, h, w] -> [b, h * w * a, m]: the anchors of a location consecutive.
        let flat = |x: Tensor<4>, m: usize| {
            let [b, c, h, w] = x.dims();
            x.swap_dims(1, 2).swap_dims(2, 3).reshape([b, h * w * (c / m), m])
        };
        for x in levels {
            let y = relu(self.rpn.conv.forward(x.clone()));
            cls.push(flat(self.rpn.objectness.forward(y.clone()), 1));
            reg.push(flat(self.rpn.deltas.forward(y), 4));
        }
        let logits = Tensor::cat(cls, 1);
        let [b, n, _] = logits.dims();
        (logits.reshape([b, n]), Tensor::cat(reg, 1))
    }

    /// Both stages on the FPN levels. With `train` (each image's targets and a seed for the
    /// sampling) the RoIs are the sampled ones and [`FasterRcnnOutput::sampled`] is set.
    pub fn forward(
        &self,
        levels: &[Tensor<4>],
        plan: FasterRcnnPlan<'_>,
        train: Option<(&[&FasterRcnnTargets], u64)>,
    ) -> FasterRcnnOutput {
        let (rpn_logits, rpn_deltas) = self.rpn(levels);
        let [b, n] = rpn_logits.dims();
        let logits = rpn_logits.clone().into_data().try_to_vec::<f32>().expect("float logits");
        let deltas = rpn_deltas.clone().into_data().try_to_vec::<f32>().expect("float offsets");
        let (pre_nms, keep) =
            if train.is_some() { (TRAIN_PRE_NMS, TRAIN_PROPOSALS) } else { (TEST_PRE_NMS, plan.test_proposals) };
        let proposals: Vec<Vec<[f32; 4]>> = (0..b)
            .map(|i| {
                propose(
                    plan.anchors,
                    &logits[i * n..(i + 1) * n],
                    &deltas[i * n * 4..(i + 1) * n * 4],
                    plan.width,
                    plan.height,
                    pre_nms,
                    keep,
                )
            })
            .collect();
        let (rois, sampled) = match train {
            None => (proposals, None),
            Some((targets, seed)) => {
                assert_eq!(targets.len(), b, "one target set per image");
                let (rois, sampled) = sample_batch(targets, proposals, seed);
                (rois, Some(sampled))
            }
        };
        let device = rpn_logits.device();
        let pooled = roi_align(&levels[..ROI_LEVELS.min(levels.len())], plan, &rois, &device);
        let x = relu(self.roi.fc2.forward(relu(self.roi.fc1.forward(pooled))));
        FasterRcnnOutput {
            rpn_logits,
            rpn_deltas,
            rois,
            roi_logits: self.roi.cls.forward(x.clone()),
            roi_deltas: self.roi.reg.forward(x),
            sampled,
        }
    }
}

/// One image's RPN targets: anchors assigned to `boxes` (`[x, y, w, h]`, of `classes`) by
/// [`RPN_IOU`]. Boxes with w or h <= 0 or a NaN coordinate are dropped.
///
/// # Panics
/// When `boxes` and `classes` differ in length (a caller bug).
pub fn faster_rcnn_targets(anchors: &Anchors, boxes: &[[f32; 4]], classes: &[usize]) -> FasterRcnnTargets {
    assert_eq!(boxes.len(), classes.len(), "faster_rcnn_targets: {} boxes but {} classes", boxes.len(), classes.len());
    let keep: Vec<usize> = (0..boxes.len()).filter(|&k| trainable_box(boxes[k])).collect();
    let boxes: Vec<[f32; 4]> = keep.iter().map(|&k| boxes[k]).collect();
    let classes: Vec<usize> = keep.iter().map(|&k| classes[k]).collect();
    let assigned = max_iou_assign(&anchors.boxes, &boxes, RPN_IOU);
    let anchor_deltas = assigned
        .iter()
        .zip(&anchors.boxes)
        .map(|(a, &anchor)| match *a {
            Assigned::Box(k) => encode_deltas(anchor, boxes[k], RPN_DELTA_STDS),
            _ => [0.0; 4],
        })
        .collect();
    let n_positive = assigned.iter().filter(|a| matches!(a, Assigned::Box(_))).count();
    FasterRcnnTargets { anchors: assigned, anchor_deltas, n_positive, boxes, classes }
}

/// MMDetection's `RandomSampler`: of `positives` at most `num * fraction` drawn at random, then
/// of `negatives` as many as fill `num`; positives first.
pub fn random_sample(
    mut positives: Vec<usize>,
    mut negatives: Vec<usize>,
    num: usize,
    fraction: f32,
    rng: &mut StdRng,
) -> (Vec<usize>, Vec<usize>) {
    let want_pos = (num as f32 * fraction) as usize;
    if positives.len() > want_pos {
        positives.shuffle(rng);
        positives.truncate(want_pos);
    }
    let want_neg = num - positives.len();
    if negatives.len() > want_neg {
        negatives.shuffle(rng);
        negatives.truncate(want_neg);
    }
    (positives, negatives)
}

/// The sampled anchors and RoIs of a batch, with the RoIs' targets.
fn sample_batch(
    targets: &[&FasterRcnnTargets],
    proposals: Vec<Vec<[f32; 4]>>,
    seed: u64,
) -> (Vec<Vec<[f32; 4]>>, Sampled) {
    let mut sampled = Sampled { anchors: Vec::new(), roi_labels: Vec::new(), roi_deltas: Vec::new() };
    let mut rois = Vec::new();
    for (i, (t, props)) in targets.iter().zip(proposals).enumerate() {
        let mut rng = StdRng::seed_from_u64(crate::seeds::mix_seed(&[seed, i as u64]));
        let (pos, neg): (Vec<usize>, Vec<usize>) = (0..t.anchors.len()).fold((vec![], vec![]), |(mut p, mut q), j| {
            match t.anchors[j] {
                Assigned::Box(_) => p.push(j),
                Assigned::Background => q.push(j),
                Assigned::Ignored => {}
            }
            (p, q)
        });
        let (pos, neg) = random_sample(pos, neg, RPN_SAMPLES, RPN_POSITIVE_FRACTION, &mut rng);
        sampled.anchors.push(pos.into_iter().chain(neg).collect());
        // The ground truth joins the proposals (MMDetection's `add_gt_as_proposals`), first.
        let candidates: Vec<[f32; 4]> = t.boxes.iter().copied().chain(props).collect();
        let assigned = max_iou_assign(&candidates, &t.boxes, ROI_IOU);
        let (mut pos, mut neg) = (Vec::new(), Vec::new());
        for (j, a) in assigned.iter().enumerate() {
            match a {
                Assigned::Box(_) => pos.push(j),
                _ => neg.push(j),
            }
        }
        let (pos, neg) = random_sample(pos, neg, ROI_SAMPLES, ROI_POSITIVE_FRACTION, &mut rng);
        let mut image_rois = Vec::with_capacity(pos.len() + neg.len());
        for j in pos.into_iter().chain(neg) {
            image_rois.push(candidates[j]);
            match assigned[j] {
                Assigned::Box(k) => {
                    sampled.roi_labels.push(Some(t.classes[k]));
                    sampled.roi_deltas.push(encode_deltas(candidates[j], t.boxes[k], RCNN_DELTA_STDS));
                }
                _ => {
                    sampled.roi_labels.push(None);
                    sampled.roi_deltas.push([0.0; 4]);
                }
            }
        }
        rois.push(image_rois);
    }
    (rois, sampled)
}

/// One image's proposals, best first: per level its best `pre_nms` anchors by objectness,
/// decoded by the offsets and clipped to the image, NMS at [`PROPOSAL_NMS_IOU`] within each
/// level, then the best `keep` of all levels. When no box survives the clipping (NaN
/// offsets), the whole image is the one proposal, so that the box head always has a RoI.
pub fn propose(
    anchors: &Anchors,
    logits: &[f32],
    deltas: &[f32],
    image_w: f32,
    image_h: f32,
    pre_nms: usize,
    keep: usize,
) -> Vec<[f32; 4]> {
    let n = anchors.boxes.len();
    assert_eq!((logits.len(), deltas.len()), (n, 4 * n), "propose: one logit and 4 offsets per anchor");
    let mut dets = Vec::new();
    let mut start = 0;
    while start < n {
        let level = anchors.level[start];
        let end = start + anchors.level[start..].iter().take_while(|&&l| l == level).count();
        let mut order: Vec<usize> = (start..end).collect();
        order.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]));
        order.truncate(pre_nms);
        for i in order {
            let d = [deltas[4 * i], deltas[4 * i + 1], deltas[4 * i + 2], deltas[4 * i + 3]];
            if let Some(bbox) = decode_clipped(anchors.boxes[i], d, RPN_DELTA_STDS, image_w, image_h) {
                // The level as the class: NMS within a level only (MMDetection's `batched_nms` by level).
                dets.push(Detection { class: level, bbox: bbox.map(f64::from), score: f64::from(logits[i]) });
            }
        }
        start = end;
    }
    let kept: Vec<[f32; 4]> =
        nms_classwise_capped(dets, PROPOSAL_NMS_IOU, keep).into_iter().map(|d| d.bbox.map(|v| v as f32)).collect();
    if kept.is_empty() { vec![[0.0, 0.0, image_w, image_h]] } else { kept }
}

/// The level (0 = P3) a RoI `[x, y, w, h]` is pooled from: MMDetection's `map_roi_levels`,
/// `floor(log2(sqrt(w h) / finest + 1e-6))` clamped to the [`ROI_LEVELS`], with `finest`
/// [`FINEST_SCALE_800`] times `size_scale`.
pub fn roi_level(roi: [f32; 4], size_scale: f32) -> usize {
    let scale = (roi[2].max(0.0) * roi[3].max(0.0)).sqrt();
    let l = (scale / (FINEST_SCALE_800 * size_scale) + 1e-6).log2().floor();
    l.clamp(0.0, (ROI_LEVELS - 1) as f32) as usize
}

/// RoIAlign's weights along one axis of a RoI: `[size x ROI_SIZE]` row-major, entry `(i, p)`
/// the weight of cell `i` in bin `p`: the mean over the bin's [`SAMPLING_RATIO`] samples of
/// their linear-interpolation weights (mmcv's `bilinear_interpolate`: a sample more than one
/// cell outside the map counts 0, one within a cell of the border reads the border).
/// `start` is the RoI's edge in the level's cells (pixel centres at integers, mmcv's `aligned`
/// RoIAlign), `bin` a bin's length. Bilinear weights and the 2-D sample grid factorise, so a
/// bin's value is `sum_y sum_x wy(y) wx(x) F(y, x)`: two matrix products.
fn axis_weights(start: f32, bin: f32, size: usize) -> Vec<f32> {
    let s = SAMPLING_RATIO as f32;
    let mut m = vec![0.0f32; size * ROI_SIZE];
    for p in 0..ROI_SIZE {
        for i in 0..SAMPLING_RATIO {
            let v = start + p as f32 * bin + (i as f32 + 0.5) * bin / s;
            if v < -1.0 || v > size as f32 {
                continue;
            }
            let v = v.max(0.0);
            let low = v.floor() as usize;
            if low >= size - 1 {
                m[(size - 1) * ROI_SIZE + p] += 1.0 / s;
            } else {
                let frac = v - low as f32;
                m[low * ROI_SIZE + p] += (1.0 - frac) / s;
                m[(low + 1) * ROI_SIZE + p] += frac / s;
            }
        }
    }
    m
}

/// RoIAlign of every image's RoIs on `levels` (P3 onwards), each RoI on its [`roi_level`]. Per
/// image and level, one product of the map `[c h, w]` with the RoIs' x weights
/// `[w, 7 r]`, then one batched product with their y weights `[r, h, 7]`
/// ([`axis_weights`]).
///
/// # Shapes
/// levels `[b, c, h_l, w_l]` -> `[r, c * 7 * 7]` (the RoIs image after image; channel-major)
pub fn roi_align(levels: &[Tensor<4>], plan: FasterRcnnPlan<'_>, rois: &[Vec<[f32; 4]>], device: &Device) -> Tensor<2> {
    let [_, c, _, _] = levels[0].dims();
    let (bins, n) = (ROI_SIZE * ROI_SIZE, ROI_SIZE);
    let mut pooled = Vec::new();
    // The position of each pooled RoI in the output order (image after image).
    let mut order: Vec<i64> = Vec::new();
    let mut first = 0;
    for (i, image_rois) in rois.iter().enumerate() {
        let level_of: Vec<usize> =
            image_rois.iter().map(|&roi| roi_level(roi, plan.size_scale).min(levels.len() - 1)).collect();
        for (l, level) in levels.iter().enumerate() {
            let members: Vec<usize> = (0..image_rois.len()).filter(|&j| level_of[j] == l).collect();
            if members.is_empty() {
                continue;
            }
            let [_, _, h, w] = level.dims();
            let scale = 1.0 / plan.levels[l].stride as f32;
            let r = members.len();
            let (mut ax, mut ay) = (vec![0.0f32; w * n * r], Vec::with_capacity(r * h * n));
            for (m, &j) in members.iter().enumerate() {
                let roi = image_rois[j];
                let x = axis_weights(roi[0] * scale - 0.5, roi[2] * scale / n as f32, w);
                for col in 0..w {
                    ax[col * n * r + m * n..col * n * r + (m + 1) * n].copy_from_slice(&x[col * n..(col + 1) * n]);
                }
                ay.extend(axis_weights(roi[1] * scale - 0.5, roi[3] * scale / n as f32, h));
                order.push((first + j) as i64);
            }
            let map = level.clone().narrow(0, i, 1).reshape([c * h, w]);
            let ax = Tensor::<2>::from_data(TensorData::new(ax, [w, n * r]), device);
            let ay = Tensor::<3>::from_data(TensorData::new(ay, [r, h, n]), device);
            // [c h, 7 r] -> [r, c 7 (x bins), h] -> [r, c 7 (x), 7 (y)] -> [r, c, 7 (y), 7 (x)].
            let by_x = map.matmul(ax).reshape([c, h, r, n]).permute([2, 0, 3, 1]).reshape([r, c * n, h]);
            let both = by_x.matmul(ay).reshape([r, c, n, n]).swap_dims(2, 3);
            pooled.push(both.reshape([r, c * bins]));
        }
        first += image_rois.len();
    }
    // Back to the RoIs' order: `order[k]` is where pooled row k belongs.
    let mut inverse = vec![0i64; order.len()];
    for (k, &o) in order.iter().enumerate() {
        inverse[o as usize] = k as i64;
    }
    let total = inverse.len();
    Tensor::cat(pooled, 0).select(0, Tensor::<1, Int>::from_data(TensorData::new(inverse, [total]), device))
}

/// The four Faster R-CNN losses of a batch: RPN objectness and offsets (divided by the anchors
/// sampled), box-head classes and offsets (divided by the RoIs sampled).
///
/// # Panics
/// When `out` was not made in training or the targets do not match it (a caller bug).
pub fn faster_rcnn_loss<T: std::borrow::Borrow<FasterRcnnTargets>>(
    out: &FasterRcnnOutput,
    targets: &[T],
    device: &Device,
) -> [Tensor<1>; 4] {
    let s = out.sampled.as_ref().expect("the losses need the outputs of a training forward pass");
    let [b, n] = out.rpn_logits.dims();
    assert_eq!(targets.len(), b, "one target set per image");
    // The RPN.
    let (mut idx, mut labels, mut pos, mut pos_deltas) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (i, (t, anchors)) in targets.iter().map(std::borrow::Borrow::borrow).zip(&s.anchors).enumerate() {
        for &j in anchors {
            idx.push((i * n + j) as i64);
            let positive = matches!(t.anchors[j], Assigned::Box(_));
            labels.push(if positive { 1.0f32 } else { 0.0 });
            if positive {
                pos.push((i * n + j) as i64);
                pos_deltas.extend_from_slice(&t.anchor_deltas[j]);
            }
        }
    }
    let sampled = idx.len().max(1) as f32;
    let rpn_cls = if idx.is_empty() {
        Tensor::<1>::zeros([1], device)
    } else {
        let m = idx.len();
        let logits =
            out.rpn_logits.clone().reshape([b * n]).select(0, Tensor::from_data(TensorData::new(idx, [m]), device));
        bce_with_logits_sum(logits, Tensor::from_data(TensorData::new(labels, [m]), device)) / sampled
    };
    let rpn_bbox = l1_rows(out.rpn_deltas.clone().reshape([b * n, 4]), pos, pos_deltas, device) / sampled;
    // The box head.
    let [r, classes1] = out.roi_logits.dims();
    let k = classes1 - 1;
    assert_eq!(s.roi_labels.len(), r, "one label per RoI");
    let mut one_hot = vec![0.0f32; r * classes1];
    let (mut rows, mut deltas) = (Vec::new(), Vec::new());
    for (j, &label) in s.roi_labels.iter().enumerate() {
        match label {
            Some(c) => {
                one_hot[j * classes1 + c] = 1.0;
                rows.push((j * k + c) as i64);
                deltas.extend_from_slice(&s.roi_deltas[j]);
            }
            None => one_hot[j * classes1 + k] = 1.0,
        }
    }
    let rois = r.max(1) as f32;
    let one_hot = Tensor::<2>::from_data(TensorData::new(one_hot, [r, classes1]), device);
    let cls = (log_softmax(out.roi_logits.clone(), 1) * one_hot).sum().neg() / rois;
    let bbox = l1_rows(out.roi_deltas.clone().reshape([r * k, 4]), rows, deltas, device) / rois;
    [rpn_cls, rpn_bbox, cls, bbox]
}

/// The L1 distance summed over the `rows` of `pred` `[m, 4]` against `targets` (4 a row).
fn l1_rows(pred: Tensor<2>, rows: Vec<i64>, targets: Vec<f32>, device: &Device) -> Tensor<1> {
    if rows.is_empty() {
        return Tensor::<1>::zeros([1], device);
    }
    let p = rows.len();
    let picked = pred.select(0, Tensor::<1, Int>::from_data(TensorData::new(rows, [p]), device));
    (picked - Tensor::<2>::from_data(TensorData::new(targets, [p, 4]), device)).abs().sum()
}

/// One image's detections, best first, from its `rois` and their rows of the box head:
/// `logits` `rois x (classes + 1)`, `deltas` `rois x 4 classes`.
///
/// # Panics
/// When the slice lengths do not match (a caller bug).
pub fn decode_faster_rcnn(
    rois: &[[f32; 4]],
    logits: &[f32],
    deltas: &[f32],
    n_classes: usize,
    image_w: f32,
    image_h: f32,
    cfg: &DecodeConfig,
) -> Vec<Detection> {
    let r = rois.len();
    assert_eq!((logits.len(), deltas.len()), (r * (n_classes + 1), r * 4 * n_classes), "decode_faster_rcnn: sizes");
    let mut dets = Vec::new();
    for (j, &roi) in rois.iter().enumerate() {
        let row = &logits[j * (n_classes + 1)..(j + 1) * (n_classes + 1)];
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let sum: f32 = row.iter().map(|&v| (v - max).exp()).sum();
        for (class, &logit) in row[..n_classes].iter().enumerate() {
            let score = (logit - max).exp() / sum;
            if score > cfg.score_threshold {
                let o = (j * n_classes + class) * 4;
                let d = [deltas[o], deltas[o + 1], deltas[o + 2], deltas[o + 3]];
                if let Some(bbox) = decode_clipped(roi, d, RCNN_DELTA_STDS, image_w, image_h) {
                    dets.push(Detection { class, bbox: bbox.map(f64::from), score: f64::from(score) });
                }
            }
        }
    }
    nms_classwise_capped(dets, cfg.nms_iou, cfg.max_detections)
}

/// The RPN's anchors for `levels` at `size_scale`.
pub fn rpn_anchors(levels: &[LevelSpec], size_scale: f32) -> Anchors {
    AnchorSpec::rpn().anchors(levels, size_scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::anchors::{iou, iou_band, size_scale};
    use crate::detector::levels::level_specs;

    fn plan_parts() -> (Anchors, Vec<LevelSpec>, f32) {
        let levels = level_specs(160, 128);
        let s = size_scale(160, 128, 2.0);
        (rpn_anchors(&levels, s), levels, s)
    }

    fn plan<'a>(anchors: &'a Anchors, levels: &'a [LevelSpec], s: f32) -> FasterRcnnPlan<'a> {
        FasterRcnnPlan { anchors, levels, size_scale: s, width: 160.0, height: 128.0, test_proposals: 300 }
    }

    #[test]
    fn three_anchors_per_location_of_mmdetections_sizes_on_p3_to_p7() {
        let (a, _, _) = plan_parts();
        assert_eq!(a.per_location, 3);
        assert_eq!(a.boxes.len(), 3 * (320 + 80 + 20 + 6 + 2));
        // P3's square anchor: 32 px on an 800-pixel image, x 0.32 here; P7's 512 x 0.32.
        assert!((a.boxes[1][2] - 32.0 * 0.32).abs() < 1e-4 && (a.boxes[1][3] - 32.0 * 0.32).abs() < 1e-4);
        let last = a.boxes[a.boxes.len() - 2];
        assert!((last[2] - 512.0 * 0.32).abs() < 1e-3);
    }

    #[test]
    fn rpn_assignment_uses_0_7_and_0_3_and_keeps_a_best_anchor_only_above_0_3() {
        let (a, _, _) = plan_parts();
        // P4's square anchor at location (2, 3): 20.48 px centred on (56, 40).
        let i = 3 * 320 + 3 * (2 * 10 + 3) + 1;
        let b = a.boxes[i];
        let t = faster_rcnn_targets(&a, &[b], &[2]);
        assert_eq!(t.anchors[i], Assigned::Box(0));
        assert_eq!(t.anchor_deltas[i], [0.0; 4]);
        assert_eq!((RPN_IOU.positive, RPN_IOU.negative), (0.7, 0.3));
        for (j, got) in t.anchors.iter().enumerate() {
            let o = iou(a.boxes[j], b);
            assert_eq!(*got, iou_band(o, RPN_IOU, 0), "anchor {j}, IoU {o}");
        }
        assert!(t.anchors.contains(&Assigned::Ignored), "the test needs an anchor in the middle band");
        // A thin box no anchor overlaps by 0.3 has no positive at all (MMDetection's `min_pos_iou`).
        let thin = [70.0, 40.0, 3.0, 30.0];
        let best = a.boxes.iter().map(|&x| iou(x, thin)).fold(0.0f32, f32::max);
        assert!(best > 0.0 && best < 0.3, "{best}");
        assert_eq!(faster_rcnn_targets(&a, &[thin], &[0]).n_positive, 0);
        // A box whose best is between 0.3 and 0.7 keeps that anchor.
        let off = [b[0] + 4.0, b[1] + 3.0, b[2], b[3]];
        let t = faster_rcnn_targets(&a, &[off], &[1]);
        let best = a.boxes.iter().map(|&x| iou(x, off)).fold(0.0f32, f32::max);
        assert!((0.3..0.7).contains(&best), "{best}");
        assert!(
            t.n_positive >= 1
                && t.anchors.iter().zip(&a.boxes).all(|(g, &x)| (*g == Assigned::Box(0)) == (iou(x, off) == best))
        );
        // Empty and NaN boxes are dropped; the classes follow the boxes kept.
        let t = faster_rcnn_targets(&a, &[[0.0, 0.0, 0.0, 5.0], b, [f32::NAN, 0.0, 4.0, 4.0]], &[0, 3, 1]);
        assert_eq!((t.boxes, t.classes), (vec![b], vec![3]));
    }

    #[test]
    fn the_sampler_caps_positives_and_fills_with_negatives() {
        let mut rng = StdRng::seed_from_u64(3);
        let (p, n) = random_sample((0..200).collect(), (200..1000).collect(), 256, 0.5, &mut rng);
        assert_eq!((p.len(), n.len()), (128, 128));
        assert!(p.iter().all(|&i| i < 200) && n.iter().all(|&i| i >= 200));
        // Fewer positives than half: negatives make up the rest.
        let (p, n) = random_sample((0..100).collect(), (100..1000).collect(), 256, 0.5, &mut rng);
        assert_eq!((p.len(), n.len()), (100, 156));
        let (p, n) = random_sample(vec![4, 9], (10..20).collect(), 256, 0.5, &mut rng);
        assert_eq!((p, n.len()), (vec![4, 9], 10));
        // The same seed draws the same.
        let draw =
            |seed| random_sample((0..50).collect(), (50..500).collect(), 128, 0.25, &mut StdRng::seed_from_u64(seed));
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
    }

    #[test]
    fn proposals_are_decoded_clipped_and_suppressed_within_a_level_only() {
        let (a, _, _) = plan_parts();
        let n = a.boxes.len();
        let mut logits = vec![-5.0f32; n];
        let mut deltas = vec![0.0f32; 4 * n];
        let target = [40.0, 30.0, 22.0, 18.0];
        // Two P4 anchors and one P5 anchor all onto the same box.
        let (i, j, k) = (3 * 320 + 3 * 23 + 1, 3 * 320 + 3 * 24 + 1, 3 * 400 + 3 * 7 + 1);
        for (m, score) in [(i, 4.0), (j, 3.0), (k, 2.0)] {
            logits[m] = score;
            deltas[4 * m..4 * m + 4].copy_from_slice(&encode_deltas(a.boxes[m], target, RPN_DELTA_STDS));
        }
        let p = propose(&a, &logits, &deltas, 160.0, 128.0, 1000, 300);
        assert_eq!(p.len(), 300);
        for (x, y) in p[0].iter().zip(target) {
            assert!((x - y).abs() < 1e-3, "{:?}", p[0]);
        }
        // The second P4 copy is suppressed; P5's copy is not (NMS within a level).
        assert!((iou(p[1], target) - 1.0).abs() < 1e-4, "{:?}", p[1]);
        assert!(iou(p[2], target) < 0.7);
        // Every proposal lies in the image.
        assert!(p.iter().all(|b| b[0] >= 0.0 && b[1] >= 0.0 && b[0] + b[2] <= 160.001 && b[1] + b[3] <= 128.001));
        // NaN offsets leave the whole image as the one proposal.
        let p = propose(&a, &logits, &vec![f32::NAN; 4 * n], 160.0, 128.0, 1000, 300);
        assert_eq!(p, vec![[0.0, 0.0, 160.0, 128.0]]);
    }

    #[test]
    fn rois_go_to_the_level_of_their_size() {
        let s = 0.32;
        // finest 56 x 0.32 = 17.92 px: under 35.84 P3, under 71.68 P4, under 143.36 P5, then P6.
        assert_eq!(roi_level([0.0, 0.0, 10.0, 10.0], s), 0);
        assert_eq!(roi_level([0.0, 0.0, 35.0, 35.0], s), 0);
        assert_eq!(roi_level([0.0, 0.0, 36.0, 36.0], s), 1);
        assert_eq!(roi_level([0.0, 0.0, 72.0, 72.0], s), 2);
        assert_eq!(roi_level([0.0, 0.0, 144.0, 144.0], s), 3);
        assert_eq!(roi_level([0.0, 0.0, 1000.0, 1000.0], s), 3);
        assert_eq!(roi_level([0.0, 0.0, 0.0, 5.0], s), 0);
    }

    #[test]
    fn roi_align_of_a_linear_map_is_its_value_at_each_bin_centre() {
        let dev = Device::flex();
        let (a, levels, s) = plan_parts();
        // Channel 0 = x + 2y, channel 1 = 3 - y (in level cells), on every level.
        let maps: Vec<Tensor<4>> = levels
            .iter()
            .map(|l| {
                let (h, w) = (l.height, l.width);
                let mut v = vec![0.0f32; 2 * 2 * h * w];
                for img in 0..2 {
                    for y in 0..h {
                        for x in 0..w {
                            let base = img * 2 * h * w;
                            v[base + y * w + x] = x as f32 + 2.0 * y as f32 + img as f32 * 100.0;
                            v[base + h * w + y * w + x] = 3.0 - y as f32;
                        }
                    }
                }
                Tensor::from_data(TensorData::new(v, [2, 2, h, w]), &dev)
            })
            .collect();
        // A P3 RoI in image 0 and a P4 RoI in image 1, well inside their maps.
        let rois = vec![vec![[20.0, 24.0, 28.0, 21.0]], vec![[30.0, 20.0, 56.0, 42.0]]];
        let pooled = roi_align(&maps[..4], plan(&a, &levels, s), &rois, &dev);
        assert_eq!(pooled.dims(), [2, 2 * 49]);
        let v = pooled.into_data().try_to_vec::<f32>().unwrap();
        for (r, (roi, stride, img)) in [(rois[0][0], 8.0, 0.0), (rois[1][0], 16.0, 1.0)].into_iter().enumerate() {
            for py in 0..7 {
                for px in 0..7 {
                    // The bin centre in cells (pixel centres at +0.5 px).
                    let cx = (roi[0] + (px as f32 + 0.5) * roi[2] / 7.0) / stride - 0.5;
                    let cy = (roi[1] + (py as f32 + 0.5) * roi[3] / 7.0) / stride - 0.5;
                    let got0 = v[r * 98 + py * 7 + px];
                    let got1 = v[r * 98 + 49 + py * 7 + px];
                    assert!((got0 - (cx + 2.0 * cy + img * 100.0)).abs() < 1e-3, "roi {r} bin {py},{px}: {got0}");
                    assert!((got1 - (3.0 - cy)).abs() < 1e-3, "roi {r} bin {py},{px}: {got1}");
                }
            }
        }
    }

    /// mmcv's RoIAlign (`aligned`, 2 x 2 samples a bin) one sample at a time: the reference.
    fn roi_align_reference(map: &[f32], h: usize, w: usize, roi: [f32; 4], stride: f32) -> Vec<f32> {
        let at = |y: f32, x: f32| -> f32 {
            if y < -1.0 || y > h as f32 || x < -1.0 || x > w as f32 {
                return 0.0;
            }
            let (y, x) = (y.max(0.0), x.max(0.0));
            let (mut y0, mut x0) = (y.floor() as usize, x.floor() as usize);
            let (y1, x1, ly, lx);
            if y0 >= h - 1 {
                (y0, y1, ly) = (h - 1, h - 1, 0.0);
            } else {
                (y1, ly) = (y0 + 1, y - y0 as f32);
            }
            if x0 >= w - 1 {
                (x0, x1, lx) = (w - 1, w - 1, 0.0);
            } else {
                (x1, lx) = (x0 + 1, x - x0 as f32);
            }
            let f = |r: usize, c: usize| map[r * w + c];
            (1.0 - ly) * (1.0 - lx) * f(y0, x0)
                + (1.0 - ly) * lx * f(y0, x1)
                + ly * (1.0 - lx) * f(y1, x0)
                + ly * lx * f(y1, x1)
        };
        let (x0, y0) = (roi[0] / stride - 0.5, roi[1] / stride - 0.5);
        let (bw, bh) = (roi[2] / stride / 7.0, roi[3] / stride / 7.0);
        let mut out = Vec::new();
        for py in 0..7 {
            for px in 0..7 {
                let mut v = 0.0;
                for iy in 0..2 {
                    for ix in 0..2 {
                        let y = y0 + py as f32 * bh + (iy as f32 + 0.5) * bh / 2.0;
                        let x = x0 + px as f32 * bw + (ix as f32 + 0.5) * bw / 2.0;
                        v += at(y, x) / 4.0;
                    }
                }
                out.push(v);
            }
        }
        out
    }

    #[test]
    fn roi_align_matches_mmcvs_sample_by_sample_rule_at_the_borders_too() {
        let dev = Device::flex();
        let (a, levels, s) = plan_parts();
        let mut seed = 12345u64;
        let mut next = move || {
            seed = crate::seeds::splitmix(seed);
            (seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let maps: Vec<Vec<f32>> = levels.iter().map(|l| (0..l.height * l.width).map(|_| next()).collect()).collect();
        let tensors: Vec<Tensor<4>> = levels
            .iter()
            .zip(&maps)
            .map(|(l, m)| Tensor::from_data(TensorData::new(m.clone(), [1, 1, l.height, l.width]), &dev))
            .collect();
        // Inside, over the edges, a tiny one, a long thin one, and one on P6 (past every edge).
        let rois = vec![vec![
            [20.0, 24.0, 28.0, 21.0],
            [-6.0, -4.0, 20.0, 30.0],
            [150.0, 100.0, 25.0, 40.0],
            [70.0, 60.0, 2.0, 3.0],
            [10.0, 50.0, 60.0, 6.0],
            [-10.0, -10.0, 180.0, 150.0],
        ]];
        let pooled =
            roi_align(&tensors[..4], plan(&a, &levels, s), &rois, &dev).into_data().try_to_vec::<f32>().unwrap();
        for (r, &roi) in rois[0].iter().enumerate() {
            let l = roi_level(roi, s);
            let want = roi_align_reference(&maps[l], levels[l].height, levels[l].width, roi, levels[l].stride as f32);
            for (b, (x, y)) in pooled[r * 49..(r + 1) * 49].iter().zip(&want).enumerate() {
                assert!((x - y).abs() < 1e-5, "roi {r} (level {l}) bin {b}: {x} vs {y}");
            }
        }
        assert_eq!(roi_level(rois[0][5], s), 3);
    }

    /// A one-image training output whose RPN and box head give logits of `+-logit` for the
    /// right and the wrong answers, and offsets `shift` away from the targets.
    fn output(t: &FasterRcnnTargets, logit: f32, shift: f32, dev: &Device) -> FasterRcnnOutput {
        let n = t.anchors.len();
        let rpn: Vec<f32> =
            t.anchors.iter().map(|a| if matches!(a, Assigned::Box(_)) { logit } else { -logit }).collect();
        let rpn_deltas: Vec<f32> = t.anchor_deltas.iter().flatten().map(|d| d + shift).collect();
        // Two RoIs: one on class 1 of 2, one background.
        let labels = vec![Some(1), None];
        let roi_deltas = vec![[0.1, -0.2, 0.3, 0.0], [0.0; 4]];
        let mut logits = vec![-logit; 2 * 3];
        logits[1] = logit;
        logits[3 + 2] = logit;
        let mut reg = vec![0.0f32; 2 * 8];
        reg[4..8].copy_from_slice(&roi_deltas[0].map(|d| d + shift));
        FasterRcnnOutput {
            rpn_logits: Tensor::from_data(TensorData::new(rpn, [1, n]), dev),
            rpn_deltas: Tensor::from_data(TensorData::new(rpn_deltas, [1, n, 4]), dev),
            rois: vec![vec![[10.0, 10.0, 20.0, 20.0], [50.0, 50.0, 20.0, 20.0]]],
            roi_logits: Tensor::from_data(TensorData::new(logits, [2, 3]), dev),
            roi_deltas: Tensor::from_data(TensorData::new(reg, [2, 8]), dev),
            sampled: Some(Sampled {
                // Every positive, then background anchors up to 256.
                anchors: vec![
                    (0..n)
                        .filter(|&j| matches!(t.anchors[j], Assigned::Box(_)))
                        .chain((0..n).filter(|&j| t.anchors[j] == Assigned::Background))
                        .take(256)
                        .collect(),
                ],
                roi_labels: labels,
                roi_deltas,
            }),
        }
    }

    #[test]
    fn the_losses_are_least_at_the_targets() {
        let dev = Device::flex();
        let (a, _, _) = plan_parts();
        let i = 3 * 320 + 3 * 23 + 1;
        let b = a.boxes[i];
        let t = faster_rcnn_targets(&a, &[[b[0] + 1.0, b[1], b[2], b[3] * 1.1]], &[1]);
        assert!(t.n_positive >= 1);
        let loss = |o: &FasterRcnnOutput| -> Vec<f32> {
            faster_rcnn_loss(o, std::slice::from_ref(&t), &dev).map(|l| l.into_scalar()).to_vec()
        };
        let at = loss(&output(&t, 15.0, 0.0, &dev));
        assert!(at.iter().all(|&l| l < 1e-4), "{at:?}");
        let off = loss(&output(&t, 0.0, 0.1, &dev));
        // Uncertain classes cost ln(2) per sampled anchor (RPN) and ln(3) per RoI...
        assert!((off[0] - 2f32.ln()).abs() < 1e-5 && (off[2] - 3f32.ln()).abs() < 1e-5, "{off:?}");
        // ...and offsets moved by 0.1 cost 0.4 per positive, over the samples.
        let sampled = output(&t, 0.0, 0.0, &dev).sampled.unwrap().anchors[0].len() as f32;
        assert!((off[1] - 0.4 * t.n_positive as f32 / sampled).abs() < 1e-4, "{off:?}");
        assert!((off[3] - 0.4 / 2.0).abs() < 1e-5, "{off:?}");
    }

    #[test]
    fn training_samples_the_ground_truth_as_a_positive_roi_with_its_class() {
        let (a, _, _) = plan_parts();
        let boxes = [[40.0, 30.0, 22.0, 18.0], [100.0, 60.0, 30.0, 20.0]];
        let t = faster_rcnn_targets(&a, &boxes, &[2, 0]);
        // Proposals: a near copy of box 0, and 400 far from both boxes.
        let mut props = vec![[41.0, 30.0, 22.0, 18.0]];
        props.extend((0..400).map(|i| [(i % 20) as f32, 100.0 + (i / 20) as f32 * 0.1, 5.0, 5.0]));
        let (rois, s) = sample_batch(&[&t], vec![props], 11);
        assert_eq!(rois[0].len(), ROI_SAMPLES);
        assert_eq!(s.roi_labels.len(), ROI_SAMPLES);
        // Positives first: both boxes themselves (IoU 1) and the near copy.
        let positives: Vec<_> = s.roi_labels.iter().take_while(|l| l.is_some()).collect();
        assert_eq!(positives.len(), 3);
        assert!(rois[0][..3].contains(&boxes[0]) && rois[0][..3].contains(&boxes[1]));
        for (roi, label) in rois[0].iter().zip(&s.roi_labels).take(3) {
            let k = if iou(*roi, boxes[0]) >= 0.5 { 0 } else { 1 };
            assert_eq!(*label, Some([2, 0][k]));
        }
        assert!(s.roi_labels[3..].iter().all(Option::is_none));
        // The RPN's anchors: 256, positives first.
        assert_eq!(s.anchors[0].len(), RPN_SAMPLES);
        assert!(matches!(t.anchors[s.anchors[0][0]], Assigned::Box(_)));
    }

    #[test]
    fn inference_keeps_test_proposals_rois_per_image() {
        let dev = Device::flex();
        let (a, levels, s) = plan_parts();
        let head = FasterRcnnHead::new(8, a.per_location, 3, &dev);
        let maps: Vec<Tensor<4>> = levels
            .iter()
            .map(|l| Tensor::random([2, 8, l.height, l.width], burn::tensor::Distribution::Normal(0.0, 1.0), &dev))
            .collect();
        for n in [5, 40] {
            let out = head.forward(&maps, FasterRcnnPlan { test_proposals: n, ..plan(&a, &levels, s) }, None);
            // Thousands of anchors on random maps: NMS leaves more than n, the cap keeps n.
            assert_eq!(out.rois.iter().map(Vec::len).collect::<Vec<_>>(), [n, n]);
            assert_eq!(out.roi_logits.dims(), [2 * n, 4]);
        }
    }

    #[test]
    fn decoding_finds_the_box_a_roi_encodes_and_skips_background() {
        let rois = [[30.0, 20.0, 30.0, 30.0], [80.0, 80.0, 20.0, 20.0]];
        let target = [36.0, 24.0, 22.0, 18.0];
        // RoI 0: class 1 of 2; RoI 1: background.
        let logits = [-5.0, 5.0, -5.0, -5.0, -5.0, 5.0];
        let mut deltas = [0.0f32; 16];
        deltas[4..8].copy_from_slice(&encode_deltas(rois[0], target, RCNN_DELTA_STDS));
        let dets = decode_faster_rcnn(&rois, &logits, &deltas, 2, 160.0, 128.0, &DecodeConfig::default());
        assert_eq!(dets.len(), 1, "{dets:?}");
        assert_eq!(dets[0].class, 1);
        let want = (5.0f32).exp() / ((5.0f32).exp() + 2.0 * (-5.0f32).exp());
        assert!((dets[0].score - f64::from(want)).abs() < 1e-6);
        for (x, y) in dets[0].bbox.iter().zip(target) {
            assert!((x - f64::from(y)).abs() < 1e-3);
        }
    }
}
