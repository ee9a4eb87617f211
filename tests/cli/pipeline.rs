//! `aod run` end to end on the smoke config at 96 x 64 pixels (`util::small_smoke_config`, CI
//! time; every budget as `configs/smoke.json` has it): every stage from nothing, the table at the
//! end, then a second run that skips everything, DCCL beside bc and dqn against DCCL alone on
//! one thread, then a run killed during DQN that continues without redoing the earlier stages
//! and gives the same results as the uninterrupted one.

use crate::util::{TestDir, json, write_small_smoke};
use serde_json::{Value, json};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The config file `write_small_smoke` writes in the test's folder.
const SMOKE: &str = "smoke.json";

/// Every file under `dir` with its size and modification time: equal trees were not written.
fn tree(dir: &std::path::Path) -> Vec<(std::path::PathBuf, u64, std::time::SystemTime)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let (path, meta) = (e.as_ref().unwrap().path(), e.unwrap().metadata().unwrap());
            if meta.is_dir() {
                todo.push(path);
            } else {
                out.push((path, meta.len(), meta.modified().unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// results.json without the fields that depend on timing.
fn figures(td: &TestDir) -> Value {
    let mut v = json(td, "runs/smoke/eval/results.json");
    v.as_object_mut().unwrap().remove("speed");
    for (_, p) in v["policies"].as_object_mut().unwrap() {
        p.as_object_mut().unwrap().remove("steps_per_s");
    }
    v
}

#[test]
fn run_makes_every_stage_skips_them_again_and_continues_after_a_kill() {
    let td = TestDir::new();
    assert_eq!(write_small_smoke(&td), SMOKE);
    let out = td.aod(&["--config", SMOKE, "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (10 run, 0 up to date)"), "{out}");
    for policy in
        ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"]
    {
        assert!(out.lines().any(|l| l.starts_with(policy)), "the table lacks {policy}:\n{out}");
    }
    for f in [
        "runs/smoke/config.json",
        "runs/smoke/eval/results.json",
        "runs/smoke/eval/episodes.json",
        "runs/smoke/eval/episodes.mcap",
        "runs/smoke/report/report.md",
        "runs/smoke/report/figures/map_per_step.png",
        "runs/smoke/policy-dccl/policy.bpk",
    ] {
        assert!(td.join(f).exists(), "{f} missing");
    }
    let back = aod::record::read_summary(&td.join("runs/smoke/eval/episodes.mcap")).unwrap();
    assert!(back.images_decoded > 0 && back.messages.len() == 7, "{:?}", back.messages);
    let first = figures(&td);
    let p = &first["policies"];
    assert!(p["oracle"]["map"].as_f64() >= p["original"]["map"].as_f64());
    for stage in ["dataset", "detector", "cache", "folds", "experts", "bc", "dqn", "dccl", "eval", "report"] {
        let s = json(&td, &format!("runs/smoke/stages/{stage}.json"));
        assert_eq!(s["stage"], stage);
        assert!(!td.join(format!("runs/smoke/stages/{stage}.started.json")).exists());
    }

    // No training stage read a val or test scenario: each records what it learned on (and chose
    // its checkpoint on), and those are the split's `train` (and `val`).
    let split = json(&td, "datasets/smoke/split.json");
    let list =
        |v: &Value| -> Vec<String> { v.as_array().unwrap().iter().map(|n| n.as_str().unwrap().into()).collect() };
    let (train, val, test) = (list(&split["train"]), list(&split["val"]), list(&split["test"]));
    assert_eq!((train.len(), val.len(), test.len()), (2, 3, 1), "{split}");
    for (stage, chooses) in [("detector", false), ("policy-bc", false), ("policy-dqn", true), ("policy-dccl", true)] {
        let m = json(&td, &format!("runs/smoke/{stage}/metrics.json"));
        let learned = list(&m["scenarios"]["learned_on"]);
        assert!(!learned.is_empty() && learned.iter().all(|n| train.contains(n)), "{stage} learned on {learned:?}");
        let chose = list(&m["scenarios"]["chose_on"]);
        assert_eq!(chose, if chooses { val.clone() } else { vec![] }, "{stage} chose on {chose:?}");
    }

    // The held-out environment: every scenario, the test ones copied from the main cache.
    let folds = json(&td, "runs/smoke/heldout/folds.json");
    assert_eq!(folds["folds"].as_array().unwrap().len(), 2, "{folds}");
    let held = json(&td, "runs/smoke/heldout/map_matrix.json");
    let main = json(&td, "runs/smoke/cache/map_matrix.json");
    let split = &main["split"];
    for name in split["test"].as_array().unwrap() {
        let n = name.as_str().unwrap();
        assert_eq!(held["scenarios"][n], main["scenarios"][n], "test scenario {n}");
    }
    for name in split["train"].as_array().unwrap() {
        assert!(held["scenarios"][name.as_str().unwrap()].is_array(), "training scenario {name}");
    }
    for f in ["runs/smoke/heldout/fold-0/model.bpk", "runs/smoke/heldout/fold-1/metrics.json"] {
        assert!(td.join(f).exists(), "{f} missing");
    }

    // Unchanged: nothing runs.
    let first_out = out;
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (0 run, 10 up to date)"), "{out}");
    // The table once, whether the eval stage ran or was current.
    for o in [&first_out, &out] {
        assert_eq!(o.lines().filter(|l| l.starts_with("oracle")).count(), 1, "{o}");
    }

    // The same protocol on val, beside the test figures, which stay as they are.
    let o = td.aod(&["--config", SMOKE, "-q", "eval", "--split", "val", "--speed-episodes", "0"]).success().to_string();
    assert!(o.contains("(val split of"), "{o}");
    let v = json(&td, "runs/smoke/eval-val/results.json");
    assert_eq!(
        (v["split"].as_str(), v["episodes"].as_u64()),
        (Some("val"), Some(3 * 120)),
        "3 val scenarios x 120 views"
    );
    assert_eq!(figures(&td), first);
    // A recording of a policy not evaluated is refused before any work.
    td.aod(&["--config", SMOKE, "-q", "eval", "--policy", "original", "--record", "x.mcap", "--record-policy", "dqn"])
        .fails_with(&["--record-policy (or record.policy) dqn: not among the evaluated policies (original)"]);
    assert!(!td.join("x.mcap").exists());

    // DCCL ran in a process of its own beside bc and dqn (2 threads: one each); on one thread
    // `aod run` runs it in its own process, after the others. Same weights, same figures.
    // `aod run` was not quiet, so neither was the child: its log shows its evaluations as they
    // came (under `-q`, only its summary) and ends with its summary.
    let log = std::fs::read_to_string(td.join("runs/smoke/stages/dccl.log")).unwrap();
    assert!(log.lines().any(|l| l.starts_with("step ") && l.contains("validation mAP")), "{log}");
    assert!(log.lines().last().is_some_and(|l| l.contains("dccl: 160 steps")), "{log}");
    let dccl = td.join("runs/smoke/policy-dccl/policy.bpk");
    let beside = aod::training::tensor_digest(&dccl).unwrap();
    let out = td.aod_env(&[("RAYON_NUM_THREADS", "1")], &["--config", SMOKE, "-q", "run", "--from", "dccl"]);
    let out = out.success().to_string();
    assert!(out.contains("run: 10 stages (3 run, 7 up to date)"), "dccl, eval and report: {out}");
    assert_eq!(aod::training::tensor_digest(&dccl).unwrap(), beside, "DCCL alone on one thread");
    assert_eq!(figures(&td), first, "the same results one stage after another");

    // DCCL and DQN stopped at a checkpoint (`--max-steps` ends at one; DQN's epsilon still
    // decays over the 400 of dqn.updates) and resumed: the network ends as the run's did
    // (`online.bpk`; the best may differ, the stop adding a candidate).
    for (stage, stop, counter, summary) in
        [("dccl", 100, "step", "dccl: 160 steps"), ("dqn", 200, "update", "dqn: 400 updates")]
    {
        let out_dir = format!("{stage}-x");
        let stopped = ["--config", SMOKE, "-q", "train", "--stage", stage, "--out", &out_dir];
        td.aod(&[&stopped[..], &["--max-steps", &stop.to_string()]].concat()).success();
        assert_eq!(json(&td, &format!("{out_dir}/state.json"))[counter].as_u64(), Some(stop), "{stage}");
        let out = td.aod(&[&stopped[..], &["--resume"]].concat()).success().to_string();
        assert!(out.contains(summary), "{out}");
        assert_eq!(
            aod::training::tensor_digest(&td.join(format!("{out_dir}/online.bpk"))).unwrap(),
            aod::training::tensor_digest(&td.join(format!("runs/smoke/policy-{stage}/online.bpk"))).unwrap(),
            "{stage} resumed at {counter} {stop}"
        );
    }

    // An output deleted by hand is not current: its stage runs again, and what reads it.
    std::fs::remove_file(td.join("runs/smoke/report/report.md")).unwrap();
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (1 run, 9 up to date)"), "{out}");
    assert!(td.join("runs/smoke/report/report.md").exists());

    // Deleted weights: the stage that makes them runs again; it gives the same tensors, so what
    // reads them stays current (weights are compared by their tensors, not the file's bytes).
    let weights = td.join("runs/smoke/policy-dqn/policy.bpk");
    let tensors = aod::training::tensor_digest(&weights).unwrap();
    std::fs::remove_file(&weights).unwrap();
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (1 run, 9 up to date)"), "dqn only: {out}");
    assert_eq!(aod::training::tensor_digest(&weights).unwrap(), tensors);

    // Changed bytes in the cache's records (same size): the cache is built again; the same
    // detector gives the same bytes, so what reads it stays current.
    let features = td.join("runs/smoke/cache/features.npy");
    let good = std::fs::read(&features).unwrap();
    let mut bad = good.clone();
    for b in &mut bad[good.len() / 3..good.len() / 3 + 4096] {
        *b ^= 0x5a;
    }
    std::fs::write(&features, &bad).unwrap();
    td.aod(&["--config", SMOKE, "-q", "train", "--stage", "bc", "--out", "bc-x"]).fails_with(&[
        "features.npy",
        "changed after the cache was built",
        "aod cache --force",
    ]);
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (1 run, 9 up to date)"), "the cache only: {out}");
    assert_eq!(std::fs::read(&features).unwrap(), good);

    // Two images of the dataset swapped: what was made from it is stale and refused by the
    // stage commands, naming the dataset; swapped back, everything is current again. (`aod run`
    // reruns every stage after such an edit: see the unit tests of `pipeline`.)
    let images = td.join("datasets/smoke/images");
    let scenario = std::fs::read_dir(&images).unwrap().next().unwrap().unwrap().path();
    let mut views: Vec<_> = std::fs::read_dir(&scenario).unwrap().map(|e| e.unwrap().path()).collect();
    views.sort();
    let (a, b) = (std::fs::read(&views[0]).unwrap(), std::fs::read(&views[1]).unwrap());
    std::fs::write(&views[0], &b).unwrap();
    std::fs::write(&views[1], &a).unwrap();
    td.aod(&["--config", SMOKE, "-q", "train", "--stage", "bc", "--out", "bc-x"])
        .fails_with(&["built with dataset", "aod cache --force"]);
    std::fs::write(&views[0], &a).unwrap();
    std::fs::write(&views[1], &b).unwrap();
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (0 run, 10 up to date)"), "{out}");

    // An ablation table made after the report makes the report stale; the new one shows it.
    let table = json!({
        "study": "hparams",
        "columns": ["gamma", "learning rate", "mAP", "gap closed"],
        "rows": [{ "name": "gamma 0.98, lr 0.001", "values": { "gamma": 0.98, "learning rate": 0.001, "mAP": 0.5, "gap closed": null } }],
        "note": "a hand-made table"
    });
    td.write("runs/smoke/ablate/hparams/table.json", serde_json::to_string(&table).unwrap());
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (1 run, 9 up to date)"), "the report: {out}");
    let md = std::fs::read_to_string(td.join("runs/smoke/report/report.md")).unwrap();
    assert!(md.contains("gamma 0.98, lr 0.001") && md.contains("a hand-made table"), "{md}");
    std::fs::remove_dir_all(td.join("runs/smoke/ablate")).unwrap();

    // Killed during DQN (forced by --from), then run again: the stages before DQN are kept.
    let mut child = Command::new(crate::util::aod_bin())
        .args(["--config", SMOKE, "-q", "run", "--from", "dqn"])
        .current_dir(td.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = td.join("runs/smoke/stages/dqn.started.json");
    let t0 = Instant::now();
    while !started.exists() {
        assert!(t0.elapsed() < Duration::from_secs(600), "DQN never started");
        assert!(child.try_wait().unwrap().is_none(), "aod run ended before DQN started");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Killed once DQN has begun (its finished marker is gone; its start weights are written).
    let marker = td.join("runs/smoke/policy-dqn/metrics.json");
    while marker.exists() {
        assert!(t0.elapsed() < Duration::from_secs(600), "DQN never began");
        assert!(child.try_wait().unwrap().is_none(), "aod run ended before DQN began");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!td.join("runs/smoke/stages/dqn.json").exists(), "a killed stage is not stamped done");
    // A killed DQN is never evaluated as `dqn` (its start weights are not a finished policy),
    // and its row is never dropped silently: the default set is every policy.
    td.aod(&["--config", SMOKE, "-q", "eval", "--speed-episodes", "0", "--out", "eval-killed"]).fails_with(&[
        "policy `dqn` has no finished checkpoint",
        "not finished",
        "aod train --stage dqn",
        "--policy original,random,best-fixed-view,best-fixed-sequence,greedy,oracle,dccl,bc",
    ]);
    assert!(!td.join("eval-killed/results.json").exists());
    let out = td
        .aod(&[
            "--config",
            SMOKE,
            "-q",
            "eval",
            "--policy",
            "original,random,oracle,dccl,bc",
            "--speed-episodes",
            "0",
            "--out",
            "eval-killed",
        ])
        .success()
        .to_string();
    assert!(!out.lines().any(|l| l.starts_with("dqn")), "{out}");
    assert!(out.lines().any(|l| l.starts_with("bc")), "{out}");
    td.aod(&["--config", SMOKE, "-q", "eval", "--policy", "dqn", "--out", "eval-killed"]).fails_with(&[
        "policy `dqn` has no finished checkpoint",
        "not finished",
        "aod train --stage dqn",
    ]);
    let out = td.aod(&["--config", SMOKE, "-q", "run"]).success().to_string();
    // dqn again, with the uninterrupted run's tensors: what reads it stays current (the report
    // runs again as the ablation table it showed is gone).
    assert!(out.contains("run: 10 stages (2 run, 8 up to date)"), "{out}");
    assert_eq!(aod::training::tensor_digest(&weights).unwrap(), tensors, "the continued run's weights");
    assert_eq!(figures(&td), first, "the continued run gives the uninterrupted run's results");

    // Without the held-out environment the RL stages stop with a clear error.
    std::fs::rename(td.join("runs/smoke/heldout/folds.json"), td.join("folds.json")).unwrap();
    td.aod(&["--config", SMOKE, "-q", "train", "--stage", "dqn", "--out", "dqn-x"])
        .fails_with(&["no held-out environment", "aod train --stage folds"]);
    std::fs::rename(td.join("folds.json"), td.join("runs/smoke/heldout/folds.json")).unwrap();

    // Another seed runs in a folder of its own and never re-renders the dataset: killed once its
    // dataset stage is done, it has left the dataset and the config's run folder as they were.
    let (dataset_before, run_before) = (tree(&td.join("datasets/smoke")), tree(&td.join("runs/smoke")));
    let mut child = Command::new(crate::util::aod_bin())
        .args(["--seed", "7", "--config", SMOKE, "-q", "run"])
        .current_dir(td.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !td.join("runs/smoke-seed7/stages/dataset.json").exists() {
        assert!(t0.elapsed() < Duration::from_secs(300), "the dataset stage of seed 7 never ended");
        assert!(child.try_wait().unwrap().is_none(), "aod --seed 7 run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(json(&td, "runs/smoke-seed7/stages/dataset.json")["found"].as_bool().unwrap(), "used as found");
    assert_eq!(tree(&td.join("datasets/smoke")), dataset_before, "the dataset is untouched");
    assert_eq!(tree(&td.join("runs/smoke")), run_before, "the config's own run folder is untouched");
    let seven = json(&td, "runs/smoke-seed7/config.json");
    assert_eq!((seven["seed"].as_u64(), seven["name"].as_str()), (Some(7), Some("smoke-seed7")));
    std::fs::remove_dir_all(td.join("runs/smoke-seed7")).unwrap();

    // The seed study, one seed to keep CI short: seed 0 is the run's own policies (trained with
    // the very same config, so linked, the detector and cache too), evaluated in its own folder.
    // Run again, it is kept. (A seed that trains anew runs the stages the tests above cover,
    // in a process of its own with `--jobs`; CI does not pay for one.)
    let study = ["--config", SMOKE, "-q", "study", "seeds", "--seeds", "1"];
    let out = crate::util::squeezed(td.aod(&study).success());
    assert!(out.contains("study seeds: 1 seeds (1 made, 0 kept)"), "{out}");
    assert!(out.contains("| dqn vs dccl |") && out.contains("| bc vs original |"), "{out}");
    let summary = json(&td, "runs/smoke/seeds/summary.json");
    assert_eq!(summary["seeds"], json!([0]));
    for p in ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"] {
        assert_eq!(summary["policies"][p]["per_seed"].as_array().map(Vec::len), Some(1), "{p}: {summary}");
    }
    let seed0 = json(&td, "runs/smoke/seeds/seed-0/seed.json");
    for p in ["original", "random", "dccl", "bc", "dqn"] {
        assert_eq!(seed0["policies"][p]["map"], first["policies"][p]["map"], "seed 0 is the run: {p}");
    }
    let shared = |run: &str| std::fs::read(td.join(run).join("detector/model.bpk")).unwrap();
    assert_eq!(shared("runs/smoke/seeds/seed-0"), shared("runs/smoke"), "the run's detector, shared");
    let out = td.aod(&study).success().to_string();
    assert!(out.contains("study seeds: 1 seeds (0 made, 1 kept)"), "{out}");

    // A config change reruns what depends on it only.
    let cfg = std::fs::read_to_string(td.join(SMOKE))
        .unwrap()
        .replace("\"stop_mean_rate\": 0.0001", "\"stop_mean_rate\": 0.001");
    td.write("smoke2.json", cfg);
    let out = td.aod(&["--config", "smoke2.json", "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (3 run, 7 up to date)"), "dqn, eval, report: {out}");
}
