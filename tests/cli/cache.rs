//! `aod cache`, `aod train --stage folds` and `aod astar-experts` end to end, on the smoke
//! detector (96 x 64 pixels) that `train.rs` trains (one training serves both files, to keep
//! CI short).

use crate::util::TestDir;
use aod::cache::FeatureCache;
use aod::matrix::MapMatrix;
use aod::planning::ExpertPath;
use serde_json::Value;

/// Runs the cache and the experts in `td`, whose `runs/smoke/detector` holds a trained detector.
pub fn cache_and_experts(td: &TestDir, config: &str) {
    // The smoke config keeps all five levels (the DCCL-style baseline reads them); one on request.
    let out = td.aod(&["--config", config, "-q", "cache"]).success().to_string();
    assert!(out.contains("cache: 720 images of 6 scenarios, 5 level(s) (64x8x12, 64x4x6,"), "{out}");
    let dir = td.join("runs/smoke/cache");
    for f in ["cache.json", "features.npy", "detections.json", "map_matrix.json", "stats.json"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let cache = FeatureCache::open(&dir).unwrap();
    assert_eq!(cache.header.n_records(), 720);
    let per_record = 100 + 64 * (8 * 12 + 4 * 6 + 2 * 3 + 2 + 1);
    // A NumPy file: its 128-byte header (a multiple of 64), then the records.
    assert_eq!(std::fs::metadata(dir.join("features.npy")).unwrap().len(), 128 + 720 * per_record * 4);
    let npy = std::fs::read(dir.join("features.npy")).unwrap();
    let npy_header = String::from_utf8_lossy(&npy[10..128]);
    assert!(npy.starts_with(b"\x93NUMPY"), "{npy_header}");
    assert!(
        npy_header.contains(&format!("'shape': (720, {per_record})")) && npy_header.contains("'<f4'"),
        "{npy_header}"
    );
    let boxes = cache.read_boxes(5).unwrap();
    assert!(boxes.iter().all(|v| (0.0..=1.0).contains(v)));

    // The matrix has every state of every scenario, and the table prints one block per distance.
    let matrix = MapMatrix::load(&dir.join("map_matrix.json")).unwrap();
    assert_eq!(matrix.scenarios.len(), 6, "the val scenarios too");
    let run = td.aod(&["--config", config, "cache", "--show-matrix", "urban-01"]);
    let table = run.success();
    assert!(run.stderr.contains("is current"), "an unchanged cache is reused: {}", run.stderr);
    assert_eq!(table.matches("distance ").count(), 5, "{table}");
    td.aod(&["--config", config, "cache", "--show-matrix", "nowhere-01"]).fails_with(&["no scenario `nowhere-01`"]);

    // Detections are valid COCO results that `aod map` reads.
    let gt = "datasets/smoke/annotations.json";
    let det = "runs/smoke/cache/detections.json";
    let map: Value =
        serde_json::from_str(td.aod(&["map", "--gt", gt, "--detections", det, "--json"]).success()).unwrap();
    assert!((0.0..=1.0).contains(&map["map50"].as_f64().unwrap()), "{map}");

    // P3 to P7 of a 96 x 64 image; one level on request, the same P3.
    let cells: Vec<(usize, usize)> = cache.header.levels.iter().map(|l| (l.height, l.width)).collect();
    assert_eq!(cells, [(8, 12), (4, 6), (2, 3), (1, 2), (1, 1)]);
    td.aod(&["--config", config, "-q", "cache", "--levels", "1", "--out", "runs/smoke/cache1"]).success();
    let c1 = FeatureCache::open(&td.join("runs/smoke/cache1")).unwrap();
    assert_eq!(c1.header.levels.len(), 1);
    assert_eq!(c1.read_level(7, 0).unwrap(), cache.read_level(7, 0).unwrap(), "P3 is the same in both");

    // The held-out environment (the smoke config's 2 folds, one training scenario each), which
    // the experts plan on by default: each fold's detector trained on the other scenario only.
    let out = td.aod(&["--config", config, "-q", "train", "--stage", "folds"]).success().to_string();
    assert!(out.contains("folds: 2 detectors in"), "{out}");
    let folds: Value =
        serde_json::from_slice(&std::fs::read(td.join("runs/smoke/heldout/folds.json")).unwrap()).unwrap();
    for f in folds["folds"].as_array().unwrap() {
        let (held, trained) = (f["heldout"].as_array().unwrap(), f["trained_on"].as_array().unwrap());
        assert!(!held.is_empty() && held.iter().all(|h| !trained.contains(h)), "{f}");
    }
    // Continued (what `aod run` does after a kill): the finished fold detectors are loaded from
    // their files and detect again; the environment must be the one made by the detectors in
    // memory just after training (the files once held BatchNorm statistics a step old).
    let env_files = ["runs/smoke/heldout/map_matrix.json", "runs/smoke/heldout/detections.json"];
    let made: Vec<Vec<u8>> = env_files.iter().map(|f| std::fs::read(td.join(f)).unwrap()).collect();
    td.aod(&["--config", config, "-q", "train", "--stage", "folds", "--resume"]).success();
    for (f, before) in env_files.iter().zip(&made) {
        assert!(std::fs::read(td.join(f)).unwrap() == *before, "{f} changed when the finished folds were continued");
    }

    // Experts from every start state; each replays to its endpoint and ends with stop.
    let out = td.aod(&["--config", config, "astar-experts"]).success().to_string();
    assert!(out.contains("experts: 720 paths over 6 scenarios"), "{out}");
    let file: aod::train::ExpertsFile =
        serde_json::from_slice(&std::fs::read(td.join("runs/smoke/experts.json")).unwrap()).unwrap();
    let paths: Vec<ExpertPath> = file.paths;
    for key in ["cache", "heldout", "metric"] {
        assert!(file.made_from.contains_key(key), "experts.json's made_from lacks {key}");
    }
    assert_eq!(paths.len(), 720);
    let g = &matrix.grid;
    for p in &paths {
        let mut s = p.start.0;
        for a in &p.actions {
            s = g.step(s, *a).unwrap();
        }
        assert_eq!(s, p.endpoint.0);
        assert_eq!(p.map.len(), p.states.len());
        assert!(p.map.last().unwrap() >= p.map.first().unwrap(), "an endpoint is among the best states");
        assert!(["train", "val", "test"].contains(&p.split.as_str()), "{}", p.split);
    }
    let raw: Value = serde_json::from_slice(&std::fs::read(td.join("runs/smoke/experts.json")).unwrap()).unwrap();
    for key in ["scenario", "start", "endpoint", "states", "actions", "map"] {
        assert!(raw["paths"][0].get(key).is_some(), "experts.json lacks {key}");
    }
    // The default environment metric is mAP@[.5:.95]: the paths' m is not M (mAP@0.5), which
    // `--matrix` plans over instead.
    let m_of =
        |p: &ExpertPath, i: usize| matrix.flat(&p.scenario).unwrap()[matrix.grid.index_of(p.states[i].0).unwrap()];
    assert!(paths.iter().any(|p| (p.map[0] - m_of(p, 0)).abs() > 1e-9), "the default experts plan over M itself");
    let m50 = td.join("m50.json");
    let m50_arg = m50.to_str().unwrap();
    td.aod(&["--config", config, "astar-experts", "--matrix", "runs/smoke/cache/map_matrix.json", "--out", m50_arg])
        .success();
    let on_m: aod::train::ExpertsFile = serde_json::from_slice(&std::fs::read(&m50).unwrap()).unwrap();
    assert!(on_m.made_from.contains_key("matrix"), "planned over a --matrix file: {:?}", on_m.made_from);
    let on_m = on_m.paths;
    assert!(on_m.iter().all(|p| (0..p.states.len()).all(|i| p.map[i] == m_of(p, i))));
    td.aod(&["--config", config, "astar-experts", "--matrix", "missing.json"]).fails_with(&["aod cache"]);
}
