//! `aod detect --image FILE.png`: run the trained detector on one image.

use crate::cli::{DetectArgs, GlobalArgs};
use crate::dataset::preview::{class_colour, draw_box, encode_png};
use crate::detector::trained::TrainedDetector;
use crate::detector::{decode_config, detect};
use anyhow::{Context, Result, bail};

/// Runs `aod detect`.
pub fn run(global: &GlobalArgs, args: &DetectArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    if let Some(out) = &args.out {
        crate::outputs::claim_output_file(out, args.force)?;
    }
    let dir = args.detector.clone().unwrap_or_else(|| cfg.run().detector().dir);
    let det = TrainedDetector::load(&dir)?;
    let image =
        image::open(&args.image).with_context(|| format!("reading image {}", args.image.display()))?.into_rgb8();
    let (w, h) = image.dimensions();
    if (w, h) != det.image_size() {
        let (tw, th) = det.image_size();
        bail!("{} is {w}x{h} pixels; the detector was trained on {tw}x{th}", args.image.display());
    }
    let classes = &det.classes;
    let found = detect(&det.model, &[&image], &det.plan(), &decode_config(&det.config.detector), &det.device);
    let boxes = &found.boxes[0];
    let json: Vec<serde_json::Value> = boxes
        .iter()
        .map(|d| serde_json::json!({"class": classes[d.class], "bbox": d.bbox, "score": d.score}))
        .collect();
    println!("{}", serde_json::to_string_pretty(&json)?);
    if let Some(out) = &args.out {
        let mut canvas = image.clone();
        for d in boxes {
            draw_box(&mut canvas, (0, 0), (w, h), d.bbox.map(|v| v as f32), class_colour(d.class).1, false);
        }
        crate::fsutil::write_atomic(out, &encode_png(&canvas)?)?;
    }
    eprintln!("{}: {} detections", args.image.display(), boxes.len());
    Ok(())
}
