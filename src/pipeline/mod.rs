//! `aod run`: every stage in order into `runs/<exp>/`, driven by one table ([`STAGES`]).
//!
//! Each stage has a fingerprint: its name and format number, the binary's build identity
//! ([`BUILD_ID`]), the seed, the config sections it reads (for the report: the ablation tables
//! that exist), its upstream stages' fingerprints, and the content digests of their outputs. A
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
//! matches; the other stages start over (every stage writes its outputs under temporary names
//! and renames them, and its finished marker last, so no later stage reads a half-written
//! artifact, and the same seed gives the same numbers). `--from STAGE` reruns that stage and
//! those after it.

mod stages;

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
        "seed": cfg.seed,
        "up": up,
        "inputs": inputs,
        "reads": (def.reads)(cfg, run)?,
    });
    if let Some(tag) = (def.encoder_levels)(cfg).and_then(crate::policy::encoder::layout_tag) {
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

/// Runs every stage of [`STAGES`] for `cfg` that is not current (and every one from `from` on),
/// holding the run folder's lock; `force` lets the stages replace what aod did not make in their
/// places (never a dataset: see the dataset stage).
pub fn run_all(cfg: &ExperimentConfig, from: Option<RunStage>, force: bool, quiet: bool) -> Result<RunSummary> {
    let run = cfg.run();
    let _lock = crate::outputs::WriterLock::acquire(&run.dir)?;
    crate::outputs::prepare_run_dir(&run, "aod run", force)?;
    std::fs::create_dir_all(run.stages()).with_context(|| format!("creating {}", run.stages().display()))?;
    // The effective config (seed and --out applied), for reference and for the stages' commands.
    crate::fsutil::write_json_atomic(&run.config(), cfg)?;
    let from = from.map(|s| STAGES.iter().position(|d| d.stage == s).expect("every stage is listed"));
    let started = Instant::now();
    let mut summary = RunSummary { ran: Vec::new(), skipped: Vec::new(), seconds: 0.0, check_seconds: 0.0 };
    let mut fps: Vec<String> = Vec::with_capacity(STAGES.len());
    for (i, def) in STAGES.iter().enumerate() {
        let name = def.stage.name();
        // After the stages before it ran or were found current: their stamps are final.
        fps.push(fingerprint_of(&STAGES, i, &fps, cfg, &run)?);
        let fp = &fps[i];
        let label = format!("[{}/{}] {name}", i + 1, STAGES.len());
        crate::progress::set_stage(&label);
        // Forced by --from (a changed input changes the fingerprint).
        let forced = from.is_some_and(|f| i >= f);
        let t_check = Instant::now();
        let current = !forced && is_current(def, cfg, &run, fp);
        summary.check_seconds += t_check.elapsed().as_secs_f64();
        if current {
            if !quiet {
                eprintln!("{label}: up to date, skipped");
            }
            summary.skipped.push(def.stage);
            continue;
        }
        let (stamp_path, started_path) = (run.stamp(name), run.started_stamp(name));
        let resume = read_stamp(&started_path).is_some_and(|s| &s.fingerprint == fp);
        let _ = std::fs::remove_file(&stamp_path);
        let t0 = Instant::now();
        let stamp =
            Stamp { stage: name.into(), fingerprint: fp.clone(), seconds: 0.0, found: false, outputs: BTreeMap::new() };
        crate::fsutil::write_json_atomic(&started_path, &stamp)?;
        if !quiet {
            eprintln!("{label}{}", if resume { ": resuming" } else { "" });
        }
        let ctx = stages::StageContext { cfg, run: &run, resume, fingerprint: fp, forced, force, quiet };
        let found =
            (def.run)(&ctx).with_context(|| format!("stage {name} of `aod run` failed; run it again to continue"))?;
        let t_check = Instant::now();
        let outputs = output_digests(def, cfg, &run).with_context(|| {
            format!(
                "stage {name} of `aod run` finished without all its outputs: {:?} {:?}",
                (def.outputs)(cfg, &run),
                (def.markers)(cfg, &run)
            )
        })?;
        summary.check_seconds += t_check.elapsed().as_secs_f64();
        let stamp = Stamp { seconds: t0.elapsed().as_secs_f64(), found, outputs, ..stamp };
        crate::fsutil::write_json_atomic(&stamp_path, &stamp)?;
        let _ = std::fs::remove_file(&started_path);
        summary.ran.push(def.stage);
    }
    crate::progress::set_stage("");
    summary.seconds = started.elapsed().as_secs_f64();
    Ok(summary)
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
