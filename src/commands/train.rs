//! `aod train --stage detector`: train on the training scenarios, evaluate on the test ones.

use crate::cli::{GlobalArgs, Stage, TrainArgs};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::detector::train::{DetectorFiles, evaluate_detector, train_detector};
use anyhow::{Context, Result};

/// Runs `aod train`.
pub fn run(global: &GlobalArgs, args: &TrainArgs) -> Result<()> {
    let mut cfg = ExperimentConfig::from_args(global)?;
    if let Some(b) = args.backend {
        cfg.detector.backend = b;
    }
    match args.stage {
        Stage::Detector => {
            let ds = Dataset::load(&cfg.dataset.dir).with_context(|| {
                format!(
                    "invalid dataset {} (make it with `aod dataset generate --config {}`)",
                    cfg.dataset.dir.display(),
                    global.config.display()
                )
            })?;
            let dir = args.out.clone().unwrap_or_else(|| cfg.run_dir().join("detector"));
            let files = DetectorFiles::new(&dir);
            let classes: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
            crate::fsutil::write_json_atomic(&dir.join("classes.json"), &classes)?;
            let (model, report) = train_detector(&cfg, &ds, &files, args.resume, args.max_steps, global.quiet)?;
            let metrics = evaluate_detector(&cfg, &ds, &model, global.quiet)?;
            crate::fsutil::write_json_atomic(
                &files.metrics(),
                &serde_json::json!({ "train": report, "test": metrics }),
            )?;
            println!(
                "detector: {} epochs, final loss {:.4}, {:.1} images/s training; test mAP@0.5 {:.4} ({} images, {:.1} images/s); {}",
                report.epochs_trained,
                report.final_loss,
                report.images_per_s,
                metrics.map50,
                metrics.n_images,
                metrics.images_per_s,
                files.metrics().display()
            );
            Ok(())
        }
    }
}
