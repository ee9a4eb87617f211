//! The files a report reads, as the report sees them: `eval/results.json` (written by
//! `aod eval`), `ablate/<study>/table.json` (written by `aod ablate`). Unknown fields are
//! ignored, so a newer writer does not break an older report. Every error names the file and
//! the command that makes it.

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `eval/results.json`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct EvalResults {
    /// The step cap of the evaluation.
    pub max_steps: usize,
    /// `test` (the dataset's test split) or `all`.
    pub split: String,
    /// The dataset evaluated on.
    pub dataset: PathBuf,
    /// Episodes per policy.
    pub episodes: usize,
    /// The figures of every policy, by name.
    pub policies: BTreeMap<String, PolicyFigures>,
    /// The order the tables list the policies in.
    #[serde(default)]
    pub order: Vec<String>,
    /// The deployed loop's speed of every trained policy timed (empty when none was). Older
    /// files hold one object or `null`; both are read.
    #[serde(default, deserialize_with = "speed_list")]
    pub speed: Vec<SpeedFigures>,
}

/// `speed` as a list, from a list, one object or `null`.
fn speed_list<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<SpeedFigures>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Form {
        Many(Vec<SpeedFigures>),
        One(SpeedFigures),
    }
    Ok(match Option::<Form>::deserialize(d)? {
        Some(Form::Many(v)) => v,
        Some(Form::One(s)) => vec![s],
        None => Vec::new(),
    })
}

/// One policy's figures (`policies.<name>`): what `aod eval` writes.
pub type PolicyFigures = crate::eval::PolicyResult;

/// `speed`: the deployed loop (detector + policy) per thread count.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SpeedFigures {
    /// The policy timed.
    pub policy: String,
    /// FPN levels the policy reads, when the file says.
    #[serde(default)]
    pub levels: Option<usize>,
    /// One run per thread count.
    pub runs: Vec<SpeedRun>,
}

/// One timed run of the deployed loop.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SpeedRun {
    /// Threads of the pool.
    pub threads: usize,
    /// Decisions timed.
    pub steps: usize,
    /// Decisions per second.
    pub steps_per_s: f64,
    /// Milliseconds per step in the detector.
    pub detector_ms_per_step: f64,
    /// Milliseconds per step in the policy.
    pub policy_ms_per_step: f64,
}

impl EvalResults {
    /// Loads `path`; errors say to run `aod eval`.
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            bail!("{} is missing: run `aod eval` to make it", path.display());
        }
        let r: EvalResults = crate::fsutil::read_json_file(path)
            .with_context(|| format!("{} is invalid: make it again with `aod eval`", path.display()))?;
        r.check().map_err(|e| anyhow::anyhow!("{} is invalid ({e}): make it again with `aod eval`", path.display()))?;
        Ok(r)
    }

    /// Checks that every policy has one mAP per step and that `order` names known policies.
    pub fn check(&self) -> Result<()> {
        if self.policies.is_empty() {
            bail!("`policies` is empty");
        }
        for (name, p) in &self.policies {
            if p.map_per_step.len() != self.max_steps + 1 {
                bail!(
                    "`policies.{name}.map_per_step` has {} values; max_steps = {} needs {}",
                    p.map_per_step.len(),
                    self.max_steps,
                    self.max_steps + 1
                );
            }
        }
        if let Some(n) = self.order.iter().find(|n| !self.policies.contains_key(*n)) {
            bail!("`order` names `{n}`, which is not in `policies`");
        }
        Ok(())
    }

    /// The policies in table order: `order`, then any it leaves out, by name.
    pub fn ordered(&self) -> Vec<(&str, &PolicyFigures)> {
        let mut names: Vec<&str> = self.order.iter().map(String::as_str).collect();
        names.extend(self.policies.keys().map(String::as_str).filter(|n| !self.order.iter().any(|o| o == n)));
        names.into_iter().map(|n| (n, &self.policies[n])).collect()
    }
}

/// The ablation studies, in the paper's table order (IV, V, VI).
pub const STUDIES: [&str; 3] = ["hparams", "layers", "components"];

/// `ablate/<study>/table.json`: one row per configuration tried.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct AblationTable {
    /// The study's name (`layers`, `components`, `hparams`).
    pub study: String,
    /// The value columns, in order.
    pub columns: Vec<String>,
    /// The rows.
    pub rows: Vec<AblationRow>,
    /// A remark on how the rows were made.
    #[serde(default)]
    pub note: Option<String>,
}

/// One row of an ablation table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct AblationRow {
    /// What the row tried.
    pub name: String,
    /// Its values, by column.
    pub values: BTreeMap<String, Cell>,
}

/// A table cell: a number, a text, or `null` (no value, e.g. an undefined gap closed).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Cell {
    /// A number.
    Number(f64),
    /// A text.
    Text(String),
    /// `null`.
    Empty(()),
    /// Anything else (shown as JSON).
    Other(serde_json::Value),
}

impl Cell {
    /// The number, if it is one.
    pub fn number(&self) -> Option<f64> {
        match self {
            Cell::Number(v) => Some(*v),
            _ => None,
        }
    }
}

impl AblationTable {
    /// Loads `path`, the table of `study`; `Ok(None)` when the file does not exist.
    pub fn load(path: &Path, study: &str) -> Result<Option<Self>> {
        if !path.exists() {
            return Ok(None);
        }
        let t: AblationTable = crate::fsutil::read_json_file(path).with_context(|| {
            format!("{} is invalid: make it again with `aod ablate --study {study}`", path.display())
        })?;
        Ok(Some(t))
    }
}
