//! Double DQN fine-tuning (Section III-E, Eqs. 4 to 6), starting from the behaviour-cloning
//! policy, over the cache environment of `env.rs`; the same loop trains the RL-only ablation
//! rows from a fresh policy ([`RlSpec`] says whether L_P joins the loss). DCCL has its own
//! loop, as its authors' code has (`dccl.rs`).
//!
//! The loop reads top to bottom, CleanRL-style: `n_envs` episodes step together (one batched
//! forward picks their epsilon-greedy, masked actions), their transitions go to the replay
//! buffer, then one update on a sampled batch:
//! `y = r + gamma * (1 - done) * Q_target(s', argmax_a Q_online(s', a))`, the argmax over the
//! valid actions of s' only; `L2 = 0.5 * (Q_online(s, a) - y)^2 + L_P`. The target network is
//! `online.valid()` (an independent snapshot), refreshed every `target_every_steps` updates.
//!
//! With `finetune_encoder: false` the encoder stays as behaviour cloning left it and every
//! record's 256-value embedding is computed once: the updates train the heads alone (and the
//! action predictor's head, so L_P still counts), cheap enough for the paper's 150,000.
//!
//! Every `eval_every_steps` updates the protocol's figure (mAP@0.5 of the set of final images) is
//! measured on the val scenarios, which nothing trains on, and the best checkpoint is kept (the
//! starting policy at update 0 among them); the test split's mAP@0.5 is logged beside it for the
//! curve, never used to choose. Each evaluation is also a checkpoint (the networks, Adam, the
//! replay buffer and the loop's state, `DqnState`) that `--resume` continues from, to the bit.

use super::bc::PolicyFiles;
use super::checkpoint::{
    LoopOptions, LoopRng, check_made_from, f64_bits, load_replay, rng_from_state, rng_state, save_replay,
};
use super::env::{EnvState, Reward, RunningMean, ViewEnv};
use super::replay::{ReplayBuffer, Transition};
use super::{actions_one_hot, cross_entropy};
use crate::config::ExperimentConfig;
use crate::eval::{EvalWorld, agent_metric};
use crate::grid::{Action, ViewGrid};
use crate::metrics::ImageMetric;
use crate::policy::encoder::cat_batches;
use crate::policy::input::{
    FeatureTable, Observation, batch_input, embedding_tensor, mask_tensor, masked_argmax, rows_tensor, side_input,
};
use crate::policy::{AodAgent, Policy, PolicyHeads};
use crate::seeds::{DQN_DEVICE, DQN_DRAWS, mix_seed};
use crate::training::{
    BestCheckpoint, Cell, MetricsLog, ResumeRules, check_finite, clear_checkpoint_marker, clear_finished_marker,
    load_module, load_optimizer, save_module_atomic, save_optimizer_atomic,
};
use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What the DQN stage reads besides its config.
pub struct DqnInputs<'a> {
    /// F_t and D_t of every record.
    pub table: &'a FeatureTable,
    /// The grid.
    pub grid: &'a ViewGrid,
    /// Ground truth, detections and M of every record, for the protocol's mAP.
    pub world: EvalWorld<'a>,
    /// Scenarios (cache positions) the agent trains on.
    pub train: Vec<usize>,
    /// Training scenarios held out to choose the checkpoint.
    pub validation: Vec<usize>,
    /// Test scenarios, logged only.
    pub test: Vec<usize>,
    /// The inputs the policy reads (its levels, D_t and C_t switches).
    pub policy: crate::config::PolicyConfig,
    /// The cache's level shapes.
    pub levels: &'a [crate::cache::LevelShape],
}

/// What a DQN run learns from besides the `dqn` settings: Eq. 5 on M, and L2 = L_RL + L_P or
/// L_RL alone (an ablation row).
#[derive(Debug, Clone, PartialEq)]
pub struct RlSpec {
    /// The reward.
    pub reward: Reward,
    /// The per-record signal the reward reads: `environment.metric` of every image.
    pub signal: Vec<f64>,
    /// Whether the action predictor's L_P joins the loss (Eq. 6) or the loss is L_RL alone.
    pub prediction_loss: bool,
}

impl RlSpec {
    /// The paper's: Eq. 5 with `cfg.dqn.alpha` over every image's `cfg.environment.metric` (the
    /// mAP matrix itself for `map50`), and L_P.
    pub fn paper(cfg: &ExperimentConfig, world: &EvalWorld) -> Self {
        let signal = world.image_metric(cfg.environment.metric);
        let reward = Reward::Eq5 { alpha: cfg.dqn.alpha, stop: cfg.dqn.stop_baseline };
        Self { reward, signal, prediction_loss: true }
    }
}

/// What training reports at the end.
#[derive(Debug, Clone, Serialize)]
pub struct DqnReport {
    /// Updates done.
    pub updates: usize,
    /// Environment steps taken.
    pub env_steps: usize,
    /// Whether the encoder was fine-tuned.
    pub finetune_encoder: bool,
    /// Whether L_P was part of the loss.
    pub prediction_loss: bool,
    /// `eq5`.
    pub reward: String,
    /// What the validation figures measure (the protocol's mAP@0.5).
    pub validation_metric: String,
    /// The update with the best validation mAP among the DQN evaluations (its checkpoint is `policy.bpk`).
    pub best_update: usize,
    /// That validation mAP.
    pub best_validation_map: f64,
    /// The starting policy's validation mAP before any update.
    pub start_validation_map: f64,
    /// Wall time in seconds (of a resumed run: up to its checkpoint, and since).
    pub seconds: f64,
    /// Updates per second.
    pub updates_per_s: f64,
}

/// Every record's encoder(F_t) under `policy` (eval mode), `[n_records * 256 L]`.
pub fn embed_all(policy: &Policy, table: &FeatureTable, device: &Device) -> Vec<f32> {
    let all: Vec<usize> = (0..table.len()).collect();
    crate::policy::embed_records(policy, table, &all, device)
}

/// The protocol's `metric` (of the set of final images) for `policy` on `scenarios`, from
/// `embeddings` of every record when the encoder is frozen (else it encodes the scenarios' records).
fn protocol_map(
    policy: Policy,
    inputs: &DqnInputs,
    embeddings: Option<&[f32]>,
    scenarios: &[usize],
    max_steps: usize,
    metric: ImageMetric,
    device: &Device,
) -> f64 {
    let agent = AodAgent::new(policy, inputs.table, &inputs.policy, inputs.levels);
    agent_metric(&inputs.world, &agent, embeddings, scenarios, max_steps, metric, device)
}

/// What Double DQN trains: the whole policy (the encoder fine-tuned) or only its heads on
/// precomputed embeddings (the encoder frozen). `emb` is every record's embedding when the
/// encoder is frozen (`None` when it is fine-tuned).
pub trait QModel: Module {
    /// Q-values `[b, n_actions]` of `obs`.
    fn q_values(&self, view: Features, emb: Option<&[f32]>, obs: &[Observation], device: &Device) -> Tensor<2>;

    /// Q-values of `now` and the action predictor's logits for (`now`, `next`).
    fn q_and_prediction(
        &self,
        view: Features,
        emb: Option<&[f32]>,
        now: &[Observation],
        next: &[Observation],
        device: &Device,
    ) -> (Tensor<2>, Tensor<2>);

    /// This module's own embeddings of `records` (rows of a table-sized buffer, zeros
    /// elsewhere) when it has an encoder, so that a fixed snapshot runs only its heads; `None`
    /// for heads alone (their embeddings are given).
    fn embed_records(&self, table: &FeatureTable, records: &[usize], device: &Device) -> Option<Vec<f32>>;

    /// Q-values `[b, n_actions]` of `obs` from embeddings of every record: the heads alone.
    fn q_from_embeddings(&self, view: Features, emb: &[f32], obs: &[Observation], device: &Device) -> Tensor<2>;
}

/// The features and grid a Q-network reads its observations from.
#[derive(Clone, Copy)]
pub struct Features<'a> {
    /// F_t and D_t of every record.
    pub table: &'a FeatureTable,
    /// The grid (C_t and the masks).
    pub grid: &'a ViewGrid,
}

impl QModel for Policy {
    fn q_values(&self, view: Features, _: Option<&[f32]>, obs: &[Observation], device: &Device) -> Tensor<2> {
        self.forward(&batch_input(view.table, view.grid, obs, device))
    }

    fn q_and_prediction(
        &self,
        view: Features,
        _: Option<&[f32]>,
        now: &[Observation],
        next: &[Observation],
        device: &Device,
    ) -> (Tensor<2>, Tensor<2>) {
        let b = now.len();
        let input = batch_input(view.table, view.grid, now, device);
        let next_records: Vec<usize> = next.iter().map(|o| o.record).collect();
        let both = cat_batches(input.features.clone(), view.table.features_tensor(&next_records, device));
        let enc = self.encode(both); // [2b, 256 L]
        let (en, ex) = (enc.clone().narrow(0, 0, b), enc.narrow(0, b, b));
        (self.head(en.clone(), &input), self.predict_action(en, ex))
    }

    fn embed_records(&self, table: &FeatureTable, records: &[usize], device: &Device) -> Option<Vec<f32>> {
        Some(crate::policy::embed_records(self, table, records, device))
    }

    fn q_from_embeddings(&self, view: Features, emb: &[f32], obs: &[Observation], device: &Device) -> Tensor<2> {
        let width = self.embedding_width();
        self.head(embedding_tensor(emb, width, obs, device), &side_input(view.table, view.grid, obs, device))
    }
}

impl QModel for PolicyHeads {
    fn q_values(&self, view: Features, emb: Option<&[f32]>, obs: &[Observation], device: &Device) -> Tensor<2> {
        self.q_from_embeddings(view, emb.expect("frozen-encoder DQN has embeddings"), obs, device)
    }

    fn q_and_prediction(
        &self,
        view: Features,
        emb: Option<&[f32]>,
        now: &[Observation],
        next: &[Observation],
        device: &Device,
    ) -> (Tensor<2>, Tensor<2>) {
        let emb = emb.expect("frozen-encoder DQN has embeddings");
        let width = view.table.embedding_width();
        let (en, ex) = (embedding_tensor(emb, width, now, device), embedding_tensor(emb, width, next, device));
        (self.forward(en.clone(), &side_input(view.table, view.grid, now, device)), self.predict_action(en, ex))
    }

    fn embed_records(&self, _: &FeatureTable, _: &[usize], _: &Device) -> Option<Vec<f32>> {
        None
    }

    fn q_from_embeddings(&self, view: Features, emb: &[f32], obs: &[Observation], device: &Device) -> Tensor<2> {
        let width = view.table.embedding_width();
        self.forward(embedding_tensor(emb, width, obs, device), &side_input(view.table, view.grid, obs, device))
    }
}

/// The target network: an eval-mode snapshot of the online network, fixed between syncs. With
/// a fine-tuned encoder its embeddings of every training record are computed once at the sync,
/// so each update runs only its heads (the same values as encoding the batch each time, up to
/// float rounding).
pub struct TargetNet<M> {
    net: M,
    embeddings: Option<Vec<f32>>,
}

impl<M: QModel> TargetNet<M> {
    /// A snapshot of `online`; `records` are those whose embeddings are precomputed (the
    /// training scenarios'), or none to encode every batch.
    pub fn sync(online: &M, table: &FeatureTable, records: &[usize], plain: &Device) -> Self {
        let net = online.valid(); // NOTE: valid() is an independent snapshot; clone() would share BatchNorm state
        let embeddings = if records.is_empty() { None } else { net.embed_records(table, records, plain) };
        Self { net, embeddings }
    }

    /// Q-values `[b, n_actions]` of `obs`.
    pub fn q_values(&self, view: Features, emb: Option<&[f32]>, obs: &[Observation], plain: &Device) -> Tensor<2> {
        match &self.embeddings {
            Some(own) => self.net.q_from_embeddings(view, own, obs, plain),
            None => self.net.q_values(view, emb, obs, plain),
        }
    }
}

/// What one learning update reads besides the networks: the features, the frozen embeddings
/// (if any), the loss's settings and the devices.
#[derive(Clone, Copy)]
pub struct Learner<'a> {
    /// Observations' features and grid.
    pub view: Features<'a>,
    /// Every record's embedding when the encoder is frozen.
    pub emb: Option<&'a [f32]>,
    /// Discount factor gamma of Eq. 4.
    pub gamma: f32,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Whether L_P joins the loss.
    pub prediction_loss: bool,
    /// The autodiff device the online network is on.
    pub device: &'a Device,
    /// The plain device of the no-grad forwards.
    pub plain: &'a Device,
}

/// The figures of one update: (L2, TD loss, L_P) and the mean of the masked max Q.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateFigures {
    /// L2, its TD part and L_P, before the step.
    pub parts: [f32; 3],
    /// Mean over the batch of max_a Q(s, a) over the valid actions.
    pub max_q: f32,
}

/// The Adam optimizer of a DQN run, `weight_decay` as L2 on the gradient.
pub fn dqn_optimizer(weight_decay: f64) -> ModuleOptimizer {
    AdamConfig::new().with_weight_decay(Some(WeightDecayConfig::new(weight_decay as f32))).init()
}

/// One Double DQN update on `batch` (Eq. 4; L2 = 0.5 (Q(s, a) - y)^2 + L_P): the online
/// argmax over the valid actions of s' from `online_eval` (an eval-mode copy of `online`), the
/// bootstrap from `target`, backward, one Adam step.
pub fn learn<M: QModel>(
    online: M,
    online_eval: &M,
    target: &TargetNet<M>,
    optim: &mut ModuleOptimizer,
    l: &Learner,
    batch: &[Transition],
) -> (M, UpdateFigures) {
    let (view, emb, device, plain) = (l.view, l.emb, l.device, l.plain);
    let now: Vec<Observation> = batch.iter().map(|t| t.obs).collect();
    let next: Vec<Observation> = batch.iter().map(|t| t.next).collect();
    let online_next: Vec<f32> =
        online_eval.q_values(view, emb, &next, plain).into_data().try_to_vec::<f32>().expect("floats");
    let target_next: Vec<f32> =
        target.q_values(view, emb, &next, plain).into_data().try_to_vec::<f32>().expect("floats");
    let y: Vec<Vec<f32>> = double_dqn_targets(batch, &online_next, &target_next, view.grid, l.gamma)
        .into_iter()
        .map(|v| vec![v])
        .collect();
    let y = rows_tensor(&y, 1, device);
    let a_hot = actions_one_hot(batch.iter().map(|t| t.action), view.grid.n_actions(), device);
    let (q_all, l_p) = if l.prediction_loss {
        let (q_all, pred) = online.q_and_prediction(view, emb, &now, &next, device);
        (q_all, cross_entropy(pred, a_hot.clone()))
    } else {
        (online.q_values(view, emb, &now, device), Tensor::zeros([1], device))
    };
    let q_sa = (q_all.clone() * a_hot).sum_dim(1); // [b, 1]
    let td = (q_sa - y).powi_scalar(2).mean().mul_scalar(0.5).reshape([1]);
    let loss = td.clone() + l_p.clone();
    let parts: [f32; 3] = [loss.clone().into_scalar(), td.into_scalar(), l_p.into_scalar()];
    let masked = q_all.inner() + mask_tensor(view.grid, &now, plain);
    let max_q: f32 = masked.max_dim(1).mean().into_scalar();
    let grads = GradientsParams::from_grads(loss.backward(), &online);
    let online = optim.step(l.learning_rate, online, grads);
    (online, UpdateFigures { parts, max_q })
}

/// Trains `start` (the behaviour-cloning policy, or a fresh one for RL only, on the training
/// device) by Double DQN with `spec`'s reward and loss; returns the best checkpoint's policy
/// (plain device) and the report. Every evaluation (each `dqn.eval_every_steps` and the last
/// update) is also a checkpoint that `opts.resume` continues from (the config checked against
/// [`DQN_RESUME`], what it was trained from against `opts.made_from`), to the bit of an
/// uninterrupted run. `opts.stop_after` stops it early, epsilon still decaying over
/// `dqn.updates`, so that a stopped run is the start of the whole one.
pub fn train_dqn(
    cfg: &ExperimentConfig,
    start: Policy,
    spec: &RlSpec,
    inputs: &DqnInputs,
    files: &PolicyFiles,
    opts: &LoopOptions,
    quiet: bool,
) -> Result<(Policy, DqnReport)> {
    let _ftz = crate::backend::FlushSubnormals::on();
    let plain = crate::backend::device(cfg.detector.backend, cfg.seed);
    let run = Run { cfg, spec, inputs, files, opts, quiet, plain: &plain };
    let device = start.devices().into_iter().next().context("the policy has parameters")?;
    let table = inputs.table;
    let fresh = || Policy::for_grid(&table.level_channels(), table.box_values, inputs.grid, &device);
    if cfg.dqn.finetune_encoder {
        run_dqn(&run, start, &|p: &Policy| p.clone(), &fresh, None)
    } else {
        // NOTE: the embeddings come from the starting encoder in eval mode and stay valid all run.
        let embeddings = embed_all(&start.valid(), inputs.table, &plain);
        let (encoder, heads) = start.into_parts();
        let encoder = encoder.valid();
        let assemble = |h: &PolicyHeads| Policy::from_parts(encoder.clone(), h.clone());
        run_dqn(&run, heads, &assemble, &|| fresh().into_parts().1, Some(&embeddings))
    }
}

/// The Double DQN targets of Eq. 4 for `batch`: `r + gamma * (1 - done) * Q_target(s', a*)` with
/// `a* = argmax` of the online values over the valid actions of s'. `online_next` and
/// `target_next` are the two networks' values of the batch's s', `[b * n_actions]` row-major.
pub fn double_dqn_targets(
    batch: &[Transition],
    online_next: &[f32],
    target_next: &[f32],
    grid: &ViewGrid,
    gamma: f32,
) -> Vec<f32> {
    batch
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let n = grid.n_actions();
            let rows = i * n..(i + 1) * n;
            let a_star = masked_argmax(&online_next[rows.clone()], &grid.valid_actions(t.next.state));
            let bootstrap = if t.done { 0.0 } else { gamma * target_next[rows][a_star.index()] };
            t.reward + bootstrap
        })
        .collect()
}

/// The columns of a DQN run's `train_log.csv`, a row every 100 updates and at each evaluation
/// (the mAPs are empty at the rows without one).
const LOG_COLUMNS: [&str; 11] = [
    "update",
    "env_steps",
    "epsilon",
    "loss",
    "td_loss",
    "prediction_loss",
    "mean_max_q",
    "episode_return",
    "validation_map",
    "test_map",
    "seconds",
];

/// The settings of one DQN run.
struct Run<'a> {
    cfg: &'a ExperimentConfig,
    spec: &'a RlSpec,
    inputs: &'a DqnInputs<'a>,
    files: &'a PolicyFiles,
    opts: &'a LoopOptions,
    quiet: bool,
    plain: &'a Device,
}

/// What a resumed DQN run's config may change ([`ExperimentConfig::check_resume`]): the other
/// policies' sections (behaviour cloning's only through the starting policy, whose weights the
/// checkpoint names in its `made_from`), where the run folder is, and what applies after
/// training. `dqn.updates` may not grow: epsilon decays over it.
pub const DQN_RESUME: ResumeRules =
    ResumeRules { free: &["name", "runs_dir", "bc", "dccl", "ablate", "record", "eval"], may_grow: &[] };

/// An episode under way and its return so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EpisodeUnderWay {
    episode: EnvState,
    #[serde(with = "f64_bits")]
    ret: f64,
}

/// A DQN checkpoint's progress (`state.json`, written after the online and target networks,
/// Adam's state and the replay buffer it completes): everything else of the loop, floats as
/// their bits. The per-row sums and returns are not in it: a checkpoint follows a log row,
/// which empties them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DqnState {
    /// Updates done.
    update: usize,
    /// The generator's state ([`rng_state`]).
    rng: Vec<u8>,
    /// The `dqn.n_envs` episodes under way.
    envs: Vec<EpisodeUnderWay>,
    /// Environment steps taken.
    env_steps: usize,
    /// The running mean of `stop_baseline: running`.
    #[serde(with = "f64_bits")]
    stop_mean: f64,
    /// The best validation figure so far and its update (its policy is `policy.bpk`).
    #[serde(with = "f64_bits")]
    best_value: f64,
    best_at: usize,
    /// The starting policy's validation figure.
    #[serde(with = "f64_bits")]
    start_validation_map: f64,
    /// Wall time so far.
    seconds: f64,
    /// What the run trains from ([`LoopOptions::made_from`]).
    made_from: BTreeMap<String, String>,
}

/// The Double DQN loop over any [`QModel`]; `to_policy` turns an eval-mode copy of the trained
/// module into the whole policy (for the protocol and the checkpoint); `fresh` makes a module
/// of the same shape to load a saved target network into.
fn run_dqn<M: QModel>(
    run: &Run,
    online: M,
    to_policy: &dyn Fn(&M) -> Policy,
    fresh: &dyn Fn() -> M,
    emb: Option<&[f32]>,
) -> Result<(Policy, DqnReport)> {
    let Run { cfg, spec, inputs, files, opts, quiet, plain } = *run;
    let q = &cfg.dqn;
    if inputs.train.is_empty() || inputs.validation.is_empty() {
        bail!("DQN needs training and validation scenarios (the split's `train` and `val`)");
    }
    let total = q.updates.min(opts.stop_after.unwrap_or(usize::MAX));
    let resume = opts.resume && files.state().exists();
    let saved: Option<DqnState> = if resume {
        // Checked before anything is written: a refused resume leaves the folder as it was.
        cfg.check_resume(&files.dir, &DQN_RESUME)?;
        let st: DqnState = crate::fsutil::read_json_file(&files.state())?;
        check_made_from(&files.state(), &st.made_from, &opts.made_from)?;
        if st.update > total {
            bail!(
                "{}: the checkpoint is at update {}, past the {total} updates asked for (--max-steps): pass \
                 --max-steps {} or more, or leave it out",
                files.state().display(),
                st.update,
                st.update
            );
        }
        if st.envs.len() != q.n_envs {
            bail!(
                "{}: {} episodes under way, expected dqn.n_envs = {}",
                files.state().display(),
                st.envs.len(),
                q.n_envs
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
    let device = online.devices().into_iter().next().context("the policy has parameters")?;
    let grid = inputs.grid;
    let env = ViewEnv::new(grid, &spec.signal, spec.reward, q);
    let mut online = online;
    // A fine-tuned encoder's target embeddings are computed at each sync when that costs fewer
    // encoder passes than the updates until the next sync would (the training scenarios' records
    // against `target_every_steps` batches of s').
    let n = grid.len();
    let train_records: Vec<usize> = inputs.train.iter().flat_map(|&k| k * n..(k + 1) * n).collect();
    let target_records =
        if emb.is_none() && train_records.len() < q.target_every_steps * q.batch_size { train_records } else { vec![] };
    let mut optim = dqn_optimizer(q.weight_decay);
    let learner = Learner {
        view: Features { table: inputs.table, grid },
        emb,
        gamma: q.gamma as f32,
        learning_rate: q.learning_rate,
        prediction_loss: spec.prediction_loss,
        device: &device,
        plain,
    };
    // The checkpoint is chosen by the protocol's own figure (mAP@0.5 of the set of final images)
    // on the val scenarios, which nothing trained on; the test split is logged beside it for the
    // curve, never used to choose.
    let val_metric = ImageMetric::Map50;
    let new_episode = |rng: &mut LoopRng| -> EnvState {
        let k = inputs.train[rng.random_range(0..inputs.train.len())];
        env.reset(k, grid.state_at(rng.random_range(0..grid.len())).expect("on the grid"))
    };
    let mut best = BestCheckpoint::default();
    let (mut rng, mut replay, mut target, mut log, st) = if let Some(st) = saved {
        online = load_module(online, &files.online())?;
        let target = TargetNet::sync(&load_module(fresh(), &files.target())?, inputs.table, &target_records, plain);
        optim = load_optimizer(optim, &files.optimizer())?;
        let replay = load_replay(&files.replay(), q.replay_capacity)?;
        let rng = rng_from_state(&st.rng, &files.state())?;
        best = BestCheckpoint { value: st.best_value, at: st.best_at };
        env.mean.set(RunningMean { mu: st.stop_mean, ..env.mean.get() });
        // Rows a killed run logged after this checkpoint are dropped.
        let log = MetricsLog::resume(&files.log(), &LOG_COLUMNS, "update", st.update)?;
        (rng, replay, target, log, st)
    } else {
        let mut rng = LoopRng::seed_from_u64(mix_seed(&[cfg.seed, DQN_DEVICE, DQN_DRAWS]));
        let target = TargetNet::sync(&online, inputs.table, &target_records, plain);
        // The start (update 0) is a candidate too: behaviour cloning never saw the val scenarios.
        let start = to_policy(&online.valid());
        let start_validation_map =
            protocol_map(start.clone(), inputs, emb, &inputs.validation, q.max_steps, val_metric, plain);
        best.offer(start_validation_map, 0, start, &files.weights())?;
        let log = MetricsLog::create(&files.log(), &LOG_COLUMNS, "update")?;
        let envs = (0..q.n_envs).map(|_| EpisodeUnderWay { episode: new_episode(&mut rng), ret: 0.0 }).collect();
        let st = DqnState {
            update: 0,
            rng: rng_state(&rng),
            envs,
            env_steps: 0,
            stop_mean: env.mean.get().mu,
            best_value: best.value,
            best_at: best.at,
            start_validation_map,
            seconds: 0.0,
            made_from: opts.made_from.clone(),
        };
        (rng, ReplayBuffer::new(q.replay_capacity), target, log, st)
    };
    crate::fsutil::write_json_atomic(&files.config(), cfg)?;
    let mut envs: Vec<(EnvState, f64)> = st.envs.iter().map(|e| (e.episode.clone(), e.ret)).collect();
    let mut env_steps = st.env_steps;

    let pb = crate::progress::bar((total - st.update) as u64, "dqn", quiet);
    let started = std::time::Instant::now();
    let elapsed = |started: &std::time::Instant| st.seconds + started.elapsed().as_secs_f64();
    let (mut returns, mut sums, mut counted) = (Vec::<f64>::new(), [0.0f64; 4], 0usize);
    for update in st.update + 1..=total {
        // Act: epsilon-greedy over the valid actions, all environments in one forward. Epsilon
        // decays over the whole run (`dqn.updates`), also when `--max-steps` stops it early.
        let frac = (update as f64 / (q.epsilon_decay_fraction * q.updates as f64).max(1.0)).min(1.0);
        let epsilon = q.epsilon_start + frac * (q.epsilon_end - q.epsilon_start);
        let online_eval = online.valid();
        let obs: Vec<Observation> = envs.iter().map(|(s, _)| env.observe(s)).collect();
        let values: Vec<f32> =
            online_eval.q_values(learner.view, emb, &obs, plain).into_data().try_to_vec::<f32>().expect("float values");
        for (i, (state, ret)) in envs.iter_mut().enumerate() {
            let valid = grid.valid_actions(state.state);
            let action = if rng.random_bool(epsilon) {
                let choices: Vec<Action> = grid.actions().iter().copied().filter(|a| valid[a.index()]).collect();
                choices[rng.random_range(0..choices.len())]
            } else {
                let n = grid.n_actions();
                masked_argmax(&values[i * n..(i + 1) * n], &valid)
            };
            let out = env.step(state, action);
            replay.push(Transition {
                obs: obs[i],
                action,
                reward: out.reward as f32,
                next: env.observe(&out.next),
                done: out.terminal(),
            });
            *ret += out.reward;
            env_steps += 1;
            if out.done {
                returns.push(*ret);
                *state = new_episode(&mut rng);
                *ret = 0.0;
            } else {
                *state = out.next;
            }
        }
        if replay.len() < q.learning_starts.max(q.batch_size) {
            pb.inc(1);
            continue;
        }
        // Learn: Double DQN target from the online argmax (valid actions of s') and the target net.
        let batch = replay.sample(q.batch_size, &mut rng);
        let (next_online, UpdateFigures { parts, max_q }) =
            learn(online, &online_eval, &target, &mut optim, &learner, &batch);
        check_finite(parts[0], |loss| {
            format!(
                "the DQN loss became {loss} at update {update}; the best checkpoint is kept in {}",
                files.dir.display()
            )
        })?;
        online = next_online;
        for (s, v) in sums.iter_mut().zip([parts[0], parts[1], parts[2], max_q]) {
            *s += v as f64;
        }
        counted += 1;
        if update % q.target_every_steps == 0 {
            target = TargetNet::sync(&online, inputs.table, &target_records, plain);
        }
        // Log; every eval_every_steps also the validation (and test) mAP, keeping the best.
        let evaluate = update % q.eval_every_steps == 0 || update == total;
        if update % 100 == 0 || evaluate {
            // Not measured at this row: an empty cell in the log.
            let (mut val, mut test) = (None, None);
            if evaluate {
                let eval = to_policy(&online.valid());
                let v = protocol_map(eval.clone(), inputs, emb, &inputs.validation, q.max_steps, val_metric, plain);
                let t = protocol_map(eval.clone(), inputs, emb, &inputs.test, q.max_steps, ImageMetric::Map50, plain);
                best.offer(v, update, eval, &files.weights())?;
                crate::progress::say(
                    &pb,
                    quiet,
                    format!(
                        "update {update}: validation mAP {v:.4} (best {:.4} at {}), test mAP {t:.4}",
                        best.value, best.at
                    ),
                );
                (val, test) = (Some(v), Some(t));
            }
            let c = counted.max(1) as f64;
            let ret = (!returns.is_empty()).then(|| returns.iter().sum::<f64>() / returns.len() as f64);
            log.row(&[
                update.into(),
                env_steps.into(),
                Cell::fixed(epsilon, 4),
                (sums[0] / c).into(),
                (sums[1] / c).into(),
                (sums[2] / c).into(),
                (sums[3] / c).into(),
                ret.into(),
                val.into(),
                test.into(),
                Cell::fixed(elapsed(&started), 1),
            ])?;
            pb.set_message(format!("loss {:.3} Q {:.2}", sums[0] / c, sums[3] / c));
            (sums, counted) = ([0.0; 4], 0);
            returns.clear();
            if evaluate && opts.checkpoints {
                // Checkpoint: the networks, Adam and the replay, then the state that says they
                // are complete.
                save_module_atomic(online.clone(), &files.online())?;
                save_module_atomic(target.net.clone(), &files.target())?;
                save_optimizer_atomic(&optim, &files.optimizer())?;
                save_replay(&replay, &files.replay())?;
                let state = DqnState {
                    update,
                    rng: rng_state(&rng),
                    envs: envs.iter().map(|(e, r)| EpisodeUnderWay { episode: e.clone(), ret: *r }).collect(),
                    env_steps,
                    stop_mean: env.mean.get().mu,
                    best_value: best.value,
                    best_at: best.at,
                    start_validation_map: st.start_validation_map,
                    seconds: elapsed(&started),
                    made_from: opts.made_from.clone(),
                };
                crate::fsutil::write_json_atomic(&files.state(), &state)?;
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let seconds = elapsed(&started);
    let fresh = Policy::for_grid(&inputs.table.level_channels(), inputs.table.box_values, grid, plain);
    let best_policy = load_module(fresh, &files.weights())?;
    let report = DqnReport {
        updates: total,
        env_steps,
        finetune_encoder: emb.is_none(),
        prediction_loss: spec.prediction_loss,
        reward: match spec.reward {
            Reward::Eq5 { .. } => "eq5".into(),
        },
        validation_metric: val_metric.label().into(),
        best_update: best.at,
        best_validation_map: best.value,
        start_validation_map: st.start_validation_map,
        seconds,
        updates_per_s: total as f64 / seconds.max(1e-9),
    };
    Ok((best_policy, report))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::grid::CameraState;
    use crate::metrics::{Detection, GtBox};

    #[test]
    fn double_dqn_target_by_hand() {
        // A 2 x 1 x 2 grid without wrap: at (0, 0, 0) left, down, up and forward are invalid.
        let grid = ViewGrid {
            longitudes_deg: vec![0.0, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![45.0],
            distances_m: vec![40.0, 80.0],
            nadir: false,
            brightness: Vec::new(),
        };
        let corner = Observation { record: 0, state: CameraState::new(0, 0, 0), history: [None; 3] };
        let t = |reward, done| Transition { obs: corner, action: Action::Right, reward, next: corner, done };
        let batch = [t(1.0, false), t(-1.0, true)];
        // Online values of s': `left` (invalid there) is the largest; of the valid ones (right,
        // backward, stop) `backward` wins. The target net's value of `backward` is 0.5, of `left` 9.
        let mut online = vec![0.0f32; 14];
        online[Action::Left.index()] = 5.0;
        online[Action::Backward.index()] = 2.0;
        online[Action::Right.index()] = 1.0;
        let mut target = vec![0.0f32; 14];
        target[Action::Left.index()] = 9.0;
        target[Action::Backward.index()] = 0.5;
        target[Action::Right.index()] = 3.0; // the target net's own max is not used: Double DQN
        let y = double_dqn_targets(&batch, &online, &target, &grid, 0.9);
        assert!((y[0] - (1.0 + 0.9 * 0.5)).abs() < 1e-6, "{y:?}");
        assert_eq!(y[1], -1.0, "no bootstrap at a terminal");
    }

    #[test]
    fn the_target_network_only_changes_at_sync() {
        let _rng = crate::backend::rng_lock();
        let dev = crate::backend::training_device(crate::backend::BackendKind::Flex, 5);
        let grid = ViewGrid::carla_aod();
        let (c, h, w) = (4, 4, 4);
        let table =
            FeatureTable::from_parts((c, h, w), 100, (0..2 * 64).map(|i| (i % 7) as f32).collect(), vec![0.1; 200]);
        let obs: Vec<Observation> =
            (0..2).map(|r| Observation { record: r, state: CameraState::new(r, 1, 2), history: [None; 3] }).collect();
        let mut online = Policy::for_grid(&[c], 100, &grid, &dev);
        let target = online.valid();
        let plain = target.devices()[0].clone();
        let values =
            |p: &Policy| p.forward(&batch_input(&table, &grid, &obs, &plain)).into_data().try_to_vec::<f32>().unwrap();
        let before = values(&target);
        // An optimizer step on the online network (training mode: BatchNorm statistics move too).
        let mut optim = AdamConfig::new().init();
        for _ in 0..3 {
            let q = online.forward(&batch_input(&table, &grid, &obs, &dev));
            let grads = GradientsParams::from_grads(q.powi_scalar(2).mean().backward(), &online);
            online = optim.step(1e-2, online, grads);
        }
        assert_eq!(values(&target), before, "the target is an independent snapshot");
        let synced = online.valid();
        assert_ne!(values(&synced), before, "the online network moved");
        assert_eq!(values(&synced), values(&online.valid()));
    }

    #[test]
    fn a_fine_tuned_targets_precomputed_embeddings_give_its_values_until_the_next_sync() {
        let _rng = crate::backend::rng_lock();
        let dev = crate::backend::training_device(crate::backend::BackendKind::Flex, 6);
        let grid = ViewGrid::carla_aod();
        let (c, h, w) = (4, 4, 4);
        let table = FeatureTable::from_parts(
            (c, h, w),
            100,
            (0..3 * 64).map(|i| (i % 11) as f32 * 0.1).collect(),
            vec![0.1; 300],
        );
        let obs: Vec<Observation> =
            (0..3).map(|r| Observation { record: r, state: CameraState::new(r, 1, 2), history: [None; 3] }).collect();
        let mut online = Policy::for_grid(&[c], 100, &grid, &dev);
        let plain = online.valid().devices()[0].clone();
        let view = Features { table: &table, grid: &grid };
        let values =
            |t: &TargetNet<Policy>| t.q_values(view, None, &obs, &plain).into_data().try_to_vec::<f32>().unwrap();
        let encoded = values(&TargetNet::sync(&online, &table, &[], &plain)); // encodes every batch
        let cached = TargetNet::sync(&online, &table, &[0, 1, 2], &plain);
        let before = values(&cached);
        let scale = encoded.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let gap = encoded.iter().zip(&before).fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(gap <= 1e-5 * scale.max(1.0), "precomputed embeddings give the encoded values: gap {gap}");
        // Updates move the online network, not the snapshot.
        let learner = Learner {
            view,
            emb: None,
            gamma: 0.9,
            learning_rate: 1e-2,
            prediction_loss: true,
            device: &dev,
            plain: &plain,
        };
        let batch: Vec<Transition> = (0..2)
            .map(|i| Transition { obs: obs[i], action: Action::Stop, reward: 1.0, next: obs[i + 1], done: false })
            .collect();
        let mut optim = dqn_optimizer(0.0);
        for _ in 0..3 {
            let eval = online.valid();
            online = learn(online, &eval, &cached, &mut optim, &learner, &batch).0;
        }
        assert_eq!(values(&cached), before, "fixed between syncs");
        assert_ne!(
            values(&TargetNet::sync(&online, &table, &[0, 1, 2], &plain)),
            before,
            "a sync takes the new weights"
        );
    }

    /// One detection per view scoring `scores[i]`; only the last view's box hits the ground truth
    /// `[0, 0, 10, 10]`.
    pub(crate) fn one_hit_at_the_end(scores: &[f64]) -> Vec<Vec<Detection>> {
        let last = scores.len() - 1;
        let bbox = |i: usize| if i == last { [0.0, 0.0, 10.0, 10.0] } else { [30.0, 30.0, 10.0, 10.0] };
        scores.iter().enumerate().map(|(i, &v)| vec![Detection { class: 0, bbox: bbox(i), score: v }]).collect()
    }

    /// Trains DQN for `updates` on four views in a row of `grid` (its states in order), M
    /// rising along the row, each record's features carrying its index; the greedy action from
    /// the first view, with the report.
    fn greedy_after_training_on_a_row(grid: &ViewGrid, updates: usize) -> (Action, DqnReport) {
        let _rng = crate::backend::rng_lock();
        assert_eq!(grid.len(), 4);
        let m = vec![0.0, 0.3, 0.6, 0.9];
        let (c, h, w) = (2, 4, 4);
        let features: Vec<f32> =
            (0..4).flat_map(|r| (0..c * h * w).map(move |i| (r as f32 - 1.5) * (i % 3) as f32)).collect();
        let table = FeatureTable::from_parts((c, h, w), 100, features, vec![0.0; 400]);
        let gt = GtBox { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], crowd: false };
        let gts = vec![vec![gt]; 4];
        // Only the best view's box hits, so the protocol's set mAP (the checkpoint's figure) rises
        // with the share of episodes that end there.
        let dets = one_hit_at_the_end(&m);
        let inputs = DqnInputs {
            table: &table,
            grid,
            world: EvalWorld { grid, gts: &gts, dets: &dets, matrix: &m, n_classes: 1 },
            train: vec![0],
            validation: vec![0],
            test: vec![],
            policy: crate::config::PolicyConfig::default(),
            levels: &[crate::cache::LevelShape { stride: 8, channels: c, height: h, width: w }],
        };
        let mut cfg = ExperimentConfig::default();
        cfg.dqn.updates = updates;
        cfg.dqn.learning_starts = 200;
        cfg.dqn.eval_every_steps = 500;
        cfg.dqn.target_every_steps = 100;
        cfg.dqn.max_steps = 5;
        // The hand-made M is the signal (every detection here is exact, so mAP@[.5:.95] would be 1 everywhere).
        cfg.environment.metric = ImageMetric::Map50;
        let dev = crate::backend::training_device(cfg.detector.backend, 3);
        let bc = Policy::for_grid(&[c], 100, grid, &dev);
        let dir = tempfile::tempdir().unwrap();
        let files = PolicyFiles::new(dir.path());
        let spec = RlSpec::paper(&cfg, &inputs.world);
        let (policy, report) = train_dqn(&cfg, bc, &spec, &inputs, &files, &LoopOptions::default(), true).unwrap();
        assert!(files.weights().exists() && files.log().exists());
        assert_eq!((report.updates, report.finetune_encoder), (updates, false));
        let plain = crate::backend::device(cfg.detector.backend, 0);
        let emb = embed_all(&policy, &table, &plain);
        let start = grid.state_at(0).unwrap();
        let obs = [Observation { record: 0, state: start, history: [None; 3] }];
        let q: Vec<f32> = policy
            .head(embedding_tensor(&emb, 256, &obs, &plain), &side_input(&table, grid, &obs, &plain))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(q.len(), grid.n_actions());
        assert!((0.0..=1.0).contains(&report.best_validation_map));
        assert!(report.best_validation_map >= report.start_validation_map, "the start is a candidate");
        assert_eq!(report.best_update % 500, 0, "a checkpoint is the start or an evaluation's");
        (masked_argmax(&q, &grid.valid_actions(start)), report)
    }

    /// Four longitudes in a row, at one latitude and distance.
    pub(crate) fn row_of_four() -> ViewGrid {
        ViewGrid {
            longitudes_deg: vec![0.0, 30.0, 60.0, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![45.0],
            distances_m: vec![60.0],
            nadir: false,
            brightness: Vec::new(),
        }
    }

    #[test]
    fn double_dqn_learns_to_move_toward_the_better_views() {
        // Greedy from the worst view: move right, toward the better ones.
        assert_eq!(greedy_after_training_on_a_row(&row_of_four(), 1500).0, Action::Right);
    }

    #[test]
    fn on_a_space_with_brightness_levels_dqn_learns_to_brighten() {
        // One view, four brightness levels, M rising with brightness: nine outputs, and the
        // greedy choice from the darkest is `brighter`.
        let grid = ViewGrid {
            longitudes_deg: vec![0.0],
            wrap_longitude: false,
            latitudes_deg: vec![45.0],
            distances_m: vec![60.0],
            nadir: false,
            brightness: vec![0.4, 0.6, 0.8, 1.0],
        };
        assert_eq!(grid.n_actions(), 9);
        assert_eq!(greedy_after_training_on_a_row(&grid, 1000).0, Action::Brighter);
    }
}

#[cfg(test)]
mod resume_tests {
    //! `--resume` of DQN: a run stopped at a checkpoint and resumed ends as an uninterrupted
    //! one (weights, best checkpoint, log, state and report), with the encoder frozen and
    //! fine-tuned (whose BatchNorm statistics and target embeddings must come back too); a
    //! changed setting or starting policy is refused, and a fresh start leaves no earlier
    //! checkpoint to resume.

    use super::tests::{one_hit_at_the_end, row_of_four};
    use super::*;
    use crate::config::StopBaseline;
    use crate::metrics::GtBox;
    use crate::train::checkpoint::test_support::{
        assert_unchanged, kill_after_checkpoint, log_without_seconds, snapshot,
    };
    use crate::training::tensor_digest;

    /// Four views in a row, M rising along it, each record's features carrying its index.
    struct Toy {
        grid: ViewGrid,
        table: FeatureTable,
        gts: Vec<Vec<GtBox>>,
        dets: Vec<Vec<crate::metrics::Detection>>,
        m: Vec<f64>,
    }

    impl Toy {
        fn new() -> Self {
            let m = vec![0.0, 0.3, 0.6, 0.9];
            let (c, h, w) = (2, 4, 4);
            let features: Vec<f32> =
                (0..4).flat_map(|r| (0..c * h * w).map(move |i| (r as f32 - 1.5) * (i % 3) as f32)).collect();
            let gt = GtBox { class: 0, bbox: [0.0, 0.0, 10.0, 10.0], crowd: false };
            Self {
                grid: row_of_four(),
                table: FeatureTable::from_parts((c, h, w), 100, features, vec![0.0; 400]),
                gts: vec![vec![gt]; 4],
                dets: one_hit_at_the_end(&m),
                m,
            }
        }

        fn inputs(&self) -> DqnInputs<'_> {
            let grid = &self.grid;
            DqnInputs {
                table: &self.table,
                grid,
                world: EvalWorld { grid, gts: &self.gts, dets: &self.dets, matrix: &self.m, n_classes: 1 },
                train: vec![0],
                validation: vec![0],
                test: vec![0],
                policy: crate::config::PolicyConfig::default(),
                levels: &[crate::cache::LevelShape { stride: 8, channels: 2, height: 4, width: 4 }],
            }
        }

        /// `updates` updates from the fourth (48 transitions from 16 episodes at a time), the
        /// target synced every 70, an evaluation every 100 (a fine-tuned encoder's update costs
        /// far more: every 28 and 40); a replay buffer that wraps; the
        /// running-mean stop baseline from 0 at a rate that keeps it moving all run (it takes
        /// in about 20 values an update), so a resumed run that lost it would reward otherwise.
        fn config(updates: usize, finetune_encoder: bool) -> ExperimentConfig {
            let mut cfg = ExperimentConfig::default();
            let q = &mut cfg.dqn;
            let (target, eval) = if finetune_encoder { (28, 40) } else { (70, 100) };
            (q.updates, q.learning_starts, q.target_every_steps, q.eval_every_steps) = (updates, 48, target, eval);
            // A fine-tuned update runs the encoder's backward pass: 8 transitions keep it short.
            q.batch_size = if finetune_encoder { 8 } else { q.batch_size };
            (q.replay_capacity, q.max_steps, q.finetune_encoder) = (2000, 5, finetune_encoder);
            (q.stop_baseline, q.stop_mean_start, q.stop_mean_rate) = (StopBaseline::Running, 0.0, 0.0005);
            q.epsilon_start = 0.5;
            cfg.environment.metric = ImageMetric::Map50;
            cfg
        }

        /// DQN from a fresh policy (the same for every call with `cfg`'s seed).
        fn train(&self, cfg: &ExperimentConfig, files: &PolicyFiles, opts: &LoopOptions) -> Result<DqnReport> {
            let dev = crate::backend::training_device(cfg.detector.backend, cfg.seed + 3);
            let start = Policy::for_grid(&[2], 100, &self.grid, &dev);
            let inputs = self.inputs();
            let spec = RlSpec::paper(cfg, &inputs.world);
            train_dqn(cfg, start, &spec, &inputs, files, opts, true).map(|(_, r)| r)
        }
    }

    /// What a report says, without its timing.
    fn figures(r: &DqnReport) -> String {
        serde_json::to_string(&DqnReport { seconds: 0.0, updates_per_s: 0.0, ..r.clone() }).unwrap()
    }

    fn made_from(start: &str) -> BTreeMap<String, String> {
        BTreeMap::from([("cache".to_string(), "c".to_string()), ("start".to_string(), start.to_string())])
    }

    /// Stops a run at its first checkpoint, kills it after a row more and half another,
    /// checks the refusals, resumes it and compares it with an uninterrupted run.
    fn stopped_and_resumed_matches_uninterrupted(finetune_encoder: bool, updates: usize) {
        let _rng = crate::backend::rng_lock();
        let toy = Toy::new();
        let cfg = Toy::config(updates, finetune_encoder);
        let dir = tempfile::tempdir().unwrap();
        let files = |name: &str| PolicyFiles::new(&dir.path().join(name));
        let opts =
            |resume, stop_after| LoopOptions { resume, stop_after, made_from: made_from("s1"), checkpoints: true };
        let whole = files("whole");
        let uninterrupted = toy.train(&cfg, &whole, &opts(false, None)).unwrap();
        assert_eq!(uninterrupted.finetune_encoder, finetune_encoder);

        // At the first checkpoint the target is 30 updates old (12 fine-tuned): it must come
        // from its file.
        let at = cfg.dqn.eval_every_steps;
        let killed = files("killed");
        toy.train(&cfg, &killed, &opts(false, Some(at))).unwrap();
        kill_after_checkpoint(&killed, b"200,3200,0.1,1,1,0,1,0.5,,,1.0\n300,48");

        // Refused, naming why, and nothing in the folder moves: a setting that changes the
        // result, a longer run (epsilon decays over dqn.updates), a budget short of the
        // checkpoint, another starting policy.
        let names = ["config.json", "state.json", "train_log.csv", "metrics.json", "replay.json", "online.bpk"];
        let before = snapshot(&killed, &names);
        let mut changed = cfg.clone();
        changed.dqn.learning_rate = 2.0 * cfg.dqn.learning_rate;
        changed.environment.metric = ImageMetric::Map50To95;
        let err = toy.train(&changed, &killed, &opts(true, None)).unwrap_err().to_string();
        assert!(err.starts_with(&format!("cannot resume {}: ", killed.dir.display())), "{err}");
        assert!(err.contains("dqn.learning_rate was") && err.contains("environment.metric was"), "{err}");
        let mut longer = cfg.clone();
        longer.dqn.updates = updates + 100;
        let err = toy.train(&longer, &killed, &opts(true, None)).unwrap_err().to_string();
        assert!(err.contains(&format!("dqn.updates was {updates} when the checkpoint was made")), "{err}");
        let err = toy.train(&cfg, &killed, &opts(true, Some(at / 2))).unwrap_err().to_string();
        let past = format!("the checkpoint is at update {at}, past the {} updates asked for", at / 2);
        assert!(err.contains(&past), "{err}");
        let other = LoopOptions { made_from: made_from("s2"), ..opts(true, None) };
        let err = toy.train(&cfg, &killed, &other).unwrap_err().to_string();
        assert!(err.contains("trained from start s1") && err.contains("start s2 now"), "{err}");
        assert_unchanged(&killed, &before);

        // Another policy's setting does not matter: resumed, the run ends as the uninterrupted one.
        let mut later = cfg.clone();
        (later.bc.learning_rate, later.dccl.learning_rate) = (0.5, 0.5);
        let resumed = toy.train(&later, &killed, &opts(true, None)).unwrap();
        assert_eq!(figures(&resumed), figures(&uninterrupted));
        assert_eq!(log_without_seconds(&killed), log_without_seconds(&whole), "the log holds one run's rows");
        for (f, w) in [(killed.weights(), whole.weights()), (killed.online(), whole.online())] {
            assert_eq!(tensor_digest(&f).unwrap(), tensor_digest(&w).unwrap(), "{}", f.display());
        }
        let state = |files: &PolicyFiles| {
            let s: DqnState = crate::fsutil::read_json_file(&files.state()).unwrap();
            DqnState { seconds: 0.0, ..s }
        };
        assert_eq!(state(&killed), state(&whole));
        assert_eq!(std::fs::read(killed.replay()).unwrap(), std::fs::read(whole.replay()).unwrap());
    }

    #[test]
    fn a_stopped_run_resumed_matches_an_uninterrupted_one_and_a_changed_setting_or_start_is_refused() {
        stopped_and_resumed_matches_uninterrupted(false, 300);
    }

    #[test]
    fn a_fine_tuned_run_resumed_matches_an_uninterrupted_one() {
        // Evaluations at 40 and 60, syncs at 28 and 56.
        stopped_and_resumed_matches_uninterrupted(true, 60);
    }

    #[test]
    fn a_fresh_start_stopped_before_its_first_checkpoint_leaves_no_earlier_checkpoint_to_resume() {
        let _rng = crate::backend::rng_lock();
        let toy = Toy::new();
        let mut cfg = Toy::config(100, false);
        let dir = tempfile::tempdir().unwrap();
        let files = PolicyFiles::new(&dir.path().join("dqn"));
        let run = |cfg: &ExperimentConfig, files: &PolicyFiles, resume, stop_after| {
            figures(
                &toy.train(
                    cfg,
                    files,
                    &LoopOptions { resume, stop_after, checkpoints: true, ..LoopOptions::default() },
                )
                .unwrap(),
            )
        };
        let earlier = run(&cfg, &files, false, None);
        assert!(files.state().exists());
        // A new run from the beginning in the same folder (of another seed: what a changed
        // cache gives when nothing names it), stopped before its first checkpoint as a kill
        // would stop it: the earlier run's marker must be gone.
        cfg.seed = 7;
        run(&cfg, &files, false, Some(0));
        assert!(!files.state().exists(), "the earlier run's checkpoint marker is still there to resume");
        let continued = run(&cfg, &files, true, None);
        let fresh = run(&cfg, &PolicyFiles::new(&dir.path().join("fresh")), false, None);
        assert_eq!(continued, fresh);
        assert_ne!(continued, earlier);
    }
}
