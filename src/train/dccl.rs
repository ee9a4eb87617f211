//! DCCL, the paper's baseline (Xu et al., "Dynamic camera configuration learning for
//! high-confidence active object detection", Neurocomputing 466, 2021), as its authors' code
//! builds it: the environment of `env/drl_env_vs.py`, the agent of `env/dqn.py` and the
//! settings of `tools/train_dqn_vs.py`, over our cache. Read from that code:
//!
//! - **Benefit** F of a view: [`crate::metrics::benefit::benefit`], a score-weighted F1 of the
//!   confident detections.
//! - **Reward**: a move earns sign(F_{t+1} - F_t), no change counting -1; `stop` earns +2 when
//!   F_t >= mu and -3 otherwise ([`STOP_BONUS`], [`STOP_PENALTY`]; the code's graded +3/+4/+5
//!   branches sit after the `>= mu` test and can never fire). mu is a running mean of F over all
//!   training steps: `mu <- clip(0.9999 mu + 0.0001 F, 0, 1)` at every reset and move, from 0.5.
//! - **Episodes**: the starts cycle through the training images in order, each from its own
//!   view; an episode ends at `stop` or after 5 actions (both terminal, no bootstrap); `stop`
//!   keeps the image and adds itself to the history.
//! - **State and network**: [`crate::policy::dccl`].
//! - **Training**: Double DQN (the online network picks the argmax at s', over all 7 actions as
//!   in the code; the target network values it), Adam 0.001, gamma 0.99, batch 24 drawn from a
//!   replay of 20,000, 5,000 warm-up steps, a hard target update every 5,000 steps, one update
//!   per step, loss `0.5 (Q(s, a) - y)^2` averaged over the batch (keras-rl's masked squared
//!   error), epsilon-greedy acting with invalid moves masked out (a random action is uniform
//!   over the valid ones, as the code's redraw loop makes it).
//!
//! Where ours differs, by necessity or by choice (README, "DCCL", lists them all): moves read
//! the cache instead of running the detector; our grid has 120 views in 7 actions (DCCL's 50);
//! the 64 FPN channels are used as they are (DCCL averages 256 in groups of 4); the budget and
//! the exploration are configurable (`dccl` section); and the checkpoint is chosen on the
//! val scenarios by the protocol's mAP@0.5, exactly as for our DQN (DCCL keeps its last).

use super::checkpoint::{
    LoopOptions, LoopRng, check_made_from, f64_bits, load_replay, rng_from_state, rng_state, save_replay,
};
pub use super::env::RunningMean;
use super::env::paper_sign;
use super::replay::{ReplayBuffer, Transition};
use crate::artifacts::PolicyFiles;
use crate::config::{DcclConfig, ExperimentConfig};
use crate::eval::{EvalWorld, agent_metric};
use crate::grid::{Action, CameraState, ViewGrid};
use crate::metrics::ImageMetric;
use crate::policy::dccl::{DcclAgent, DcclNet, DcclTable};
use crate::policy::input::{Observation, masked_argmax, push_history, rows_tensor};
use crate::policy::net::HISTORY;
use crate::seeds::{DCCL_DEVICE, DCCL_DRAWS, mix_seed};
use crate::training::{
    BestCheckpoint, Cell, MetricsLog, ResumeRules, check_finite, clear_checkpoint_marker, clear_finished_marker,
    load_module, load_optimizer, save_module_atomic, save_optimizer_atomic,
};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `stop` at a view at least as good as the running mean.
pub const STOP_BONUS: f64 = 2.0;
/// `stop` at a view worse than the running mean.
pub const STOP_PENALTY: f64 = -3.0;

/// One DCCL training episode in progress.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcclEpisode {
    /// The scenario's position in the cache.
    pub scenario: usize,
    /// The camera state.
    pub state: CameraState,
    /// The last three actions, oldest first.
    pub history: [Option<Action>; HISTORY],
    /// Actions taken so far (`stop` included).
    pub actions: usize,
    /// The benefit of the current view (its bits in a checkpoint).
    #[serde(with = "super::checkpoint::f64_bits")]
    pub benefit: f64,
}

/// DCCL's training environment over the cache: the benefit of every record and the running mean.
pub struct DcclEnv<'a> {
    /// The grid.
    pub grid: &'a ViewGrid,
    /// F of every record (`scenario * grid.len() + state index`).
    pub benefit: &'a [f64],
    /// Actions after which an episode ends.
    pub episode_steps: usize,
    /// The running mean of F over every reset and move so far.
    pub mean: RunningMean,
}

impl DcclEnv<'_> {
    /// The cache record of `scenario` at `state`.
    pub fn record(&self, scenario: usize, state: CameraState) -> usize {
        scenario * self.grid.len() + self.grid.index_of(state).expect("env states lie on the grid")
    }

    /// A new episode from `state` of `scenario`; mu takes in its benefit.
    pub fn reset(&mut self, scenario: usize, state: CameraState) -> DcclEpisode {
        let benefit = self.benefit[self.record(scenario, state)];
        self.mean.update(benefit);
        DcclEpisode { scenario, state, history: [None; HISTORY], actions: 0, benefit }
    }

    /// The network's observation of `e`.
    pub fn observe(&self, e: &DcclEpisode) -> Observation {
        Observation { record: self.record(e.scenario, e.state), state: e.state, history: e.history }
    }

    /// Takes `action` in `e`: the next episode state, the reward and whether the episode ended.
    /// A move's new benefit joins mu after its reward is computed; `stop` is judged against mu.
    ///
    /// # Panics
    /// If `action` leaves the grid: callers mask invalid moves.
    pub fn step(&mut self, e: &DcclEpisode, action: Action) -> (DcclEpisode, f64, bool) {
        let history = push_history(&e.history, action);
        let actions = e.actions + 1;
        if action == Action::Stop {
            let reward = if e.benefit >= self.mean.mu { STOP_BONUS } else { STOP_PENALTY };
            return (DcclEpisode { history, actions, ..*e }, reward, true);
        }
        let state = self.grid.step(e.state, action).expect("masked actions stay on the grid");
        let benefit = self.benefit[self.record(e.scenario, state)];
        let reward = paper_sign(benefit - e.benefit);
        self.mean.update(benefit);
        let next = DcclEpisode { scenario: e.scenario, state, history, actions, benefit };
        (next, reward, actions >= self.episode_steps)
    }
}

/// What DCCL training reads.
pub struct DcclInputs<'a> {
    /// Every record's level maps.
    pub table: &'a DcclTable,
    /// The grid.
    pub grid: &'a ViewGrid,
    /// Ground truth, detections and M of every record, for the protocol's mAP.
    pub world: EvalWorld<'a>,
    /// F of every record.
    pub benefit: &'a [f64],
    /// Scenarios (cache positions) the agent trains on.
    pub train: Vec<usize>,
    /// Training scenarios held out to choose the checkpoint.
    pub validation: Vec<usize>,
    /// Test scenarios, logged only.
    pub test: Vec<usize>,
}

/// What DCCL training reports at the end.
#[derive(Debug, Clone, Serialize)]
pub struct DcclReport {
    /// Environment steps taken.
    pub steps: usize,
    /// Updates done (one per step after the warm-up).
    pub updates: usize,
    /// Episodes finished.
    pub episodes: usize,
    /// The running mean mu at the end.
    pub final_mu: f64,
    /// Share of each action (in `ViewGrid::actions` order) among the warm-up's actions: how varied the
    /// transitions the first updates learn from are.
    pub warmup_action_shares: Vec<f64>,
    /// Share of each action among the actions after the warm-up.
    pub action_shares: Vec<f64>,
    /// What the validation figures measure (the protocol's mAP@0.5).
    pub validation_metric: String,
    /// The step with the best validation figure (its checkpoint is `policy.bpk`).
    pub best_step: usize,
    /// That validation figure.
    pub best_validation_map: f64,
    /// The fresh network's validation figure.
    pub start_validation_map: f64,
    /// Wall time in seconds.
    pub seconds: f64,
    /// Wall time per update in milliseconds (the steps' acting included).
    pub ms_per_update: f64,
}

impl DcclReport {
    /// The one-line summary of a DCCL run whose figures are in `metrics`.
    pub fn summary(&self, metrics: &std::path::Path) -> String {
        format!(
            "dccl: {} steps ({} updates, {} episodes, end-to-end towers), {:.0} ms/update, {:.1} s; validation {} {:.4} -> best {:.4} at step {}; {}",
            self.steps,
            self.updates,
            self.episodes,
            self.ms_per_update,
            self.seconds,
            self.validation_metric,
            self.start_validation_map,
            self.best_validation_map,
            self.best_step,
            metrics.display()
        )
    }
}

/// The columns of DCCL's `train_log.csv`, a row every 100 steps and at each evaluation.
const LOG_COLUMNS: [&str; 10] = [
    "step",
    "epsilon",
    "loss",
    "mean_max_q",
    "episode_return",
    "mu",
    "stop_share",
    "validation_map",
    "test_map",
    "seconds",
];

/// Epsilon at `step` (1-based): linear from `epsilon_start` to `epsilon_end` over `epsilon_decay_steps`.
pub fn epsilon_at(c: &DcclConfig, step: usize) -> f64 {
    if step >= c.epsilon_decay_steps {
        return c.epsilon_end;
    }
    let frac = step as f64 / c.epsilon_decay_steps as f64;
    c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)
}

/// The Double DQN targets of DCCL's agent: `r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a))`,
/// the argmax over all actions (the code masks only the acting choice). Values are
/// `[b * n_actions]` row-major.
pub fn dccl_targets(batch: &[Transition], online_next: &[f32], target_next: &[f32], gamma: f32) -> Vec<f32> {
    let n = online_next.len() / batch.len().max(1);
    batch
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let a_star = masked_argmax(&online_next[i * n..(i + 1) * n], &[true; Action::EVERY.len()][..n]);
            let bootstrap = if t.done { 0.0 } else { gamma * target_next[i * n + a_star.index()] };
            t.reward + bootstrap
        })
        .collect()
}

/// DCCL's optimizer: Keras' Adam (no weight decay, epsilon 1e-7).
pub fn dccl_optimizer() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1e-7).init()
}

/// The target network: a plain-device snapshot and its tower outputs of the training records,
/// computed at each sync (it is fixed until the next), so a batch runs only its heads.
pub struct DcclTarget {
    net: DcclNet,
    embeddings: Vec<f32>,
}

impl DcclTarget {
    /// A snapshot of `online` with its tower outputs of `records` (those s' can be).
    pub fn sync(online: &DcclNet, table: &DcclTable, records: &[usize], plain: &Device) -> Self {
        let net = online.valid();
        let embeddings = net.embed_records(table, records, plain);
        Self { net, embeddings }
    }
}

/// The protocol's `metric` (of the set of final images) for `net` (eval mode) on `scenarios`.
fn protocol_map(
    net: DcclNet,
    inputs: &DcclInputs,
    scenarios: &[usize],
    max_steps: usize,
    metric: ImageMetric,
    device: &Device,
) -> f64 {
    let agent = DcclAgent { net, table: inputs.table };
    agent_metric(&inputs.world, &agent, None, scenarios, max_steps, metric, device)
}

/// One update: Double DQN targets from `online_eval` (argmax) and `target` (value), the squared
/// error of Q(s, a), backward, one Adam step. Returns the network, the loss and the batch's mean max Q.
#[allow(clippy::too_many_arguments)]
pub fn dccl_update(
    online: DcclNet,
    online_eval: &DcclNet,
    target: &DcclTarget,
    optim: &mut ModuleOptimizer,
    inputs: &DcclInputs,
    batch: &[Transition],
    c: &DcclConfig,
    device: &Device,
    plain: &Device,
) -> (DcclNet, f32, f32) {
    let (table, grid) = (inputs.table, inputs.grid);
    let now: Vec<Observation> = batch.iter().map(|t| t.obs).collect();
    let next: Vec<Observation> = batch.iter().map(|t| t.next).collect();
    let floats = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().expect("float values");
    let online_next = floats(online_eval.q_values(table, grid, &next, plain));
    let target_next = floats(target.net.q_from_embeddings(&target.embeddings, grid, &next, plain));
    let y: Vec<Vec<f32>> =
        dccl_targets(batch, &online_next, &target_next, c.gamma as f32).into_iter().map(|v| vec![v]).collect();
    let y = rows_tensor(&y, 1, device);
    let a_hot = super::actions_one_hot(batch.iter().map(|t| t.action), grid.n_actions(), device);
    let q_all = online.q_values(table, grid, &now, device);
    let max_q: f32 = q_all.clone().inner().max_dim(1).mean().into_scalar();
    let q_sa = (q_all * a_hot).sum_dim(1);
    let loss = (q_sa - y).powi_scalar(2).mean().mul_scalar(0.5);
    let value: f32 = loss.clone().into_scalar();
    let grads = GradientsParams::from_grads(loss.backward(), &online);
    (optim.step(c.learning_rate, online, grads), value, max_q)
}

/// What a resumed DCCL run's config may change ([`ExperimentConfig::check_resume`]): the other
/// policies' sections but `dqn` (whose `max_steps` caps the protocol that chooses DCCL's
/// checkpoint), where the run folder is, and what applies after training. `dccl.steps` may
/// grow to train longer: no draw or update depends on the step count, so the resumed run
/// learns as an uninterrupted longer one; the one difference is an evaluation at the old last
/// step (a run always evaluates its last), which is one more checkpoint candidate.
pub const DCCL_RESUME: ResumeRules =
    ResumeRules { free: &["name", "runs_dir", "bc", "ablate", "record", "eval"], may_grow: &["dccl.steps"] };

/// A DCCL checkpoint's progress (`state.json`, written after the online and target networks,
/// Adam's state and the replay buffer it completes): everything else of the loop, floats as
/// their bits. The per-row sums are not in it: a checkpoint follows a log row, which empties them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DcclState {
    /// Steps done.
    step: usize,
    /// The generator's state ([`rng_state`]).
    rng: Vec<u8>,
    /// The running mean mu.
    #[serde(with = "f64_bits")]
    mu: f64,
    /// The episode under way and its return so far.
    episode: DcclEpisode,
    #[serde(with = "f64_bits")]
    episode_return: f64,
    /// Starts taken (the next start is `starts[next_start % starts.len()]`).
    next_start: usize,
    /// Episodes finished.
    episodes: usize,
    /// Actions taken, per action, in the warm-up and after it.
    warmup_counts: Vec<usize>,
    counts: Vec<usize>,
    /// The best validation figure so far and its step (its network is `policy.bpk`).
    #[serde(with = "f64_bits")]
    best_value: f64,
    best_at: usize,
    /// The fresh network's validation figure.
    #[serde(with = "f64_bits")]
    start_validation_map: f64,
    /// Wall time so far, and of it in the update steps.
    seconds: f64,
    update_seconds: f64,
    /// What the run trains from ([`LoopOptions::made_from`]); absent in the checkpoints of
    /// builds before it was kept, which are resumed unchecked.
    #[serde(default)]
    made_from: Option<BTreeMap<String, String>>,
}

/// Trains `net` (fresh, on the training device) as DCCL's code does over `inputs`; returns the
/// best checkpoint's network (plain device) and the report. `opts.stop_after` stops it early.
/// Every evaluation (each `dccl.eval_every_steps` and the last step) is also a checkpoint: with
/// `opts.resume` and a checkpoint in `files`, training continues from it (the config checked
/// against [`DCCL_RESUME`], what it was trained from against `opts.made_from`) and ends where
/// an uninterrupted run would, to the bit.
pub fn train_dccl(
    cfg: &ExperimentConfig,
    net: DcclNet,
    inputs: &DcclInputs,
    files: &PolicyFiles,
    opts: &LoopOptions,
    quiet: bool,
) -> Result<(DcclNet, DcclReport)> {
    let _ftz = crate::backend::FlushSubnormals::on();
    let c = &cfg.dccl;
    let grid = inputs.grid;
    let n = grid.len();
    if inputs.train.is_empty() || inputs.validation.is_empty() {
        bail!("DCCL needs training and validation scenarios (the split's `train` and `val`)");
    }
    let total = c.steps.min(opts.stop_after.unwrap_or(usize::MAX));
    let resume = opts.resume && files.state().exists();
    let saved: Option<DcclState> = if resume {
        // Checked before anything is written: a refused resume leaves the folder as it was.
        cfg.check_resume(&files.dir, &DCCL_RESUME)?;
        let st: DcclState = crate::fsutil::read_json_file(&files.state())?;
        if let Some(made_from) = &st.made_from {
            check_made_from(&files.state(), made_from, &opts.made_from)?;
        }
        if st.step > total {
            bail!(
                "{}: the checkpoint is at step {}, past the {total} steps asked for (--max-steps): pass --max-steps \
                 {} or more, or leave it out",
                files.state().display(),
                st.step,
                st.step
            );
        }
        Some(st)
    } else {
        None
    };
    clear_finished_marker(&files.metrics())?; // a killed run must not look finished
    if !resume {
        clear_checkpoint_marker(&files.state())?; // nor leave an earlier run's checkpoint to resume
    }
    std::fs::create_dir_all(&files.dir).with_context(|| format!("creating {}", files.dir.display()))?;
    let plain = crate::backend::device(cfg.detector.backend, cfg.seed);
    let device = net.devices().into_iter().next().context("the network has parameters")?;
    let mut env = DcclEnv {
        grid,
        benefit: inputs.benefit,
        episode_steps: c.episode_steps,
        mean: RunningMean { mu: c.mu_start, rate: c.mu_rate },
    };
    // The starts: every training image in turn, from its own view (DCCL cycles through its dataset).
    let starts: Vec<(usize, CameraState)> =
        inputs.train.iter().flat_map(|&k| grid.states().map(move |s| (k, s))).collect();
    let train_records: Vec<usize> = inputs.train.iter().flat_map(|&k| k * n..(k + 1) * n).collect();
    // Chosen as for our DQN: the protocol's mAP@0.5 on the val scenarios.
    let val_metric = ImageMetric::Map50;
    let max_t = cfg.dqn.max_steps;

    let mut online = net;
    let mut optim = dccl_optimizer();
    let mut best = BestCheckpoint::default();
    let (mut rng, mut replay, mut target, mut log, st) = if let Some(st) = saved {
        online = load_module(online, &files.online())?;
        let fresh = DcclNet::new(&inputs.table.shapes, grid.camera_values(), grid.n_actions(), &device);
        let target = DcclTarget::sync(&load_module(fresh, &files.target())?, inputs.table, &train_records, &plain);
        optim = load_optimizer(optim, &files.optimizer())?;
        let replay = load_replay(&files.replay(), c.replay_capacity)?;
        let rng = rng_from_state(&st.rng, &files.state())?;
        best = BestCheckpoint { value: st.best_value, at: st.best_at };
        env.mean.mu = st.mu;
        // Rows a killed run logged after this checkpoint are dropped.
        let log = MetricsLog::resume(&files.log(), &LOG_COLUMNS, "step", st.step)?;
        (rng, replay, target, log, st)
    } else {
        let rng = LoopRng::seed_from_u64(mix_seed(&[cfg.seed, DCCL_DEVICE, DCCL_DRAWS]));
        let target = DcclTarget::sync(&online, inputs.table, &train_records, &plain);
        let start_validation_map = protocol_map(online.valid(), inputs, &inputs.validation, max_t, val_metric, &plain);
        best.offer(start_validation_map, 0, online.valid(), &files.weights())?;
        let log = MetricsLog::create(&files.log(), &LOG_COLUMNS, "step")?;
        // The state at step 0: the first start's episode begun.
        let (k, s) = starts[0];
        let episode = env.reset(k, s);
        let st = DcclState {
            step: 0,
            rng: rng_state(&rng),
            mu: env.mean.mu,
            episode,
            episode_return: 0.0,
            next_start: 1,
            episodes: 0,
            warmup_counts: vec![0; grid.n_actions()],
            counts: vec![0; grid.n_actions()],
            best_value: best.value,
            best_at: best.at,
            start_validation_map,
            seconds: 0.0,
            update_seconds: 0.0,
            made_from: Some(opts.made_from.clone()),
        };
        (rng, ReplayBuffer::new(c.replay_capacity), target, log, st)
    };
    crate::fsutil::write_json_atomic(&files.config(), cfg)?;
    let DcclState { mut episode, episode_return: mut ret, mut next_start, mut episodes, .. } = st;
    let (mut warmup_counts, mut counts) = (st.warmup_counts, st.counts);
    if warmup_counts.len() != grid.n_actions() || counts.len() != grid.n_actions() {
        bail!("{}: the action counts are not of this grid's {} actions", files.state().display(), grid.n_actions());
    }

    let first_update = c.warmup_steps.max(c.batch_size) + 1;
    let pb = crate::progress::bar((total - st.step) as u64, "dccl", quiet);
    let started = std::time::Instant::now();
    let mut returns = Vec::<f64>::new();
    let (mut sums, mut counted, mut stops, mut acted) = ([0.0f64; 2], 0usize, 0usize, 0usize);
    let mut update_time = std::time::Duration::from_secs_f64(st.update_seconds);
    let elapsed = |started: &std::time::Instant| st.seconds + started.elapsed().as_secs_f64();
    for step in st.step + 1..=total {
        let t0 = std::time::Instant::now();
        // Act: epsilon-greedy over the valid actions.
        let epsilon = epsilon_at(c, step);
        let online_eval = online.valid();
        let obs = env.observe(&episode);
        let valid = grid.valid_actions(episode.state);
        let action = if rng.random_bool(epsilon) {
            let choices: Vec<Action> = grid.actions().iter().copied().filter(|a| valid[a.index()]).collect();
            choices[rng.random_range(0..choices.len())]
        } else {
            let q: Vec<f32> =
                online_eval.q_values(inputs.table, grid, &[obs], &plain).into_data().try_to_vec().expect("floats");
            masked_argmax(&q, &valid)
        };
        let tally = if step < first_update { &mut warmup_counts } else { &mut counts };
        tally[action.index()] += 1;
        let (next, reward, done) = env.step(&episode, action);
        replay.push(Transition { obs, action, reward: reward as f32, next: env.observe(&next), done });
        ret += reward;
        stops += usize::from(action == Action::Stop);
        acted += 1;
        if done {
            returns.push(ret);
            ret = 0.0;
            episodes += 1;
            let (k, s) = starts[next_start % starts.len()];
            next_start += 1;
            episode = env.reset(k, s);
        } else {
            episode = next;
        }
        // Learn: one update per step after the warm-up.
        if step >= first_update {
            let batch = replay.sample(c.batch_size, &mut rng);
            let (next_online, loss, max_q) =
                dccl_update(online, &online_eval, &target, &mut optim, inputs, &batch, c, &device, &plain);
            check_finite(loss, |loss| {
                format!(
                    "the DCCL loss became {loss} at step {step}; the best checkpoint is kept in {}",
                    files.dir.display()
                )
            })?;
            online = next_online;
            sums[0] += loss as f64;
            sums[1] += max_q as f64;
            counted += 1;
            update_time += t0.elapsed();
        }
        if step % c.target_every_steps == 0 {
            target = DcclTarget::sync(&online, inputs.table, &train_records, &plain);
        }
        let evaluate = (step % c.eval_every_steps == 0 && step >= first_update) || step == total;
        if step % 100 == 0 || evaluate {
            let (mut val, mut test) = (None, None);
            if evaluate {
                let eval = online.valid();
                let v = protocol_map(eval.clone(), inputs, &inputs.validation, max_t, val_metric, &plain);
                let t = protocol_map(eval.clone(), inputs, &inputs.test, max_t, ImageMetric::Map50, &plain);
                best.offer(v, step, eval, &files.weights())?;
                crate::progress::say(
                    &pb,
                    quiet,
                    format!(
                        "step {step}: validation mAP {v:.4} (best {:.4} at {}), test mAP {t:.4}",
                        best.value, best.at
                    ),
                );
                (val, test) = (Some(v), Some(t));
            }
            let k = counted.max(1) as f64;
            let mean_ret = (!returns.is_empty()).then(|| returns.iter().sum::<f64>() / returns.len() as f64);
            log.row(&[
                step.into(),
                Cell::fixed(epsilon, 4),
                (counted > 0).then_some(sums[0] / k).into(),
                (counted > 0).then_some(sums[1] / k).into(),
                mean_ret.into(),
                Cell::fixed(env.mean.mu, 5),
                Cell::fixed(stops as f64 / acted.max(1) as f64, 3),
                val.into(),
                test.into(),
                Cell::fixed(elapsed(&started), 1),
            ])?;
            pb.set_message(format!("loss {:.3} Q {:.2} mu {:.3}", sums[0] / k, sums[1] / k, env.mean.mu));
            (sums, counted, stops, acted) = ([0.0; 2], 0, 0, 0);
            returns.clear();
            if evaluate && opts.checkpoints {
                // Checkpoint: the networks, Adam and the replay, then the state that says they
                // are complete.
                save_module_atomic(online.clone(), &files.online())?;
                save_module_atomic(target.net.clone(), &files.target())?;
                save_optimizer_atomic(&optim, &files.optimizer())?;
                save_replay(&replay, &files.replay())?;
                let state = DcclState {
                    step,
                    rng: rng_state(&rng),
                    mu: env.mean.mu,
                    episode,
                    episode_return: ret,
                    next_start,
                    episodes,
                    warmup_counts: warmup_counts.clone(),
                    counts: counts.clone(),
                    best_value: best.value,
                    best_at: best.at,
                    start_validation_map: st.start_validation_map,
                    seconds: elapsed(&started),
                    update_seconds: update_time.as_secs_f64(),
                    made_from: Some(opts.made_from.clone()),
                };
                crate::fsutil::write_json_atomic(&files.state(), &state)?;
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let seconds = elapsed(&started);
    let updates = total.saturating_sub(first_update - 1);
    let shares = |counts: &[usize]| {
        let all = counts.iter().sum::<usize>().max(1) as f64;
        counts.iter().map(|&c| c as f64 / all).collect::<Vec<f64>>()
    };
    let fresh = DcclNet::new(&inputs.table.shapes, grid.camera_values(), grid.n_actions(), &plain);
    let best_net = load_module(fresh, &files.weights())?;
    let report = DcclReport {
        steps: total,
        updates,
        episodes,
        final_mu: env.mean.mu,
        warmup_action_shares: shares(&warmup_counts),
        action_shares: shares(&counts),
        validation_metric: val_metric.label().into(),
        best_step: best.at,
        best_validation_map: best.value,
        start_validation_map: st.start_validation_map,
        seconds,
        ms_per_update: update_time.as_secs_f64() * 1e3 / updates.max(1) as f64,
    };
    Ok((best_net, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cache::LevelShape;
    use crate::metrics::GtBox;

    fn line() -> ViewGrid {
        ViewGrid {
            longitudes_deg: vec![0.0, 45.0, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![30.0],
            distances_m: vec![40.0],
            nadir: false,
            brightness: Vec::new(),
        }
    }

    #[test]
    fn rewards_and_the_running_mean_by_hand() {
        let g = line();
        let f = [0.2, 0.6, 0.6];
        let mut env = DcclEnv { grid: &g, benefit: &f, episode_steps: 3, mean: RunningMean { mu: 0.5, rate: 0.1 } };
        // Reset at F = 0.2: mu = 0.9 * 0.5 + 0.1 * 0.2 = 0.47.
        let e0 = env.reset(0, CameraState::new(0, 0, 0));
        assert!((env.mean.mu - 0.47).abs() < 1e-12);
        // Right to F = 0.6: +1; mu = 0.9 * 0.47 + 0.06 = 0.483.
        let (e1, r1, d1) = env.step(&e0, Action::Right);
        assert_eq!((r1, d1), (1.0, false));
        assert!((env.mean.mu - 0.483).abs() < 1e-12);
        // Right again, no change: -1; mu = 0.9 * 0.483 + 0.06 = 0.4947.
        let (e2, r2, d2) = env.step(&e1, Action::Right);
        assert_eq!((r2, d2), (-1.0, false));
        assert!((env.mean.mu - 0.4947).abs() < 1e-12);
        // Stop at F = 0.6 >= mu: +2, terminal, mu unchanged, the image kept, stop in the history.
        let (e3, r3, d3) = env.step(&e2, Action::Stop);
        assert_eq!((r3, d3), (STOP_BONUS, true));
        assert!((env.mean.mu - 0.4947).abs() < 1e-12);
        assert_eq!((e3.state, e3.benefit), (e2.state, 0.6));
        assert_eq!(e3.history, [Some(Action::Right), Some(Action::Right), Some(Action::Stop)]);
        // Back left to F = 0.6 then 0.2 (-1), the third action reaches the cap of 3: terminal.
        let (b1, _, _) = env.step(&e2, Action::Left);
        let (b2, rb, db) = env.step(&b1, Action::Left);
        assert_eq!((rb, db, b2.actions), (-1.0, true, 4));
        // Stop at F = 0.2 < mu: -3.
        let (_, r, d) = env.step(&e0, Action::Stop);
        assert_eq!((r, d), (STOP_PENALTY, true));
        // mu stays within [0, 1].
        let mut m = RunningMean { mu: 0.99, rate: 0.5 };
        m.update(5.0);
        assert_eq!(m.mu, 1.0);
    }

    #[test]
    fn the_double_dqn_target_takes_the_online_argmax_over_every_action() {
        let o = Observation { record: 0, state: CameraState::new(0, 0, 0), history: [None; 3] };
        let t = |reward, done| Transition { obs: o, action: Action::Right, reward, next: o, done };
        let mut online = vec![0.0f32; 14];
        online[Action::Left.index()] = 5.0; // invalid at (0, 0, 0), still the argmax as in DCCL's code
        let mut target = vec![0.0f32; 14];
        target[Action::Left.index()] = 0.5;
        target[Action::Right.index()] = 9.0;
        let y = dccl_targets(&[t(1.0, false), t(-3.0, true)], &online, &target, 0.99);
        assert!((y[0] - (1.0 + 0.99 * 0.5)).abs() < 1e-6, "{y:?}");
        assert_eq!(y[1], -3.0, "no bootstrap at a terminal");
    }

    #[test]
    fn epsilon_decays_linearly_then_holds() {
        let c = DcclConfig { epsilon_start: 1.0, epsilon_end: 0.1, epsilon_decay_steps: 100, ..DcclConfig::default() };
        assert!((epsilon_at(&c, 50) - 0.55).abs() < 1e-12);
        assert!((epsilon_at(&c, 100) - 0.1).abs() < 1e-12);
        assert!((epsilon_at(&c, 10_000) - 0.1).abs() < 1e-12);
        // DCCL's code: 0.1 throughout (configs/dccl-full.json).
        let code = DcclConfig { epsilon_start: 0.1, epsilon_end: 0.1, epsilon_decay_steps: 0, ..DcclConfig::default() };
        assert_eq!((epsilon_at(&code, 1), epsilon_at(&code, 100_000)), (0.1, 0.1));
        // The default: random at first, the code's 0.1 from the end of the warm-up.
        let d = DcclConfig::default();
        assert!(epsilon_at(&d, 1) > 0.99 && epsilon_at(&d, d.warmup_steps) == 0.1);
    }

    /// Four longitudes in a row, F rising to the right; each record's map carries its index.
    pub(super) struct Toy {
        grid: ViewGrid,
        f: Vec<f64>,
        shapes: Vec<LevelShape>,
        table: DcclTable,
        gts: Vec<Vec<GtBox>>,
        dets: Vec<Vec<crate::metrics::Detection>>,
    }

    impl Toy {
        pub(super) fn new() -> Self {
            let grid = crate::train::dqn::tests::row_of_four();
            let f = vec![0.1, 0.4, 0.7, 0.95];
            let shapes = vec![LevelShape { stride: 64, channels: 2, height: 2, width: 2 }];
            let maps: Vec<f32> =
                (0..4).flat_map(|r| (0..8).map(move |i| (r as f32 - 1.5) * ((i % 3) as f32 + 0.5))).collect();
            let table = DcclTable::from_parts(shapes.clone(), vec![maps], 4);
            let gt = GtBox { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], crowd: false };
            let dets = crate::train::dqn::tests::one_hit_at_the_end(&f);
            Self { grid, f, shapes, table, gts: vec![vec![gt]; 4], dets }
        }

        pub(super) fn inputs(&self) -> DcclInputs<'_> {
            DcclInputs {
                table: &self.table,
                grid: &self.grid,
                world: EvalWorld { grid: &self.grid, gts: &self.gts, dets: &self.dets, matrix: &self.f, n_classes: 1 },
                benefit: &self.f,
                train: vec![0],
                validation: vec![0],
                test: vec![],
            }
        }

        pub(super) fn config(
            steps: usize,
            warmup_steps: usize,
            target_every_steps: usize,
            eval_every_steps: usize,
        ) -> ExperimentConfig {
            let mut cfg = ExperimentConfig::default();
            cfg.environment.metric = ImageMetric::Map50;
            cfg.dqn.max_steps = 5;
            cfg.dccl = DcclConfig {
                feature_levels: 1,
                steps,
                warmup_steps,
                target_every_steps,
                eval_every_steps,
                epsilon_start: 1.0,
                epsilon_end: 0.1,
                epsilon_decay_steps: 500,
                mu_rate: 0.01,
                ..DcclConfig::default()
            };
            cfg
        }

        pub(super) fn net(&self, cfg: &ExperimentConfig) -> DcclNet {
            let dev = crate::backend::training_device(cfg.detector.backend, 4);
            DcclNet::new(&self.shapes, self.grid.camera_values(), self.grid.n_actions(), &dev)
        }
    }

    #[test]
    fn dccl_learns_to_move_toward_the_better_views_and_never_picks_an_invalid_move() {
        let _rng = crate::backend::rng_lock();
        let toy = Toy::new();
        let (grid, table) = (&toy.grid, &toy.table);
        let inputs = toy.inputs();
        let cfg = Toy::config(1500, 200, 100, 500);
        let dir = tempfile::tempdir().unwrap();
        let files = PolicyFiles::new(dir.path());
        let (net, report) = train_dccl(&cfg, toy.net(&cfg), &inputs, &files, &LoopOptions::default(), true).unwrap();
        assert!(files.weights().exists() && files.log().exists());
        assert_eq!((report.steps, report.updates), (1500, 1300));
        // The running mean moved toward the benefits it saw.
        assert!(report.final_mu != 0.5 && (0.0..=1.0).contains(&report.final_mu));
        // Greedy from the worst view: move right; at the right end, never the invalid `right`.
        let plain = crate::backend::device(cfg.detector.backend, 0);
        let q = |s: CameraState| -> Vec<f32> {
            let obs = [Observation { record: grid.index_of(s).unwrap(), state: s, history: [None; 3] }];
            net.q_values(table, grid, &obs, &plain).into_data().try_to_vec().unwrap()
        };
        let start = CameraState::new(0, 0, 0);
        assert_eq!(masked_argmax(&q(start), &grid.valid_actions(start)), Action::Right, "Q = {:?}", q(start));
        for s in grid.states() {
            let a = masked_argmax(&q(s), &grid.valid_actions(s));
            assert!(grid.step(s, a).is_some(), "{s}: {a:?}");
        }
    }
}

#[cfg(test)]
mod resume_tests {
    //! `--resume` of DCCL: a run stopped at a checkpoint and resumed ends as an uninterrupted
    //! one (weights, best checkpoint, log and report), a changed setting that matters is
    //! refused, and a fresh start leaves no earlier checkpoint to resume.

    use super::tests::Toy;
    use super::*;
    use crate::train::checkpoint::test_support::{
        assert_unchanged, kill_after_checkpoint, log_without_seconds, snapshot,
    };
    use crate::training::tensor_digest;

    /// What a report says, without its timing.
    fn figures(r: &DcclReport) -> String {
        let r = DcclReport { seconds: 0.0, ms_per_update: 0.0, ..r.clone() };
        serde_json::to_string(&r).unwrap()
    }

    fn made_from(cache: &str) -> BTreeMap<String, String> {
        BTreeMap::from([("cache".to_string(), cache.to_string())])
    }

    #[test]
    fn a_stopped_run_resumed_matches_an_uninterrupted_one_and_a_changed_setting_is_refused() {
        let _rng = crate::backend::rng_lock();
        let toy = Toy::new();
        let inputs = toy.inputs();
        // Updates from step 51; the target syncs every 80 steps, the checkpoints every 150: at
        // the checkpoint of step 150 the target is 70 steps old, so it must come from its own file.
        let cfg = Toy::config(300, 50, 80, 150);
        let dir = tempfile::tempdir().unwrap();
        let files = |name: &str| PolicyFiles::new(&dir.path().join(name));
        let dccl = |cfg: &ExperimentConfig, files: &PolicyFiles, resume, max_steps| {
            let opts = LoopOptions { resume, stop_after: max_steps, made_from: made_from("c1"), checkpoints: true };
            train_dccl(cfg, toy.net(cfg), &inputs, files, &opts, true).map(|(_, r)| r)
        };
        let whole = files("whole");
        let uninterrupted = dccl(&cfg, &whole, false, None).unwrap();

        // Stopped at the checkpoint of step 150, then killed after it had logged a row more and
        // half another.
        let killed = files("killed");
        dccl(&cfg, &killed, false, Some(150)).unwrap();
        kill_after_checkpoint(&killed, b"200,0.1,1,1,1,0.5,0.1,,,1.0\n300,0.1");

        // A setting that changes the result: refused, naming it, and nothing in the folder moves.
        let names = ["config.json", "state.json", "train_log.csv", "metrics.json", "replay.json", "online.bpk"];
        let before = snapshot(&killed, &names);
        let mut changed = cfg.clone();
        changed.dccl.learning_rate = 2.0 * cfg.dccl.learning_rate;
        changed.dqn.max_steps = 4;
        let err = dccl(&changed, &killed, true, None).unwrap_err().to_string();
        assert!(err.starts_with(&format!("cannot resume {}: ", killed.dir.display())), "{err}");
        assert!(err.contains("dccl.learning_rate was") && err.contains("dqn.max_steps was 5"), "{err}");
        let mut shorter = cfg.clone();
        shorter.dccl.steps = 200;
        let err = dccl(&shorter, &killed, true, None).unwrap_err().to_string();
        assert!(err.contains("dccl.steps was 300 when the checkpoint was made and is 200 now"), "{err}");
        // A budget short of the checkpoint too.
        let err = dccl(&cfg, &killed, true, Some(100)).unwrap_err().to_string();
        assert!(err.contains("the checkpoint is at step 150, past the 100 steps asked for"), "{err}");
        // Another cache than the checkpoint was trained on.
        let other = LoopOptions { resume: true, stop_after: None, made_from: made_from("c2"), checkpoints: true };
        let err = train_dccl(&cfg, toy.net(&cfg), &inputs, &killed, &other, true).unwrap_err().to_string();
        assert!(err.contains("trained from cache c1") && err.contains("cache c2 now"), "{err}");
        assert_unchanged(&killed, &before);

        // Another policy's setting does not matter: resumed, the run ends as the uninterrupted one.
        let mut later = cfg.clone();
        later.bc.learning_rate = 0.5;
        let resumed = dccl(&later, &killed, true, None).unwrap();
        assert_eq!(figures(&resumed), figures(&uninterrupted));
        assert_eq!(log_without_seconds(&killed), log_without_seconds(&whole), "the log holds one run's rows");
        for (f, w) in [(killed.weights(), whole.weights()), (killed.online(), whole.online())] {
            assert_eq!(tensor_digest(&f).unwrap(), tensor_digest(&w).unwrap(), "{}", f.display());
        }
        let state = |files: &PolicyFiles| {
            let s: DcclState = crate::fsutil::read_json_file(&files.state()).unwrap();
            DcclState { seconds: 0.0, update_seconds: 0.0, ..s }
        };
        assert_eq!(state(&killed), state(&whole));
        assert_eq!(std::fs::read(killed.replay()).unwrap(), std::fs::read(whole.replay()).unwrap());
        // A checkpoint of a build that kept no `made_from` still reads (and resumes unchecked).
        let mut old: serde_json::Value = crate::fsutil::read_json_file(&whole.state()).unwrap();
        old.as_object_mut().unwrap().remove("made_from").unwrap();
        assert_eq!(serde_json::from_value::<DcclState>(old).unwrap().made_from, None);

        // Training longer: a grown step count resumes from the finished run.
        let mut longer = cfg.clone();
        longer.dccl.steps = 450;
        let report = dccl(&longer, &killed, true, None).unwrap();
        assert_eq!((report.steps, report.updates), (450, 400));
        // Rows every 100 steps and at each evaluation: 100, 150, 200, 300, 400 and 450.
        assert_eq!(log_without_seconds(&killed).len(), 1 + 6);
    }

    #[test]
    fn a_fresh_start_stopped_before_its_first_checkpoint_leaves_no_earlier_checkpoint_to_resume() {
        let _rng = crate::backend::rng_lock();
        let toy = Toy::new();
        let inputs = toy.inputs();
        let mut cfg = Toy::config(150, 50, 80, 150);
        let dir = tempfile::tempdir().unwrap();
        let files = PolicyFiles::new(&dir.path().join("dccl"));
        let dccl = |cfg: &ExperimentConfig, files: &PolicyFiles, resume, max_steps| {
            let opts = LoopOptions { resume, stop_after: max_steps, checkpoints: true, ..LoopOptions::default() };
            train_dccl(cfg, toy.net(cfg), &inputs, files, &opts, true).map(|(_, r)| figures(&r)).unwrap()
        };
        let earlier = dccl(&cfg, &files, false, None);
        assert!(files.state().exists());
        // A new run from the beginning in the same folder (of another seed: what a changed
        // cache gives, which the config check cannot see), stopped before its first checkpoint
        // as a kill would stop it: the earlier run's marker must be gone.
        cfg.seed = 7;
        let stopped = LoopOptions { stop_after: Some(0), checkpoints: true, ..LoopOptions::default() };
        train_dccl(&cfg, toy.net(&cfg), &inputs, &files, &stopped, true).unwrap();
        assert!(!files.state().exists(), "the earlier run's checkpoint marker is still there to resume");
        // Continued, it trains the new run from its start, not the earlier run's checkpoint.
        let continued = dccl(&cfg, &files, true, None);
        let fresh = dccl(&cfg, &PolicyFiles::new(&dir.path().join("fresh")), false, None);
        assert_eq!(continued, fresh);
        assert_ne!(continued, earlier);
    }
}
