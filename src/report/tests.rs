//! `write_report` end to end on a tiny synthetic run folder: 3 policies, a 4 x 3 x 2 grid with
//! 2 scenarios, a few logged episodes over small PNGs.

use super::heatmap::HeatmapLayout;
use super::*;
use crate::artifacts::MAP_MATRIX_FILE;
use crate::dataset::coco::SplitFile;
use crate::fsutil::write_json_atomic;
use crate::grid::{Action, CameraState, ViewGrid};
use crate::outputs::{Kind, Marker};
use crate::record::{LoggedBox, LoggedEpisode, LoggedStep};
use serde_json::json;
use std::collections::BTreeMap;

fn grid() -> ViewGrid {
    ViewGrid {
        longitudes_deg: vec![0.0, 90.0, 180.0, 270.0],
        wrap_longitude: true,
        latitudes_deg: vec![30.0, 45.0, 60.0],
        distances_m: vec![40.0, 60.0],
    }
}

fn policy(map_per_step: &[f64], mean_steps: f64, gap: Option<f64>) -> serde_json::Value {
    json!({
        "map": map_per_step[map_per_step.len() - 1],
        "map_per_step": map_per_step,
        "mean_steps": mean_steps,
        "gap_closed": gap,
        "improved": 0.5, "same": 0.3, "worse": 0.2,
        "steps_per_s": 1234.5,
        "episodes": 24
    })
}

/// The cell of `b` that scores 0 and the one that scores 1.
const ZERO: CameraState = CameraState::new(0, 0, 0);
const ONE: CameraState = CameraState::new(1, 0, 0);

fn step(t: usize, s: CameraState, map: f64, action: Option<Action>, image: &str) -> LoggedStep {
    let g = grid();
    let pose = [g.longitudes_deg[s.lon_idx], g.latitudes_deg[s.lat_idx], g.distances_m[s.scale_idx]];
    LoggedStep {
        step: t,
        state: s,
        pose,
        image: image.to_string(),
        map,
        action,
        q_values: None,
        detections: vec![LoggedBox { label: "car".into(), bbox: [10.0, 8.0, 20.0, 16.0], score: Some(0.9) }],
        ground_truth: vec![LoggedBox { label: "car".into(), bbox: [12.0, 9.0, 20.0, 16.0], score: None }],
    }
}

fn image_name(s: CameraState) -> String {
    crate::dataset::coco::image_file_name("b", s)
}

/// Writes the run folder under `root` and returns its path.
fn ds_dir(root: &Path) -> PathBuf {
    root.join("ds")
}

fn make_run(root: &Path) -> PathBuf {
    let run = root.join("run");
    let results = json!({
        "max_steps": 3,
        "split": "test",
        "dataset": root.join("ds"),
        "episodes": 24,
        "policies": {
            "original": policy(&[0.5, 0.5, 0.5, 0.5], 0.0, Some(0.0)),
            "oracle": policy(&[0.5, 0.7, 0.85, 0.9], 2.1, Some(1.0)),
            "dqn": policy(&[0.5, 0.6, 0.65, 0.66], 1.4, Some(0.4)),
        },
        "order": ["original", "oracle", "dqn"],
        "speed": [{ "policy": "dqn", "levels": 1, "runs": [
            { "threads": 1, "steps": 30, "steps_per_s": 40.5, "detector_ms_per_step": 15.0, "policy_ms_per_step": 9.7 },
            { "threads": 2, "steps": 30, "steps_per_s": 52.0, "detector_ms_per_step": 11.0, "policy_ms_per_step": 8.2 }
        ]}]
    });
    write_json_atomic(&run.join("eval/results.json"), &results).unwrap();

    let g = grid();
    let mut flat = BTreeMap::new();
    for name in ["a", "b"] {
        let mut m: Vec<f64> = (0..g.len()).map(|i| i as f64 / g.len() as f64).collect();
        m[g.index_of(ZERO).unwrap()] = 0.0;
        m[g.index_of(ONE).unwrap()] = 1.0;
        flat.insert(name.to_string(), m);
    }
    let mut matrix = MapMatrix::from_flat(g.clone(), flat);
    matrix.split = Some(SplitFile { train: vec!["a".into()], val: vec![], test: vec!["b".into()] });
    write_json_atomic(&run.join("cache").join(MAP_MATRIX_FILE), &matrix).unwrap();
    // The cache's header, which records the matrix's digest (one tiny level of zeros).
    let header = crate::cache::CacheHeader {
        format: crate::cache::FORMAT.into(),
        version: 2,
        dtype: "f32-le".into(),
        detector_checksum: "d".into(),
        dataset_checksum: "s".into(),
        dataset_dir: ds_dir(root),
        grid: g.clone(),
        classes: vec!["car".into()],
        image_width: 64,
        image_height: 48,
        scenarios: vec!["a".into(), "b".into()],
        levels: vec![crate::cache::LevelShape { stride: 8, channels: 1, height: 1, width: 1 }],
        box_values: crate::cache::BOX_VALUES,
        files: BTreeMap::new(),
    };
    let mut w = crate::cache::CacheWriter::create(&run.join("cache"), header.clone()).unwrap();
    let zeros = crate::cache::CacheRecord { boxes: vec![0.0; crate::cache::BOX_VALUES], levels: vec![vec![0.0]] };
    for _ in 0..header.n_records() {
        w.push(&zeros).unwrap();
    }
    w.finish(&[MAP_MATRIX_FILE]).unwrap();

    // Small PNGs for every view of `b`, a different grey-blue per view.
    let ds = root.join("ds");
    for (i, s) in g.states().enumerate() {
        let p = ds.join(image_name(s));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        let shade = (40 + 8 * i) as u8;
        image::RgbImage::from_pixel(64, 48, image::Rgb([shade, shade, 180])).save(&p).unwrap();
    }
    let (s0, s1, s2) = (CameraState::new(0, 0, 1), CameraState::new(0, 1, 1), CameraState::new(0, 2, 1));
    let long = LoggedEpisode {
        policy: "dqn".into(),
        scenario: "b".into(),
        steps: vec![
            step(0, s0, 0.2, Some(Action::Up), &image_name(s0)),
            step(1, s1, 0.6, Some(Action::Up), &image_name(s1)),
            step(2, s2, 0.9, Some(Action::Stop), &image_name(s2)),
        ],
    };
    let short = LoggedEpisode {
        policy: "dqn".into(),
        scenario: "b".into(),
        steps: vec![step(0, ONE, 1.0, Some(Action::Stop), "images/b/not-there.png")],
    };
    let oracle = LoggedEpisode { policy: "oracle".into(), ..long.clone() };
    let log = EpisodeLog {
        max_steps: 3,
        dataset: ds,
        image_size: [64, 48],
        classes: vec!["car".into()],
        episodes: vec![oracle, long, short],
    };
    write_json_atomic(&run.join("eval/episodes.json"), &log).unwrap();

    let layers = json!({
        "study": "layers",
        "columns": ["levels", "mAP", "steps/s"],
        "rows": [
            { "name": "1 level", "values": { "levels": 1, "mAP": 0.63, "steps/s": 48.1 } },
            { "name": "2 levels", "values": { "levels": 2, "mAP": 0.641, "steps/s": "n/a" } }
        ],
        "note": "tiny budgets"
    });
    write_json_atomic(&run.join("ablate/layers/table.json"), &layers).unwrap();
    let components = json!({
        "study": "components",
        "columns": ["mAP", "gap closed"],
        "rows": [
            { "name": "original", "values": { "mAP": 0.5, "gap closed": 0.0 } },
            { "name": "+ shallow features (RL only)", "values": { "mAP": 0.52, "gap closed": null } }
        ],
        "note": "Table VI."
    });
    write_json_atomic(&run.join("ablate/components/table.json"), &components).unwrap();
    // What aod run marks its folder with (the report goes into a run folder aod made).
    Marker::new(Kind::Run, "aod run").write(&run).unwrap();
    run
}

fn pixel(img: &image::RgbImage, x: u32, y: u32) -> [u8; 3] {
    img.get_pixel(x, y).0
}

#[test]
fn report_shows_every_policy_figure_and_table() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    let out = run.join("report");
    // A figure of an earlier report that this one does not make.
    std::fs::create_dir_all(out.join(FIGURES_DIR)).unwrap();
    Marker::new(Kind::Report, "aod report").write(&out).unwrap();
    std::fs::write(out.join(FIGURES_DIR).join("trajectories_old.png"), b"stale").unwrap();

    let summary = write_report(&run, &out, false, true).unwrap();
    assert_eq!(summary.markdown, out.join(REPORT_FILE));
    let names: Vec<String> =
        summary.figures.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names, ["map_per_step.png", "matrix_b.png", "trajectories_dqn.png"]);
    assert!(!out.join(FIGURES_DIR).join("trajectories_old.png").exists());

    let md = std::fs::read_to_string(&summary.markdown).unwrap();
    for p in ["original", "oracle", "dqn"] {
        assert!(md.contains(&format!("| {p}")), "{p} missing from the policies table:\n{md}");
    }
    for n in &names {
        assert!(md.contains(&format!("]({FIGURES_DIR}/{n})")), "{n} not embedded:\n{md}");
    }
    assert!(md.contains("_Figure 1. mAP@0.5"));
    // The paper's numbers beside ours.
    assert!(md.contains("0.873") && md.contains("0.808") && md.contains("19.8"));
    assert!(md.contains("bc (Behavior Clone): not evaluated here"));
    // Speed, ablations present and missing.
    assert!(md.contains("| dqn | 1 | 2 | 30 | 52.0 | 11.00 | 8.20 |"), "{md}");
    assert!(md.contains("| 1 level | 1 | 0.63 | 48.1 | 0.830 | 19.8 |"), "{md}");
    assert!(md.contains("| 2 levels | 2 | 0.641 | n/a | 0.851 | 17.5 |"));
    assert!(md.contains("_tiny budgets_"));
    assert!(md.contains("`ablate/hparams/table.json` is missing; `aod ablate --study hparams` makes it"));
    assert!(md.contains("| original | 0.5 | 0 | 0.808 |"), "{md}");
    assert!(md.contains("| + shallow features (RL only) | 0.52 | – | 0.828 |"), "{md}");
    // The missing image is drawn grey and named.
    assert!(md.contains("1 image could not be read"), "{md}");
    assert!(md.contains("not-there.png"));

    for p in &summary.figures {
        let img = image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).to_rgb8();
        assert!(img.width() >= 400 && img.height() >= 200, "{} is {:?}", p.display(), img.dimensions());
        assert!(img.width() <= 4000 && img.height() <= 4000, "{} is {:?}", p.display(), img.dimensions());
    }

    // The heatmap: a 0.0 cell and a 1.0 cell differ in colour (sampled off the printed value).
    let heat = image::open(out.join(FIGURES_DIR).join("matrix_b.png")).unwrap().to_rgb8();
    let layout = HeatmapLayout::new(&grid());
    assert_eq!(heat.dimensions(), layout.size());
    let (x0, y0, _, _) = layout.cell_rect(ZERO);
    let (x1, y1, _, _) = layout.cell_rect(ONE);
    let (c0, c1) = (pixel(&heat, x0 + 3, y0 + 3), pixel(&heat, x1 + 3, y1 + 3));
    assert_eq!(c0, [68, 1, 84], "the 0.0 cell");
    assert_eq!(c1, [253, 231, 37], "the 1.0 cell");

    // The strips: both box colours are drawn, and the missing image is grey.
    let strips = image::open(out.join(FIGURES_DIR).join("trajectories_dqn.png")).unwrap().to_rgb8();
    let count = |c: [u8; 3]| strips.pixels().filter(|p| p.0 == c).count();
    assert!(count([0, 200, 60]) > 50, "green detection boxes");
    assert!(count([255, 214, 0]) > 50, "yellow ground-truth boxes");
    assert!(count([200, 200, 200]) > 1000, "grey placeholder");
}

#[test]
fn reports_are_deterministic() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    let sa = write_report(&run, &a, false, true).unwrap();
    let sb = write_report(&run, &b, false, true).unwrap();
    for (x, y) in sa.figures.iter().chain([&sa.markdown]).zip(sb.figures.iter().chain([&sb.markdown])) {
        assert_eq!(std::fs::read(x).unwrap(), std::fs::read(y).unwrap(), "{} differs", x.display());
    }
    // Nothing but the report, its figures and its marker is left behind (no temporary files).
    let mut files: Vec<String> = std::fs::read_dir(a.join(FIGURES_DIR))
        .unwrap()
        .chain(std::fs::read_dir(&a).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [".aod.json", "figures", "map_per_step.png", "matrix_b.png", "report.md", "trajectories_dqn.png"]
    );
}

#[test]
fn missing_inputs_name_the_file_and_the_command() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    std::fs::remove_file(run.join("cache").join(MAP_MATRIX_FILE)).unwrap();
    let err = format!("{:#}", write_report(&run, &run.join("report"), false, true).unwrap_err());
    assert!(err.contains("map_matrix.json") && err.contains("`aod cache`"), "{err}");

    std::fs::remove_file(run.join("eval/results.json")).unwrap();
    let err = format!("{:#}", write_report(&run, &run.join("report"), false, true).unwrap_err());
    assert!(err.contains("results.json") && err.contains("`aod eval`"), "{err}");
    assert!(!run.join("report").exists(), "nothing is written on error");

    std::fs::write(run.join("eval/results.json"), "{\"max_steps\": 3}").unwrap();
    let err = format!("{:#}", write_report(&run, &run.join("report"), false, true).unwrap_err());
    assert!(err.contains("results.json is invalid") && err.contains("`aod eval`"), "{err}");
}

#[test]
fn without_episodes_the_report_says_what_makes_them() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    std::fs::remove_file(run.join("eval/episodes.json")).unwrap();
    let s = write_report(&run, &run.join("report"), false, true).unwrap();
    assert_eq!(s.figures.len(), 2);
    let md = std::fs::read_to_string(&s.markdown).unwrap();
    assert!(md.contains("`eval/episodes.json` is missing; `aod eval` makes it"));
}

#[test]
fn older_speed_forms_still_read() {
    let base = json!({
        "max_steps": 0, "split": "test", "dataset": "d", "episodes": 1,
        "policies": { "original": policy(&[0.5], 0.0, None) }, "order": ["original"]
    });
    let run = |speed: serde_json::Value| {
        let mut v = base.clone();
        v["speed"] = speed;
        serde_json::from_value::<crate::eval::EvalResults>(v).unwrap().speed
    };
    assert!(run(serde_json::Value::Null).is_empty());
    let one = run(json!({ "policy": "dqn", "runs": [] }));
    assert_eq!((one.len(), one[0].policy.as_str(), one[0].levels), (1, "dqn", None));
    assert_eq!(run(json!([{ "policy": "a", "levels": 5, "runs": [] }, { "policy": "b", "runs": [] }])).len(), 2);
    let without: crate::eval::EvalResults = serde_json::from_value(base).unwrap();
    assert!(without.speed.is_empty());
}

#[test]
fn an_edited_matrix_is_refused() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    let path = run.join("cache").join(MAP_MATRIX_FILE);
    let text = std::fs::read_to_string(&path).unwrap().replacen("1.0", "0.0", 1);
    std::fs::write(&path, text).unwrap();
    let err = format!("{:#}", write_report(&run, &run.join("report"), false, true).unwrap_err());
    assert!(err.contains("map_matrix.json") && err.contains("changed after the cache was built"), "{err}");
}
