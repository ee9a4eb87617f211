//! FCOS losses, normalised by the number of foreground locations as torchvision does:
//! sigmoid focal loss (alpha 0.25, gamma 2) over every location and class, GIoU loss on the
//! boxes of foreground locations, and binary cross-entropy on their centerness. The GIoU loss
//! may instead weigh each location by its centerness target and divide by their sum, as
//! MMDetection's `FCOSHead` does ([`BoxLossWeighting`]).

use super::head::HeadOutput;
use super::targets::FcosTargets;
use burn::tensor::activation::{sigmoid, softplus};
use burn::tensor::{Device, Int, Tensor, TensorData};

pub use crate::config::BoxLossWeighting;

/// The three losses of a batch and their sum (to back-propagate).
#[derive(Debug, Clone)]
pub struct FcosLoss {
    /// cls + box + centerness.
    pub total: Tensor<1>,
    /// Focal loss.
    pub cls: Tensor<1>,
    /// GIoU loss.
    pub bbox: Tensor<1>,
    /// Centerness BCE.
    pub centerness: Tensor<1>,
}

/// Sigmoid focal loss summed over all elements: `alpha_t (1 - p_t)^gamma BCE(x, t)`.
pub fn focal_loss_sum(logits: Tensor<3>, targets: Tensor<3>, alpha: f32, gamma: f32) -> Tensor<1> {
    focal_loss(logits, targets, alpha, gamma).sum()
}

/// Sigmoid focal loss per element, `[b, n, k]` -> `[b, n, k]`.
pub fn focal_loss(logits: Tensor<3>, targets: Tensor<3>, alpha: f32, gamma: f32) -> Tensor<3> {
    let p = sigmoid(logits.clone());
    let bce = softplus(logits.clone(), 1.0) - logits * targets.clone(); // log(1 + e^x) - x t
    let p_t = p.clone() * targets.clone() + (p.neg() + 1.0) * (targets.clone().neg() + 1.0);
    let alpha_t = targets.clone() * alpha + (targets.neg() + 1.0) * (1.0 - alpha);
    alpha_t * bce * (p_t.neg() + 1.0).powf_scalar(gamma)
}

/// GIoU loss summed over boxes given as (left, top, right, bottom) distances from the same
/// location: `1 - GIoU`.
pub fn giou_loss_sum(pred: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    (giou(pred, target).neg() + 1.0).sum()
}

/// GIoU loss weighted per box and summed: `sum_i w_i (1 - GIoU_i)`, `weights` `[n]`.
pub fn weighted_giou_loss_sum(pred: Tensor<2>, target: Tensor<2>, weights: Tensor<1>) -> Tensor<1> {
    let [n, _] = pred.dims();
    ((giou(pred, target).neg() + 1.0) * weights.reshape([n, 1])).sum()
}

/// GIoU of box pairs given as (left, top, right, bottom) distances from the same location,
/// `[n, 4]` -> `[n, 1]`.
fn giou(pred: Tensor<2>, target: Tensor<2>) -> Tensor<2> {
    let col = |t: &Tensor<2>, i: usize| t.clone().narrow(1, i, 1);
    let (pl, pt, pr, pb) = (col(&pred, 0), col(&pred, 1), col(&pred, 2), col(&pred, 3));
    let (tl, tt, tr, tb) = (col(&target, 0), col(&target, 1), col(&target, 2), col(&target, 3));
    let area_p = (pl.clone() + pr.clone()) * (pt.clone() + pb.clone());
    let area_t = (tl.clone() + tr.clone()) * (tt.clone() + tb.clone());
    let w_i = pl.clone().min_pair(tl.clone()) + pr.clone().min_pair(tr.clone());
    let h_i = pt.clone().min_pair(tt.clone()) + pb.clone().min_pair(tb.clone());
    let inter = w_i * h_i;
    let union = area_p + area_t - inter.clone() + 1e-7;
    let iou = inter / union.clone();
    let w_c = pl.max_pair(tl) + pr.max_pair(tr);
    let h_c = pt.max_pair(tt) + pb.max_pair(tb);
    let enclosing = w_c * h_c + 1e-7;
    iou - (enclosing.clone() - union) / enclosing
}

/// BCE with logits summed: `log(1 + e^x) - x t`.
pub fn bce_with_logits_sum(logits: Tensor<1>, targets: Tensor<1>) -> Tensor<1> {
    (softplus(logits.clone(), 1.0) - logits * targets).sum()
}

/// The FCOS loss of a batch against per-image targets, the box loss weighted by `box_weighting`.
pub fn fcos_loss<T: std::borrow::Borrow<FcosTargets>>(
    out: &HeadOutput,
    targets: &[T],
    alpha: f32,
    gamma: f32,
    box_weighting: BoxLossWeighting,
    device: &Device,
) -> FcosLoss {
    let [b, n, k] = out.cls_logits.dims();
    assert_eq!(targets.len(), b, "one target set per image");
    let mut one_hot = vec![0.0f32; b * n * k];
    let (mut pos, mut ltrb, mut ctr) = (Vec::new(), Vec::new(), Vec::new());
    for (i, t) in targets.iter().map(std::borrow::Borrow::borrow).enumerate() {
        assert_eq!(t.labels.len(), n, "targets cover every location");
        for (j, label) in t.labels.iter().enumerate() {
            if let Some(c) = *label {
                one_hot[(i * n + j) * k + c] = 1.0;
                pos.push((i * n + j) as i64);
                ltrb.extend_from_slice(&t.ltrb[j]);
                ctr.push(t.centerness[j]);
            }
        }
    }
    let n_pos = pos.len().max(1) as f32;
    let one_hot = Tensor::<3>::from_data(TensorData::new(one_hot, [b, n, k]), device);
    let cls = focal_loss_sum(out.cls_logits.clone(), one_hot, alpha, gamma) / n_pos;
    let (bbox, centerness) = if pos.is_empty() {
        let zero = Tensor::<1>::zeros([1], device);
        (zero.clone(), zero)
    } else {
        let p = pos.len();
        let idx = Tensor::<1, Int>::from_data(TensorData::new(pos, [p]), device);
        let pred = out.ltrb.clone().reshape([b * n, 4]).select(0, idx.clone());
        let target = Tensor::<2>::from_data(TensorData::new(ltrb, [p, 4]), device);
        let ctr_pred = out.centerness.clone().reshape([b * n]).select(0, idx);
        let ctr_sum = ctr.iter().sum::<f32>();
        let ctr_target = Tensor::<1>::from_data(TensorData::new(ctr, [p]), device);
        let bbox = match box_weighting {
            BoxLossWeighting::Uniform => giou_loss_sum(pred, target) / n_pos,
            BoxLossWeighting::Centerness => {
                weighted_giou_loss_sum(pred, target, ctr_target.clone()) / ctr_sum.max(1e-6)
            }
        };
        (bbox, bce_with_logits_sum(ctr_pred, ctr_target) / n_pos)
    };
    FcosLoss { total: cls.clone() + bbox.clone() + centerness.clone(), cls, bbox, centerness }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    /// A plain device, unseeded: these tests draw nothing from burn's RNG and must not reseed it.
    fn device() -> Device {
        Device::flex()
    }

    fn t1(v: &[f32]) -> Tensor<1> {
        Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), &device())
    }

    fn t2(v: &[[f32; 4]]) -> Tensor<2> {
        let flat: Vec<f32> = v.iter().flatten().copied().collect();
        Tensor::from_data(TensorData::new(flat, [v.len(), 4]), &device())
    }

    #[test]
    fn focal_loss_is_near_zero_when_confidently_right_and_large_when_wrong() {
        let dev = device();
        let logits = Tensor::<3>::from_data(TensorData::new(vec![12.0f32, -12.0], [1, 1, 2]), &dev);
        let targets = Tensor::<3>::from_data(TensorData::new(vec![1.0f32, 0.0], [1, 1, 2]), &dev);
        let right: f32 = focal_loss_sum(logits.clone(), targets.clone(), 0.25, 2.0).into_scalar();
        let wrong: f32 = focal_loss_sum(logits.neg(), targets, 0.25, 2.0).into_scalar();
        assert!(right < 1e-6, "{right}");
        assert!(wrong > 5.0, "{wrong}");
        // At p = 0.5 on a positive: 0.25 * 0.5^2 * ln 2.
        let half = Tensor::<3>::from_data(TensorData::new(vec![0.0f32], [1, 1, 1]), &dev);
        let one = Tensor::<3>::from_data(TensorData::new(vec![1.0f32], [1, 1, 1]), &dev);
        let v: f32 = focal_loss_sum(half, one, 0.25, 2.0).into_scalar();
        assert!((v - 0.25 * 0.25 * 2f32.ln()).abs() < 1e-5, "{v}");
    }

    #[test]
    fn giou_loss_is_zero_for_the_same_box_and_above_one_for_disjoint_ones() {
        let same: f32 = giou_loss_sum(t2(&[[2.0, 3.0, 4.0, 5.0]]), t2(&[[2.0, 3.0, 4.0, 5.0]])).into_scalar();
        assert!(same.abs() < 1e-5, "{same}");
        // Half the width on the left: IoU 3/4 (areas 8x8 vs 6x8, the union is the larger).
        let partial: f32 = giou_loss_sum(t2(&[[2.0, 4.0, 4.0, 4.0]]), t2(&[[4.0, 4.0, 4.0, 4.0]])).into_scalar();
        assert!((partial - 0.25).abs() < 1e-5, "{partial}");
        // Boxes of zero overlap around the same location cannot exist; shrink one to a sliver.
        let far: f32 = giou_loss_sum(t2(&[[0.0, 0.0, 1e-3, 1e-3]]), t2(&[[10.0, 10.0, 10.0, 10.0]])).into_scalar();
        assert!(far > 0.99, "{far}");
    }

    #[test]
    fn weighted_giou_weighs_each_box_by_its_weight() {
        // Box 0 exact (loss 0), box 1 at loss 0.25: weights 0.2 and 0.8 give 0.8 * 0.25.
        let pred = t2(&[[2.0, 3.0, 4.0, 5.0], [2.0, 4.0, 4.0, 4.0]]);
        let target = t2(&[[2.0, 3.0, 4.0, 5.0], [4.0, 4.0, 4.0, 4.0]]);
        let v: f32 = weighted_giou_loss_sum(pred.clone(), target.clone(), t1(&[0.2, 0.8])).into_scalar();
        assert!((v - 0.2).abs() < 1e-5, "{v}");
        let ones: f32 = weighted_giou_loss_sum(pred.clone(), target.clone(), t1(&[1.0, 1.0])).into_scalar();
        let plain: f32 = giou_loss_sum(pred, target).into_scalar();
        assert!((ones - plain).abs() < 1e-6, "{ones} vs {plain}");
    }

    #[test]
    fn centerness_weighting_divides_by_the_sum_of_centerness_targets() {
        use crate::detector::levels::LevelSpec;
        use crate::detector::targets::assign_targets;
        let dev = device();
        // One level of stride 8 that takes every box: locations x = 12, 20, 28 at y = 20 fall
        // strictly inside the box, with different centerness.
        let levels = [LevelSpec { stride: 8, height: 8, width: 8, range: (0.0, f32::INFINITY) }];
        let t = assign_targets(&levels, &[[10.0, 12.0, 20.0, 16.0]], &[0], 1.5);
        assert_eq!(t.n_positive, 3);
        let n = t.labels.len();
        // The most central location (centerness 1) predicts its box exactly, the others a 4 x 4
        // box about themselves: their losses differ, and so do their weights.
        let best = (0..n).max_by(|&a, &b| t.centerness[a].total_cmp(&t.centerness[b])).unwrap();
        let pred: Vec<[f32; 4]> = (0..n).map(|j| if j == best { t.ltrb[j] } else { [2.0; 4] }).collect();
        let out = HeadOutput {
            cls_logits: Tensor::zeros([1, n, 1], &dev),
            ltrb: Tensor::<2>::from_data(TensorData::new(pred.concat(), [n, 4]), &dev).reshape([1, n, 4]),
            centerness: Tensor::zeros([1, n], &dev),
        };
        let per_location: Vec<(f32, f32)> = (0..n)
            .filter(|&j| t.labels[j].is_some())
            .map(|j| {
                let loss: f32 = giou_loss_sum(t2(&[pred[j]]), t2(&[t.ltrb[j]])).into_scalar();
                (loss, t.centerness[j])
            })
            .collect();
        let uniform = per_location.iter().map(|p| p.0).sum::<f32>() / per_location.len() as f32;
        let weighted =
            per_location.iter().map(|p| p.0 * p.1).sum::<f32>() / per_location.iter().map(|p| p.1).sum::<f32>();
        let got = |w| -> f32 { fcos_loss(&out, std::slice::from_ref(&t), 0.25, 2.0, w, &dev).bbox.into_scalar() };
        assert!((got(BoxLossWeighting::Uniform) - uniform).abs() < 1e-5);
        assert!((got(BoxLossWeighting::Centerness) - weighted).abs() < 1e-5);
        assert!((uniform - weighted).abs() > 1e-3, "the test needs locations of different losses");
    }

    #[test]
    fn centerness_bce_is_minimal_at_the_target() {
        let at = |x: f32| -> f32 { bce_with_logits_sum(t1(&[x]), t1(&[0.7])).into_scalar() };
        let best = (0.7f32 / 0.3).ln();
        assert!(at(best) < at(best + 0.5) && at(best) < at(best - 0.5));
        assert!(at(20.0) - 20.0 * 0.3 < 1e-3);
    }
}
