//! What a trained artifact was made from, and the check that it still is.
//!
//! A training folder (the detector, a fold detector, a policy) holds `made_from.json`, written
//! just before its finished marker `metrics.json`: the content digest of its weights file and
//! the identities of the inputs it was trained on (the dataset's content digest, the cache's
//! identity, the experts file's digest, the start policy's weights digest); a burnpack's digest
//! is of its tensors, so the same weights trained again have the same one. A reader checks the
//! weights against it (a changed or swapped weights file is refused) and the inputs it knows
//! against what it uses now (a policy trained on another cache is refused), each refusal naming
//! the command that makes the artifact again.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The provenance file of a training folder.
pub const MADE_FROM_FILE: &str = "made_from.json";

/// `made_from.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MadeFrom {
    /// The weights file's name in the folder.
    pub weights_file: String,
    /// Its content digest ([`crate::fsutil::digest_file`]).
    pub weights: String,
    /// Input name (`dataset`, `cache`, `experts`, `heldout`, `start`) to its identity.
    pub inputs: BTreeMap<String, String>,
}

/// The digest of a weights file: of its tensors for a burnpack (`.bpk`,
/// [`crate::training::tensor_digest`]: the same weights give the same digest, though burn writes
/// random parameter ids into every file), of its bytes otherwise.
pub fn weights_digest(path: &Path) -> Result<String> {
    if path.extension().is_some_and(|e| e == "bpk") {
        crate::training::tensor_digest(path)
    } else {
        crate::fsutil::digest_file(path)
    }
}

/// Writes `dir/made_from.json` for the weights file `weights` and `inputs`.
pub fn record(dir: &Path, weights: &Path, inputs: &[(&str, String)]) -> Result<MadeFrom> {
    let made = MadeFrom {
        weights_file: weights.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        weights: weights_digest(weights)?,
        inputs: inputs.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
    };
    crate::fsutil::write_json_atomic(&dir.join(MADE_FROM_FILE), &made)?;
    Ok(made)
}

/// Reads `dir/made_from.json` and checks that the weights file still has the recorded content
/// and that every input of `expect` (name, identity now in use) is the one it was made from.
/// Errors name the file and `make_with`, the command that makes the artifact again.
pub fn check(dir: &Path, expect: &[(&str, &str)], make_with: &str) -> Result<MadeFrom> {
    let path = dir.join(MADE_FROM_FILE);
    if !path.exists() {
        bail!(
            "{} is missing, so what {} was made from cannot be checked (made by an older aod?): make it again with `{make_with}`",
            path.display(),
            dir.display()
        );
    }
    let made: MadeFrom =
        crate::fsutil::read_json_file(&path).with_context(|| format!("make it again with `{make_with}`"))?;
    let weights: PathBuf = dir.join(&made.weights_file);
    let now = weights_digest(&weights).with_context(|| format!("make it again with `{make_with}`"))?;
    if now != made.weights {
        bail!(
            "{} changed after training finished (digest {now}, {} recorded {}): make it again with `{make_with}`",
            weights.display(),
            path.display(),
            made.weights
        );
    }
    for (name, current) in expect {
        match made.inputs.get(*name) {
            Some(v) if v == current => {}
            Some(v) => bail!(
                "{} was made from another {name} ({v}) than the one in use now ({current}): make it again with `{make_with}`",
                dir.display()
            ),
            None => bail!("{} records no {name} it was made from: make it again with `{make_with}`", path.display()),
        }
    }
    Ok(made)
}

/// The content digest of the dataset folder `root`: every file in it (the JSON files and the
/// images' bytes; hidden files, such as `aod`'s marker and lock, left out), so that a changed
/// pixel or annotation makes what was made from it stale.
pub fn dataset_digest(root: &Path) -> Result<String> {
    use crate::artifacts::{DatasetDir, MAKE_DATASET};
    for f in DatasetDir::new(root).json_files() {
        crate::artifacts::require(&f, MAKE_DATASET).with_context(|| format!("invalid dataset {}", root.display()))?;
    }
    crate::fsutil::digest_path(root)
        .with_context(|| format!("invalid dataset {} (make it with `{MAKE_DATASET}`)", root.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changed_weights_and_other_inputs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let w = dir.path().join("weights.bin");
        std::fs::write(&w, [1u8, 2, 3]).unwrap();
        record(dir.path(), &w, &[("cache", "c1".into())]).unwrap();
        check(dir.path(), &[("cache", "c1")], "aod train --stage bc").unwrap();
        check(dir.path(), &[], "aod train --stage bc").unwrap();
        let e = check(dir.path(), &[("cache", "c2")], "aod train --stage bc").unwrap_err().to_string();
        assert!(e.contains("another cache (c1)") && e.contains("(c2)") && e.contains("aod train --stage bc"), "{e}");
        let e = check(dir.path(), &[("experts", "e1")], "x").unwrap_err().to_string();
        assert!(e.contains("records no experts"), "{e}");
        std::fs::write(&w, [1u8, 2, 4]).unwrap();
        let e = check(dir.path(), &[], "aod train --stage bc").unwrap_err().to_string();
        assert!(e.contains("weights.bin changed after training finished"), "{e}");
        std::fs::remove_file(dir.path().join(MADE_FROM_FILE)).unwrap();
        let e = check(dir.path(), &[], "aod train --stage bc").unwrap_err().to_string();
        assert!(e.contains("made_from.json is missing"), "{e}");
    }
}
