//! `aod train --stage bc`, `--stage dqn` and `aod eval` end to end on the smoke detector, cache and experts
//! that `train.rs` and `cache.rs` made.

use crate::util::TestDir;
use serde_json::Value;

fn results(td: &TestDir, path: &str) -> Value {
    serde_json::from_slice(&std::fs::read(td.join(path)).unwrap()).unwrap()
}

/// Drops the timing fields, which differ from run to run.
fn without_timing(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("speed");
    for (_, p) in v["policies"].as_object_mut().unwrap() {
        p.as_object_mut().unwrap().remove("steps_per_s");
    }
    v
}

/// Behaviour cloning, Double DQN, then the evaluation of every policy, twice, and on another world.
pub fn bc_and_eval(td: &TestDir, config: &str) {
    let out = td.aod(&["--config", config, "-q", "train", "--stage", "bc"]).success().to_string();
    assert!(out.contains("bc: 1 epochs on"), "{out}");
    let dir = td.join("runs/smoke/policy-bc");
    for f in ["policy.bpk", "optimizer.bpk", "state.json", "train_log.csv", "config.json", "metrics.json"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.join("train_log.csv")).unwrap();
    let losses: Vec<f64> = csv.lines().skip(1).map(|l| l.split(',').nth(2).unwrap().parse().unwrap()).collect();
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    assert!(mean(&losses[losses.len() - 10..]) < mean(&losses[..10]), "the BC loss should fall: {losses:?}");
    let metrics = results(td, "runs/smoke/policy-bc/metrics.json");
    let acc = metrics["epochs"][0]["train_accuracy"].as_f64().unwrap();
    assert!(acc > 1.0 / 7.0, "accuracy {acc} should beat chance");

    // Double DQN from the BC checkpoint, the encoder frozen (the smoke config: 400 updates).
    let out = td.aod(&["--config", config, "-q", "train", "--stage", "dqn"]).success().to_string();
    assert!(out.contains("dqn: 400 updates (6400 environment steps, encoder frozen)"), "{out}");
    let dqn = results(td, "runs/smoke/policy-dqn/metrics.json");
    assert!((0.0..=1.0).contains(&dqn["best_validation_map"].as_f64().unwrap()));
    assert!(dqn["best_update"].as_u64().unwrap() >= 200, "the best of the DQN evaluations, not the BC start");
    let log = std::fs::read_to_string(td.join("runs/smoke/policy-dqn/train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 4, "a header and a line every 100 updates");

    let out = td.aod(&["--config", config, "eval", "--speed-episodes", "2"]).success().to_string();
    assert!(out.contains("deployed loop (dqn, 1 thread)"), "{out}");
    let r = results(td, "runs/smoke/eval/results.json");
    assert_eq!(r["max_steps"], 10);
    assert_eq!(r["split"], "test");
    let order: Vec<&str> = r["order"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(order, ["original", "random", "oracle", "bc", "dqn"]);
    for name in order {
        let p = &r["policies"][name];
        assert_eq!(p["map_per_step"].as_array().unwrap().len(), 11, "{name}");
        for key in ["map", "mean_steps", "gap_closed", "steps_per_s", "improved", "same", "worse"] {
            assert!(p.get(key).is_some(), "{name} lacks {key}");
        }
    }
    let p = &r["policies"];
    assert_eq!(p["original"]["mean_steps"], 0.0);
    assert!(p["oracle"]["map"].as_f64().unwrap() >= p["original"]["map"].as_f64().unwrap());
    assert_eq!(p["oracle"]["gap_closed"], 1.0);

    // The same seed gives the same figures.
    td.aod(&["--config", config, "-q", "eval", "--speed-episodes", "0", "--out", "runs/smoke/eval2"]).success();
    assert_eq!(without_timing(results(td, "runs/smoke/eval2/results.json")), without_timing(r));

    // A world the policy never saw, with the same grid and classes: every scenario is test.
    td.aod(&["--config", config, "-q", "--seed", "7", "dataset", "generate", "--out", "datasets/other"]).success();
    td.aod(&[
        "--config",
        config,
        "-q",
        "eval",
        "--dataset",
        "datasets/other",
        "--speed-episodes",
        "0",
        "--policy",
        "original,bc",
    ])
    .success();
    let other = results(td, "runs/smoke/eval/results.json");
    assert_eq!((other["split"].as_str(), other["episodes"].as_u64()), (Some("all"), Some(360)));
    assert!(td.join("runs/smoke/eval/cache-other/map_matrix.json").exists());

    td.aod(&["--config", config, "eval", "--policy", "original,nope"]).fails_with(&["unknown policy `nope`"]);
}
