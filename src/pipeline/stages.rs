//! The table of `aod run`'s stages: for each its name, upstream stages, the config sections it
//! reads, its outputs, its format number and the library function that runs it. A new stage is
//! one more row here.

use crate::artifacts::{DatasetDir, RunDir, STUDIES, TrainedPolicy};
use crate::cache::ensure_cache;
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::detector::trained::TrainedDetector;
use crate::eval::{EvalOptions, evaluate};
use crate::outputs::{Claim, Kind, Marker, WriterLock, claim_output_dir};
use crate::train::TrainOptions;
use anyhow::{Context, Result};
use serde_json::{Value, json};
use std::path::PathBuf;

/// A stage of `aod run`, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum RunStage {
    /// `aod dataset generate` (a dataset that `aod run` did not make is used as found).
    Dataset,
    /// `aod train --stage detector`.
    Detector,
    /// `aod cache`.
    Cache,
    /// `aod train --stage folds` (with `heldout.folds: 0`, nothing to do).
    Folds,
    /// `aod astar-experts`.
    Experts,
    /// `aod train --stage dccl` (beside bc and dqn, in a process of its own).
    Dccl,
    /// `aod train --stage bc`.
    Bc,
    /// `aod train --stage dqn`.
    Dqn,
    /// `aod eval --record runs/<exp>/eval/episodes.mcap`.
    Eval,
    /// `aod report`.
    Report,
}

impl RunStage {
    /// The stage's name (its stamp's file name).
    pub fn name(self) -> &'static str {
        match self {
            RunStage::Dataset => "dataset",
            RunStage::Detector => "detector",
            RunStage::Cache => "cache",
            RunStage::Folds => "folds",
            RunStage::Experts => "experts",
            RunStage::Dccl => "dccl",
            RunStage::Bc => "bc",
            RunStage::Dqn => "dqn",
            RunStage::Eval => "eval",
            RunStage::Report => "report",
        }
    }
}

/// What a stage's function gets.
pub struct StageContext<'a> {
    /// The effective config.
    pub cfg: &'a ExperimentConfig,
    /// The run folder.
    pub run: &'a RunDir,
    /// Continue from the stage's checkpoint (a started stamp with the same fingerprint).
    pub resume: bool,
    /// The stage's fingerprint.
    pub fingerprint: &'a str,
    /// Run because of `--from` (or an input remade in this invocation), not because it is stale.
    pub forced: bool,
    /// `aod run --force`: replace what is in the place of a stage's output though aod did not make it.
    pub force: bool,
    /// No progress bars or informational output.
    pub quiet: bool,
}

/// One row of the table.
#[derive(Clone, Copy)]
pub struct StageDef {
    /// The stage.
    pub stage: RunStage,
    /// The stages whose outputs it reads (earlier in the table).
    pub upstream: &'static [RunStage],
    /// Bumped on any semantic change of the stage: it and every stage downstream run again.
    pub format: u32,
    /// What of the config (and of the run folder) its output depends on.
    pub reads: fn(&ExperimentConfig, &RunDir) -> Result<Value>,
    /// The FPN levels of the policy it trains, if any (its encoder layout joins the fingerprint).
    pub encoder_levels: fn(&ExperimentConfig) -> Option<usize>,
    /// Its outputs, what later stages read: the stage is current only when all exist with the
    /// content its stamp recorded, and their digests join its readers' fingerprints.
    pub outputs: fn(&ExperimentConfig, &RunDir) -> Vec<PathBuf>,
    /// Its finished markers and reports (with timings, which differ between identical runs):
    /// the stage is current only when they exist; their content is not compared.
    pub markers: fn(&ExperimentConfig, &RunDir) -> Vec<PathBuf>,
    /// Runs it; true when its output was found in place instead of made.
    pub run: fn(&StageContext) -> Result<bool>,
    /// The `aod` arguments that run it as a command of its own: such a stage runs as a child
    /// process beside the stages after it that do not read it, each on half the threads (see
    /// [`crate::pipeline`]); `None`: it runs in `aod run`'s process.
    pub detached: Option<&'static [&'static str]>,
}

use RunStage::*;

/// Every stage of `aod run`, in order.
pub const STAGES: [StageDef; 10] = [
    StageDef {
        stage: Dataset,
        upstream: &[],
        format: 1,
        reads: |cfg, _| Ok(json!({ "dataset": cfg.dataset })),
        encoder_levels: |_| None,
        // The whole folder: its JSON files and its images.
        outputs: |cfg, _| vec![DatasetDir::new(&cfg.dataset.dir).dir],
        markers: |_, _| Vec::new(),
        run: run_dataset,
        detached: None,
    },
    StageDef {
        stage: Detector,
        upstream: &[Dataset],
        format: 1,
        reads: |cfg, _| Ok(json!({ "detector": cfg.detector })),
        encoder_levels: |_| None,
        outputs: |_, run| {
            let d = run.detector();
            vec![d.weights(), d.config(), d.classes(), d.made_from()]
        },
        markers: |_, run| vec![run.detector().metrics()],
        run: |ctx| {
            let o = crate::detector::detector_stage(ctx.cfg, None, ctx.resume, None, ctx.force, ctx.quiet)?;
            println!("{}", o.summary());
            Ok(false)
        },
        detached: None,
    },
    StageDef {
        stage: Cache,
        upstream: &[Detector, Dataset],
        format: 1,
        reads: |cfg, _| Ok(json!({ "cache": cfg.cache })),
        encoder_levels: |_| None,
        outputs: |_, run| {
            let c = run.cache();
            vec![c.header(), c.features(), c.matrix(), c.detections()]
        },
        markers: |_, run| vec![run.cache().stats()],
        run: run_cache,
        detached: None,
    },
    StageDef {
        stage: Folds,
        upstream: &[Cache, Dataset],
        format: 1,
        reads: |cfg, _| Ok(json!({ "heldout": cfg.heldout, "detector": cfg.detector })),
        encoder_levels: |_| None,
        outputs: |cfg, run| {
            let h = run.heldout();
            if cfg.heldout.folds == 0 { Vec::new() } else { vec![h.matrix(), h.detections()] }
        },
        markers: |cfg, run| if cfg.heldout.folds == 0 { Vec::new() } else { vec![run.heldout().summary()] },
        run: |ctx| {
            println!("{}", crate::cache::heldout::heldout_stage(ctx.cfg, ctx.resume, ctx.force, ctx.quiet)?.line());
            Ok(false)
        },
        detached: None,
    },
    StageDef {
        stage: Experts,
        upstream: &[Folds, Cache, Dataset],
        format: 1,
        reads: |cfg, _| Ok(json!({ "environment": cfg.environment })),
        encoder_levels: |_| None,
        outputs: |_, run| vec![run.experts()],
        markers: |_, _| Vec::new(),
        run: |ctx| {
            println!("{}", crate::train::experts_stage(ctx.cfg, None, None, ctx.force, ctx.quiet)?.line());
            Ok(false)
        },
        detached: None,
    },
    StageDef {
        stage: Dccl,
        upstream: &[Folds, Cache],
        format: 2,
        // The evaluation's step cap (dqn.max_steps) is its validation's too.
        reads: |cfg, _| Ok(json!({ "dccl": cfg.dccl, "max_steps": cfg.dqn.max_steps, "environment": cfg.environment })),
        encoder_levels: |_| None,
        outputs: |_, run| policy_outputs(run, TrainedPolicy::Dccl),
        markers: |_, run| vec![run.policy(TrainedPolicy::Dccl).metrics()],
        run: |ctx| run_policy(ctx, TrainedPolicy::Dccl),
        detached: Some(&["train", "--stage", "dccl"]),
    },
    StageDef {
        stage: Bc,
        upstream: &[Experts, Cache],
        format: 1,
        reads: |cfg, _| Ok(json!({ "policy": cfg.policy, "bc": cfg.bc })),
        encoder_levels: |cfg| Some(cfg.policy.feature_levels),
        outputs: |_, run| policy_outputs(run, TrainedPolicy::Bc),
        markers: |_, run| vec![run.policy(TrainedPolicy::Bc).metrics()],
        run: |ctx| run_policy(ctx, TrainedPolicy::Bc),
        detached: None,
    },
    StageDef {
        stage: Dqn,
        upstream: &[Folds, Bc, Cache],
        format: 1,
        reads: |cfg, _| Ok(json!({ "dqn": cfg.dqn, "environment": cfg.environment })),
        encoder_levels: |cfg| Some(cfg.policy.feature_levels),
        outputs: |_, run| policy_outputs(run, TrainedPolicy::Dqn),
        markers: |_, run| vec![run.policy(TrainedPolicy::Dqn).metrics()],
        run: |ctx| run_policy(ctx, TrainedPolicy::Dqn),
        detached: None,
    },
    StageDef {
        stage: Eval,
        upstream: &[Dccl, Dqn, Bc, Cache],
        format: 1,
        reads: |cfg, _| {
            let o = eval_options(cfg, None);
            Ok(json!({
                "max_steps": o.max_steps,
                "speed_episodes": o.speed_episodes,
                "record_episodes": o.record_episodes,
                "record_choice": o.record_choice,
                "record_policy": o.record_policy,
            }))
        },
        encoder_levels: |_| None,
        outputs: |_, run| {
            let e = run.eval();
            vec![e.results(), e.episodes(), e.mcap()]
        },
        markers: |_, _| Vec::new(),
        run: |ctx| {
            let opts = EvalOptions { force: ctx.force, ..eval_options(ctx.cfg, Some(ctx.run)) };
            let out = evaluate(ctx.cfg, &opts, ctx.quiet)?;
            print!("{}", out.report());
            Ok(false)
        },
        detached: None,
    },
    StageDef {
        stage: Report,
        upstream: &[Eval, Cache],
        format: 1,
        reads: |_, run| {
            // The ablation tables and the seed study's summary the report shows: one made (or
            // changed) after the report makes it stale.
            let mut tables = serde_json::Map::new();
            for study in STUDIES {
                let path = run.study(study).table();
                if path.exists() {
                    tables.insert(study.into(), json!(crate::fsutil::checksum_files(&[path])?));
                }
            }
            let mut reads = json!({ "ablations": tables });
            // NOTE: only where it exists, so the fingerprint of a run without one is as before.
            let seeds = crate::report::seed_study::summary_path(run);
            if seeds.exists() {
                reads["seeds"] = json!(crate::fsutil::checksum_files(&[seeds])?);
            }
            let table2 = run.dir.parent().unwrap_or(std::path::Path::new(".")).join(crate::report::TABLE2_FILE);
            if table2.exists() {
                reads["table2"] = json!(crate::fsutil::checksum_files(&[table2])?);
            }
            Ok(reads)
        },
        encoder_levels: |_| None,
        // The markdown and its figures.
        outputs: |_, run| vec![run.report().dir],
        markers: |_, _| Vec::new(),
        run: |ctx| {
            let report = ctx.run.report();
            let s = crate::report::write_report(&ctx.run.dir, &report.dir, ctx.force, ctx.quiet)?;
            println!("{}", s.line());
            Ok(false)
        },
        detached: None,
    },
];

/// A trained policy's outputs: what a reader of it reads (its weights, config and provenance).
fn policy_outputs(run: &RunDir, p: TrainedPolicy) -> Vec<PathBuf> {
    let files = run.policy(p);
    vec![files.weights(), files.config(), files.made_from()]
}

/// Whether `stage` continues from its checkpoint after a kill (the others start over).
pub fn resumes(stage: RunStage) -> bool {
    matches!(stage, RunStage::Detector | RunStage::Folds | RunStage::Bc | RunStage::Dqn | RunStage::Dccl)
}

/// A policy stage, resumed from its last checkpoint after a kill.
fn run_policy(ctx: &StageContext, p: TrainedPolicy) -> Result<bool> {
    let line = match p {
        TrainedPolicy::Bc => {
            let opts = TrainOptions { resume: ctx.resume, force: ctx.force, ..TrainOptions::default() };
            let (report, metrics) = crate::train::bc_stage(ctx.cfg, &opts, ctx.quiet)?;
            report.summary(&metrics)
        }
        TrainedPolicy::Dqn => {
            let opts = TrainOptions { resume: ctx.resume, force: ctx.force, ..TrainOptions::default() };
            let (report, metrics) = crate::train::dqn_stage(ctx.cfg, &opts, ctx.quiet)?;
            report.summary(p.name(), &metrics)
        }
        TrainedPolicy::Dccl => {
            let opts = TrainOptions { resume: ctx.resume, force: ctx.force, ..TrainOptions::default() };
            let (report, metrics) = crate::train::dccl_stage(ctx.cfg, &opts, ctx.quiet)?;
            report.summary(&metrics)
        }
    };
    println!("{line}");
    Ok(false)
}

/// The evaluation `aod run` makes: the protocol's defaults at the DQN step cap, recorded to
/// `eval/episodes.mcap` (`run` given).
fn eval_options(cfg: &ExperimentConfig, run: Option<&RunDir>) -> EvalOptions {
    EvalOptions { record: run.map(|r| r.eval().mcap()), ..EvalOptions::new(cfg) }
}

/// The dataset stage. The folder's marker decides: none there, or one that says `aod run` made
/// it with another fingerprint (or `--from dataset`, or it no longer loads): rendered; made by
/// `aod run` with this fingerprint: kept; anything else (made by `aod dataset generate`, a
/// user's folder, an older version's dataset): used as found, never regenerated.
fn run_dataset(ctx: &StageContext) -> Result<bool> {
    let dir = &ctx.cfg.dataset.dir;
    let _lock = WriterLock::acquire(dir)?;
    let marker = Marker::new(Kind::Dataset, "aod run").with_fingerprint(ctx.fingerprint);
    let regenerate = match claim_output_dir(dir, Kind::Dataset, "aod run", false) {
        Ok(Claim::Absent) => true,
        Ok(Claim::Ours(m)) if m.made_by == "aod run" => {
            ctx.forced || m.fingerprint.as_deref() != Some(ctx.fingerprint) || Dataset::load(dir).is_err()
        }
        // Made by `aod dataset generate`.
        Ok(_) => false,
        // A folder without a marker: the user's, or an older version's dataset.
        Err(_) if dir.is_dir() && Marker::read(dir).is_none() => false,
        Err(e) => return Err(e),
    };
    if !regenerate {
        let ours = Marker::read(dir).is_some_and(|m| m.made_by == "aod run");
        if ours {
            if !ctx.quiet {
                eprintln!("using the dataset at {}, which `aod run` made with this config", dir.display());
            }
            return Ok(true);
        }
        Dataset::load(dir).with_context(|| {
            format!(
                "the dataset at {} does not load; `aod run` did not make it, so it never replaces it: fix it, \
                 point `dataset.dir` elsewhere, or remake it with `aod dataset generate --force --out {}`",
                dir.display(),
                dir.display()
            )
        })?;
        if !ctx.quiet {
            eprintln!(
                "using the dataset found at {} (`aod run` did not make it, so it never regenerates it; \
                 `aod dataset generate --force` remakes it)",
                dir.display()
            );
        }
        return Ok(true);
    }
    let report = crate::dataset::generate::generate_dataset(ctx.cfg, dir, true, &marker, ctx.quiet)?;
    println!("{}", report.summary());
    Ok(false)
}

/// The cache stage: always rebuilt when it runs (its inputs changed or it was stale).
fn run_cache(ctx: &StageContext) -> Result<bool> {
    let (cfg, run) = (ctx.cfg, ctx.run);
    let out = run.cache().dir;
    // Always rebuilt here; what is in its place is replaced only if it is a cache (or --force).
    crate::outputs::claim_output_dir(&out, Kind::Cache, crate::artifacts::MAKE_CACHE, ctx.force)?;
    let det = TrainedDetector::load(&run.detector().dir)?;
    let (_, outcome) =
        ensure_cache(&cfg.dataset.dir, &det, cfg.cache.levels, cfg.cache.batch_size, &out, true, ctx.quiet)?;
    outcome.print(&out);
    Ok(false)
}
