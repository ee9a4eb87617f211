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
        .prefix(&format!(".aod-{}-", name_of(path)))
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

/// Hex digits kept of a BLAKE3 digest: 128 bits, ample to tell contents apart.
const DIGEST_HEX: usize = 32;

/// A BLAKE3 hash as the digests here write it: its first 32 hex digits.
pub fn hex(hash: &blake3::Hash) -> String {
    hash.to_hex()[..DIGEST_HEX].to_string()
}

/// BLAKE3 over the bytes of `paths` in order, each framed by its length (so `["ab", ""]` and
/// `["a", "b"]` differ), as 32 hex digits: a content fingerprint that tells two detectors or
/// datasets apart.
pub fn checksum_files(paths: &[PathBuf]) -> Result<String> {
    let mut h = blake3::Hasher::new();
    for p in paths {
        h.update(digest_file(p)?.as_bytes());
    }
    Ok(hex(&h.finalize()))
}

/// BLAKE3 of `bytes`, as 32 hex digits.
pub fn checksum_bytes(bytes: &[u8]) -> String {
    hex(&blake3::hash(bytes))
}

/// The fingerprint of `value`: [`checksum_bytes`] of its compact JSON. `aod run`'s stage
/// stamps, the ablation rows and the ablations' shared behaviour-cloning policy are keyed by it.
pub fn fingerprint<T: serde::Serialize + ?Sized>(value: &T) -> String {
    checksum_bytes(&serde_json::to_vec(value).expect("fingerprinted values serialise"))
}

/// BLAKE3 of the file `path`'s length and bytes, as 32 hex digits (read streaming).
pub fn digest_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let len = f.metadata().with_context(|| format!("reading {}", path.display()))?.len();
    let mut h = blake3::Hasher::new();
    h.update(&len.to_le_bytes());
    h.update_reader(&mut f).with_context(|| format!("reading {}", path.display()))?;
    Ok(hex(&h.finalize()))
}

/// The files under `dir`, recursively, as paths relative to it in sorted order, leaving out
/// hidden names (`.aod` markers, locks, temporary and staging files).
pub fn list_files(dir: &Path) -> Result<Vec<PathBuf>> {
    fn walk(root: &Path, rel: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        let here = root.join(rel);
        for e in std::fs::read_dir(&here).with_context(|| format!("reading {}", here.display()))? {
            let e = e.with_context(|| format!("reading {}", here.display()))?;
            let name = e.file_name();
            if name.to_string_lossy().starts_with('.') {
                continue;
            }
            let rel = rel.join(&name);
            if e.file_type().with_context(|| format!("reading {}", root.join(&rel).display()))?.is_dir() {
                walk(root, &rel, out)?;
            } else {
                out.push(rel);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, Path::new(""), &mut out)?;
    out.sort();
    Ok(out)
}

/// The content digest of `path`: of a file, [`digest_file`]; of a folder, BLAKE3 over every
/// file's relative name and digest ([`list_files`], hashed in parallel), so that editing,
/// adding, removing or renaming any file changes it. 32 hex digits.
pub fn digest_path(path: &Path) -> Result<String> {
    use rayon::prelude::*;
    if !path.is_dir() {
        return digest_file(path);
    }
    let files = list_files(path)?;
    let digests: Vec<String> = files.par_iter().map(|rel| digest_file(&path.join(rel))).collect::<Result<_>>()?;
    let mut h = blake3::Hasher::new();
    for (rel, d) in files.iter().zip(&digests) {
        let name = rel.to_string_lossy().replace('\\', "/");
        h.update(&(name.len() as u64).to_le_bytes());
        h.update(name.as_bytes());
        h.update(d.as_bytes());
    }
    Ok(hex(&h.finalize()))
}

/// The file name of `path`, for temporary names beside it.
fn name_of(path: &Path) -> String {
    path.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned())
}

/// A folder being built under a temporary name beside `target` (`.aod-staging-<name>-*`);
/// [`StagingDir::commit`] renames it into place. Dropped without commit, it is removed.
///
/// Whether an existing `target` may be replaced is the caller's decision (`crate::outputs`
/// checks what it is first); a file is never replaced or moved aside.
pub struct StagingDir {
    tmp: Option<tempfile::TempDir>,
    target: PathBuf,
    replace: bool,
}

impl StagingDir {
    /// Starts a staging folder for `target`. Fails if `target` is a file, or a folder unless
    /// `replace`.
    pub fn new(target: &Path, replace: bool) -> Result<Self> {
        if target.exists() && !target.is_dir() {
            bail!("{} is a file, not a folder: choose another output", target.display());
        }
        if target.exists() && !replace {
            bail!("{} already exists; pass --force to replace it", target.display());
        }
        let parent = parent_dir(target)?;
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".aod-staging-{}-", name_of(target)))
            .tempdir_in(&parent)
            .with_context(|| format!("creating a staging folder in {}", parent.display()))?;
        Ok(Self { tmp: Some(tmp), target: target.to_path_buf(), replace })
    }

    /// The staging folder, to write into.
    pub fn path(&self) -> &Path {
        self.tmp.as_ref().expect("staging folder is live until commit").path()
    }

    /// Moves the finished folder to its target, replacing an older folder when `new` allowed it.
    pub fn commit(mut self) -> Result<PathBuf> {
        let target = self.target.clone();
        if target.exists() && !target.is_dir() {
            bail!("{} is a file, not a folder: it is left as it is", target.display());
        }
        if target.exists() && !self.replace {
            bail!("{} appeared while it was being made; it is left as it is", target.display());
        }
        let tmp = self.tmp.take().expect("commit is called once").keep();
        if target.exists() {
            // Move the old folder aside first (under a temporary name of ours, never one a
            // user's file may have) so the target is never half old, half new.
            let parent = parent_dir(&target)?;
            let old = tempfile::Builder::new()
                .prefix(&format!(".aod-old-{}-", name_of(&target)))
                .tempdir_in(&parent)
                .with_context(|| format!("creating a temporary folder in {}", parent.display()))?
                .keep();
            let aside = old.join("old");
            std::fs::rename(&target, &aside).with_context(|| format!("moving the old {} aside", target.display()))?;
            std::fs::rename(&tmp, &target).with_context(|| format!("renaming into {}", target.display()))?;
            std::fs::remove_dir_all(&old).with_context(|| format!("removing {}", old.display()))?;
        } else {
            std::fs::rename(&tmp, &target).with_context(|| format!("renaming into {}", target.display()))?;
        }
        Ok(target)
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
        // A file target is refused before any work, and left as it is.
        let file = root.path().join("notes.txt");
        std::fs::write(&file, "mine").unwrap();
        assert!(StagingDir::new(&file, true).is_err());
        let s = StagingDir::new(&root.path().join("late"), false).unwrap();
        std::fs::write(root.path().join("late"), "appeared").unwrap();
        assert!(s.commit().is_err());
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
        assert_eq!(std::fs::read_to_string(root.path().join("late")).unwrap(), "appeared");
    }

    #[test]
    fn checksums_tell_contents_apart() {
        let root = tempfile::tempdir().unwrap();
        let (a, b) = (root.path().join("a"), root.path().join("b"));
        std::fs::write(&a, "ab").unwrap();
        std::fs::write(&b, "").unwrap();
        let ab_empty = checksum_files(&[a.clone(), b.clone()]).unwrap();
        assert_eq!(ab_empty.len(), 32);
        // Framed by length: "ab" + "" is not "a" + "b".
        std::fs::write(&a, "a").unwrap();
        std::fs::write(&b, "b").unwrap();
        assert_ne!(checksum_files(&[a.clone(), b.clone()]).unwrap(), ab_empty);
        assert_ne!(checksum_files(&[a.clone(), b.clone()]).unwrap(), checksum_files(&[b, a]).unwrap());
        assert_eq!(checksum_bytes(b""), "af1349b9f5f9a1a6a0404dea36dcc949");
    }

    #[test]
    fn a_folder_digest_sees_every_file_but_hidden_ones() {
        let root = tempfile::tempdir().unwrap();
        let d = root.path();
        std::fs::create_dir_all(d.join("images/s1")).unwrap();
        std::fs::write(d.join("annotations.json"), "{}").unwrap();
        std::fs::write(d.join("images/s1/a.png"), [1u8, 2, 3]).unwrap();
        std::fs::write(d.join("images/s1/b.png"), [4u8]).unwrap();
        assert_eq!(list_files(d).unwrap().len(), 3);
        let before = digest_path(d).unwrap();
        // Markers, locks and staging files do not count.
        std::fs::write(d.join(".aod.json"), "{}").unwrap();
        std::fs::create_dir(d.join(".aod-staging-x")).unwrap();
        assert_eq!(digest_path(d).unwrap(), before);
        // Same bytes, swapped between two images.
        std::fs::write(d.join("images/s1/a.png"), [4u8]).unwrap();
        std::fs::write(d.join("images/s1/b.png"), [1u8, 2, 3]).unwrap();
        assert_ne!(digest_path(d).unwrap(), before);
        std::fs::write(d.join("images/s1/a.png"), [1u8, 2, 3]).unwrap();
        std::fs::write(d.join("images/s1/b.png"), [4u8]).unwrap();
        assert_eq!(digest_path(d).unwrap(), before);
        std::fs::remove_file(d.join("images/s1/b.png")).unwrap();
        assert_ne!(digest_path(d).unwrap(), before);
        assert_eq!(
            digest_path(&d.join("annotations.json")).unwrap(),
            digest_file(&d.join("annotations.json")).unwrap()
        );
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
