//! The whole pipeline on DCCL's Small Airport view space (`datasets/grids/small-airport.json`:
//! 3 longitudes x 3 latitudes and the nadir, 50 states) with the smoke budget: every stage runs
//! on it, the images, the mAP matrix, the experts and the recording follow the space; Virtual
//! Park's brightness levels are refused before any work.

use crate::util::{TestDir, json};
use aod::grid::{CameraState, ViewGrid};
use serde_json::{Value, json};

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");
const SA_GRID: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/grids/small-airport.json");

#[test]
fn the_small_airport_space_runs_end_to_end_and_brightness_is_refused() {
    let td = TestDir::new();
    let mut cfg: Value = serde_json::from_str(&std::fs::read_to_string(SMOKE).unwrap()).unwrap();
    cfg["name"] = json!("smoke-sa");
    cfg["dataset"]["dir"] = json!("datasets/smoke-sa");
    cfg["dataset"]["grid"] = serde_json::from_str(&std::fs::read_to_string(SA_GRID).unwrap()).unwrap();
    // Below the smoke budget (CI time): each stage runs, none learns much.
    cfg["bc"]["epoch_samples"] = json!(160);
    (cfg["dqn"]["updates"], cfg["dqn"]["eval_every_steps"], cfg["dqn"]["learning_starts"]) =
        (json!(100), json!(100), json!(50));
    for (key, v) in [("steps", 80), ("warmup_steps", 40), ("epsilon_decay_steps", 40), ("eval_every_steps", 80)] {
        cfg["dccl"][key] = json!(v);
    }
    cfg["eval"]["speed_episodes"] = json!(1);
    td.write("sa.json", serde_json::to_string_pretty(&cfg).unwrap());
    let out = td.aod(&["--config", "sa.json", "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (10 run, 0 up to date)"), "{out}");
    let grid = ViewGrid::small_airport();

    // One image per state: the nadir once per distance, at the first longitude only.
    let images = td.join("datasets/smoke-sa/images");
    for scenario in std::fs::read_dir(&images).unwrap() {
        let names: Vec<String> = std::fs::read_dir(scenario.unwrap().path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 50, "{names:?}");
        assert!(names.contains(&"0_3_2.png".to_string()) && !names.iter().any(|n| n.starts_with("1_3_")), "{names:?}");
    }
    // The mAP matrix: a flat list of 50 per scenario, in the space's state order.
    let matrix = json(&td, "runs/smoke-sa/cache/map_matrix.json");
    assert_eq!(matrix["grid"]["nadir"], true);
    for (name, m) in matrix["scenarios"].as_object().unwrap() {
        assert_eq!(m.as_array().map(Vec::len), Some(50), "{name}");
    }
    // Every expert path stays in the space and replays with its moves.
    let experts = json(&td, "runs/smoke-sa/experts.json");
    let paths = experts["paths"].as_array().unwrap();
    assert_eq!(paths.len(), 6 * 50);
    let state = |v: &Value| {
        CameraState::new(
            v[0].as_u64().unwrap() as usize,
            v[1].as_u64().unwrap() as usize,
            v[2].as_u64().unwrap() as usize,
        )
    };
    for p in paths {
        let states: Vec<CameraState> = p["states"].as_array().unwrap().iter().map(state).collect();
        for (w, a) in states.windows(2).zip(p["actions"].as_array().unwrap()) {
            let a: aod::grid::Action = a.as_str().unwrap().parse().unwrap();
            assert_eq!(grid.step(w[0], a), Some(w[1]), "{p}");
        }
    }
    // Every policy evaluated from each of the test scenario's 50 states; the recording is valid.
    let results = json(&td, "runs/smoke-sa/eval/results.json");
    for p in ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"] {
        assert_eq!(results["policies"][p]["episodes"].as_u64(), Some(50), "{p}");
    }
    assert!(crate::util::validate_mcap(&td.join("runs/smoke-sa/eval/episodes.mcap")) > 0);
    assert!(td.join("runs/smoke-sa/report/figures/matrix_urban-01.png").exists());

    // Virtual Park's brightness levels: refused, naming the field, before anything is made.
    cfg["name"] = json!("smoke-vp");
    cfg["dataset"]["dir"] = json!("datasets/smoke-vp");
    cfg["dataset"]["grid"]["brightness"] = json!([0.5, 1.0]);
    td.write("vp.json", serde_json::to_string_pretty(&cfg).unwrap());
    td.aod(&["--config", "vp.json", "-q", "run"]).fails_with(&["dataset.grid.brightness", "not supported"]);
    assert!(!td.join("datasets/smoke-vp").exists() && !td.join("runs/smoke-vp").exists());
}
