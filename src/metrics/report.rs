//! `aod map`'s figures for any detections in the COCO results format against COCO-style
//! ground truth: mAP@0.5 (VOC-style, the paper's), COCO's figures, per class and per image.

use super::{CocoFigures, CocoResult, EvalSet, GtFile, IOU_50, coco_figures, image_map50, voc_map};
use crate::table::Table;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;

/// What `aod map` reports (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct MapOutput {
    /// VOC-style mAP at IoU 0.5 (all-point AP, mean over classes with ground truth): the paper's figure.
    pub map50: f64,
    /// COCO's figures (hotcoco, identical to pycocotools).
    pub coco: CocoFigures,
    /// Per class: id, name, boxes, detections, APs.
    pub per_class: Vec<ClassRow>,
    /// Per image mAP@0.5, with `--per-image`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_image: Option<Vec<ImageRow>>,
}

/// One class's figures.
#[derive(Debug, Clone, Serialize)]
pub struct ClassRow {
    /// Category id.
    pub id: u64,
    /// Category name.
    pub name: String,
    /// Ground-truth boxes (crowd regions excluded).
    pub n_gt: usize,
    /// Detections.
    pub n_detections: usize,
    /// VOC-style AP at IoU 0.5; `null` without ground truth.
    pub ap50: Option<f64>,
    /// COCO AP at IoU 0.5 (101-point); `null` without ground truth.
    pub coco_ap50: Option<f64>,
}

/// One image's mAP@0.5.
#[derive(Debug, Clone, Serialize)]
pub struct ImageRow {
    /// Image id.
    pub image_id: u64,
    /// Ground-truth boxes.
    pub n_gt: usize,
    /// Detections.
    pub n_detections: usize,
    /// mAP@0.5 of the image alone (0 when it has no ground truth).
    pub map50: f64,
}

/// Reads a JSON input of `aod map` (`what`: "ground truth" or "detections"); errors name the
/// file, the key path, and NaN or Infinity when the file has them.
pub fn read_coco_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {what} {}", path.display()))?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let hint = if e.inner().is_syntax() { crate::fsutil::non_finite_hint(text.as_bytes()) } else { String::new() };
        anyhow::anyhow!("{what} {}: at `{}`: {}{hint}", path.display(), e.path(), e.inner())
    })
}

/// What [`map_files`] read and found.
#[derive(Debug, Clone)]
pub struct MapRun {
    /// Images of the ground truth.
    pub n_images: usize,
    /// Detections read.
    pub n_detections: usize,
    /// The figures.
    pub output: MapOutput,
}

/// `aod map`: reads the ground truth `gt` and the detections `detections` (COCO results
/// format) and evaluates them; every error names the file it comes from.
pub fn map_files(gt: &Path, detections: &Path, per_image: bool) -> Result<MapRun> {
    let truth: GtFile = read_coco_json(gt, "ground truth")?;
    let dets: Vec<CocoResult> = read_coco_json(detections, "detections")?;
    let output = map_report(&truth, &dets, per_image)
        .with_context(|| format!("evaluating {} against {}", detections.display(), gt.display()))?;
    Ok(MapRun { n_images: truth.images.len(), n_detections: dets.len(), output })
}

/// Evaluates `dets` against `gt`: the figures `aod map` reports.
pub fn map_report(gt: &GtFile, dets: &[CocoResult], per_image: bool) -> Result<MapOutput> {
    let set = EvalSet::new(gt, dets)?;
    let images = set.images();
    let n_classes = set.categories.len();
    let voc = voc_map(&images, n_classes, IOU_50);
    let coco = coco_figures(&set)?;
    let per_class = set
        .categories
        .iter()
        .enumerate()
        .map(|(k, (id, name))| ClassRow {
            id: *id,
            name: name.clone(),
            n_gt: set.gt.iter().flatten().filter(|g| g.class == k && !g.crowd).count(),
            n_detections: set.dets.iter().flatten().filter(|d| d.class == k).count(),
            ap50: voc.per_class[k],
            coco_ap50: coco.ap50_per_class[k],
        })
        .collect();
    let per_image = per_image.then(|| {
        images
            .iter()
            .zip(&set.image_ids)
            .map(|(img, &image_id)| ImageRow {
                image_id,
                n_gt: img.gt.len(),
                n_detections: img.dets.len(),
                map50: image_map50(*img, n_classes),
            })
            .collect()
    });
    Ok(MapOutput { map50: voc.map, coco, per_class, per_image })
}

fn ap(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.4}"))
}

impl MapOutput {
    /// The figures as the text tables `aod map` prints.
    pub fn tables(&self) -> String {
        let o = self;
        let mut out = format!(
            "mAP@0.5 {:.4} (VOC-style, all-point)   COCO AP50 {:.4} (101-point)   COCO mAP@[.5:.95] {:.4}\n\n",
            o.map50, o.coco.ap50, o.coco.map
        );
        let classes = Table::new(["class", "boxes", "detections", "AP50", "COCO AP50"]).figures().with_rows(
            o.per_class
                .iter()
                .map(|c| [c.name.clone(), c.n_gt.to_string(), c.n_detections.to_string(), ap(c.ap50), ap(c.coco_ap50)]),
        );
        out.push_str(&classes.text());
        if let Some(rows) = &o.per_image {
            let images = Table::new(["image", "boxes", "detections", "mAP@0.5"]).align_right(&[true; 4]).with_rows(
                rows.iter().map(|r| {
                    [r.image_id.to_string(), r.n_gt.to_string(), r.n_detections.to_string(), format!("{:.4}", r.map50)]
                }),
            );
            out.push('\n');
            out.push_str(&images.text());
        }
        out
    }
}
