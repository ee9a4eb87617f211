//! The kill test: every stage of a smoke `aod run` is stopped once at a random point (`aod run
//! --from <stage>`, killed after a random share of that stage's time in the uninterrupted run),
//! then `aod run` is run again; each time the results (timings aside), the cache, the experts
//! and every weights file (compared by its tensors) are the uninterrupted run's.
//!
//! Slow (ten partial runs and their continuations), so CI leaves it out:
//! `cargo test --release --test cli kill -- --ignored` (`AOD_KILL_SEED=<n>` draws other points).

use crate::util::{TestDir, aod_bin, json};
use serde_json::Value;
use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");
const STAGES: [&str; 10] = ["dataset", "detector", "cache", "folds", "experts", "bc", "dqn", "dccl", "eval", "report"];

/// What must not change: the results without timings, and a digest of every artifact.
fn snapshot(td: &TestDir) -> BTreeMap<String, Value> {
    let mut out = BTreeMap::new();
    let mut results = json(td, "runs/smoke/eval/results.json");
    results.as_object_mut().unwrap().remove("speed");
    for (_, p) in results["policies"].as_object_mut().unwrap() {
        p.as_object_mut().unwrap().remove("steps_per_s");
    }
    out.insert("results".into(), results);
    for f in [
        "runs/smoke/detector/model.bpk",
        "runs/smoke/heldout/fold-0/model.bpk",
        "runs/smoke/heldout/fold-1/model.bpk",
        "runs/smoke/policy-bc/policy.bpk",
        "runs/smoke/policy-dqn/policy.bpk",
        "runs/smoke/policy-dccl/policy.bpk",
    ] {
        out.insert(f.into(), Value::from(aod::training::tensor_digest(&td.join(f)).unwrap()));
    }
    for f in [
        "runs/smoke/cache/features.npy",
        "runs/smoke/cache/map_matrix.json",
        "runs/smoke/cache/detections.json",
        "runs/smoke/heldout/map_matrix.json",
        "runs/smoke/heldout/detections.json",
        "runs/smoke/experts.json",
        "datasets/smoke",
    ] {
        out.insert(f.into(), Value::from(aod::fsutil::digest_path(&td.join(f)).unwrap()));
    }
    out
}

#[test]
#[ignore = "slow: every stage of aod run killed once and continued; run with --ignored"]
fn every_stage_killed_at_a_random_point_then_continued_gives_the_uninterrupted_results() {
    let td = TestDir::new();
    td.aod(&["--config", SMOKE, "-q", "run"]).success();
    let reference = snapshot(&td);
    let mut state: u64 = std::env::var("AOD_KILL_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut uniform = || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for stage in STAGES {
        let seconds = json(&td, &format!("runs/smoke/stages/{stage}.json"))["seconds"].as_f64().unwrap();
        let delay = Duration::from_secs_f64(uniform() * seconds);
        let mut child = Command::new(aod_bin())
            .args(["--config", SMOKE, "-q", "run", "--from", stage])
            .current_dir(td.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let started = td.join(format!("runs/smoke/stages/{stage}.started.json"));
        let t0 = Instant::now();
        while !started.exists() && child.try_wait().unwrap().is_none() {
            assert!(t0.elapsed() < Duration::from_secs(900), "{stage} never started");
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(delay);
        let _ = child.kill();
        child.wait().unwrap();
        eprintln!("killed in {stage} after {:.2} s of its {seconds:.2} s", delay.as_secs_f64());
        td.aod(&["--config", SMOKE, "-q", "run"]).success();
        let now = snapshot(&td);
        for (k, v) in &reference {
            assert_eq!(&now[k], v, "{k} after a kill in {stage}");
        }
    }
}
