//! `aod study scenes`: do the policies read the scene better when they learn from more worlds?
//! Per training-set size n (the first n scenarios of `split.json`'s `train` list, through
//! `environment.train_scenarios`) and per master seed, behaviour cloning, Double DQN and DCCL
//! are trained anew on the run's frozen detector, cache and experts (shared by hard links) and
//! evaluated on the same test scenarios, their checkpoints chosen on the same val scenarios.
//!
//! The budget is equal in samples, not in epochs: DQN's updates and DCCL's steps are fixed by
//! their sections whatever n is, and behaviour cloning's epochs hold as many expert steps as the
//! smallest size's training experts have (`bc.epoch_samples`), drawn afresh from each epoch's
//! shuffle of all n scenarios' expert steps. The blind controls are chosen on the same n
//! scenarios as the policies learn on.
//!
//! Layout: `runs/<exp>/scenes/` holds `n<N>/` per size, each a seed study of its own
//! ([`super::seeds`]: `config.json`, `seed-<S>/`, `summary.json`, `table.md`; resumable seed by
//! seed), and the study's `summary.json` and `table.md`: per size, per learned policy, the
//! test mAP@0.5, the perception gain (the policy less the strongest blind control) and the
//! share of the control-to-oracle gap it closes, each with its 95% interval over seeds, and
//! behaviour cloning's expert-action accuracy on the training and the test scenarios.

use super::seeds::{SeedFile, make_seed, run_side_by_side, seed_file, seed_fingerprint, shared_paths};
use super::summary::{RESAMPLES, SeedSummary, summarise};
use crate::config::ExperimentConfig;
use crate::outputs::Kind;
use crate::stats::{Bootstrap, Summary};
use crate::table::Table;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What `made by` says of the study's folders.
pub const MAKE_SCENES: &str = "aod study scenes";

/// The blind controls, one of which is the perception gain's reference (the stronger).
pub const BLIND: [&str; 2] = ["best-fixed-view", "best-fixed-sequence"];

/// The learned policies the study trains.
pub const LEARNED: [&str; 3] = ["bc", "dqn", "dccl"];

/// The flags of `aod study scenes`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenesOptions {
    /// Training-set sizes, in scenarios (the first n of the split's `train` list).
    pub sizes: Vec<usize>,
    /// Master seeds, one run per size each.
    pub seeds: Vec<u64>,
    /// Runs made at once, each in a child process on one thread.
    pub jobs: usize,
    /// The study's folder; `None`: `runs/<exp>/scenes`.
    pub out: Option<PathBuf>,
    /// Remake every run.
    pub force: bool,
}

/// One learned policy at one size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyPoint {
    /// Test mAP@0.5 over the seeds.
    pub map: Summary,
    /// The policy less the strongest blind control, per seed.
    pub perception_gain: Summary,
    /// (policy - control) / (oracle - control) per seed: the share of the gap between the
    /// strongest blind control and the oracle that the policy closes (`None` where the oracle
    /// is no better than the control).
    pub control_gap_closed: Option<Summary>,
}

/// One training-set size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SizePoint {
    /// Training scenarios.
    pub scenes: usize,
    /// The strongest blind control (by its mean test mAP@0.5 over the seeds) and that mean.
    pub control: (String, f64),
    /// The oracle's mean test mAP@0.5.
    pub oracle: f64,
    /// Per learned policy.
    pub policies: BTreeMap<String, PolicyPoint>,
    /// Behaviour cloning's expert-action accuracy after its last epoch, on the test scenarios'
    /// experts, over the seeds.
    pub bc_test_accuracy: Summary,
    /// The same during its last epoch, on the training scenarios' experts.
    pub bc_train_accuracy: Summary,
    /// The size's own seed study.
    pub seeds: SeedSummary,
}

/// `scenes/summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenesSummary {
    /// The seeds, in order.
    pub seeds: Vec<u64>,
    /// The budget rule (see the module doc).
    pub budget: String,
    /// Behaviour cloning's expert steps per epoch at every size.
    pub bc_epoch_samples: usize,
    /// Per size, smallest first.
    pub sizes: Vec<SizePoint>,
}

/// What [`run_scenes_study`] made.
#[derive(Debug)]
pub struct ScenesOutcome {
    /// The summary, as written.
    pub summary: ScenesSummary,
    /// Runs (size and seed) made in this call.
    pub made: usize,
    /// Runs kept from an earlier call.
    pub kept: usize,
    /// Wall time in seconds.
    pub seconds: f64,
    /// The study's folder.
    pub dir: PathBuf,
}

/// The study's folder for `cfg` and `out`.
pub fn scenes_dir(cfg: &ExperimentConfig, out: Option<&Path>) -> PathBuf {
    out.map_or_else(|| cfg.run().dir.join("scenes"), Path::to_path_buf)
}

/// The config of size `n`: the run's, learning on the first `n` training scenarios with
/// `epoch_samples` expert steps per behaviour-cloning epoch.
pub fn size_config(cfg: &ExperimentConfig, n: usize, epoch_samples: usize) -> ExperimentConfig {
    let mut c = cfg.clone();
    c.environment.train_scenarios = Some(n);
    c.bc.epoch_samples = Some(epoch_samples);
    c
}

/// Expert steps of the training experts of `scenarios` in the experts file at `path`.
fn expert_steps(path: &Path, scenarios: &[String]) -> Result<usize> {
    let file: crate::train::ExpertsFile = crate::fsutil::read_json_file(path)?;
    Ok(file
        .paths
        .iter()
        .filter(|p| p.split == "train" && scenarios.contains(&p.scenario))
        .map(|p| p.actions.len())
        .sum())
}

/// Runs the scenes study of `opts` for the run of `cfg`.
pub fn run_scenes_study(cfg: &ExperimentConfig, opts: &ScenesOptions, quiet: bool) -> Result<ScenesOutcome> {
    let mut sizes = opts.sizes.clone();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.is_empty() || sizes[0] == 0 {
        bail!("--sizes {:?}: the study needs at least one size of at least 1 scenario", opts.sizes);
    }
    if opts.seeds.is_empty() {
        bail!("--seeds 0: the study needs at least one seed");
    }
    if cfg.heldout.folds > 0 {
        bail!(
            "heldout.folds is {}: the held-out environment is dealt from the run's own training scenarios, \
             which the study varies; run it with heldout.folds 0",
            cfg.heldout.folds
        );
    }
    let run = cfg.run();
    for p in shared_paths(&run, cfg) {
        if !p.exists() {
            bail!(
                "{} is missing: the study shares the run's detector, cache and experts; make them first with \
                 `aod run` (or its stages up to `aod astar-experts`)",
                p.display()
            );
        }
    }
    let split = crate::dataset::load::read_split(&cfg.dataset.dir)
        .with_context(|| format!("invalid dataset {}", cfg.dataset.dir.display()))?;
    let largest = *sizes.last().expect("not empty");
    if largest > split.train.len() {
        bail!(
            "--sizes asks for {largest} training scenarios, but {} lists {}: make a larger dataset (e.g. \
             configs/large.json's dataset.extra_train_scenarios_per_kind) or ask for fewer",
            cfg.dataset.dir.join(crate::dataset::coco::SPLIT_FILE).display(),
            split.train.len()
        );
    }
    let epoch_samples = expert_steps(&run.experts(), &split.train[..sizes[0]])?;
    if epoch_samples == 0 {
        bail!("{}: the first {} training scenarios have no expert steps", run.experts().display(), sizes[0]);
    }
    let dir = scenes_dir(cfg, opts.out.as_deref());
    let _lock = crate::outputs::begin_output_dir(&dir, Kind::Study, MAKE_SCENES, &run, opts.force)?;
    let started = std::time::Instant::now();
    let mut todo: Vec<(PathBuf, u64, ExperimentConfig)> = Vec::new();
    let mut all = 0;
    for &n in &sizes {
        let c = size_config(cfg, n, epoch_samples);
        let sub = dir.join(format!("n{n}"));
        std::fs::create_dir_all(&sub).with_context(|| format!("creating {}", sub.display()))?;
        crate::fsutil::write_json_atomic(&sub.join("config.json"), &c)?;
        for &seed in &opts.seeds {
            all += 1;
            let fp = seed_fingerprint(&c, seed, false)?;
            let kept = !opts.force
                && crate::fsutil::read_json_file::<SeedFile>(&seed_file(&sub, seed)).is_ok_and(|f| f.fingerprint == fp);
            if !kept {
                todo.push((sub.clone(), seed, c.clone()));
            }
        }
    }
    if opts.jobs > 1 && todo.len() > 1 {
        let jobs: Vec<(PathBuf, u64)> = todo.iter().map(|(d, s, _)| (d.clone(), *s)).collect();
        run_side_by_side(&jobs, opts.jobs, false, opts.force, quiet)?;
    } else {
        for (i, (sub, seed, c)) in todo.iter().enumerate() {
            if !quiet {
                eprintln!(
                    "[{}/{}] {} scenes, seed {seed}",
                    i + 1,
                    todo.len(),
                    c.environment.train_scenarios.unwrap_or(0)
                );
            }
            make_seed(c, sub, *seed, false, opts.force, quiet)?;
        }
    }
    let mut points = Vec::new();
    for &n in &sizes {
        let sub = dir.join(format!("n{n}"));
        let files: Vec<SeedFile> =
            opts.seeds.iter().map(|&s| crate::fsutil::read_json_file(&seed_file(&sub, s))).collect::<Result<_>>()?;
        let seeds = summarise(&files, cfg.seed);
        crate::fsutil::write_json_atomic(&sub.join("summary.json"), &seeds)?;
        crate::fsutil::write_atomic(&sub.join("table.md"), seeds.markdown().as_bytes())?;
        let accuracy = bc_accuracies(&sub, &opts.seeds)?;
        points.push(size_point(n, &files, seeds, &accuracy, cfg.seed)?);
    }
    let summary = ScenesSummary {
        seeds: opts.seeds.clone(),
        budget: "equal samples: dqn.updates and dccl.steps as configured at every size; bc.epoch_samples = the \
                 smallest size's training expert steps"
            .into(),
        bc_epoch_samples: epoch_samples,
        sizes: points,
    };
    crate::fsutil::write_json_atomic(&dir.join("summary.json"), &summary)?;
    crate::fsutil::write_atomic(&dir.join("table.md"), summary.markdown().as_bytes())?;
    Ok(ScenesOutcome {
        summary,
        made: todo.len(),
        kept: all - todo.len(),
        seconds: started.elapsed().as_secs_f64(),
        dir,
    })
}

/// Behaviour cloning's (train, test) expert-action accuracy after its last epoch, per seed
/// (from each seed's `policy-bc/metrics.json`).
fn bc_accuracies(sub: &Path, seeds: &[u64]) -> Result<Vec<(f64, f64)>> {
    seeds
        .iter()
        .map(|&s| {
            let path = sub.join(format!("seed-{s}")).join("policy-bc").join("metrics.json");
            let m: serde_json::Value = crate::fsutil::read_json_file(&path)?;
            let last = m["epochs"].as_array().and_then(|e| e.last()).cloned().unwrap_or_default();
            match (last["train_accuracy"].as_f64(), last["test_accuracy"].as_f64()) {
                (Some(a), Some(b)) => Ok((a, b)),
                _ => bail!("{}: no epoch with train_accuracy and test_accuracy", path.display()),
            }
        })
        .collect()
}

/// Size `n`'s point from its seeds' figures (`files`), their summary and BC's accuracies.
fn size_point(
    n: usize,
    files: &[SeedFile],
    seeds: SeedSummary,
    accuracy: &[(f64, f64)],
    seed: u64,
) -> Result<SizePoint> {
    let boot = |salt: u64| Bootstrap {
        reps: RESAMPLES,
        confidence: 0.95,
        seed: crate::seeds::mix_seed(&[seed, n as u64, salt]),
    };
    let per_seed = |name: &str| -> Result<Vec<f64>> {
        files
            .iter()
            .map(|f| f.policies.get(name).map(|p| p.map).with_context(|| format!("seed {} has no {name}", f.seed)))
            .collect()
    };
    let mean = |v: &[f64]| crate::stats::mean(v).unwrap_or(f64::NAN);
    // The control: the stronger blind one on average (each is deterministic: one value per seed).
    let mut control: Option<(String, Vec<f64>)> = None;
    for name in BLIND {
        if let Ok(v) = per_seed(name)
            && control.as_ref().is_none_or(|(_, c)| mean(&v) > mean(c))
        {
            control = Some((name.to_string(), v));
        }
    }
    let (control_name, control) = control.context("no blind control was evaluated")?;
    let oracle = per_seed("oracle")?;
    let summary = |v: &[f64], salt: u64| Summary::of_seeds(v, &boot(salt)).map_err(|e| anyhow::anyhow!("{e}"));
    let mut policies = BTreeMap::new();
    for (i, name) in LEARNED.iter().enumerate() {
        let Ok(v) = per_seed(name) else { continue };
        let gain: Vec<f64> = v.iter().zip(&control).map(|(p, c)| p - c).collect();
        let closed: Option<Vec<f64>> =
            v.iter().zip(&control).zip(&oracle).map(|((p, c), o)| (o - c > 1e-12).then(|| (p - c) / (o - c))).collect();
        let salt = 10 * i as u64;
        policies.insert(
            name.to_string(),
            PolicyPoint {
                map: summary(&v, salt)?,
                perception_gain: summary(&gain, salt + 1)?,
                control_gap_closed: closed.map(|c| summary(&c, salt + 2)).transpose()?,
            },
        );
    }
    let train: Vec<f64> = accuracy.iter().map(|a| a.0).collect();
    let test: Vec<f64> = accuracy.iter().map(|a| a.1).collect();
    Ok(SizePoint {
        scenes: n,
        control: (control_name, mean(&control)),
        oracle: mean(&oracle),
        policies,
        bc_test_accuracy: summary(&test, 100)?,
        bc_train_accuracy: summary(&train, 101)?,
        seeds,
    })
}

impl ScenesSummary {
    /// `table.md`: per size and learned policy, the test mAP, the perception gain and the share
    /// of the control-to-oracle gap closed, with their intervals; then BC's accuracies.
    pub fn markdown(&self) -> String {
        let ci = |s: &Summary| format!("{:+.4} ({:+.4} to {:+.4})", s.mean, s.mean_ci.lo, s.mean_ci.hi);
        let plain = |s: &Summary| format!("{:.4} ({:.4} to {:.4})", s.mean, s.mean_ci.lo, s.mean_ci.hi);
        let mut s = format!(
            "Test mAP@0.5 over {} seeds ({}) per training-set size; 95% intervals by stratified bootstrap. \
             Budget: {}; {} expert steps per BC epoch.\n\n",
            self.seeds.len(),
            self.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            self.budget,
            self.bc_epoch_samples
        );
        let mut sizes = Table::new([
            "scenes",
            "policy",
            "test mAP@0.5",
            "perception gain",
            "share of control-to-oracle gap",
            "control",
            "oracle",
        ]);
        for p in &self.sizes {
            for name in LEARNED {
                let Some(q) = p.policies.get(name) else { continue };
                sizes.push([
                    p.scenes.to_string(),
                    name.to_string(),
                    plain(&q.map),
                    ci(&q.perception_gain),
                    q.control_gap_closed.as_ref().map_or("-".into(), ci),
                    format!("{} {:.4}", p.control.0, p.control.1),
                    format!("{:.4}", p.oracle),
                ]);
            }
        }
        s.push_str(&sizes.markdown());
        let accuracy = Table::new(["scenes", "BC accuracy, training experts", "BC accuracy, test experts"]).with_rows(
            self.sizes.iter().map(|p| [p.scenes.to_string(), plain(&p.bc_train_accuracy), plain(&p.bc_test_accuracy)]),
        );
        s.push('\n');
        s.push_str(&accuracy.markdown());
        s.push_str(
            "\nPerception gain: the policy less the strongest blind control (which sees nothing). A policy uses \
             what it sees where the interval of its gain lies above 0.\n",
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::seeds::SeedFigures;

    fn file(seed: u64, figures: &[(&str, f64)]) -> SeedFile {
        SeedFile {
            seed,
            fingerprint: String::new(),
            policies: figures
                .iter()
                .map(|(n, m)| (n.to_string(), SeedFigures { map: *m, gap_closed: None, mean_steps: 1.0 }))
                .collect(),
            checkpoints: BTreeMap::new(),
            seconds: 0.0,
        }
    }

    #[test]
    fn the_gain_is_over_the_stronger_blind_control_and_the_share_over_its_gap_to_the_oracle() {
        let files: Vec<SeedFile> = [0.70, 0.74, 0.72]
            .iter()
            .enumerate()
            .map(|(i, &dqn)| {
                file(
                    i as u64,
                    &[
                        ("original", 0.5),
                        ("best-fixed-view", 0.64),
                        ("best-fixed-sequence", 0.66),
                        ("oracle", 0.86),
                        ("dqn", dqn),
                    ],
                )
            })
            .collect();
        let seeds = summarise(&files, 0);
        let p = size_point(11, &files, seeds, &[(0.6, 0.3), (0.62, 0.31), (0.61, 0.29)], 0).unwrap();
        assert_eq!(p.control.0, "best-fixed-sequence");
        assert!((p.control.1 - 0.66).abs() < 1e-12 && (p.oracle - 0.86).abs() < 1e-12);
        let dqn = &p.policies["dqn"];
        // Gains 0.04, 0.08, 0.06; shares of the 0.20 gap 0.2, 0.4, 0.3.
        assert!((dqn.perception_gain.mean - 0.06).abs() < 1e-12);
        assert!(dqn.perception_gain.mean_ci.lo > 0.0, "every seed gains: the interval is above 0");
        assert!((dqn.control_gap_closed.as_ref().unwrap().mean - 0.3).abs() < 1e-12);
        assert!(!p.policies.contains_key("bc"), "a policy no seed evaluated is left out");
        assert!((p.bc_test_accuracy.mean - 0.3).abs() < 1e-12);
        let s = ScenesSummary { seeds: vec![0, 1, 2], budget: "b".into(), bc_epoch_samples: 5, sizes: vec![p] };
        let md = crate::table::squeezed(&s.markdown());
        assert!(md.contains("| 11 | dqn | 0.7200 ("), "{md}");
        assert!(md.contains("| +0.0600 ("), "{md}");
        assert!(md.contains("best-fixed-sequence 0.6600 | 0.8600 |"), "{md}");
    }

    #[test]
    fn a_size_learns_on_its_first_scenarios_with_the_smallest_sizes_bc_budget() {
        let cfg = ExperimentConfig::default();
        let c = size_config(&cfg, 33, 5000);
        assert_eq!((c.environment.train_scenarios, c.bc.epoch_samples), (Some(33), Some(5000)));
        c.validate().unwrap();
        // Two sizes are two runs: their fingerprints differ in the size alone.
        let (a, b) = (size_config(&cfg, 11, 5000), c);
        assert_ne!(a.environment, b.environment);
        assert_eq!((a.dqn.clone(), a.dccl.clone()), (b.dqn.clone(), b.dccl.clone()), "the same RL budget");
    }
}
