//! What `aod` may write over, and one writer at a time.
//!
//! **Markers.** Every folder `aod` makes carries `.aod.json`
//! (`{"kind": "cache", "made_by": "aod cache", "fingerprint": "…", "format": 1}`), written
//! when the folder is made (for a staged folder, inside the staging folder, so it arrives with
//! the folder). [`claim_output_dir`] is the one rule every writer applies to its output folder:
//! - absent, or an empty folder: made fresh;
//! - a folder whose marker has the same kind: the writer's own (it keeps its command's rules,
//!   such as `aod cache` rebuilding a stale cache or `dataset generate` wanting `--force`);
//! - a file: refused, even with `--force` (a file is never moved aside or replaced by a folder);
//! - a run folder or a dataset (by marker, or by the layout older versions left) where
//!   something else was meant: refused, even with `--force`;
//! - anything else (another kind, or no marker: not made by `aod`, or by an older version):
//!   refused unless `--force`, which replaces it (a run folder is written into, never emptied);
//!   `--force` never replaces the working folder, a folder above it, or a folder holding a run
//!   folder or a dataset.
//!
//! Single files (`experts.json`, `aod map --out`, `aod detect --out`, ...) follow
//! [`claim_output_file`]: an existing file is replaced only when it lies inside a folder `aod`
//! made (a marker in its folder or one above), or with `--force`; a folder is never replaced
//! by a file.
//!
//! **Locks.** A writer holds [`WriterLock`] on what it writes: the run folder for every output
//! inside one (`aod run` and every stage command), else the output itself (a dataset, an
//! output outside a run folder). The lock is an advisory `flock` on `<parent>/.<name>.aod.lock`
//! beside the target (so the lock exists before the folder does, and a staged folder can be
//! renamed under it); the file holds the holder's pid, command line and start time, for the
//! message a second writer gets. The OS releases the lock of a killed process. Locks are
//! re-entrant within a process (`aod run` calls the stages in-process).
//!
//! **Leftovers.** Whoever takes a lock first removes what killed writers left of the target:
//! `.aod-staging-<name>-*` and `.aod-old-<name>-*` folders and `.aod-<name>-*.tmp` files beside
//! it, and inside it (when it carries a marker) every `.aod-staging-*` folder and hidden
//! `*.tmp` file. Only under the lock, so a live writer's staging folder is never touched.

use crate::artifacts::RunDir;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs::File;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::{LazyLock, Mutex};

/// The marker file of every folder `aod` makes.
pub const MARKER_FILE: &str = ".aod.json";
/// The marker's format number.
pub const MARKER_FORMAT: u32 = 1;

/// What an `aod` folder is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// A dataset (`aod dataset generate`, `aod run`).
    Dataset,
    /// A run folder (`runs/<exp>/`).
    Run,
    /// A detector's training folder.
    Detector,
    /// A feature cache.
    Cache,
    /// The held-out environment.
    Heldout,
    /// A policy's training folder.
    Policy,
    /// An evaluation folder.
    Eval,
    /// A report folder.
    Report,
    /// An ablation study's folder.
    Study,
}

impl Kind {
    /// The kind with its article, for messages ("a cache").
    pub fn noun(self) -> &'static str {
        match self {
            Kind::Dataset => "a dataset",
            Kind::Run => "a run folder",
            Kind::Detector => "a detector folder",
            Kind::Cache => "a cache",
            Kind::Heldout => "a held-out environment",
            Kind::Policy => "a policy folder",
            Kind::Eval => "an eval folder",
            Kind::Report => "a report folder",
            Kind::Study => "a study folder (ablations, seeds, scenes)",
        }
    }

    /// A run folder or a dataset: never replaced by another kind, even with `--force`.
    fn protected(self) -> bool {
        matches!(self, Kind::Run | Kind::Dataset)
    }
}

/// The contents of `.aod.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// What the folder is.
    pub kind: Kind,
    /// The command that made it (`aod run`, `aod dataset generate`, ...).
    pub made_by: String,
    /// The config fingerprint it was made with, where the maker has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fingerprint: Option<String>,
    /// [`MARKER_FORMAT`].
    pub format: u32,
}

impl Marker {
    /// A marker of `kind` made by `made_by`, without a fingerprint.
    pub fn new(kind: Kind, made_by: &str) -> Self {
        Self { kind, made_by: made_by.to_string(), fingerprint: None, format: MARKER_FORMAT }
    }

    /// The same with `fingerprint`.
    pub fn with_fingerprint(self, fingerprint: &str) -> Self {
        Self { fingerprint: Some(fingerprint.to_string()), ..self }
    }

    /// The marker of `dir`; `None` when it has none (or one this version cannot read).
    pub fn read(dir: &Path) -> Option<Marker> {
        let bytes = std::fs::read(dir.join(MARKER_FILE)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    /// Writes the marker into `dir` (which must exist).
    pub fn write(&self, dir: &Path) -> Result<()> {
        crate::fsutil::write_json_atomic(&dir.join(MARKER_FILE), self)
    }
}

/// What [`claim_output_dir`] found at the output path.
#[derive(Debug, Clone, PartialEq)]
pub enum Claim {
    /// Nothing, or an empty folder: make it.
    Absent,
    /// A folder of the same kind: the writer's own.
    Ours(Marker),
    /// Something else that `--force` allows to be replaced (or, for a run folder, written into).
    Forced,
}

/// The kind older versions' folders (no marker) show by their layout: a run folder
/// (`stages/`) or a dataset (`annotations.json` and `grid.json`).
fn legacy_kind(dir: &Path) -> Option<Kind> {
    if dir.join("stages").is_dir() {
        Some(Kind::Run)
    } else if dir.join(crate::artifacts::ANNOTATIONS_FILE).is_file() && dir.join(crate::artifacts::GRID_FILE).is_file()
    {
        Some(Kind::Dataset)
    } else {
        None
    }
}

/// The kind `dir` is, by marker or by an older version's layout.
fn kind_of(dir: &Path) -> Option<Kind> {
    Marker::read(dir).map(|m| m.kind).or_else(|| legacy_kind(dir))
}

fn is_empty_dir(dir: &Path) -> Result<bool> {
    Ok(std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?.next().is_none())
}

/// Whether every entry of `dir` is a folder with a marker or a hidden `.aod` file.
fn only_aod_content(dir: &Path) -> Result<bool> {
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        let n = e.file_name().to_string_lossy().into_owned();
        if !(n.starts_with(".aod")
            || n.ends_with(".aod.lock")
            || (e.path().is_dir() && Marker::read(&e.path()).is_some()))
        {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Refuses `--force` on the working folder or one above it, and on a folder that holds a run
/// folder or a dataset.
fn check_force(dir: &Path) -> Result<()> {
    let canon = dir.canonicalize().with_context(|| format!("resolving {}", dir.display()))?;
    if let Ok(cwd) = std::env::current_dir().and_then(|c| c.canonicalize())
        && cwd.starts_with(&canon)
    {
        bail!("{} is the working folder or holds it: aod never replaces it, even with --force", dir.display());
    }
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e.with_context(|| format!("reading {}", dir.display()))?.path();
        if p.is_dir()
            && let Some(k) = kind_of(&p).filter(|k| k.protected())
        {
            bail!("{} holds {} ({}): aod never replaces it, even with --force", dir.display(), k.noun(), p.display());
        }
    }
    Ok(())
}

/// The rule every writer applies to its output folder `path` of `kind` before any work (see
/// the module doc); `made_by` names the writing command in the message.
pub fn claim_output_dir(path: &Path, kind: Kind, made_by: &str, force: bool) -> Result<Claim> {
    let meta = match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Claim::Absent),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        Ok(m) => m,
    };
    let p = path.display();
    if !meta.is_dir() {
        bail!(
            "{p} is a file, not a folder: aod never replaces or moves a file to make {} there, even with --force; choose another --out",
            kind.noun()
        );
    }
    let replace = if kind == Kind::Run { "to write this run into it" } else { "to replace it" };
    match Marker::read(path) {
        Some(m) if m.kind == kind => Ok(Claim::Ours(m)),
        Some(m) if m.kind.protected() => bail!(
            "{p} is {} (made by `{}`): aod never replaces it with {}, even with --force; choose another --out",
            m.kind.noun(),
            m.made_by,
            kind.noun()
        ),
        Some(m) if !force => bail!(
            "{p} exists and was not made by `{made_by}` (it is {}, made by `{}`): choose another --out or pass --force {replace}",
            m.kind.noun(),
            m.made_by
        ),
        Some(_) => check_force(path).map(|()| Claim::Forced),
        None if is_empty_dir(path)? => Ok(Claim::Absent),
        // A run folder that holds only what aod made (a stage command made its output first).
        None if kind == Kind::Run && only_aod_content(path)? => Ok(Claim::Absent),
        None => match legacy_kind(path) {
            Some(k) if k != kind && k.protected() => bail!(
                "{p} is {} made by an older aod (no {MARKER_FILE}): aod never replaces it with {}, even with --force; choose another --out",
                k.noun(),
                kind.noun()
            ),
            _ if !force => bail!(
                "{p} exists and was not made by `{made_by}` (no {MARKER_FILE}: not made by aod, or by an older version): choose another --out or pass --force {replace}"
            ),
            _ => check_force(path).map(|()| Claim::Forced),
        },
    }
}

/// [`claim_output_dir`] for a folder written in place (not staged): after it, the folder exists
/// with `marker` (a forced one replaced, except a run folder, which is written into).
pub fn prepare_output_dir(path: &Path, marker: &Marker, force: bool) -> Result<Claim> {
    let claim = claim_output_dir(path, marker.kind, &marker.made_by, force)?;
    if claim == Claim::Forced && marker.kind != Kind::Run {
        std::fs::remove_dir_all(path).with_context(|| format!("removing {} (--force)", path.display()))?;
    }
    if !matches!(claim, Claim::Ours(_)) {
        std::fs::create_dir_all(path).with_context(|| format!("creating {}", path.display()))?;
        marker.write(path)?;
    }
    Ok(claim)
}

/// The run folder `run`, made (or checked) as a run folder by `made_by`.
pub fn prepare_run_dir(run: &RunDir, made_by: &str, force: bool) -> Result<Claim> {
    prepare_output_dir(&run.dir, &Marker::new(Kind::Run, made_by), force)
}

/// The rule for a single output file (see the module doc): checked before any work.
pub fn claim_output_file(path: &Path, force: bool) -> Result<()> {
    let meta = match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        Ok(m) => m,
    };
    if meta.is_dir() {
        bail!(
            "{} is a folder: aod never replaces a folder with a file, even with --force; choose another --out",
            path.display()
        );
    }
    if force || inside_aod_folder(path) {
        return Ok(());
    }
    bail!(
        "{} exists and was not made by aod (it is not inside a folder aod made): choose another --out or pass --force to replace it",
        path.display()
    )
}

/// Whether a folder above `path` carries a marker.
fn inside_aod_folder(path: &Path) -> bool {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    abs.ancestors().skip(1).any(|d| d.join(MARKER_FILE).is_file())
}

/// A folder written in place by a stage (detector, policy, held-out, eval, report, study),
/// made ready: the writer's lock taken (the run folder's when `dir` is inside `run`), the run
/// folder made a run folder, the folder claimed and marked. Hold the lock while writing.
pub fn begin_output_dir(dir: &Path, kind: Kind, made_by: &str, run: &RunDir, force: bool) -> Result<WriterLock> {
    let lock = lock_for(dir, run)?;
    if dir.starts_with(&run.dir) && dir != run.dir {
        prepare_run_dir(run, made_by, force)?;
    }
    prepare_output_dir(dir, &Marker::new(kind, made_by), force)?;
    Ok(lock)
}

/// The lock for writing `out`: its run folder's when it lies inside `run` or inside a folder
/// marked as a run folder, else its own.
pub fn lock_for(out: &Path, run: &RunDir) -> Result<WriterLock> {
    WriterLock::acquire(&lock_target(out, run))
}

/// What [`lock_for`] locks: `run`'s folder when `out` lies inside it, else what
/// [`lock_enclosing`] locks.
pub fn lock_target(out: &Path, run: &RunDir) -> PathBuf {
    if out.starts_with(&run.dir) { run.dir.clone() } else { enclosing_target(out) }
}

/// The lock for writing `out`: the run folder's it lies in (by marker), else its own.
pub fn lock_enclosing(out: &Path) -> Result<WriterLock> {
    WriterLock::acquire(&enclosing_target(out))
}

/// What [`lock_enclosing`] locks.
fn enclosing_target(out: &Path) -> PathBuf {
    let abs = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    match abs.ancestors().skip(1).find(|d| Marker::read(d).is_some_and(|m| m.kind == Kind::Run)) {
        Some(r) => r.to_path_buf(),
        None => out.to_path_buf(),
    }
}

/// The lock file of `target`: `<parent>/.<name>.aod.lock`.
pub fn lock_path(target: &Path) -> Result<PathBuf> {
    let (parent, name) = parent_and_name(target)?;
    Ok(parent.join(format!(".{name}.aod.lock")))
}

/// The key of `<parent>/<name>`'s lock in [`HELD`]: its lock file's path through the resolved parent.
fn lock_key(parent: &Path, name: &str) -> Result<PathBuf> {
    Ok(parent
        .canonicalize()
        .with_context(|| format!("resolving {}", parent.display()))?
        .join(format!(".{name}.aod.lock")))
}

fn parent_and_name(target: &Path) -> Result<(PathBuf, String)> {
    let abs = std::path::absolute(target).with_context(|| format!("resolving {}", target.display()))?;
    let name = abs
        .file_name()
        .with_context(|| format!("{} names no file or folder", target.display()))?
        .to_string_lossy()
        .into_owned();
    let parent = abs.parent().map_or_else(|| PathBuf::from("/"), Path::to_path_buf);
    Ok((parent, name))
}

/// The locks this process holds, by lock file (canonical): the open file and how many guards.
static HELD: LazyLock<Mutex<HashMap<PathBuf, (File, usize)>>> = LazyLock::new(|| Mutex::new(HashMap::new()));

/// Who holds a lock: written into the lock file by the holder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Holder {
    /// The holder's process id.
    pub pid: u32,
    /// Its command line.
    pub command: String,
    /// When it took the lock (UTC).
    pub since: String,
}

/// One writer's hold on a run folder, a dataset or another output (see the module doc);
/// released when dropped (or when the process dies).
#[derive(Debug)]
pub struct WriterLock {
    key: PathBuf,
}

impl WriterLock {
    /// Takes the lock of `target`, or fails at once naming its holder; re-entrant within the
    /// process. The first taker removes the target's leftovers.
    pub fn acquire(target: &Path) -> Result<Self> {
        let (parent, name) = parent_and_name(target)?;
        std::fs::create_dir_all(&parent).with_context(|| format!("creating {}", parent.display()))?;
        let key = lock_key(&parent, &name)?;
        let mut held = HELD.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, n)) = held.get_mut(&key) {
            *n += 1;
            return Ok(Self { key });
        }
        if let Some(file) = handed_over(&key)? {
            // Held by the parent that started this process for one of its stages.
            held.insert(key.clone(), (file, 1));
            return Ok(Self { key });
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&key)
            .with_context(|| format!("opening the lock file {}", key.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read(&key).ok().and_then(|b| serde_json::from_slice::<Holder>(&b).ok());
                let who = match holder {
                    Some(h) => format!("process {} (`{}`, since {})", h.pid, h.command, h.since),
                    None => "another process".to_string(),
                };
                bail!("{} is in use by {who}; wait for it or stop it", target.display());
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", key.display()));
            }
        }
        let me = Holder { pid: std::process::id(), command: command_line(), since: utc_now() };
        let mut bytes = serde_json::to_vec(&me).context("serialising the lock holder")?;
        bytes.push(b'\n');
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(&bytes))
            .with_context(|| format!("writing the lock file {}", key.display()))?;
        held.insert(key.clone(), (file, 1));
        drop(held);
        remove_leftovers(&parent, &name)?;
        Ok(Self { key })
    }

    /// Whether this process holds the lock of `target`.
    pub fn is_held(target: &Path) -> bool {
        let Ok(path) = lock_path(target) else { return false };
        let key = path.parent().and_then(|p| p.canonicalize().ok()).zip(path.file_name()).map(|(p, n)| p.join(n));
        key.is_some_and(|k| HELD.lock().unwrap_or_else(|e| e.into_inner()).contains_key(&k))
    }
}

impl Drop for WriterLock {
    fn drop(&mut self) {
        let mut held = HELD.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, n)) = held.get_mut(&self.key) {
            *n -= 1;
            if *n == 0 {
                // Closing the file releases the lock.
                held.remove(&self.key);
            }
        }
    }
}

/// The variable that names the lock an `aod run` hands to the stage it runs as a child process.
pub const HANDOFF_LOCK_VAR: &str = "AOD_HANDOFF_LOCK";
/// The variable that names the process that hands it over.
pub const HANDOFF_PID_VAR: &str = "AOD_HANDOFF_PID";

/// The environment with which a child process of this one may write under `target`, whose
/// lock this process holds: the child takes it as held (and leaves the leftovers alone), and
/// exits when this process does.
pub fn handoff_env(target: &Path) -> Result<[(&'static str, String); 2]> {
    let (parent, name) = parent_and_name(target)?;
    let key = lock_key(&parent, &name)?;
    if !HELD.lock().unwrap_or_else(|e| e.into_inner()).contains_key(&key) {
        bail!("{} is not held by this process: nothing to hand over", target.display());
    }
    Ok([(HANDOFF_LOCK_VAR, key.display().to_string()), (HANDOFF_PID_VAR, std::process::id().to_string())])
}

/// When this process was started by the holder of `key` to write under it (see
/// [`handoff_env`]): the lock file, opened without locking, and a watch that ends this process
/// when its parent is gone (so no orphan writes without the lock).
fn handed_over(key: &Path) -> Result<Option<File>> {
    let (Ok(lock), Ok(pid)) = (std::env::var(HANDOFF_LOCK_VAR), std::env::var(HANDOFF_PID_VAR)) else {
        return Ok(None);
    };
    let parent = std::os::unix::process::parent_id();
    if Path::new(&lock) != key || pid.parse::<u32>().ok() != Some(parent) {
        return Ok(None);
    }
    let holder = std::fs::read(key).ok().and_then(|b| serde_json::from_slice::<Holder>(&b).ok());
    if holder.map(|h| h.pid) != Some(parent) {
        return Ok(None);
    }
    let file = File::open(key).with_context(|| format!("opening the lock file {}", key.display()))?;
    static WATCH: std::sync::Once = std::sync::Once::new();
    WATCH.call_once(|| {
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(std::time::Duration::from_millis(50));
                if std::os::unix::process::parent_id() != parent {
                    // The parent died (killed, or failed): stop before writing more under its lock.
                    std::process::exit(130);
                }
            }
        });
    });
    Ok(Some(file))
}

/// `aod <args>`, for the lock file.
fn command_line() -> String {
    let mut args = std::env::args();
    let bin = args.next().map_or_else(
        || "aod".to_string(),
        |a| Path::new(&a).file_name().map_or(a.clone(), |n| n.to_string_lossy().into_owned()),
    );
    std::iter::once(bin).chain(args).collect::<Vec<_>>().join(" ")
}

/// The time now, UTC, as `2026-01-31 12:34:56 UTC`.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Howard Hinnant's days-to-civil.
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Removes what killed writers left of `<parent>/<name>` (see the module doc).
fn remove_leftovers(parent: &Path, name: &str) -> Result<()> {
    let staged = [format!(".aod-staging-{name}-"), format!(".aod-old-{name}-")];
    let temp = format!(".aod-{name}-");
    for e in std::fs::read_dir(parent).with_context(|| format!("reading {}", parent.display()))? {
        let e = e.with_context(|| format!("reading {}", parent.display()))?;
        let n = e.file_name().to_string_lossy().into_owned();
        if staged.iter().any(|s| n.starts_with(s.as_str())) || (n.starts_with(&temp) && n.ends_with(".tmp")) {
            remove_entry(&e.path())?;
        }
    }
    let target = parent.join(name);
    if Marker::read(&target).is_some() {
        remove_leftovers_inside(&target)?;
    }
    Ok(())
}

/// Inside an `aod` folder: every `.aod-staging-*` folder and hidden `*.tmp` file, at any depth.
fn remove_leftovers_inside(dir: &Path) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        let n = e.file_name().to_string_lossy().into_owned();
        let ty = e.file_type().with_context(|| format!("reading {}", e.path().display()))?;
        if n.starts_with(".aod-staging-") || n.starts_with(".aod-old-") || (n.starts_with('.') && n.ends_with(".tmp")) {
            remove_entry(&e.path())?;
        } else if ty.is_dir() {
            remove_leftovers_inside(&e.path())?;
        }
    }
    Ok(())
}

fn remove_entry(path: &Path) -> Result<()> {
    log::warn!("removing {}, left by a stopped command", path.display());
    let r =
        if path.is_dir() && !path.is_symlink() { std::fs::remove_dir_all(path) } else { std::fs::remove_file(path) };
    r.with_context(|| format!("removing the leftover {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg<T: std::fmt::Debug>(r: Result<T>) -> String {
        format!("{:#}", r.unwrap_err())
    }

    #[test]
    fn claims_follow_the_rules() {
        let root = tempfile::tempdir().unwrap();
        let p = |n: &str| root.path().join(n);
        // Absent and empty folders are free.
        assert_eq!(claim_output_dir(&p("none"), Kind::Cache, "aod cache", false).unwrap(), Claim::Absent);
        std::fs::create_dir(p("empty")).unwrap();
        assert_eq!(claim_output_dir(&p("empty"), Kind::Cache, "aod cache", false).unwrap(), Claim::Absent);
        // Same kind: ours.
        std::fs::create_dir(p("cache")).unwrap();
        Marker::new(Kind::Cache, "aod cache").write(&p("cache")).unwrap();
        assert!(matches!(claim_output_dir(&p("cache"), Kind::Cache, "aod cache", false).unwrap(), Claim::Ours(_)));
        // Another kind: --force replaces it.
        let m = msg(claim_output_dir(&p("cache"), Kind::Report, "aod report", false));
        assert!(m.contains("was not made by `aod report` (it is a cache, made by `aod cache`)"), "{m}");
        assert!(m.contains("pass --force to replace it"), "{m}");
        assert_eq!(claim_output_dir(&p("cache"), Kind::Report, "aod report", true).unwrap(), Claim::Forced);
        // A user's folder: --force replaces it, and says so.
        std::fs::create_dir(p("notes")).unwrap();
        std::fs::write(p("notes/a.txt"), "mine").unwrap();
        let m = msg(claim_output_dir(&p("notes"), Kind::Cache, "aod cache", false));
        assert!(m.contains("no .aod.json: not made by aod, or by an older version"), "{m}");
        assert_eq!(claim_output_dir(&p("notes"), Kind::Cache, "aod cache", true).unwrap(), Claim::Forced);
        // A file: never.
        std::fs::write(p("notes.txt"), "mine").unwrap();
        for force in [false, true] {
            let m = msg(claim_output_dir(&p("notes.txt"), Kind::Cache, "aod cache", force));
            assert!(m.contains("is a file, not a folder"), "{m}");
        }
        // A run folder or a dataset where a stage's output was meant: never.
        std::fs::create_dir(p("run")).unwrap();
        Marker::new(Kind::Run, "aod run").write(&p("run")).unwrap();
        let m = msg(claim_output_dir(&p("run"), Kind::Cache, "aod cache", true));
        assert!(
            m.contains("is a run folder (made by `aod run`): aod never replaces it with a cache, even with --force"),
            "{m}"
        );
        // An older version's dataset (no marker) is recognised by its files.
        std::fs::create_dir(p("old-ds")).unwrap();
        std::fs::write(p("old-ds/annotations.json"), "{}").unwrap();
        std::fs::write(p("old-ds/grid.json"), "{}").unwrap();
        let m = msg(claim_output_dir(&p("old-ds"), Kind::Cache, "aod cache", true));
        assert!(m.contains("is a dataset made by an older aod"), "{m}");
        assert_eq!(claim_output_dir(&p("old-ds"), Kind::Dataset, "aod dataset generate", true).unwrap(), Claim::Forced);
        // --force never empties a folder holding a run folder.
        let m = msg(claim_output_dir(root.path(), Kind::Cache, "aod cache", true));
        assert!(m.contains("holds a "), "{m}");
    }

    #[test]
    fn prepare_marks_new_folders_and_keeps_a_run_folder_it_was_forced_into() {
        let root = tempfile::tempdir().unwrap();
        let run = RunDir::new(&root.path().join("run"));
        std::fs::create_dir(&run.dir).unwrap();
        std::fs::write(run.dir.join("old.txt"), "older aod").unwrap();
        assert!(prepare_run_dir(&run, "aod run", false).is_err());
        assert_eq!(prepare_run_dir(&run, "aod run", true).unwrap(), Claim::Forced);
        assert!(run.dir.join("old.txt").exists(), "a run folder is written into, not emptied");
        assert_eq!(Marker::read(&run.dir).unwrap().kind, Kind::Run);
        let det = run.detector().dir;
        prepare_output_dir(&det, &Marker::new(Kind::Detector, "aod train --stage detector"), false).unwrap();
        assert_eq!(Marker::read(&det).unwrap().made_by, "aod train --stage detector");
        // A file inside an aod folder may be replaced; outside, only with --force.
        std::fs::write(run.dir.join("experts.json"), "[]").unwrap();
        claim_output_file(&run.dir.join("experts.json"), false).unwrap();
        std::fs::write(root.path().join("mine.json"), "[]").unwrap();
        let m = msg(claim_output_file(&root.path().join("mine.json"), false));
        assert!(m.contains("was not made by aod"), "{m}");
        claim_output_file(&root.path().join("mine.json"), true).unwrap();
        assert!(msg(claim_output_file(&run.dir, true)).contains("is a folder"));
    }

    #[test]
    fn locks_are_reentrant_in_a_process_and_name_their_holder() {
        let root = tempfile::tempdir().unwrap();
        let target = root.path().join("run");
        let a = WriterLock::acquire(&target).unwrap();
        let b = WriterLock::acquire(&target).unwrap();
        assert!(WriterLock::is_held(&target));
        let holder: Holder = serde_json::from_slice(&std::fs::read(lock_path(&target).unwrap()).unwrap()).unwrap();
        assert_eq!(holder.pid, std::process::id());
        // Another open file description of the same lock file is refused at once.
        let other = File::open(lock_path(&target).unwrap()).unwrap();
        assert!(matches!(other.try_lock(), Err(std::fs::TryLockError::WouldBlock)));
        drop(a);
        assert!(WriterLock::is_held(&target), "the nested guard still holds it");
        drop(b);
        assert!(!WriterLock::is_held(&target));
        other.try_lock().unwrap();
    }

    #[test]
    fn the_first_lock_removes_leftovers_of_its_target_only() {
        let root = tempfile::tempdir().unwrap();
        let p = |n: &str| root.path().join(n);
        for d in [".aod-staging-data-x1", ".aod-old-data-x2", ".aod-staging-other-x3", "data/sub/.aod-staging-y"] {
            std::fs::create_dir_all(p(d)).unwrap();
        }
        for f in [".aod-data-z.tmp", "data/.model.bpk.tmp", "data/sub/.aod-stats.json-q.tmp", "data/keep.tmp"] {
            std::fs::write(p(f), "").unwrap();
        }
        Marker::new(Kind::Dataset, "aod dataset generate").write(&p("data")).unwrap();
        let _lock = WriterLock::acquire(&p("data")).unwrap();
        for gone in [
            ".aod-staging-data-x1",
            ".aod-old-data-x2",
            ".aod-data-z.tmp",
            "data/.model.bpk.tmp",
            "data/sub/.aod-staging-y",
            "data/sub/.aod-stats.json-q.tmp",
        ] {
            assert!(!p(gone).exists(), "{gone} is a leftover");
        }
        for kept in [".aod-staging-other-x3", "data/keep.tmp", "data/.aod.json"] {
            assert!(p(kept).exists(), "{kept} is not a leftover of data");
        }
    }

    #[test]
    fn utc_dates_are_civil() {
        let s = utc_now();
        assert_eq!(s.len(), "2026-01-31 12:34:56 UTC".len(), "{s}");
        assert!(s.starts_with("20"), "{s}");
    }
}
