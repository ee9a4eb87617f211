//! `aod run`: every stage in order into `runs/<exp>/`: dataset, detector, cache, experts, bc,
//! dqn, dccl, eval, report.
//!
//! Each stage has a fingerprint: the config sections it reads, the seed, and its upstream
//! stages' fingerprints. A finished stage writes `stages/<stage>.json` with it; a stage whose
//! recorded fingerprint matches is skipped. Before a stage starts, `stages/<stage>.started.json`
//! records the fingerprint too: after a kill, the detector and behaviour cloning resume from
//! their last epoch checkpoint when it matches; the other stages start over (every stage writes
//! its outputs under temporary names and renames them, so no later stage reads a half-written
//! artifact, and the same seed gives the same numbers). `--from STAGE` reruns that stage and
//! those after it.

use crate::cli::{
    AstarArgs, CacheArgs, EvalArgs, GenerateArgs, GlobalArgs, ReportArgs, RunArgs, RunStage, Stage, TrainArgs,
};
use crate::config::ExperimentConfig;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `stages/<stage>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Stamp {
    stage: String,
    fingerprint: String,
    /// Wall time of the stage's last full run, in seconds.
    seconds: f64,
    /// The output was found in place (a dataset this run did not make), not made.
    #[serde(default)]
    found: bool,
}

/// Runs `aod run`.
pub fn run(global: &GlobalArgs, args: &RunArgs) -> Result<()> {
    let mut cfg = ExperimentConfig::from_args(global)?;
    if let Some(out) = &args.out {
        let name = out.file_name().and_then(|n| n.to_str()).context("--out names a run folder")?;
        cfg.name = name.to_string();
        cfg.runs_dir = out.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        cfg.validate()?;
    }
    let run = cfg.run_dir();
    let stamps = run.join("stages");
    std::fs::create_dir_all(&stamps).with_context(|| format!("creating {}", stamps.display()))?;
    // The stages read the effective config from the run folder (seed and --out applied).
    let config_path = run.join("config.json");
    crate::fsutil::write_json_atomic(&config_path, &cfg)?;
    let sub = GlobalArgs { config: config_path, seed: None, quiet: global.quiet, verbose: global.verbose };

    let all = RunStage::ALL;
    let from = args.from.map_or(0, |s| all.iter().position(|&x| x == s).expect("every stage is listed"));
    let eval_args = EvalArgs {
        max_steps: cfg.dqn.max_steps,
        policy: None,
        dataset: None,
        out: None,
        speed_episodes: 16,
        record: Some(run.join("eval").join("episodes.mcap")),
        record_episodes: 2,
        record_policy: None,
    };
    let started = Instant::now();
    let mut fingerprints: Vec<String> = Vec::new();
    let (mut done, mut skipped) = (0, 0);
    let mut remade: Vec<RunStage> = Vec::new();
    for (i, &stage) in all.iter().enumerate() {
        let name = stage.name();
        let key = fingerprint_key(&cfg, stage, &fingerprints, &eval_args);
        let fp = crate::fsutil::checksum_bytes(serde_json::to_string(&key)?.as_bytes());
        fingerprints.push(fp.clone());
        let stamp_path = stamps.join(format!("{name}.json"));
        let started_path = stamps.join(format!("{name}.started.json"));
        let label = format!("[{}/{}] {name}", i + 1, all.len());
        crate::progress::set_stage(&label);
        let current = std::fs::read(&stamp_path)
            .ok()
            .and_then(|b| serde_json::from_slice::<Stamp>(&b).ok())
            .is_some_and(|s| s.fingerprint == fp);
        // Forced by --from, or an input was remade in this invocation.
        let forced = (args.from.is_some() && i >= from) || upstream(stage).iter().any(|s| remade.contains(s));
        if current && !forced {
            if !global.quiet {
                eprintln!("{label}: up to date, skipped");
            }
            skipped += 1;
            continue;
        }
        // Whether this run made the stage's output before (a stamp, finished or started).
        let prior = std::fs::read(&stamp_path).ok().and_then(|b| serde_json::from_slice::<Stamp>(&b).ok());
        let ours = prior.is_some_and(|s| !s.found) || started_path.exists() || forced;
        let resume = std::fs::read(&started_path)
            .ok()
            .and_then(|b| serde_json::from_slice::<Stamp>(&b).ok())
            .is_some_and(|s| s.fingerprint == fp);
        let _ = std::fs::remove_file(&stamp_path);
        let t0 = Instant::now();
        crate::fsutil::write_json_atomic(
            &started_path,
            &Stamp { stage: name.into(), fingerprint: fp.clone(), seconds: 0.0, found: false },
        )?;
        if !global.quiet {
            eprintln!("{label}{}", if resume { ": resuming" } else { "" });
        }
        let found = run_stage(&cfg, &sub, stage, resume, ours, &eval_args, global.quiet)
            .with_context(|| format!("stage {name} of `aod run` failed; run it again to continue"))?;
        let seconds = t0.elapsed().as_secs_f64();
        crate::fsutil::write_json_atomic(&stamp_path, &Stamp { stage: name.into(), fingerprint: fp, seconds, found })?;
        let _ = std::fs::remove_file(&started_path);
        if !found {
            remade.push(stage);
        }
        done += 1;
    }
    crate::progress::set_stage("");
    let results = run.join("eval").join(super::eval::RESULTS_FILE);
    print!("{}", super::eval::table_from_file(&results)?);
    println!(
        "run: {} stages ({done} run, {skipped} up to date) in {:.1} s; results {}, report {}",
        all.len(),
        started.elapsed().as_secs_f64(),
        results.display(),
        run.join("report").join("report.md").display()
    );
    Ok(())
}

/// The stages whose outputs `stage` reads.
fn upstream(stage: RunStage) -> &'static [RunStage] {
    match stage {
        RunStage::Dataset => &[],
        RunStage::Detector => &[RunStage::Dataset],
        RunStage::Cache => &[RunStage::Detector, RunStage::Dataset],
        RunStage::Folds => &[RunStage::Cache, RunStage::Dataset],
        RunStage::Experts => &[RunStage::Folds, RunStage::Cache, RunStage::Dataset],
        RunStage::Bc => &[RunStage::Experts, RunStage::Cache],
        RunStage::Dqn => &[RunStage::Folds, RunStage::Bc, RunStage::Cache],
        RunStage::Dccl => &[RunStage::Folds, RunStage::Cache],
        RunStage::Eval => &[RunStage::Dccl, RunStage::Dqn, RunStage::Bc, RunStage::Cache],
        RunStage::Report => &[RunStage::Eval, RunStage::Cache],
    }
}

/// What `stage`'s output depends on: the config sections it reads, the seed, and the upstream
/// stages' fingerprints (`done` holds those of the stages before it, in order).
fn fingerprint_key(cfg: &ExperimentConfig, stage: RunStage, done: &[String], eval: &EvalArgs) -> Value {
    let pos = |s: RunStage| RunStage::ALL.iter().position(|&x| x == s).expect("listed");
    let up: Vec<&String> = upstream(stage).iter().map(|&s| &done[pos(s)]).collect();
    let base = json!({ "stage": stage.name(), "seed": cfg.seed, "version": env!("CARGO_PKG_VERSION"), "up": up });
    let own = match stage {
        RunStage::Dataset => json!({ "dataset": cfg.dataset }),
        RunStage::Detector => json!({ "detector": cfg.detector }),
        RunStage::Cache => json!({ "cache": cfg.cache }),
        RunStage::Folds => json!({ "heldout": cfg.heldout, "detector": cfg.detector }),
        RunStage::Experts => json!({ "environment": cfg.environment }),
        RunStage::Report => json!({}),
        RunStage::Bc => json!({ "policy": cfg.policy, "bc": cfg.bc }),
        RunStage::Dqn => json!({ "dqn": cfg.dqn, "environment": cfg.environment }),
        RunStage::Dccl => json!({ "dccl": cfg.dccl, "dqn": cfg.dqn, "environment": cfg.environment }),
        RunStage::Eval => json!({
            "max_steps": eval.max_steps,
            "speed_episodes": eval.speed_episodes,
            "record_episodes": eval.record_episodes,
        }),
    };
    let mut key = json!({ "base": base, "own": own });
    let levels = match stage {
        RunStage::Bc | RunStage::Dqn => Some(cfg.policy.feature_levels),
        RunStage::Dccl => Some(cfg.dccl.feature_levels),
        _ => None,
    };
    if let Some(tag) = levels.and_then(crate::policy::encoder::layout_tag) {
        key["encoder"] = json!(tag);
    }
    key
}

/// Runs one stage through its command; true when its output was found in place instead.
fn run_stage(
    cfg: &ExperimentConfig,
    sub: &GlobalArgs,
    stage: RunStage,
    resume: bool,
    ours: bool,
    eval: &EvalArgs,
    quiet: bool,
) -> Result<bool> {
    let train = |stage: Stage, resume: bool| TrainArgs { stage, resume, out: None, backend: None, max_steps: None };
    match stage {
        RunStage::Dataset => {
            let dir = &cfg.dataset.dir;
            if dir.exists() && !ours {
                // Not made by this run (the stamp is absent): the user's data, or an older run's.
                crate::dataset::Dataset::load(dir)
                    .with_context(|| format!("the dataset at {} does not load", dir.display()))?;
                if !quiet {
                    eprintln!(
                        "using the dataset found at {} (not regenerated; `aod run --from dataset` would replace it)",
                        dir.display()
                    );
                }
                return Ok(true);
            }
            super::generate::run(sub, &GenerateArgs { preset: None, out: None, force: true })?;
        }
        RunStage::Detector => super::train::run(sub, &train(Stage::Detector, resume))?,
        RunStage::Cache => super::cache::run(
            sub,
            &CacheArgs { levels: None, dataset: None, detector: None, out: None, force: true, show_matrix: None },
        )?,
        RunStage::Folds => super::train::run(sub, &train(Stage::Folds, resume))?,
        RunStage::Experts => super::astar::run(sub, &AstarArgs { matrix: None, out: None })?,
        RunStage::Bc => super::train::run(sub, &train(Stage::Bc, resume))?,
        RunStage::Dqn => super::train::run(sub, &train(Stage::Dqn, false))?,
        RunStage::Dccl => super::train::run(sub, &train(Stage::Dccl, false))?,
        RunStage::Eval => super::eval::run(sub, eval)?,
        RunStage::Report => super::report::run(sub, &ReportArgs { out: None })?,
    }
    Ok(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval_args() -> EvalArgs {
        EvalArgs {
            max_steps: 10,
            policy: None,
            dataset: None,
            out: None,
            speed_episodes: 16,
            record: None,
            record_episodes: 2,
            record_policy: None,
        }
    }

    #[test]
    fn multi_level_policies_carry_the_encoder_layout_in_their_fingerprint() {
        let mut cfg = ExperimentConfig::default();
        let done: Vec<String> = RunStage::ALL.iter().map(|s| format!("fp-{}", s.name())).collect();
        let key = |cfg: &ExperimentConfig, stage| fingerprint_key(cfg, stage, &done, &eval_args());
        // One level: the key of the first release, so its checkpoints stay up to date.
        cfg.policy.feature_levels = 1;
        let one = key(&cfg, RunStage::Bc);
        assert!(one.get("encoder").is_none());
        cfg.policy.feature_levels = 2;
        let two = key(&cfg, RunStage::Bc);
        assert_eq!(two["encoder"], "a branch per level");
        assert_ne!(one, two);
        assert_eq!(key(&cfg, RunStage::Dqn)["encoder"], "a branch per level");
        // DCCL reads its own level count; the detector never has the tag.
        cfg.dccl.feature_levels = 5;
        assert_eq!(key(&cfg, RunStage::Dccl)["encoder"], "a branch per level");
        assert!(key(&cfg, RunStage::Detector).get("encoder").is_none());
    }
}
