#!/usr/bin/env python3
"""Times aod's policy network in PyTorch on CPU: a reference for the Rust (burn) numbers.

Run by hand (`pip install torch`, then `python tools/torch_policy_step.py [--threads 2]`);
CI never runs it and aod does not depend on Python. It rebuilds, layer for layer, the
one-level policy of src/policy/encoder.rs and src/policy/net.rs (`Policy::new(&[64], 100, 29)`):

- the encoder: 7 residual blocks of [64, 64, 128, 128, 256, 256, 256] channels, each
  conv3x3 (no bias) -> BatchNorm -> ReLU -> conv3x3 (no bias) -> BatchNorm, plus the skip
  (a 1x1 conv without bias where the channels change), then ReLU; a 2x2 max-pool after
  blocks 1 and 3; global average pooling to 256 values;
- the heads: D_t 100 -> 32, C_t 29 -> 32, HA_t 21 -> 32 (ReLU each), 352 -> 128 -> 7, and the
  action predictor 512 -> 128 -> 7.

Inputs: F_t [b, 64, 16, 20] standard normal (as benches/policy.rs), D_t zeros (as the bench),
C_t and HA_t one-hot from random camera states on the CARLA grid (8 wrapping longitudes x 3
latitudes x 5 distances: 24 + 5 = 29 values, `ViewGrid::carla_aod`) and random histories; the
mask is 0 for moves that stay on the grid and -1e9 (`MASK_PENALTY` of src/policy/input.rs)
for the others; actions are random valid ones. All inputs are built before timing, as the
bench's tensors are (the Rust training loops copy them from the feature table each step).

Timed, each on a fresh model, with torch.optim.Adam as burn's `AdamConfig::new()` with
`WeightDecayConfig::new(0.01)` (lr 1e-3, betas 0.9 / 0.999, eps 1e-5, L2 weight decay added to
the gradient, as `bc.weight_decay` and `dqn.weight_decay` default):

1. `bc_step`: the inner loop of `train_bc` (src/train/bc.rs) at batch 16. F_t and F_{t+1} go
   through the encoder in one train-mode pass (BatchNorm statistics over the 32), split into
   now / next; L_BC = cross-entropy(head(now) + mask, expert one-hot), L_P =
   cross-entropy(predictor(now, next), same targets), both written as -(log_softmax * one-hot)
   summed over actions and averaged (`cross_entropy` of src/train/mod.rs); loss = L_BC + L_P;
   the three scalars read (`.item()`), backward, Adam step.
   Compared with the Rust bench `policy/bc_step_batch16`.
2. `dqn_update`: one update of `run_dqn` (src/train/dqn.rs) with the encoder fine-tuned
   (`Policy` as the QModel), 16 environments and batch 16: (a) act: an eval-mode, no-grad
   forward of the online network on 16 observations and the masked argmax read back; (b) the
   same online network on the batch's 16 s'; (c) the target network (a deep copy in eval mode)
   on those s'; y = r + 0.98 (1 - done) Q_target(s', argmax of the valid online values of s');
   (d) train mode: now and next encoded in one pass (32), Q = head(now), the predictor's
   logits from (now, next), td = 0.5 mean((Q[a] - y)^2), loss = td + L_P; loss, td, L_P and
   the mean masked max Q read as scalars; backward, Adam step. The Rust code evaluates with
   `online.valid()`, an eval-mode copy made each update; here the same module is switched with
   eval() / train() (free in PyTorch), which sees the same weights since (a) and (b) run
   before the step. Epsilon-greedy draws, the environment and the replay buffer are plain
   Rust bookkeeping and are not replayed. Compared with `policy/dqn_update_finetune_batch16`.

Inference (eval mode, no autograd): the whole policy at batch 1 (compared with
`policy/decide_batch1_levels1`) and batch 16 (the act forward of `run_dqn`; compared with
`policy/decide_batch16`), and the encoder alone at batch 128 (the chunk of `embed_records` in
src/policy/mod.rs, embedding the feature table; compared with `policy/encode_batch128`).

The ratio to report is (Rust time) / (the PyTorch time printed here), both on the same machine
and thread count (`RAYON_NUM_THREADS=N cargo bench --bench policy` vs `--threads N`). The last
line printed is a one-line JSON summary.
"""

import argparse
import copy
import json
import platform
import random
import statistics
import warnings

# A CPU-only environment without numpy: torch warns about it on import; nothing here uses numpy.
warnings.filterwarnings("ignore", message="Failed to initialize NumPy")

import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from timing import cpu_name, time_calls  # noqa: E402  (tools/timing.py, beside this script)

# src/policy/encoder.rs and net.rs
ENCODER_CHANNELS = [64, 64, 128, 128, 256, 256, 256]
POOL_AFTER = [1, 3]
EMBED = 32
HIDDEN = 128
HISTORY = 3
N_ACTIONS = 7  # Up, Down, Left, Right, Forward, Backward, Stop (src/grid.rs)
UP, DOWN, LEFT, RIGHT, FORWARD, BACKWARD, STOP = range(N_ACTIONS)

# The inputs of benches/policy.rs: one FPN level of 64 channels, 16 x 20; D_t of 100 values.
FEATURE_CHANNELS, FEATURE_HEIGHT, FEATURE_WIDTH = 64, 16, 20
BOX_VALUES = 100

# ViewGrid::carla_aod (src/grid.rs): C_t is one-hot view (lon * n_lat + lat) then one-hot scale.
N_LON, N_LAT, N_SCALE = 8, 3, 5
WRAP_LONGITUDE = True
CAMERA_VALUES = N_LON * N_LAT + N_SCALE
MASK_PENALTY = -1.0e9  # src/policy/input.rs

# Config defaults (src/config.rs): bc and dqn sections.
BATCH = 16
N_ENVS = 16
GAMMA = 0.98
LEARNING_RATE = 1e-3
ADAM_EPS = 1e-5  # burn's AdamConfig default (PyTorch's is 1e-8)
WEIGHT_DECAY = 0.01
EMBED_CHUNK = 128  # embed_all in src/train/dqn.rs


# ---------------------------------------------------------------------------------------------
# The network. PyTorch's default conv and linear init (kaiming_uniform with a = sqrt(5), bias
# uniform in +-1/sqrt(fan_in)) is the same distribution as burn's defaults (KaimingUniform,
# gain 1/sqrt(3)). BatchNorm: eps 1e-5, momentum 0.1, affine, as burn's defaults.
# ---------------------------------------------------------------------------------------------


def conv3x3(c_in, c_out):
    return nn.Conv2d(c_in, c_out, 3, padding=1, bias=False)


class ResBlock(nn.Module):
    """conv-BN-ReLU, conv-BN, plus the (projected) input, then ReLU: `ResBlock` in encoder.rs."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.c1 = conv3x3(c_in, c_out)
        self.n1 = nn.BatchNorm2d(c_out, eps=1e-5, momentum=0.1)
        self.c2 = conv3x3(c_out, c_out)
        self.n2 = nn.BatchNorm2d(c_out, eps=1e-5, momentum=0.1)
        self.proj = nn.Conv2d(c_in, c_out, 1, bias=False) if c_in != c_out else None

    def forward(self, x):
        skip = self.proj(x) if self.proj is not None else x
        y = F.relu(self.n1(self.c1(x)))
        return F.relu(self.n2(self.c2(y)) + skip)


class Encoder(nn.Module):
    """The one-level `Encoder` of encoder.rs: 7 blocks, max-pools after blocks 1 and 3, global
    average pooling. [b, 64, h, w] -> [b, 256]."""

    def __init__(self, in_channels):
        super().__init__()
        blocks, c = [], in_channels
        for out in ENCODER_CHANNELS:
            blocks.append(ResBlock(c, out))
            c = out
        self.blocks = nn.ModuleList(blocks)

    def forward(self, x):
        for i, block in enumerate(self.blocks):
            x = block(x)
            if i in POOL_AFTER:
                x = F.max_pool2d(x, 2, stride=2)
        return x.mean(dim=(2, 3))


class PolicyHeads(nn.Module):
    """`PolicyHeads` of net.rs: the D_t, C_t, HA_t embeddings, the 352 -> 128 -> 7 head and the
    512 -> 128 -> 7 action predictor."""

    def __init__(self, emb, box_values, camera_values):
        super().__init__()
        self.fc_boxes = nn.Linear(box_values, EMBED)
        self.fc_camera = nn.Linear(camera_values, EMBED)
        self.fc_history = nn.Linear(HISTORY * N_ACTIONS, EMBED)
        self.fc_hidden = nn.Linear(emb + 3 * EMBED, HIDDEN)
        self.fc_out = nn.Linear(HIDDEN, N_ACTIONS)
        self.pred_hidden = nn.Linear(2 * emb, HIDDEN)
        self.pred_out = nn.Linear(HIDDEN, N_ACTIONS)

    def forward(self, encoded, inp):
        d = F.relu(self.fc_boxes(inp["boxes"]))
        c = F.relu(self.fc_camera(inp["camera"]))
        h = F.relu(self.fc_history(inp["history"]))
        x = torch.cat([encoded, d, c, h], 1)
        return self.fc_out(F.relu(self.fc_hidden(x)))

    def predict_action(self, now, nxt):
        return self.pred_out(F.relu(self.pred_hidden(torch.cat([now, nxt], 1))))


class Policy(nn.Module):
    """`Policy` of net.rs: encoder and heads."""

    def __init__(self):
        super().__init__()
        self.encoder = Encoder(FEATURE_CHANNELS)
        self.heads = PolicyHeads(ENCODER_CHANNELS[-1], BOX_VALUES, CAMERA_VALUES)

    def encode(self, features):
        return self.encoder(features)

    def head(self, encoded, inp):
        return self.heads(encoded, inp)

    def forward(self, inp):
        return self.head(self.encode(inp["features"]), inp)

    def predict_action(self, now, nxt):
        return self.heads.predict_action(now, nxt)


def cross_entropy(logits, targets):
    """`cross_entropy` of src/train/mod.rs: -(log_softmax * one-hot) summed over actions, mean."""
    return -(F.log_softmax(logits, dim=1) * targets).sum(dim=1).mean()


# ---------------------------------------------------------------------------------------------
# Inputs: camera states on the grid, their one-hots and masks (src/grid.rs, src/policy/input.rs).
# ---------------------------------------------------------------------------------------------


def grid_step(state, action):
    """`ViewGrid::step`: the state after `action`, or None off the grid."""
    lon, lat, scale = state
    if action == UP:
        lat = lat + 1 if lat + 1 < N_LAT else None
    elif action == DOWN:
        lat = lat - 1 if lat > 0 else None
    elif action in (LEFT, RIGHT):
        delta = 1 if action == RIGHT else -1
        if WRAP_LONGITUDE:
            lon = (lon + delta) % N_LON
        else:
            lon = lon + delta if 0 <= lon + delta < N_LON else None
    elif action == FORWARD:
        scale = scale - 1 if scale > 0 else None
    elif action == BACKWARD:
        scale = scale + 1 if scale + 1 < N_SCALE else None
    if lon is None or lat is None or scale is None:
        return None
    return (lon, lat, scale)


def valid_actions(state):
    return [grid_step(state, a) is not None for a in range(N_ACTIONS)]


def camera_one_hot(state):
    lon, lat, scale = state
    v = [0.0] * CAMERA_VALUES
    v[lon * N_LAT + lat] = 1.0
    v[N_LON * N_LAT + scale] = 1.0
    return v


def history_one_hot(history):
    v = [0.0] * (HISTORY * N_ACTIONS)
    for i, a in enumerate(history):
        if a is not None:
            v[i * N_ACTIONS + a] = 1.0
    return v


def random_observation(rng):
    state = (rng.randrange(N_LON), rng.randrange(N_LAT), rng.randrange(N_SCALE))
    history = [rng.choice([None] + list(range(STOP))) for _ in range(HISTORY)]
    return state, history


def random_valid_action(rng, state):
    return rng.choice([a for a, ok in enumerate(valid_actions(state)) if ok])


def batch_input(observations):
    """`batch_input` and `mask_tensor` of input.rs for (state, history) pairs; F_t random normal."""
    n = len(observations)
    return {
        "features": torch.randn(n, FEATURE_CHANNELS, FEATURE_HEIGHT, FEATURE_WIDTH),
        "boxes": torch.zeros(n, BOX_VALUES),
        "camera": torch.tensor([camera_one_hot(s) for s, _ in observations]),
        "history": torch.tensor([history_one_hot(h) for _, h in observations]),
        "mask": torch.tensor([[0.0 if ok else MASK_PENALTY for ok in valid_actions(s)] for s, _ in observations]),
    }


def one_hot(actions):
    return F.one_hot(torch.tensor(actions), N_ACTIONS).to(torch.float32)


# ---------------------------------------------------------------------------------------------
# The two training steps.
# ---------------------------------------------------------------------------------------------


def adam(model):
    return torch.optim.Adam(
        model.parameters(), lr=LEARNING_RATE, betas=(0.9, 0.999), eps=ADAM_EPS, weight_decay=WEIGHT_DECAY
    )


def make_bc_step(model, rng):
    """One step of train_bc's inner loop on a fixed batch of 16 expert samples."""
    obs = [random_observation(rng) for _ in range(BATCH)]
    inp = batch_input(obs)
    expert = [random_valid_action(rng, s) for s, _ in obs]
    nxt = batch_input([(grid_step(s, a), h[1:] + [a]) for (s, h), a in zip(obs, expert)])["features"]
    targets = one_hot(expert)
    optim = adam(model)
    model.train()

    def step():
        enc = model.encode(torch.cat([inp["features"], nxt], 0))  # [2b, 256], BatchNorm over 32
        now, enc_next = enc.narrow(0, 0, BATCH), enc.narrow(0, BATCH, BATCH)
        logits = model.head(now, inp) + inp["mask"]
        l_bc = cross_entropy(logits, targets)
        l_p = cross_entropy(model.predict_action(now, enc_next), targets)
        loss = l_bc + l_p
        parts = [loss.item(), l_bc.item(), l_p.item()]
        optim.zero_grad(set_to_none=True)  # fresh gradients each step, as GradientsParams::from_grads
        loss.backward()
        optim.step()
        return parts

    return step


def make_dqn_update(model, rng):
    """One update of run_dqn with the encoder fine-tuned: act, Double DQN target, train step."""
    target = copy.deepcopy(model).eval()
    for p in target.parameters():
        p.requires_grad_(False)
    act_inp = batch_input([random_observation(rng) for _ in range(N_ENVS)])
    # A replay batch: s, a (valid at s), r, s' = step(s, a), done at Stop.
    obs = [random_observation(rng) for _ in range(BATCH)]
    actions = [random_valid_action(rng, s) for s, _ in obs]
    now = batch_input(obs)
    nxt = batch_input([(grid_step(s, a), h[1:] + [a]) for (s, h), a in zip(obs, actions)])
    rewards = torch.randn(BATCH) * 0.1
    done = torch.tensor([1.0 if a == STOP else 0.0 for a in actions])
    a_hot = one_hot(actions)
    optim = adam(model)

    def update():
        model.eval()  # online.valid(): eval-mode BatchNorm, no autograd
        with torch.no_grad():
            values = model(act_inp)
            chosen = (values + act_inp["mask"]).argmax(dim=1).tolist()  # masked argmax, read back
            online_next = model(nxt)
            target_next = target(nxt)
            a_star = (online_next + nxt["mask"]).argmax(dim=1, keepdim=True)
            y = rewards + GAMMA * (1.0 - done) * target_next.gather(1, a_star).squeeze(1)
        model.train()
        enc = model.encode(torch.cat([now["features"], nxt["features"]], 0))  # [2b, 256]
        en, ex = enc.narrow(0, 0, BATCH), enc.narrow(0, BATCH, BATCH)
        q_all = model.head(en, now)
        l_p = cross_entropy(model.predict_action(en, ex), a_hot)
        q_sa = (q_all * a_hot).sum(dim=1)
        td = 0.5 * (q_sa - y).pow(2).mean()
        loss = td + l_p
        parts = [loss.item(), td.item(), l_p.item()]
        max_q = (q_all.detach() + now["mask"]).max(dim=1).values.mean().item()
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        return parts + [max_q, len(chosen)]

    return update


# ---------------------------------------------------------------------------------------------
# Timing.
# ---------------------------------------------------------------------------------------------


def report(name, t, warmup):
    mean, median = statistics.mean(t), statistics.median(t)
    print(f"{name}: mean {mean * 1e3:.2f} ms, median {median * 1e3:.2f} ms, min {min(t) * 1e3:.2f} ms, "
          f"max {max(t) * 1e3:.2f} ms over {len(t)} calls ({warmup} warm-up)")
    return mean, median


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2)")
    ap.add_argument("--steps", type=int, default=20, help="timed training steps of each kind (default 20)")
    ap.add_argument("--warmup", type=int, default=3, help="untimed calls before timing (default 3)")
    ap.add_argument("--infer-steps", type=int, help="timed forward passes per case (default: --steps)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.infer_steps is None:
        args.infer_steps = args.steps

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = random.Random(args.seed)

    print(f"torch {torch.__version__}, python {platform.python_version()}, {cpu_name()}")
    print(f"threads: intra-op {torch.get_num_threads()}, inter-op {torch.get_num_interop_threads()}")
    print(f"F_t [b, {FEATURE_CHANNELS}, {FEATURE_HEIGHT}, {FEATURE_WIDTH}], D_t {BOX_VALUES}, C_t {CAMERA_VALUES}, "
          f"HA_t {HISTORY * N_ACTIONS}; batch {BATCH}, {N_ENVS} environments")

    # Inference first, on its own fresh model (as the bench: `Policy::new` on the plain device).
    infer_model = Policy().eval()
    n_params = sum(p.numel() for p in infer_model.parameters())
    n_encoder = sum(p.numel() for p in infer_model.encoder.parameters())
    print(f"parameters: {n_params} ({n_params / 1e6:.2f} M; encoder {n_encoder}, heads {n_params - n_encoder})")
    infer = {}
    with torch.inference_mode():
        for b in (1, BATCH):
            inp = batch_input([random_observation(rng) for _ in range(b)])
            t = time_calls(lambda: infer_model(inp), args.warmup, args.infer_steps)
            infer[b] = report(f"infer policy batch {b}", t, args.warmup)
        features = torch.randn(EMBED_CHUNK, FEATURE_CHANNELS, FEATURE_HEIGHT, FEATURE_WIDTH)
        t = time_calls(lambda: infer_model.encode(features), args.warmup, args.infer_steps)
        encode = report(f"encode batch {EMBED_CHUNK}", t, args.warmup)

    # Training, each step kind on a fresh model in training mode.
    bc_step = make_bc_step(Policy(), rng)
    t = time_calls(bc_step, args.warmup, args.steps)
    bc = report(f"bc step batch {BATCH}", t, args.warmup)
    print("  last losses (total, bc, prediction): " + ", ".join(f"{v:.4f}" for v in bc_step()))

    dqn_update = make_dqn_update(Policy(), rng)
    t = time_calls(dqn_update, args.warmup, args.steps)
    dqn = report(f"dqn update (fine-tuned encoder) batch {BATCH}", t, args.warmup)
    loss, td, l_p, max_q, _ = dqn_update()
    print(f"  last figures: loss {loss:.4f}, td {td:.4f}, prediction {l_p:.4f}, mean max Q {max_q:.4f}")

    summary = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "batch": BATCH,
        "parameters": n_params,
        "steps": args.steps,
        "warmup": args.warmup,
        "infer_steps": args.infer_steps,
        "bc_step_mean_s": round(bc[0], 5),
        "bc_step_median_s": round(bc[1], 5),
        "dqn_update_mean_s": round(dqn[0], 5),
        "dqn_update_median_s": round(dqn[1], 5),
        "infer_batch1_median_s": round(infer[1][1], 6),
        "infer_batch16_median_s": round(infer[BATCH][1], 6),
        "encode_batch128_median_s": round(encode[1], 6),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
