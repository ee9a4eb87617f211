//! FCOS training targets for one image (Tian et al., "FCOS: Fully Convolutional One-Stage
//! Object Detection", ICCV 2019, Sec. 3.1 to 3.3, with the centre sampling of the later FCOS
//! paper, arXiv:2006.09214): which box each location of each FPN level regresses, its ltrb
//! distances, and its centre-ness target (Eq. 3).
//!
//! The rules are torchvision's `FCOS.compute_loss` and MMDetection's
//! `FCOSHead._get_target_single` with `center_sampling=True`: a location is a candidate for a
//! box when it lies strictly inside the box, strictly inside the box's centre region (the
//! square of half-side `radius * stride` around the box centre, clipped to the box, as
//! MMDetection), and the largest of its four distances falls in the level's regression range
//! `[min, max)`. Among several candidate boxes the smallest area wins, ties to the first given.

use super::decode::encode_box;
use super::levels::{LevelSpec, n_locations};

/// Centre-sampling radius in strides, as torchvision and MMDetection (`center_sample_radius`).
pub const CENTER_SAMPLING_RADIUS: f32 = 1.5;

/// Per-location training targets over all levels concatenated (level 0 first, row-major within a level).
#[derive(Debug, Clone, PartialEq)]
pub struct FcosTargets {
    /// Class index per location, or `None` for background.
    pub labels: Vec<Option<usize>>,
    /// Regression targets (left, top, right, bottom) distances in pixels from the location to the box
    /// sides; zeros for background.
    pub ltrb: Vec<[f32; 4]>,
    /// Centerness target sqrt(min(l,r)/max(l,r) * min(t,b)/max(t,b)); 0 for background.
    pub centerness: Vec<f32>,
    /// Number of foreground locations.
    pub n_positive: usize,
}

/// Whether every head trains on box `b` (`[x, y, w, h]`): w and h above 0, no NaN coordinate.
pub(super) fn trainable_box(b: [f32; 4]) -> bool {
    b[2] > 0.0 && b[3] > 0.0 && b.iter().all(|v| !v.is_nan())
}

/// Assigns each location of `levels` (locations ordered as in [`FcosTargets`]) to at most one
/// of `boxes` (`[x, y, w, h]` in pixels, class `classes[k]`), with a centre region of
/// `center_radius` strides ([`CENTER_SAMPLING_RADIUS`] as FCOS; `f32::INFINITY` turns centre
/// sampling off, leaving the whole box). Boxes with w or h <= 0, or a NaN coordinate, are
/// skipped. A box can end up with no location at all when no location of the level its size
/// asks for falls inside it, as in FCOS.
///
/// # Panics
/// When `boxes` and `classes` differ in length, or `center_radius` is not positive (caller bugs).
pub fn assign_targets(levels: &[LevelSpec], boxes: &[[f32; 4]], classes: &[usize], center_radius: f32) -> FcosTargets {
    assert_eq!(boxes.len(), classes.len(), "assign_targets: {} boxes but {} classes", boxes.len(), classes.len());
    assert!(center_radius > 0.0, "assign_targets: center_radius must be positive, got {center_radius}");
    let n = n_locations(levels);
    let mut targets =
        FcosTargets { labels: vec![None; n], ltrb: vec![[0.0; 4]; n], centerness: vec![0.0; n], n_positive: 0 };
    let valid: Vec<usize> = (0..boxes.len()).filter(|&k| trainable_box(boxes[k])).collect();

    let mut i = 0; // index of the current location over all levels
    for level in levels {
        let radius_px = center_radius * level.stride as f32;
        for row in 0..level.height {
            for col in 0..level.width {
                let (x, y) = level.location(row, col);
                // The smallest candidate box; `<` keeps the first one on equal areas.
                let mut best: Option<(usize, f32, [f32; 4])> = None;
                for &k in &valid {
                    let b = boxes[k];
                    let ltrb = encode_box(x, y, b);
                    let inside_box = ltrb.iter().all(|&d| d > 0.0);
                    let largest = ltrb.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let in_range = largest >= level.range.0 && largest < level.range.1;
                    if !(inside_box && in_range && in_center_region(x, y, b, radius_px)) {
                        continue;
                    }
                    let area = b[2] * b[3];
                    if best.is_none_or(|(_, best_area, _)| area < best_area) {
                        best = Some((k, area, ltrb));
                    }
                }
                if let Some((k, _, ltrb)) = best {
                    targets.labels[i] = Some(classes[k]);
                    targets.ltrb[i] = ltrb;
                    targets.centerness[i] = centerness(ltrb);
                    targets.n_positive += 1;
                }
                i += 1;
            }
        }
    }
    assert_eq!(i, n, "assign_targets: visited {i} locations, levels hold {n}");
    targets
}

/// Whether (x, y) lies strictly inside the centre region of box `b`: the square of half-side
/// `radius_px` around its centre, clipped to the box (MMDetection's `center_gts`).
fn in_center_region(x: f32, y: f32, b: [f32; 4], radius_px: f32) -> bool {
    let (cx, cy) = (b[0] + b[2] / 2.0, b[1] + b[3] / 2.0);
    let (x0, x1) = ((cx - radius_px).max(b[0]), (cx + radius_px).min(b[0] + b[2]));
    let (y0, y1) = ((cy - radius_px).max(b[1]), (cy + radius_px).min(b[1] + b[3]));
    x > x0 && x < x1 && y > y0 && y < y1
}

/// FCOS Eq. 3: sqrt(min(l,r)/max(l,r) * min(t,b)/max(t,b)), for a location inside the box (all
/// distances positive).
pub(super) fn centerness(ltrb: [f32; 4]) -> f32 {
    let [l, t, r, b] = ltrb;
    (l.min(r) / l.max(r) * (t.min(b) / t.max(b))).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::levels::level_specs;

    // The 160 x 128 image's levels (see levels.rs): P3 stride 8, 20 x 16, range [0, 10.24);
    // P4 stride 16, 10 x 8, [10.24, 20.48); P5 stride 32, 5 x 4, [20.48, 40.96); P6 stride 64,
    // 3 x 2, [40.96, 81.92); P7 stride 128, 2 x 1, [81.92, inf). Level offsets 0, 320, 400, 420, 426.
    const OFFSETS: [usize; 5] = [0, 320, 400, 420, 426];

    fn levels() -> Vec<LevelSpec> {
        level_specs(160, 128)
    }

    /// Index of location (row, col) on `level` in the concatenated order.
    fn index(level: usize, row: usize, col: usize) -> usize {
        OFFSETS[level] + row * levels()[level].width + col
    }

    /// The foreground locations as (index, class).
    fn positives(t: &FcosTargets) -> Vec<(usize, usize)> {
        t.labels.iter().enumerate().filter_map(|(i, l)| l.map(|c| (i, c))).collect()
    }

    fn assign(boxes: &[[f32; 4]], classes: &[usize]) -> FcosTargets {
        assign_targets(&levels(), boxes, classes, CENTER_SAMPLING_RADIUS)
    }

    #[test]
    fn a_small_box_lands_on_p3_at_the_four_locations_inside_it() {
        // x and y from 18 to 30. P3 locations inside: 20 and 28 on each axis (cols/rows 2, 3);
        // each sees distances 2 and 10, so max 10 < 10.24: P3. P4's location 24 sees max 6,
        // below P4's range.
        let t = assign(&[[18.0, 18.0, 12.0, 12.0]], &[2]);
        let want: Vec<_> = [(2, 2), (2, 3), (3, 2), (3, 3)].iter().map(|&(r, c)| (index(0, r, c), 2)).collect();
        assert_eq!(positives(&t), want);
        assert_eq!(t.n_positive, 4);
        // Location (20, 20): l = t = 2, r = b = 10; centre-ness sqrt(0.2 * 0.2).
        assert_eq!(t.ltrb[index(0, 2, 2)], [2.0, 2.0, 10.0, 10.0]);
        assert!((t.centerness[index(0, 2, 2)] - 0.2).abs() < 1e-6);
        assert_eq!(t.ltrb[index(0, 3, 3)], [10.0, 10.0, 2.0, 2.0]);
    }

    #[test]
    fn a_medium_box_lands_on_p4() {
        // x 48..72, y 32..56. Every P3 location inside sees a distance >= 12 (too big for P3);
        // P4's (56, 40), row 2 col 3, sees (8, 8, 16, 16): max 16 in [10.24, 20.48).
        // P5's x = 48 is on the left edge (l = 0): not inside.
        let t = assign(&[[48.0, 32.0, 24.0, 24.0]], &[0]);
        assert_eq!(positives(&t), [(index(1, 2, 3), 0)]);
        assert_eq!(t.ltrb[index(1, 2, 3)], [8.0, 8.0, 16.0, 16.0]);
        assert!((t.centerness[index(1, 2, 3)] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn a_large_box_lands_on_p5() {
        // x 40..80, y 40..72, centre (60, 56). P3's candidates in the centre region see max
        // distances of 20 or more, P4's (56, 56) and (72, 56) 24 and 32: above their ranges.
        // P5's (48, 48), row 1 col 1, sees (8, 8, 32, 24): max 32 in [20.48, 40.96).
        let t = assign(&[[40.0, 40.0, 40.0, 32.0]], &[1]);
        assert_eq!(positives(&t), [(index(2, 1, 1), 1)]);
        assert_eq!(t.ltrb[index(2, 1, 1)], [8.0, 8.0, 32.0, 24.0]);
    }

    #[test]
    fn centre_sampling_drops_locations_far_from_the_centre() {
        // x 0..160, y 0..128, centre (80, 64). P7's (64, 64) sees (64, 64, 96, 64): max 96 is in
        // P7's range and it is 16 px from the centre, inside 1.5 strides (192 px) but not inside
        // 0.1 strides (12.8 px).
        let b = [[0.0, 0.0, 160.0, 128.0]];
        let t = assign(&b, &[0]);
        assert_eq!(t.labels[index(4, 0, 0)], Some(0));
        let t = assign_targets(&levels(), &b, &[0], 0.1);
        assert_eq!(t.labels[index(4, 0, 0)], None);
    }

    #[test]
    fn overlapping_boxes_go_to_the_smallest() {
        // Both boxes are P3 candidates at (20, 20): the big one (x 12..30, 324 px²) sees
        // (8, 8, 10, 10), the small one (144 px²) sees (2, 2, 10, 10). The small one wins there
        // even though it comes second; the big one keeps P4's (24, 24), which sees (12, 12, 6, 6).
        let big = [12.0, 12.0, 18.0, 18.0];
        let small = [18.0, 18.0, 12.0, 12.0];
        let t = assign(&[big, small], &[0, 1]);
        assert_eq!(t.labels[index(0, 2, 2)], Some(1));
        assert_eq!(t.ltrb[index(0, 2, 2)], [2.0, 2.0, 10.0, 10.0]);
        assert_eq!(t.labels[index(1, 1, 1)], Some(0));
        assert_eq!(t.ltrb[index(1, 1, 1)], [12.0, 12.0, 6.0, 6.0]);
        assert_eq!(t.n_positive, 5);
    }

    #[test]
    fn equal_areas_go_to_the_first_box() {
        let b = [18.0, 18.0, 12.0, 12.0];
        let t = assign(&[b, b], &[3, 4]);
        assert_eq!(t.n_positive, 4);
        assert!(positives(&t).iter().all(|&(_, c)| c == 3));
    }

    #[test]
    fn centerness_is_one_at_the_centre_and_falls_toward_the_edge() {
        // x 44..68, y 28..52: P4's (56, 40) is the exact centre, 12 px from every side.
        let t = assign(&[[44.0, 28.0, 24.0, 24.0]], &[0]);
        assert_eq!(positives(&t), [(index(1, 2, 3), 0)]);
        assert_eq!(t.centerness[index(1, 2, 3)], 1.0);
        // Walking right from the centre of a 100 x 100 box toward its right side.
        let b = [0.0, 0.0, 100.0, 100.0];
        let along: Vec<f32> =
            [50.0, 60.0, 70.0, 80.0, 90.0, 99.0].iter().map(|&x| centerness(encode_box(x, 50.0, b))).collect();
        assert_eq!(along[0], 1.0);
        assert!(along.windows(2).all(|w| w[1] < w[0]), "{along:?}");
        assert!(along[5] < 0.15);
    }

    #[test]
    fn background_has_no_label_and_zero_targets() {
        let t = assign(&[[18.0, 18.0, 12.0, 12.0], [48.0, 32.0, 24.0, 24.0]], &[0, 1]);
        assert_eq!(t.labels.len(), 428);
        assert_eq!(t.ltrb.len(), 428);
        assert_eq!(t.centerness.len(), 428);
        assert_eq!(t.n_positive, 5);
        assert_eq!(t.labels.iter().filter(|l| l.is_some()).count(), t.n_positive);
        for i in (0..428).filter(|&i| t.labels[i].is_none()) {
            assert_eq!(t.ltrb[i], [0.0; 4]);
            assert_eq!(t.centerness[i], 0.0);
        }
        for i in (0..428).filter(|&i| t.labels[i].is_some()) {
            assert!(t.ltrb[i].iter().all(|&d| d > 0.0) && t.centerness[i] > 0.0);
        }
    }

    #[test]
    fn empty_and_degenerate_boxes_give_all_background() {
        let t = assign(&[], &[]);
        assert_eq!(t.n_positive, 0);
        assert!(t.labels.iter().all(Option::is_none));
        let t = assign(&[[18.0, 18.0, 0.0, 12.0], [18.0, 18.0, 12.0, -1.0], [f32::NAN, 18.0, 12.0, 12.0]], &[0, 0, 0]);
        assert_eq!(t.n_positive, 0);
    }

    #[test]
    #[should_panic = "2 boxes but 1 classes"]
    fn mismatched_classes_panic() {
        assign(&[[0.0, 0.0, 1.0, 1.0]; 2], &[0]);
    }
}
