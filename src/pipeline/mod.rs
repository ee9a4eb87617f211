//! `aod run`: every stage in order into `runs/<exp>/`, driven by one table ([`STAGES`]).
//!
//! Each stage has a fingerprint: its name and format number, the binary's build identity
//! ([`BUILD_ID`]), the master seed (not the dataset's: its seed is `dataset.seed`, in its
//! section), the config sections it reads (for the report: the ablation tables and the seed
//! study's summary that exist), its upstream stages' fingerprints, and the content digests of their outputs. A
//! finished stage writes `stages/<stage>.json` with its fingerprint and the content digest
//! ([`crate::fsutil::digest_path`], BLAKE3) of every output it lists. A stage is **current**
//! when that stamp holds its fingerprint **and** every output exists with the recorded
//! content; a current stage is skipped. So deleting or editing any artifact, image or
//! annotation reruns its stage, and then exactly the stages that read what changed: a stage
//! whose rerun gives the same content (a DQN trained again: weights compare by their tensors;
//! a cache rebuilt) leaves its readers current.
//!
//! Before a stage starts, `stages/<stage>.started.json` records the fingerprint too: after a
//! kill, the detector and behaviour cloning resume from their last epoch checkpoint when it
//! matches, DQN and DCCL from their last evaluation's; the other stages start over (every stage writes
//! its outputs under temporary names and renames them, and its finished marker last, so no
//! later stage reads a half-written artifact, and the same seed gives the same numbers).
//! `--from STAGE` reruns that stage and those that read it, directly or not.
//!
//! A stage with a command of its own ([`StageDef::detached`]: DCCL) runs as a child process of
//! `aod run` beside the stages after it that do not read it (behaviour cloning and DQN), each
//! on half the threads (two single-thread trainings side by side make more of 2 cores than one
//! on 2 threads); the first stage that reads it waits for it. The child writes under the run
//! folder's lock, handed over by `aod run` ([`crate::outputs::handoff_env`]), and exits when
//! `aod run` does. Thread counts do not change the numbers, so the results are those of the
//! stages one after another.

mod stages;
pub mod table2;

pub use stages::{RunStage, STAGES, StageDef};

use crate::artifacts::RunDir;
use crate::config::ExperimentConfig;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

/// The binary's build identity: a checksum of the sources it was built from (`build.rs`), so
/// that a code change makes every stage of `aod run` stale.
pub const BUILD_ID: &str = env!("AOD_BUILD_ID");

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
    /// The content digest of every output, by path.
    #[serde(default)]
    outputs: BTreeMap<String, String>,
}

/// What [`run_all`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Stages run.
    pub ran: Vec<RunStage>,
    /// Stages skipped as current.
    pub skipped: Vec<RunStage>,
    /// Wall time in seconds.
    pub seconds: f64,
    /// Of which spent hashing outputs to check them (the content digests).
    pub check_seconds: f64,
}

/// The fingerprint of stage `i` of `table` for `cfg` in `run`, given the fingerprints `done`
/// of the stages before it; it covers the output digests its upstream stages' stamps record.
fn fingerprint_of(
    table: &[StageDef],
    i: usize,
    done: &[String],
    cfg: &ExperimentConfig,
    run: &RunDir,
) -> Result<String> {
    let def = &table[i];
    let at = |u: &RunStage| table.iter().position(|d| d.stage == *u).expect("upstream stages come first");
    let up: Vec<&String> = def.upstream.iter().map(|u| &done[at(u)]).collect();
    let inputs: Vec<BTreeMap<String, String>> =
        def.upstream.iter().map(|u| read_stamp(&run.stamp(u.name())).map(|s| s.outputs).unwrap_or_default()).collect();
    let mut key = json!({
        "stage": def.stage.name(),
        "format": def.format,
        "build": BUILD_ID,
        // The dataset is `dataset.seed`'s (in its reads), whatever the master seed.
        "seed": (def.stage != RunStage::Dataset).then_some(cfg.seed),
        "up": up,
        "inputs": inputs,
        "reads": (def.reads)(cfg, run)?,
    });
    if let Some(tag) =
        (def.encoder_levels)(cfg).and_then(|l| crate::policy::encoder::layout_tag(l, cfg.policy.deeper_levels))
    {
        key["encoder"] = json!(tag);
    }
    Ok(crate::fsutil::fingerprint(&key))
}

/// The fingerprint of every stage of `table`, in order, for `cfg` and the run folder `run`, as
/// the stamps on disk stand.
pub fn fingerprints(table: &[StageDef], cfg: &ExperimentConfig, run: &RunDir) -> Result<Vec<String>> {
    let mut done: Vec<String> = Vec::with_capacity(table.len());
    for i in 0..table.len() {
        let fp = fingerprint_of(table, i, &done, cfg, run)?;
        done.push(fp);
    }
    Ok(done)
}

/// The content digest of every output of `def`, by path (of a weights file, its tensors';
/// of a folder, every file's); `None` when one of them or of its markers is missing.
fn output_digests(def: &StageDef, cfg: &ExperimentConfig, run: &RunDir) -> Option<BTreeMap<String, String>> {
    if !(def.markers)(cfg, run).iter().all(|p| p.exists()) {
        return None;
    }
    let outputs: Vec<PathBuf> = (def.outputs)(cfg, run);
    outputs
        .iter()
        .map(|p| {
            let digest = if p.extension().is_some_and(|e| e == "bpk") {
                crate::provenance::weights_digest(p)
            } else {
                crate::fsutil::digest_path(p)
            };
            Some((p.display().to_string(), p.exists().then(|| digest.ok()).flatten()?))
        })
        .collect()
}

/// Whether `def`'s stamp in `run` holds `fingerprint` and all its outputs exist with the
/// content it recorded.
pub fn is_current(def: &StageDef, cfg: &ExperimentConfig, run: &RunDir, fingerprint: &str) -> bool {
    let Some(stamp) = read_stamp(&run.stamp(def.stage.name())) else { return false };
    stamp.fingerprint == fingerprint && output_digests(def, cfg, run).is_some_and(|d| d == stamp.outputs)
}

fn read_stamp(path: &std::path::Path) -> Option<Stamp> {
    std::fs::read(path).ok().and_then(|b| serde_json::from_slice::<Stamp>(&b).ok())
}

/// A stage running as a child process (see the module doc).
struct Detached {
    /// Its row in the table.
    i: usize,
    child: std::process::Child,
    started: Instant,
    stamp: Stamp,
    log: PathBuf,
}

/// Runs every stage of [`STAGES`] for `cfg` that is not current (and every one from `from` on
/// that reads it), up to `until` and no further when given, holding the run folder's lock;
/// `force` lets the stages replace what aod did not make in their places (never a dataset: see
/// the dataset stage).
pub fn run_all(
    cfg: &ExperimentConfig,
    from: Option<RunStage>,
    until: Option<RunStage>,
    force: bool,
    quiet: bool,
) -> Result<RunSummary> {
    let run = cfg.run();
    let _lock = crate::outputs::WriterLock::acquire(&run.dir)?;
    crate::outputs::prepare_run_dir(&run, "aod run", force)?;
    std::fs::create_dir_all(run.stages()).with_context(|| format!("creating {}", run.stages().display()))?;
    // The effective config (seed and --out applied), for reference and for the stages' commands.
    crate::fsutil::write_json_atomic(&run.config(), cfg)?;
    let forced_stages: Vec<RunStage> =
        from.map(|f| std::iter::once(f).chain(downstream(&STAGES, f)).collect()).unwrap_or_default();
    let started = Instant::now();
    let mut summary = RunSummary { ran: Vec::new(), skipped: Vec::new(), seconds: 0.0, check_seconds: 0.0 };
    let mut fps: Vec<String> = Vec::with_capacity(STAGES.len());
    // Threads: a detached stage takes half, the stages beside it the rest.
    let threads = rayon::current_num_threads();
    let (child_threads, own_threads) = (threads / 2, threads - threads / 2);
    let mut detached: Vec<Detached> = Vec::new();
    for (i, def) in STAGES.iter().enumerate() {
        let name = def.stage.name();
        // A stage that reads a detached one waits for it.
        let (wait, keep): (Vec<Detached>, Vec<Detached>) =
            detached.into_iter().partition(|d| def.upstream.contains(&STAGES[d.i].stage));
        detached = keep;
        for d in wait {
            finish_detached(d, cfg, &run, &mut summary, quiet)?;
        }
        // After the stages before it ran or were found current: their stamps are final.
        fps.push(fingerprint_of(&STAGES, i, &fps, cfg, &run)?);
        let fp = &fps[i];
        let label = format!("[{}/{}] {name}", i + 1, STAGES.len());
        crate::progress::set_stage(&label);
        let forced = forced_stages.contains(&def.stage);
        let t_check = Instant::now();
        let current = !forced && is_current(def, cfg, &run, fp);
        summary.check_seconds += t_check.elapsed().as_secs_f64();
        if current {
            if !quiet {
                eprintln!("{label}: up to date, skipped");
            }
            summary.skipped.push(def.stage);
            if until == Some(def.stage) {
                break;
            }
            continue;
        }
        let (stamp_path, started_path) = (run.stamp(name), run.started_stamp(name));
        let resume = read_stamp(&started_path).is_some_and(|s| &s.fingerprint == fp);
        let _ = std::fs::remove_file(&stamp_path);
        let t0 = Instant::now();
        let stamp =
            Stamp { stage: name.into(), fingerprint: fp.clone(), seconds: 0.0, found: false, outputs: BTreeMap::new() };
        crate::fsutil::write_json_atomic(&started_path, &stamp)?;
        if let Some(args) = def.detached.filter(|_| child_threads >= 1) {
            let log = run.stages().join(format!("{name}.log"));
            let child = spawn_stage(args, &run, force, resume, child_threads, &log, quiet)?;
            if !quiet {
                eprintln!(
                    "{label}{}: in a process of its own on {child_threads} thread(s) beside the next stages (pid {}, log {})",
                    resume_note(def.stage, resume),
                    child.id(),
                    log.display()
                );
            }
            detached.push(Detached { i, child, started: t0, stamp, log });
            if until == Some(def.stage) {
                break;
            }
            continue;
        }
        if !quiet {
            eprintln!("{label}{}", resume_note(def.stage, resume));
        }
        let ctx = stages::StageContext { cfg, run: &run, resume, fingerprint: fp, forced, force, quiet };
        let go = || (def.run)(&ctx);
        let found = if detached.is_empty() {
            go()
        } else {
            let pool =
                rayon::ThreadPoolBuilder::new().num_threads(own_threads).build().context("building a thread pool")?;
            pool.install(go)
        }
        .with_context(|| format!("stage {name} of `aod run` failed; run it again to continue"))?;
        finish_stage(i, stamp, t0, found, cfg, &run, &mut summary)?;
        if until == Some(def.stage) {
            break;
        }
    }
    for d in detached {
        finish_detached(d, cfg, &run, &mut summary, quiet)?;
    }
    crate::progress::set_stage("");
    summary.seconds = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// Stage `i` finished (from `t0`; `found` its output in place): its outputs' digests into its
/// stamp, the started stamp gone.
fn finish_stage(
    i: usize,
    stamp: Stamp,
    t0: Instant,
    found: bool,
    cfg: &ExperimentConfig,
    run: &RunDir,
    summary: &mut RunSummary,
) -> Result<()> {
    let def = &STAGES[i];
    let name = def.stage.name();
    let t_check = Instant::now();
    let outputs = output_digests(def, cfg, run).with_context(|| {
        format!(
            "stage {name} of `aod run` finished without all its outputs: {:?} {:?}",
            (def.outputs)(cfg, run),
            (def.markers)(cfg, run)
        )
    })?;
    summary.check_seconds += t_check.elapsed().as_secs_f64();
    let stamp = Stamp { seconds: t0.elapsed().as_secs_f64(), found, outputs, ..stamp };
    crate::fsutil::write_json_atomic(&run.stamp(name), &stamp)?;
    let _ = std::fs::remove_file(run.started_stamp(name));
    summary.ran.push(def.stage);
    Ok(())
}

/// What the line that starts a stage adds after a kill (`resume`: its started stamp matches):
/// whether it continues its checkpoint or starts over.
fn resume_note(stage: RunStage, resume: bool) -> &'static str {
    match (resume, stages::resumes(stage)) {
        (false, _) => "",
        (true, true) => ": resuming",
        (true, false) => ": killed before, starting over",
    }
}

/// Starts `aod <args>` on the run's effective config as a child process on `threads` threads
/// (with `--resume` when `resume`), its output into `log` (its progress too, unless `quiet`: a
/// line per epoch or evaluation), holding this process's lock of the run folder.
fn spawn_stage(
    args: &[&str],
    run: &RunDir,
    force: bool,
    resume: bool,
    threads: usize,
    log: &std::path::Path,
    quiet: bool,
) -> Result<std::process::Child> {
    let exe = std::env::current_exe().context("finding the aod binary to run a stage")?;
    let out = std::fs::File::create(log).with_context(|| format!("writing {}", log.display()))?;
    let err = out.try_clone().with_context(|| format!("writing {}", log.display()))?;
    let mut cmd = std::process::Command::new(exe);
    if quiet {
        cmd.arg("--quiet");
    }
    cmd.arg("--config").arg(run.config()).args(args);
    if force {
        cmd.arg("--force");
    }
    if resume {
        cmd.arg("--resume");
    }
    cmd.envs(crate::outputs::handoff_env(&run.dir)?)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .stdin(std::process::Stdio::null())
        .stdout(out)
        .stderr(err);
    cmd.spawn().with_context(|| format!("starting `aod {}`", args.join(" ")))
}

/// Waits for a detached stage; its summary line (the log's last) printed, its stamp written.
fn finish_detached(
    mut d: Detached,
    cfg: &ExperimentConfig,
    run: &RunDir,
    summary: &mut RunSummary,
    quiet: bool,
) -> Result<()> {
    let name = STAGES[d.i].stage.name();
    let status = d.child.wait().with_context(|| format!("waiting for stage {name}"))?;
    let text = std::fs::read_to_string(&d.log).unwrap_or_default();
    let last = text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string();
    if !status.success() {
        anyhow::bail!(
            "stage {name} of `aod run` failed ({status}; its log {}): {last}; run it again to continue",
            d.log.display()
        );
    }
    if !quiet {
        eprintln!("[{}/{}] {name}: done", d.i + 1, STAGES.len());
    }
    println!("{last}");
    finish_stage(d.i, d.stamp, d.started, false, cfg, run, summary)
}

/// The stages that `stage` feeds, directly or through others, in table order.
pub fn downstream(table: &[StageDef], stage: RunStage) -> Vec<RunStage> {
    let mut out = vec![stage];
    for def in table {
        if def.upstream.iter().any(|u| out.contains(u)) && !out.contains(&def.stage) {
            out.push(def.stage);
        }
    }
    out.remove(0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn a_new_or_changed_seed_summary_makes_the_report_stage_stale() {
        let root = tempfile::tempdir().unwrap();
        let run = RunDir::new(root.path());
        let report = STAGES.iter().find(|d| d.stage == RunStage::Report).unwrap();
        let cfg = ExperimentConfig::default();
        let without = (report.reads)(&cfg, &run).unwrap();
        assert_eq!(without, json!({ "ablations": {} }), "a run without a study reads as before");
        crate::fsutil::write_json_atomic(&run.dir.join("seeds/summary.json"), &json!({ "seeds": [0, 1] })).unwrap();
        let with = (report.reads)(&cfg, &run).unwrap();
        assert_ne!(with, without);
        crate::fsutil::write_json_atomic(&run.dir.join("seeds/summary.json"), &json!({ "seeds": [0, 1, 3] })).unwrap();
        let after = (report.reads)(&cfg, &run).unwrap();
        assert_ne!(after, with);
        assert_eq!(after["ablations"], without["ablations"]);
    }

    #[test]
    fn an_edited_or_deleted_output_makes_its_stage_stale_and_its_readers_fingerprints_change() {
        let root = tempfile::tempdir().unwrap();
        let mut cfg = ExperimentConfig { runs_dir: root.path().join("runs"), ..ExperimentConfig::default() };
        cfg.dataset.dir = root.path().join("ds");
        let ds = &cfg.dataset.dir;
        std::fs::create_dir_all(ds.join("images/a")).unwrap();
        for f in ["annotations.json", "grid.json", "split.json"] {
            std::fs::write(ds.join(f), "{}").unwrap();
        }
        std::fs::write(ds.join("images/a/0_0_0.png"), [1u8, 2]).unwrap();
        std::fs::write(ds.join("images/a/0_0_1.png"), [3u8]).unwrap();
        let run = cfg.run();
        std::fs::create_dir_all(run.stages()).unwrap();
        let def = &STAGES[0];
        assert_eq!(def.stage, RunStage::Dataset);
        let fp = fingerprints(&STAGES, &cfg, &run).unwrap();
        let outputs = output_digests(def, &cfg, &run).unwrap();
        let stamp = Stamp { stage: "dataset".into(), fingerprint: fp[0].clone(), seconds: 0.0, found: false, outputs };
        crate::fsutil::write_json_atomic(&run.stamp("dataset"), &stamp).unwrap();
        assert!(is_current(def, &cfg, &run, &fp[0]));
        // The detector's fingerprint covers the dataset's recorded content.
        let with_stamp = fingerprints(&STAGES, &cfg, &run).unwrap();
        assert_eq!(with_stamp[0], fp[0]);
        assert_ne!(with_stamp[1], fp[1]);
        // Two images' bytes swapped: stale; swapped back: current.
        std::fs::write(ds.join("images/a/0_0_0.png"), [3u8]).unwrap();
        std::fs::write(ds.join("images/a/0_0_1.png"), [1u8, 2]).unwrap();
        assert!(!is_current(def, &cfg, &run, &fp[0]));
        std::fs::write(ds.join("images/a/0_0_0.png"), [1u8, 2]).unwrap();
        std::fs::write(ds.join("images/a/0_0_1.png"), [3u8]).unwrap();
        assert!(is_current(def, &cfg, &run, &fp[0]));
        // An annotation file deleted: stale.
        std::fs::remove_file(ds.join("split.json")).unwrap();
        assert!(!is_current(def, &cfg, &run, &fp[0]));
    }

    #[test]
    fn bumping_a_stage_format_changes_its_fingerprint_and_its_dependents_only() {
        let cfg = ExperimentConfig::default();
        let run = RunDir::new(Path::new("no-such-run-folder"));
        let before = fingerprints(&STAGES, &cfg, &run).unwrap();
        for (i, def) in STAGES.iter().enumerate() {
            let mut table = STAGES.to_vec();
            table[i].format += 1;
            let after = fingerprints(&table, &cfg, &run).unwrap();
            let dependents = downstream(&STAGES, def.stage);
            for (j, other) in STAGES.iter().enumerate() {
                let changed = before[j] != after[j];
                let expected = j == i || dependents.contains(&other.stage);
                assert_eq!(changed, expected, "bumping {} changes {}: {changed}", def.stage.name(), other.stage.name());
            }
        }
        // The cache feeds everything but the dataset and the detector.
        let cache = downstream(&STAGES, RunStage::Cache);
        assert_eq!(cache.len(), STAGES.len() - 3);
        assert!(!cache.contains(&RunStage::Detector));
    }

    #[test]
    fn a_config_section_changes_the_stages_that_read_it() {
        let run = RunDir::new(Path::new("no-such-run-folder"));
        let cfg = ExperimentConfig::default();
        let mut other = cfg.clone();
        other.dccl.mu_rate *= 2.0;
        let (a, b) = (fingerprints(&STAGES, &cfg, &run).unwrap(), fingerprints(&STAGES, &other, &run).unwrap());
        let changed: Vec<&str> =
            STAGES.iter().zip(a.iter().zip(&b)).filter(|(_, (x, y))| x != y).map(|(d, _)| d.stage.name()).collect();
        assert_eq!(changed, ["dccl", "eval", "report"]);
    }

    #[test]
    fn multi_level_policies_carry_the_encoder_layout_in_their_fingerprint() {
        let run = RunDir::new(Path::new("no-such-run-folder"));
        let mut cfg = ExperimentConfig::default();
        cfg.policy.feature_levels = 1;
        let one = fingerprints(&STAGES, &cfg, &run).unwrap();
        cfg.policy.feature_levels = 2;
        let two = fingerprints(&STAGES, &cfg, &run).unwrap();
        let bc = STAGES.iter().position(|d| d.stage == RunStage::Bc).unwrap();
        assert_ne!(one[bc], two[bc]);
        assert_eq!(one[..bc], two[..bc], "the stages before bc do not read the policy section");
    }

    #[test]
    fn the_reports_fingerprint_covers_the_ablation_tables_that_exist() {
        let root = tempfile::tempdir().unwrap();
        let cfg = ExperimentConfig { runs_dir: root.path().to_path_buf(), ..ExperimentConfig::default() };
        let run = cfg.run();
        let report = STAGES.iter().position(|d| d.stage == RunStage::Report).unwrap();
        let before = fingerprints(&STAGES, &cfg, &run).unwrap();
        let table = run.study("hparams").table();
        crate::fsutil::write_atomic(&table, b"{\"study\": \"hparams\"}").unwrap();
        let after = fingerprints(&STAGES, &cfg, &run).unwrap();
        assert_ne!(before[report], after[report]);
        assert_eq!(before[..report], after[..report]);
    }
}
