//! The environment over the cache (Section III-E): a state is (scenario, camera state, last
//! three actions, step); a move is a table look-up in the mAP matrix, never a detector run.
//!
//! Reward of Eq. 5, for the transition that takes action `a_t` at step t:
//! - a move that is not the episode's last: `sign(m_{t+1} - m_t) - alpha * O(a_t, a_{t-1})`,
//!   with sign(0) = -1 as the paper defines it and O = 1 when a_t is the opposite of a_{t-1};
//! - the end: `-3 + 5 * [m_T >= b]`, where m_T is the final image's mAP and b the baseline
//!   `dqn.stop_baseline` names: DCCL's running mean of m_t over all training steps (`running`,
//!   which the paper takes its reward from), the mean of m_0..m_T over the episode (`episode`,
//!   m_T included, so an immediate `stop` always earns +2), or of m_0..m_{T-1}
//!   (`episode_before_stop`).
//!
//! The end is `stop`, and with `dqn.step_cap: terminal` also the move that reaches the step cap
//! T: that transition gets the end's reward and is stored with done = 1. With `time_limit` the
//! capping move gets a move's reward and is stored with done = 0 (its target bootstraps from
//! the state reached); only the episode is cut ([`StepOutcome::truncated`]).
//!
//! DCCL's environment, with its own reward and running mean, is in `dccl.rs`.

use crate::config::{StepCap, StopBaseline};
use crate::grid::{Action, CameraState, ViewGrid};
use crate::policy::input::{Observation, push_history};
use crate::policy::net::HISTORY;
use std::cell::Cell;

/// The paper's sign: 1 for x > 0, -1 otherwise (so no change is penalised like a loss).
pub fn paper_sign(x: f64) -> f64 {
    if x > 0.0 { 1.0 } else { -1.0 }
}

/// One episode in progress.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvState {
    /// The scenario's position in the cache.
    pub scenario: usize,
    /// The camera state.
    pub state: CameraState,
    /// The last three actions, oldest first.
    pub history: [Option<Action>; HISTORY],
    /// Moves taken so far.
    pub step: usize,
    /// m_0..m_t of the episode so far (their bits in a checkpoint).
    #[serde(with = "super::checkpoint::f64_vec_bits")]
    pub maps: Vec<f64>,
}

/// What one step gives.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutcome {
    /// The state after the step (the same camera state for `stop`).
    pub next: EnvState,
    /// The reward of Eq. 5.
    pub reward: f64,
    /// Whether the episode ended (stop or the step cap).
    pub done: bool,
    /// Whether it ended only because the step cap cut it as a time limit (`step_cap:
    /// time_limit`): the learner bootstraps from `next` as if it had not ended.
    pub truncated: bool,
}

impl StepOutcome {
    /// Whether the learner's target stops here (done and not cut as a time limit).
    pub fn terminal(&self) -> bool {
        self.done && !self.truncated
    }
}

/// DCCL's running mean of the per-image figure over all training steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunningMean {
    /// The current mean.
    pub mu: f64,
    /// The weight of each new value.
    pub rate: f64,
}

impl RunningMean {
    /// Folds in `f`: `mu <- clip((1 - rate) mu + rate f, 0, 1)`.
    pub fn update(&mut self, f: f64) {
        self.mu = ((1.0 - self.rate) * self.mu + self.rate * f).clamp(0.0, 1.0);
    }
}

/// How a transition is rewarded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reward {
    /// Eq. 5 over the mAP matrix, with the opposite-action penalty alpha and the terminal
    /// term's baseline.
    Eq5 {
        /// The opposite-action penalty.
        alpha: f64,
        /// What m_T is compared with at the end.
        stop: StopBaseline,
    },
}

/// The environment: a grid, the signal per cache record (`environment.metric`), and the reward.
pub struct ViewEnv<'a> {
    /// The view grid.
    pub grid: &'a ViewGrid,
    /// The signal per cache record (`scenario * grid.len() + state index`).
    pub matrix: &'a [f64],
    /// The step cap T.
    pub max_steps: usize,
    /// What the step cap is to the learner.
    pub step_cap: StepCap,
    /// The reward.
    pub reward: Reward,
    /// The running mean of `stop_baseline: running`, taking in m_t at every reset and move.
    pub mean: Cell<RunningMean>,
}

impl<'a> ViewEnv<'a> {
    /// An environment over `matrix` with `reward`; the step cap and the running mean's settings
    /// from `dqn`.
    pub fn new(grid: &'a ViewGrid, matrix: &'a [f64], reward: Reward, dqn: &crate::config::DqnConfig) -> Self {
        let mean = Cell::new(RunningMean { mu: dqn.stop_mean_start, rate: dqn.stop_mean_rate });
        Self { grid, matrix, max_steps: dqn.max_steps, step_cap: dqn.step_cap, reward, mean }
    }

    /// The cache record of `scenario` at `state`.
    pub fn record(&self, scenario: usize, state: CameraState) -> usize {
        scenario * self.grid.len() + self.grid.index_of(state).expect("env states lie on the grid")
    }

    /// A new episode of `scenario` from `start`.
    pub fn reset(&self, scenario: usize, start: CameraState) -> EnvState {
        let m0 = self.matrix[self.record(scenario, start)];
        self.take_in(m0);
        EnvState { scenario, state: start, history: [None; HISTORY], step: 0, maps: vec![m0] }
    }

    /// The policy's observation of `s`.
    pub fn observe(&self, s: &EnvState) -> Observation {
        Observation { record: self.record(s.scenario, s.state), state: s.state, history: s.history }
    }

    /// Takes `action` in `s`.
    ///
    /// # Panics
    /// If `action` leaves the grid: callers mask invalid moves.
    pub fn step(&self, s: &EnvState, action: Action) -> StepOutcome {
        let next_state = self.grid.step(s.state, action).expect("masked actions stay on the grid");
        let mut next = EnvState {
            scenario: s.scenario,
            state: next_state,
            history: push_history(&s.history, action),
            step: s.step + usize::from(action != Action::Stop),
            maps: s.maps.clone(),
        };
        if action != Action::Stop {
            next.maps.push(self.matrix[self.record(s.scenario, next_state)]);
        }
        let capped = action != Action::Stop && next.step >= self.max_steps;
        let done = action == Action::Stop || capped;
        let truncated = capped && self.step_cap == StepCap::TimeLimit;
        let (now, then) = (s.maps[s.maps.len() - 1], next.maps[next.maps.len() - 1]);
        let reward = match self.reward {
            Reward::Eq5 { stop, .. } if done && !truncated => {
                let baseline = match stop {
                    StopBaseline::Running => self.mean.get().mu,
                    StopBaseline::Episode => mean(&next.maps),
                    StopBaseline::EpisodeBeforeStop => mean(&next.maps[..next.maps.len().max(2) - 1]),
                };
                -3.0 + 5.0 * f64::from(u8::from(then >= baseline))
            }
            Reward::Eq5 { alpha, .. } => {
                let opposite = s.history[HISTORY - 1].and_then(Action::opposite) == Some(action);
                paper_sign(then - now) - alpha * f64::from(u8::from(opposite))
            }
        };
        if action != Action::Stop {
            self.take_in(then); // NOTE: after the reward, as DCCL's code does
        }
        StepOutcome { next, reward, done, truncated }
    }

    /// Folds `m` into the running mean.
    fn take_in(&self, m: f64) {
        let mut mean = self.mean.get();
        mean.update(m);
        self.mean.set(mean);
    }
}

/// The mean of `xs` (not empty).
fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line() -> (ViewGrid, Vec<f64>) {
        // 3 longitudes without wrap, 1 latitude, 1 distance: M = 0.2, 0.5, 0.5.
        let g = ViewGrid {
            longitudes_deg: vec![0.0, 45.0, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![30.0],
            distances_m: vec![40.0],
            nadir: false,
            brightness: Vec::new(),
        };
        (g, vec![0.2, 0.5, 0.5])
    }

    fn env<'a>(g: &'a ViewGrid, m: &'a [f64], max_steps: usize, alpha: f64, stop: StopBaseline) -> ViewEnv<'a> {
        let dqn = crate::config::DqnConfig { max_steps, ..Default::default() };
        ViewEnv::new(g, m, Reward::Eq5 { alpha, stop }, &dqn)
    }

    #[test]
    fn eq5_rewards_by_hand() {
        let (g, m) = line();
        let env = env(&g, &m, 3, 0.5, StopBaseline::Episode);
        let s0 = env.reset(0, CameraState::new(0, 0, 0));
        // Better: +1. Then equal: sign(0) = -1. Then back left, the opposite of right: -1 - alpha.
        let a = env.step(&s0, Action::Right);
        assert_eq!((a.reward, a.done), (1.0, false));
        let b = env.step(&a.next, Action::Right);
        assert_eq!((b.reward, b.done), (-1.0, false));
        // The third move reaches the cap T = 3: the terminal reward, done. m = 0.2, 0.5, 0.5, 0.5:
        // the mean 0.425 <= 0.5: -3 + 5 = 2.
        let c = env.step(&b.next, Action::Left);
        assert_eq!((c.reward, c.done), (2.0, true));
        assert_eq!(c.next.maps, vec![0.2, 0.5, 0.5, 0.5]);
        // Going back is penalised when it is not the last move.
        let env5 = ViewEnv { max_steps: 5, ..env };
        let back = env5.step(&env5.step(&s0, Action::Right).next, Action::Left);
        assert_eq!((back.reward, back.done), (-1.5, false));
        // Stop at once: m_T = m_0 = mu: -3 + 5 = 2. Stop after getting worse: -3.
        assert_eq!(env5.step(&s0, Action::Stop).reward, 2.0);
        let worse = env5.step(&back.next, Action::Stop);
        assert_eq!((worse.reward, worse.done), (-3.0, true), "0.2 < mean(0.2, 0.5, 0.2)");
        assert!(worse.terminal() && c.terminal());
    }

    #[test]
    fn the_stop_baselines_by_hand() {
        let (g, m) = line();
        let s0 = CameraState::new(0, 0, 0);
        // m = 0.2, 0.5 then stop at 0.5: episode mean 0.35 <= 0.5 (+2); before stop: mean(0.2) = 0.2 (+2).
        // m = 0.2, 0.5, 0.5, back to 0.5: before stop mean(0.2, 0.5, 0.5) = 0.4 <= 0.5.
        for stop in [StopBaseline::Episode, StopBaseline::EpisodeBeforeStop] {
            let e = env(&g, &m, 5, 0.0, stop);
            let a = e.step(&e.reset(0, s0), Action::Right);
            assert_eq!(e.step(&a.next, Action::Stop).reward, 2.0, "{stop:?}");
        }
        // From 0.5 to 0.2 then stop: episode mean(0.5, 0.2) = 0.35 > 0.2 (-3); before stop:
        // mean(0.5) = 0.5 > 0.2 (-3). From 0.5 (state 1) to 0.5 (state 2) then stop: episode 0.5
        // (+2), before stop 0.5 (+2).
        let e = env(&g, &m, 5, 0.0, StopBaseline::EpisodeBeforeStop);
        let down = e.step(&e.reset(0, CameraState::new(1, 0, 0)), Action::Left);
        assert_eq!(e.step(&down.next, Action::Stop).reward, -3.0);
        // Running: mu starts at 0.5 and takes in m_0 = 0.2 at the reset: just under 0.5, so
        // stopping at 0.2 is -3 and at 0.5 is +2; the mean moves by rate * (m - mu) a step.
        let e = env(&g, &m, 5, 0.0, StopBaseline::Running);
        let r0 = e.reset(0, s0);
        let mu0 = e.mean.get().mu;
        assert!((mu0 - (0.5 - 1e-4 * 0.3)).abs() < 1e-12, "{mu0}");
        assert_eq!(e.step(&r0, Action::Stop).reward, -3.0);
        assert_eq!(e.mean.get().mu, mu0, "stop adds no image");
        let a = e.step(&r0, Action::Right);
        assert!((e.mean.get().mu - (mu0 + 1e-4 * (0.5 - mu0))).abs() < 1e-12);
        assert_eq!(e.step(&a.next, Action::Stop).reward, 2.0);
    }

    #[test]
    fn a_time_limit_cap_gives_a_moves_reward_and_bootstraps() {
        let (g, m) = line();
        let dqn = crate::config::DqnConfig { max_steps: 2, step_cap: StepCap::TimeLimit, ..Default::default() };
        let e = ViewEnv::new(&g, &m, Reward::Eq5 { alpha: 0.5, stop: StopBaseline::Episode }, &dqn);
        let a = e.step(&e.reset(0, CameraState::new(0, 0, 0)), Action::Right);
        let b = e.step(&a.next, Action::Right);
        // The second move reaches T = 2: sign(0.5 - 0.5) = -1, the episode ends, the target bootstraps.
        assert_eq!((b.reward, b.done, b.truncated, b.terminal()), (-1.0, true, true, false));
        // A stop is still the end.
        let s = e.step(&a.next, Action::Stop);
        assert_eq!((s.reward, s.terminal()), (2.0, true));
    }

    #[test]
    fn at_the_grid_edge_the_state_and_record_follow_the_move() {
        let g = ViewGrid::carla_aod();
        let m: Vec<f64> = (0..2 * g.len()).map(|i| i as f64 / 240.0).collect();
        let env = env(&g, &m, 10, 0.0, StopBaseline::Episode);
        // Longitude 0 going left wraps to 7 on the paper's grid; scenario 1's records follow.
        let s = env.reset(1, CameraState::new(0, 2, 4));
        let o = env.step(&s, Action::Left);
        assert_eq!(o.next.state, CameraState::new(7, 2, 4));
        assert_eq!(env.observe(&o.next).record, 120 + g.index_of(CameraState::new(7, 2, 4)).unwrap());
        assert_eq!(o.next.history, [None, None, Some(Action::Left)]);
        let stopped = env.step(&o.next, Action::Stop);
        assert_eq!((stopped.next.state, stopped.next.step, stopped.done), (o.next.state, 1, true));
    }
}
