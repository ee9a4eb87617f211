//! What the three training loops (the detector, behaviour cloning and Double DQN) share about
//! their run folder: atomic checkpoints of burn records, loading them back with one error
//! wording, the stop on a non-finite loss, the CSV log, and the finished marker.
//!
//! The loops themselves stay written out in full in their own files; this module only holds
//! the file handling they would otherwise each repeat. It sits below the stages: it knows burn,
//! files and CSV, and nothing of detectors, policies or configs.
//!
//! - Checkpoints: [`save_module_atomic`] and [`save_optimizer_atomic`] write beside the final
//!   path under a temporary name, then rename, so a kill never leaves a half-written `.bpk`.
//! - Resume: [`load_module`] and [`load_optimizer`] say `loading {path}: {burn's error}`.
//! - The finished marker: a stage's caller writes `metrics.json` once training and evaluation
//!   are done. Each loop calls [`clear_finished_marker`] before it writes anything, so a run
//!   killed half-way never looks finished (to `aod ablate`, say, which reuses finished folders).
//! - [`MetricsLog`]: `train_log.csv`, a header then one row per step (or per logged update);
//!   a value not measured at a row is an empty cell. Resumed, it drops the rows a killed run
//!   logged after its last checkpoint, so the log has each step once. Beside it,
//!   `events.out.tfevents.aod` holds the same rows as TensorBoard scalars ([`events`]).
//! - The resumed config: [`check_resume_config`] compares the config a checkpoint was made
//!   with (its folder's `config.json`) with the current one, field by field, and refuses a
//!   difference in a setting that changes the result, naming the field. Each loop says which
//!   fields may differ ([`ResumeRules`]); everything else must be equal.
//! - [`tensor_digest`]: a weights file's tensors (names, dtypes, shapes, data) as one BLAKE3
//!   digest, the same for the same weights whatever the file's parameter ids and tensor order.

pub mod events;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use serde_json::Value;
use std::fmt::Debug;
use std::fs::File;
use std::path::{Path, PathBuf};

/// Removes the finished marker `metrics` (the stage's `metrics.json`) if present. A training
/// loop calls it before it writes its first file: until the caller writes the marker again
/// after training, the folder reads as unfinished.
pub fn clear_finished_marker(metrics: &Path) -> Result<()> {
    remove_marker(metrics, "the finished marker")
}

/// Removes the checkpoint marker `state` (`state.json`, which says the epoch checkpoint beside
/// it is complete) if present. A training loop that starts from the beginning calls it first:
/// until its own first checkpoint, a kill must leave nothing to resume, or the continued run
/// would take up an earlier run's checkpoint (one trained on a dataset since changed, say:
/// the config check cannot see that) as its own.
pub fn clear_checkpoint_marker(state: &Path) -> Result<()> {
    remove_marker(state, "the checkpoint marker")
}

fn remove_marker(path: &Path, what: &str) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {what} {}", path.display()))
        }
        _ => Ok(()),
    }
}

/// The temporary name `path` is written under: `.{file name}.tmp` in the same folder, so the
/// rename into place stays on one file system.
fn temporary_path(path: &Path) -> PathBuf {
    let name = path.file_name().map_or_else(|| "checkpoint".into(), |n| n.to_string_lossy());
    path.with_file_name(format!(".{name}.tmp"))
}

/// Writes `path` atomically: `save` writes the temporary path it is given, which is then
/// renamed to `path`. A failed save leaves no temporary file behind.
pub fn save_atomic_with<E: Debug>(path: &Path, save: impl FnOnce(&Path) -> Result<(), E>) -> Result<()> {
    let tmp = temporary_path(path);
    if let Err(e) = save(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        bail!("saving {}: {e:?}", path.display());
    }
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} into place", path.display()))
}

/// Saves `module`'s weights (burnpack) to `path` atomically, BatchNorm running statistics
/// included as they are after the last forward pass.
///
/// burn keeps a running statistic's latest update aside until the next update or a `valid()`
/// merges it, and a save reads the merged value only: saved as it is, the file would hold the
/// statistics of one training step before, so a model loaded back (for the cache, a resumed
/// run, the evaluation) would differ from the one trained. `valid()` merges it (in the shared
/// state every clone of `module` sees) without changing the training: the next training step
/// would have merged it first too.
pub fn save_module_atomic<M: Module>(module: M, path: &Path) -> Result<()> {
    let _ = module.valid();
    save_atomic_with(path, |tmp| module.save_file(tmp))
}

/// Saves the optimizer's state (burnpack) to `path` atomically.
pub fn save_optimizer_atomic(optim: &ModuleOptimizer, path: &Path) -> Result<()> {
    save_atomic_with(path, |tmp| optim.save(tmp))
}

/// The best checkpoint of a run by its validation figure, and when it was taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestCheckpoint {
    /// The best validation figure so far (NaN before the first).
    pub value: f64,
    /// The step or update it was measured at.
    pub at: usize,
}

impl Default for BestCheckpoint {
    fn default() -> Self {
        Self { value: f64::NAN, at: 0 }
    }
}

impl BestCheckpoint {
    /// Saves `module` to `path` when `value`, measured at `at`, beats the best so far (the
    /// first always does).
    pub fn offer<M: Module>(&mut self, value: f64, at: usize, module: M, path: &Path) -> Result<()> {
        if value > self.value || self.value.is_nan() {
            *self = Self { value, at };
            save_module_atomic(module, path)?;
        }
        Ok(())
    }
}

/// `report` as JSON with a `scenarios` section: the scenarios the stage `learned_on` and those it
/// `chose_on` (its checkpoint), by name, so that a reader (and a test) can check that no
/// training stage read a val or test scenario.
pub fn with_scenarios<T: serde::Serialize>(
    report: &T,
    learned_on: &[String],
    chose_on: &[String],
) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(report).context("serialising the report")?;
    let obj = v.as_object_mut().context("a report is a JSON object")?;
    obj.insert("scenarios".into(), serde_json::json!({ "learned_on": learned_on, "chose_on": chose_on }));
    Ok(v)
}

/// Loads `path`'s weights into `module` (built with the same architecture).
pub fn load_module<M: Module>(module: M, path: &Path) -> Result<M> {
    load_module_hinted(module, path, "")
}

/// [`load_module`] with `hint` appended to the error (what a mismatch likely means).
pub fn load_module_hinted<M: Module>(module: M, path: &Path, hint: &str) -> Result<M> {
    module.try_load_file(path).map_err(|e| anyhow::anyhow!("loading {}: {e:?}{hint}", path.display()))
}

/// Loads the optimizer state of `path` into `optim`.
pub fn load_optimizer(optim: ModuleOptimizer, path: &Path) -> Result<ModuleOptimizer> {
    optim.load(path).map_err(|e| anyhow::anyhow!("loading {}: {e:?}", path.display()))
}

/// Stops training when `loss` is NaN or infinite, with the message `message(loss)` (which
/// should say where the last good checkpoint is).
pub fn check_finite(loss: f32, message: impl FnOnce(f32) -> String) -> Result<()> {
    if !loss.is_finite() {
        bail!(message(loss));
    }
    Ok(())
}

/// The fields of a stage's config that may differ between the checkpoint a run resumes from
/// and the current config. Every other field must be equal: a difference would give weights
/// that neither config makes. A rule names a dotted path (`dqn`, `detector.nms_iou`); a section
/// frees everything under it. Settings that are not in the config (`-q`, `-v`, progress bars,
/// `--out`) never matter.
#[derive(Debug, Clone, Copy)]
pub struct ResumeRules {
    /// Sections and fields the stage's weights do not depend on (other stages' settings, where
    /// the run folder is, settings applied after training).
    pub free: &'static [&'static str],
    /// Numbers that may grow but not shrink: the epoch count, so that a resumed run can train
    /// longer.
    pub may_grow: &'static [&'static str],
}

impl ResumeRules {
    fn covers(rules: &[&str], path: &str) -> bool {
        rules.iter().any(|r| {
            path.strip_prefix(r).is_some_and(|rest| rest.is_empty() || rest.starts_with('.') || rest.starts_with('['))
        })
    }
}

/// One setting whose value differs between the checkpoint's config and the current one.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigChange {
    /// Its dotted path, with `[i]` for an array element (`bc.learning_rate`,
    /// `detector.backbone_channels[2]`).
    pub path: String,
    /// Its value when the checkpoint was made (`None`: absent).
    pub was: Option<Value>,
    /// Its value now (`None`: absent).
    pub now: Option<Value>,
    /// It may grow, and shrank.
    pub grow_only: bool,
}

impl std::fmt::Display for ConfigChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show = |v: &Option<Value>| v.as_ref().map_or_else(|| "absent".to_string(), Value::to_string);
        write!(f, "{} was {} when the checkpoint was made and is {} now", self.path, show(&self.was), show(&self.now))?;
        if self.grow_only {
            write!(f, " (it may grow, not shrink)")?;
        }
        Ok(())
    }
}

impl ConfigChange {
    fn shrinks(&self) -> bool {
        match (&self.was, &self.now) {
            (Some(Value::Number(a)), Some(Value::Number(b))) => b.as_f64().zip(a.as_f64()).is_some_and(|(b, a)| b < a),
            _ => false,
        }
    }
}

/// The settings that differ between `saved` (the checkpoint's config as JSON) and `current`,
/// in key order, leaving out what `rules` allows: a free path, or a
/// may-grow number that grew. Objects are compared key by key and arrays of one length element
/// by element, so a change is named down to its field.
pub fn config_changes(saved: &Value, current: &Value, rules: &ResumeRules) -> Vec<ConfigChange> {
    fn walk(path: &str, was: Option<&Value>, now: Option<&Value>, rules: &ResumeRules, out: &mut Vec<ConfigChange>) {
        if ResumeRules::covers(rules.free, path) && !path.is_empty() {
            return;
        }
        let join = |key: &str| if path.is_empty() { key.to_string() } else { format!("{path}.{key}") };
        match (was, now) {
            (Some(Value::Object(a)), Some(Value::Object(b))) => {
                for (key, va) in a {
                    walk(&join(key), Some(va), b.get(key), rules, out);
                }
                for (key, vb) in b.iter().filter(|(k, _)| !a.contains_key(*k)) {
                    walk(&join(key), None, Some(vb), rules, out);
                }
            }
            (Some(Value::Array(a)), Some(Value::Array(b))) if a.len() == b.len() => {
                for (i, (va, vb)) in a.iter().zip(b).enumerate() {
                    walk(&format!("{path}[{i}]"), Some(va), Some(vb), rules, out);
                }
            }
            (a, b) if a != b => {
                let mut change =
                    ConfigChange { path: path.to_string(), was: a.cloned(), now: b.cloned(), grow_only: false };
                let numbers = matches!((a, b), (Some(Value::Number(_)), Some(Value::Number(_))));
                if ResumeRules::covers(rules.may_grow, path) && numbers {
                    if !change.shrinks() {
                        return;
                    }
                    change.grow_only = true;
                }
                out.push(change);
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(saved), Some(current), rules, &mut out);
    out
}

/// Refuses to resume `dir` when `current` (the config now, as JSON) differs from `saved` (the
/// one the checkpoint was made with) in a setting `rules` does not allow to differ; the error
/// names every such setting with both values.
pub fn check_resume_config(dir: &Path, saved: &Value, current: &Value, rules: &ResumeRules) -> Result<()> {
    let changes = config_changes(saved, current, rules);
    if changes.is_empty() {
        return Ok(());
    }
    let list: Vec<String> = changes.iter().map(ToString::to_string).collect();
    bail!(
        "cannot resume {}: {}; start over without --resume or restore the {}",
        dir.display(),
        list.join("; "),
        if changes.len() == 1 { "setting" } else { "settings" }
    )
}

/// A BLAKE3 digest (hex) of the tensors of the burnpack file `path`: each tensor's name, dtype,
/// shape and data, in name order. Two files with the same weights have the same digest even
/// though burn writes a fresh random parameter id into each (so their bytes differ), and
/// whatever order the tensors were written in. The file's metadata (burn's version) is left out.
pub fn tensor_digest(path: &Path) -> Result<String> {
    let reader =
        burn_pack::Reader::from_file_exact(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let mut tensors = reader.into_tensors().map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut hasher = blake3::Hasher::new();
    hasher.update(&(tensors.len() as u64).to_le_bytes());
    for t in tensors {
        let (name, dtype, shape, _param_id, bytes) =
            t.into_parts().map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        // Every part length-prefixed, so no two different tensor lists hash the same bytes.
        let dtype = format!("{dtype:?}");
        for part in [name.as_bytes(), dtype.as_bytes()] {
            hasher.update(&(part.len() as u64).to_le_bytes());
            hasher.update(part);
        }
        hasher.update(&(shape.len() as u64).to_le_bytes());
        for &d in shape.iter() {
            hasher.update(&(d as u64).to_le_bytes());
        }
        hasher.update(&(bytes.len() as u64).to_le_bytes());
        hasher.update(&bytes);
    }
    Ok(hasher.finalize().to_hex().to_string())
}

/// One cell of a [`MetricsLog`] row.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell(String);

impl Cell {
    /// `value` with `decimals` digits after the point (seconds, accuracies).
    pub fn fixed(value: f64, decimals: usize) -> Self {
        if value.is_nan() { Self::empty() } else { Self(format!("{value:.decimals$}")) }
    }

    /// A value not measured at this row.
    pub fn empty() -> Self {
        Self(String::new())
    }
}

impl From<usize> for Cell {
    fn from(v: usize) -> Self {
        Self(v.to_string())
    }
}

impl From<f32> for Cell {
    /// Rust's shortest round-trip form; NaN (not measured) is an empty cell.
    fn from(v: f32) -> Self {
        if v.is_nan() { Self::empty() } else { Self(v.to_string()) }
    }
}

impl From<f64> for Cell {
    /// Rust's shortest round-trip form; NaN (not measured) is an empty cell.
    fn from(v: f64) -> Self {
        if v.is_nan() { Self::empty() } else { Self(v.to_string()) }
    }
}

impl<T: Into<Cell>> From<Option<T>> for Cell {
    /// `None` (not measured at this row) is an empty cell.
    fn from(v: Option<T>) -> Self {
        v.map_or_else(Self::empty, Into::into)
    }
}

/// A training log in CSV: a header row, then rows of numbers, flushed as each is written so
/// the log of a killed run is readable. A value not measured at a row is an empty cell.
pub struct MetricsLog {
    writer: csv::Writer<File>,
    path: PathBuf,
    width: usize,
    events: events::EventFile,
}

impl MetricsLog {
    /// Starts the log `path` afresh with `header`, replacing any older one (and its event file,
    /// whose steps are the `step_column`'s).
    pub fn create(path: &Path, header: &[&str], step_column: &str) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("writing {}", path.display()))?;
        let events = events::EventFile::create(&Self::events_path(path), header, step_column, &[])?;
        let mut log = Self::over(file, path, header.len(), events);
        log.write(header.iter().copied())?;
        Ok(log)
    }

    /// The event file beside the log `path`.
    pub fn events_path(path: &Path) -> PathBuf {
        path.with_file_name(events::EVENTS_FILE)
    }

    /// Continues the log `path` of a run resumed from a checkpoint that covers the steps up to
    /// `last_step`: rows whose `step_column` is above it (logged after the checkpoint by a run
    /// that was then killed), or that were cut short, are dropped and new rows are appended.
    /// A missing log is started afresh; one with another header is an error.
    pub fn resume(path: &Path, header: &[&str], step_column: &str, last_step: usize) -> Result<Self> {
        if !path.exists() {
            return Self::create(path, header, step_column);
        }
        let step = header.iter().position(|&h| h == step_column).expect("the step column is in the header");
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let mut reader = csv::ReaderBuilder::new().has_headers(false).from_reader(bytes.as_slice());
        let mut record = csv::StringRecord::new();
        let found = reader.read_record(&mut record).with_context(|| format!("reading {}", path.display()))?;
        if !found || record.iter().ne(header.iter().copied()) {
            bail!(
                "{}: the header is not `{}`; it was written by another version: train from the start",
                path.display(),
                header.join(",")
            );
        }
        // Keep complete rows (ending in a newline) up to the checkpoint's step; cut at the first other.
        let mut keep = reader.position().byte();
        if !bytes[..keep as usize].ends_with(b"\n") {
            return Self::create(path, header, step_column); // the header itself was cut short
        }
        let mut kept: Vec<Vec<String>> = Vec::new();
        while let Ok(true) = reader.read_record(&mut record) {
            let end = reader.position().byte();
            let complete = bytes.get(end as usize - 1) == Some(&b'\n');
            let covered = record.get(step).and_then(|s| s.parse::<usize>().ok()).is_some_and(|s| s <= last_step);
            if !(complete && covered) {
                break;
            }
            kept.push(record.iter().map(str::to_string).collect());
            keep = end;
        }
        // The event file is rewritten from the rows kept: it holds each step once too.
        let events = events::EventFile::create(&Self::events_path(path), header, step_column, &kept)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("opening {} to append", path.display()))?;
        file.set_len(keep).with_context(|| format!("truncating {}", path.display()))?;
        Ok(Self::over(file, path, header.len(), events))
    }

    fn over(file: File, path: &Path, width: usize, events: events::EventFile) -> Self {
        // NOTE: the header is written by hand, so the writer keeps no header state of its own.
        let writer = csv::WriterBuilder::new().has_headers(false).from_writer(file);
        Self { writer, path: path.to_path_buf(), width, events }
    }

    /// Appends one row (as many cells as the header has columns) and flushes it to the file,
    /// and its scalars to the event file.
    pub fn row(&mut self, cells: &[Cell]) -> Result<()> {
        assert_eq!(cells.len(), self.width, "a row of {} has one cell per column", self.path.display());
        self.write(cells.iter().map(|c| c.0.as_str()))?;
        self.events.row(&cells.iter().map(|c| c.0.as_str()).collect::<Vec<_>>())
    }

    fn write<'a>(&mut self, fields: impl IntoIterator<Item = &'a str>) -> Result<()> {
        self.writer.write_record(fields).with_context(|| format!("writing {}", self.path.display()))?;
        self.writer.flush().with_context(|| format!("writing {}", self.path.display()))
    }
}

#[cfg(test)]
mod resume_tests;

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut n: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        n.sort();
        n
    }

    #[test]
    fn an_atomic_save_leaves_only_the_final_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("weights.bpk");
        save_atomic_with(&path, |tmp| std::fs::write(tmp, b"one")).unwrap();
        save_atomic_with(&path, |tmp| std::fs::write(tmp, b"two")).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert_eq!(names(dir.path()), ["weights.bpk"]);
        // A failed save keeps the last good file and leaves no temporary one.
        let err = save_atomic_with(&path, |tmp| {
            std::fs::write(tmp, b"half").unwrap();
            Err("disk full")
        })
        .unwrap_err();
        assert_eq!(err.to_string(), format!("saving {}: \"disk full\"", path.display()));
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert_eq!(names(dir.path()), ["weights.bpk"]);
    }

    #[test]
    fn a_module_and_an_optimizer_save_atomically_and_load_back() {
        use burn::nn::{Initializer, Linear, LinearConfig};
        use burn::tensor::{Device, Tensor};
        // Constant weights: no draw from the device's random generator other tests seed.
        let dev = Device::flex().autodiff();
        let linear = |value| LinearConfig::new(3, 2).with_initializer(Initializer::Constant { value }).init(&dev);
        // One Adam step, so the optimizer has state to save.
        let mut model: Linear = linear(0.5);
        let mut optim = burn::optim::AdamConfig::new().init();
        let loss = model.forward(Tensor::<2>::ones([4, 3], &dev)).sum();
        let grads = burn::optim::GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-2, model, grads);
        let dir = tempfile::tempdir().unwrap();
        let (w, o) = (dir.path().join("model.bpk"), dir.path().join("optimizer.bpk"));
        save_module_atomic(model.clone(), &w).unwrap();
        save_optimizer_atomic(&optim, &o).unwrap();
        assert_eq!(names(dir.path()), ["model.bpk", "optimizer.bpk"]);
        let loaded = load_module(linear(0.1), &w).unwrap();
        assert_eq!(loaded.weight.val().into_data(), model.weight.val().into_data());
        // The reloaded Adam state steps as the original does (the file's tensor order is not
        // fixed, so its bytes are not compared).
        let mut reloaded = load_optimizer(burn::optim::AdamConfig::new().init(), &o).unwrap();
        let step = |optim: &mut ModuleOptimizer, m: Linear| {
            let loss = m.forward(Tensor::<2>::ones([4, 3], &dev)).sum();
            let grads = burn::optim::GradientsParams::from_grads(loss.backward(), &m);
            optim.step(1e-2, m, grads).weight.val().into_data()
        };
        let fresh = step(&mut burn::optim::AdamConfig::new().init(), model.clone());
        let (a, b) = (step(&mut optim, model.clone()), step(&mut reloaded, model.clone()));
        assert_eq!(a, b, "the reloaded state continues the run");
        assert_ne!(a, fresh, "the state matters: a fresh Adam steps differently");
        // One wording for every load error, with the hint appended.
        let missing = dir.path().join("missing.bpk");
        let err = load_module_hinted(linear(0.0), &missing, " (hint)").unwrap_err().to_string();
        assert!(err.starts_with(&format!("loading {}: ", missing.display())), "{err}");
        assert!(err.ends_with(" (hint)"), "{err}");
        let Err(err) = load_optimizer(burn::optim::AdamConfig::new().init(), &missing) else {
            panic!("{} does not exist", missing.display())
        };
        let err = err.to_string();
        assert!(err.starts_with(&format!("loading {}: ", missing.display())), "{err}");
    }

    #[test]
    fn check_finite_rejects_nan_and_inf() {
        check_finite(0.5, |l| format!("the loss became {l}")).unwrap();
        check_finite(0.0, |l| format!("the loss became {l}")).unwrap();
        let msg = |l: f32| format!("the loss became {l} at step 3");
        assert_eq!(check_finite(f32::NAN, msg).unwrap_err().to_string(), "the loss became NaN at step 3");
        assert_eq!(check_finite(f32::INFINITY, msg).unwrap_err().to_string(), "the loss became inf at step 3");
        assert!(check_finite(f32::NEG_INFINITY, msg).is_err());
    }

    #[test]
    fn the_log_has_a_header_and_empty_cells_for_values_not_measured() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.csv");
        let mut log = MetricsLog::create(&path, &["update", "loss", "validation_map", "seconds"], "update").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "update,loss,validation_map,seconds\n");
        log.row(&[100usize.into(), 0.25f32.into(), None::<f64>.into(), Cell::fixed(1.26, 1)]).unwrap();
        log.row(&[200usize.into(), 0.125f32.into(), Some(0.5f64).into(), Cell::fixed(2.0, 1)]).unwrap();
        // NaN means not measured too: never the text NaN.
        log.row(&[300usize.into(), f32::NAN.into(), f64::NAN.into(), Cell::fixed(f64::NAN, 1)]).unwrap();
        // Flushed row by row: readable before the log is dropped.
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss,validation_map,seconds\n100,0.25,,1.3\n200,0.125,0.5,2.0\n300,,,\n"
        );
        // The same rows as TensorBoard scalars, by update.
        let scalars = events::read_scalars(&MetricsLog::events_path(&path)).unwrap();
        assert_eq!(
            scalars,
            vec![(100, "loss".into(), 0.25), (200, "loss".into(), 0.125), (200, "validation_map".into(), 0.5)]
        );
    }

    #[test]
    fn resuming_drops_the_rows_after_the_checkpoint_and_appends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.csv");
        let header = ["epoch", "step", "loss"];
        // A killed run: steps 1 to 4 logged, checkpoint after step 2, the last row cut short.
        std::fs::write(&path, "epoch,step,loss\n0,1,0.9\n0,2,0.8\n1,3,0.7\n1,4,0.6\n1,5,0.").unwrap();
        let mut log = MetricsLog::resume(&path, &header, "step", 2).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "epoch,step,loss\n0,1,0.9\n0,2,0.8\n");
        log.row(&[1usize.into(), 3usize.into(), 0.75f32.into()]).unwrap();
        drop(log);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "epoch,step,loss\n0,1,0.9\n0,2,0.8\n1,3,0.75\n");
        // The event file holds each step once, the resumed run's row 3 and not the killed one's.
        let losses: Vec<(i64, f32)> = events::read_scalars(&MetricsLog::events_path(&path))
            .unwrap()
            .into_iter()
            .filter(|(_, tag, _)| tag == "loss")
            .map(|(s, _, v)| (s, v))
            .collect();
        assert_eq!(losses, vec![(1, 0.9), (2, 0.8), (3, 0.75)]);
        // A complete log of a finished run keeps every row; a cut last row is dropped even if covered.
        MetricsLog::resume(&path, &header, "step", 3).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 4);
        std::fs::write(&path, "epoch,step,loss\n0,1,0.9\n0,2,0.8").unwrap();
        MetricsLog::resume(&path, &header, "step", 2).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "epoch,step,loss\n0,1,0.9\n");
        // Another header is refused; a missing log starts afresh.
        std::fs::write(&path, "epoch,step,cost\n").unwrap();
        assert!(MetricsLog::resume(&path, &header, "step", 0).is_err());
        std::fs::remove_file(&path).unwrap();
        MetricsLog::resume(&path, &header, "step", 0).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "epoch,step,loss\n");
    }

    #[test]
    fn clearing_the_finished_marker_removes_it_once() {
        let dir = tempfile::tempdir().unwrap();
        let marker = dir.path().join("metrics.json");
        std::fs::write(&marker, "{}").unwrap();
        clear_finished_marker(&marker).unwrap();
        assert!(!marker.exists());
        clear_finished_marker(&marker).unwrap();
    }
}
