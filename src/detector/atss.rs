//! ATSS's label assignment (Zhang et al., "Bridging the Gap Between Anchor-based and
//! Anchor-free Detection via Adaptive Training Sample Selection", CVPR 2020, Algorithm 1), as
//! MMDetection's `ATSSAssigner` with `topk = 9`:
//!
//! 1. for each ground-truth box, on each level, the `k` anchors whose centres are closest to
//!    the box's centre are its candidates (`k` capped by the level's anchors);
//! 2. the box's IoU threshold is the mean plus the standard deviation (with Bessel's
//!    correction, as `torch.std`) of its candidates' IoUs;
//! 3. a candidate is positive when its IoU reaches the threshold and its centre lies inside
//!    the box (every distance to a side above 0.01 px, as MMDetection);
//! 4. an anchor positive for several boxes goes to the one it overlaps most (ties to the first).
//!
//! One square anchor per location ([`AnchorSpec::atss`]). The head is FCOS's (class logits,
//! box distances, centerness; [`super::head::FcosHead`]) and so are the regression and
//! centerness targets, measured from the anchor's centre: the point form of ATSS the paper
//! evaluates on FCOS (its Table 3) and its official code offers (`REGRESSION_TYPE: POINT`).
//! MMDetection's `ATSSHead` instead regresses `DeltaXYWH` offsets of the anchor box; the
//! assignment, the losses (focal, GIoU weighted by the centerness targets, centerness BCE)
//! and the centerness targets are the same.

use super::anchors::{AnchorSpec, iou};
use super::decode::encode_box;
use super::levels::{LevelSpec, n_locations};
use super::targets::{FcosTargets, centerness, trainable_box};

/// Candidates per level and box: ATSS's `k` (MMDetection's `topk`).
pub const ATSS_TOP_K: usize = 9;

/// A centre counts as inside a box when each of its four distances to the sides is above this
/// (pixels), as MMDetection's `ATSSAssigner`.
const INSIDE_EPS: f32 = 0.01;

/// Assigns each location of `levels` to at most one of `boxes` (`[x, y, w, h]` pixels, class
/// `classes[k]`) by ATSS, with anchors of `size_scale` ([`super::anchors::size_scale`]) and
/// `top_k` candidates per level. Boxes with w or h <= 0 or a NaN coordinate are skipped.
///
/// # Panics
/// When `boxes` and `classes` differ in length or `top_k` is 0 (caller bugs).
pub fn assign_atss(
    levels: &[LevelSpec],
    boxes: &[[f32; 4]],
    classes: &[usize],
    size_scale: f32,
    top_k: usize,
) -> FcosTargets {
    assert_eq!(boxes.len(), classes.len(), "assign_atss: {} boxes but {} classes", boxes.len(), classes.len());
    assert!(top_k > 0, "assign_atss: top_k must be at least 1");
    let n = n_locations(levels);
    let anchors = AnchorSpec::atss().anchors(levels, size_scale).boxes;
    let centre = |b: [f32; 4]| (b[0] + b[2] / 2.0, b[1] + b[3] / 2.0);
    // Per location, the box it is positive for and the IoU it has with it.
    let mut best: Vec<Option<(usize, f32)>> = vec![None; n];
    for (k, &b) in boxes.iter().enumerate() {
        if !trainable_box(b) {
            continue;
        }
        let (gx, gy) = centre(b);
        let mut candidates = Vec::new();
        let mut offset = 0;
        for level in levels {
            let mut by_distance: Vec<(f32, usize)> = (offset..offset + level.len())
                .map(|i| {
                    let (ax, ay) = centre(anchors[i]);
                    ((ax - gx).powi(2) + (ay - gy).powi(2), i)
                })
                .collect();
            // Stable: equal distances keep location order.
            by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
            candidates.extend(by_distance.iter().take(top_k).map(|&(_, i)| i));
            offset += level.len();
        }
        let ious: Vec<f32> = candidates.iter().map(|&i| iou(anchors[i], b)).collect();
        let threshold = mean_plus_std(&ious);
        for (&i, &v) in candidates.iter().zip(&ious) {
            let (ax, ay) = centre(anchors[i]);
            let inside = encode_box(ax, ay, b).iter().all(|&d| d > INSIDE_EPS);
            if v >= threshold && inside && best[i].is_none_or(|(_, held)| v > held) {
                best[i] = Some((k, v));
            }
        }
    }
    let mut targets =
        FcosTargets { labels: vec![None; n], ltrb: vec![[0.0; 4]; n], centerness: vec![0.0; n], n_positive: 0 };
    for (i, assigned) in best.iter().enumerate() {
        if let Some((k, _)) = *assigned {
            let (ax, ay) = centre(anchors[i]);
            let ltrb = encode_box(ax, ay, boxes[k]);
            targets.labels[i] = Some(classes[k]);
            targets.ltrb[i] = ltrb;
            targets.centerness[i] = centerness(ltrb);
            targets.n_positive += 1;
        }
    }
    targets
}

/// Mean plus the sample standard deviation (n - 1; 0 for a single value).
fn mean_plus_std(v: &[f32]) -> f32 {
    let n = v.len() as f32;
    let mean = v.iter().sum::<f32>() / n;
    let var = if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / (n - 1.0) } else { 0.0 };
    mean + var.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::anchors::size_scale;
    use crate::detector::levels::level_specs;

    fn levels() -> Vec<LevelSpec> {
        level_specs(160, 128)
    }

    fn positives(t: &FcosTargets) -> Vec<(usize, usize)> {
        t.labels.iter().enumerate().filter_map(|(i, l)| l.map(|c| (i, c))).collect()
    }

    /// The ATSS rule written out the slow way for one box: every location's IoU, the k nearest
    /// per level by brute force, the threshold, the inside test.
    fn brute_force(levels: &[LevelSpec], b: [f32; 4], s: f32, k: usize) -> Vec<usize> {
        let anchors = AnchorSpec::atss().anchors(levels, s).boxes;
        let (gx, gy) = (b[0] + b[2] / 2.0, b[1] + b[3] / 2.0);
        let mut cands = Vec::new();
        let mut offset = 0;
        for l in levels {
            let mut idx: Vec<usize> = (offset..offset + l.len()).collect();
            let d = |i: usize| {
                let a = anchors[i];
                (a[0] + a[2] / 2.0 - gx).powi(2) + (a[1] + a[3] / 2.0 - gy).powi(2)
            };
            idx.sort_by(|&a, &b| d(a).total_cmp(&d(b)));
            cands.extend(idx.into_iter().take(k));
            offset += l.len();
        }
        let ious: Vec<f64> = cands.iter().map(|&i| iou(anchors[i], b) as f64).collect();
        let m = ious.iter().sum::<f64>() / ious.len() as f64;
        let sd = (ious.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (ious.len() - 1) as f64).sqrt();
        let mut pos: Vec<usize> = cands
            .iter()
            .zip(&ious)
            .filter(|&(&i, &v)| {
                let a = anchors[i];
                let (cx, cy) = (a[0] + a[2] / 2.0, a[1] + a[3] / 2.0);
                v >= m + sd - 1e-6
                    && cx - b[0] > 0.01
                    && cy - b[1] > 0.01
                    && b[0] + b[2] - cx > 0.01
                    && b[1] + b[3] - cy > 0.01
            })
            .map(|(&i, _)| i)
            .collect();
        pos.sort_unstable();
        pos
    }

    #[test]
    fn one_box_gets_the_candidates_above_mean_plus_std_that_hold_their_centre_inside() {
        let s = size_scale(160, 128, 2.0);
        for b in [[18.0, 18.0, 12.0, 12.0], [40.0, 30.0, 30.0, 22.0], [10.0, 5.0, 90.0, 70.0], [98.0, 60.0, 8.0, 20.0]]
        {
            let t = assign_atss(&levels(), &[b], &[1], s, ATSS_TOP_K);
            let got: Vec<usize> = positives(&t).iter().map(|p| p.0).collect();
            let want = brute_force(&levels(), b, s, ATSS_TOP_K);
            assert_eq!(got, want, "box {b:?}");
            assert!(!got.is_empty(), "box {b:?} has no positive");
            assert_eq!(t.n_positive, got.len());
            for &i in &got {
                assert!(t.ltrb[i].iter().all(|&d| d > 0.01) && t.centerness[i] > 0.0);
            }
        }
    }

    #[test]
    fn a_box_between_the_locations_gets_no_positive() {
        // x from 100 to 108: P3's locations 100 and 108 lie on its sides, not inside; the
        // coarser levels' candidates overlap it too little. ATSS leaves such a box unassigned.
        let s = size_scale(160, 128, 2.0);
        let b = [100.0, 60.0, 8.0, 20.0];
        assert_eq!(assign_atss(&levels(), &[b], &[0], s, ATSS_TOP_K).n_positive, 0);
        assert!(brute_force(&levels(), b, s, ATSS_TOP_K).is_empty());
    }

    #[test]
    fn a_small_box_lands_on_fine_levels_and_a_large_one_on_coarse_ones() {
        let s = size_scale(160, 128, 2.0);
        let level_of = |t: &FcosTargets| -> Vec<usize> {
            let offsets = [0, 320, 400, 420, 426, 428];
            positives(t).iter().map(|&(i, _)| offsets.iter().rposition(|&o| o <= i).unwrap()).collect()
        };
        // 20 px anchors at P3, 41 at P4, 82 at P5.
        let small = assign_atss(&levels(), &[[30.0, 30.0, 20.0, 20.0]], &[0], s, ATSS_TOP_K);
        assert!(level_of(&small).iter().all(|&l| l == 0), "{:?}", level_of(&small));
        let large = assign_atss(&levels(), &[[20.0, 10.0, 90.0, 90.0]], &[0], s, ATSS_TOP_K);
        assert!(level_of(&large).iter().all(|&l| l >= 2), "{:?}", level_of(&large));
    }

    #[test]
    fn a_location_positive_for_two_boxes_goes_to_the_one_it_overlaps_most() {
        let s = size_scale(160, 128, 2.0);
        let a = [30.0, 30.0, 20.0, 20.0];
        let b = [28.0, 28.0, 26.0, 26.0];
        let ta = assign_atss(&levels(), &[a], &[0], s, ATSS_TOP_K);
        let tb = assign_atss(&levels(), &[b], &[1], s, ATSS_TOP_K);
        let both = assign_atss(&levels(), &[a, b], &[0, 1], s, ATSS_TOP_K);
        let anchors = AnchorSpec::atss().anchors(&levels(), s).boxes;
        let mut shared = 0;
        assert_eq!(anchors.len(), 428);
        for (i, &anchor) in anchors.iter().enumerate() {
            match (ta.labels[i], tb.labels[i]) {
                (Some(_), Some(_)) => {
                    shared += 1;
                    let want = if iou(anchor, b) > iou(anchor, a) { 1 } else { 0 };
                    assert_eq!(both.labels[i], Some(want));
                }
                (Some(c), None) | (None, Some(c)) => assert_eq!(both.labels[i], Some(c)),
                (None, None) => assert_eq!(both.labels[i], None),
            }
        }
        assert!(shared > 0, "the test needs a location both boxes claim");
    }

    #[test]
    fn empty_and_degenerate_boxes_give_all_background() {
        let s = size_scale(160, 128, 2.0);
        assert_eq!(assign_atss(&levels(), &[], &[], s, ATSS_TOP_K).n_positive, 0);
        let t = assign_atss(&levels(), &[[10.0, 10.0, 0.0, 5.0], [f32::NAN, 1.0, 2.0, 2.0]], &[0, 0], s, ATSS_TOP_K);
        assert_eq!(t.n_positive, 0);
    }

    #[test]
    fn mean_plus_std_uses_bessels_correction() {
        // Mean 2, sample variance ((1)^2 + 0 + 1^2) / 2 = 1.
        assert!((mean_plus_std(&[1.0, 2.0, 3.0]) - 3.0).abs() < 1e-6);
        assert_eq!(mean_plus_std(&[0.4]), 0.4);
    }
}
