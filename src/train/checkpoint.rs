//! What an RL loop saves beside its weights so that a killed run continues exactly as an
//! uninterrupted one would: the generator of its random draws, its replay buffer, and numbers
//! kept bit for bit.
//!
//! - The loops draw from [`LoopRng`], ChaCha12: the algorithm behind `rand`'s `StdRng`, seeded
//!   the same way, so it gives the same draws (a unit test holds it to that), and unlike
//!   `StdRng` its state (seed, stream, word position) can be read and set.
//! - The replay buffer is written as compact JSON, rewards as their bits.
//! - Floats in a state file go through [`f64_bits`] / [`f32_bits`]: JSON's decimal text reads
//!   back to the nearest float only on a best-effort parser, and a resumed run must see the
//!   very bits it saved.

use super::replay::ReplayBuffer;
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::path::Path;

/// The random generator of the RL loops.
pub type LoopRng = rand::rngs::ChaCha12Rng;

/// `rng`'s whole state as bytes (its seed, stream and position in the stream).
pub fn rng_state(rng: &LoopRng) -> Vec<u8> {
    rng.serialize_state().to_vec()
}

/// The generator `bytes` ([`rng_state`]) describe; the error names `file`.
pub fn rng_from_state(bytes: &[u8], file: &Path) -> Result<LoopRng> {
    let Ok(state) = <[u8; 49]>::try_from(bytes) else {
        bail!("{}: `rng` holds {} bytes, expected the 49 of a ChaCha12 state", file.display(), bytes.len());
    };
    Ok(LoopRng::deserialize_state(&state))
}

/// Writes `replay` to `path` (compact JSON, under a temporary name then renamed).
pub fn save_replay(replay: &ReplayBuffer, path: &Path) -> Result<()> {
    let bytes = serde_json::to_vec(replay).context("serialising the replay buffer")?;
    crate::fsutil::write_atomic(path, &bytes)
}

/// The replay buffer saved at `path`, which must hold `capacity` transitions at most (the
/// config's), or the error says which.
pub fn load_replay(path: &Path, capacity: usize) -> Result<ReplayBuffer> {
    let replay: ReplayBuffer = crate::fsutil::read_json_file(path)?;
    replay.check(capacity).with_context(|| format!("{} is not this run's replay buffer", path.display()))?;
    Ok(replay)
}

/// How an RL loop (DQN, DCCL) starts, stops and is checked: the stage's flags and what it reads.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopOptions {
    /// Continue from the checkpoint in the run's folder, if there is one (its config checked
    /// against the loop's resume rules, what it was trained from against `made_from`).
    pub resume: bool,
    /// Stop after this many of the loop's steps (DQN's updates, DCCL's environment steps). The
    /// schedules stay those of the config's whole run, so a stopped run is the start of the
    /// whole one, and `resume` continues it.
    pub stop_after: Option<usize>,
    /// What the run trains from, each input's identity (the cache, the held-out environment,
    /// a starting policy's weights), kept in the checkpoint; empty for none.
    pub made_from: BTreeMap<String, String>,
    /// Write a checkpoint at every evaluation: the stages do; an ablation row, which is never
    /// resumed, does not (a default DQN's replay buffer alone is about 26 MB).
    pub checkpoints: bool,
}

/// Refuses to resume from the checkpoint `state` when what it was trained from (`saved`: each
/// input's identity, as [`crate::provenance`] records them) is not what the run reads now
/// (`now`): the config can be unchanged while the cache or the starting policy was made again.
pub fn check_made_from(state: &Path, saved: &BTreeMap<String, String>, now: &BTreeMap<String, String>) -> Result<()> {
    let keys: std::collections::BTreeSet<&String> = saved.keys().chain(now.keys()).collect();
    let show = |v: Option<&String>| v.map_or_else(|| "none".to_string(), |v| v.clone());
    if let Some(k) = keys.into_iter().find(|k| saved.get(*k) != now.get(*k)) {
        bail!(
            "cannot resume {}: its checkpoint was trained from {k} {} and the run reads {k} {} now; start over \
             without --resume",
            state.parent().unwrap_or(state).display(),
            show(saved.get(k)),
            show(now.get(k))
        );
    }
    Ok(())
}

/// Serde for a list of `f64` kept as their bits (JSON integers), exact through any parser.
pub mod f64_vec_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the bits of every value.
    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|x| x.to_bits()))
    }

    /// Reads the bits back.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Vec::<u64>::deserialize(d).map(|v| v.into_iter().map(f64::from_bits).collect())
    }
}

/// Serde for an `f64` kept as its bits (a JSON integer), exact through any parser.
pub mod f64_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `v`'s bits.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(v.to_bits())
    }

    /// Reads the bits back.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        u64::deserialize(d).map(f64::from_bits)
    }
}

/// Serde for an `f32` kept as its bits (a JSON integer), exact through any parser.
pub mod f32_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `v`'s bits.
    pub fn serialize<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u32(v.to_bits())
    }

    /// Reads the bits back.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        u32::deserialize(d).map(f32::from_bits)
    }
}

/// What the resume tests of the training loops (BC, DQN, DCCL) share.
#[cfg(test)]
pub(crate) mod test_support {
    use crate::artifacts::PolicyFiles;

    /// The log without its timing column (the last one).
    pub fn log_without_seconds(files: &PolicyFiles) -> Vec<String> {
        let text = std::fs::read_to_string(files.log()).unwrap();
        text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
    }

    /// What a kill after the last checkpoint leaves in `files`: `tail` (rows logged after it,
    /// the last one cut short) appended to the log, and a finished marker that must not count.
    pub fn kill_after_checkpoint(files: &PolicyFiles, tail: &[u8]) {
        let mut log = std::fs::OpenOptions::new().append(true).open(files.log()).unwrap();
        std::io::Write::write_all(&mut log, tail).unwrap();
        std::fs::write(files.metrics(), "{}").unwrap();
    }

    /// The bytes of the files `names` of `files`' folder, for [`assert_unchanged`].
    pub fn snapshot(files: &PolicyFiles, names: &[&str]) -> Vec<(String, Vec<u8>)> {
        names.iter().map(|f| (f.to_string(), std::fs::read(files.dir.join(f)).unwrap())).collect()
    }

    /// Every file of `before` still holds what it held (a refused resume moves nothing).
    pub fn assert_unchanged(files: &PolicyFiles, before: &[(String, Vec<u8>)]) {
        for (f, bytes) in before {
            assert_eq!(&std::fs::read(files.dir.join(f)).unwrap(), bytes, "{f} changed by a refused resume");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Action, CameraState};
    use crate::policy::input::Observation;
    use crate::train::replay::Transition;
    use rand::rngs::StdRng;
    use rand::{Rng, RngExt, SeedableRng};

    #[test]
    fn the_loop_rng_draws_what_std_rng_draws_and_continues_from_its_saved_state() {
        // The loops drew from StdRng before they could be resumed: the same seed must give the
        // same draws, or every DCCL and DQN figure would move.
        let (mut std, mut ours) = (StdRng::seed_from_u64(77), LoopRng::seed_from_u64(77));
        for i in 0..2000u64 {
            match i % 3 {
                0 => assert_eq!(std.next_u64(), ours.next_u64()),
                1 => {
                    assert_eq!(std.random_range(0..(i as usize % 13 + 1)), ours.random_range(0..(i as usize % 13 + 1)))
                }
                _ => assert_eq!(std.random_bool(0.3), ours.random_bool(0.3)),
            }
        }
        // Saved mid-block (an odd number of 32-bit words drawn) and restored: the same stream.
        ours.next_u32();
        let saved = rng_state(&ours);
        let ahead: Vec<u64> = (0..50).map(|_| ours.next_u64()).collect();
        let mut back = rng_from_state(&saved, Path::new("state.json")).unwrap();
        assert_eq!((0..50).map(|_| back.next_u64()).collect::<Vec<_>>(), ahead);
        let err = rng_from_state(&saved[..10], Path::new("state.json")).unwrap_err().to_string();
        assert!(err.contains("state.json") && err.contains("10 bytes"), "{err}");
    }

    #[test]
    fn a_saved_replay_buffer_reads_back_bit_for_bit_and_refuses_another_capacity() {
        let mut replay = ReplayBuffer::new(3);
        for r in 0..5 {
            let obs = Observation {
                record: r,
                state: CameraState::new(r, 1, 2),
                history: [None, Some(Action::Left), Some(Action::Stop)],
            };
            let reward = 0.1f32 + r as f32 / 3.0;
            replay.push(Transition { obs, action: Action::Up, reward, next: obs, done: r % 2 == 0 });
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.json");
        save_replay(&replay, &path).unwrap();
        let back = load_replay(&path, 3).unwrap();
        assert_eq!(back, replay);
        let mut rng = LoopRng::seed_from_u64(1);
        let mut rng2 = LoopRng::seed_from_u64(1);
        assert_eq!(back.sample(10, &mut rng), replay.sample(10, &mut rng2));
        let err = format!("{:#}", load_replay(&path, 4).unwrap_err());
        assert!(err.contains("replay.json") && err.contains("capacity"), "{err}");
    }

    #[test]
    fn floats_kept_as_bits_survive_json_exactly() {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct S {
            #[serde(with = "f64_bits")]
            a: f64,
            #[serde(with = "f32_bits")]
            b: f32,
            #[serde(with = "f64_vec_bits")]
            c: Vec<f64>,
        }
        let s = S { a: 0.1 + 0.2 + 1e-17, b: 1.0 / 3.0, c: vec![1.0 / 7.0, f64::MIN_POSITIVE / 3.0, -0.0] };
        let back: S = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!((back.a.to_bits(), back.b.to_bits()), (s.a.to_bits(), s.b.to_bits()));
        assert_eq!(
            back.c.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            s.c.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_checkpoint_made_from_other_inputs_is_refused_naming_the_input() {
        let map = |pairs: &[(&str, &str)]| -> BTreeMap<String, String> {
            pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
        };
        let state = Path::new("runs/x/policy-dqn/state.json");
        let saved = map(&[("cache", "c1"), ("start", "s1")]);
        check_made_from(state, &saved, &saved.clone()).unwrap();
        let err = check_made_from(state, &saved, &map(&[("cache", "c1"), ("start", "s2")])).unwrap_err().to_string();
        assert!(err.contains("runs/x/policy-dqn") && err.contains("start s1") && err.contains("start s2"), "{err}");
        let err = check_made_from(state, &saved, &map(&[("cache", "c1")])).unwrap_err().to_string();
        assert!(err.contains("start s1") && err.contains("start none"), "{err}");
    }
}
