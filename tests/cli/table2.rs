//! `aod study table2` on a below-smoke benchmark (small images, tiny budgets): two heads of one
//! dataset, two seeds each, side by side; the table names every cell with its seeds and the
//! paper's row, a second call keeps what is made, and a failed seed leaves a table of the cells
//! made that names the other.

use crate::util::{TestDir, below_smoke_config, json};
use serde_json::json;

#[test]
fn table2_runs_each_cell_and_its_seeds_and_keeps_them() {
    let td = TestDir::new();
    let mut cfg = below_smoke_config();
    cfg["name"] = json!("tiny");
    cfg["dataset"]["dir"] = json!("datasets/tiny");
    td.write("tiny.json", serde_json::to_string_pretty(&cfg).unwrap());

    let args =
        ["-q", "study", "table2", "--configs", "tiny.json", "--heads", "fcos,centernet", "--seeds", "2", "--jobs", "2"];
    let out = td.aod(&args).success().to_string();
    assert!(out.contains("study table2: 2 cells x 2 seeds"), "{out}");
    let t = json(&td, "runs/table2/table2.json");
    let cells = t["cells"].as_array().unwrap();
    let keys: Vec<&str> = cells.iter().map(|c| c["key"].as_str().unwrap()).collect();
    assert_eq!(keys, ["tiny", "tiny-centernet"]);
    for c in cells {
        assert_eq!(c["dataset"], "CARLA-AOD");
        assert_eq!(c["seeds"], json!([0, 1]));
        for p in ["original", "dccl", "bc", "dqn"] {
            let s = &c["policies"][p];
            assert_eq!(s["per_seed"].as_array().map(Vec::len), Some(2), "{p}: {c}");
            assert!(s["mean_ci"]["lo"].as_f64().unwrap() <= s["mean_ci"]["hi"].as_f64().unwrap());
        }
        assert!(c["steps_per_s"]["dqn"].as_f64().unwrap() > 0.0, "{c}");
    }
    // The paper's rows of the two heads on CARLA-AOD.
    assert_eq!(cells[0]["paper"], json!([0.808, 0.831, 0.857, 0.873]));
    assert_eq!(cells[1]["paper"], json!([0.752, 0.821, 0.783, 0.805]));
    // The cells are runs of their own, CenterNet's detector named in its metrics.
    assert_eq!(json(&td, "runs/tiny-centernet/detector/metrics.json")["test"]["head"], "centernet");
    let md = std::fs::read_to_string(td.join("runs/table2/table2.md")).unwrap();
    assert!(md.contains("| CARLA-AOD | CenterNet |") && md.contains("Table III"), "{md}");

    // Again, the dataset's config given as `--config` (what `--configs` defaults to): every
    // cell's run and seeds are current, so the table is the same.
    let before = std::fs::read(td.join("runs/table2/table2.json")).unwrap();
    let again =
        ["--config", "tiny.json", "-q", "study", "table2", "--heads", "fcos,centernet", "--seeds", "2", "--jobs", "2"];
    td.aod(&again).success();
    assert_eq!(std::fs::read(td.join("runs/table2/table2.json")).unwrap(), before);
    // Side by side, a cell's seeds were processes of their own once its run was made.
    for cell in ["tiny", "tiny-centernet"] {
        let log = std::fs::read_to_string(td.join(format!("runs/{cell}/seeds/seed-1.log"))).unwrap();
        assert!(log.lines().last().is_some_and(|l| l.starts_with("seed 1:")), "{cell}: {log}");
    }
    // A seed killed in its DCCL (its finished marker not yet written, its last checkpoint in
    // place) continues from the checkpoint when the attempt killed was this one, and starts
    // over when it was another (here: another build's); either way the figures are the same.
    let seed1 = td.join("runs/tiny/seeds/seed-1");
    let seed1_figures = json(&td, "runs/tiny/seeds/seed-1/seed.json")["policies"].clone();
    let not_quiet: Vec<&str> = again.iter().copied().filter(|a| *a != "-q").collect();
    let continues = "seed 1: dccl continues from its last checkpoint";
    for (build, resumed) in [(None, true), (Some("another build"), false)] {
        std::fs::remove_file(seed1.join("seed.json")).unwrap();
        std::fs::remove_file(seed1.join("policy-dccl/metrics.json")).unwrap();
        assert!(seed1.join("policy-dccl/state.json").exists(), "DCCL's last step is a checkpoint");
        if let Some(b) = build {
            let mut attempt = json(&td, "runs/tiny/seeds/seed-1/attempt.json");
            attempt["build"] = json!(b);
            std::fs::write(seed1.join("attempt.json"), attempt.to_string()).unwrap();
        }
        td.aod(&not_quiet).success();
        let log = std::fs::read_to_string(td.join("runs/tiny/seeds/seed-1.log")).unwrap();
        assert_eq!(log.contains(continues), resumed, "{log}");
        assert_eq!(json(&td, "runs/tiny/seeds/seed-1/seed.json")["policies"], seed1_figures);
        assert_eq!(std::fs::read(td.join("runs/table2/table2.json")).unwrap(), before);
    }
    // One cell alone is made in this process (here: found made): the same figures.
    let one = ["--config", "tiny.json", "-q", "study", "table2", "--heads", "fcos", "--seeds", "2", "--out", "t-one"];
    td.aod(&one).success();
    assert_eq!(json(&td, "t-one/table2.json")["cells"], json!([cells[0]]));

    // A seed that cannot be made (a file where its folder goes): the command fails once every
    // process has ended, and the table holds the cells made and names the other.
    let seed_dir = td.join("runs/tiny-centernet/seeds/seed-1");
    std::fs::remove_dir_all(&seed_dir).unwrap();
    std::fs::write(&seed_dir, "in the way").unwrap();
    td.aod(&again).fails_with(&["cell tiny-centernet seed 1 failed", "holds the cells made"]);
    let partial = json(&td, "runs/table2/table2.json");
    assert_eq!((&partial["cells"], &partial["missing"]), (&json!([cells[0]]), &json!(["tiny-centernet"])));
    let md = std::fs::read_to_string(td.join("runs/table2/table2.md")).unwrap();
    assert!(md.contains("Not made yet: tiny-centernet"), "{md}");
    // Its seed 0 is made: its figures so far, seed 1 not among them.
    let seed0 = json(&td, "runs/tiny-centernet/seeds/seed-0/seed.json");
    let progress = &partial["in_progress"];
    assert_eq!(progress.as_array().map(Vec::len), Some(1), "{partial}");
    assert_eq!(progress[0]["key"], "tiny-centernet");
    assert_eq!(progress[0]["seeds"].as_object().unwrap().keys().collect::<Vec<_>>(), ["0"]);
    for policy in ["original", "dccl", "bc", "dqn"] {
        assert_eq!(progress[0]["seeds"]["0"][policy], seed0["policies"][policy]["map"], "{policy}");
    }
    let seed_row = |l: &str| l.split('|').map(str::trim).take(3).eq(["", "tiny-centernet", "0"]);
    assert!(md.contains("Seeds made so far") && md.lines().any(seed_row), "{md}");
    // Its run is evaluated: its Table III row, which needs no seeds, is there.
    assert!(progress[0]["speed"][1]["dqn"].as_f64().is_some_and(|s| s > 0.0), "{progress}");
    assert!(md.contains("| CenterNet (seeds under way) |"), "{md}");
    // The table of what is made, making nothing (into another folder, as beside a running study).
    let only = ["--config", "tiny.json", "-q", "study", "table2", "--heads", "fcos,centernet", "--seeds", "2"];
    let out = td.aod(&[&only[..], &["--table-only", "--out", "t-only"]].concat()).success().to_string();
    assert!(out.contains("study table2: 1 cells (1 not made) x 2 seeds"), "{out}");
    assert_eq!(json(&td, "t-only/table2.json"), partial);
    // A study an older build made, its config file without a setting added since (with its
    // default), still counts as made.
    let study_cfg = td.join("runs/tiny/seeds/config.json");
    let kept = std::fs::read(&study_cfg).unwrap();
    let mut older = json(&td, "runs/tiny/seeds/config.json");
    older["detector"].as_object_mut().unwrap().remove("test_proposals").expect("the setting is written");
    std::fs::write(&study_cfg, serde_json::to_vec_pretty(&older).unwrap()).unwrap();
    td.aod(&[&only[..], &["--table-only", "--out", "t-older"]].concat()).success();
    assert_eq!(json(&td, "t-older/table2.json"), partial);
    std::fs::write(&study_cfg, kept).unwrap();
    assert!(!td.join("runs/tiny-centernet/seeds/seed-1/seed.json").exists());
    // Out of the way, the seed is made again, as it was.
    std::fs::remove_file(&seed_dir).unwrap();
    td.aod(&again).success();
    assert_eq!(std::fs::read(td.join("runs/table2/table2.json")).unwrap(), before);
    // `aod run --until` stops after a stage: here every stage up to the cache is current.
    let out = td.aod(&["--config", "tiny.json", "run", "--until", "cache"]).success().to_string();
    assert!(out.contains("run: 3 of 10 stages, up to cache (0 run, 3 up to date)"), "{out}");
    // A cell's report shows the table.
    td.aod(&["--config", "tiny.json", "-q", "report"]).success();
    let report = std::fs::read_to_string(td.join("runs/tiny/report/report.md")).unwrap();
    assert!(report.contains("Table II over datasets and detectors"), "{report}");
}
