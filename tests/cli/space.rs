//! The whole pipeline on DCCL's Virtual Park view space (`datasets/grids/virtual-park.json`: 3
//! longitudes x 3 latitudes and the nadir, 5 distances, 5 brightness levels = 250 states, 9
//! actions) and the `vp-like` world with below-smoke budgets: every stage runs on it, the images,
//! the mAP matrix, the experts, the policies' nine outputs and the recording follow the space.
//! Small Airport's space is Virtual Park's without brightness levels; its `sa-like` world is
//! generated and inspected.

use crate::util::{TestDir, below_smoke_config, json};
use aod::grid::{Action, CameraState, ViewGrid};
use aod::planning::StateIndices;
use serde_json::{Value, json};

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");
const SA_GRID: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/grids/small-airport.json");
const VP_GRID: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/grids/virtual-park.json");

#[test]
fn the_virtual_park_space_runs_end_to_end_on_the_vp_like_world() {
    let td = TestDir::new();
    // Below the smoke budget (CI time): each stage runs, none learns much; no held-out folds.
    let mut cfg = below_smoke_config();
    cfg["name"] = json!("smoke-vp");
    cfg["dataset"]["dir"] = json!("datasets/smoke-vp");
    cfg["dataset"]["grid"] = serde_json::from_str(&std::fs::read_to_string(VP_GRID).unwrap()).unwrap();
    // One kind of scene: 3 in the split (2 train, 1 test) and 1 val, 1,000 small images.
    cfg["dataset"]["preset"] = json!("vp-like");
    (cfg["dataset"]["scenarios_per_kind"], cfg["dataset"]["val_scenarios_per_kind"]) = (json!(3), json!(1));
    td.write("vp.json", serde_json::to_string_pretty(&cfg).unwrap());
    let out = td.aod(&["--config", "vp.json", "-q", "run"]).success().to_string();
    assert!(out.contains("run: 10 stages (10 run, 0 up to date)"), "{out}");
    let grid = ViewGrid::virtual_park();

    // One image per state: the nadir once per distance and level, at the first longitude only.
    let images = td.join("datasets/smoke-vp/images");
    for scenario in std::fs::read_dir(&images).unwrap() {
        let names: Vec<String> = std::fs::read_dir(scenario.unwrap().path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 250, "{names:?}");
        assert!(names.contains(&"0_3_2.png".to_string()) && names.contains(&"0_3_2_4.png".to_string()), "{names:?}");
        assert!(!names.iter().any(|n| n.starts_with("1_3_")), "{names:?}");
    }
    // The mAP matrix: a flat list of 250 per scenario, in the space's state order.
    let matrix = json(&td, "runs/smoke-vp/cache/map_matrix.json");
    assert_eq!(matrix["grid"]["nadir"], true);
    for (name, m) in matrix["scenarios"].as_object().unwrap() {
        assert_eq!(m.as_array().map(Vec::len), Some(250), "{name}");
    }
    // Every expert path stays in the space and replays with its moves, brightness ones too.
    let experts = json(&td, "runs/smoke-vp/experts.json");
    let paths = experts["paths"].as_array().unwrap();
    assert_eq!(paths.len(), 4 * 250);
    let state = |v: &Value| -> CameraState { serde_json::from_value::<StateIndices>(v.clone()).unwrap().0 };
    let mut brightness_moves = 0;
    for p in paths {
        let states: Vec<CameraState> = p["states"].as_array().unwrap().iter().map(state).collect();
        for (w, a) in states.windows(2).zip(p["actions"].as_array().unwrap()) {
            let a: Action = a.as_str().unwrap().parse().unwrap();
            brightness_moves += usize::from(matches!(a, Action::Darker | Action::Brighter));
            assert_eq!(grid.step(w[0], a), Some(w[1]), "{p}");
        }
    }
    assert!(brightness_moves > 0, "the experts change the brightness somewhere");
    // Every policy evaluated from each of the test scenario's 250 states; the recording is
    // valid and a trained policy's Q-values name the nine actions.
    let results = json(&td, "runs/smoke-vp/eval/results.json");
    for p in ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"] {
        assert_eq!(results["policies"][p]["episodes"].as_u64(), Some(250), "{p}");
    }
    let mcap = td.join("runs/smoke-vp/eval/episodes.mcap");
    assert!(crate::util::validate_mcap(&mcap) > 0);
    let bytes = std::fs::read(&mcap).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    assert!(text.contains("\"brighter\":") && text.contains("\"darker\":"), "nine Q-values in the steps");
    let figures: Vec<String> = std::fs::read_dir(td.join("runs/smoke-vp/report/figures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(figures.iter().any(|f| f.starts_with("matrix_park-")), "{figures:?}");
    // The report compares with the paper's Virtual Park column.
    let report = std::fs::read_to_string(td.join("runs/smoke-vp/report/report.md")).unwrap();
    assert!(report.contains("FCOS detector on VP") && report.contains("x 5 brightness levels = 250 states"));
    // What differs from the paper: VP's data and VP's original, not CARLA-AOD's.
    assert!(report.contains("where VP has 20 scenes") && report.contains("starts at 0.669 (VP, FCOS)"), "{report}");
}

#[test]
fn the_sa_like_world_generates_and_inspects_in_the_small_airport_space() {
    let td = TestDir::new();
    let mut cfg: Value = serde_json::from_str(&std::fs::read_to_string(SMOKE).unwrap()).unwrap();
    cfg["name"] = json!("smoke-sa");
    cfg["dataset"]["dir"] = json!("datasets/smoke-sa");
    cfg["dataset"]["grid"] = serde_json::from_str(&std::fs::read_to_string(SA_GRID).unwrap()).unwrap();
    cfg["dataset"]["preset"] = json!("sa-like");
    (cfg["dataset"]["scenarios_per_kind"], cfg["dataset"]["val_scenarios_per_kind"]) = (json!(2), json!(1));
    (cfg["dataset"]["render"]["width"], cfg["dataset"]["render"]["height"]) = (json!(96), json!(64));
    cfg["dataset"]["render"]["supersample"] = json!(1);
    td.write("sa.json", serde_json::to_string_pretty(&cfg).unwrap());
    let out = td.aod(&["--config", "sa.json", "-q", "dataset", "generate"]).success().to_string();
    assert!(out.contains("3 scenarios, 150 images"), "{out}");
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
    // The 12 aircraft classes, ids 1 to 12.
    let coco = json(&td, "datasets/smoke-sa/annotations.json");
    let names: Vec<&str> = coco["categories"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names.len(), 12);
    assert_eq!((names[0], names[3], names[11]), ("F-16", "E-2c", "L-1011"));
    let out = td.aod(&["--config", "sa.json", "dataset", "inspect"]).success().to_string();
    assert!(out.contains("= 50 states") && out.contains("valid"), "{out}");
}

#[test]
fn the_vp_like_world_generates_and_inspects_in_the_virtual_park_space() {
    let td = TestDir::new();
    let mut cfg: Value = serde_json::from_str(&std::fs::read_to_string(SMOKE).unwrap()).unwrap();
    cfg["name"] = json!("smoke-vp");
    cfg["dataset"]["dir"] = json!("datasets/smoke-vp");
    cfg["dataset"]["grid"] = serde_json::from_str(&std::fs::read_to_string(VP_GRID).unwrap()).unwrap();
    (cfg["dataset"]["scenarios_per_kind"], cfg["dataset"]["val_scenarios_per_kind"]) = (json!(1), json!(0));
    // Small images: 250 of them, generated and inspected only.
    (cfg["dataset"]["render"]["width"], cfg["dataset"]["render"]["height"]) = (json!(64), json!(64));
    cfg["dataset"]["render"]["supersample"] = json!(1);
    td.write("vp.json", serde_json::to_string_pretty(&cfg).unwrap());
    let out =
        td.aod(&["--config", "vp.json", "-q", "dataset", "generate", "--preset", "vp-like"]).success().to_string();
    assert!(out.contains("1 scenarios, 250 images"), "{out}");
    let grid = ViewGrid::virtual_park();
    let coco = json(&td, "datasets/smoke-vp/annotations.json");
    let names: Vec<&str> = coco["categories"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["Sports-Car", "Hatchback", "Pickup", "SUV", "Box-Truck"]);
    // One image per state; the brightness in the name past the first level.
    let images = coco["images"].as_array().unwrap();
    assert_eq!(images.len(), grid.len());
    let file = |s: CameraState| {
        images
            .iter()
            .find(|i| serde_json::from_value::<CameraState>(i["camera"].clone()).unwrap() == s)
            .map(|i| i["file_name"].as_str().unwrap().to_string())
            .unwrap()
    };
    assert_eq!(file(CameraState::new(1, 0, 2)), "images/park-01/1_0_2.png");
    assert_eq!(file(CameraState::new(1, 0, 2).with_brightness(3)), "images/park-01/1_0_2_3.png");
    // Brighter levels, brighter images; the same boxes at every level.
    let mean = |s: CameraState| {
        let img = image::open(td.join("datasets/smoke-vp").join(file(s))).unwrap().into_rgb8();
        img.pixels().map(|p| p.0.iter().map(|&c| f64::from(c)).sum::<f64>()).sum::<f64>()
    };
    let means: Vec<f64> = (0..5).map(|b| mean(CameraState::new(0, 1, 0).with_brightness(b))).collect();
    assert!(means.windows(2).all(|w| w[1] > w[0]), "{means:?}");
    let boxes = |s: CameraState| {
        let id = images.iter().find(|i| i["file_name"].as_str().unwrap() == file(s)).unwrap()["id"].clone();
        let anns = coco["annotations"].as_array().unwrap();
        anns.iter().filter(|a| a["image_id"] == id).map(|a| a["bbox"].clone()).collect::<Vec<_>>()
    };
    assert_eq!(boxes(CameraState::new(2, 2, 4)), boxes(CameraState::new(2, 2, 4).with_brightness(4)));
    let out = td.aod(&["--config", "vp.json", "dataset", "inspect"]).success().to_string();
    assert!(out.contains("x 5 brightness levels = 250 states") && out.contains("valid"), "{out}");
    assert!(out.contains("images per brightness level"), "{out}");
    // Per level: 50 images, the same boxes, a luma that rises with the factor.
    let stats: Value =
        serde_json::from_str(td.aod(&["--config", "vp.json", "dataset", "inspect", "--json"]).success()).unwrap();
    let levels = stats["per_brightness"].as_array().unwrap();
    assert_eq!(levels.len(), 5);
    let luma: Vec<f64> = levels.iter().map(|l| l["mean_luma"].as_f64().unwrap()).collect();
    assert!(luma.windows(2).all(|w| w[1] > w[0]), "{luma:?}");
    for l in levels {
        assert_eq!((l["n_images"].as_u64(), &l["n_boxes"]), (Some(50), &levels[0]["n_boxes"]), "{l}");
    }
}
