//! `aod study seeds`: the verdict over seeds. Every seed trains behaviour cloning, Double DQN
//! and DCCL anew with that master seed (their initialisations, shuffles, exploration and replay
//! draws, and the random policy's draws), on the run's own dataset, detector, cache and experts
//! (shared: hard-linked into the seed's folder) unless `--reseed-detector` makes those anew per
//! seed too; then the protocol's evaluation on the test split.
//!
//! Layout: `runs/<exp>/seeds/` holds `config.json` (the run's config the seeds start from),
//! `seed-<S>/` per seed (a run folder of its own: `policy-bc/`, `policy-dqn/`, `policy-dccl/`,
//! `eval/results.json`, and `seed.json` written last), and the study's `summary.json` and
//! `table.md`. A seed whose `seed.json` holds the same fingerprint (its config, what it shares
//! and [`SEED_FORMAT`]) is kept, so a killed study continues seed by seed; within a seed, a
//! policy that finished with the same config is kept too, and one killed before it finished
//! continues from its last checkpoint when the attempt killed was the same one (`attempt.json`:
//! the seed's fingerprint and the build; otherwise, or with `--force`, it starts over). Seeds
//! still to make run side by side in child processes on one thread each (`--jobs`, default: the
//! thread count), each in its own folder under its own lock.

use super::summary::{SeedSummary, summarise};
use crate::artifacts::{RunDir, TrainedPolicy};
use crate::config::ExperimentConfig;
use crate::eval::{EvalOptions, evaluate};
use crate::outputs::{Kind, WriterLock};
use crate::train::{TrainOptions, bc_stage, dccl_stage, dqn_stage};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Bumped when what a seed trains or how it is scored changes: kept seeds with another number
/// are made again.
pub const SEED_FORMAT: u32 = 1;

/// What `made by` says of the study's folders.
pub const MAKE_SEEDS: &str = "aod study seeds";

/// The flags of `aod study seeds`.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedOptions {
    /// The master seeds, one run each.
    pub seeds: Vec<u64>,
    /// Seeds made at once, each in a child process on one thread (1: one after another, in
    /// this process, on every thread).
    pub jobs: usize,
    /// Retrain the detector (and remake the cache, folds and experts) per seed too.
    pub reseed_detector: bool,
    /// The study's folder; `None`: `runs/<exp>/seeds`.
    pub out: Option<PathBuf>,
    /// Remake every seed.
    pub force: bool,
}

/// One policy's figures in one seed (from the seed's `eval/results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedFigures {
    /// mAP@0.5 of the set of final test images.
    pub map: f64,
    /// (policy - original) / (oracle - original).
    pub gap_closed: Option<f64>,
    /// Mean moves per episode.
    pub mean_steps: f64,
}

/// `seed-<S>/seed.json`: one seed's figures, written last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedFile {
    /// The master seed.
    pub seed: u64,
    /// What the seed was made from (see the module doc).
    pub fingerprint: String,
    /// Every evaluated policy's figures, by name.
    pub policies: BTreeMap<String, SeedFigures>,
    /// The checkpoint each RL stage chose (update or step) and its val figure.
    pub checkpoints: BTreeMap<String, (u64, f64)>,
    /// Wall time of the seed in seconds.
    pub seconds: f64,
}

/// What [`run_seed_study`] made.
#[derive(Debug)]
pub struct SeedStudyOutcome {
    /// The summary, as written.
    pub summary: SeedSummary,
    /// Seeds made in this call.
    pub made: usize,
    /// Seeds kept from an earlier call.
    pub kept: usize,
    /// Wall time in seconds.
    pub seconds: f64,
    /// The study's folder.
    pub dir: PathBuf,
}

/// The study's folder for `cfg` and `out`.
pub fn study_dir(cfg: &ExperimentConfig, out: Option<&Path>) -> PathBuf {
    out.map_or_else(|| cfg.run().dir.join("seeds"), Path::to_path_buf)
}

/// The config of seed `seed` under the study folder `dir`: the run's, with that master seed,
/// its run folder `dir/seed-<seed>`.
pub fn seed_config(cfg: &ExperimentConfig, dir: &Path, seed: u64) -> ExperimentConfig {
    let mut c = cfg.clone();
    c.seed = seed;
    c.runs_dir = dir.to_path_buf();
    c.name = format!("seed-{seed}");
    c
}

/// The run's artifacts a seed shares unless it reseeds the detector: the detector, the cache,
/// the held-out environment (with `heldout.folds` on) and the experts.
pub(super) fn shared_paths(run: &RunDir, cfg: &ExperimentConfig) -> Vec<PathBuf> {
    let mut v = vec![run.detector().dir, run.cache().dir, run.experts()];
    if cfg.heldout.folds > 0 {
        v.push(run.heldout().dir);
    }
    v
}

/// The fingerprint of seed `seed`: its config (paths aside), what it shares, [`SEED_FORMAT`].
pub(super) fn seed_fingerprint(cfg: &ExperimentConfig, seed: u64, reseed: bool) -> Result<String> {
    let mut c = cfg.clone();
    c.seed = seed;
    (c.name, c.runs_dir) = (String::new(), PathBuf::new());
    let shared = if reseed {
        BTreeMap::from([("reseed".to_string(), crate::provenance::dataset_digest(&cfg.dataset.dir)?)])
    } else {
        let run = cfg.run();
        let mut m = BTreeMap::new();
        let cache = crate::cache::FeatureCache::open(&run.cache().dir)
            .with_context(|| format!("the run's cache at {}", run.cache().dir.display()))?;
        m.insert("cache".to_string(), cache.header.id());
        m.insert("experts".to_string(), crate::fsutil::digest_file(&run.experts())?);
        if cfg.heldout.folds > 0 {
            m.insert("heldout".to_string(), crate::cache::heldout::heldout_id(&run));
        }
        m
    };
    Ok(crate::fsutil::fingerprint(&(SEED_FORMAT, &c, shared)))
}

/// Runs the seed study of `opts` for the run of `cfg`.
pub fn run_seed_study(cfg: &ExperimentConfig, opts: &SeedOptions, quiet: bool) -> Result<SeedStudyOutcome> {
    let study = begin_seed_study(cfg, opts)?;
    if opts.jobs > 1 && study.todo.len() > 1 {
        let jobs: Vec<(PathBuf, u64)> = study.todo.iter().map(|&s| (study.dir.clone(), s)).collect();
        run_side_by_side(&jobs, opts.jobs, opts.reseed_detector, opts.force, quiet)?;
    } else {
        for (i, &seed) in study.todo.iter().enumerate() {
            if !quiet {
                eprintln!("[{}/{}] seed {seed}", i + 1, study.todo.len());
            }
            make_seed(cfg, &study.dir, seed, opts.reseed_detector, opts.force, quiet)?;
        }
    }
    end_seed_study(cfg, study)
}

/// A seed study begun ([`begin_seed_study`]): its folder, held under its lock until
/// [`end_seed_study`], and the seeds still to make.
#[derive(Debug)]
pub struct BegunSeedStudy {
    /// The study's folder.
    pub dir: PathBuf,
    /// The seeds not kept from an earlier call: to make, by [`make_seed`] or by [`seed_job`]'s
    /// child process, before [`end_seed_study`].
    pub todo: Vec<u64>,
    seeds: Vec<u64>,
    kept: usize,
    started: std::time::Instant,
    _lock: WriterLock,
}

/// Checks what the seed study of `opts` for the run of `cfg` needs, takes its folder's lock,
/// removes its summary (written again by [`end_seed_study`]), writes its `config.json` and finds
/// the seeds to make (those without a `seed.json` of the same fingerprint).
pub fn begin_seed_study(cfg: &ExperimentConfig, opts: &SeedOptions) -> Result<BegunSeedStudy> {
    if opts.seeds.is_empty() {
        bail!("--seeds 0: the study needs at least one seed");
    }
    let run = cfg.run();
    let dir = study_dir(cfg, opts.out.as_deref());
    if !opts.reseed_detector {
        for p in shared_paths(&run, cfg) {
            if !p.exists() {
                bail!(
                    "{} is missing: the seeds share the run's detector, cache and experts; make them first \
                     with `aod run`, or pass --reseed-detector to make them per seed",
                    p.display()
                );
            }
        }
    }
    // Only now, the checks passed, is anything written.
    let lock = crate::outputs::begin_output_dir(&dir, Kind::Study, MAKE_SEEDS, &run, opts.force)?;
    let started = std::time::Instant::now();
    // Until it ends, the study must not look done (a seed of it may fail).
    crate::training::clear_finished_marker(&dir.join("summary.json"))?;
    crate::fsutil::write_json_atomic(&dir.join("config.json"), cfg)?;
    let mut todo = Vec::new();
    for &seed in &opts.seeds {
        let fp = seed_fingerprint(cfg, seed, opts.reseed_detector)?;
        let kept = !opts.force
            && crate::fsutil::read_json_file::<SeedFile>(&seed_file(&dir, seed)).is_ok_and(|f| f.fingerprint == fp);
        if !kept {
            todo.push(seed);
        }
    }
    let kept = opts.seeds.len() - todo.len();
    Ok(BegunSeedStudy { dir, todo, seeds: opts.seeds.clone(), kept, started, _lock: lock })
}

/// Ends `study` once its seeds are made: reads every seed's `seed.json`, writes the summary
/// (`summary.json`, `table.md`) and lets go of the folder.
pub fn end_seed_study(cfg: &ExperimentConfig, study: BegunSeedStudy) -> Result<SeedStudyOutcome> {
    let seeds: Vec<SeedFile> =
        study.seeds.iter().map(|&s| crate::fsutil::read_json_file(&seed_file(&study.dir, s))).collect::<Result<_>>()?;
    let summary = summarise(&seeds, cfg.seed);
    crate::fsutil::write_json_atomic(&study.dir.join("summary.json"), &summary)?;
    crate::fsutil::write_atomic(&study.dir.join("table.md"), summary.markdown().as_bytes())?;
    Ok(SeedStudyOutcome {
        summary,
        made: study.todo.len(),
        kept: study.kept,
        seconds: study.started.elapsed().as_secs_f64(),
        dir: study.dir,
    })
}

/// `seed-<seed>/seed.json` under `dir`.
pub fn seed_file(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("seed-{seed}")).join("seed.json")
}

/// Makes each seed `S` of `seeds` (a study folder and a seed) in a child process (`aod --config
/// <folder>/config.json study seeds --one S --out <folder>`), `jobs` at a time, each on one
/// thread with its log at `<folder>/seed-<S>.log`; the first failure is reported once all have
/// ended.
pub(super) fn run_side_by_side(
    seeds: &[(PathBuf, u64)],
    jobs: usize,
    reseed_detector: bool,
    force: bool,
    quiet: bool,
) -> Result<()> {
    let children: Vec<ChildJob> =
        seeds.iter().map(|(dir, seed)| seed_job(dir, *seed, reseed_detector, force)).collect();
    run_children(&children, jobs, "seeds", quiet)
}

/// The child process that makes seed `seed` of the study in `dir` (`aod --config
/// <dir>/config.json study seeds --one <seed> --out <dir>`, log `<dir>/seed-<seed>.log`): the
/// study's `config.json` must be written first ([`begin_seed_study`]).
pub fn seed_job(dir: &Path, seed: u64, reseed_detector: bool, force: bool) -> ChildJob {
    let mut args: Vec<std::ffi::OsString> = vec!["--config".into(), dir.join("config.json").into()];
    args.extend(["study", "seeds", "--one"].map(Into::into));
    args.extend([seed.to_string().into(), "--out".into(), dir.as_os_str().to_owned()]);
    if reseed_detector {
        args.push("--reseed-detector".into());
    }
    if force {
        args.push("--force".into());
    }
    ChildJob { label: format!("seed {seed}"), args, log: dir.join(format!("seed-{seed}.log")), env: Vec::new() }
}

/// A command of this binary to run as a child process: what it is, its arguments and its log
/// file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChildJob {
    /// `seed 3`, `cell default-atss`.
    pub label: String,
    /// The arguments after `aod` (and `--quiet` when the parent is quiet).
    pub args: Vec<std::ffi::OsString>,
    /// Its stdout and stderr.
    pub log: PathBuf,
    /// Variables set for it besides `RAYON_NUM_THREADS` (a lock handed over, say).
    pub env: Vec<(&'static str, String)>,
}

/// Runs `children`, `at_once` at a time, each in a process of its own on one thread
/// (`RAYON_NUM_THREADS=1`), a progress bar named `what` over them; each one's last log line is
/// printed as it ends, and the first failure is reported once all have ended. A child is as
/// quiet as this process: unless `quiet`, its log gets its progress as it goes (a line per epoch
/// or evaluation, its stderr not being a terminal), so that `tail -f` on it shows where it is;
/// its last line is its one-line summary (or its error) either way.
pub fn run_children(children: &[ChildJob], at_once: usize, what: &str, quiet: bool) -> Result<()> {
    run_children_then(children.to_vec(), at_once, what, quiet, |_| Ok(Vec::new()))
}

/// [`run_children`] where the end of a child can start more: when a child succeeds, `then(child)`
/// gives the jobs it makes possible (a cell's seeds once its run is made, say), queued after
/// those waiting. An error of `then` counts as that child's failure.
pub fn run_children_then(
    children: Vec<ChildJob>,
    at_once: usize,
    what: &str,
    quiet: bool,
    mut then: impl FnMut(&ChildJob) -> Result<Vec<ChildJob>>,
) -> Result<()> {
    let exe = std::env::current_exe().context("finding the aod binary to run a child process")?;
    let pb = crate::progress::bar(children.len() as u64, what, quiet);
    let mut queue: std::collections::VecDeque<ChildJob> = children.into();
    let mut running: Vec<(ChildJob, std::process::Child)> = Vec::new();
    let mut failed: Vec<String> = Vec::new();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < at_once.max(1)
            && let Some(job) = queue.pop_front()
        {
            let out = std::fs::File::create(&job.log).with_context(|| format!("writing {}", job.log.display()))?;
            let err = out.try_clone().with_context(|| format!("writing {}", job.log.display()))?;
            let mut cmd = std::process::Command::new(&exe);
            if quiet {
                cmd.arg("--quiet");
            }
            cmd.args(&job.args);
            cmd.env("RAYON_NUM_THREADS", "1")
                .envs(job.env.iter().map(|(k, v)| (k, v)))
                .stdin(std::process::Stdio::null())
                .stdout(out)
                .stderr(err);
            let child = cmd.spawn().with_context(|| format!("starting {}", job.label))?;
            let line = format!("{}: in a process of its own on 1 thread (pid {})", job.label, child.id());
            crate::progress::say(&pb, quiet, format!("{line}, log {}", job.log.display()));
            running.push((job, child));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut still = Vec::new();
        for (job, mut child) in running {
            match child.try_wait().with_context(|| format!("waiting for {}", job.label))? {
                None => still.push((job, child)),
                Some(status) => {
                    let text = std::fs::read_to_string(&job.log).unwrap_or_default();
                    let last = text.lines().last().unwrap_or("").to_string();
                    pb.inc(1);
                    if status.success() {
                        crate::progress::say(&pb, quiet, last);
                        match then(&job) {
                            Ok(more) => {
                                pb.inc_length(more.len() as u64);
                                queue.extend(more);
                            }
                            Err(e) => failed.push(format!("after {}: {e:#}", job.label)),
                        }
                    } else {
                        failed.push(format!("{} failed ({status}; log {}): {last}", job.label, job.log.display()));
                    }
                }
            }
        }
        running = still;
    }
    pb.finish_and_clear();
    if let Some(first) = failed.first() {
        bail!("{first}{}", if failed.len() > 1 { format!(" (and {} more)", failed.len() - 1) } else { String::new() });
    }
    Ok(())
}

/// Makes seed `seed` of the study in `dir` for the run of `cfg`: shares (or remakes) the
/// upstream artifacts, trains BC, DQN and DCCL (keeping a policy finished with the same
/// config), evaluates, and writes `seed.json` last.
pub fn make_seed(
    cfg: &ExperimentConfig,
    dir: &Path,
    seed: u64,
    reseed: bool,
    force: bool,
    quiet: bool,
) -> Result<SeedFile> {
    let started = std::time::Instant::now();
    let fingerprint = seed_fingerprint(cfg, seed, reseed)?;
    let c = seed_config(cfg, dir, seed);
    let run = c.run();
    let _ = std::fs::remove_file(seed_file(dir, seed)); // a killed seed must not look finished
    let results = if reseed {
        // Every stage anew in the seed's folder, by `aod run` (the dataset is used as found).
        reseeded_run(dir, seed, &run.dir, force, quiet)?;
        crate::eval::results::EvalResults::load(&run.eval().results())?
    } else {
        let _lock = WriterLock::acquire(&run.dir)?;
        crate::outputs::prepare_run_dir(&run, MAKE_SEEDS, force)?;
        crate::fsutil::write_json_atomic(&run.config(), &c)?;
        let parent = cfg.run();
        for p in shared_paths(&parent, cfg) {
            let rel = p.strip_prefix(&parent.dir).context("shared artifacts lie in the run folder")?;
            link_tree(&p, &run.dir.join(rel))?;
        }
        let resume = begin_attempt(&run, &fingerprint, force)?;
        let opts = TrainOptions { out: None, resume, max_steps: None, force };
        for policy in [TrainedPolicy::Bc, TrainedPolicy::Dqn, TrainedPolicy::Dccl] {
            if finished_with(&c, policy) {
                continue;
            }
            // The run's own policy is this seed's when it was trained with this very config.
            let own = parent.policy(policy);
            if !force && seed == cfg.seed && own.is_finished() && same_config(&own.config(), &c, policy) {
                let _ = std::fs::remove_dir_all(run.policy(policy).dir);
                link_tree(&own.dir, &run.policy(policy).dir)?;
                continue;
            }
            if resume && !quiet && run.policy(policy).state().exists() {
                eprintln!("seed {seed}: {} continues from its last checkpoint", policy.name());
            }
            match policy {
                TrainedPolicy::Bc => bc_stage(&c, &opts, quiet).map(|_| ())?,
                TrainedPolicy::Dqn => dqn_stage(&c, &opts, quiet).map(|_| ())?,
                TrainedPolicy::Dccl => dccl_stage(&c, &opts, quiet).map(|_| ())?,
            }
        }
        let mut eval = EvalOptions::new(&c);
        (eval.speed_episodes, eval.record_episodes, eval.force) = (0, 0, force);
        evaluate(&c, &eval, quiet)?.results
    };
    let mut checkpoints = BTreeMap::new();
    for (policy, key) in [(TrainedPolicy::Dqn, "best_update"), (TrainedPolicy::Dccl, "best_step")] {
        let m: serde_json::Value = crate::fsutil::read_json_file(&run.policy(policy).metrics())?;
        let at = m[key].as_u64().unwrap_or(0);
        checkpoints.insert(policy.name().to_string(), (at, m["best_validation_map"].as_f64().unwrap_or(f64::NAN)));
    }
    let policies = results
        .policies
        .iter()
        .map(|(name, r)| (name.clone(), SeedFigures { map: r.map, gap_closed: r.gap_closed, mean_steps: r.mean_steps }))
        .collect();
    let file = SeedFile { seed, fingerprint, policies, checkpoints, seconds: started.elapsed().as_secs_f64() };
    crate::fsutil::write_json_atomic(&seed_file(dir, seed), &file)?;
    println!(
        "seed {seed}: {} in {:.0} s",
        ["original", "bc", "dqn", "dccl"]
            .iter()
            .filter_map(|p| file.policies.get(*p).map(|f| format!("{p} {:.4}", f.map)))
            .collect::<Vec<_>>()
            .join(", "),
        file.seconds
    );
    Ok(file)
}

/// A seed's attempt under way (`attempt.json` in its folder): the seed's fingerprint and the
/// build that makes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SeedAttempt {
    fingerprint: String,
    build: String,
}

/// Begins an attempt at the seed of `run` with `fingerprint`: whether its training stages
/// continue from their checkpoints, which they do when the attempt before, killed, was this
/// one (the same fingerprint, so the same config and upstream artifacts, and the same build,
/// so the same arithmetic) and `force` is off; each stage still checks its own checkpoint
/// against the config and its inputs, and refuses one made from others. Then it is this one.
fn begin_attempt(run: &RunDir, fingerprint: &str, force: bool) -> Result<bool> {
    let path = run.dir.join("attempt.json");
    let attempt = SeedAttempt { fingerprint: fingerprint.to_string(), build: env!("AOD_BUILD_ID").to_string() };
    let resume = !force && crate::fsutil::read_json_file::<SeedAttempt>(&path).is_ok_and(|a| a == attempt);
    crate::fsutil::write_json_atomic(&path, &attempt)?;
    Ok(resume)
}

/// `aod --seed <seed> run --out <run_dir>` on the study's config (`dir/config.json`), in a
/// child process with this one's threads, output and verbosity: every stage anew for the seed.
fn reseeded_run(dir: &Path, seed: u64, run_dir: &Path, force: bool, quiet: bool) -> Result<()> {
    let exe = std::env::current_exe().context("finding the aod binary to run a seed")?;
    let mut cmd = std::process::Command::new(exe);
    if quiet {
        cmd.arg("--quiet");
    }
    cmd.arg("--config").arg(dir.join("config.json")).args(["--seed", &seed.to_string(), "run"]);
    cmd.arg("--out").arg(run_dir);
    if force {
        cmd.arg("--force");
    }
    let status = cmd.status().with_context(|| format!("starting `aod run` for seed {seed}"))?;
    if !status.success() {
        bail!("`aod --seed {seed} run --out {}` failed ({status})", run_dir.display());
    }
    Ok(())
}

/// Whether `policy` of `c`'s run finished with `c`'s settings for it (its folder's `config.json`).
fn finished_with(c: &ExperimentConfig, policy: TrainedPolicy) -> bool {
    let files = c.run().policy(policy);
    files.is_finished() && same_config(&files.config(), c, policy)
}

/// Whether the config file at `path` trains `policy` as `c` does: the same seed and the same
/// sections it reads (the data, the detector, the environment, and BC's and DQN's settings for
/// `dqn`, or DCCL's and the step cap for `dccl`).
fn same_config(path: &Path, c: &ExperimentConfig, policy: TrainedPolicy) -> bool {
    let reads = |c: &ExperimentConfig| {
        let mut v = serde_json::json!({
            "seed": c.seed, "dataset": c.dataset, "detector": c.detector, "cache": c.cache,
            "heldout": c.heldout, "environment": c.environment,
        });
        match policy {
            TrainedPolicy::Bc => (v["policy"], v["bc"]) = (serde_json::json!(c.policy), serde_json::json!(c.bc)),
            TrainedPolicy::Dqn => {
                (v["policy"], v["bc"], v["dqn"]) =
                    (serde_json::json!(c.policy), serde_json::json!(c.bc), serde_json::json!(c.dqn));
            }
            TrainedPolicy::Dccl => (v["dccl"], v["max_steps"]) = (serde_json::json!(c.dccl), c.dqn.max_steps.into()),
        }
        v
    };
    ExperimentConfig::load(path).is_ok_and(|f| reads(&f) == reads(c))
}

/// Hard-links every file under `from` (a file or a folder) to the same place under `to`
/// (copies where a link cannot be made); a file at `to` that is not `from`'s is replaced (it
/// is the seed's own copy of an older artifact). The sources are never written: every stage
/// replaces its outputs by renaming, which unlinks the name only.
fn link_tree(from: &Path, to: &Path) -> Result<()> {
    if from.is_dir() {
        std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
        for entry in std::fs::read_dir(from).with_context(|| format!("reading {}", from.display()))? {
            let entry = entry.with_context(|| format!("reading {}", from.display()))?;
            link_tree(&entry.path(), &to.join(entry.file_name()))?;
        }
        return Ok(());
    }
    if let (Ok(a), Ok(b)) = (std::fs::metadata(from), std::fs::metadata(to)) {
        use std::os::unix::fs::MetadataExt;
        if (a.dev(), a.ino()) == (b.dev(), b.ino()) {
            return Ok(());
        }
        // The seed's copy of an artifact the run has since remade: replaced (the seed's own).
        std::fs::remove_file(to).with_context(|| format!("replacing {}", to.display()))?;
    }
    if std::fs::hard_link(from, to).is_err() {
        std::fs::copy(from, to).with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_runs_in_its_own_folder_and_keeps_a_policy_trained_with_its_settings_for_it() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = ExperimentConfig::default();
        let c = seed_config(&cfg, dir.path(), 3);
        assert_eq!((c.seed, c.run().dir), (3, dir.path().join("seed-3")));
        // The run's own config, saved as a policy folder's: the same settings for every policy
        // but the seed's.
        let path = dir.path().join("config.json");
        crate::fsutil::write_json_atomic(&path, &ExperimentConfig { seed: 3, ..cfg.clone() }).unwrap();
        for p in [TrainedPolicy::Bc, TrainedPolicy::Dqn, TrainedPolicy::Dccl] {
            assert!(same_config(&path, &c, p), "{p:?}: name and folder do not count");
        }
        // Another DQN reward: DQN is trained again, BC and DCCL are kept.
        let mut other = c.clone();
        other.dqn.stop_baseline = crate::config::StopBaseline::Running;
        assert!(same_config(&path, &other, TrainedPolicy::Bc));
        assert!(!same_config(&path, &other, TrainedPolicy::Dqn));
        assert!(same_config(&path, &other, TrainedPolicy::Dccl));
        // The step cap is DCCL's evaluation cap too; another seed is another policy everywhere.
        other.dqn.max_steps = 5;
        assert!(!same_config(&path, &other, TrainedPolicy::Dccl));
        let four = seed_config(&cfg, dir.path(), 4);
        for p in [TrainedPolicy::Bc, TrainedPolicy::Dqn, TrainedPolicy::Dccl] {
            assert!(!same_config(&path, &four, p), "{p:?}");
        }
    }

    #[test]
    fn linking_shares_the_files_and_replaces_a_stale_copy_without_touching_the_source() {
        let dir = tempfile::tempdir().unwrap();
        let (from, to) = (dir.path().join("from"), dir.path().join("to"));
        std::fs::create_dir_all(from.join("sub")).unwrap();
        std::fs::write(from.join("a.bin"), b"new").unwrap();
        std::fs::write(from.join("sub/b.bin"), b"b").unwrap();
        std::fs::create_dir_all(&to).unwrap();
        std::fs::write(to.join("a.bin"), b"stale").unwrap();
        link_tree(&from, &to).unwrap();
        assert_eq!(std::fs::read(to.join("a.bin")).unwrap(), b"new");
        assert_eq!(std::fs::read(to.join("sub/b.bin")).unwrap(), b"b");
        use std::os::unix::fs::MetadataExt;
        let ino = |p: &Path| std::fs::metadata(p).unwrap().ino();
        assert_eq!(ino(&from.join("a.bin")), ino(&to.join("a.bin")), "one file, two names");
        // Linking again changes nothing; the source was never written.
        link_tree(&from, &to).unwrap();
        assert_eq!(std::fs::read(from.join("a.bin")).unwrap(), b"new");
    }
}
