//! The detector stage as `aod train --stage detector` and `aod run` call it: train on the
//! training scenarios (resumably), evaluate on the test scenarios, and write `metrics.json`
//! last (the finished marker).

use super::train::{DetectorMetrics, TrainReport, evaluate_detector, train_detector};
use crate::artifacts::{DetectorFiles, MAKE_DATASET, MAKE_DETECTOR};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::outputs::Kind;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// What the detector stage made.
#[derive(Debug, Clone)]
pub struct DetectorOutcome {
    /// The training report.
    pub train: TrainReport,
    /// The test figures.
    pub test: DetectorMetrics,
    /// The metrics file.
    pub metrics: PathBuf,
}

impl DetectorOutcome {
    /// The one-line summary `aod train --stage detector` prints.
    pub fn summary(&self) -> String {
        let (r, m) = (&self.train, &self.test);
        format!(
            "detector: {} epochs, final loss {:.4}, {:.1} images/s training; test mAP@0.5 {:.4} ({} images, {:.1} images/s); {}",
            r.epochs_trained,
            r.final_loss,
            r.images_per_s,
            m.map50,
            m.n_images,
            m.images_per_s,
            self.metrics.display()
        )
    }
}

/// Trains and evaluates the detector of `cfg` into `out` (default `runs/<exp>/detector`).
/// What is at `out` is checked first (`force` replaces a folder that is not a detector's, see
/// [`crate::outputs`]); the writer's lock is held throughout.
pub fn detector_stage(
    cfg: &ExperimentConfig,
    out: Option<PathBuf>,
    resume: bool,
    max_steps: Option<usize>,
    force: bool,
    quiet: bool,
) -> Result<DetectorOutcome> {
    let files = out.as_deref().map_or_else(|| cfg.run().detector(), DetectorFiles::new);
    let _lock = crate::outputs::begin_output_dir(&files.dir, Kind::Detector, MAKE_DETECTOR, &cfg.run(), force)?;
    let ds = Dataset::load(&cfg.dataset.dir)
        .with_context(|| format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", cfg.dataset.dir.display()))?;
    let classes: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
    crate::fsutil::write_json_atomic(&files.classes(), &classes)?;
    let (model, train) =
        train_detector(cfg, &ds, &files, resume.then_some(&super::train::DETECTOR_RESUME), max_steps, quiet)?;
    let test = evaluate_detector(cfg, &ds, &model, quiet)?;
    let dataset = crate::provenance::dataset_digest(&cfg.dataset.dir)?;
    crate::provenance::record(&files.dir, &files.weights(), &[("dataset", dataset)])?;
    crate::fsutil::write_json_atomic(&files.metrics(), &serde_json::json!({ "train": train, "test": test }))?;
    Ok(DetectorOutcome { train, test, metrics: files.metrics() })
}
