//! `--resume` of behaviour cloning: a killed run resumed gives the log, the state and the
//! weights of an uninterrupted run, and a changed setting that matters is refused before
//! anything in the folder changes; a fresh start leaves no earlier checkpoint to resume.

use super::tests::toy;
use super::*;
use crate::train::checkpoint::test_support::{assert_unchanged, kill_after_checkpoint, log_without_seconds, snapshot};
use crate::training::tensor_digest;

#[test]
fn a_killed_run_resumed_matches_an_uninterrupted_one_and_a_changed_setting_is_refused() {
    let _rng = crate::backend::rng_lock();
    let (grid, table, samples) = toy();
    // 64 samples at batch 16: 4 steps per epoch.
    let train: Vec<BcSample> = samples.iter().cycle().take(64).copied().collect();
    let mut cfg = ExperimentConfig::default();
    cfg.bc.epochs = 3;
    let dir = tempfile::tempdir().unwrap();
    let files = |name: &str| PolicyFiles::new(&dir.path().join(name));
    let bc = |cfg: &ExperimentConfig, files: &PolicyFiles, resume, max_steps| {
        train_bc(cfg, &table, &grid, &train, &samples, files, resume, max_steps, true)
    };
    let whole = files("whole");
    bc(&cfg, &whole, false, None).unwrap();

    // "Killed" two steps into the second epoch: one checkpoint (epoch 1, step 4), six logged
    // steps, then a row cut short as a kill mid-write leaves it.
    let killed = files("killed");
    bc(&cfg, &killed, false, Some(6)).unwrap();
    assert_eq!(log_without_seconds(&killed).len(), 1 + 6);
    kill_after_checkpoint(&killed, b"1,7,0.5");

    // A setting that changes the result: refused, naming it, and nothing in the folder moves.
    let before = snapshot(&killed, &["config.json", "state.json", "train_log.csv", "metrics.json"]);
    let mut changed = cfg.clone();
    changed.bc.learning_rate = 2.0 * cfg.bc.learning_rate;
    let err = bc(&changed, &killed, true, None).unwrap_err().to_string();
    assert_eq!(
        err,
        format!(
            "cannot resume {}: bc.learning_rate was {} when the checkpoint was made and is {} now; start over \
             without --resume or restore the setting",
            killed.dir.display(),
            serde_json::json!(cfg.bc.learning_rate),
            serde_json::json!(changed.bc.learning_rate)
        )
    );
    let mut shorter = cfg.clone();
    shorter.bc.epochs = 2;
    shorter.seed = 9;
    let err = bc(&shorter, &killed, true, None).unwrap_err().to_string();
    assert!(
        err.contains(
            "bc.epochs was 3 when the checkpoint was made and is 2 now (it may grow, not shrink); seed was 0 when the \
             checkpoint was made and is 9 now; start over"
        ),
        "{err}"
    );
    assert_unchanged(&killed, &before);

    // A later stage's setting does not matter: resumed, the run ends as the uninterrupted one.
    let mut later = cfg.clone();
    later.dqn.learning_rate = 0.5;
    bc(&later, &killed, true, None).unwrap();
    assert_eq!(log_without_seconds(&killed), log_without_seconds(&whole), "the log holds one run's rows");
    assert_eq!(std::fs::read(killed.state()).unwrap(), std::fs::read(whole.state()).unwrap());
    assert_eq!(tensor_digest(&killed.weights()).unwrap(), tensor_digest(&whole.weights()).unwrap());

    // Training longer: a grown epoch count resumes from the finished run.
    let mut longer = cfg.clone();
    longer.bc.epochs = 4;
    let (_, report) = bc(&longer, &killed, true, None).unwrap();
    assert_eq!(report.epochs_trained, 4);
    assert_eq!(log_without_seconds(&killed).len(), 1 + 4 * 4);
}

#[test]
fn a_fresh_start_stopped_before_its_first_checkpoint_leaves_no_earlier_checkpoint_to_resume() {
    let _rng = crate::backend::rng_lock();
    let (grid, table, samples) = toy();
    let train: Vec<BcSample> = samples.iter().cycle().take(64).copied().collect();
    let mut cfg = ExperimentConfig::default();
    cfg.bc.epochs = 2;
    let dir = tempfile::tempdir().unwrap();
    let files = PolicyFiles::new(&dir.path().join("bc"));
    let bc = |cfg: &ExperimentConfig, files: &PolicyFiles, resume, max_steps| {
        let (_, r) = train_bc(cfg, &table, &grid, &train, &samples, files, resume, max_steps, true).unwrap();
        r.epochs.iter().map(|e| e.loss.to_bits()).collect::<Vec<_>>()
    };
    let earlier = bc(&cfg, &files, false, None);
    assert!(files.state().exists());
    // A new run from the beginning in the same folder (of another seed: what a changed
    // dataset gives, which the config check cannot see), stopped inside its first epoch.
    cfg.seed = 7;
    bc(&cfg, &files, false, Some(1));
    assert!(!files.state().exists(), "the earlier run's checkpoint marker is still there to resume");
    // Continued, it trains the new run from its start, not the earlier run's checkpoint.
    let continued = bc(&cfg, &files, true, None);
    let fresh = bc(&cfg, &PolicyFiles::new(&dir.path().join("fresh")), false, None);
    assert_eq!(continued, fresh);
    assert_ne!(continued, earlier);
}
