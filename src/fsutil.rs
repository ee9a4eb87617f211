//! Atomic writes: every output is written under a temporary name beside its final path and
//! renamed into place, so an interrupted command never leaves a half-written file or folder.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The parent folder of `path`, created if missing (`.` for a bare file name).
fn parent_dir(path: &Path) -> Result<PathBuf> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).with_context(|| format!("creating {}", parent.display()))?;
    Ok(parent)
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let parent = parent_dir(path)?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".aod-")
        .suffix(".tmp")
        .tempfile_in(&parent)
        .with_context(|| format!("creating a temporary file in {}", parent.display()))?;
    tmp.write_all(bytes).with_context(|| format!("writing {}", path.display()))?;
    // NOTE: temporary files are created private (0600); outputs are ordinary files.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .with_context(|| format!("setting the permissions of {}", path.display()))?;
    }
    tmp.persist(path).with_context(|| format!("renaming into {}", path.display()))?;
    Ok(())
}

/// Serialises `value` as pretty JSON (with a final newline) to `path`, atomically.
pub fn write_json_atomic<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value).context("serialising JSON")?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

/// Reads and parses the JSON file `path`; errors name the file and the offending key (and
/// give [`non_finite_hint`]).
pub fn read_json_file<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let de = &mut serde_json::Deserializer::from_slice(&bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let at = e.path().to_string();
        let inner = e.into_inner();
        let hint = if inner.is_syntax() { non_finite_hint(&bytes) } else { String::new() };
        anyhow::anyhow!("parsing {}: at `{at}`: {inner}{hint}", path.display())
    })
}

/// What [`non_finite_hint`] adds to a JSON error.
pub const NON_FINITE_HINT: &str = "NaN and Infinity are not JSON numbers: every number must be finite; Python's json.dump writes them unless allow_nan=False";

/// For the syntax error of a JSON file: ` (`[`NON_FINITE_HINT`]`)` when its bytes hold `NaN`
/// or `Infinity` (as Python's `json.dump` writes them), else nothing. Every JSON input
/// (dataset files, configs, `aod map`'s inputs, artifacts) adds it.
pub fn non_finite_hint(bytes: &[u8]) -> String {
    let has = |word: &[u8]| bytes.windows(word.len()).any(|w| w == word);
    if has(b"NaN") || has(b"Infinity") { format!(" ({NON_FINITE_HINT})") } else { String::new() }
}

/// FNV-1a (64 bit) over the bytes of `paths` in order, as 16 hex digits: a fingerprint that
/// tells two detectors or datasets apart (not a cryptographic hash).
pub fn checksum_files(paths: &[PathBuf]) -> Result<String> {
    let mut h = Fnv::default();
    for p in paths {
        h.feed(&std::fs::read(p).with_context(|| format!("reading {}", p.display()))?);
    }
    Ok(h.hex())
}

/// FNV-1a (64 bit) of `bytes`, as 16 hex digits (the same fingerprint as [`checksum_files`]).
pub fn checksum_bytes(bytes: &[u8]) -> String {
    let mut h = Fnv::default();
    h.feed(bytes);
    h.hex()
}

/// The fingerprint of `value`: [`checksum_bytes`] of its compact JSON. `aod run`'s stage
/// stamps, the ablation rows and the ablations' shared behaviour-cloning policy are keyed by it.
pub fn fingerprint<T: serde::Serialize + ?Sized>(value: &T) -> String {
    checksum_bytes(&serde_json::to_vec(value).expect("fingerprinted values serialise"))
}

/// A running FNV-1a (64 bit) hash.
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// A folder being built under a temporary name beside `target`; [`StagingDir::commit`]
/// renames it into place. Dropped without commit, it is removed.
pub struct StagingDir {
    tmp: Option<tempfile::TempDir>,
    target: PathBuf,
}

impl StagingDir {
    /// Starts a staging folder for `target`. Fails if `target` exists, unless `replace`.
    pub fn new(target: &Path, replace: bool) -> Result<Self> {
        if target.exists() && !replace {
            bail!("{} already exists; pass --force to replace it", target.display());
        }
        let parent = parent_dir(target)?;
        let tmp = tempfile::Builder::new()
            .prefix(".aod-staging-")
            .tempdir_in(&parent)
            .with_context(|| format!("creating a staging folder in {}", parent.display()))?;
        Ok(Self { tmp: Some(tmp), target: target.to_path_buf() })
    }

    /// The staging folder, to write into.
    pub fn path(&self) -> &Path {
        self.tmp.as_ref().expect("staging folder is live until commit").path()
    }

    /// Moves the finished folder to its target, replacing an older one.
    pub fn commit(mut self) -> Result<PathBuf> {
        let tmp = self.tmp.take().expect("commit is called once").keep();
        if self.target.exists() {
            // Move the old folder aside first so the target is never half old, half new.
            let old = self.target.with_extension("old.tmp");
            if old.exists() {
                std::fs::remove_dir_all(&old).with_context(|| format!("removing {}", old.display()))?;
            }
            std::fs::rename(&self.target, &old)
                .with_context(|| format!("moving the old {} aside", self.target.display()))?;
            std::fs::rename(&tmp, &self.target).with_context(|| format!("renaming into {}", self.target.display()))?;
            std::fs::remove_dir_all(&old).with_context(|| format!("removing {}", old.display()))?;
        } else {
            std::fs::rename(&tmp, &self.target).with_context(|| format!("renaming into {}", self.target.display()))?;
        }
        Ok(self.target.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staging_dir_commits_and_replaces_and_cleans_up() {
        let root = tempfile::tempdir().unwrap();
        let target = root.path().join("data");
        let s = StagingDir::new(&target, false).unwrap();
        std::fs::write(s.path().join("a.txt"), "1").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(target.join("a.txt")).unwrap(), "1");
        assert!(StagingDir::new(&target, false).is_err());
        let s = StagingDir::new(&target, true).unwrap();
        std::fs::write(s.path().join("b.txt"), "2").unwrap();
        s.commit().unwrap();
        assert!(!target.join("a.txt").exists());
        assert!(target.join("b.txt").exists());
        // A dropped staging folder leaves nothing behind.
        drop(StagingDir::new(&root.path().join("other"), false).unwrap());
        let names: Vec<_> = std::fs::read_dir(root.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("data")]);
    }

    #[test]
    fn checksums_tell_contents_apart() {
        let root = tempfile::tempdir().unwrap();
        let (a, b) = (root.path().join("a"), root.path().join("b"));
        std::fs::write(&a, "").unwrap();
        // FNV-1a 64 of no bytes is its offset basis.
        assert_eq!(checksum_files(std::slice::from_ref(&a)).unwrap(), "cbf29ce484222325");
        std::fs::write(&a, "a").unwrap();
        assert_eq!(checksum_files(std::slice::from_ref(&a)).unwrap(), "af63dc4c8601ec8c");
        std::fs::write(&b, "b").unwrap();
        assert_ne!(checksum_files(&[a.clone(), b.clone()]).unwrap(), checksum_files(&[b, a]).unwrap());
    }

    #[test]
    fn json_errors_hint_at_nan_and_infinity() {
        assert_eq!(non_finite_hint(br#"{"a": 1}"#), "");
        for text in [r#"{"a": NaN}"#, r#"[Infinity]"#, r#"{"b": -Infinity}"#] {
            assert_eq!(non_finite_hint(text.as_bytes()), format!(" ({NON_FINITE_HINT})"), "{text}");
        }
        let root = tempfile::tempdir().unwrap();
        let p = root.path().join("x.json");
        std::fs::write(&p, r#"{"v": [1.0, NaN]}"#).unwrap();
        let err = read_json_file::<serde_json::Value>(&p).unwrap_err().to_string();
        assert!(err.contains("x.json") && err.contains("NaN and Infinity are not JSON numbers"), "{err}");
    }

    #[test]
    fn write_atomic_leaves_only_the_final_file() {
        let root = tempfile::tempdir().unwrap();
        let p = root.path().join("x.json");
        write_json_atomic(&p, &vec![1, 2]).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "[\n  1,\n  2\n]\n");
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
    }
}
