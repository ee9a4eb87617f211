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

fn p_original_map(r: &Value) -> Option<f64> {
    r["policies"]["original"]["map"].as_f64()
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
    assert!(out.contains("dqn: 400 updates (6400 environment steps, encoder frozen, reward eq5)"), "{out}");
    let dqn = results(td, "runs/smoke/policy-dqn/metrics.json");
    assert!((0.0..=1.0).contains(&dqn["best_validation_map"].as_f64().unwrap()));
    // The BC start (update 0) is a candidate: nothing trained on the val scenarios.
    let (best, start) = (dqn["best_validation_map"].as_f64().unwrap(), dqn["start_validation_map"].as_f64().unwrap());
    assert!(best >= start, "the best of the start and the evaluations: {best} < {start}");
    assert_eq!(dqn["validation_metric"], "mAP@0.5", "checkpoints are chosen by the protocol's figure");
    let log = std::fs::read_to_string(td.join("runs/smoke/policy-dqn/train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 4, "a header and a line every 100 updates");

    // DCCL: Double DQN end to end from a fresh network of five towers (the smoke config: 160
    // steps, 80 of them the warm-up), and the benefit matrix it learned from.
    let out = td.aod(&["--config", config, "-q", "train", "--stage", "dccl"]).success().to_string();
    assert!(out.contains("dccl: 160 steps (80 updates, "), "{out}");
    let dccl = results(td, "runs/smoke/policy-dccl/metrics.json");
    let best_step = dccl["best_step"].as_u64().unwrap();
    assert!(best_step == 0 || best_step > 80, "the fresh network or a checkpoint after the warm-up: {best_step}");
    let shares: f64 = dccl["warmup_action_shares"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).sum();
    assert!((shares - 1.0).abs() < 1e-9);
    let benefit = results(td, "runs/smoke/policy-dccl/benefit_matrix.json");
    let scenarios = benefit["scenarios"].as_object().unwrap();
    assert_eq!(scenarios.len(), 6, "every scenario of the smoke dataset, its 3 val ones too");
    let values: Vec<f64> = scenarios
        .values()
        .flat_map(|lon| lon.as_array().unwrap().iter())
        .flat_map(|lat| lat.as_array().unwrap().iter())
        .flat_map(|d| d.as_array().unwrap().iter())
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(values.len(), 6 * 120);
    assert!(values.iter().all(|v| (0.0..=1.0).contains(v)), "F lies in [0, 1]");

    let out = td
        .aod(&["--config", config, "eval", "--speed-episodes", "2", "--record", "runs/smoke/eval/episodes.mcap"])
        .success()
        .to_string();
    assert!(out.contains("deployed loop (dqn, 1 level, 1 thread)"), "{out}");
    assert!(out.contains("deployed loop (dccl, 5 levels, 1 thread)"), "{out}");
    assert!(out.contains("record: 2 episodes of dqn"), "{out}");
    let r = results(td, "runs/smoke/eval/results.json");
    assert_eq!(r["max_steps"], 10);
    assert_eq!(r["split"], "test");
    let order: Vec<&str> = r["order"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(
        order,
        ["original", "random", "best-fixed-view", "best-fixed-sequence", "greedy", "oracle", "dccl", "bc", "dqn"]
    );
    let speed: Vec<(&str, u64)> = r["speed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["policy"].as_str().unwrap(), s["levels"].as_u64().unwrap()))
        .collect();
    assert_eq!(speed, [("dccl", 5), ("bc", 1), ("dqn", 1)]);

    // The logged episodes: 2 per test scenario and policy, each step's image on disk.
    let log: aod::eval::episodes::EpisodeLog =
        serde_json::from_slice(&std::fs::read(td.join("runs/smoke/eval/episodes.json")).unwrap()).unwrap();
    assert_eq!(log.episodes.len(), 9 * 2);
    for e in &log.episodes {
        assert!(!e.steps.is_empty() && e.steps.len() <= 11);
        let trained = ["dccl", "bc", "dqn"].contains(&e.policy.as_str());
        for st in &e.steps {
            assert!(td.join("datasets/smoke").join(&st.image).exists(), "{}", st.image);
            assert_eq!(st.q_values.as_ref().map(Vec::len), trained.then_some(7), "{}", e.policy);
        }
    }
    // The MCAP file, read back: seven channels, one message per step on each (the generated
    // dataset gives the field of view, so the calibration too), every image decodes, and every
    // message matches the schema of its channel.
    let back = aod::record::read_summary(&td.join("runs/smoke/eval/episodes.mcap")).unwrap();
    let dqn_steps: u64 = log.episodes.iter().filter(|e| e.policy == "dqn").map(|e| e.steps.len() as u64).sum();
    assert_eq!(back.messages.len(), 7, "{:?}", back.messages);
    assert_eq!(crate::util::validate_mcap(&td.join("runs/smoke/eval/episodes.mcap")), 7 * dqn_steps);
    // The episodes logged are the largest gains first (`record.choose`): of a policy's two on
    // the test scenario, the first gains no less than the second.
    for pair in log.episodes.chunks(2) {
        let gain = |e: &aod::eval::episodes::LoggedEpisode| e.steps.last().unwrap().map - e.steps[0].map;
        assert_eq!(pair[0].scenario, pair[1].scenario);
        assert!(gain(&pair[0]) >= gain(&pair[1]), "{} on {}", pair[0].policy, pair[0].scenario);
    }
    assert!(log.hfov_deg == Some(48.0) && !log.scenes.is_empty() && log.scenes.values().all(|s| s.views.len() == 120));
    // An untrained policy's recording (no Q-values; the step-cap frames of `random`) is valid too.
    td.aod(&[
        "--config",
        config,
        "-q",
        "eval",
        "--policy",
        "random,oracle",
        "--record-policy",
        "random",
        "--record",
        "random.mcap",
        "--speed-episodes",
        "0",
        "--out",
        "eval-random",
        "--set",
        "dqn.max_steps=2",
    ])
    .success();
    assert!(crate::util::validate_mcap(&td.join("random.mcap")) > 0);
    assert!(back.messages.values().all(|&n| n == dqn_steps), "{:?}", back.messages);
    assert_eq!(back.schemas["/camera/image"], "foxglove.CompressedImage");
    assert_eq!(back.schemas["/tf"], "foxglove.FrameTransform");
    assert_eq!(back.images_decoded as u64, dqn_steps);

    // The report: the markdown names every policy and embeds figures that decode.
    let out = td.aod(&["--config", config, "-q", "report"]).success().to_string();
    assert!(out.contains("runs/smoke/report/report.md"), "{out}");
    let md = std::fs::read_to_string(td.join("runs/smoke/report/report.md")).unwrap();
    for name in ["original", "oracle", "dccl", "bc", "dqn", "figures/map_per_step.png", "figures/trajectories_dqn.png"]
    {
        assert!(md.contains(name), "report.md lacks {name}");
    }
    for f in std::fs::read_dir(td.join("runs/smoke/report/figures")).unwrap() {
        let img = image::open(f.unwrap().path()).unwrap();
        assert!(img.width() > 200 && img.height() > 100);
    }

    // The components ablation at the smoke budget in this process, then again: every row is kept.
    let out =
        td.aod(&["--config", config, "-q", "ablate", "--study", "components", "--jobs", "1"]).success().to_string();
    let out = crate::util::squeezed(&out);
    assert!(out.contains("ablate components: 5 rows (5 made, 0 kept)"), "{out}");
    for row in ["original", "+ shallow features (RL only)", "+ action prediction", "+ behaviour cloning"] {
        assert!(out.contains(&format!("| {row} |")), "{row} missing in {out}");
    }
    let t = results(td, "runs/smoke/ablate/components/table.json");
    let original = &t["rows"][0]["values"]["mAP"];
    assert_eq!(original.as_f64(), p_original_map(&r), "the original row is the detector's own mAP");
    let out = td.aod(&["--config", config, "-q", "ablate", "--study", "components"]).success().to_string();
    assert!(out.contains("5 rows (0 made, 5 kept)"), "{out}");
    assert_eq!(results(td, "runs/smoke/ablate/components/table.json"), t);
    // Side by side, each row in a process of its own on one thread (the two BC rows' shared
    // policy made first): the same table.
    let side = "runs/smoke/ablate/components-jobs";
    let out = td.aod(&["--config", config, "-q", "ablate", "--study", "components", "--jobs", "2", "--out", side]);
    assert!(out.success().to_string().contains("5 rows (5 made, 0 kept)"));
    assert_eq!(results(td, &format!("{side}/table.json")), t);
    assert!(td.join(side).join("rows/bc-finetune.log").exists());
    // Some rows only, side by side: they are made (the same figures), the others named as not
    // made yet (and never read).
    let some = "runs/smoke/ablate/components-some";
    let out = td.aod(&[
        "--config",
        config,
        "-q",
        "ablate",
        "--study",
        "components",
        "--rows",
        "original,prediction",
        "--jobs",
        "2",
        "--out",
        some,
    ]);
    let out = crate::util::squeezed(out.success());
    assert!(out.contains("2 rows (2 made, 0 kept, 3 not made yet)"), "{out}");
    assert!(out.contains("Not made yet: + shallow features (RL only), + behaviour cloning"), "{out}");
    let partial = results(td, &format!("{some}/table.json"));
    assert_eq!(partial["rows"], serde_json::json!([t["rows"][0], t["rows"][2]]));
    td.aod(&["--config", config, "-q", "ablate", "--study", "components", "--rows", "bc,nope", "--out", some])
        .fails_with(&["--rows nope: the components study has no such row (its rows: original, shallow"]);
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
    let (dqn, bc) = (p["dqn"]["map"].as_f64().unwrap(), p["bc"]["map"].as_f64().unwrap());
    assert!(dqn >= bc - 0.05, "a short DQN run should not make the BC policy worse beyond noise: {dqn} < {bc}");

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
    assert_eq!((other["split"].as_str(), other["episodes"].as_u64()), (Some("all"), Some(720)));
    assert!(td.join("runs/smoke/eval/cache-other/map_matrix.json").exists());

    td.aod(&["--config", config, "eval", "--policy", "original,nope"]).fails_with(&["unknown policy `nope`"]);
}
