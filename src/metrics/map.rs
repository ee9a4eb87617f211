//! mAP: the mean of per-class AP over the classes that have ground truth. One function for a
//! set of images (the evaluation protocol's mAP of a set of final images) and the same
//! function on one image (an entry of the mAP matrix).
//!
//! Conventions: boxes `[x, y, w, h]`, no +1 pixel; a class without ground truth in the set
//! is left out of the mean, so its false positives cost nothing (as in pycocotools); a set
//! with no ground truth at all scores 0.0 (nothing to find is nothing found: the policy's
//! reward never favours a view that shows no target), never -1 or NaN.

use super::ap::{ImageBoxes, class_ap};
use serde::{Deserialize, Serialize};

/// The IoU threshold of the paper's mAP (and MMDetection's `eval_map` default).
pub const IOU_50: f64 = 0.5;

/// COCO's ten IoU thresholds, 0.50 to 0.95 in steps of 0.05.
pub const IOU_50_95: [f64; 10] = [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95];

/// How one image's detections are scored: the reward's `m_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageMetric {
    /// mAP at IoU 0.5 (the mAP matrix M and the evaluation's figure).
    Map50,
    /// mAP averaged over IoU 0.50:0.05:0.95 (COCO's primary figure, MMDetection's `bbox_mAP`),
    /// each threshold's AP all-point as at 0.5: it also credits tighter boxes.
    Map50To95,
}

impl ImageMetric {
    /// This metric of a set of images over `n_classes` classes.
    pub fn of_set(self, images: &[ImageBoxes], n_classes: usize) -> f64 {
        match self {
            Self::Map50 => voc_map(images, n_classes, IOU_50).map,
            Self::Map50To95 => {
                IOU_50_95.iter().map(|&t| voc_map(images, n_classes, t).map).sum::<f64>() / IOU_50_95.len() as f64
            }
        }
    }

    /// How tables and summaries name it.
    pub fn label(self) -> &'static str {
        match self {
            Self::Map50 => "mAP@0.5",
            Self::Map50To95 => "mAP@[.5:.95]",
        }
    }

    /// This metric of one image.
    pub fn of(self, image: ImageBoxes, n_classes: usize) -> f64 {
        self.of_set(&[image], n_classes)
    }
}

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

    #[test]
    fn map50_95_credits_tighter_boxes_by_hand() {
        let gt = [GtBox { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], crowd: false }];
        // IoU 0.8 (a 10 x 8 box inside the 10 x 10 one): a hit at 0.50..0.80, a miss above.
        let loose = [Detection { class: 0, bbox: [0.0, 0.0, 10.0, 8.0], score: 0.9 }];
        let exact = [Detection { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], score: 0.9 }];
        let m = |dets: &[Detection], metric: ImageMetric| metric.of(ImageBoxes { gt: &gt, dets }, 1);
        assert_eq!(m(&loose, ImageMetric::Map50), 1.0);
        assert!((m(&loose, ImageMetric::Map50To95) - 0.7).abs() < 1e-12, "7 of 10 thresholds");
        assert_eq!(m(&exact, ImageMetric::Map50To95), 1.0);
        assert_eq!(ImageMetric::Map50To95.of(ImageBoxes { gt: &[], dets: &exact }, 1), 0.0);
    }
}
