//! `--set` on the command line and `aod config show`.

use crate::util::TestDir;

#[test]
fn config_show_prints_the_effective_config_after_set_and_seed() {
    let td = TestDir::new();
    td.write("exp.json", r#"{"name": "t", "dqn": {"updates": 900}}"#);
    let run = td.aod(&["--config", "exp.json", "--set", "dqn.updates=700", "--set", "bc.epochs=2", "config", "show"]);
    let shown: serde_json::Value = serde_json::from_str(run.success()).unwrap();
    assert_eq!((shown["dqn"]["updates"].as_u64(), shown["bc"]["epochs"].as_u64()), (Some(700), Some(2)));
    assert_eq!(shown["name"], "t");
    // Every setting is spelt, those the file leaves out at their defaults.
    assert!(shown["dccl"]["steps"].is_u64() && shown["policy"]["camera_longitude"] == true);
    // `--seed` after `--set`: another seed, another run folder.
    let seeded: serde_json::Value =
        serde_json::from_str(td.aod(&["-c", "exp.json", "--seed", "3", "config", "show"]).success()).unwrap();
    assert_eq!((seeded["seed"].as_u64(), seeded["name"].as_str()), (Some(3), Some("t-seed3")));
    // Saved, it loads as it is; the file is not replaced without --force.
    td.aod(&[
        "-c",
        "exp.json",
        "--set",
        "dqn.updates=700",
        "--set",
        "bc.epochs=2",
        "config",
        "show",
        "--out",
        "eff.json",
    ])
    .success();
    let again: serde_json::Value =
        serde_json::from_str(td.aod(&["-c", "eff.json", "config", "show"]).success()).unwrap();
    assert_eq!(again, shown);
    td.aod(&["-c", "exp.json", "config", "show", "--out", "eff.json"]).fails_with(&["eff.json"]);
}

#[test]
fn a_bad_set_names_the_key_and_nothing_runs() {
    let td = TestDir::new();
    td.write("exp.json", r#"{"name": "t"}"#);
    td.aod(&["-c", "exp.json", "--set", "dqn.updatez=5", "config", "show"]).fails_with(&[
        "exp.json",
        "--set dqn.updatez=5",
        "unknown key `updatez` in `dqn`",
    ]);
    td.aod(&["-c", "exp.json", "--set", "dqn.updates=-1", "config", "show"]).fails_with(&["at `dqn.updates`"]);
    // On a stage too: the error comes before any work.
    td.aod(&["-c", "exp.json", "--set", "bc.batch_size=0", "dataset", "generate"]).fails_with(&["bc.batch_size"]);
    assert!(!td.join("datasets").exists() && !td.join("runs").exists());
}
