//! `aod map`: evaluate detections in the COCO results format against COCO-style ground truth.

use crate::cli::{GlobalArgs, MapArgs};
use crate::metrics::report::map_files;
use anyhow::Result;

/// Runs `aod map`.
pub fn run(_global: &GlobalArgs, args: &MapArgs) -> Result<()> {
    if let Some(path) = &args.out {
        crate::outputs::claim_output_file(path, args.force)?;
    }
    let run = map_files(&args.gt, &args.detections, args.per_image)?;
    let out = &run.output;
    if let Some(path) = &args.out {
        crate::fsutil::write_json_atomic(path, out)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(out)?);
    } else {
        print!("{}", out.tables());
        println!(
            "{} images, {} detections: mAP@0.5 {:.4}, COCO mAP {:.4}",
            run.n_images, run.n_detections, out.map50, out.coco.map
        );
    }
    Ok(())
}
