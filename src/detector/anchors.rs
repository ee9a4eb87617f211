//! Anchor boxes on the FPN levels, for the anchor-based heads (RetinaNet and ATSS), laid out as
//! MMDetection's `AnchorGenerator` lays them: per location of each level (level 0 first,
//! row-major, as [`super::levels`] orders locations), `ratios.len() x scales.len()` anchors
//! centred on the location, ratio-major (MMDetection's order: the scales of the first ratio,
//! then those of the next).
//!
//! An anchor of base size `s`, scale `k` and aspect ratio `r` (height over width) is
//! `s k / sqrt(r)` wide and `s k sqrt(r)` high: its area does not depend on `r`.
//! MMDetection's base size is `octave_base_scale x stride` pixels on an 800-pixel image; ours
//! multiplies it by [`size_scale`], the factor the FCOS regression ranges are scaled by
//! (the shorter image side over 800, times `detector.regression_range_scale`), so that every
//! head sends a box of a given size to the same level.

use super::decode::clip_corners;
use super::levels::LevelSpec;
use super::targets::trainable_box;

/// The anchors of one head: their size rule and the boxes over all levels.
#[derive(Debug, Clone, PartialEq)]
pub struct Anchors {
    /// Anchors per location.
    pub per_location: usize,
    /// `[x, y, w, h]` in pixels, `per_location` consecutive anchors per location.
    pub boxes: Vec<[f32; 4]>,
    /// The level of each anchor (index into the levels).
    pub level: Vec<usize>,
}

/// How one head lays out its anchors.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorSpec {
    /// MMDetection's `octave_base_scale`: the base size is this many strides (before [`size_scale`]).
    pub octave_base_scale: f32,
    /// Scales per octave: `2^(i / n)` for `i` in `0..n`.
    pub scales_per_octave: usize,
    /// Aspect ratios (height / width).
    pub ratios: Vec<f32>,
}

impl AnchorSpec {
    /// RetinaNet's (Lin et al. 2017; MMDetection's `retinanet_r50_fpn`): base 4 strides, 3
    /// scales per octave, ratios 0.5, 1, 2: 9 anchors per location.
    pub fn retinanet() -> Self {
        Self { octave_base_scale: 4.0, scales_per_octave: 3, ratios: vec![0.5, 1.0, 2.0] }
    }

    /// Faster R-CNN's RPN (MMDetection's `faster-rcnn_r50_fpn`: scale 8 on P2 to P6, strides 4
    /// to 64, ratios 0.5, 1, 2): 3 anchors per location. Our FPN starts at P3 (stride 8), so the
    /// same sizes (32 to 512 pixels on an 800-pixel image, before [`size_scale`]) are 4 of our
    /// strides: each of our levels holds the anchors MMDetection puts one level finer.
    pub fn rpn() -> Self {
        Self { octave_base_scale: 4.0, scales_per_octave: 1, ratios: vec![0.5, 1.0, 2.0] }
    }

    /// ATSS's (Zhang et al. 2020; MMDetection's `atss_r50_fpn`): one square anchor of 8 strides.
    pub fn atss() -> Self {
        Self { octave_base_scale: 8.0, scales_per_octave: 1, ratios: vec![1.0] }
    }

    /// Anchors per location.
    pub fn per_location(&self) -> usize {
        self.ratios.len() * self.scales_per_octave
    }

    /// The anchors of `levels` for an image whose sizes are scaled by `size_scale` against
    /// MMDetection's 800-pixel setting.
    pub fn anchors(&self, levels: &[LevelSpec], size_scale: f32) -> Anchors {
        let mut boxes = Vec::new();
        let mut level = Vec::new();
        for (l, spec) in levels.iter().enumerate() {
            let base = self.octave_base_scale * spec.stride as f32 * size_scale;
            for row in 0..spec.height {
                for col in 0..spec.width {
                    let (cx, cy) = spec.location(row, col);
                    for &r in &self.ratios {
                        for i in 0..self.scales_per_octave {
                            let s = base * 2f32.powf(i as f32 / self.scales_per_octave as f32);
                            let (w, h) = (s / r.sqrt(), s * r.sqrt());
                            boxes.push([cx - w / 2.0, cy - h / 2.0, w, h]);
                            level.push(l);
                        }
                    }
                }
            }
        }
        Anchors { per_location: self.per_location(), boxes, level }
    }
}

/// The factor that scales MMDetection's sizes (anchors, regression ranges, all set for an
/// 800-pixel shorter side) to a `width` x `height` image: the shorter side over 800, times
/// `range_scale` (`detector.regression_range_scale`).
pub fn size_scale(width: usize, height: usize, range_scale: f32) -> f32 {
    width.min(height) as f32 / 800.0 * range_scale
}

/// IoU of two `[x, y, w, h]` boxes (0 when either is empty).
pub fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    crate::metrics::iou::iou(a.map(f64::from), b.map(f64::from)) as f32
}

/// The thresholds of MMDetection's `MaxIoUAssigner`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IouThresholds {
    /// A candidate whose best IoU is at least this is positive for that box (`pos_iou_thr`).
    pub positive: f32,
    /// Below this it is background; in between, ignored (`neg_iou_thr`).
    pub negative: f32,
    /// Low-quality matches (`match_low_quality`): each box also takes the candidates of its
    /// highest IoU, when that IoU is above 0 and at least this (`min_pos_iou`). `None`: off.
    pub low_quality: Option<f32>,
}

/// What [`max_iou_assign`] makes of a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Assigned {
    /// Below the negative threshold for every box (or no box).
    Background,
    /// Between the thresholds: no loss.
    Ignored,
    /// Positive for this box (an index into the boxes).
    Box(usize),
}

/// MMDetection's `MaxIoUAssigner` with `gt_max_assign_all`: each candidate (`[x, y, w, h]`)
/// goes to the box it overlaps most (ties to the first box), positive at or above
/// `t.positive`, ignored from `t.negative`, background below; then, with low-quality matches
/// on, each box takes every candidate of its highest IoU (later boxes override). Boxes with
/// w or h <= 0 or a NaN coordinate are skipped.
pub fn max_iou_assign(candidates: &[[f32; 4]], boxes: &[[f32; 4]], t: IouThresholds) -> Vec<Assigned> {
    let n = candidates.len();
    let valid: Vec<usize> = (0..boxes.len()).filter(|&k| trainable_box(boxes[k])).collect();
    // Per candidate its best box and IoU (ties to the first box); per box its best IoU.
    let mut best: Vec<Option<(usize, f32)>> = vec![None; n];
    let mut box_best = vec![0.0f32; boxes.len()];
    let overlaps: Vec<Vec<f32>> =
        valid.iter().map(|&k| candidates.iter().map(|&a| iou(a, boxes[k])).collect()).collect();
    for (v, &k) in valid.iter().enumerate() {
        for (i, &o) in overlaps[v].iter().enumerate() {
            if best[i].is_none_or(|(_, held)| o > held) {
                best[i] = Some((k, o));
            }
            box_best[k] = box_best[k].max(o);
        }
    }
    let mut out: Vec<Assigned> = best
        .iter()
        .map(|b| match *b {
            Some((k, o)) if o >= t.positive => Assigned::Box(k),
            Some((_, o)) if o >= t.negative => Assigned::Ignored,
            _ => Assigned::Background,
        })
        .collect();
    if let Some(min) = t.low_quality {
        for (v, &k) in valid.iter().enumerate() {
            if box_best[k] > 0.0 && box_best[k] >= min {
                for (i, &o) in overlaps[v].iter().enumerate() {
                    if o == box_best[k] {
                        out[i] = Assigned::Box(k);
                    }
                }
            }
        }
    }
    out
}

/// What one candidate of IoU `o` with box `k` (the only box) is by the thresholds alone, before
/// low-quality matches: the statement tests check [`max_iou_assign`] against.
#[cfg(test)]
pub(crate) fn iou_band(o: f32, t: IouThresholds, k: usize) -> Assigned {
    if o >= t.positive {
        Assigned::Box(k)
    } else if o >= t.negative {
        Assigned::Ignored
    } else {
        Assigned::Background
    }
}

/// MMDetection's `DeltaXYWHBBoxCoder.encode` with means 0 and standard deviations `stds`: the
/// deltas `(dx, dy, dw, dh)` that move `anchor` onto `target` (both `[x, y, w, h]`):
/// `dx = (gx - ax) / aw`, `dw = ln(gw / aw)`, each divided by its standard deviation.
pub fn encode_deltas(anchor: [f32; 4], target: [f32; 4], stds: [f32; 4]) -> [f32; 4] {
    let (ax, ay) = (anchor[0] + anchor[2] / 2.0, anchor[1] + anchor[3] / 2.0);
    let (gx, gy) = (target[0] + target[2] / 2.0, target[1] + target[3] / 2.0);
    [
        (gx - ax) / anchor[2] / stds[0],
        (gy - ay) / anchor[3] / stds[1],
        (target[2] / anchor[2]).ln() / stds[2],
        (target[3] / anchor[3]).ln() / stds[3],
    ]
}

/// The largest |dw| and |dh| decoding accepts (MMDetection's `wh_ratio_clip` of 16 / 1000:
/// a box at most about 83 times its anchor).
pub const MAX_LOG_RATIO: f32 = 4.135_166_6;

/// [`decode_deltas`] clipped to a `image_w x image_h` image (`[x, y, w, h]`); `None` when
/// nothing is left or a coordinate is NaN.
pub(super) fn decode_clipped(
    anchor: [f32; 4],
    deltas: [f32; 4],
    stds: [f32; 4],
    image_w: f32,
    image_h: f32,
) -> Option<[f32; 4]> {
    let b = decode_deltas(anchor, deltas, stds);
    clip_corners([b[0], b[1], b[0] + b[2], b[1] + b[3]], image_w, image_h)
}

/// Inverse of [`encode_deltas`]: the `[x, y, w, h]` box the deltas make of `anchor`, with
/// `dw` and `dh` clamped to [`MAX_LOG_RATIO`] as MMDetection clamps them.
pub fn decode_deltas(anchor: [f32; 4], deltas: [f32; 4], stds: [f32; 4]) -> [f32; 4] {
    let (ax, ay) = (anchor[0] + anchor[2] / 2.0, anchor[1] + anchor[3] / 2.0);
    let d = [deltas[0] * stds[0], deltas[1] * stds[1], deltas[2] * stds[2], deltas[3] * stds[3]];
    let (dw, dh) = (d[2].clamp(-MAX_LOG_RATIO, MAX_LOG_RATIO), d[3].clamp(-MAX_LOG_RATIO, MAX_LOG_RATIO));
    let (w, h) = (anchor[2] * dw.exp(), anchor[3] * dh.exp());
    let (cx, cy) = (ax + d[0] * anchor[2], ay + d[1] * anchor[3]);
    [cx - w / 2.0, cy - h / 2.0, w, h]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::levels::level_specs;

    #[test]
    fn nine_anchors_per_location_of_equal_area_per_scale_ratio_major() {
        let levels = level_specs(160, 128);
        let a = AnchorSpec::retinanet().anchors(&levels, 1.0);
        assert_eq!(a.per_location, 9);
        assert_eq!(a.boxes.len(), 9 * (320 + 80 + 20 + 6 + 2));
        // The first location (4, 4) of P3: base 4 x 8 = 32 px.
        let first = &a.boxes[..9];
        for b in first {
            assert!((b[0] + b[2] / 2.0 - 4.0).abs() < 1e-4 && (b[1] + b[3] / 2.0 - 4.0).abs() < 1e-4);
        }
        // Ratio 0.5, scale 1: 32 / sqrt(0.5) wide, 32 sqrt(0.5) high, area 32^2.
        assert!((first[0][2] - 32.0 / 0.5f32.sqrt()).abs() < 1e-3);
        assert!((first[0][2] * first[0][3] - 1024.0).abs() < 1e-2);
        // Ratio 1, scales 1, 2^(1/3), 2^(2/3): squares.
        for (i, k) in [(3, 1.0f32), (4, 2f32.powf(1.0 / 3.0)), (5, 2f32.powf(2.0 / 3.0))] {
            assert!((first[i][2] - 32.0 * k).abs() < 1e-3 && (first[i][3] - 32.0 * k).abs() < 1e-3);
        }
        // The first anchor of P4 is 64 px at (8, 8).
        let p4 = 9 * 320;
        assert_eq!(a.level[p4 - 1], 0);
        assert_eq!(a.level[p4], 1);
        let b = a.boxes[p4 + 3];
        assert!((b[2] - 64.0).abs() < 1e-3 && (b[0] + b[2] / 2.0 - 8.0).abs() < 1e-4);
    }

    #[test]
    fn atss_has_one_square_anchor_of_eight_strides_scaled_to_the_image() {
        let levels = level_specs(160, 128);
        let s = size_scale(160, 128, 2.0);
        assert!((s - 0.32).abs() < 1e-6);
        let a = AnchorSpec::atss().anchors(&levels, s);
        assert_eq!(a.per_location, 1);
        assert_eq!(a.boxes.len(), 428);
        assert!((a.boxes[0][2] - 8.0 * 8.0 * 0.32).abs() < 1e-4);
        assert!((a.boxes[320][2] - 8.0 * 16.0 * 0.32).abs() < 1e-4);
    }

    #[test]
    fn deltas_round_trip_and_are_zero_for_the_anchor_itself() {
        let anchor = [10.0, 20.0, 30.0, 15.0];
        let target = [14.0, 18.0, 40.0, 12.0];
        for stds in [[1.0; 4], [0.1, 0.1, 0.2, 0.2]] {
            assert_eq!(encode_deltas(anchor, anchor, stds), [0.0; 4]);
            let back = decode_deltas(anchor, encode_deltas(anchor, target, stds), stds);
            for i in 0..4 {
                assert!((back[i] - target[i]).abs() < 1e-4, "{back:?} vs {target:?}");
            }
        }
        // dx is the centre shift in anchor widths: the target's centre is 34 against 25.
        let d = encode_deltas(anchor, target, [1.0; 4]);
        assert!((d[0] - 9.0 / 30.0).abs() < 1e-6);
        assert!((d[2] - (40.0f32 / 30.0).ln()).abs() < 1e-6);
    }

    #[test]
    fn huge_deltas_are_clamped_not_infinite() {
        let b = decode_deltas([0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 1e4, -1e4], [1.0; 4]);
        assert!(b.iter().all(|v| v.is_finite()));
        assert!((b[2] - 10.0 * MAX_LOG_RATIO.exp()).abs() < 1e-2);
        assert!((b[3] - 10.0 * (-MAX_LOG_RATIO).exp()).abs() < 1e-4);
    }

    #[test]
    fn low_quality_matches_give_a_box_its_best_candidate_only_above_their_floor() {
        let candidates = [[4.0, 0.0, 10.0, 10.0], [50.0, 50.0, 5.0, 5.0]];
        let boxes = [[0.0, 0.0, 10.0, 10.0]];
        assert!((iou(candidates[0], boxes[0]) - 6.0 / 14.0).abs() < 1e-6);
        let with = |low_quality| {
            max_iou_assign(&candidates, &boxes, IouThresholds { positive: 0.5, negative: 0.5, low_quality })
        };
        assert_eq!(with(None), [Assigned::Background; 2]);
        assert_eq!(with(Some(0.3)), [Assigned::Box(0), Assigned::Background]);
        assert_eq!(with(Some(0.5)), [Assigned::Background; 2]);
        // Between the thresholds: ignored.
        let t = IouThresholds { positive: 0.7, negative: 0.3, low_quality: None };
        assert_eq!(max_iou_assign(&candidates, &boxes, t), [Assigned::Ignored, Assigned::Background]);
    }

    #[test]
    fn iou_of_boxes() {
        assert_eq!(iou([0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 10.0, 10.0]), 1.0);
        assert!((iou([0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 10.0, 10.0]) - 50.0 / 150.0).abs() < 1e-6);
        assert_eq!(iou([0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 10.0, 10.0]), 0.0);
    }
}
