//! DCCL's benefit of a view (Xu et al. 2021; `calculate_benefit` in its authors' environment):
//! a score-weighted F1 over the confident detections,
//! `F = 2 * sum(score * hit) / (#predictions + #ground truth)`, where the predictions are the
//! detections at or above the confidence threshold (0.5 in DCCL) and `hit = 1` when some
//! ground-truth box of the same class overlaps the prediction at IoU >= 0.5. There is no
//! one-to-one matching: two predictions on one box both hit, as in DCCL's code.
//!
//! Two cases DCCL's code does not meet, decided here: crowd regions (COCO `iscrowd`; our
//! datasets have none) are neither counted nor hit; an image with no ground truth and no
//! prediction, where DCCL's formula is 0 / 0, has benefit 0.

use super::ap::{Detection, GtBox};
use super::iou::iou;

/// The confidence threshold of DCCL's detector (`thresholds_for_classes = [0.5] * classes`).
pub const DCCL_SCORE_THRESHOLD: f64 = 0.5;
/// The IoU at which a prediction hits a box in DCCL's benefit.
pub const DCCL_HIT_IOU: f64 = 0.5;

/// The benefit F of one image with ground truth `gt` and detections `dets`: predictions are
/// the detections scoring at least `score_threshold`, a hit overlaps a box of its class at IoU
/// at least `hit_iou`.
pub fn benefit(gt: &[GtBox], dets: &[Detection], score_threshold: f64, hit_iou: f64) -> f64 {
    let boxes: Vec<&GtBox> = gt.iter().filter(|g| !g.crowd).collect();
    let predictions: Vec<&Detection> = dets.iter().filter(|d| d.score >= score_threshold).collect();
    let denominator = predictions.len() + boxes.len();
    if denominator == 0 {
        return 0.0;
    }
    let hits: f64 = predictions
        .iter()
        .filter(|d| boxes.iter().any(|g| g.class == d.class && iou(d.bbox, g.bbox) >= hit_iou))
        .map(|d| d.score)
        .sum();
    2.0 * hits / denominator as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt(class: usize, bbox: [f64; 4]) -> GtBox {
        GtBox { class, bbox, crowd: false }
    }

    fn det(class: usize, bbox: [f64; 4], score: f64) -> Detection {
        Detection { class, bbox, score }
    }

    const T: f64 = DCCL_SCORE_THRESHOLD;
    const IOU: f64 = DCCL_HIT_IOU;

    #[test]
    fn a_hit_counts_its_score_over_the_predictions_and_the_boxes() {
        let g = [gt(0, [0.0, 0.0, 10.0, 10.0]), gt(1, [50.0, 50.0, 10.0, 10.0])];
        // One exact hit at 0.8: 2 * 0.8 / (1 + 2).
        let f = benefit(&g, &[det(0, [0.0, 0.0, 10.0, 10.0], 0.8)], T, IOU);
        assert!((f - 1.6 / 3.0).abs() < 1e-12, "{f}");
        // Both found at score 1: 2 * 2 / 4 = 1, the most a view can give.
        let both = [det(0, [0.0, 0.0, 10.0, 10.0], 1.0), det(1, [50.0, 50.0, 10.0, 10.0], 1.0)];
        assert_eq!(benefit(&g, &both, T, IOU), 1.0);
        // Two predictions on the same box both hit (no one-to-one matching, as in DCCL).
        let twice = [det(0, [0.0, 0.0, 10.0, 10.0], 0.9), det(0, [1.0, 0.0, 10.0, 10.0], 0.7)];
        let f = benefit(&g[..1], &twice, T, IOU);
        assert!((f - 2.0 * 1.6 / 3.0).abs() < 1e-12, "{f}");
    }

    #[test]
    fn a_wrong_class_a_low_overlap_and_a_low_score_do_not_hit() {
        let g = [gt(0, [0.0, 0.0, 10.0, 10.0])];
        // The right box, the wrong class: counted as a prediction, no hit.
        assert_eq!(benefit(&g, &[det(1, [0.0, 0.0, 10.0, 10.0], 0.9)], T, IOU), 0.0);
        // IoU just under 0.5: a 10 x 10 box shifted by 3.4 px overlaps 66 / 134 = 0.4925.
        let shifted = [det(0, [3.4, 0.0, 10.0, 10.0], 0.9)];
        assert!(iou(shifted[0].bbox, g[0].bbox) < 0.5);
        assert_eq!(benefit(&g, &shifted, T, IOU), 0.0);
        // Shifted by 3.3 px: 67 / 133 = 0.5038, a hit: 2 * 0.9 / 2.
        let hit = [det(0, [3.3, 0.0, 10.0, 10.0], 0.9)];
        assert!((benefit(&g, &hit, T, IOU) - 0.9).abs() < 1e-12);
        // A score under the threshold is not a prediction at all: 0 / (0 + 1).
        assert_eq!(benefit(&g, &[det(0, [0.0, 0.0, 10.0, 10.0], 0.49)], T, IOU), 0.0);
        // ... and does not dilute a hit: 2 * 0.6 / (1 + 1).
        let mixed = [det(0, [0.0, 0.0, 10.0, 10.0], 0.6), det(0, [30.0, 30.0, 5.0, 5.0], 0.3)];
        assert!((benefit(&g, &mixed, T, IOU) - 0.6).abs() < 1e-12);
        // A false positive dilutes: 2 * 0.6 / (2 + 1).
        let fp = [det(0, [0.0, 0.0, 10.0, 10.0], 0.6), det(0, [30.0, 30.0, 5.0, 5.0], 0.5)];
        assert!((benefit(&g, &fp, T, IOU) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn no_predictions_or_no_ground_truth_give_zero() {
        let g = [gt(0, [0.0, 0.0, 10.0, 10.0])];
        assert_eq!(benefit(&g, &[], T, IOU), 0.0);
        assert_eq!(benefit(&[], &[det(0, [0.0, 0.0, 10.0, 10.0], 0.9)], T, IOU), 0.0);
        assert_eq!(benefit(&[], &[], T, IOU), 0.0, "0 / 0 is 0 here");
        // A crowd region is neither a box to find nor one to hit.
        let crowd = [GtBox { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], crowd: true }];
        assert_eq!(benefit(&crowd, &[det(0, [0.0, 0.0, 10.0, 10.0], 0.9)], T, IOU), 0.0);
    }
}
