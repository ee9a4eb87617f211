//! Held-out detectors for the environment the policies learn from (`aod train --stage folds`).
//!
//! The detector trains on the training scenarios, so on them its per-image mAP saturates (on
//! the default benchmark: mean 0.873 and 48% of images at exactly 1.0, against 0.619 and 3.8%
//! on the test scenarios) and most moves leave M unchanged, which Eq. 5 punishes: the policy
//! learns to stop. With `heldout.folds = k` the training scenarios are dealt into k folds and
//! k more detectors are trained, detector i on every training scenario outside fold i, with the
//! main detector's settings. Each then detects on its own fold's images, so every training
//! scenario gets detections and an mAP matrix from a detector that never saw it, as the test
//! scenarios get theirs from the main detector. This is cross-fitting, as in k-fold
//! cross-validation.
//!
//! This is cache-level work (it builds an environment), so it lives beside the cache, not in
//! `detector/`. `runs/<exp>/heldout/` holds the fold detectors (`fold-<i>/`, resumable like the main one)
//! and the environment: `map_matrix.json` and `detections.json` for every scenario (the val and
//! test scenarios' copied from the main cache) and `folds.json`, which names the cache they extend.
//! The experts, behaviour cloning (through the experts), DQN, DCCL and the
//! ablations learn from these; the policies still see the main detector's features and boxes,
//! as when deployed, and `aod eval` reads only the main cache.

use super::{FeatureCache, scenario_images};
use crate::artifacts::{CacheFiles, HeldoutFiles, MAKE_HELDOUT, RunDir};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::detector::train::{FOLD_RESUME, evaluate_detector, gt_boxes, train_detector};
use crate::detector::{decode_config, detect};
use crate::matrix::MapMatrix;
use crate::metrics::coco::CocoResult;
use crate::metrics::{IOU_50, ImageBoxes, image_map50, voc_map};
use crate::outputs::Kind;
use crate::seeds::{HELDOUT_FOLD, mix_seed};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Fold `i`'s scenarios: the training scenarios sorted by name, dealt round-robin into `k`
/// folds (so each kind spreads over the folds as evenly as the names allow).
///
/// # Panics
/// When `k` is 0.
pub fn fold_scenarios(train: &[String], k: usize) -> Vec<Vec<String>> {
    assert!(k > 0, "fold_scenarios: k must be positive");
    let mut sorted = train.to_vec();
    sorted.sort();
    (0..k).map(|i| sorted.iter().skip(i).step_by(k).cloned().collect()).collect()
}

/// One fold detector's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldReport {
    /// The fold's scenarios: the detector never saw them, and detects on them.
    pub heldout: Vec<String>,
    /// The training scenarios it trained on.
    pub trained_on: Vec<String>,
    /// Its mAP@0.5 on the test split.
    pub test_map50: f64,
    /// Its mAP@0.5 on its held-out scenarios' images as one set.
    pub heldout_map50: f64,
    /// Seconds spent training in this call.
    pub train_seconds: f64,
}

/// `folds.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldsSummary {
    /// The main cache's detector checksum: the test scenarios' entries are that detector's.
    pub detector_checksum: String,
    /// The dataset's checksum.
    pub dataset_checksum: String,
    /// The identity of the main cache it was made beside ([`crate::cache::CacheHeader::id`]).
    #[serde(default)]
    pub cache: String,
    /// The content digest of the environment's mAP matrix and detections, by file name.
    #[serde(default)]
    pub files: BTreeMap<String, String>,
    /// One report per fold.
    pub folds: Vec<FoldReport>,
    /// Over the training scenarios, the mean per-image mAP: held out, and from the main detector.
    pub train_mean_image_map: [f64; 2],
    /// Over the training scenarios, the share of images at mAP exactly 1: held out, and from the main detector.
    pub train_share_at_one: [f64; 2],
}

/// Trains the fold detectors of `cfg.heldout.folds` (continuing finished or checkpointed ones
/// when `resume`), then writes the held-out environment into `runs/<exp>/heldout/` beside the
/// main cache `cache`. Needs `cfg.heldout.folds >= 2`.
pub fn train_folds(
    cfg: &ExperimentConfig,
    ds: &Dataset,
    cache: &FeatureCache,
    resume: bool,
    quiet: bool,
) -> Result<FoldsSummary> {
    let k = cfg.heldout.folds;
    if k < 2 {
        bail!("heldout.folds is {k}: the held-out environment needs at least 2 folds");
    }
    if ds.split.train.len() < k {
        bail!(
            "heldout.folds is {k} but {} has only {} training scenarios: every fold needs one",
            ds.root.display(),
            ds.split.train.len()
        );
    }
    let out = cfg.run().heldout();
    std::fs::create_dir_all(&out.dir).with_context(|| format!("creating {}", out.dir.display()))?;
    let main = CacheFiles::new(&cache.dir);
    let main_matrix = MapMatrix::load(&main.matrix())?;
    let main_dets: Vec<CocoResult> = crate::fsutil::read_json_file(&main.detections())?;
    let classes: Vec<&str> = ds.categories.iter().map(|c| c.name.as_str()).collect();
    let n_classes = classes.len();
    let plan = crate::detector::heads::HeadPlan::new(&cfg.detector, ds.width as usize, ds.height as usize, n_classes);

    let mut flat: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut results: Vec<CocoResult> = Vec::new();
    let mut reports = Vec::with_capacity(k);
    for (i, heldout) in fold_scenarios(&ds.split.train, k).into_iter().enumerate() {
        let trained_on: Vec<String> = ds.split.train.iter().filter(|n| !heldout.contains(n)).cloned().collect();
        let mut fold_cfg = cfg.clone();
        fold_cfg.seed = mix_seed(&[cfg.seed, HELDOUT_FOLD, i as u64]);
        let mut fold_ds = ds.clone();
        fold_ds.split.train = trained_on.clone();
        let files = out.fold(i);
        std::fs::create_dir_all(&files.dir).with_context(|| format!("creating {}", files.dir.display()))?;
        crate::fsutil::write_json_atomic(&files.classes(), &classes)?;
        if !quiet {
            eprintln!(
                "fold {}/{k}: training on {} scenarios, holding out {}",
                i + 1,
                trained_on.len(),
                heldout.join(", ")
            );
        }
        let (model, report) = train_detector(&fold_cfg, &fold_ds, &files, resume.then_some(&FOLD_RESUME), None, quiet)?;
        let metrics = evaluate_detector(&fold_cfg, ds, &model, &ds.split.test, quiet)?;
        crate::provenance::record(&files.dir, &files.weights(), &[("dataset", cache.header.dataset_checksum.clone())])?;
        crate::fsutil::write_json_atomic(&files.metrics(), &serde_json::json!({ "train": report, "test": metrics }))?;

        // Detect on the fold's own scenarios, as the cache does.
        let model = model.valid();
        let device = crate::backend::device(cfg.detector.backend, fold_cfg.seed);
        let dc = decode_config(&cfg.detector);
        let mut gts_all = Vec::new();
        let mut dets_all = Vec::new();
        for sc in ds.scenarios.iter().filter(|s| heldout.contains(&s.name)) {
            let (entries, images) = scenario_images(ds, sc)?;
            let mut m = Vec::with_capacity(entries.len());
            for (chunk, chunk_entries) in images.chunks(cfg.cache.batch_size).zip(entries.chunks(cfg.cache.batch_size))
            {
                let refs: Vec<&image::RgbImage> = chunk.iter().collect();
                let found = detect(&model, &refs, &plan, &dc, &device);
                for (boxes, entry) in found.boxes.into_iter().zip(chunk_entries) {
                    let gt = gt_boxes(entry);
                    m.push(image_map50(ImageBoxes { gt: &gt, dets: &boxes }, n_classes));
                    results.extend(boxes.iter().map(|d| CocoResult {
                        image_id: entry.id,
                        category_id: ds.categories[d.class].id,
                        bbox: d.bbox,
                        score: d.score,
                    }));
                    gts_all.push(gt);
                    dets_all.push(boxes);
                }
            }
            flat.insert(sc.name.clone(), m);
        }
        let views: Vec<ImageBoxes> = gts_all.iter().zip(&dets_all).map(|(gt, dets)| ImageBoxes { gt, dets }).collect();
        reports.push(FoldReport {
            heldout,
            trained_on,
            test_map50: metrics.map50,
            heldout_map50: voc_map(&views, n_classes, IOU_50).map,
            train_seconds: report.seconds,
        });
    }

    // The val and test scenarios (and training ones past `environment.train_scenarios`) keep
    // the main detector's entries: no policy learns on them.
    let unseen: Vec<&String> = ds.scenarios.iter().map(|s| &s.name).filter(|n| !ds.split.train.contains(n)).collect();
    let test_ids: std::collections::HashSet<u64> =
        ds.scenarios.iter().filter(|s| unseen.contains(&&s.name)).flat_map(|s| s.images.iter().map(|e| e.id)).collect();
    for name in unseen {
        flat.insert(name.clone(), main_matrix.flat(name)?);
    }
    results.extend(main_dets.into_iter().filter(|r| test_ids.contains(&r.image_id)));

    let stats = |m: &dyn Fn(&str) -> Result<Vec<f64>>| -> Result<(f64, f64)> {
        let all: Vec<f64> = ds.split.train.iter().map(|n| m(n)).collect::<Result<Vec<_>>>()?.concat();
        let n = all.len().max(1) as f64;
        Ok((all.iter().sum::<f64>() / n, all.iter().filter(|&&v| v == 1.0).count() as f64 / n))
    };
    let mut matrix = MapMatrix::from_flat(ds.grid.clone(), flat);
    matrix.split = Some(ds.split.clone());
    matrix.detector_checksum = Some(cache.header.detector_checksum.clone());
    matrix.dataset_checksum = Some(cache.header.dataset_checksum.clone());
    let (held_mean, held_one) = stats(&|n| matrix.flat(n))?;
    let (main_mean, main_one) = stats(&|n| main_matrix.flat(n))?;
    // The summary last: it marks the environment complete.
    let _ = std::fs::remove_file(out.summary());
    crate::fsutil::write_json_atomic(&out.matrix(), &matrix)?;
    crate::fsutil::write_json_atomic(&out.detections(), &results)?;
    let mut files = BTreeMap::new();
    for p in [out.matrix(), out.detections()] {
        files.insert(file_name(&p), crate::fsutil::digest_file(&p)?);
    }
    let summary = FoldsSummary {
        detector_checksum: cache.header.detector_checksum.clone(),
        dataset_checksum: cache.header.dataset_checksum.clone(),
        cache: cache.header.id(),
        files,
        folds: reports,
        train_mean_image_map: [held_mean, main_mean],
        train_share_at_one: [held_one, main_one],
    };
    crate::fsutil::write_json_atomic(&out.summary(), &summary)?;
    Ok(summary)
}

/// A path's file name, as a key of a digest table.
fn file_name(p: &std::path::Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// The identity of the held-out environment in `run`: the fingerprint of the main cache it was
/// made beside and of its files' digests (from `folds.json`; not its timings), or `none` when
/// there is none.
pub fn heldout_id(run: &RunDir) -> String {
    crate::fsutil::read_json_file::<FoldsSummary>(&run.heldout().summary())
        .map_or_else(|_| "none".to_string(), |s| crate::fsutil::fingerprint(&(&s.cache, &s.files)))
}

/// What [`heldout_stage`] made.
#[derive(Debug, Clone)]
pub struct HeldoutOutcome {
    /// The environment's summary; `None` with `heldout.folds` off (nothing to train).
    pub summary: Option<FoldsSummary>,
    /// Wall time in seconds.
    pub seconds: f64,
    /// `folds.json`.
    pub path: std::path::PathBuf,
}

impl HeldoutOutcome {
    /// The one-line summary `aod train --stage folds` prints.
    pub fn line(&self) -> String {
        let Some(s) = &self.summary else {
            return "folds: heldout.folds is 0, so the policies learn from the main cache; nothing to train".into();
        };
        let per_fold: Vec<String> =
            s.folds.iter().map(|f| format!("{:.4} ({} held out)", f.test_map50, f.heldout.len())).collect();
        format!(
            "folds: {} detectors in {:.1} s, test mAP@0.5 {}; training scenarios' mean per-image mAP {:.4} held out (main detector {:.4}), images at 1.0 {:.1}% ({:.1}%); {}",
            s.folds.len(),
            self.seconds,
            per_fold.join(", "),
            s.train_mean_image_map[0],
            s.train_mean_image_map[1],
            100.0 * s.train_share_at_one[0],
            100.0 * s.train_share_at_one[1],
            self.path.display()
        )
    }
}

/// `aod train --stage folds`: with `heldout.folds` off (0), nothing to do; else the fold
/// detectors and the environment they give, beside the run's checked cache.
pub fn heldout_stage(cfg: &ExperimentConfig, resume: bool, force: bool, quiet: bool) -> Result<HeldoutOutcome> {
    let start = std::time::Instant::now();
    let path = cfg.run().heldout().summary();
    if cfg.heldout.folds == 0 {
        return Ok(HeldoutOutcome { summary: None, seconds: 0.0, path });
    }
    let dir = cfg.run().heldout().dir;
    let _lock = crate::outputs::begin_output_dir(&dir, Kind::Heldout, MAKE_HELDOUT, &cfg.run(), force)?;
    let cache = super::checked_cache(cfg, 1)?;
    let mut ds = Dataset::load(&cfg.dataset.dir).with_context(|| {
        format!("invalid dataset {} (make it with `{}`)", cfg.dataset.dir.display(), crate::artifacts::MAKE_DATASET)
    })?;
    let limit = cfg.environment.train_scenarios;
    crate::dataset::split::limit_train(&mut ds.split, &ds.root, limit, "environment.train_scenarios")?;
    crate::dataset::split::require_scenarios(
        &ds.split,
        &ds.root,
        &[crate::dataset::split::SplitList::Train],
        "`aod train --stage folds` deals the folds",
    )?;
    let summary = train_folds(cfg, &ds, &cache, resume, quiet)?;
    Ok(HeldoutOutcome { summary: Some(summary), seconds: start.elapsed().as_secs_f64(), path })
}

/// Run `run`'s held-out environment (`map_matrix.json`, `detections.json`), checked through
/// its `folds.json` against the main `cache` and `folds`.
pub fn checked_heldout(run: &RunDir, cache: &FeatureCache, folds: usize) -> Result<HeldoutFiles> {
    let dir = run.heldout();
    let path = dir.summary();
    if !path.exists() {
        bail!(
            "heldout.folds is {folds} but there is no held-out environment at {} (make it with `{MAKE_HELDOUT}`)",
            dir.dir.display()
        );
    }
    let summary: FoldsSummary = crate::fsutil::read_json_file(&path)?;
    if summary.cache != cache.header.id() {
        bail!(
            "{} was made beside another cache ({}) than the one in {} ({}): the detector, the dataset or the cache changed since; rerun `{MAKE_HELDOUT}`",
            path.display(),
            if summary.cache.is_empty() { "unrecorded" } else { &summary.cache },
            cache.dir.display(),
            cache.header.id()
        );
    }
    for p in [dir.matrix(), dir.detections()] {
        let want = summary.files.get(&file_name(&p)).map_or("none", String::as_str);
        let got = crate::fsutil::digest_file(&p).with_context(|| format!("rerun `{MAKE_HELDOUT}`"))?;
        if got != want {
            bail!(
                "{}: its content (digest {got}) is not what {} recorded ({want}): it changed after the held-out environment was made; rerun `{MAKE_HELDOUT}`",
                p.display(),
                path.display()
            );
        }
    }
    if summary.folds.len() != folds {
        bail!(
            "{} has {} folds but heldout.folds is {folds}; rerun `{MAKE_HELDOUT}`",
            path.display(),
            summary.folds.len()
        );
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn every_training_scenario_is_held_out_exactly_once() {
        let train = names(&["town-02", "rural-01", "urban-03", "rural-04", "town-05", "urban-01", "town-01"]);
        let folds = fold_scenarios(&train, 3);
        assert_eq!(folds.len(), 3);
        let mut all: Vec<String> = folds.concat();
        all.sort();
        let mut want = train.clone();
        want.sort();
        assert_eq!(all, want);
        // Round-robin over the sorted names: sizes differ by at most one, kinds spread.
        assert_eq!(folds.iter().map(Vec::len).collect::<Vec<_>>(), vec![3, 2, 2]);
        assert_eq!(folds[0], names(&["rural-01", "town-02", "urban-03"]));
        assert_eq!(fold_scenarios(&train, 3), folds, "deterministic");
    }
}
