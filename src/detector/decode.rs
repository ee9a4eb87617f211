//! FCOS inference post-processing (Tian et al., "FCOS: Fully Convolutional One-Stage Object
//! Detection", ICCV 2019, Sec. 3.1 and 3.3), in the order of torchvision's
//! `FCOS.postprocess_detections`: score every (location, class) pair by
//! `sqrt(sigmoid(cls) * sigmoid(centerness))`, threshold it, keep the best `top_k_per_level`
//! per level, decode the ltrb distances into boxes, clip them to the image, run class-wise NMS
//! and keep the best `max_detections`. Also the ltrb box encoding the training targets use.

use super::levels::{LevelSpec, n_locations};
use super::nms::nms_classwise_capped;
use crate::metrics::ap::Detection;

/// Post-processing settings; the defaults are the (torchvision's, but for a lower
/// score threshold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeConfig {
    /// Candidates need a score `sqrt(sigmoid(cls) * sigmoid(centerness))` strictly above this (0 to 1).
    pub score_threshold: f32,
    /// Candidates kept per FPN level before NMS, best scores first (torchvision's `topk_candidates`).
    pub top_k_per_level: usize,
    /// Class-wise NMS drops a box whose IoU with a better kept box is above this (0 to 1).
    pub nms_iou: f64,
    /// Detections kept per image after NMS.
    pub max_detections: usize,
}

impl Default for DecodeConfig {
    fn default() -> Self {
        Self { score_threshold: 0.05, top_k_per_level: 1000, nms_iou: 0.6, max_detections: 100 }
    }
}

/// Encoding used by training targets: the ltrb distances of box `b` seen from location (x, y);
/// decode_box inverts it.
///
/// `b` is `[x, y, w, h]` in pixels; the result is (left, top, right, bottom) distances in
/// pixels from the location to the box sides, positive when the location is inside the box.
pub fn encode_box(x: f32, y: f32, b: [f32; 4]) -> [f32; 4] {
    [x - b[0], y - b[1], b[0] + b[2] - x, b[1] + b[3] - y]
}

/// Inverse of [`encode_box`]: the `[x, y, w, h]` box (pixels) at (left, top, right, bottom)
/// distances `ltrb` from location (x, y).
pub fn decode_box(x: f32, y: f32, ltrb: [f32; 4]) -> [f32; 4] {
    // Width and height from the distances directly: no cancellation against x and y.
    [x - ltrb[0], y - ltrb[1], ltrb[0] + ltrb[2], ltrb[1] + ltrb[3]]
}

/// Turns the head's outputs for one image into detections, best first.
///
/// `cls_logits`: n_locations x n_classes (row-major, locations as in FcosTargets); `ltrb`:
/// n_locations x 4 distances in pixels (already scaled, >= 0); `ctr_logits`: n_locations. Image
/// size for clipping.
///
/// The score is `sqrt(sigmoid(cls) * sigmoid(centerness))` and `cfg.score_threshold` applies
/// to that score, not to the class probability alone: it is the number the detections are
/// ranked and evaluated by, as torchvision's FCOS thresholds it, and the issue asks for
/// "score = sqrt(cls x centerness), score threshold 0.05". (MMDetection instead thresholds
/// `sigmoid(cls)` and ranks by the product without the square root.) Then, per level, the best
/// `top_k_per_level` (location, class) pairs; boxes clipped to `[0, image_w] x [0, image_h]`,
/// dropped when empty after clipping (or NaN); class-wise NMS at `cfg.nms_iou`; at most
/// `cfg.max_detections`, sorted by descending score. Ties keep location order, then class
/// order (stable sorts), so the result is deterministic. NaN logits score NaN and never pass
/// the threshold.
///
/// # Panics
/// When the slice lengths do not match `levels` and `n_classes` (a caller bug).
#[allow(clippy::too_many_arguments)]
pub fn decode(
    levels: &[LevelSpec],
    cls_logits: &[f32],
    ltrb: &[f32],
    ctr_logits: &[f32],
    n_classes: usize,
    image_w: f32,
    image_h: f32,
    cfg: &DecodeConfig,
) -> Vec<Detection> {
    let n = n_locations(levels);
    assert_eq!(cls_logits.len(), n * n_classes, "decode: cls_logits must hold {n} locations x {n_classes} classes");
    assert_eq!(ltrb.len(), n * 4, "decode: ltrb must hold {n} locations x 4 distances");
    assert_eq!(ctr_logits.len(), n, "decode: ctr_logits must hold {n} locations");

    let mut dets = Vec::new();
    let mut offset = 0;
    for level in levels {
        // Score every (location, class) pair of the level; keep those above the threshold.
        let mut candidates: Vec<(usize, usize, f32)> = Vec::new();
        for i in offset..offset + level.len() {
            let ctr = sigmoid(ctr_logits[i]);
            for (class, &logit) in cls_logits[i * n_classes..(i + 1) * n_classes].iter().enumerate() {
                let score = (sigmoid(logit) * ctr).sqrt();
                if score > cfg.score_threshold {
                    candidates.push((i, class, score));
                }
            }
        }
        // The level's best top_k_per_level (a stable sort: ties stay in location, class order).
        candidates.sort_by(|a, b| b.2.total_cmp(&a.2));
        candidates.truncate(cfg.top_k_per_level);

        for (i, class, score) in candidates {
            let cell = i - offset;
            let (x, y) = level.location(cell / level.width, cell % level.width);
            let d = [ltrb[4 * i], ltrb[4 * i + 1], ltrb[4 * i + 2], ltrb[4 * i + 3]];
            if let Some(bbox) = clip_to_image(x, y, d, image_w, image_h) {
                dets.push(Detection { class, bbox: bbox.map(f64::from), score: f64::from(score) });
            }
        }
        offset += level.len();
    }
    nms_classwise_capped(dets, cfg.nms_iou, cfg.max_detections)
}

/// The logistic function.
pub(super) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The box at distances `ltrb` from (x, y), clipped to the image (torchvision's
/// `clip_boxes_to_image`), as `[x, y, w, h]`; `None` when it is empty after clipping or NaN.
fn clip_to_image(x: f32, y: f32, ltrb: [f32; 4], image_w: f32, image_h: f32) -> Option<[f32; 4]> {
    // Corners first, so an infinite distance clips to the image edge instead of becoming NaN.
    clip_corners([x - ltrb[0], y - ltrb[1], x + ltrb[2], y + ltrb[3]], image_w, image_h)
}

/// The box with corners `[x0, y0, x1, y1]` clipped to the image, as `[x, y, w, h]`; `None`
/// when it is empty after clipping or NaN (what every head's decoding keeps of a box).
pub(super) fn clip_corners(corners: [f32; 4], image_w: f32, image_h: f32) -> Option<[f32; 4]> {
    if corners.iter().any(|c| c.is_nan()) {
        return None;
    }
    let x0 = corners[0].max(0.0).min(image_w);
    let y0 = corners[1].max(0.0).min(image_h);
    let x1 = corners[2].max(0.0).min(image_w);
    let y1 = corners[3].max(0.0).min(image_h);
    let (w, h) = (x1 - x0, y1 - y0);
    (w > 0.0 && h > 0.0).then_some([x0, y0, w, h])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::levels::level_specs;

    /// Strong enough that sigmoid rounds to 1 in f32.
    const ON: f32 = 20.0;
    /// Weak enough that every score stays far below 0.05.
    const OFF: f32 = -20.0;

    /// A small xorshift generator: deterministic test data without a dependency.
    struct Xorshift(u64);

    impl Xorshift {
        fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            lo + (hi - lo) * ((self.0 >> 40) as f32 / (1u64 << 24) as f32)
        }
    }

    /// Background head outputs for `levels`: every score far below any threshold.
    fn silent(levels: &[LevelSpec], n_classes: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let n = n_locations(levels);
        (vec![OFF; n * n_classes], vec![0.0; n * 4], vec![OFF; n])
    }

    #[test]
    fn decode_box_inverts_encode_box() {
        let mut rng = Xorshift(0x9e37_79b9_7f4a_7c15);
        for _ in 0..1000 {
            let b = [
                rng.uniform(-50.0, 200.0),
                rng.uniform(-50.0, 200.0),
                rng.uniform(0.1, 200.0),
                rng.uniform(0.1, 200.0),
            ];
            let (x, y) = (rng.uniform(-50.0, 400.0), rng.uniform(-50.0, 400.0));
            let back = decode_box(x, y, encode_box(x, y, b));
            for k in 0..4 {
                assert!((back[k] - b[k]).abs() < 1e-4, "box {b:?} from ({x}, {y}) decoded to {back:?}");
            }
        }
    }

    #[test]
    fn one_strong_location_yields_exactly_its_box() {
        let levels = level_specs(160, 128);
        let n_classes = 3;
        let (mut cls, mut ltrb, mut ctr) = silent(&levels, n_classes);
        // P4 (offset 320), row 2, col 3: location (56, 40).
        let i = 320 + 2 * 10 + 3;
        assert_eq!(levels[1].location(2, 3), (56.0, 40.0));
        let b = [48.0, 30.0, 20.0, 16.0];
        cls[i * n_classes + 1] = ON;
        ctr[i] = ON;
        ltrb[4 * i..4 * i + 4].copy_from_slice(&encode_box(56.0, 40.0, b));
        let dets = decode(&levels, &cls, &ltrb, &ctr, n_classes, 160.0, 128.0, &DecodeConfig::default());
        assert_eq!(dets.len(), 1, "{dets:?}");
        assert_eq!(dets[0].class, 1);
        assert_eq!(dets[0].bbox, b.map(f64::from));
        assert!((dets[0].score - 1.0).abs() < 1e-6);
    }

    #[test]
    fn the_threshold_applies_to_the_combined_score() {
        let levels = level_specs(160, 128);
        let (mut cls, mut ltrb, mut ctr) = silent(&levels, 1);
        ltrb[..4].copy_from_slice(&[4.0, 4.0, 4.0, 4.0]);
        // sigmoid(cls) = 1 but sigmoid(ctr) = 0.0016: the class alone would pass 0.05, the score 0.04 does not.
        cls[0] = ON;
        ctr[0] = (0.0016f32 / (1.0 - 0.0016)).ln();
        let cfg = DecodeConfig::default();
        assert!(decode(&levels, &cls, &ltrb, &ctr, 1, 160.0, 128.0, &cfg).is_empty());
        // Everything silent: nothing.
        let (cls, ltrb, ctr) = silent(&levels, 1);
        assert!(decode(&levels, &cls, &ltrb, &ctr, 1, 160.0, 128.0, &cfg).is_empty());
    }

    #[test]
    fn max_detections_caps_the_output_sorted_by_score() {
        // Every P3 location fires with its own 4x4 box (no two overlap) and a distinct score.
        let levels = level_specs(160, 128);
        let (mut cls, mut ltrb, mut ctr) = silent(&levels, 1);
        let n_p3 = levels[0].len();
        for i in 0..n_p3 {
            cls[i] = 1.0 + i as f32 * 0.01;
            ctr[i] = ON;
            ltrb[4 * i..4 * i + 4].copy_from_slice(&[2.0; 4]);
        }
        let cfg = DecodeConfig::default();
        let dets = decode(&levels, &cls, &ltrb, &ctr, 1, 160.0, 128.0, &cfg);
        assert_eq!(dets.len(), cfg.max_detections);
        assert!(dets.windows(2).all(|w| w[0].score > w[1].score));
        // The best is the last P3 location: row 15, col 19, at (156, 124).
        assert_eq!(dets[0].bbox, [154.0, 122.0, 4.0, 4.0]);

        // top_k_per_level bounds the candidates before NMS.
        let cfg = DecodeConfig { top_k_per_level: 7, ..cfg };
        assert_eq!(decode(&levels, &cls, &ltrb, &ctr, 1, 160.0, 128.0, &cfg).len(), 7);
    }

    #[test]
    fn boxes_are_clipped_to_the_image_and_dropped_when_empty() {
        let levels = level_specs(160, 128);
        let (mut cls, mut ltrb, mut ctr) = silent(&levels, 2);
        // Location 0 (4, 4), class 0: a box spilling over the top-left corner.
        cls[0] = ON;
        ctr[0] = ON;
        ltrb[..4].copy_from_slice(&[10.0, 10.0, 6.0, 6.0]);
        // Location 1 (12, 4), class 1: a box of zero width.
        cls[3] = ON;
        ctr[1] = ON;
        ltrb[4..8].copy_from_slice(&[0.0, 2.0, 0.0, 2.0]);
        let dets = decode(&levels, &cls, &ltrb, &ctr, 2, 160.0, 128.0, &DecodeConfig::default());
        assert_eq!(dets.len(), 1, "{dets:?}");
        assert_eq!(dets[0].bbox, [0.0, 0.0, 10.0, 10.0]);
        // Infinite distances clip to the whole image instead of turning into NaN.
        ltrb[..4].copy_from_slice(&[f32::INFINITY; 4]);
        let dets = decode(&levels, &cls, &ltrb, &ctr, 2, 160.0, 128.0, &DecodeConfig::default());
        assert_eq!(dets[0].bbox, [0.0, 0.0, 160.0, 128.0]);
    }

    #[test]
    fn overlapping_candidates_of_one_class_go_through_nms() {
        let levels = level_specs(160, 128);
        let (mut cls, mut ltrb, mut ctr) = silent(&levels, 1);
        // Locations 0 (4, 4) and 1 (12, 4) both predict nearly the same box; 1 scores higher.
        for (i, logit) in [(0, 2.0), (1, 3.0)] {
            cls[i] = logit;
            ctr[i] = ON;
        }
        ltrb[..4].copy_from_slice(&[4.0, 4.0, 16.0, 16.0]);
        ltrb[4..8].copy_from_slice(&[11.0, 4.0, 9.0, 16.0]);
        let dets = decode(&levels, &cls, &ltrb, &ctr, 1, 160.0, 128.0, &DecodeConfig::default());
        assert_eq!(dets.len(), 1, "{dets:?}");
        assert_eq!(dets[0].bbox, [1.0, 0.0, 20.0, 20.0]);
    }

    #[test]
    #[should_panic = "ctr_logits must hold 428 locations"]
    fn mismatched_lengths_panic() {
        let levels = level_specs(160, 128);
        let (cls, ltrb, _) = silent(&levels, 1);
        decode(&levels, &cls, &ltrb, &[0.0; 3], 1, 160.0, 128.0, &DecodeConfig::default());
    }
}
