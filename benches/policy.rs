//! Policy speed (the paper's Tables III and V) and the policy's training steps, each through the
//! library function the training loops call, on a synthetic feature table of the default shape
//! (64 x 16 x 20 per record, two scenarios of the CARLA-AOD grid):
//! - `policy/decide_batch1_levels{1,5,5_resized}`, `policy/decide_batch16`,
//!   `policy/decide_batch256`: one decision (eval mode), at batch 1 for 1 and 5 FPN levels (a
//!   branch of the encoder per level; P4 to P7 at their own sizes, or resized to P3's);
//! - `policy/encode_batch128`: the encoder alone on 128 records (embedding a table);
//! - `policy/bc_step_batch16`: one behaviour-cloning step (`train::bc::bc_step`: F_t and
//!   F_{t+1} encoded in one pass, L_BC + L_P, Adam with weight decay 0.01); `..._levels5` and
//!   `..._levels5_resized` the same with five levels (the layers ablation's last row);
//! - `policy/dqn_update_finetune_batch16`: one fine-tuned Double DQN update as `run_dqn` makes
//!   it: the epsilon-greedy forward of 16 environments, then `train::dqn::learn` (the online
//!   argmax on s', the target's values from its embeddings computed at the sync, the loss on
//!   F_t and F_{t+1} in one pass, Adam); `..._target_encoded` encodes s' through the target
//!   network every update instead (the loop before the target's embeddings were cached);
//! - `policy/dqn_update_frozen_batch16`: the default frozen-encoder update (heads only);
//! - `policy/dccl_decide_batch1`: one DCCL decision (five towers on P3 to P7 at their own
//!   sizes, eval mode), `policy/dccl_update_batch24`: one DCCL step as `train_dccl` makes it
//!   (the greedy forward of its one environment, then `train::dccl::dccl_update`: the online
//!   argmax on s', the target's values from its tower outputs computed at the sync, the loss,
//!   backward through the five towers, Adam).
//!
//! `RAYON_NUM_THREADS=N cargo bench --bench policy`; `tools/torch_policy_step.py --threads N`
//! times the same steps in PyTorch.

use aod::backend::{BackendKind, device, training_device};
use aod::cache::LevelShape;
use aod::config::{BcConfig, DcclConfig};
use aod::eval::EvalWorld;
use aod::grid::{Action, ViewGrid};
use aod::policy::dccl::{DcclNet, DcclTable};
use aod::policy::input::{FeatureTable, Observation, push_history};
use aod::policy::net::{HISTORY, Policy, PolicyInput};
use aod::train::bc::{BcSample, bc_optimizer, bc_step};
use aod::train::dccl::{DcclInputs, DcclTarget, dccl_optimizer, dccl_update};
use aod::train::dqn::{Features, Learner, QModel, TargetNet, dqn_optimizer, embed_all, learn};
use aod::train::replay::Transition;
use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

const CHANNELS: usize = 64;
const HEIGHT: usize = 16;
const WIDTH: usize = 20;
const SCENARIOS: usize = 2;

/// P3 to P7 of a 128 x 160 image: height and width.
const LEVEL_SIZES: [(usize, usize); 5] = [(16, 20), (8, 10), (4, 5), (2, 3), (1, 2)];

/// The shapes of `levels` levels, at their own sizes or (`resized`) all at P3's.
fn shapes(levels: usize, resized: bool) -> Vec<LevelShape> {
    LEVEL_SIZES[..levels]
        .iter()
        .enumerate()
        .map(|(l, &(h, w))| {
            let (height, width) = if resized { (HEIGHT, WIDTH) } else { (h, w) };
            LevelShape { stride: 8 << l, channels: CHANNELS, height, width }
        })
        .collect()
}

fn input(b: usize, shapes: &[LevelShape], dev: &Device) -> PolicyInput {
    PolicyInput {
        features: shapes
            .iter()
            .map(|s| Tensor::random([b, s.channels, s.height, s.width], Distribution::Normal(0.0, 1.0), dev))
            .collect(),
        boxes: Tensor::zeros([b, 100], dev),
        camera: Tensor::zeros([b, 29], dev),
        history: Tensor::zeros([b, HISTORY * 7], dev),
    }
}

/// Two scenarios' records of standard-normal F_t (burn's generator) and zero D_t.
fn table(grid: &ViewGrid) -> FeatureTable {
    table_of(grid, shapes(1, false))
}

/// [`table`] with levels of `shapes`.
fn table_of(grid: &ViewGrid, shapes: Vec<LevelShape>) -> FeatureTable {
    let records = SCENARIOS * grid.len();
    let dev = device(BackendKind::Flex, 3);
    let features: Vec<Vec<f32>> = shapes
        .iter()
        .map(|s| {
            let t = Tensor::<4>::random([records, s.channels, s.height, s.width], Distribution::Normal(0.0, 1.0), &dev);
            t.into_data().try_to_vec().expect("f32 features")
        })
        .collect();
    FeatureTable::from_levels(shapes, 100, features, vec![0.0; records * 100])
}

/// A random observation: a record, its state and a history of three random actions.
fn observation(grid: &ViewGrid, rng: &mut StdRng) -> Observation {
    let i = rng.random_range(0..grid.len());
    let mut history = [None; HISTORY];
    for _ in 0..HISTORY {
        history = push_history(&history, Action::ALL[rng.random_range(0..Action::COUNT)]);
    }
    Observation {
        record: rng.random_range(0..SCENARIOS) * grid.len() + i,
        state: grid.state_at(i).expect("on the grid"),
        history,
    }
}

/// A random valid action from `obs` and the observation it leads to.
fn transition(grid: &ViewGrid, obs: Observation, rng: &mut StdRng) -> (Action, Observation) {
    let valid = grid.valid_actions(obs.state);
    let choices: Vec<Action> = Action::ALL.into_iter().filter(|a| valid[a.index()]).collect();
    let action = choices[rng.random_range(0..choices.len())];
    let next_state = grid.step(obs.state, action).expect("a valid action");
    let scenario_start = obs.record / grid.len() * grid.len();
    let next = Observation {
        record: scenario_start + grid.index_of(next_state).expect("on the grid"),
        state: next_state,
        history: push_history(&obs.history, action),
    };
    (action, next)
}

fn bench_inference(c: &mut Criterion) {
    let dev = device(BackendKind::Flex, 0);
    for (name, levels, resized) in [("levels1", 1, false), ("levels5", 5, false), ("levels5_resized", 5, true)] {
        let p = Policy::new(&vec![CHANNELS; levels], 100, 29, aod::grid::Action::COUNT, &dev);
        let one = input(1, &shapes(levels, resized), &dev);
        c.bench_function(&format!("policy/decide_batch1_{name}"), |b| b.iter(|| p.forward(&one).into_data()));
    }
    let p = Policy::new(&[CHANNELS], 100, 29, aod::grid::Action::COUNT, &dev);
    for batch in [16, 256] {
        let many = input(batch, &shapes(1, false), &dev);
        c.bench_function(&format!("policy/decide_batch{batch}"), |b| b.iter(|| p.forward(&many).into_data()));
    }
    let x = input(128, &shapes(1, false), &dev).features;
    c.bench_function("policy/encode_batch128", |b| b.iter(|| p.encode(x.clone()).into_data()));
}

fn bench_bc(c: &mut Criterion) {
    let grid = ViewGrid::carla_aod();
    let mut rng = StdRng::seed_from_u64(1);
    let samples: Vec<BcSample> = (0..16)
        .map(|_| {
            let obs = observation(&grid, &mut rng);
            let (action, next) = transition(&grid, obs, &mut rng);
            BcSample { obs, next_record: next.record, action }
        })
        .collect();
    let refs: Vec<&BcSample> = samples.iter().collect();
    let ad = training_device(BackendKind::Flex, 0);
    let cfg = BcConfig::default();
    for (name, levels, resized) in [("", 1, false), ("_levels5", 5, false), ("_levels5_resized", 5, true)] {
        let table = table_of(&grid, shapes(levels, resized));
        let mut optim = bc_optimizer(&cfg);
        let mut model = Some(Policy::new(&vec![CHANNELS; levels], 100, 29, aod::grid::Action::COUNT, &ad));
        c.bench_function(&format!("policy/bc_step_batch16{name}"), |b| {
            b.iter(|| {
                let (next, _) = bc_step(
                    model.take().expect("a policy"),
                    &mut optim,
                    cfg.learning_rate,
                    &table,
                    &grid,
                    &refs,
                    &[],
                    &ad,
                );
                model = Some(next);
            })
        });
    }
}

fn bench_dqn(c: &mut Criterion) {
    let grid = ViewGrid::carla_aod();
    let mut rng = StdRng::seed_from_u64(2);
    let table = table(&grid);
    let view = Features { table: &table, grid: &grid };
    let envs: Vec<Observation> = (0..16).map(|_| observation(&grid, &mut rng)).collect();
    let batch: Vec<Transition> = (0..16)
        .map(|_| {
            let obs = observation(&grid, &mut rng);
            let (action, next) = transition(&grid, obs, &mut rng);
            Transition { obs, action, reward: 1.0, next, done: action == Action::Stop }
        })
        .collect();
    let plain = device(BackendKind::Flex, 0);
    let ad = training_device(BackendKind::Flex, 0);
    let all: Vec<usize> = (0..table.len()).collect();
    let learner = Learner {
        view,
        emb: None,
        gamma: 0.98,
        learning_rate: 1e-3,
        prediction_loss: true,
        device: &ad,
        plain: &plain,
    };
    for (name, precompute) in
        [("policy/dqn_update_finetune_batch16", true), ("policy/dqn_update_finetune_batch16_target_encoded", false)]
    {
        let online = Policy::new(&[CHANNELS], 100, 29, aod::grid::Action::COUNT, &ad);
        let target = TargetNet::sync(&online, &table, if precompute { &all } else { &[] }, &plain);
        let mut optim = dqn_optimizer(0.01);
        let mut model = Some(online);
        c.bench_function(name, |b| {
            b.iter(|| {
                let online = model.take().expect("a policy");
                let online_eval = online.valid();
                let acted = online_eval.q_values(view, None, &envs, &plain).into_data();
                std::hint::black_box(acted);
                let (next, _) = learn(online, &online_eval, &target, &mut optim, &learner, &batch);
                model = Some(next);
            })
        });
    }

    // The default: the encoder frozen, its embeddings computed once, the heads trained.
    let start = Policy::new(&[CHANNELS], 100, 29, aod::grid::Action::COUNT, &ad);
    let emb = embed_all(&start.valid(), &table, &plain);
    let (_, heads) = start.into_parts();
    let target = TargetNet::sync(&heads, &table, &[], &plain);
    let frozen = Learner { emb: Some(&emb), ..learner };
    let mut optim = dqn_optimizer(0.01);
    let mut model = Some(heads);
    c.bench_function("policy/dqn_update_frozen_batch16", |b| {
        b.iter(|| {
            let online = model.take().expect("heads");
            let online_eval = online.valid();
            std::hint::black_box(online_eval.q_values(view, Some(&emb), &envs, &plain).into_data());
            let (next, _) = learn(online, &online_eval, &target, &mut optim, &frozen, &batch);
            model = Some(next);
        })
    });
}

/// The default benchmark's FPN levels P3 to P7 (64 channels, 160 x 128 images).
fn dccl_shapes() -> Vec<LevelShape> {
    [(8, 16, 20), (16, 8, 10), (32, 4, 5), (64, 2, 3), (128, 1, 2)]
        .map(|(stride, height, width)| LevelShape { stride, channels: CHANNELS, height, width })
        .to_vec()
}

fn bench_dccl(c: &mut Criterion) {
    let grid = ViewGrid::carla_aod();
    let mut rng = StdRng::seed_from_u64(3);
    let shapes = dccl_shapes();
    let records = SCENARIOS * grid.len();
    let maker = device(BackendKind::Flex, 4);
    let levels: Vec<Vec<f32>> = shapes
        .iter()
        .map(|s| {
            let t =
                Tensor::<4>::random([records, s.channels, s.height, s.width], Distribution::Normal(0.0, 1.0), &maker);
            t.into_data().try_to_vec().expect("f32 maps")
        })
        .collect();
    let table = DcclTable::from_parts(shapes.clone(), levels, records);
    let plain = device(BackendKind::Flex, 0);
    let ad = training_device(BackendKind::Flex, 0);
    let one = [observation(&grid, &mut rng)];
    let fresh = DcclNet::new(&shapes, 29, aod::grid::Action::COUNT, &plain);
    c.bench_function("policy/dccl_decide_batch1", |b| {
        b.iter(|| fresh.q_values(&table, &grid, &one, &plain).into_data())
    });

    let batch: Vec<Transition> = (0..24)
        .map(|_| {
            let obs = observation(&grid, &mut rng);
            let (action, next) = transition(&grid, obs, &mut rng);
            Transition { obs, action, reward: 1.0, next, done: action == Action::Stop }
        })
        .collect();
    let all: Vec<usize> = (0..records).collect();
    let online = DcclNet::new(&shapes, 29, aod::grid::Action::COUNT, &ad);
    let target = DcclTarget::sync(&online, &table, &all, &plain);
    let cfg = DcclConfig::default();
    let gts = vec![Vec::new(); records];
    let dets = vec![Vec::new(); records];
    let zeros = vec![0.0; records];
    let inputs = DcclInputs {
        table: &table,
        grid: &grid,
        world: EvalWorld { grid: &grid, gts: &gts, dets: &dets, matrix: &zeros, n_classes: 1 },
        benefit: &zeros,
        train: vec![0, 1],
        validation: vec![],
        test: vec![],
    };
    let mut optim = dccl_optimizer();
    let mut model = Some(online);
    c.bench_function("policy/dccl_update_batch24", |b| {
        b.iter(|| {
            let online = model.take().expect("a network");
            let online_eval = online.valid();
            std::hint::black_box(online_eval.q_values(&table, &grid, &one, &plain).into_data());
            let (next, _, _) =
                dccl_update(online, &online_eval, &target, &mut optim, &inputs, &batch, &cfg, &ad, &plain);
            model = Some(next);
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_inference, bench_bc, bench_dqn, bench_dccl
}
criterion_main!(benches);
