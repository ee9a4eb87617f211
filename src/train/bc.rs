//! Behaviour cloning (Section III-D, Eqs. 1 to 3) on the A-star experts of the training
//! scenarios: every step of every expert path is a sample (F_t, D_t, C_t, HA_t) with the
//! expert's action, and (F_t, F_{t+1}) with the same action for the action predictor.
//! L1 = L_BC + L_P, both cross-entropies; invalid moves are masked out of the policy's
//! logits, in training as at selection.
//!
//! The loop reads top to bottom: shuffle (seeded per epoch, so `--resume` repeats the
//! batches), encode F_t and F_{t+1} in one pass, the two losses, Adam step; after each epoch the
//! expert-action accuracy on the test scenarios' experts, a checkpoint and a log line.

use super::{actions_one_hot, cross_entropy};
use crate::config::{BcConfig, ExperimentConfig};
use crate::grid::{Action, ViewGrid};
use crate::planning::ExpertPath;
use crate::policy::encoder::cat_batches;
use crate::policy::input::{
    FeatureTable, Observation, batch_input, batch_input_mirrored, mask_tensor, mask_tensor_mirrored, mirror_action,
};
use crate::policy::net::{HISTORY, Policy};
use crate::seeds::{BC, BC_MIRROR, mix_seed};
use crate::training::{
    Cell, MetricsLog, ResumeRules, check_finite, clear_checkpoint_marker, clear_finished_marker, load_module,
    load_optimizer, save_module_atomic, save_optimizer_atomic,
};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// One behaviour-cloning sample: an expert step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BcSample {
    /// The observation at t.
    pub obs: Observation,
    /// The cache record of the image at t + 1 (the same as at t for `stop`).
    pub next_record: usize,
    /// The expert's action at t.
    pub action: Action,
}

/// The samples of every path in `paths` whose split is `split`. `record_of` gives a
/// scenario's position in the cache; paths of scenarios not in the cache are an error.
pub fn expert_samples(
    paths: &[ExpertPath],
    split: &str,
    grid: &ViewGrid,
    scenario_pos: &dyn Fn(&str) -> Option<usize>,
) -> Result<Vec<BcSample>> {
    let mut out = Vec::new();
    for p in paths.iter().filter(|p| p.split == split) {
        let Some(k) = scenario_pos(&p.scenario) else {
            bail!(
                "experts.json: scenario {} is not in the feature cache (rebuild the experts with `aod astar-experts`)",
                p.scenario
            );
        };
        if p.actions.len() != p.states.len() || p.actions.last() != Some(&Action::Stop) {
            bail!(
                "experts.json: the path of {} from {:?} does not have one action per state ending with stop",
                p.scenario,
                p.start.0
            );
        }
        let record = |t: usize| -> Result<usize> {
            let s = p.states[t].0;
            let i = grid
                .index_of(s)
                .with_context(|| format!("experts.json: state {s} of {} is off the grid", p.scenario))?;
            Ok(k * grid.len() + i)
        };
        let mut history = [None; HISTORY];
        for (t, &action) in p.actions.iter().enumerate() {
            let state = p.states[t].0;
            let next_record = if t + 1 < p.states.len() { record(t + 1)? } else { record(t)? };
            if action != Action::Stop
                && grid.step(state, action).map(|n| grid.index_of(n)) != Some(grid.index_of(p.states[t + 1].0))
            {
                bail!(
                    "experts.json: in the path of {} from {:?}, {action:?} does not lead from step {t} to the next",
                    p.scenario,
                    p.start
                );
            }
            out.push(BcSample { obs: Observation { record: record(t)?, state, history }, next_record, action });
            history = crate::policy::input::push_history(&history, action);
        }
    }
    Ok(out)
}

pub use crate::artifacts::PolicyFiles;

pub use crate::policy::load_policy;

/// Progress saved with every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcState {
    /// Epochs finished.
    pub epochs_done: usize,
    /// Optimizer steps taken.
    pub steps: usize,
    /// Per finished epoch: (train loss, train accuracy, test accuracy).
    pub epochs: Vec<BcEpoch>,
}

/// One epoch's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BcEpoch {
    /// Mean L1 over the epoch's batches.
    pub loss: f64,
    /// Mean L_BC.
    pub bc_loss: f64,
    /// Mean L_P.
    pub prediction_loss: f64,
    /// Share of training samples whose masked argmax was the expert's action (during the epoch).
    pub train_accuracy: f64,
    /// The same on the test scenarios' experts, after the epoch (eval mode).
    pub test_accuracy: f64,
    /// The action predictor's accuracy on the test experts.
    pub test_prediction_accuracy: f64,
}

/// Index of the highest value in each row of `[b, n_actions]` values.
fn row_argmax(values: Tensor<2>) -> Vec<usize> {
    let n = values.dims()[1];
    let v: Vec<f32> = values.into_data().try_to_vec::<f32>().expect("float values");
    v.chunks(n)
        .map(|r| (0..r.len()).max_by(|&i, &j| r[i].total_cmp(&r[j]).then(j.cmp(&i))).expect("a value per action"))
        .collect()
}

/// Expert-action accuracy of `policy` (eval mode) on `samples`, and its action predictor's.
pub fn bc_accuracy(
    policy: &Policy,
    table: &FeatureTable,
    grid: &ViewGrid,
    samples: &[BcSample],
    device: &Device,
) -> (f64, f64) {
    let (mut hits, mut pred_hits) = (0usize, 0usize);
    for chunk in samples.chunks(64) {
        let obs: Vec<Observation> = chunk.iter().map(|s| s.obs).collect();
        let input = batch_input(table, grid, &obs, device);
        let enc = policy.encode(input.features.clone());
        let next: Vec<usize> = chunk.iter().map(|s| s.next_record).collect();
        let enc_next = policy.encode(table.features_tensor(&next, device));
        let logits = policy.head(enc.clone(), &input) + mask_tensor(grid, &obs, device);
        for (s, a) in chunk.iter().zip(row_argmax(logits)) {
            hits += usize::from(a == s.action.index());
        }
        for (s, a) in chunk.iter().zip(row_argmax(policy.predict_action(enc, enc_next))) {
            pred_hits += usize::from(a == s.action.index());
        }
    }
    let n = samples.len().max(1) as f64;
    (hits as f64 / n, pred_hits as f64 / n)
}

/// The optimizer of behaviour cloning: Adam, `bc.weight_decay` as L2 on the gradient.
pub fn bc_optimizer(b: &BcConfig) -> ModuleOptimizer {
    AdamConfig::new().with_weight_decay(Some(WeightDecayConfig::new(b.weight_decay as f32))).init()
}

/// What one behaviour-cloning step reports.
#[derive(Debug, Clone)]
pub struct BcStep {
    /// L1, L_BC and L_P of the batch, before the step.
    pub parts: [f32; 3],
    /// The masked logits of the batch (plain device), for the training accuracy.
    pub logits: Tensor<2>,
}

/// The expert's action of `s`, as the mirrored world's expert takes it when `mirrored`.
fn target_action(s: &BcSample, mirrored: bool) -> Action {
    if mirrored { mirror_action(s.action) } else { s.action }
}

/// One step of behaviour cloning on `samples` (the training loop's, and the bench's): F_t and
/// F_{t+1} through the encoder in one pass, L1 = L_BC + L_P (Eqs. 1 to 3) with the invalid moves
/// masked out of the logits, backward, one Adam step at `lr`. The samples where `mirror` is
/// true (an empty `mirror`: none) are those of the world mirrored left to right
/// (`bc.hflip_probability`). `policy` is on the autodiff `device`.
#[allow(clippy::too_many_arguments)]
pub fn bc_step(
    policy: Policy,
    optim: &mut ModuleOptimizer,
    lr: f64,
    table: &FeatureTable,
    grid: &ViewGrid,
    samples: &[&BcSample],
    mirror: &[bool],
    device: &Device,
) -> (Policy, BcStep) {
    let obs: Vec<Observation> = samples.iter().map(|s| s.obs).collect();
    let nb = samples.len();
    let input = batch_input_mirrored(table, grid, &obs, mirror, device);
    let next: Vec<usize> = samples.iter().map(|s| s.next_record).collect();
    let both = cat_batches(input.features.clone(), table.features_tensor_mirrored(&next, mirror, device));
    let enc = policy.encode(both); // [2b, 256 L]
    let enc_now = enc.clone().narrow(0, 0, nb);
    let enc_next = enc.narrow(0, nb, nb);
    let logits = policy.head(enc_now.clone(), &input) + mask_tensor_mirrored(grid, &obs, mirror, device);
    let flipped = |i: usize| mirror.get(i).copied().unwrap_or(false);
    let targets = actions_one_hot(
        samples.iter().enumerate().map(|(i, s)| target_action(s, flipped(i))),
        grid.n_actions(),
        device,
    );
    let l_bc = cross_entropy(logits.clone(), targets.clone());
    let l_p = cross_entropy(policy.predict_action(enc_now, enc_next), targets);
    let loss = l_bc.clone() + l_p.clone();
    let parts: [f32; 3] = [loss.clone().into_scalar(), l_bc.into_scalar(), l_p.into_scalar()];
    let grads = GradientsParams::from_grads(loss.backward(), &policy);
    let policy = optim.step(lr, policy, grads);
    (policy, BcStep { parts, logits: logits.inner() })
}

/// What training reports at the end.
#[derive(Debug, Clone, Serialize)]
pub struct BcReport {
    /// Epochs done in total.
    pub epochs_trained: usize,
    /// Training samples (expert steps of the training scenarios).
    pub n_train_samples: usize,
    /// Test samples (expert steps of the test scenarios).
    pub n_test_samples: usize,
    /// Wall time of this call in seconds.
    pub seconds: f64,
    /// Samples per second of training.
    pub samples_per_s: f64,
    /// Every finished epoch's figures.
    pub epochs: Vec<BcEpoch>,
}

/// What a resumed behaviour-cloning run's config may change ([`ExperimentConfig::check_resume`]):
/// the later stages' sections and where the run folder is. Everything upstream (dataset,
/// detector, cache, folds, environment) stays compared: it made the features and the experts
/// the checkpoint learnt from. `bc.epochs` may grow to train longer: the learning rate is
/// constant and each epoch's shuffle is seeded by its number, so the resumed run equals an
/// uninterrupted one with the new count.
pub const BC_RESUME: ResumeRules =
    ResumeRules { free: &["name", "runs_dir", "dqn", "dccl", "ablate"], may_grow: &["bc.epochs"] };

/// Trains the policy by behaviour cloning; returns it (plain device) and the report.
#[allow(clippy::too_many_arguments)]
pub fn train_bc(
    cfg: &ExperimentConfig,
    table: &FeatureTable,
    grid: &ViewGrid,
    train: &[BcSample],
    test: &[BcSample],
    files: &PolicyFiles,
    resume: bool,
    max_steps: Option<usize>,
    quiet: bool,
) -> Result<(Policy, BcReport)> {
    let b = &cfg.bc;
    if train.is_empty() {
        bail!("no expert steps in the training split: nothing to clone");
    }
    let resume = resume && files.state().exists();
    if resume {
        // Checked before anything is written: a refused resume leaves the folder as it was.
        cfg.check_resume(&files.dir, &BC_RESUME)?;
    }
    clear_finished_marker(&files.metrics())?; // a killed run must not look finished
    if !resume {
        clear_checkpoint_marker(&files.state())?; // nor leave an earlier run's checkpoint to resume
    }
    std::fs::create_dir_all(&files.dir).with_context(|| format!("creating {}", files.dir.display()))?;
    let device = crate::backend::training_device(cfg.detector.backend, mix_seed(&[cfg.seed, BC]));
    let plain = crate::backend::device(cfg.detector.backend, cfg.seed);
    let mut policy = Policy::for_grid(&table.level_channels(), table.box_values, grid, &device);
    let mut optim = bc_optimizer(b);
    let mut state = BcState { epochs_done: 0, steps: 0, epochs: Vec::new() };
    let log_header = ["epoch", "step", "loss", "bc_loss", "prediction_loss", "accuracy", "seconds"];
    let mut log = if resume {
        state = crate::fsutil::read_json_file(&files.state())?;
        policy = load_module(policy, &files.weights())?;
        optim = load_optimizer(optim, &files.optimizer())?;
        // Rows a killed run logged after this checkpoint are dropped.
        MetricsLog::resume(&files.log(), &log_header, "step", state.steps)?
    } else {
        MetricsLog::create(&files.log(), &log_header, "step")?
    };
    crate::fsutil::write_json_atomic(&files.config(), cfg)?;

    let per_epoch = b.epoch_samples.map_or(train.len(), |n| n.min(train.len()));
    let steps_per_epoch = per_epoch.div_ceil(b.batch_size);
    let total = (b.epochs.saturating_sub(state.epochs_done) * steps_per_epoch).min(max_steps.unwrap_or(usize::MAX));
    let pb = crate::progress::bar(total as u64, "bc", quiet);
    let start = std::time::Instant::now();
    let (mut taken, mut seen) = (0usize, 0usize);
    'epochs: for epoch in state.epochs_done..b.epochs {
        let mut rng = StdRng::seed_from_u64(mix_seed(&[cfg.seed, BC, epoch as u64]));
        let mut order: Vec<usize> = (0..train.len()).collect();
        order.shuffle(&mut rng);
        order.truncate(per_epoch);
        // The mirror draws: a stream of their own, so that the shuffle is the same with and without.
        let mut flips = StdRng::seed_from_u64(mix_seed(&[cfg.seed, BC, epoch as u64, BC_MIRROR]));
        let p_flip = b.hflip_probability.clamp(0.0, 1.0);
        let (mut sums, mut hits, mut count, mut n) = ([0.0f64; 3], 0usize, 0usize, 0usize);
        for batch in order.chunks(b.batch_size) {
            if taken >= total {
                break 'epochs;
            }
            let samples: Vec<&BcSample> = batch.iter().map(|&i| &train[i]).collect();
            let nb = samples.len();
            let mirror: Vec<bool> = if b.hflip_probability > 0.0 {
                samples.iter().map(|_| flips.random_bool(p_flip)).collect()
            } else {
                vec![]
            };
            let (next_policy, BcStep { parts, logits }) =
                bc_step(policy, &mut optim, b.learning_rate, table, grid, &samples, &mirror, &device);
            check_finite(parts[0], |loss| {
                format!(
                    "the BC loss became {loss} at epoch {epoch}; the last good checkpoint (after {} epochs) is kept in {}",
                    state.epochs_done,
                    files.dir.display()
                )
            })?;
            policy = next_policy;
            for (i, (s, a)) in samples.iter().zip(row_argmax(logits)).enumerate() {
                hits += usize::from(a == target_action(s, mirror.get(i).copied().unwrap_or(false)).index());
            }
            for (sum, p) in sums.iter_mut().zip(parts) {
                *sum += p as f64;
            }
            count += 1;
            n += nb;
            taken += 1;
            seen += nb;
            let step = state.steps + count;
            let (accuracy, seconds) =
                (Cell::fixed(hits as f64 / n as f64, 4), Cell::fixed(start.elapsed().as_secs_f64(), 1));
            log.row(&[
                epoch.into(),
                step.into(),
                parts[0].into(),
                parts[1].into(),
                parts[2].into(),
                accuracy,
                seconds,
            ])?;
            pb.set_message(format!("loss {:.3} acc {:.2}", sums[0] / count as f64, hits as f64 / n as f64));
            pb.inc(1);
        }
        let eval = policy.valid();
        let (test_accuracy, test_prediction_accuracy) = bc_accuracy(&eval, table, grid, test, &plain);
        let c = count.max(1) as f64;
        let figures = BcEpoch {
            loss: sums[0] / c,
            bc_loss: sums[1] / c,
            prediction_loss: sums[2] / c,
            train_accuracy: hits as f64 / n.max(1) as f64,
            test_accuracy,
            test_prediction_accuracy,
        };
        // Checkpoint: weights, optimizer, then the state that says they are complete.
        save_module_atomic(policy.clone(), &files.weights())?;
        save_optimizer_atomic(&optim, &files.optimizer())?;
        state.epochs_done = epoch + 1;
        state.steps += count;
        state.epochs.push(figures);
        crate::fsutil::write_json_atomic(&files.state(), &state)?;
        let line = format!(
            "epoch {}/{}: loss {:.4} (bc {:.4}, prediction {:.4}), accuracy train {:.3} test {:.3}, predictor test {:.3}",
            epoch + 1,
            b.epochs,
            figures.loss,
            figures.bc_loss,
            figures.prediction_loss,
            figures.train_accuracy,
            figures.test_accuracy,
            figures.test_prediction_accuracy
        );
        crate::progress::say(&pb, quiet, line);
    }
    pb.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let report = BcReport {
        epochs_trained: state.epochs_done,
        n_train_samples: train.len(),
        n_test_samples: test.len(),
        seconds,
        samples_per_s: seen as f64 / seconds.max(1e-9),
        epochs: state.epochs.clone(),
    };
    Ok((policy.valid(), report))
}

#[cfg(test)]
mod resume_tests;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::CameraState;
    use crate::planning::ExpertPath;

    /// A 1 x 2 x 2 grid (no wrap) whose 4 records each show their state's best move as a
    /// constant feature value, and expert samples from every state.
    pub(super) fn toy() -> (ViewGrid, FeatureTable, Vec<BcSample>) {
        let grid = ViewGrid {
            longitudes_deg: vec![0.0],
            wrap_longitude: false,
            latitudes_deg: vec![30.0, 60.0],
            distances_m: vec![40.0, 80.0],
            nadir: false,
            brightness: Vec::new(),
        };
        // Endpoints: the three best, (0,1,0), (0,1,1), (0,0,0); only (0,0,1) moves: up to (0,1,1),
        // the better of its two nearest endpoints.
        let m = [0.1, 0.0, 0.9, 0.2];
        let flat = std::collections::BTreeMap::from([("s".to_string(), m.to_vec())]);
        let mut matrix = crate::matrix::MapMatrix::from_flat(grid.clone(), flat);
        matrix.split = Some(crate::dataset::coco::SplitFile { train: vec!["s".into()], val: vec![], test: vec![] });
        let paths: Vec<ExpertPath> = crate::planning::plan_all(&matrix).unwrap();
        let samples = expert_samples(&paths, "train", &grid, &|n| (n == "s").then_some(0)).unwrap();
        // 4 x 4 maps: the encoder's cost grows with the map, and what these tests check does not need more.
        let (c, h, w) = (2, 4, 4);
        let mut features = Vec::new();
        for s in grid.states() {
            let code = grid.index_of(s).unwrap() as f32;
            features.extend((0..c * h * w).map(|i| if i < h * w { code } else { -code }));
        }
        let table = FeatureTable::from_parts((c, h, w), 100, features, vec![0.0; 400]);
        (grid, table, samples)
    }

    #[test]
    fn expert_samples_follow_the_paths() {
        let (grid, _, samples) = toy();
        // Paths: [stop] from the three endpoints, [up, stop] from (0,0,1).
        assert_eq!(samples.len(), 5);
        assert_eq!(samples.iter().filter(|s| s.action == Action::Stop).count(), 4);
        for s in &samples {
            let next = grid.state_at(s.next_record).unwrap();
            assert_eq!(grid.step(s.obs.state, s.action), Some(next));
        }
        let first = samples.iter().find(|s| s.obs.state == CameraState::new(0, 0, 1)).unwrap();
        assert_eq!((first.action, first.obs.history), (Action::Up, [None; 3]));
        let after = samples.iter().find(|s| s.obs.history == [None, None, Some(Action::Up)]).unwrap();
        assert_eq!((after.obs.state, after.action), (CameraState::new(0, 1, 1), Action::Stop));
    }

    #[test]
    fn mirrored_samples_teach_the_other_way_round() {
        let _rng = crate::backend::rng_lock();
        // Three longitudes on a full circle; every record's F_t is the same along its width (so
        // mirroring leaves F_t as it is) and every expert goes left: mirrored, the expert goes
        // right, so a policy trained only on mirrored samples learns right.
        let grid = ViewGrid {
            longitudes_deg: vec![0.0, 120.0, 240.0],
            wrap_longitude: true,
            latitudes_deg: vec![30.0],
            distances_m: vec![40.0],
            nadir: false,
            brightness: Vec::new(),
        };
        let (c, h, w) = (2, 8, 8);
        let features: Vec<f32> =
            (0..3).flat_map(|r| (0..c * h * w).map(move |i| (r * 2 + i / (h * w)) as f32)).collect();
        let table = FeatureTable::from_parts((c, h, w), 100, features, vec![0.0; 300]);
        let samples: Vec<BcSample> = grid
            .states()
            .map(|s| {
                let next = grid.step(s, Action::Left).unwrap();
                let record = grid.index_of(s).unwrap();
                let obs = Observation { record, state: s, history: [None; HISTORY] };
                BcSample { obs, next_record: grid.index_of(next).unwrap(), action: Action::Left }
            })
            .collect();
        let train: Vec<BcSample> = samples.iter().cycle().take(48).copied().collect();
        let mut cfg = ExperimentConfig::default();
        cfg.bc.epochs = 6;
        let accuracy = |p: f64| {
            let mut cfg = cfg.clone();
            cfg.bc.hflip_probability = p;
            let dir = tempfile::tempdir().unwrap();
            let files = PolicyFiles::new(&dir.path().join("bc"));
            let (_, report) = train_bc(&cfg, &table, &grid, &train, &samples, &files, false, None, true).unwrap();
            let last = *report.epochs.last().unwrap();
            (last.train_accuracy, last.test_accuracy)
        };
        let (train_plain, test_plain) = accuracy(0.0);
        assert!(train_plain > 0.8 && test_plain > 0.8, "unmirrored it learns left: {train_plain} {test_plain}");
        let (train_mirrored, test_mirrored) = accuracy(1.0);
        assert!(train_mirrored > 0.8, "the mirrored targets are learnt: {train_mirrored}");
        assert!(test_mirrored < 0.2, "and they are right, not left: {test_mirrored}");
    }

    #[test]
    fn behaviour_cloning_lowers_its_loss_beats_chance_and_repeats_with_the_seed() {
        let _rng = crate::backend::rng_lock();
        let (grid, table, samples) = toy();
        let train: Vec<BcSample> = samples.iter().cycle().take(64).copied().collect();
        let mut cfg = ExperimentConfig::default();
        cfg.bc.epochs = 8;
        let run = |name: &str| {
            let dir = tempfile::tempdir().unwrap();
            let files = PolicyFiles::new(&dir.path().join(name));
            let (_, report) = train_bc(&cfg, &table, &grid, &train, &samples, &files, false, None, true).unwrap();
            assert!(files.weights().exists() && files.state().exists() && files.log().exists());
            report
        };
        let report = run("a");
        let (first, last) = (report.epochs[0], *report.epochs.last().unwrap());
        assert!(last.loss < first.loss, "loss should fall: {} -> {}", first.loss, last.loss);
        assert!(last.test_accuracy > 1.0 / 7.0 + 0.2, "accuracy {}", last.test_accuracy);
        let again = run("b");
        assert_eq!(
            report.epochs.iter().map(|e| e.loss.to_bits()).collect::<Vec<_>>(),
            again.epochs.iter().map(|e| e.loss.to_bits()).collect::<Vec<_>>(),
            "the same seed gives the same losses"
        );
    }
}
