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
        nadir: false,
        brightness: Vec::new(),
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
        version: crate::cache::VERSION,
        dtype: crate::cache::DTYPE.into(),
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
        fields: BTreeMap::new(),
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
        hfov_deg: None,
        scenes: Default::default(),
    };
    write_json_atomic(&run.join("eval/episodes.json"), &log).unwrap();

    let layers = json!({
        "study": "layers",
        "columns": ["levels", "mAP", "steps/s"],
        "rows": [
            { "name": "1 level", "values": { "levels": 1, "mAP": 0.63, "steps/s": 48.1 } },
            { "name": "2 levels", "values": { "levels": 2, "mAP": 0.641, "steps/s": "n/a" } }
        ],
        "note": "tiny budgets",
        "missing": ["3 levels (P3-P5)"]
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
    assert_eq!(names, ["map_per_step.png", PREDICTIONS_FIGURE, "matrix_b.png", "trajectories_dqn.png"]);
    assert!(!out.join(FIGURES_DIR).join("trajectories_old.png").exists());
    // The mosaic: each logged image twice (detections | ground truth), both box colours drawn.
    let mosaic = image::open(out.join(FIGURES_DIR).join(PREDICTIONS_FIGURE)).unwrap().to_rgb8();
    let has = |c: [u8; 3]| mosaic.pixels().any(|p| p.0 == c);
    assert!(has([0, 200, 60]) && has([255, 214, 0]), "detection and ground-truth boxes");

    let md = crate::table::squeezed(&std::fs::read_to_string(&summary.markdown).unwrap());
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
    assert!(md.contains("_Not made yet: 3 levels (P3-P5) (`aod ablate --rows` left them out)._"));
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
    assert_eq!(c1, [254, 232, 37], "the 1.0 cell");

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
        [
            ".aod.json",
            "figures",
            "map_per_step.png",
            "matrix_b.png",
            "predictions.png",
            "report.md",
            "trajectories_dqn.png"
        ]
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
    let md = crate::table::squeezed(&std::fs::read_to_string(&s.markdown).unwrap());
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

/// A seed study's `summary.json` by hand: three seeds of original, dccl and dqn; dqn beats
/// dccl on every seed pair, dccl and original overlap.
fn seed_summary() -> serde_json::Value {
    let ci = |lo: f64, hi: f64, point: f64| json!({ "lo": lo, "hi": hi, "point": point });
    let summary = |per_seed: [f64; 3], lo: f64, hi: f64| {
        let mean = per_seed.iter().sum::<f64>() / 3.0;
        json!({
            "per_seed": per_seed, "n": 3, "mean": mean, "std": 0.01, "iqm": mean, "median": per_seed[1],
            "mean_ci": ci(lo, hi, mean), "iqm_ci": ci(lo, hi, mean), "t_interval95": ci(lo - 0.01, hi + 0.01, mean)
        })
    };
    json!({
        "seeds": [0, 1, 2],
        "resamples": 10000,
        "confidence": 0.95,
        "policies": {
            "original": summary([0.5, 0.5, 0.5], 0.5, 0.5),
            "dccl": summary([0.48, 0.52, 0.55], 0.48, 0.55),
            "dqn": summary([0.70, 0.72, 0.71], 0.70, 0.72),
        },
        "mean_gap_closed": { "original": 0.0, "dccl": 0.05, "dqn": 0.4 },
        "comparisons": [
            { "x": "dqn", "y": "dccl", "probability_of_improvement": ci(1.0, 1.0, 1.0),
              "mean_difference": ci(0.15, 0.24, 0.193), "verdict": "dqn > dccl" },
            { "x": "dccl", "y": "original", "probability_of_improvement": ci(0.33, 1.0, 0.667),
              "mean_difference": ci(-0.02, 0.05, 0.017), "verdict": "not resolved" }
        ],
        "order": ["original", "dccl", "dqn"]
    })
}

/// The mean column of the pixels of `img` that have colour `c` in rows `ys`; `None` without any.
fn mean_x_of(img: &image::RgbImage, c: [u8; 3], ys: std::ops::Range<u32>) -> Option<f64> {
    let xs: Vec<u32> = ys.flat_map(|y| (0..img.width()).filter(move |&x| img.get_pixel(x, y).0 == c)).collect();
    (!xs.is_empty()).then(|| xs.iter().map(|&x| f64::from(x)).sum::<f64>() / xs.len() as f64)
}

const DQN_COLOUR: [u8; 3] = [213, 94, 0];
const DCCL_COLOUR: [u8; 3] = [0, 158, 115];

#[test]
fn without_a_seed_study_or_training_logs_the_report_says_what_makes_them() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    let s = write_report(&run, &run.join("report"), false, true).unwrap();
    let md = crate::table::squeezed(&std::fs::read_to_string(&s.markdown).unwrap());
    assert!(
        md.contains("## Seed study\n\n_Not run: `seeds/summary.json` is missing; `aod study seeds` makes it._"),
        "{md}"
    );
    assert!(
        md.contains("_Not drawn: no RL training log; `policy-dccl/train_log.csv` (`aod train --stage dccl`)"),
        "{md}"
    );
    assert!(!md.contains(SEED_FIGURE) && !md.contains(TRAINING_FIGURE));
}

#[test]
fn a_seed_study_gets_its_section_and_figure() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    let summary_file = run.join("seeds/summary.json");
    write_json_atomic(&summary_file, &seed_summary()).unwrap();
    let out = run.join("report");
    let s = write_report(&run, &out, false, true).unwrap();
    let names: Vec<String> = s.figures.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names, [SEED_FIGURE, "map_per_step.png", PREDICTIONS_FIGURE, "matrix_b.png", "trajectories_dqn.png"]);
    let md = crate::table::squeezed(&std::fs::read_to_string(&s.markdown).unwrap());
    assert!(md.contains("## Seed study\n\nFrom `seeds/summary.json` (`aod study seeds`)"), "{md}");
    // The study's own table, verbatim, and its figure under it.
    let summary: SeedSummary = serde_json::from_value(seed_summary()).unwrap();
    assert!(md.contains(&crate::table::squeezed(&summary.markdown())), "{md}");
    assert!(md.contains("| dqn | 0.7100 | 0.7000 to 0.7200 |"), "{md}");
    // Table II is the study's: its means and intervals come first, the one run under them.
    let table_ii = &md[md.find("## Policies (Table II)").unwrap()..md.find("## Seed study").unwrap()];
    let (over_seeds, this_run) = table_ii.split_at(table_ii.find("### This run").expect("the one run's heading"));
    assert!(over_seeds.contains("Over the 3 seeds of the seed study"), "{table_ii}");
    assert!(over_seeds.contains("| dqn (Ours) | 0.710 | 0.700 to 0.720 | 0.400 | 0.873 |"), "{table_ii}");
    assert!(
        over_seeds
            .contains("- dqn vs dccl: P(X > Y) = 1.00 (95% CI 1.00 to 1.00), difference of means +0.193: dqn > dccl.")
    );
    assert!(over_seeds.contains("- dccl vs original: P(X > Y) = 0.67 (95% CI 0.33 to 1.00), difference of means +0.017: not resolved by these seeds."));
    assert!(this_run.contains("| policy | mAP@0.5 | vs original |"), "{this_run}");
    assert!(md.contains("| dqn vs dccl | 1.000 |") && md.contains("| not resolved |"), "{md}");
    let table_at = md.find("| dqn vs dccl").unwrap();
    let figure_at = md.find(&format!("]({FIGURES_DIR}/{SEED_FIGURE})")).unwrap();
    assert!(table_at < figure_at && figure_at < md.find("## mAP per step").unwrap());
    assert!(md.contains("_Figure 1. Top: each policy's test mAP@0.5 over the 3 seeds"), "{md}");
    assert!(md.contains("_Figure 2. mAP@0.5 of the test set"), "{md}");

    let img = image::open(out.join(FIGURES_DIR).join(SEED_FIGURE)).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), seed_study::size(&summary));
    // Top panel: dqn's dot and bar lie right of dccl's; bottom: the resolved pair in dqn's
    // colour, the unresolved one in grey.
    let top = seed_study::size(&SeedSummary { comparisons: Vec::new(), ..summary.clone() }).1;
    let (dqn, dccl) = (mean_x_of(&img, DQN_COLOUR, 0..top).unwrap(), mean_x_of(&img, DCCL_COLOUR, 0..top).unwrap());
    assert!(dqn > dccl + 200.0, "dqn at {dqn}, dccl at {dccl}");
    let bottom = top..img.height();
    let poi = mean_x_of(&img, DQN_COLOUR, bottom.clone()).expect("the resolved pair in dqn's colour");
    assert!(poi > 0.6 * f64::from(img.width() - 250), "P(dqn > dccl) = 1 drawn at x {poi}");
    // (Counted: anti-aliased text has a few pixels of every grey; the bar has hundreds.)
    let grey = bottom.clone().flat_map(|y| (0..img.width()).map(move |x| (x, y)));
    let n_grey = grey.filter(|&(x, y)| img.get_pixel(x, y).0 == [150, 150, 150]).count();
    assert!(n_grey > 300, "the unresolved pair in grey: {n_grey} pixels");
    assert!(mean_x_of(&img, DCCL_COLOUR, bottom).is_none(), "dccl wins no pair");

    // Without the summary again: the figure goes, the pointer comes back.
    std::fs::remove_file(&summary_file).unwrap();
    let s = write_report(&run, &out, false, true).unwrap();
    assert!(!out.join(FIGURES_DIR).join(SEED_FIGURE).exists());
    assert!(std::fs::read_to_string(&s.markdown).unwrap().contains("`seeds/summary.json` is missing"));

    // An invalid summary names the file and the command.
    std::fs::write(&summary_file, "{\"seeds\": [0]}").unwrap();
    let err = format!("{:#}", write_report(&run, &out, false, true).unwrap_err());
    assert!(err.contains("summary.json is invalid") && err.contains("`aod study seeds`"), "{err}");
}

const DQN_HEADER: &str = "update,env_steps,epsilon,loss,td_loss,prediction_loss,mean_max_q,episode_return,\
                          validation_map,test_map,seconds";
const DCCL_HEADER: &str = "step,epsilon,loss,mean_max_q,episode_return,mu,stop_share,validation_map,test_map,seconds";

/// Hand-made RL logs: dqn (finished, best at update 200) and dccl (no `metrics.json` yet).
fn write_rl_logs(run: &Path) {
    let dqn = format!(
        "{DQN_HEADER}\n\
         100,1600,0.0550,1.5,1.2,0.3,2.0,-1.0,,,0.1\n\
         200,3200,0.0100,1.1,0.9,0.2,2.1,0.5,0.62,0.61,0.2\n\
         300,4800,0.0100,0.9,0.7,0.2,2.2,0.8,,,0.3\n\
         400,6400,0.0100,0.8,0.6,0.2,2.3,0.9,0.58,0.64,0.4\n"
    );
    std::fs::create_dir_all(run.join("policy-dqn")).unwrap();
    std::fs::write(run.join("policy-dqn/train_log.csv"), dqn).unwrap();
    let metrics = json!({
        "updates": 400, "validation_metric": "mAP@0.5", "best_update": 200,
        "best_validation_map": 0.62, "start_validation_map": 0.55
    });
    write_json_atomic(&run.join("policy-dqn/metrics.json"), &metrics).unwrap();
    let dccl = format!(
        "{DCCL_HEADER}\n\
         100,0.5,,,,0.3,0.1,0.40,0.41,0.1\n\
         200,0.3,0.2,0.5,0.1,0.31,0.2,0.45,0.43,0.2\n"
    );
    std::fs::create_dir_all(run.join("policy-dccl")).unwrap();
    std::fs::write(run.join("policy-dccl/train_log.csv"), dccl).unwrap();
}

#[test]
fn training_logs_give_the_training_curves() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    write_rl_logs(&run);
    let out = run.join("report");
    let s = write_report(&run, &out, false, true).unwrap();
    let names: Vec<String> = s.figures.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(
        names,
        [
            "map_per_step.png",
            TRAINING_FIGURE,
            SCALARS_FIGURE,
            PREDICTIONS_FIGURE,
            "matrix_b.png",
            "trajectories_dqn.png"
        ]
    );
    let md = crate::table::squeezed(&std::fs::read_to_string(&s.markdown).unwrap());
    // The scalars: dccl's loss, mean max-Q and epsilon, dqn's losses, mean max-Q and epsilon,
    // two panels to a row; the first line of a panel in its colour, the second dashed in another.
    assert!(md.contains(&format!("]({FIGURES_DIR}/{SCALARS_FIGURE})")), "{md}");
    let panels = scalars::load_panels(&crate::artifacts::RunDir::new(&run)).unwrap();
    let titles: Vec<&str> = panels.iter().map(|p| p.title.as_str()).collect();
    assert_eq!(
        titles,
        ["dqn: losses", "dqn: mean max Q", "dqn: epsilon", "dccl: loss", "dccl: mean max Q", "dccl: epsilon"]
    );
    assert_eq!(
        panels[0].series.iter().map(|(c, _)| c.as_str()).collect::<Vec<_>>(),
        ["loss", "td_loss", "prediction_loss"]
    );
    assert!(panels.iter().all(|p| p.series.iter().all(|(_, pts)| !pts.is_empty())), "{panels:?}");
    let sc = image::open(out.join(FIGURES_DIR).join(SCALARS_FIGURE)).unwrap().to_rgb8();
    assert_eq!(sc.dimensions(), (2 * scalars::PANEL.0, 3 * scalars::PANEL.1));
    assert!(md.contains("- `dqn` (`policy-dqn/train_log.csv`): 2 evaluations up to update 400; chosen at update 200 (val mAP@0.5 0.6200, test mAP@0.5 0.6100)."), "{md}");
    assert!(md.contains("- `dccl` (`policy-dccl/train_log.csv`): 2 evaluations up to step 200; not finished"), "{md}");
    let figure_at = md.find(&format!("]({FIGURES_DIR}/{TRAINING_FIGURE})")).unwrap();
    let rule_at = md.find("Checkpoints are chosen on the val scenarios").expect("the rule under the figure");
    assert!(
        figure_at < rule_at
            && md[rule_at..].starts_with(
                "Checkpoints are chosen on the val scenarios (the best validation figure); the test curve is shown \
         to be read, never used to choose."
            )
    );
    assert!(
        md.contains("_Figure 2. mAP@0.5 of the set of final images at every evaluation of `dccl` and `dqn`"),
        "{md}"
    );

    // One panel per policy, dccl's on top, dqn's under it.
    let img = image::open(out.join(FIGURES_DIR).join(TRAINING_FIGURE)).unwrap().to_rgb8();
    let (w, h) = training::PANEL_SIZE;
    assert_eq!(img.dimensions(), (w, 2 * h));
    assert!(mean_x_of(&img, DCCL_COLOUR, 0..h).is_some() && mean_x_of(&img, DCCL_COLOUR, h..2 * h).is_none());
    assert!(mean_x_of(&img, DQN_COLOUR, h..2 * h).is_some() && mean_x_of(&img, DQN_COLOUR, 0..h).is_none());
    // The chosen checkpoint's dashed line: in dqn's panel at update 200 (mid-axis: 0 to 400),
    // none in dccl's (unfinished).
    let marker = [training::CHOSEN_LINE.0, training::CHOSEN_LINE.1, training::CHOSEN_LINE.2];
    let x = mean_x_of(&img, marker, h..2 * h).expect("dqn's chosen checkpoint marked");
    assert!((400.0..520.0).contains(&x), "the marker at x {x}");
    assert!(mean_x_of(&img, marker, 0..h).is_none(), "dccl chose nothing yet");

    // The same inputs give the same bytes.
    let again = write_report(&run, &root.path().join("again"), false, true).unwrap();
    assert_eq!(std::fs::read(&s.figures[1]).unwrap(), std::fs::read(&again.figures[1]).unwrap());
    assert_eq!(std::fs::read(&s.markdown).unwrap(), std::fs::read(&again.markdown).unwrap());
}

#[test]
fn training_logs_are_read_by_column_name() {
    let root = tempfile::tempdir().unwrap();
    write_rl_logs(root.path());
    let run = RunDir::new(root.path());
    let curves = training::load_curves(&run).unwrap();
    let dqn = curves.iter().find(|c| c.policy == "dqn").unwrap();
    assert_eq!(dqn.log.last, 400);
    assert_eq!(
        dqn.log.evaluations,
        [
            training::Evaluation { at: 200, validation: Some(0.62), test: Some(0.61) },
            training::Evaluation { at: 400, validation: Some(0.58), test: Some(0.64) },
        ]
    );
    assert_eq!(dqn.chosen, Some(training::Chosen { at: 200, validation: 0.62 }));
    assert_eq!((dqn.start_validation, dqn.test_at_chosen()), (Some(0.55), Some(0.61)));
    let dccl = curves.iter().find(|c| c.policy == "dccl").unwrap();
    assert_eq!((dccl.x_column, dccl.chosen, dccl.log.evaluations.len()), ("step", None, 2));
}

#[test]
fn a_malformed_training_log_names_the_file_the_line_and_the_column() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    write_rl_logs(&run);
    let log = run.join("policy-dqn/train_log.csv");
    let good = std::fs::read_to_string(&log).unwrap();
    let out = run.join("report");
    let err_of = |text: String| {
        std::fs::write(&log, text).unwrap();
        format!("{:#}", write_report(&run, &out, false, true).unwrap_err())
    };
    // A cell that is not a number (line 3: the second data row).
    let err = err_of(good.replacen("0.62,0.61", "0.62,oops", 1));
    assert!(err.contains("policy-dqn/train_log.csv") && err.contains("line 3"), "{err}");
    assert!(err.contains("column `test_map`") && err.contains("`oops`"), "{err}");
    // An update that is not a whole number.
    let err = err_of(good.replacen("300,4800", "3.5,4800", 1));
    assert!(
        err.contains("policy-dqn/train_log.csv") && err.contains("line 4") && err.contains("column `update`"),
        "{err}"
    );
    // A row with a cell too few.
    let err = err_of(good.replacen("0.58,0.64,0.4", "0.58,0.64", 1));
    assert!(err.contains("policy-dqn/train_log.csv") && err.contains("line: 5"), "{err}");
    // A header without the validation column.
    let err = err_of(good.replacen("validation_map", "val_map", 1));
    assert!(err.contains("policy-dqn/train_log.csv") && err.contains("no `validation_map` column"), "{err}");
    assert!(!out.exists(), "nothing is written on error");
}

/// A scenes study's summary by hand: two sizes, three seeds; dqn's gain grows with the scenes.
fn scenes_summary() -> crate::study::scenes::ScenesSummary {
    use crate::stats::{Bootstrap, Summary};
    use crate::study::scenes::{PolicyPoint, ScenesSummary, SizePoint};
    let boot = Bootstrap { reps: 1000, confidence: 0.95, seed: 0 };
    let sum = |v: [f64; 3]| Summary::of_seeds(&v, &boot).unwrap();
    let point = |scenes: usize, gain: f64| {
        let g = [gain - 0.01, gain, gain + 0.01];
        let policy = PolicyPoint {
            map: sum(g.map(|x| 0.66 + x)),
            perception_gain: sum(g),
            control_gap_closed: Some(sum(g.map(|x| x / 0.2))),
        };
        SizePoint {
            scenes,
            control: ("best-fixed-sequence".into(), 0.66),
            oracle: 0.86,
            policies: [("dqn".to_string(), policy)].into(),
            bc_test_accuracy: sum([0.3, 0.31, 0.32]),
            bc_train_accuracy: sum([0.6, 0.61, 0.62]),
            seeds: crate::study::summary::summarise(&[], 0),
        }
    };
    ScenesSummary {
        seeds: vec![0, 1, 2],
        budget: "equal samples".into(),
        bc_epoch_samples: 100,
        sizes: vec![point(11, 0.0), point(99, 0.1)],
    }
}

#[test]
fn a_scenes_study_gets_its_section_and_figure() {
    let root = tempfile::tempdir().unwrap();
    let run = make_run(root.path());
    let summary = scenes_summary();
    write_json_atomic(&run.join("scenes/summary.json"), &summary).unwrap();
    let out = run.join("report");
    let s = write_report(&run, &out, false, true).unwrap();
    let names: Vec<String> = s.figures.iter().map(|p| p.file_name().unwrap().to_string_lossy().to_string()).collect();
    assert_eq!(names[0], SCENES_FIGURE);
    let md = crate::table::squeezed(&std::fs::read_to_string(&s.markdown).unwrap());
    assert!(md.contains("## More worlds\n\nFrom `scenes/summary.json` (`aod study scenes`)"), "{md}");
    assert!(md.contains(&crate::table::squeezed(&summary.markdown())), "the study's own table, verbatim: {md}");
    let img = image::open(out.join(FIGURES_DIR).join(SCENES_FIGURE)).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), scenes::SIZE);
    // dqn's markers: in the left panel only, and higher (smaller y) at 99 scenes than at 11.
    let split = scenes::SIZE.0 * 11 / 20;
    let dqn: Vec<(u32, u32)> =
        img.enumerate_pixels().filter(|(_, _, p)| p.0 == DQN_COLOUR).map(|(x, y, _)| (x, y)).collect();
    assert!(!dqn.is_empty() && dqn.iter().all(|&(x, _)| x < split), "dqn is drawn in the gain panel only");
    let mid = split / 2;
    // The topmost dqn pixel of each half (the legend sits at the lower right).
    let top = |f: &dyn Fn(u32) -> bool| dqn.iter().filter(|(x, _)| f(*x)).map(|&(_, y)| y).min().unwrap();
    assert!(top(&|x| x > mid) + 20 < top(&|x| x < mid), "the larger gain is drawn higher");
}
