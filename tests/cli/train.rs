//! `aod train --stage detector` and `aod detect` end to end on the smoke config at 96 x 64
//! pixels (`util::small_smoke_config`, CI time): a few
//! steps lower the loss, the run folder holds what it promises, `--resume` continues, and the
//! trained weights detect on an image; then the cache, the experts, behaviour cloning and the
//! evaluation run on that detector.

use crate::util::{TestDir, write_small_smoke};
use serde_json::Value;

fn losses(td: &TestDir) -> Vec<f64> {
    let csv = std::fs::read_to_string(td.join("runs/smoke/detector/train_log.csv")).unwrap();
    csv.lines().skip(1).map(|l| l.split(',').nth(2).unwrap().parse().unwrap()).collect()
}

#[test]
fn detector_trains_on_smoke_checkpoints_resumes_and_detects() {
    let td = TestDir::new();
    let smoke = write_small_smoke(&td);
    td.aod(&["--config", smoke, "-q", "dataset", "generate"]).success();
    let out = td.aod(&["--config", smoke, "-q", "train", "--stage", "detector"]).success().to_string();
    assert!(out.contains("val mAP@0.5") && out.contains("test mAP@0.5"), "{out}");
    let dir = td.join("runs/smoke/detector");
    for f in
        ["model.bpk", "optimizer.bpk", "state.json", "train_log.csv", "config.json", "classes.json", "metrics.json"]
    {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    // One epoch of the smoke split's 240 images at batch 8: the loss falls.
    let l = losses(&td);
    assert_eq!(l.len(), 30);
    let head: f64 = l[..5].iter().sum::<f64>() / 5.0;
    let tail: f64 = l[l.len() - 5..].iter().sum::<f64>() / 5.0;
    assert!(tail < head, "loss should fall: first {head}, last {tail}");
    let metrics: Value = serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
    let map = metrics["test"]["map50"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&map));
    assert_eq!(metrics["test"]["map50_per_distance"].as_array().unwrap().len(), 5);
    // The val scenarios are scored too (what inference settings are chosen on), every view of each.
    let split: Value = serde_json::from_slice(&std::fs::read(td.join("datasets/smoke/split.json")).unwrap()).unwrap();
    let per_scenario = metrics["test"]["n_images"].as_u64().unwrap() / split["test"].as_array().unwrap().len() as u64;
    let n_val = split["val"].as_array().unwrap().len() as u64;
    assert!(n_val > 0);
    assert_eq!(metrics["val"]["n_images"].as_u64(), Some(n_val * per_scenario), "{}", metrics["val"]);
    assert!((0.0..=1.0).contains(&metrics["val"]["map50"].as_f64().unwrap()));

    // A kill after the checkpoint leaves rows of steps it does not cover, the last cut short:
    // the resumed run drops them.
    let log = dir.join("train_log.csv");
    let mut text = std::fs::read_to_string(&log).unwrap();
    text.push_str("1,31,9.0,1.0,1.0,1.0,0.1\n1,32,9.0,1.0,1.0,1.0,0.2\n1,33,9.");
    std::fs::write(&log, text).unwrap();
    // Resume with one more epoch: training continues from the checkpoint.
    let cfg = std::fs::read_to_string(td.join(smoke)).unwrap().replace("\"epochs\": 1", "\"epochs\": 2");
    td.write("smoke2.json", cfg);
    td.aod(&[
        "--config",
        "smoke2.json",
        "-q",
        "train",
        "--stage",
        "detector",
        "--resume",
        "--out",
        "runs/smoke/detector",
    ])
    .success();
    assert_eq!(losses(&td).len(), 60, "the resumed run appends one epoch to the log");
    let steps: Vec<String> =
        std::fs::read_to_string(&log).unwrap().lines().skip(1).map(|l| l.split(',').nth(1).unwrap().into()).collect();
    assert_eq!(steps, (1..=60).map(|s| s.to_string()).collect::<Vec<_>>(), "each step once");
    assert!(losses(&td).iter().all(|&l| l != 9.0), "no row of the killed run is left");
    let state: Value = serde_json::from_slice(&std::fs::read(dir.join("state.json")).unwrap()).unwrap();
    assert_eq!(state["epochs_done"], 2);
    // A setting that changes the weights is refused before anything is written.
    let config = std::fs::read(dir.join("config.json")).unwrap();
    td.write(
        "smoke3.json",
        std::fs::read_to_string(td.join("smoke2.json"))
            .unwrap()
            .replace("\"focal_gamma\": 2.0", "\"focal_gamma\": 1.5"),
    );
    td.aod(&[
        "--config",
        "smoke3.json",
        "-q",
        "train",
        "--stage",
        "detector",
        "--resume",
        "--out",
        "runs/smoke/detector",
    ])
    .fails_with(&[
        "cannot resume runs/smoke/detector: detector.focal_gamma was 2.0 when the checkpoint was made and is 1.5 now; \
             start over without --resume or restore the setting",
    ]);
    assert_eq!(std::fs::read(dir.join("config.json")).unwrap(), config);
    assert!(dir.join("metrics.json").exists(), "a refused resume keeps the finished marker");

    // Detect on one image of the dataset.
    let img = "datasets/smoke/images/urban-01/0_0_0.png";
    let run = td.aod(&["--config", smoke, "detect", "--image", img, "--out", "boxes.png"]);
    let boxes: Value = serde_json::from_str(run.success()).unwrap();
    assert!(boxes.as_array().unwrap().len() <= 100);
    assert_eq!(image::open(td.join("boxes.png")).unwrap().width(), 96);
    // A wrong-size image is refused.
    image::RgbImage::new(64, 64).save(td.join("small.png")).unwrap();
    td.aod(&["--config", smoke, "detect", "--image", "small.png"]).fails_with(&["64x64", "96x64"]);

    crate::cache::cache_and_experts(&td, smoke);
    crate::policy::bc_and_eval(&td, smoke);
}
