//! Per-class average precision at one IoU threshold, VOC 2010+ style (all-point
//! interpolation, MMDetection's `eval_map` "area" mode), over detections matched exactly as
//! pycocotools' `COCOeval.evaluateImg` matches them: per image and class, detections in
//! descending score (stable), at most 100, each taking the best-overlapping ground truth not
//! yet taken; crowd regions absorb detections without counting. The only difference from
//! COCO's AP50 is then the interpolation (all points here, 101 recall points there).

use super::iou::{crowd_overlap, iou};

/// Detections kept per image and class, as pycocotools' `maxDets[-1]`.
pub const MAX_DETS_PER_IMAGE: usize = 100;

/// One ground-truth box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtBox {
    /// Class index (0-based).
    pub class: usize,
    /// `[x, y, w, h]` in pixels.
    pub bbox: [f64; 4],
    /// A crowd region (COCO `iscrowd`): never missed, absorbs detections.
    pub crowd: bool,
}

/// One detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Class index (0-based).
    pub class: usize,
    /// `[x, y, w, h]` in pixels.
    pub bbox: [f64; 4],
    /// Confidence; higher first.
    pub score: f64,
}

/// One image's ground truth and detections.
#[derive(Debug, Clone, Copy)]
pub struct ImageBoxes<'a> {
    /// Its ground truth.
    pub gt: &'a [GtBox],
    /// Its detections, in any order.
    pub dets: &'a [Detection],
}

/// A detection after matching: its score, and whether it found a box (`Some(true)`),
/// found nothing (`Some(false)`) or landed on a crowd region (`None`, not counted).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedDetection {
    /// Its score.
    pub score: f64,
    /// True positive, false positive, or ignored.
    pub hit: Option<bool>,
}

/// Matches one image's detections of `class` against its ground truth of `class` at
/// `iou_threshold`. Returns the detections in descending score order (at most
/// [`MAX_DETS_PER_IMAGE`]) and the number of ground-truth boxes that count (non-crowd).
pub fn match_image(image: ImageBoxes, class: usize, iou_threshold: f64) -> (Vec<MatchedDetection>, usize) {
    // Non-crowd boxes first, as pycocotools orders them (a stable sort keeps file order).
    let mut gt: Vec<&GtBox> = image.gt.iter().filter(|g| g.class == class).collect();
    gt.sort_by_key(|g| g.crowd);
    let mut dets: Vec<&Detection> = image.dets.iter().filter(|d| d.class == class).collect();
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    dets.truncate(MAX_DETS_PER_IMAGE);
    let n_counted = gt.iter().filter(|g| !g.crowd).count();
    let mut taken = vec![false; gt.len()];
    let mut out = Vec::with_capacity(dets.len());
    for d in dets {
        let mut best = iou_threshold.min(1.0 - 1e-10);
        let mut m: Option<usize> = None;
        for (j, g) in gt.iter().enumerate() {
            if taken[j] && !g.crowd {
                continue;
            }
            // Once a real box matched, crowd regions (sorted last) cannot take over.
            if m.is_some_and(|k| !gt[k].crowd) && g.crowd {
                break;
            }
            let overlap = if g.crowd { crowd_overlap(d.bbox, g.bbox) } else { iou(d.bbox, g.bbox) };
            if overlap < best {
                continue;
            }
            best = overlap;
            m = Some(j);
        }
        let hit = match m {
            None => Some(false),
            Some(j) if gt[j].crowd => None,
            Some(j) => {
                taken[j] = true;
                Some(true)
            }
        };
        out.push(MatchedDetection { score: d.score, hit });
    }
    (out, n_counted)
}

/// All-point average precision from detections in descending score order and the number of
/// ground-truth boxes; `None` when there is no ground truth.
pub fn average_precision(sorted: &[MatchedDetection], n_gt: usize) -> Option<f64> {
    if n_gt == 0 {
        return None;
    }
    let curve = pr_points(sorted, n_gt);
    let mut recall = Vec::with_capacity(curve.len() + 2);
    let mut precision = Vec::with_capacity(curve.len() + 2);
    recall.push(0.0);
    precision.push(0.0);
    for (r, p) in curve {
        recall.push(r);
        precision.push(p);
    }
    recall.push(1.0);
    precision.push(0.0);
    // The precision envelope, then the area under it where recall changes.
    for i in (0..precision.len() - 1).rev() {
        precision[i] = precision[i].max(precision[i + 1]);
    }
    let mut ap = 0.0;
    for i in 0..recall.len() - 1 {
        if recall[i + 1] != recall[i] {
            ap += (recall[i + 1] - recall[i]) * precision[i + 1];
        }
    }
    Some(ap)
}

/// `(recall, precision)` after each counted detection of `sorted` (descending score; crowd
/// hits skipped) against `n_gt` > 0 boxes, without an envelope.
fn pr_points(sorted: &[MatchedDetection], n_gt: usize) -> Vec<(f64, f64)> {
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut curve = Vec::with_capacity(sorted.len());
    for d in sorted {
        match d.hit {
            Some(true) => tp += 1,
            Some(false) => fp += 1,
            None => continue,
        }
        curve.push((tp as f64 / n_gt as f64, tp as f64 / (tp + fp) as f64));
    }
    curve
}

/// Every image's detections of `class` matched at `iou_threshold`, in descending score order
/// over the set (a stable sort: ties keep image order), and the boxes that count.
fn match_set(images: &[ImageBoxes], class: usize, iou_threshold: f64) -> (Vec<MatchedDetection>, usize) {
    let mut all = Vec::new();
    let mut n_gt = 0;
    for &img in images {
        let (matched, n) = match_image(img, class, iou_threshold);
        all.extend(matched);
        n_gt += n;
    }
    all.sort_by(|a, b| b.score.total_cmp(&a.score));
    (all, n_gt)
}

/// AP of `class` over a set of images at `iou_threshold`; `None` without ground truth.
/// Images are taken in the order given (pycocotools: ascending image id), which decides
/// ties in score across images.
pub fn class_ap(images: &[ImageBoxes], class: usize, iou_threshold: f64) -> Option<f64> {
    let (all, n_gt) = match_set(images, class, iou_threshold);
    average_precision(&all, n_gt)
}

/// The precision-recall curve of `class` over `images` at `iou_threshold`: `(recall,
/// precision)` after each counted detection, in descending score order (ties keep image
/// order), without the envelope AP integrates; `None` without ground truth.
pub fn class_pr_curve(images: &[ImageBoxes], class: usize, iou_threshold: f64) -> Option<Vec<(f64, f64)>> {
    let (all, n_gt) = match_set(images, class, iou_threshold);
    (n_gt > 0).then(|| pr_points(&all, n_gt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pr_curve_steps_through_the_detections_by_score() {
        // Two boxes; by score: a hit, a miss, a hit on the second box, then a duplicate (a miss).
        let gts = [gt(0.0), gt(100.0)];
        let dets = [det(0.0, 0.9), det(50.0, 0.8), det(100.0, 0.7), det(0.5, 0.6)];
        let images = [ImageBoxes { gt: &gts, dets: &dets }];
        let curve = class_pr_curve(&images, 0, 0.5).unwrap();
        let want = [(0.5, 1.0), (0.5, 0.5), (1.0, 2.0 / 3.0), (1.0, 0.5)];
        assert_eq!(curve.len(), want.len());
        for (got, want) in curve.iter().zip(want) {
            assert!((got.0 - want.0).abs() < 1e-12 && (got.1 - want.1).abs() < 1e-12, "{curve:?}");
        }
        assert_eq!(class_pr_curve(&[ImageBoxes { gt: &[], dets: &dets }], 0, 0.5), None);
    }

    fn gt(x: f64) -> GtBox {
        GtBox { class: 0, bbox: [x, 0.0, 10.0, 10.0], crowd: false }
    }

    fn det(x: f64, score: f64) -> Detection {
        Detection { class: 0, bbox: [x, 0.0, 10.0, 10.0], score }
    }

    #[test]
    fn perfect_detections_score_one_and_misses_cost_recall() {
        let g = [gt(0.0), gt(20.0)];
        let d = [det(0.0, 0.9), det(20.0, 0.8)];
        assert_eq!(class_ap(&[ImageBoxes { gt: &g, dets: &d }], 0, 0.5), Some(1.0));
        // One of two found: the curve stops at recall 0.5 with precision 1.
        assert_eq!(class_ap(&[ImageBoxes { gt: &g, dets: &d[..1] }], 0, 0.5), Some(0.5));
        // No ground truth: no AP, whatever the detections.
        assert_eq!(class_ap(&[ImageBoxes { gt: &[], dets: &d }], 0, 0.5), None);
    }

    #[test]
    fn a_false_positive_ranked_first_lowers_precision() {
        let g = [gt(0.0)];
        let d = [det(50.0, 0.9), det(0.0, 0.8)];
        // Precision at the hit is 1/2, recall 1: AP = 0.5.
        assert_eq!(class_ap(&[ImageBoxes { gt: &g, dets: &d }], 0, 0.5), Some(0.5));
    }

    #[test]
    fn a_box_is_matched_once_and_duplicates_are_false_positives() {
        let g = [gt(0.0)];
        let d = [det(0.0, 0.9), det(1.0, 0.8)];
        let (m, n) = match_image(ImageBoxes { gt: &g, dets: &d }, 0, 0.5);
        assert_eq!(n, 1);
        assert_eq!(m.iter().map(|x| x.hit).collect::<Vec<_>>(), [Some(true), Some(false)]);
    }

    #[test]
    fn iou_exactly_at_the_threshold_matches() {
        // Overlap 10x10 of union 10x10 + 10x... : shift by 10/3 gives IoU exactly 0.5.
        let g = [GtBox { class: 0, bbox: [0.0, 0.0, 30.0, 10.0], crowd: false }];
        let d = [Detection { class: 0, bbox: [10.0, 0.0, 30.0, 10.0], score: 1.0 }];
        assert!((iou(d[0].bbox, g[0].bbox) - 0.5).abs() < 1e-12);
        assert_eq!(class_ap(&[ImageBoxes { gt: &g, dets: &d }], 0, 0.5), Some(1.0));
    }

    #[test]
    fn crowd_regions_absorb_detections_without_counting() {
        let g = [GtBox { class: 0, bbox: [0.0, 0.0, 100.0, 100.0], crowd: true }, gt(200.0)];
        let d = [det(10.0, 0.9), det(200.0, 0.8)];
        let (m, n) = match_image(ImageBoxes { gt: &g, dets: &d }, 0, 0.5);
        assert_eq!(n, 1);
        assert_eq!(m.iter().map(|x| x.hit).collect::<Vec<_>>(), [None, Some(true)]);
        assert_eq!(class_ap(&[ImageBoxes { gt: &g, dets: &d }], 0, 0.5), Some(1.0));
    }

    #[test]
    fn other_classes_do_not_interfere() {
        let g = [gt(0.0)];
        let d = [Detection { class: 1, ..det(0.0, 0.9) }];
        assert_eq!(class_ap(&[ImageBoxes { gt: &g, dets: &d }], 0, 0.5), Some(0.0));
    }
}
