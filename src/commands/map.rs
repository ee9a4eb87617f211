//! `aod map`: evaluate detections in the COCO results format against COCO-style ground truth.

use crate::cli::{GlobalArgs, MapArgs};
use crate::metrics::report::{map_report, read_coco_json};
use crate::metrics::{CocoResult, GtFile};
use anyhow::{Context, Result};

/// Runs `aod map`.
pub fn run(_global: &GlobalArgs, args: &MapArgs) -> Result<()> {
    if let Some(path) = &args.out {
        crate::outputs::claim_output_file(path, args.force)?;
    }
    let gt: GtFile = read_coco_json(&args.gt, "ground truth")?;
    let dets: Vec<CocoResult> = read_coco_json(&args.detections, "detections")?;
    let out = map_report(&gt, &dets, args.per_image)
        .with_context(|| format!("evaluating {} against {}", args.detections.display(), args.gt.display()))?;
    if let Some(path) = &args.out {
        crate::fsutil::write_json_atomic(path, &out)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print!("{}", out.tables());
        println!(
            "{} images, {} detections: mAP@0.5 {:.4}, COCO mAP {:.4}",
            gt.images.len(),
            dets.len(),
            out.map50,
            out.coco.map
        );
    }
    Ok(())
}
