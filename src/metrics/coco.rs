//! COCO-style ground truth and detections (the results format pycocotools' `loadRes` takes),
//! checked on the way in, and the COCO figures (mAP@[.5:.95], AP50, per-class AP50 with
//! 101-point interpolation) computed by the `hotcoco` crate, which reproduces pycocotools.

use super::ap::{Detection, GtBox, ImageBoxes};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Ground truth as any COCO file holds it; keys `aod map` does not use are allowed.
#[derive(Debug, Clone, Deserialize)]
pub struct GtFile {
    /// Images (only their ids are used).
    pub images: Vec<GtImage>,
    /// Ground-truth boxes.
    pub annotations: Vec<GtAnnotation>,
    /// Classes.
    pub categories: Vec<GtCategory>,
}

/// An image of a ground-truth file.
#[derive(Debug, Clone, Deserialize)]
pub struct GtImage {
    /// Image id.
    pub id: u64,
    /// Width in pixels (optional).
    #[serde(default)]
    pub width: u32,
    /// Height in pixels (optional).
    #[serde(default)]
    pub height: u32,
}

/// A ground-truth box.
#[derive(Debug, Clone, Deserialize)]
pub struct GtAnnotation {
    /// Image id.
    pub image_id: u64,
    /// Category id.
    pub category_id: u64,
    /// `[x, y, w, h]` in pixels.
    pub bbox: [f64; 4],
    /// COCO's area (used for COCO's size ranges); `w * h` when absent.
    #[serde(default)]
    pub area: Option<f64>,
    /// COCO's crowd flag.
    #[serde(default)]
    pub iscrowd: u8,
}

/// A category.
#[derive(Debug, Clone, Deserialize)]
pub struct GtCategory {
    /// Category id.
    pub id: u64,
    /// Name.
    pub name: String,
}

/// One detection in the COCO results format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CocoResult {
    /// Image id, as in the ground truth.
    pub image_id: u64,
    /// Category id, as in the ground truth.
    pub category_id: u64,
    /// `[x, y, w, h]` in pixels.
    pub bbox: [f64; 4],
    /// Confidence.
    pub score: f64,
}

/// Why ground truth or detections cannot be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapInputError {
    /// Two images or categories share an id.
    #[error("ground truth: {kind} id {id} appears twice")]
    DuplicateId {
        /// `image` or `category`.
        kind: &'static str,
        /// The id.
        id: u64,
    },
    /// A box or detection names an image the ground truth does not have.
    #[error("{what} {index}: image_id {id} is not an image of the ground truth")]
    UnknownImage {
        /// `annotation` or `detection`.
        what: &'static str,
        /// Position in its list.
        index: usize,
        /// The id.
        id: u64,
    },
    /// A box or detection names a category the ground truth does not have.
    #[error("{what} {index}: category_id {id} is not a category of the ground truth (known: {known})")]
    UnknownCategory {
        /// `annotation` or `detection`.
        what: &'static str,
        /// Position in its list.
        index: usize,
        /// The id.
        id: u64,
        /// The known ids.
        known: String,
    },
    /// A box with a negative size or a non-finite value.
    #[error("{what} {index}: bbox {bbox:?} must be finite with w >= 0 and h >= 0 ([x, y, w, h] in pixels)")]
    BadBox {
        /// `annotation` or `detection`.
        what: &'static str,
        /// Position in its list.
        index: usize,
        /// The box.
        bbox: [f64; 4],
    },
    /// A detection score that is NaN or infinite.
    #[error("detection {index}: score {score} is not a finite number")]
    BadScore {
        /// Position in the list.
        index: usize,
        /// The score.
        score: f64,
    },
}

/// Ground truth and detections, checked, grouped by image in ascending id order (the order
/// pycocotools evaluates in) with classes as indices into `categories`.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalSet {
    /// Image ids, ascending.
    pub image_ids: Vec<u64>,
    /// Image sizes (width, height), as given (0 when unknown).
    pub image_sizes: Vec<(u32, u32)>,
    /// (category id, name), in the ground truth's order.
    pub categories: Vec<(u64, String)>,
    /// Ground truth per image.
    pub gt: Vec<Vec<GtBox>>,
    /// COCO areas of the ground truth, parallel to `gt`.
    pub gt_areas: Vec<Vec<f64>>,
    /// Detections per image, in file order.
    pub dets: Vec<Vec<Detection>>,
}

fn finite_box(b: [f64; 4]) -> bool {
    b.iter().all(|v| v.is_finite()) && b[2] >= 0.0 && b[3] >= 0.0
}

impl EvalSet {
    /// Checks and groups a ground-truth file and detections.
    pub fn new(gt: &GtFile, dets: &[CocoResult]) -> Result<Self, MapInputError> {
        let mut image_ids: Vec<u64> = gt.images.iter().map(|i| i.id).collect();
        image_ids.sort_unstable();
        if let Some(w) = image_ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(MapInputError::DuplicateId { kind: "image", id: w[0] });
        }
        let row: HashMap<u64, usize> = image_ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let mut class: HashMap<u64, usize> = HashMap::new();
        for (k, c) in gt.categories.iter().enumerate() {
            if class.insert(c.id, k).is_some() {
                return Err(MapInputError::DuplicateId { kind: "category", id: c.id });
            }
        }
        let known = || gt.categories.iter().map(|c| c.id.to_string()).collect::<Vec<_>>().join(", ");
        let sizes: HashMap<u64, (u32, u32)> = gt.images.iter().map(|i| (i.id, (i.width, i.height))).collect();
        let n = image_ids.len();
        let mut set = EvalSet {
            image_sizes: image_ids.iter().map(|id| sizes[id]).collect(),
            image_ids,
            categories: gt.categories.iter().map(|c| (c.id, c.name.clone())).collect(),
            gt: vec![Vec::new(); n],
            gt_areas: vec![Vec::new(); n],
            dets: vec![Vec::new(); n],
        };
        // The image row and class index of a box, or the error naming it.
        let place = |what: &'static str, index: usize, image_id: u64, category_id: u64, bbox: [f64; 4]| {
            let &r = row.get(&image_id).ok_or(MapInputError::UnknownImage { what, index, id: image_id })?;
            let &c = class.get(&category_id).ok_or_else(|| MapInputError::UnknownCategory {
                what,
                index,
                id: category_id,
                known: known(),
            })?;
            if !finite_box(bbox) {
                return Err(MapInputError::BadBox { what, index, bbox });
            }
            Ok((r, c))
        };
        for (index, a) in gt.annotations.iter().enumerate() {
            let (r, c) = place("annotation", index, a.image_id, a.category_id, a.bbox)?;
            set.gt[r].push(GtBox { class: c, bbox: a.bbox, crowd: a.iscrowd != 0 });
            set.gt_areas[r].push(a.area.unwrap_or(a.bbox[2] * a.bbox[3]));
        }
        for (index, d) in dets.iter().enumerate() {
            let (r, c) = place("detection", index, d.image_id, d.category_id, d.bbox)?;
            if !d.score.is_finite() {
                return Err(MapInputError::BadScore { index, score: d.score });
            }
            set.dets[r].push(Detection { class: c, bbox: d.bbox, score: d.score });
        }
        Ok(set)
    }

    /// The images as borrowed views, in ascending id order.
    pub fn images(&self) -> Vec<ImageBoxes<'_>> {
        self.gt.iter().zip(&self.dets).map(|(gt, dets)| ImageBoxes { gt, dets }).collect()
    }
}

/// COCO's figures for a set, as pycocotools' `COCOeval` (bbox) gives them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CocoFigures {
    /// mAP@[.5:.95] (COCOeval `stats[0]`); -1 when no class has ground truth.
    pub map: f64,
    /// AP at IoU 0.5 (`stats[1]`), 101-point interpolation.
    pub ap50: f64,
    /// AP at IoU 0.5 per class index (101-point); `None` without ground truth.
    pub ap50_per_class: Vec<Option<f64>>,
}

/// Computes COCO's figures with `hotcoco`.
pub fn coco_figures(set: &EvalSet) -> anyhow::Result<CocoFigures> {
    use hotcoco::{Annotation, COCO, COCOeval, Category, Dataset, Image, IouType};
    let images = set
        .image_ids
        .iter()
        .zip(&set.image_sizes)
        .map(|(&id, &(width, height))| Image { id, width, height, ..Default::default() })
        .collect();
    let mut annotations = Vec::new();
    for (r, (gts, areas)) in set.gt.iter().zip(&set.gt_areas).enumerate() {
        for (g, &area) in gts.iter().zip(areas) {
            annotations.push(Annotation {
                id: annotations.len() as u64 + 1,
                image_id: set.image_ids[r],
                category_id: set.categories[g.class].0,
                bbox: Some(g.bbox),
                area: Some(area),
                iscrowd: g.crowd,
                ..Default::default()
            });
        }
    }
    let categories = set
        .categories
        .iter()
        .map(|(id, name)| Category { id: *id, name: name.clone(), ..Default::default() })
        .collect();
    let gt = COCO::from_dataset(Dataset { images, annotations, categories, ..Default::default() });
    let mut results = Vec::new();
    for (r, dets) in set.dets.iter().enumerate() {
        for d in dets {
            results.push(Annotation {
                image_id: set.image_ids[r],
                category_id: set.categories[d.class].0,
                bbox: Some(d.bbox),
                score: Some(d.score),
                ..Default::default()
            });
        }
    }
    let dt = gt.load_res_anns(results).map_err(|e| anyhow::anyhow!("loading detections for COCOeval: {e}"))?;
    let mut ev = COCOeval::new(gt, dt, IouType::Bbox);
    ev.evaluate().map_err(|e| anyhow::anyhow!("COCOeval: {e}"))?;
    ev.accumulate();
    let _ = ev.summarize_lines(); // fills the stats without printing them
    let stats = ev.stats().ok_or_else(|| anyhow::anyhow!("COCOeval produced no statistics"))?;
    let acc = ev.accumulated().ok_or_else(|| anyhow::anyhow!("COCOeval accumulated nothing"))?;
    let (shape, a_all, m_last) = (acc.shape, 0, acc.shape.m - 1);
    let ap50_per_class = set
        .categories
        .iter()
        .map(|(id, _)| {
            let k = acc.cat_ids.iter().position(|c| c == id)?;
            let p: Vec<f64> = (0..shape.r)
                .map(|r| acc.precision[acc.precision_idx(0, r, k, a_all, m_last)])
                .filter(|&v| v > -1.0)
                .collect();
            (!p.is_empty()).then(|| p.iter().sum::<f64>() / p.len() as f64)
        })
        .collect();
    Ok(CocoFigures { map: stats[0], ap50: stats[1], ap50_per_class })
}
