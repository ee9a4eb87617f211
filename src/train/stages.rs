//! The training stages as `aod train` and `aod run` call them: behaviour cloning, Double DQN
//! from behaviour cloning, and DCCL. Each reads the run's artifacts, trains, and
//! writes `metrics.json` last (the finished marker) into its folder.

use super::bc::{BcReport, expert_samples, train_bc};
use super::checkpoint::LoopOptions;
use super::data::RlData;
use super::dccl::{DcclInputs, DcclReport, train_dccl};
use super::dqn::{DqnReport, RlSpec, train_dqn};
use crate::artifacts::{MAKE_EXPERTS, PolicyFiles, TrainedPolicy};
use crate::cache::FeatureCache;
use crate::cache::checked_cache;
use crate::cache::heldout::heldout_id;
use crate::config::ExperimentConfig;
use crate::dataset::split::{SplitList, require_scenarios};
use crate::eval::EvalWorld;
use crate::metrics::benefit::DCCL_HIT_IOU;
use crate::outputs::{Kind, WriterLock};
use crate::planning::ExpertPath;
use crate::policy::dccl::{DcclNet, DcclTable};
use crate::policy::input::FeatureTable;
use crate::policy::{Policy, load_policy};
use crate::seeds::{DCCL_DEVICE, DQN_DEVICE, mix_seed};
use crate::training::with_scenarios;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where and how long a training stage runs (the flags of `aod train`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainOptions {
    /// The stage's folder; `None`: the run folder's.
    pub out: Option<PathBuf>,
    /// Continue from the last checkpoint.
    pub resume: bool,
    /// Stop after this many optimizer steps.
    pub max_steps: Option<usize>,
    /// Replace what is at the stage's folder though it is not a policy folder aod made.
    pub force: bool,
}

impl TrainOptions {
    /// The folder of `policy`'s stage.
    fn policy_files(&self, cfg: &ExperimentConfig, policy: TrainedPolicy) -> PolicyFiles {
        self.out.as_deref().map_or_else(|| cfg.run().policy(policy), PolicyFiles::new)
    }

    /// An RL loop's options for these flags, checkpointing, trained from `made_from`.
    fn loop_options(&self, made_from: &[(&str, String)]) -> LoopOptions {
        LoopOptions {
            resume: self.resume,
            stop_after: self.max_steps,
            made_from: made_from.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
            checkpoints: true,
        }
    }

    /// `policy`'s folder checked, made and locked (see [`crate::outputs`]); hold the lock while writing.
    fn begin(&self, cfg: &ExperimentConfig, policy: TrainedPolicy) -> Result<(PolicyFiles, WriterLock)> {
        let files = self.policy_files(cfg, policy);
        let lock =
            crate::outputs::begin_output_dir(&files.dir, Kind::Policy, policy.make_with(), &cfg.run(), self.force)?;
        Ok((files, lock))
    }
}

/// `experts.json`: the paths, and what they were planned over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertsFile {
    /// What the paths were planned over: the run's `cache` and `heldout` environment (their
    /// identities) and the `metric`, or a `matrix` file (its digest) given to `--matrix`.
    pub made_from: BTreeMap<String, String>,
    /// One path per start state of every scenario.
    pub paths: Vec<ExpertPath>,
}

/// What experts planned over the run's environment for `cfg`, with `cache`, are made from.
pub fn experts_made_from(cfg: &ExperimentConfig, cache: &FeatureCache) -> BTreeMap<String, String> {
    let heldout = if cfg.heldout.folds > 0 { heldout_id(&cfg.run()) } else { "none".to_string() };
    BTreeMap::from([
        ("cache".to_string(), cache.header.id()),
        ("heldout".to_string(), heldout),
        ("metric".to_string(), cfg.environment.metric.label().to_string()),
    ])
}

/// The expert paths of `path` (the run's `experts.json`), read and checked against what they
/// must be planned over now (the run's cache, held-out environment and metric): experts made
/// before the split, the detector or the metric changed are refused.
pub fn read_experts(path: &Path, cfg: &ExperimentConfig, cache: &FeatureCache) -> Result<Vec<ExpertPath>> {
    crate::artifacts::require(path, MAKE_EXPERTS)?;
    let file: ExpertsFile = crate::fsutil::read_json_file(path).with_context(|| {
        format!("{} is not an experts file of this aod version: make it again with `{MAKE_EXPERTS}`", path.display())
    })?;
    let want = experts_made_from(cfg, cache);
    if let Some((k, v)) = want.iter().find(|(k, v)| file.made_from.get(*k) != Some(v)) {
        bail!(
            "{} was planned over another {k} ({}) than the run's now ({v}): make it again with `{MAKE_EXPERTS}`",
            path.display(),
            file.made_from.get(k).map_or("none recorded", String::as_str)
        );
    }
    Ok(file.paths)
}

/// `aod train --stage bc`: the cache (checked against the detector and dataset), the experts,
/// behaviour cloning; returns the report and the metrics file.
pub fn bc_stage(cfg: &ExperimentConfig, opts: &TrainOptions, quiet: bool) -> Result<(BcReport, PathBuf)> {
    let cache = checked_cache(cfg, cfg.policy.feature_levels)?;
    // The cache matched the dataset, split included: its `train` must hold a scenario.
    let mut split = crate::dataset::load::read_split(&cfg.dataset.dir)
        .with_context(|| format!("invalid dataset {}", cfg.dataset.dir.display()))?;
    require_scenarios(&split, &cfg.dataset.dir, &[SplitList::Train], "`aod train --stage bc` clones the experts")?;
    let limit = cfg.environment.train_scenarios;
    crate::dataset::split::limit_train(&mut split, &cfg.dataset.dir, limit, "environment.train_scenarios")?;
    let mut experts = read_experts(&cfg.run().experts(), cfg, &cache)?;
    // Only the experts of the scenarios it learns on (all of `train` unless limited).
    experts.retain(|p| p.split != "train" || split.train.contains(&p.scenario));
    let table = FeatureTable::for_policy(&cache, &cfg.policy)?;
    let grid = &cache.header.grid;
    let pos = |name: &str| cache.header.scenarios.iter().position(|s| s == name);
    let train = expert_samples(&experts, "train", grid, &pos)?;
    let test = expert_samples(&experts, "test", grid, &pos)?;
    if let Some(max) = opts.max_steps {
        // NOTE: only whole epochs are saved; a budget inside the first would save no weights.
        let per_epoch = cfg.bc.epoch_samples.map_or(train.len(), |n| n.min(train.len())).div_ceil(cfg.bc.batch_size);
        if max < per_epoch {
            anyhow::bail!(
                "--max-steps {max} ends inside behaviour cloning's first epoch, and only whole epochs are saved: \
                 an epoch is {per_epoch} steps ({} expert steps, bc.batch_size {}); pass --max-steps {per_epoch} \
                 or more",
                train.len(),
                cfg.bc.batch_size
            );
        }
    }
    let (files, _lock) = opts.begin(cfg, TrainedPolicy::Bc)?;
    let (_, report) = train_bc(cfg, &table, grid, &train, &test, &files, opts.resume, opts.max_steps, quiet)?;
    let experts = crate::fsutil::digest_file(&cfg.run().experts())?;
    crate::provenance::record(&files.dir, &files.weights(), &[("cache", cache.header.id()), ("experts", experts)])?;
    // BC learns on the training scenarios' experts and keeps its last epoch.
    let mut learned: Vec<usize> = train.iter().map(|s| s.obs.record / grid.len()).collect();
    learned.sort_unstable();
    learned.dedup();
    let learned_on: Vec<String> = learned.iter().map(|&k| cache.header.scenarios[k].clone()).collect();
    crate::fsutil::write_json_atomic(&files.metrics(), &with_scenarios(&report, &learned_on, &[])?)?;
    Ok((report, files.metrics()))
}

/// `aod train --stage dqn`: Double DQN from the finished behaviour-cloning policy over the
/// environment; returns the report and the metrics file.
pub fn dqn_stage(cfg: &ExperimentConfig, opts: &TrainOptions, quiet: bool) -> Result<(DqnReport, PathBuf)> {
    check_dqn_budget(cfg, opts)?;
    let bc = cfg.run().policy(TrainedPolicy::Bc);
    bc.require_finished(TrainedPolicy::Bc.make_with())?;
    // The policy keeps the inputs it was cloned with.
    let mut cfg = cfg.clone();
    cfg.policy = ExperimentConfig::load(&bc.config())?.policy;
    let rl = RlData::load(&cfg, cfg.policy.feature_levels, quiet)?;
    let table = FeatureTable::for_policy(&rl.cache, &cfg.policy)?;
    let device = crate::backend::training_device(cfg.detector.backend, mix_seed(&[cfg.seed, DQN_DEVICE]));
    let cache_id = rl.cache.header.id();
    let make_bc = TrainedPolicy::Bc.make_with();
    let (start, _) = load_policy(&bc.dir, &table, &rl.cache.header.grid, &device, &[("cache", &cache_id)], make_bc)?;
    // Its weights' digest, just checked by `load_policy`.
    let made: crate::provenance::MadeFrom = crate::fsutil::read_json_file(&bc.made_from())?;
    let start_digest = made.weights;
    let (files, _lock) = opts.begin(&cfg, TrainedPolicy::Dqn)?;
    rl_stage(&cfg, &rl, &table, start, RlSpec::paper, &files, opts, Some(start_digest), quiet)
}

/// Refuses, before any work, a `--max-steps` that stops DQN before its first learning update
/// (`dqn.updates` itself was checked with the config): the policy would be its start.
fn check_dqn_budget(cfg: &ExperimentConfig, opts: &TrainOptions) -> Result<()> {
    let q = &cfg.dqn;
    let first = q.first_learning_update();
    if let Some(max) = opts.max_steps.filter(|&m| m < first) {
        anyhow::bail!(
            "--max-steps {max} stops DQN before its first learning update, {first}: the replay buffer gains \
             dqn.n_envs = {} transitions per update and learning starts at max(dqn.learning_starts, \
             dqn.batch_size) = {}; pass --max-steps {first} or more",
            q.n_envs,
            q.learning_starts.max(q.batch_size)
        );
    }
    Ok(())
}

/// Double DQN of `start` over `rl`'s environment with the reward and loss `spec` gives, into
/// `files`; `metrics.json` last.
#[allow(clippy::too_many_arguments)]
fn rl_stage(
    cfg: &ExperimentConfig,
    rl: &RlData,
    table: &FeatureTable,
    start: Policy,
    spec: fn(&ExperimentConfig, &EvalWorld) -> RlSpec,
    files: &PolicyFiles,
    opts: &TrainOptions,
    start_digest: Option<String>,
    quiet: bool,
) -> Result<(DqnReport, PathBuf)> {
    let inputs = rl.inputs(table, &cfg.policy);
    let spec = spec(cfg, &inputs.world);
    let heldout = if cfg.heldout.folds > 0 { heldout_id(&cfg.run()) } else { "none".to_string() };
    let mut made_from = vec![("cache", rl.cache.header.id()), ("heldout", heldout)];
    made_from.extend(start_digest.map(|d| ("start", d)));
    let dqn = opts.loop_options(&made_from);
    let (_, report) = train_dqn(cfg, start, &spec, &inputs, files, &dqn, quiet)?;
    crate::provenance::record(&files.dir, &files.weights(), &made_from)?;
    let metrics = with_scenarios(&report, &rl.names(&rl.train), &rl.names(&rl.validation))?;
    crate::fsutil::write_json_atomic(&files.metrics(), &metrics)?;
    Ok((report, files.metrics()))
}

/// `aod train --stage dccl`: DCCL as its authors' code builds it ([`super::dccl`]), from a
/// fresh network over the run's environment (or, with `--resume`, from its last checkpoint);
/// writes the benefit matrix it learns from beside the weights; returns the report and the
/// metrics file.
pub fn dccl_stage(cfg: &ExperimentConfig, opts: &TrainOptions, quiet: bool) -> Result<(DcclReport, PathBuf)> {
    let c = &cfg.dccl;
    if let Some(max) = opts.max_steps.filter(|&m| m <= c.warmup_steps.max(c.batch_size)) {
        bail!(
            "--max-steps {max} stops DCCL inside its warm-up of max(dccl.warmup_steps, dccl.batch_size) = {} steps, \
             before its first update; pass --max-steps {} or more",
            c.warmup_steps.max(c.batch_size),
            c.warmup_steps.max(c.batch_size) + 1
        );
    }
    let rl = RlData::load(cfg, c.feature_levels, quiet)?;
    let table = DcclTable::load(&rl.cache, c.feature_levels)?;
    let grid = &rl.cache.header.grid;
    let world = rl.data.world(grid, rl.ds.categories.len());
    let benefit: Vec<f64> = world
        .gts
        .iter()
        .zip(world.dets)
        .map(|(gt, dets)| crate::metrics::benefit::benefit(gt, dets, c.score_threshold, DCCL_HIT_IOU))
        .collect();
    let (files, _lock) = opts.begin(cfg, TrainedPolicy::Dccl)?;
    std::fs::create_dir_all(&files.dir).with_context(|| format!("creating {}", files.dir.display()))?;
    crate::fsutil::write_json_atomic(&files.benefit_matrix(), &rl.matrix_of(&benefit))?;
    let inputs = DcclInputs {
        table: &table,
        grid,
        world,
        benefit: &benefit,
        train: rl.train.clone(),
        validation: rl.validation.clone(),
        test: rl.test.clone(),
    };
    let device = crate::backend::training_device(cfg.detector.backend, mix_seed(&[cfg.seed, DCCL_DEVICE]));
    let net = DcclNet::new(&table.shapes, grid.camera_values(), grid.n_actions(), &device);
    let heldout = if cfg.heldout.folds > 0 { heldout_id(&cfg.run()) } else { "none".to_string() };
    let made_from = [("cache", rl.cache.header.id()), ("heldout", heldout)];
    let dccl = opts.loop_options(&made_from);
    let (_, report) = train_dccl(cfg, net, &inputs, &files, &dccl, quiet)?;
    crate::provenance::record(&files.dir, &files.weights(), &made_from)?;
    let metrics = with_scenarios(&report, &rl.names(&rl.train), &rl.names(&rl.validation))?;
    crate::fsutil::write_json_atomic(&files.metrics(), &metrics)?;
    Ok((report, files.metrics()))
}

impl DqnReport {
    /// The one-line summary of a DQN run of `stage` (`dqn`, an ablation row) whose figures are in `metrics`.
    pub fn summary(&self, stage: &str, metrics: &Path) -> String {
        format!(
            "{stage}: {} updates ({} environment steps, encoder {}, reward {}), {:.1} updates/s, {:.1} s; validation {} {:.4} -> best {:.4} at update {}; {}",
            self.updates,
            self.env_steps,
            if self.finetune_encoder { "fine-tuned" } else { "frozen" },
            self.reward,
            self.updates_per_s,
            self.seconds,
            self.validation_metric,
            self.start_validation_map,
            self.best_validation_map,
            self.best_update,
            metrics.display()
        )
    }
}

impl BcReport {
    /// The one-line summary of a behaviour-cloning run whose figures are in `metrics`.
    pub fn summary(&self, metrics: &Path) -> String {
        let last = self.epochs.last().copied();
        format!(
            "bc: {} epochs on {} expert steps ({} test), {:.1} samples/s, {:.1} s; test expert-action accuracy {}; {}",
            self.epochs_trained,
            self.n_train_samples,
            self.n_test_samples,
            self.samples_per_s,
            self.seconds,
            last.map_or("n/a".into(), |e| format!("{:.3} (train {:.3})", e.test_accuracy, e.train_accuracy)),
            metrics.display()
        )
    }
}

/// What [`experts_stage`] made.
#[derive(Debug, Clone)]
pub struct ExpertsOutcome {
    /// The summary of the paths.
    pub summary: crate::planning::ExpertSummary,
    /// Scenarios planned over.
    pub scenarios: usize,
    /// What the matrix holds (`environment.metric`'s label, or `m` for a `--matrix` file).
    pub metric: String,
    /// Planning time in seconds.
    pub seconds: f64,
    /// The file written.
    pub path: PathBuf,
}

impl ExpertsOutcome {
    /// The one-line summary `aod astar-experts` prints.
    pub fn line(&self) -> String {
        let s = &self.summary;
        format!(
            "experts: {} paths over {} scenarios in {:.3} s; mean {:.2} moves, mean {} gain {:.4}, {:.1}% of starts already at an endpoint; {}",
            s.n_paths,
            self.scenarios,
            self.seconds,
            s.mean_moves,
            self.metric,
            s.mean_map_gain,
            100.0 * s.share_at_endpoint,
            self.path.display()
        )
    }
}

/// `aod astar-experts`: Algorithm 1 from every start state of every scenario over the
/// environment's matrix (scored by `environment.metric`, the held-out environment's with
/// `heldout.folds` on), or over the matrix file `matrix`; into `out` (default
/// `runs/<exp>/experts.json`).
/// An existing output file is replaced only inside a folder aod made, or with `force` (see
/// [`crate::outputs::claim_output_file`]).
pub fn experts_stage(
    cfg: &ExperimentConfig,
    matrix: Option<&Path>,
    out: Option<PathBuf>,
    force: bool,
    quiet: bool,
) -> Result<ExpertsOutcome> {
    let path = out.unwrap_or_else(|| cfg.run().experts());
    let _lock = crate::outputs::lock_for(&path, &cfg.run())?;
    if path.starts_with(&cfg.run().dir) {
        crate::outputs::prepare_run_dir(&cfg.run(), MAKE_EXPERTS, force)?;
    }
    crate::outputs::claim_output_file(&path, force)?;
    let (matrix, metric, made_from) = match matrix {
        Some(path) => {
            if !path.exists() {
                anyhow::bail!(
                    "no mAP matrix at {} (build the cache's with `{}`, or leave out --matrix)",
                    path.display(),
                    crate::artifacts::MAKE_CACHE
                );
            }
            let made_from = BTreeMap::from([("matrix".to_string(), crate::fsutil::digest_file(path)?)]);
            (crate::matrix::MapMatrix::load(path)?, "m".to_string(), made_from)
        }
        None => {
            let rl = RlData::load(cfg, 1, quiet)?;
            (rl.environment_matrix(cfg), cfg.environment.metric.label().to_string(), experts_made_from(cfg, &rl.cache))
        }
    };
    let start = std::time::Instant::now();
    let paths = crate::planning::plan_all(&matrix)?;
    let seconds = start.elapsed().as_secs_f64();
    let summary = crate::planning::summarise(&paths);
    crate::fsutil::write_json_atomic(&path, &ExpertsFile { made_from, paths })?;
    Ok(ExpertsOutcome { summary, scenarios: matrix.scenarios.len(), metric, seconds, path })
}
