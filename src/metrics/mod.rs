//! Detection metrics (Section IV-B5: the mAP of a set of images, and of one image for the
//! mAP matrix): IoU, VOC-style AP at IoU 0.5 (all-point interpolation over pycocotools'
//! matching), mAP over the classes with ground truth, and COCO's figures through `hotcoco`.
//! Plain `f64`, no tensors; checked against pycocotools on the fixtures in `tests/fixtures/map/`
//! (made by `tools/make_map_fixtures.py`).

pub mod ap;
pub mod benefit;
pub mod coco;
pub mod iou;
pub mod map;
pub mod report;

pub use ap::{Detection, GtBox, ImageBoxes};
pub use coco::{CocoFigures, CocoResult, EvalSet, GtFile, MapInputError, coco_figures};
pub use map::{IOU_50, IOU_50_95, ImageMetric, MapReport, image_map50, voc_map};

/// Every k-th item of `items`, k the smallest that leaves at most `max` (at least 1), the last
/// item always kept: a long curve thinned for a figure or a file.
pub fn thin<T: Clone>(items: &[T], max: usize) -> Vec<T> {
    let k = items.len().div_ceil(max.max(1)).max(1);
    let last = items.len().saturating_sub(1);
    items.iter().enumerate().filter(|&(i, _)| i % k == 0 || i == last).map(|(_, t)| t.clone()).collect()
}

/// The best value of `m` minus its mean (0 for an empty slice): how much a scenario's best view
/// beats its average view, the room a policy has.
pub fn best_minus_mean(m: &[f64]) -> f64 {
    if m.is_empty() {
        return 0.0;
    }
    m.iter().copied().fold(f64::MIN, f64::max) - m.iter().sum::<f64>() / m.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Fixture {
        gt: GtFile,
        detections: Vec<CocoResult>,
        reference: Reference,
    }

    #[derive(Deserialize)]
    struct Reference {
        coco: CocoRef,
        voc: VocRef,
    }

    #[derive(Deserialize)]
    struct CocoRef {
        map: f64,
        ap50: f64,
        ap50_per_class: std::collections::BTreeMap<String, f64>,
    }

    #[derive(Deserialize)]
    struct VocRef {
        map50: f64,
        ap50_per_class: std::collections::BTreeMap<String, f64>,
    }

    const FIXTURES: [&str; 7] =
        ["random_set", "empty_detections", "class_without_gt", "ties", "crowded", "single_image", "image_without_gt"];

    fn load(name: &str) -> Fixture {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/map/{name}.json"));
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
    }

    /// pycocotools writes -1 for "no ground truth".
    fn opt(v: f64) -> Option<f64> {
        (v >= 0.0).then_some(v)
    }

    fn close(a: f64, b: f64, what: &str) {
        assert!((a - b).abs() < 1e-6, "{what}: ours {a}, reference {b}");
    }

    #[test]
    fn voc_ap_matches_pycocotools_matches_with_all_point_interpolation() {
        for name in FIXTURES {
            let f = load(name);
            let set = EvalSet::new(&f.gt, &f.detections).unwrap();
            let r = voc_map(&set.images(), set.categories.len(), IOU_50);
            for (k, (id, _)) in set.categories.iter().enumerate() {
                let want = opt(f.reference.voc.ap50_per_class[&id.to_string()]);
                match (r.per_class[k], want) {
                    (Some(a), Some(b)) => close(a, b, &format!("{name} class {id}")),
                    (a, b) => assert_eq!(a, b, "{name} class {id}"),
                }
            }
            close(r.map, f.reference.voc.map50.max(0.0), &format!("{name} mAP@0.5"));
        }
    }

    #[test]
    fn coco_figures_match_pycocotools() {
        for name in FIXTURES {
            let f = load(name);
            let set = EvalSet::new(&f.gt, &f.detections).unwrap();
            let c = coco_figures(&set).unwrap();
            close(c.map, f.reference.coco.map, &format!("{name} COCO mAP"));
            close(c.ap50, f.reference.coco.ap50, &format!("{name} COCO AP50"));
            for (k, (id, _)) in set.categories.iter().enumerate() {
                let want = opt(f.reference.coco.ap50_per_class[&id.to_string()]);
                match (c.ap50_per_class[k], want) {
                    (Some(a), Some(b)) => close(a, b, &format!("{name} COCO AP50 class {id}")),
                    (a, b) => assert_eq!(a, b, "{name} COCO AP50 class {id}"),
                }
            }
        }
    }

    #[test]
    fn one_image_alone_is_the_same_function_on_one_image() {
        let f = load("single_image");
        let set = EvalSet::new(&f.gt, &f.detections).unwrap();
        let images = set.images();
        assert_eq!(images.len(), 1);
        close(image_map50(images[0], set.categories.len()), f.reference.voc.map50, "single image");
    }

    #[test]
    fn malformed_detections_are_named() {
        let f = load("ties");
        let bad = |edit: fn(&mut CocoResult)| {
            let mut d = f.detections.clone();
            edit(&mut d[2]);
            EvalSet::new(&f.gt, &d).unwrap_err().to_string()
        };
        assert!(bad(|d| d.image_id = 77).contains("detection 2: image_id 77"));
        assert!(bad(|d| d.category_id = 9).contains("detection 2: category_id 9"));
        assert!(bad(|d| d.bbox[2] = -1.0).contains("w >= 0"));
        assert!(bad(|d| d.score = f64::NAN).contains("detection 2: score NaN"));
    }
}
