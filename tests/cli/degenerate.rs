//! Degenerate settings and data: every command on a dataset whose `train` (then `test`) split
//! is empty, and budgets that would do nothing, either work or stop with a clear message;
//! none panics (exit code 101). A small grid of the smoke world keeps it to a few seconds of
//! training.

use crate::util::{Run, TestDir, json};
use serde_json::{Value, json};

/// The smoke config at 96 x 64 pixels on a 4 x 2 x 2 grid (16 views per scenario), with
/// budgets to match.
fn small_config() -> Value {
    let mut cfg = crate::util::small_smoke_config();
    cfg["name"] = json!("deg");
    cfg["dataset"]["dir"] = json!("data");
    cfg["dataset"]["grid"] = json!({
        "longitudes_deg": [0, 90, 180, 270], "wrap_longitude": true,
        "latitudes_deg": [30, 60], "distances_m": [40, 80]
    });
    cfg["heldout"]["folds"] = json!(0);
    cfg["dqn"]["updates"] = json!(20);
    cfg["dqn"]["learning_starts"] = json!(32);
    cfg["dqn"]["eval_every_steps"] = json!(10);
    cfg["dccl"]["steps"] = json!(60);
    cfg["dccl"]["warmup_steps"] = json!(32);
    cfg["dccl"]["eval_every_steps"] = json!(10);
    cfg["ablate"]["dqn_updates"] = json!(20);
    cfg["ablate"]["finetune_updates"] = json!(4);
    cfg
}

/// Writes `cfg` as `file` in `td`.
fn write_config(td: &TestDir, file: &str, cfg: &Value) {
    td.write(file, serde_json::to_string_pretty(cfg).unwrap());
}

/// `aod -c deg.json -q ARGS`.
fn aod(td: &TestDir, args: &[&str]) -> Run {
    let mut all = vec!["--config", "deg.json", "-q"];
    all.extend_from_slice(args);
    td.aod(&all)
}

/// Asserts that the run did not panic: exit 0, or exit 1 with an `error:` line.
#[track_caller]
fn no_panic(run: &Run) {
    assert_ne!(run.code, Some(101), "aod {:?} panicked:\n{}", run.args, run.stderr);
    if run.code != Some(0) {
        run.fails_with(&["error: "]);
    }
}

/// Every one of these configs is refused at load time, the field named.
#[test]
fn degenerate_configs_are_refused_before_any_work() {
    let td = TestDir::new();
    type Spoil = fn(&mut Value);
    let cases: [(Spoil, &str); 10] = [
        (|c| c["bc"]["epochs"] = json!(0), "config field `bc.epochs` = 0: expected at least 1"),
        (|c| c["detector"]["epochs"] = json!(0), "config field `detector.epochs` = 0: expected at least 1"),
        (|c| c["dqn"]["updates"] = json!(0), "config field `dqn.updates` = 0: expected at least 1"),
        (|c| c["dqn"]["learning_starts"] = json!(200_000), "config field `dqn.learning_starts` = 200000"),
        (|c| c["detector"]["focal_gamma"] = json!(-3), "config field `detector.focal_gamma` = -3"),
        (|c| c["detector"]["top_k_per_level"] = json!(0), "config field `detector.top_k_per_level` = 0"),
        (|c| c["detector"]["max_detections"] = json!(0), "config field `detector.max_detections` = 0"),
        (|c| c["dqn"]["max_steps"] = json!(0), "config field `dqn.max_steps` = 0"),
        (|c| c["dccl"]["steps"] = json!(10), "config field `dccl.steps` = 10: expected at least 33 steps"),
        (|c| c["name"] = json!(".."), "config field `name` = \"..\": expected a non-empty folder name"),
    ];
    for (spoil, message) in cases {
        let mut cfg = small_config();
        spoil(&mut cfg);
        write_config(&td, "deg.json", &cfg);
        aod(&td, &["train", "--stage", "bc"]).fails_with(&["deg.json", message]);
    }
    td.write("deg.json", "[\"deg\", 0]");
    aod(&td, &["run"]).fails_with(&["deg.json", "expected a JSON object", "found an array"]);
    td.write("deg.json", r#"{"dqn": {"gamma": NaN}}"#);
    aod(&td, &["run"]).fails_with(&["deg.json", "NaN and Infinity are not JSON numbers"]);
    write_config(&td, "deg.json", &small_config());
    aod(&td, &["run", "--out", "runs/.."]).fails_with(&["--out runs/..", "expected a run folder"]);
    // A zero step cap is a usage error (exit 2), never a run.
    for args in [&["eval", "--max-steps", "0"][..], &["train", "--stage", "dqn", "--max-steps", "0"]] {
        let run = aod(&td, args);
        assert_eq!(run.code, Some(2), "{:?}: {}", run.args, run.stderr);
        assert!(
            run.stderr.contains("--max-steps") && run.stderr.contains("0 would do nothing: expected at least 1"),
            "{}",
            run.stderr
        );
    }
    assert!(!td.join("runs").exists(), "nothing was written");
}

#[test]
fn every_command_on_an_empty_split_fails_cleanly_or_works() {
    let td = TestDir::new();
    write_config(&td, "deg.json", &small_config());
    aod(&td, &["dataset", "generate"]).success();
    let split: Value = serde_json::from_slice(&std::fs::read(td.join("data/split.json")).unwrap()).unwrap();
    let names: Vec<Value> =
        ["train", "val", "test"].iter().flat_map(|k| split[k].as_array().unwrap().clone()).collect();

    // The seed study shares the run's detector, cache and experts: without them it says so.
    aod(&td, &["study", "seeds", "--seeds", "2"]).fails_with(&["detector is missing", "with `aod run`"]);
    aod(&td, &["study", "seeds", "--seeds", "0"]).fails_with(&["--seeds 0: the study needs at least one seed"]);
    // A budget inside the first epoch would save nothing: refused before any work.
    aod(&td, &["train", "--stage", "detector", "--max-steps", "1"])
        .fails_with(&["--max-steps 1 ends inside the detector's first epoch", "pass --max-steps 4 or more"]);
    assert!(!td.join("runs/deg/detector").exists());
    // On the dataset's own split: a detector, its cache, experts and behaviour cloning.
    aod(&td, &["train", "--stage", "detector"]).success();
    aod(&td, &["cache"]).success();
    aod(&td, &["astar-experts"]).success();
    aod(&td, &["train", "--stage", "bc", "--max-steps", "1"])
        .fails_with(&["--max-steps 1 ends inside behaviour cloning's first epoch"]);
    aod(&td, &["train", "--stage", "bc"]).success();

    // More worlds: each size learns on the first n training scenarios, the detector and
    // experts shared; BC's epochs hold the smallest size's expert steps.
    let train: Vec<String> = split["train"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().into()).collect();
    assert_eq!(train.len(), 2);
    aod(&td, &["study", "scenes", "--sizes", "1,3", "--seeds", "1"])
        .fails_with(&["--sizes asks for 3 training scenarios, but data/split.json lists 2"]);
    let scenes = ["study", "scenes", "--sizes", "1,2", "--seeds", "1", "--jobs", "1"];
    let out = aod(&td, &scenes).success().to_string();
    assert!(out.contains("study scenes: 2 sizes x 1 seeds (2 made, 0 kept)"), "{out}");
    let summary = json(&td, "runs/deg/scenes/summary.json");
    let experts = json(&td, "runs/deg/experts.json");
    let first_steps: usize = experts["paths"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["split"] == "train" && p["scenario"] == train[0].as_str())
        .map(|p| p["actions"].as_array().unwrap().len())
        .sum();
    assert_eq!(summary["bc_epoch_samples"].as_u64(), Some(first_steps as u64), "{summary}");
    for (i, n) in [1usize, 2].into_iter().enumerate() {
        let point = &summary["sizes"][i];
        assert_eq!(point["scenes"].as_u64(), Some(n as u64));
        for p in ["bc", "dqn", "dccl"] {
            assert!(point["policies"][p]["perception_gain"]["mean"].is_number(), "{p} at {n}: {point}");
        }
        let seed = format!("runs/deg/scenes/n{n}/seed-0");
        for p in ["bc", "dqn", "dccl"] {
            let m = json(&td, &format!("{seed}/policy-{p}/metrics.json"));
            assert_eq!(m["scenarios"]["learned_on"], json!(train[..n]), "{p} at {n} learns on the first {n}");
        }
        let bc = json(&td, &format!("{seed}/policy-bc/metrics.json"));
        assert_eq!(bc["epochs"][0]["train_accuracy"], point["bc_train_accuracy"]["per_seed"][0]);
    }
    let out = aod(&td, &scenes).success().to_string();
    assert!(out.contains("(0 made, 2 kept)"), "a finished study is kept: {out}");
    let mut folds = small_config();
    folds["heldout"]["folds"] = json!(2);
    write_config(&td, "folds.json", &folds);
    td.aod(&["-c", "folds.json", "-q", "study", "scenes"]).fails_with(&["heldout.folds is 2", "heldout.folds 0"]);

    aod(&td, &["train", "--stage", "dqn", "--max-steps", "1"])
        .fails_with(&["--max-steps 1 stops DQN before its first learning update, 2", "pass --max-steps 2 or more"]);
    assert!(!td.join("runs/deg/policy-dqn").exists());
    aod(&td, &["train", "--stage", "dccl", "--max-steps", "32"])
        .fails_with(&["--max-steps 32 stops DCCL inside its warm-up", "pass --max-steps 33 or more"]);
    assert!(!td.join("runs/deg/policy-dccl").exists());
    // A missing policy is an error naming the stage that makes it, never a dropped row.
    aod(&td, &["eval", "--speed-episodes", "0"]).fails_with(&[
        "policy `dccl` has no finished checkpoint",
        "make it with `aod train --stage dccl`",
        "policy `dqn` has no finished checkpoint",
        "make it with `aod train --stage dqn`",
        "--policy original,random,best-fixed-view,best-fixed-sequence,greedy,oracle,bc",
    ]);

    // Every scenario in `test`, none in `train`.
    td.write("data/split.json", serde_json::to_string(&json!({"train": [], "test": names})).unwrap());
    let empty = "data/split.json: `train` is empty";
    let run = aod(&td, &["dataset", "inspect"]);
    run.success();
    assert!(run.stderr.contains(&format!("warning: {empty}")), "{}", run.stderr);
    aod(&td, &["cache"]).success();
    aod(&td, &["astar-experts"]).fails_with(&[empty, "list at least one scenario in `train`"]);
    for stage in ["detector", "bc", "dqn", "dccl"] {
        aod(&td, &["train", "--stage", stage]).fails_with(&[empty]);
    }
    td.aod(&["-c", "folds.json", "-q", "train", "--stage", "folds"]).fails_with(&[empty, "--stage folds"]);
    aod(&td, &["ablate", "--study", "layers"]).fails_with(&[empty]);
    aod(&td, &["run", "--out", "runs/fresh"]).fails_with(&[empty, "--stage detector"]);
    // The evaluation needs only `test`: the baselines are evaluated. The split changed the
    // dataset, so the cache was rebuilt, and bc, trained on the old cache, is refused.
    aod(&td, &["eval", "--policy", "original,random,oracle,bc", "--speed-episodes", "0"])
        .fails_with(&["runs/deg/policy-bc was made from another cache", "aod train --stage bc"]);
    let out = aod(&td, &["eval", "--policy", "original,random,oracle", "--speed-episodes", "0"]).success().to_string();
    assert!(out.lines().any(|l| l.starts_with("oracle")), "{out}");
    no_panic(&aod(&td, &["report"]));
    assert!(td.join("runs/deg/detector/metrics.json").exists(), "the refused detector stage kept the detector");

    // Every scenario in `train`, none in `test`.
    td.write("data/split.json", serde_json::to_string(&json!({"train": names, "test": []})).unwrap());
    let empty = "data/split.json: `test` is empty";
    aod(&td, &["cache"]).success();
    aod(&td, &["eval", "--policy", "original", "--speed-episodes", "0"]).fails_with(&[empty]);
    aod(&td, &["train", "--stage", "detector"]).fails_with(&[empty]);
    aod(&td, &["ablate", "--study", "layers"]).fails_with(&[empty]);
}
