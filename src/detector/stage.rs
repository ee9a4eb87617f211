//! The detector stage as `aod train --stage detector` and `aod run` call it: train on the
//! training scenarios (resumably), evaluate on the val scenarios (what its inference settings
//! are chosen on) and the test scenarios, and write `metrics.json` last (the finished marker).

use super::train::{DetectorMetrics, TrainReport, evaluate_detector, train_detector};
use crate::artifacts::{DetectorFiles, MAKE_DATASET, MAKE_DETECTOR};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::dataset::split::{SplitList, require_scenarios};
use crate::outputs::Kind;
use anyhow::{Context, Result, bail};
use std::path::PathBuf;

/// What the detector stage made.
#[derive(Debug, Clone)]
pub struct DetectorOutcome {
    /// The training report.
    pub train: TrainReport,
    /// The val figures (none when the dataset has no val scenarios).
    pub val: Option<DetectorMetrics>,
    /// The test figures.
    pub test: DetectorMetrics,
    /// The metrics file.
    pub metrics: PathBuf,
}

impl DetectorOutcome {
    /// The one-line summary `aod train --stage detector` prints.
    pub fn summary(&self) -> String {
        let (r, m) = (&self.train, &self.test);
        let val = self.val.as_ref().map_or_else(String::new, |v| format!("val mAP@0.5 {:.4}, ", v.map50));
        let speed = if r.images_per_s > 0.0 {
            format!("{:.1} images/s training", r.images_per_s)
        } else {
            "trained before (resumed with no epoch left)".to_string()
        };
        format!(
            "detector: {} epochs, final loss {:.4}, {speed}; {val}test mAP@0.5 {:.4} ({} images, {:.1} images/s); {}",
            r.epochs_trained,
            r.final_loss,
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
    // The writer's lock first: a second writer stops here, before it reads anything.
    let _lock = crate::outputs::lock_for(&files.dir, &cfg.run())?;
    let mut ds = Dataset::load(&cfg.dataset.dir)
        .with_context(|| format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", cfg.dataset.dir.display()))?;
    let limit = cfg.detector.train_scenarios;
    crate::dataset::split::limit_train(&mut ds.split, &ds.root, limit, "detector.train_scenarios")?;
    // Before anything is written: an empty split leaves nothing to train on or to score.
    require_scenarios(&ds.split, &ds.root, &[SplitList::Train], "`aod train --stage detector` trains")?;
    require_scenarios(&ds.split, &ds.root, &[SplitList::Test], "`aod train --stage detector` scores the detector")?;
    if let Some(max) = max_steps {
        // NOTE: only whole epochs are saved; a budget inside the first would save no weights.
        let n_images: usize =
            ds.scenarios.iter().filter(|s| ds.split.train.contains(&s.name)).map(|s| s.images.len()).sum();
        let per_epoch = n_images.div_ceil(cfg.detector.batch_size);
        if max < per_epoch {
            bail!(
                "--max-steps {max} ends inside the detector's first epoch, and only whole epochs are saved: an \
                 epoch is {per_epoch} steps ({n_images} training images, detector.batch_size {}); pass \
                 --max-steps {per_epoch} or more",
                cfg.detector.batch_size
            );
        }
    }
    // What is at the output is checked and marked once the inputs are known good.
    let _claim = crate::outputs::begin_output_dir(&files.dir, Kind::Detector, MAKE_DETECTOR, &cfg.run(), force)?;
    let classes: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
    crate::fsutil::write_json_atomic(&files.classes(), &classes)?;
    let (model, train) =
        train_detector(cfg, &ds, &files, resume.then_some(&super::train::DETECTOR_RESUME), max_steps, quiet)?;
    let val =
        if ds.split.val.is_empty() { None } else { Some(evaluate_detector(cfg, &ds, &model, &ds.split.val, quiet)?) };
    let test = evaluate_detector(cfg, &ds, &model, &ds.split.test, quiet)?;
    let dataset = crate::provenance::dataset_digest(&cfg.dataset.dir)?;
    crate::provenance::record(&files.dir, &files.weights(), &[("dataset", dataset)])?;
    // What it learned on, for a reader's (and a test's) check; it keeps its last epoch.
    let scenarios = serde_json::json!({ "learned_on": ds.split.train, "chose_on": [] });
    let metrics = serde_json::json!({ "train": train, "val": val, "test": test, "scenarios": scenarios });
    crate::fsutil::write_json_atomic(&files.metrics(), &metrics)?;
    Ok(DetectorOutcome { train, val, test, metrics: files.metrics() })
}
