//! Class-wise greedy non-maximum suppression, as torchvision's `batched_nms` (the NMS FCOS's
//! post-processing runs): boxes of different classes never suppress each other, and a box is
//! dropped when its IoU with a higher-scoring kept box of its class is strictly above the
//! threshold. IoU is [`crate::metrics::iou::iou`] (no +1).

use std::collections::HashMap;

use crate::metrics::ap::Detection;
use crate::metrics::iou::iou;

/// Class-wise non-maximum suppression: within each class, in descending score, drop boxes whose
/// IoU with a kept box exceeds `iou_threshold`. Returns kept detections sorted by descending
/// score (stable).
pub fn nms_classwise(dets: Vec<Detection>, iou_threshold: f64) -> Vec<Detection> {
    nms_classwise_capped(dets, iou_threshold, usize::MAX)
}

/// [`nms_classwise`] stopping once `cap` detections are kept. Equal to truncating the full
/// result to `cap`: whether a box is kept depends only on the higher-scoring boxes before it.
pub(super) fn nms_classwise_capped(mut dets: Vec<Detection>, iou_threshold: f64, cap: usize) -> Vec<Detection> {
    // A stable sort: equal scores keep their input order.
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept = Vec::with_capacity(dets.len().min(cap));
    let mut kept_boxes: HashMap<usize, Vec<[f64; 4]>> = HashMap::new();
    for d in dets {
        if kept.len() >= cap {
            break;
        }
        let same_class = kept_boxes.entry(d.class).or_default();
        // NOTE: `<=` keeps a box exactly at the threshold, as torchvision (it drops IoU > threshold).
        if same_class.iter().all(|&k| iou(k, d.bbox) <= iou_threshold) {
            same_class.push(d.bbox);
            kept.push(d);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(class: usize, bbox: [f64; 4], score: f64) -> Detection {
        Detection { class, bbox, score }
    }

    #[test]
    fn overlapping_boxes_of_one_class_keep_the_higher_score() {
        let low = det(0, [1.0, 0.0, 10.0, 10.0], 0.3);
        let high = det(0, [0.0, 0.0, 10.0, 10.0], 0.9);
        assert_eq!(nms_classwise(vec![low, high], 0.5), [high]);
    }

    #[test]
    fn the_same_boxes_in_different_classes_are_both_kept() {
        let a = det(0, [0.0, 0.0, 10.0, 10.0], 0.9);
        let b = det(1, [1.0, 0.0, 10.0, 10.0], 0.3);
        assert_eq!(nms_classwise(vec![b, a], 0.5), [a, b]);
    }

    #[test]
    fn iou_exactly_at_the_threshold_is_kept() {
        // Intersection 50, union 100: IoU 0.5 exactly.
        let a = det(0, [0.0, 0.0, 10.0, 10.0], 0.9);
        let b = det(0, [0.0, 0.0, 10.0, 5.0], 0.8);
        assert_eq!(iou(a.bbox, b.bbox), 0.5);
        assert_eq!(nms_classwise(vec![a, b], 0.5), [a, b]);
        assert_eq!(nms_classwise(vec![a, b], 0.49), [a]);
    }

    #[test]
    fn empty_input_gives_empty_output() {
        assert!(nms_classwise(Vec::new(), 0.5).is_empty());
    }

    #[test]
    fn a_suppressed_box_does_not_suppress_others() {
        // b overlaps a and c; a suppresses b, so c (disjoint from a) survives.
        let a = det(0, [0.0, 0.0, 10.0, 10.0], 0.9);
        let b = det(0, [4.0, 0.0, 10.0, 10.0], 0.8);
        let c = det(0, [10.0, 0.0, 10.0, 10.0], 0.7);
        assert_eq!(nms_classwise(vec![c, b, a], 0.3), [a, c]);
    }

    #[test]
    fn equal_scores_keep_input_order_and_the_cap_truncates() {
        let dets: Vec<Detection> = (0..5).map(|i| det(i % 2, [20.0 * i as f64, 0.0, 10.0, 10.0], 0.5)).collect();
        assert_eq!(nms_classwise(dets.clone(), 0.5), dets);
        assert_eq!(nms_classwise_capped(dets.clone(), 0.5, 3), dets[..3]);
    }
}
