//! `--resume` on the stages that keep no checkpoint to resume from is refused, not ignored.

use crate::util::TestDir;

const SMOKE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");

#[test]
fn resume_is_refused_for_the_rl_stages() {
    let td = TestDir::new();
    for stage in ["dqn", "dccl"] {
        td.aod(&["--config", SMOKE, "-q", "train", "--stage", stage, "--resume"]).fails_with(&[
            &format!("--resume applies to the detector, folds and bc stages: {stage} starts over each time"),
            "leave out --resume",
        ]);
    }
}
