//! `aod train --stage detector|folds|bc|dqn|dccl`: train a stage on the training scenarios, evaluate it on the test ones.

use crate::cache::{DETECTIONS_FILE, FeatureCache, MAP_MATRIX_FILE, MapMatrix};
use crate::cli::{GlobalArgs, Stage, TrainArgs};
use crate::config::{ExperimentConfig, PolicyConfig};
use crate::dataset::Dataset;
use crate::detector::train::{DetectorFiles, evaluate_detector, train_detector};
use crate::eval::WorldData;
use crate::metrics::ImageMetric;
use crate::planning::ExpertPath;
use crate::policy::Policy;
use crate::policy::input::FeatureTable;
use crate::train::bc::{PolicyFiles, expert_samples, load_policy, train_bc};
use crate::train::dqn::{DqnInputs, DqnReport, RlSpec, train_dqn};
use anyhow::{Context, Result, bail};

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
        Stage::Folds => train_folds_stage(&cfg, global, args),
        Stage::Bc => train_bc_stage(&cfg, global, args),
        Stage::Dqn => train_dqn_stage(&cfg, global, args),
        Stage::Dccl => train_dccl_stage(&cfg, global, args),
    }
}

/// `aod train --stage folds`: the held-out detectors and the environment they give.
fn train_folds_stage(cfg: &ExperimentConfig, global: &GlobalArgs, args: &TrainArgs) -> Result<()> {
    if cfg.heldout.folds == 0 {
        println!("folds: heldout.folds is 0, so the policies learn from the main cache; nothing to train");
        return Ok(());
    }
    if args.out.is_some() || args.max_steps.is_some() {
        bail!("--out and --max-steps do not apply to --stage folds (it writes runs/<experiment>/heldout/)");
    }
    let cache = checked_cache(cfg, 1)?;
    let ds = Dataset::load(&cfg.dataset.dir).with_context(|| {
        format!("invalid dataset {} (make it with `aod dataset generate`)", cfg.dataset.dir.display())
    })?;
    let start = std::time::Instant::now();
    let s = crate::detector::folds::train_folds(cfg, &ds, &cache, args.resume, global.quiet)?;
    let per_fold: Vec<String> =
        s.folds.iter().map(|f| format!("{:.4} ({} held out)", f.test_map50, f.heldout.len())).collect();
    println!(
        "folds: {} detectors in {:.1} s, test mAP@0.5 {}; training scenarios' mean per-image mAP {:.4} held out (main detector {:.4}), images at 1.0 {:.1}% ({:.1}%); {}",
        s.folds.len(),
        start.elapsed().as_secs_f64(),
        per_fold.join(", "),
        s.train_mean_image_map[0],
        s.train_mean_image_map[1],
        100.0 * s.train_share_at_one[0],
        100.0 * s.train_share_at_one[1],
        crate::detector::folds::heldout_dir(&cfg.run_dir()).join(crate::detector::folds::FOLDS_FILE).display()
    );
    Ok(())
}

/// The cache of the run, checked against its detector and dataset for `levels` levels.
fn checked_cache(cfg: &ExperimentConfig, levels: usize) -> Result<FeatureCache> {
    let run = cfg.run_dir();
    let det = DetectorFiles::new(&run.join("detector"));
    if !det.weights().exists() {
        bail!("no trained detector in {} (train one with `aod train --stage detector`)", det.dir.display());
    }
    let cache = FeatureCache::open(&run.join("cache"))?;
    let det_sum = crate::fsutil::checksum_files(&[det.weights()])?;
    let ds_sum = crate::cache::dataset_checksum(&cfg.dataset.dir).with_context(|| {
        format!("invalid dataset {} (make it with `aod dataset generate`)", cfg.dataset.dir.display())
    })?;
    cache.verify(&det_sum, &ds_sum, levels)?;
    Ok(cache)
}

/// What the reinforcement-learning stages read: the dataset, its cache (checked), the world
/// data for the protocol, and the scenario slices.
pub(crate) struct RlData {
    /// The dataset.
    pub ds: Dataset,
    /// The run's cache.
    pub cache: FeatureCache,
    /// Ground truth, detections and M per record: the held-out environment's with
    /// `heldout.folds` on (the training scenarios' from detectors that did not see them).
    pub data: WorldData,
    /// Training scenarios (cache positions) the agent learns on.
    pub train: Vec<usize>,
    /// Training scenarios held out to choose the checkpoint (never the test split).
    pub validation: Vec<usize>,
    /// Test scenarios, logged only.
    pub test: Vec<usize>,
    /// The environment's mAP matrix file: the cache's, or the held-out environment's with
    /// `heldout.folds` on.
    pub matrix: MapMatrix,
}

impl RlData {
    /// Loads the run's data for a policy reading `levels` FPN levels.
    pub fn load(cfg: &ExperimentConfig, levels: usize, quiet: bool) -> Result<Self> {
        let run = cfg.run_dir();
        let cache = checked_cache(cfg, levels)?;
        let env_dir = if cfg.heldout.folds > 0 {
            crate::detector::folds::checked_heldout(&run, &cache, cfg.heldout.folds)?
        } else {
            cache.dir.clone()
        };
        let matrix = MapMatrix::load(&env_dir.join(MAP_MATRIX_FILE))?;
        let pb = crate::progress::bar(0, "validate", quiet);
        let ds = Dataset::load_with_progress(&cfg.dataset.dir, &pb).with_context(|| {
            format!("invalid dataset {} (make it with `aod dataset generate`)", cfg.dataset.dir.display())
        })?;
        pb.finish_and_clear();
        let data = WorldData::load(&ds, &cache, &matrix, &env_dir.join(DETECTIONS_FILE))?;
        // The validation slice: evenly spread training scenarios (at least one).
        let pos = |names: &[String]| -> Vec<usize> {
            cache.header.scenarios.iter().enumerate().filter(|(_, n)| names.contains(n)).map(|(k, _)| k).collect()
        };
        let train_all = pos(&ds.split.train);
        let n_val = ((train_all.len() as f64 * cfg.dqn.validation_fraction).round() as usize).clamp(1, train_all.len());
        let validation: Vec<usize> =
            (0..n_val).map(|j| train_all[(2 * j + 1) * train_all.len() / (2 * n_val)]).collect();
        let train: Vec<usize> = train_all.iter().copied().filter(|k| !validation.contains(k)).collect();
        let test = pos(&ds.split.test);
        Ok(Self { ds, cache, data, train, validation, test, matrix })
    }

    /// The matrix the experts plan over: every scenario's `cfg.environment.metric` per state
    /// (the environment's mAP matrix file itself for mAP@0.5).
    pub fn environment_matrix(&self, cfg: &ExperimentConfig) -> MapMatrix {
        if cfg.environment.metric == ImageMetric::Map50 {
            return self.matrix.clone();
        }
        let grid = &self.cache.header.grid;
        let values = self.data.world(grid, self.ds.categories.len()).image_metric(cfg.environment.metric);
        let n = grid.len();
        let flat = self
            .cache
            .header
            .scenarios
            .iter()
            .enumerate()
            .map(|(k, name)| (name.clone(), values[k * n..(k + 1) * n].to_vec()));
        MapMatrix {
            split: self.matrix.split.clone(),
            detector_checksum: self.matrix.detector_checksum.clone(),
            dataset_checksum: self.matrix.dataset_checksum.clone(),
            ..MapMatrix::from_flat(grid.clone(), flat.collect())
        }
    }

    /// The DQN stage's inputs over `table`.
    pub fn inputs<'a>(&'a self, table: &'a FeatureTable) -> DqnInputs<'a> {
        let grid = &self.cache.header.grid;
        DqnInputs {
            table,
            grid,
            world: self.data.world(grid, self.ds.categories.len()),
            train: self.train.clone(),
            validation: self.validation.clone(),
            test: self.test.clone(),
        }
    }
}

/// The one-line summary of a DQN run.
pub(crate) fn dqn_summary(stage: &str, report: &DqnReport, metrics: &std::path::Path) -> String {
    format!(
        "{stage}: {} updates ({} environment steps, encoder {}, reward {}), {:.1} updates/s, {:.1} s; validation {} {:.4} -> best {:.4} at update {}; {}",
        report.updates,
        report.env_steps,
        if report.finetune_encoder { "fine-tuned" } else { "frozen" },
        report.reward,
        report.updates_per_s,
        report.seconds,
        report.validation_metric,
        report.start_validation_map,
        report.best_validation_map,
        report.best_update,
        metrics.display()
    )
}

/// `aod train --stage dqn`: Double DQN from the BC checkpoint over the cache environment.
fn train_dqn_stage(cfg: &ExperimentConfig, global: &GlobalArgs, args: &TrainArgs) -> Result<()> {
    let run = cfg.run_dir();
    let bc_dir = run.join("policy-bc");
    if !PolicyFiles::new(&bc_dir).weights().exists() {
        bail!("no behaviour-cloning policy in {} (train it with `aod train --stage bc`)", bc_dir.display());
    }
    // The policy keeps the inputs it was cloned with.
    let mut cfg = cfg.clone();
    cfg.policy = ExperimentConfig::load(&PolicyFiles::new(&bc_dir).config())?.policy;
    let rl = RlData::load(&cfg, cfg.policy.feature_levels, global.quiet)?;
    let table = FeatureTable::for_policy(&rl.cache, &cfg.policy)?;
    let device = crate::backend::training_device(cfg.detector.backend, crate::world::mix_seed(&[cfg.seed, 0xD9]));
    let (bc, _) = load_policy(&bc_dir, &table, &rl.cache.header.grid, &device)?;
    let inputs = rl.inputs(&table);
    let dir = args.out.clone().unwrap_or_else(|| run.join("policy-dqn"));
    let files = PolicyFiles::new(&dir);
    let spec = RlSpec::paper(&cfg, &inputs.world);
    let (_, report) = train_dqn(&cfg, bc, &spec, &inputs, &files, args.max_steps, global.quiet)?;
    crate::fsutil::write_json_atomic(&files.metrics(), &report)?;
    println!("{}", dqn_summary("dqn", &report, &files.metrics()));
    Ok(())
}

/// The config a DCCL-style policy trains with: `dccl`'s levels, no boxes or camera state, and
/// `dccl`'s updates and encoder setting in the `dqn` section (the one the checkpoint records).
pub(crate) fn dccl_config(cfg: &ExperimentConfig) -> ExperimentConfig {
    let mut c = cfg.clone();
    c.policy = PolicyConfig { feature_levels: cfg.dccl.feature_levels, boxes_input: false, camera_input: false };
    c.dqn.updates = cfg.dccl.updates;
    c.dqn.finetune_encoder = cfg.dccl.finetune_encoder;
    c
}

/// `aod train --stage dccl`: the DCCL-style baseline, DQN from a fresh policy.
fn train_dccl_stage(cfg: &ExperimentConfig, global: &GlobalArgs, args: &TrainArgs) -> Result<()> {
    let cfg = dccl_config(cfg);
    let rl = RlData::load(&cfg, cfg.policy.feature_levels, global.quiet)?;
    let table = FeatureTable::for_policy(&rl.cache, &cfg.policy)?;
    let grid = &rl.cache.header.grid;
    let device = crate::backend::training_device(cfg.detector.backend, crate::world::mix_seed(&[cfg.seed, 0xDC]));
    let start = Policy::new(&table.level_channels, table.box_values, grid.n_views() + grid.n_scale(), &device);
    let inputs = rl.inputs(&table);
    let dir = args.out.clone().unwrap_or_else(|| cfg.run_dir().join("policy-dccl"));
    let files = PolicyFiles::new(&dir);
    let spec = RlSpec::dccl(&cfg, &inputs.world);
    let (_, report) = train_dqn(&cfg, start, &spec, &inputs, &files, args.max_steps, global.quiet)?;
    crate::fsutil::write_json_atomic(&files.metrics(), &report)?;
    println!("{}", dqn_summary("dccl", &report, &files.metrics()));
    Ok(())
}

/// `aod train --stage bc`: the cache (checked against the detector and dataset), the experts,
/// behaviour cloning, and the figures in `runs/<exp>/policy-bc/metrics.json`.
fn train_bc_stage(cfg: &ExperimentConfig, global: &GlobalArgs, args: &TrainArgs) -> Result<()> {
    let run = cfg.run_dir();
    let cache = checked_cache(cfg, cfg.policy.feature_levels)?;
    let experts_path = run.join("experts.json");
    if !experts_path.exists() {
        bail!("no expert paths at {} (plan them with `aod astar-experts`)", experts_path.display());
    }
    let experts: Vec<ExpertPath> = crate::fsutil::read_json_file(&experts_path)?;
    let table = FeatureTable::for_policy(&cache, &cfg.policy)?;
    let grid = &cache.header.grid;
    let pos = |name: &str| cache.header.scenarios.iter().position(|s| s == name);
    let train = expert_samples(&experts, "train", grid, &pos)?;
    let test = expert_samples(&experts, "test", grid, &pos)?;
    let dir = args.out.clone().unwrap_or_else(|| run.join("policy-bc"));
    let files = PolicyFiles::new(&dir);
    let (_, report) = train_bc(cfg, &table, grid, &train, &test, &files, args.resume, args.max_steps, global.quiet)?;
    crate::fsutil::write_json_atomic(&files.metrics(), &report)?;
    let last = report.epochs.last().copied();
    println!(
        "bc: {} epochs on {} expert steps ({} test), {:.1} samples/s, {:.1} s; test expert-action accuracy {}; {}",
        report.epochs_trained,
        report.n_train_samples,
        report.n_test_samples,
        report.samples_per_s,
        report.seconds,
        last.map_or("n/a".into(), |e| format!("{:.3} (train {:.3})", e.test_accuracy, e.train_accuracy)),
        files.metrics().display()
    );
    Ok(())
}
