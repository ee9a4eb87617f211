//! `aod dataset generate` end to end on `configs/smoke.json`: determinism, the dataset
//! format round trip, the active problem the benchmark must pose, atomic output.

use crate::util::TestDir;
use serde_json::Value;
use std::path::Path;

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");

fn generate(td: &TestDir, out: &str, extra: &[&str]) -> String {
    let mut args = vec!["--config", SMOKE, "--quiet", "dataset", "generate", "--out", out];
    args.extend_from_slice(extra);
    td.aod(&args).success().to_string()
}

/// Every file under `dir`, relative path -> bytes, sorted.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn smoke_benchmark_is_deterministic_valid_and_poses_an_active_problem() {
    let td = TestDir::new();
    let summary = generate(&td, "a", &[]);
    assert!(summary.contains("6 scenarios, 720 images"), "3 in the split and 3 for val: {summary}");
    // The second run on one thread: the bytes must not depend on how work is scheduled.
    td.aod_env(&[("RAYON_NUM_THREADS", "1")], &["--config", SMOKE, "-q", "dataset", "generate", "--out", "b"])
        .success();
    let (a, b) = (files(&td.join("a")), files(&td.join("b")));
    assert_eq!(a.len(), 720 + 5, "720 PNGs + annotations, grid, split, world and the .aod.json marker");
    assert!(a == b, "the same config and seed must give identical files, on any number of threads");
    // Nothing but the two datasets and their lock files is left in the folder (no staging leftovers).
    let mut names: Vec<_> = std::fs::read_dir(td.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    assert_eq!(names, [".a.aod.lock", ".b.aod.lock", "a", "b"]);

    // The written dataset loads and validates; its statistics show the active problem.
    let stats: Value = serde_json::from_str(td.aod(&["dataset", "inspect", "a", "--json"]).success()).unwrap();
    assert_eq!(stats["n_images"], 720);
    // world.json: the renderer's field of view and every scenario's vehicles, on the ground,
    // with as many vehicles as the scenario's annotations have instances.
    let world: Value = serde_json::from_slice(&std::fs::read(td.join("a/world.json")).unwrap()).unwrap();
    assert_eq!(world["camera"]["hfov_deg"], 48.0);
    let coco: Value = serde_json::from_slice(&std::fs::read(td.join("a/annotations.json")).unwrap()).unwrap();
    let scenarios = world["scenarios"].as_object().unwrap();
    assert_eq!(scenarios.len(), 6);
    for (name, sc) in scenarios {
        let vehicles = sc["vehicles"].as_array().unwrap();
        let image_ids: std::collections::HashSet<u64> = coco["images"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|i| i["scenario"] == name.as_str())
            .map(|i| i["id"].as_u64().unwrap())
            .collect();
        let instances: std::collections::BTreeSet<u64> = coco["annotations"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| image_ids.contains(&a["image_id"].as_u64().unwrap()))
            .map(|a| a["instance_id"].as_u64().unwrap())
            .collect();
        let ids: std::collections::BTreeSet<u64> =
            vehicles.iter().map(|v| v["instance_id"].as_u64().unwrap()).collect();
        assert!(instances.is_subset(&ids) && !ids.is_empty(), "{name}: boxes of {instances:?}, vehicles {ids:?}");
        for v in vehicles {
            let (z, h) = (v["center_m"][2].as_f64().unwrap(), v["size_m"][2].as_f64().unwrap());
            assert!((z - h / 2.0).abs() < 1e-3 && h > 0.5, "{name}: {v}");
        }
    }
    for s in stats["per_scenario"].as_array().unwrap() {
        let occ = &s["occlusion"];
        assert!(occ["n_views_heavily_occluded"].as_u64().unwrap() >= 1, "{}: no view hides >= 30%: {occ}", s["name"]);
        assert!(occ["n_views_unoccluded"].as_u64().unwrap() >= 1, "{}: every view hides something: {occ}", s["name"]);
    }
    let scale = stats["per_scale"].as_array().unwrap();
    let (near, far) =
        (scale[0]["mean_box_height_px"].as_f64().unwrap(), scale[4]["mean_box_height_px"].as_f64().unwrap());
    assert!(near >= 1.8 * far, "mean box height at 40 m {near} vs 80 m {far}");
    assert!(far >= 6.0, "vehicles at 80 m must stay visible: {far} px");

    // The val scenarios come after the split's and change none of them: without them, the
    // split's images and lists are the same bytes.
    let no_val = std::fs::read_to_string(SMOKE)
        .unwrap()
        .replace("\"val_scenarios_per_kind\": 1", "\"val_scenarios_per_kind\": 0");
    td.write("no-val.json", no_val);
    td.aod(&["--config", "no-val.json", "-q", "dataset", "generate", "--out", "c"]).success();
    let c = files(&td.join("c"));
    let images = |v: &[(String, Vec<u8>)]| -> Vec<(String, Vec<u8>)> {
        v.iter().filter(|(n, _)| n.starts_with("images/") && !n.contains("-02/")).cloned().collect()
    };
    assert_eq!(images(&c).len(), 360);
    assert!(images(&c) == images(&a), "the split's scenarios are the same images with or without val");
    let split = |dir: &str| -> Value {
        serde_json::from_slice(&std::fs::read(td.join(dir).join("split.json")).unwrap()).unwrap()
    };
    let (with, without) = (split("a"), split("c"));
    assert_eq!((&with["train"], &with["test"]), (&without["train"], &without["test"]));
    assert_eq!(with["val"], serde_json::json!(["rural-02", "town-02", "urban-02"]));
    assert_eq!(without["val"], serde_json::json!([]));

    // A contact sheet of a generated scenario.
    td.aod(&["dataset", "preview", "a", "--scenario", "urban-01", "--out", "sheet.png"]).success();
    let sheet = image::open(td.join("sheet.png")).unwrap();
    assert!(sheet.width() >= 8 * 160 && sheet.height() >= 15 * 128);
}

#[test]
fn another_seed_gives_another_world_and_existing_output_needs_force() {
    let td = TestDir::new();
    generate(&td, "a", &[]);
    let before = std::fs::read(td.join("a/annotations.json")).unwrap();
    let run = td.aod(&["--config", SMOKE, "--quiet", "dataset", "generate", "--out", "a"]);
    run.fails_with(&["already exists", "--force"]);
    assert_eq!(std::fs::read(td.join("a/annotations.json")).unwrap(), before, "a refused run changes nothing");
    generate(&td, "a", &["--force", "--seed", "1"]);
    let after = std::fs::read(td.join("a/annotations.json")).unwrap();
    assert_ne!(after, before);
    let coco: Value = serde_json::from_slice(&after).unwrap();
    assert_eq!(coco["info"]["seed"], 1);
    assert_eq!(coco["categories"].as_array().unwrap().len(), 4);
}

#[test]
fn a_config_with_an_unknown_key_is_refused_with_its_path() {
    let td = TestDir::new();
    let text = std::fs::read_to_string(SMOKE).unwrap().replace("\"supersample\"", "\"supersampel\"");
    td.write("bad.json", text);
    let run = td.aod(&["--config", "bad.json", "dataset", "generate", "--out", "x"]);
    run.fails_with(&["bad.json", "dataset.render", "supersampel"]);
    assert!(!td.join("x").exists());
}

#[test]
fn a_quarter_hemisphere_grid_generates_loads_and_previews() {
    let td = TestDir::new();
    let mut cfg: Value = serde_json::from_str(&std::fs::read_to_string(SMOKE).unwrap()).unwrap();
    let grid = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/grids/quarter-hemisphere.json"))
        .unwrap();
    cfg["dataset"]["grid"] = serde_json::from_str(&grid).unwrap();
    cfg["dataset"]["render"]["width"] = 96.into();
    cfg["dataset"]["render"]["height"] = 64.into();
    td.write("quarter.json", serde_json::to_string(&cfg).unwrap());
    let out = td.aod(&["--config", "quarter.json", "-q", "dataset", "generate", "--out", "q"]).success().to_string();
    assert!(out.contains("6 scenarios, 300 images"), "{out}");
    let grid_back: Value = serde_json::from_slice(&std::fs::read(td.join("q/grid.json")).unwrap()).unwrap();
    assert_eq!(grid_back["wrap_longitude"], false);
    let stats: Value = serde_json::from_str(td.aod(&["dataset", "inspect", "q", "--json"]).success()).unwrap();
    assert_eq!(stats["n_images"], 300);
    td.aod(&["dataset", "preview", "q", "--scenario", "town-01", "--out", "q.png"]).success();
    let sheet = image::open(td.join("q.png")).unwrap();
    assert!(sheet.width() >= 5 * 96 && sheet.width() < 6 * 96, "five longitudes side by side: {}", sheet.width());
}
