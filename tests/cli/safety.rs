//! What aod never overwrites (issue 16): outputs that exist and are not aod's, files where a
//! folder goes, run folders and datasets; one writer at a time; leftovers of killed writers.
//! Fast: nothing here trains; the commands are refused before any work, or generate a dataset.

use crate::util::{TestDir, aod_bin};
use serde_json::{Value, json};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");

/// Every file under `dir` (hidden lock files aside), relative path -> bytes, sorted.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            if p.is_dir() {
                out.push((format!("{rel}/"), Vec::new()));
                walk(root, &p, out);
            } else if !rel.ends_with(".aod.lock") {
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// A finished-looking run folder made by `aod run`: its stage folders with a file each.
fn make_run(td: &TestDir) {
    let marker = |kind: &str, by: &str| json!({"kind": kind, "made_by": by, "format": 1}).to_string();
    td.write("runs/smoke/.aod.json", marker("run", "aod run"));
    for (dir, kind, file) in [
        ("detector", "detector", "model.bpk"),
        ("policy-bc", "policy", "policy.bpk"),
        ("policy-dqn", "policy", "policy.bpk"),
        ("eval", "eval", "results.json"),
        ("report", "report", "report.md"),
    ] {
        td.write(format!("runs/smoke/{dir}/.aod.json"), marker(kind, "aod run"));
        td.write(format!("runs/smoke/{dir}/{file}"), format!("{dir} weights"));
    }
    td.write("runs/smoke/experts.json", "[]");
}

/// A user's folder and file beside the run.
fn make_users(td: &TestDir) {
    td.write("notes/todo.txt", "buy milk");
    td.write("notes/photos/a.png", "not really a png");
    td.write("notes.txt", "my notes");
}

#[test]
fn out_on_a_run_folder_an_unrelated_folder_or_a_file_is_refused_and_nothing_moves() {
    let td = TestDir::new();
    make_run(&td);
    make_users(&td);
    let before = tree(td.path());
    // A stage's output onto a run folder: never, even with --force.
    for force in [&[][..], &["--force"]] {
        let mut args = vec!["--config", SMOKE, "cache", "--out", "runs/smoke"];
        args.extend_from_slice(force);
        td.aod(&args).fails_with(&[
            "runs/smoke is a run folder (made by `aod run`): aod never replaces it with a cache, even with --force",
        ]);
    }
    // A folder aod did not make: only with --force.
    td.aod(&["--config", SMOKE, "cache", "--out", "notes"]).fails_with(&[
        "notes exists and was not made by `aod cache` (no .aod.json: not made by aod, or by an older version): \
         choose another --out or pass --force to replace it",
    ]);
    // A file where a folder goes: never, and never renamed aside.
    for force in [&[][..], &["--force"]] {
        let mut args = vec!["--config", SMOKE, "cache", "--out", "notes.txt"];
        args.extend_from_slice(force);
        td.aod(&args).fails_with(&["notes.txt is a file, not a folder: aod never replaces or moves a file"]);
    }
    // Another stage's folder inside the run: only with --force.
    td.aod(&["--config", SMOKE, "cache", "--out", "runs/smoke/report"]).fails_with(&[
        "runs/smoke/report exists and was not made by `aod cache` (it is a report folder, made by `aod run`)",
    ]);
    assert_eq!(tree(td.path()), before, "nothing of the run or of the user's changed");
}

#[test]
fn dataset_generate_never_replaces_a_file_or_a_run_folder_even_with_force() {
    let td = TestDir::new();
    make_run(&td);
    make_users(&td);
    // An older aod's run folder (no marker, but its `stages/` stamps).
    td.write("runs/old/stages/dataset.json", "{}");
    td.write("runs/old/detector/model.bpk", "old weights");
    let before = tree(td.path());
    td.aod(&["--config", SMOKE, "dataset", "generate", "--force", "--out", "notes.txt"])
        .fails_with(&["notes.txt is a file, not a folder: aod never replaces or moves a file to make a dataset there"]);
    td.aod(&["--config", SMOKE, "dataset", "generate", "--force", "--out", "runs/smoke"])
        .fails_with(&["runs/smoke is a run folder (made by `aod run`): aod never replaces it with a dataset"]);
    td.aod(&["--config", SMOKE, "dataset", "generate", "--force", "--out", "runs/old"])
        .fails_with(&["runs/old is a run folder made by an older aod (no .aod.json): aod never replaces it"]);
    td.aod(&["--config", SMOKE, "dataset", "generate", "--out", "notes"])
        .fails_with(&["notes exists and was not made by `aod dataset generate`", "pass --force to replace it"]);
    // --force never empties the working folder or a folder holding a run folder.
    td.aod(&["--config", SMOKE, "dataset", "generate", "--force", "--out", "."])
        .fails_with(&["aod never replaces it, even with --force"]);
    td.aod(&["--config", SMOKE, "dataset", "generate", "--force", "--out", "runs"])
        .fails_with(&["runs holds a run folder", "aod never replaces it, even with --force"]);
    assert_eq!(tree(td.path()), before, "nothing renamed (no notes.old.tmp), nothing deleted");
}

/// The smoke config with `dataset.dir` set to `dir`, as `exp.json`.
fn smoke_with_dataset(td: &TestDir, dir: &str) {
    let mut cfg: Value = serde_json::from_slice(&std::fs::read(SMOKE).unwrap()).unwrap();
    cfg["dataset"]["dir"] = json!(dir);
    td.write("exp.json", cfg.to_string());
}

#[test]
fn aod_run_never_regenerates_a_folder_it_did_not_make() {
    let td = TestDir::new();
    make_run(&td);
    make_users(&td);
    // As after a run that generated its dataset: the dataset stage's stamp says it made it.
    let stamp = json!({"stage": "dataset", "fingerprint": "0123456789abcdef", "seconds": 1.0, "found": false});
    td.write("runs/smoke/stages/dataset.json", stamp.to_string());
    smoke_with_dataset(&td, "notes");
    let before = tree(&td.join("notes"));
    td.aod(&["--config", "exp.json", "run"]).fails_with(&[
        "the dataset at notes does not load; `aod run` did not make it, so it never replaces it",
        "aod dataset generate --force --out notes",
    ]);
    assert_eq!(tree(&td.join("notes")), before, "the user's folder is untouched");
    assert_eq!(std::fs::read_to_string(td.join("notes.txt")).unwrap(), "my notes");
    // A file as the dataset: refused as well.
    smoke_with_dataset(&td, "notes.txt");
    td.aod(&["--config", "exp.json", "run"]).fails_with(&["notes.txt is a file, not a folder"]);
    assert_eq!(std::fs::read_to_string(td.join("notes.txt")).unwrap(), "my notes");
}

#[test]
fn a_run_folder_aod_did_not_make_needs_force_and_single_files_outside_aod_folders_too() {
    let td = TestDir::new();
    make_users(&td);
    td.write("runs/smoke/mine.txt", "a user's file in the run's place");
    td.aod(&["--config", SMOKE, "run"])
        .fails_with(&["runs/smoke exists and was not made by `aod run`", "pass --force to write this run into it"]);
    assert!(!td.join("runs/smoke/.aod.json").exists());
    // `aod map --out` onto a file of the user's: only with --force.
    td.write("gt.json", json!({"images": [], "annotations": [], "categories": []}).to_string());
    td.write("dets.json", "[]");
    td.aod(&["map", "--gt", "gt.json", "--detections", "dets.json", "--out", "notes.txt"])
        .fails_with(&["notes.txt exists and was not made by aod (it is not inside a folder aod made): \
         choose another --out or pass --force to replace it"]);
    assert_eq!(std::fs::read_to_string(td.join("notes.txt")).unwrap(), "my notes");
    td.aod(&["map", "--gt", "gt.json", "--detections", "dets.json", "--out", "notes"])
        .fails_with(&["notes is a folder: aod never replaces a folder with a file"]);
}

/// Waits until `lock` names `pid` (the holder writes it right after it takes the lock).
fn wait_for_holder(lock: &Path, pid: u32) {
    let start = Instant::now();
    loop {
        let holder: Option<Value> = std::fs::read(lock).ok().and_then(|b| serde_json::from_slice(&b).ok());
        if holder.is_some_and(|h| h["pid"] == pid) {
            return;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "{} never named process {pid}", lock.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The `.aod-staging-<name>-*` folders in `dir`.
fn staging(dir: &Path, name: &str) -> Vec<String> {
    let prefix = format!(".aod-staging-{name}-");
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

#[test]
fn one_writer_at_a_time_a_killed_writers_lock_and_staging_folder_are_taken_over() {
    let td = TestDir::new();
    // A tiny grid for the writer that must finish; the smoke one on one thread for the one
    // that is killed while it renders.
    let mut tiny: Value = serde_json::from_slice(&std::fs::read(SMOKE).unwrap()).unwrap();
    tiny["dataset"]["grid"] =
        json!({"longitudes_deg": [0, 90], "wrap_longitude": false, "latitudes_deg": [45], "distances_m": [40]});
    td.write("tiny.json", tiny.to_string());
    let mut first = Command::new(aod_bin())
        .args(["--config", SMOKE, "-q", "dataset", "generate", "--out", "ds"])
        .current_dir(td.path())
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let lock = td.join(".ds.aod.lock");
    wait_for_holder(&lock, first.id());
    // Its staging folder appears as it starts to render.
    let start = Instant::now();
    while staging(td.path(), "ds").is_empty() {
        assert!(start.elapsed() < Duration::from_secs(60), "no staging folder");
        std::thread::sleep(Duration::from_millis(50));
    }

    // A second writer of the same dataset exits at once, naming the first.
    let t0 = Instant::now();
    let second = td.aod(&["--config", "tiny.json", "-q", "dataset", "generate", "--force", "--out", "ds"]);
    second.fails_with(&[
        &format!("ds is in use by process {} (`", first.id()),
        "dataset generate --out ds`, since 20",
        "wait for it or stop it",
    ]);
    assert!(t0.elapsed() < Duration::from_secs(10), "the second writer did not wait");
    assert_eq!(staging(td.path(), "ds").len(), 1, "a live writer's staging folder is left alone");
    assert!(first.try_wait().unwrap().is_none(), "the first writer is still rendering");

    // Killed, it leaves its staging folder and its lock file; the OS releases the lock.
    first.kill().unwrap();
    first.wait().unwrap();
    assert_eq!(staging(td.path(), "ds").len(), 1);
    let out = td.aod(&["--config", "tiny.json", "-q", "dataset", "generate", "--out", "ds"]).success().to_string();
    assert!(out.contains("12 images"), "6 scenarios (3 of them val) x 2 views: {out}");
    assert!(staging(td.path(), "ds").is_empty(), "the killed writer's staging folder is removed");
    let marker: Value = serde_json::from_slice(&std::fs::read(td.join("ds/.aod.json")).unwrap()).unwrap();
    assert_eq!(marker, json!({"kind": "dataset", "made_by": "aod dataset generate", "format": 1}));
    // The same kind with --force is replaced as before.
    td.aod(&["--config", "tiny.json", "-q", "dataset", "generate", "--out", "ds"])
        .fails_with(&["ds already exists; pass --force to replace it"]);
    td.aod(&["--config", "tiny.json", "-q", "dataset", "generate", "--force", "--out", "ds"]).success();
}

#[test]
fn a_stage_command_cannot_write_into_a_run_folder_that_aod_run_is_writing() {
    let td = TestDir::new();
    let mut run = Command::new(aod_bin())
        .args(["--config", SMOKE, "-q", "run"])
        .current_dir(td.path())
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_holder(&td.join("runs/.smoke.aod.lock"), run.id());
    td.aod(&["--config", SMOKE, "-q", "train", "--stage", "detector"])
        .fails_with(&[&format!("runs/smoke is in use by process {} (`", run.id()), "run`, since "]);
    td.aod(&["--config", SMOKE, "-q", "run"]).fails_with(&[&format!("runs/smoke is in use by process {}", run.id())]);
    assert!(run.try_wait().unwrap().is_none(), "aod run is still at its first stage");
    run.kill().unwrap();
    run.wait().unwrap();
    // The lock died with it: the stage command now gets past the lock (to the dataset the
    // killed run never finished).
    td.aod(&["--config", SMOKE, "-q", "train", "--stage", "detector"]).fails_with(&["datasets/smoke"]);
    let marker: Value = serde_json::from_slice(&std::fs::read(td.join("runs/smoke/.aod.json")).unwrap()).unwrap();
    assert_eq!(marker["kind"], "run");
}
