//! mAP: the mean of per-class AP over the classes that have ground truth. One function for a
//! set of images (the evaluation protocol's mAP of a set of final images) and the same
//! function on one image (an entry of the mAP matrix).
//!
//! Conventions: boxes `[x, y, w, h]`, no +1 pixel; a class without ground truth in the set
//! is left out of the mean, so its false positives cost nothing (as in pycocotools); a set
//! with no ground truth at all scores 0.0 (nothing to find is nothing found: the policy's
//! reward never favours a view that shows no target), never -1 or NaN.

use super::ap::{ImageBoxes, class_ap};
use serde::Serialize;

/// The IoU threshold of the paper's mAP (and MMDetection's `eval_map` default).
pub const IOU_50: f64 = 0.5;

/// mAP of a set of images at one IoU threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapReport {
    /// Mean AP over the classes with ground truth (0.0 when no class has any).
    pub map: f64,
    /// AP per class index; `None` for a class without ground truth in the set.
    pub per_class: Vec<Option<f64>>,
}

/// VOC-style mAP (all-point AP, pycocotools matching) of `images` over `n_classes` classes.
pub fn voc_map(images: &[ImageBoxes], n_classes: usize, iou_threshold: f64) -> MapReport {
    let per_class: Vec<Option<f64>> = (0..n_classes).map(|c| class_ap(images, c, iou_threshold)).collect();
    let known: Vec<f64> = per_class.iter().flatten().copied().collect();
    let map = if known.is_empty() { 0.0 } else { known.iter().sum::<f64>() / known.len() as f64 };
    MapReport { map, per_class }
}

/// mAP@0.5 of one image: an entry of the mAP matrix and the reward's `m_t`.
pub fn image_map50(image: ImageBoxes, n_classes: usize) -> f64 {
    voc_map(&[image], n_classes, IOU_50).map
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::ap::{Detection, GtBox};

    #[test]
    fn classes_without_ground_truth_are_left_out_and_an_empty_set_scores_zero() {
        let gt = [GtBox { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], crowd: false }];
        let dets = [
            Detection { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], score: 0.9 },
            // A false positive of class 1, which has no ground truth: costs nothing.
            Detection { class: 1, bbox: [50.0, 0.0, 10.0, 10.0], score: 0.99 },
        ];
        let r = voc_map(&[ImageBoxes { gt: &gt, dets: &dets }], 3, IOU_50);
        assert_eq!(r.per_class, [Some(1.0), None, None]);
        assert_eq!(r.map, 1.0);
        assert_eq!(image_map50(ImageBoxes { gt: &[], dets: &dets }, 3), 0.0);
        assert_eq!(image_map50(ImageBoxes { gt: &[], dets: &[] }, 3), 0.0);
    }
}
