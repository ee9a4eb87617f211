//! `ablate/<study>/table.json` and `table.md`: the one schema of an ablation table, written by
//! `aod ablate` and read by `aod report` (field names are a stable interface; unknown fields
//! are ignored on reading).

use crate::artifacts::make_study;
use crate::table::Table;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// `table.json` (field names are a stable interface; `aod report` reads it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyTable {
    /// `layers`, `components` or `hparams`.
    pub study: String,
    /// Column names, in order.
    pub columns: Vec<String>,
    /// The rows, in order.
    pub rows: Vec<StudyRow>,
    /// What the rows were trained with (absent in older files).
    #[serde(default)]
    pub note: String,
    /// The study's rows not made yet (`aod ablate --rows` left them out), by name.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing: Vec<String>,
}

/// One row: its name and a value per column (numbers, strings, or `null` for no value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyRow {
    /// The row's label.
    pub name: String,
    /// Column name to value.
    pub values: BTreeMap<String, Value>,
}

impl StudyRow {
    /// Its values on one line, in the order of their names, as `table.md` writes them:
    /// `gap closed 0.2480, mAP 0.2310`.
    pub fn summary(&self) -> String {
        self.values.iter().map(|(k, v)| format!("{k} {}", cell(k, Some(v)))).collect::<Vec<_>>().join(", ")
    }
}

/// Column `column`'s value as `table.md` writes it: 4 decimals (but the learning rate and
/// gamma as given), strings as they are, `-` for no value.
fn cell(column: &str, value: Option<&Value>) -> String {
    match value {
        Some(Value::Number(n)) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if n.is_f64() && column != "learning rate" && column != "gamma" { format!("{x:.4}") } else { n.to_string() }
        }
        Some(Value::String(v)) => v.clone(),
        _ => "-".into(),
    }
}

impl StudyTable {
    /// Loads `path`, the table of `study`; `Ok(None)` when the file does not exist.
    pub fn load(path: &Path, study: &str) -> Result<Option<Self>> {
        if !path.exists() {
            return Ok(None);
        }
        let t: StudyTable = crate::fsutil::read_json_file(path)
            .with_context(|| format!("{} is invalid: make it again with `{}`", path.display(), make_study(study)))?;
        Ok(Some(t))
    }

    /// The table as markdown, as `table.md` holds it.
    pub fn markdown(&self) -> String {
        let t = self;
        let mut table = Table::new(std::iter::once("row").chain(t.columns.iter().map(String::as_str)));
        for r in &t.rows {
            let cells = t.columns.iter().map(|c| cell(c, r.values.get(c)));
            table.push(std::iter::once(r.name.clone()).chain(cells));
        }
        let mut s = table.markdown();
        s.push_str(&format!("\n{}\n", t.note));
        if let Some(line) = t.missing_note() {
            s.push_str(&format!("\n{line}\n"));
        }
        s
    }

    /// The sentence that names the rows not made yet, if any.
    pub fn missing_note(&self) -> Option<String> {
        (!self.missing.is_empty())
            .then(|| format!("Not made yet: {} (`aod ablate --rows` left them out).", self.missing.join(", ")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_markdown_table_has_a_line_per_row_and_dashes_for_missing_values() {
        let row = |name: &str, map: Value| StudyRow {
            name: name.into(),
            values: [("mAP".to_string(), map), ("levels".to_string(), Value::from(2))].into_iter().collect(),
        };
        let t = StudyTable {
            study: "layers".into(),
            columns: vec!["levels".into(), "mAP".into()],
            rows: vec![row("a", Value::from(0.65432)), row("b", Value::Null)],
            note: "budget".into(),
            missing: Vec::new(),
        };
        let md = crate::table::squeezed(&t.markdown());
        assert!(md.contains("| row | levels | mAP |"), "{md}");
        assert!(md.contains("| a | 2 | 0.6543 |"), "{md}");
        assert!(md.contains("| b | 2 | - |"), "{md}");
        assert!(md.trim_end().ends_with("budget"));
        let partial = StudyTable { missing: vec!["c".into()], ..t };
        assert!(partial.markdown().trim_end().ends_with("Not made yet: c (`aod ablate --rows` left them out)."));
    }
}
