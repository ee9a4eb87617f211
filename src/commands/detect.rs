//! `aod detect --image FILE.png`: run the trained detector on one image.

use crate::cli::{DetectArgs, GlobalArgs};
use crate::config::ExperimentConfig;
use crate::dataset::preview::{class_colour, draw_box, encode_png};
use crate::detector::levels::level_specs;
use crate::detector::model::Fcos;
use crate::detector::train::DetectorFiles;
use crate::detector::{decode_config, detect};
use anyhow::{Context, Result, bail};
use burn::module::Module;

/// Runs `aod detect`.
pub fn run(global: &GlobalArgs, args: &DetectArgs) -> Result<()> {
    let cfg = ExperimentConfig::from_args(global)?;
    let dir = args.detector.clone().unwrap_or_else(|| cfg.run_dir().join("detector"));
    let files = DetectorFiles::new(&dir);
    if !files.weights().exists() {
        bail!("no trained detector in {} (train one with `aod train --stage detector`)", dir.display());
    }
    // The architecture the weights were trained with, not the current config's.
    let trained: ExperimentConfig = ExperimentConfig::load(&files.config())?;
    let classes: Vec<String> = serde_json::from_str(
        &std::fs::read_to_string(dir.join("classes.json"))
            .with_context(|| format!("reading {}", dir.join("classes.json").display()))?,
    )
    .with_context(|| format!("parsing {}", dir.join("classes.json").display()))?;
    let image =
        image::open(&args.image).with_context(|| format!("reading image {}", args.image.display()))?.into_rgb8();
    let (w, h) = image.dimensions();
    let r = &trained.dataset.render;
    if (w, h) != (r.width, r.height) {
        bail!("{} is {w}x{h} pixels; the detector was trained on {}x{}", args.image.display(), r.width, r.height);
    }
    let device = crate::backend::device(trained.detector.backend, trained.seed);
    let model = Fcos::new(&trained.detector, classes.len(), &device)
        .try_load_file(files.weights())
        .map_err(|e| anyhow::anyhow!("loading {}: {e:?}", files.weights().display()))?;
    let levels = level_specs(w as usize, h as usize);
    let found = detect(&model, &[&image], &levels, classes.len(), &decode_config(&trained.detector), &device);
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
