//! `--resume` on a stage that keeps no checkpoint to resume from (DQN) is refused, not ignored.

use crate::util::TestDir;

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");

#[test]
fn resume_is_refused_for_dqn() {
    let td = TestDir::new();
    td.aod(&["--config", SMOKE, "-q", "train", "--stage", "dqn", "--resume"]).fails_with(&[
        "--resume applies to the detector, folds, bc and dccl stages: dqn starts over each time",
        "leave out --resume",
    ]);
}
