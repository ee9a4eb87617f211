//! The environment over the cache (Section III-E): a state is (scenario, camera state, last
//! three actions, step); a move is a table look-up in the mAP matrix, never a detector run.
//!
//! Reward of Eq. 5, for the transition that takes action `a_t` at step t:
//! - a move that is not the episode's last: `sign(m_{t+1} - m_t) - alpha * O(a_t, a_{t-1})`,
//!   with sign(0) = -1 as the paper defines it and O = 1 when a_t is the opposite of a_{t-1};
//! - the end (`stop`, or the move that reaches the step cap T): `-3 + 5 * [m_T >= mu]`, where
//!   m_T is the final image's mAP and mu the mean of m_0..m_T over the episode. The step cap is a
//!   true terminal: the transition is stored with done = 1.
//!
//! DCCL's environment, with its own reward and running mean, is in `dccl.rs`.

use crate::grid::{Action, CameraState, ViewGrid};
use crate::policy::input::{Observation, push_history};
use crate::policy::net::HISTORY;

/// The paper's sign: 1 for x > 0, -1 otherwise (so no change is penalised like a loss).
pub fn paper_sign(x: f64) -> f64 {
    if x > 0.0 { 1.0 } else { -1.0 }
}

/// One episode in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvState {
    /// The scenario's position in the cache.
    pub scenario: usize,
    /// The camera state.
    pub state: CameraState,
    /// The last three actions, oldest first.
    pub history: [Option<Action>; HISTORY],
    /// Moves taken so far.
    pub step: usize,
    /// m_0..m_t of the episode so far.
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
}

/// How a transition is rewarded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reward {
    /// Eq. 5 over the mAP matrix, with the opposite-action penalty alpha.
    Eq5 {
        /// The opposite-action penalty.
        alpha: f64,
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
    /// The reward.
    pub reward: Reward,
}

impl ViewEnv<'_> {
    /// The cache record of `scenario` at `state`.
    pub fn record(&self, scenario: usize, state: CameraState) -> usize {
        scenario * self.grid.len() + self.grid.index_of(state).expect("env states lie on the grid")
    }

    /// A new episode of `scenario` from `start`.
    pub fn reset(&self, scenario: usize, start: CameraState) -> EnvState {
        let m0 = self.matrix[self.record(scenario, start)];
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
        let done = action == Action::Stop || next.step >= self.max_steps;
        let (now, then) = (s.maps[s.maps.len() - 1], next.maps[next.maps.len() - 1]);
        let reward = match self.reward {
            Reward::Eq5 { .. } if done => {
                let mean = next.maps.iter().sum::<f64>() / next.maps.len() as f64;
                -3.0 + 5.0 * f64::from(u8::from(then >= mean))
            }
            Reward::Eq5 { alpha } => {
                let opposite = s.history[HISTORY - 1].and_then(Action::opposite) == Some(action);
                paper_sign(then - now) - alpha * f64::from(u8::from(opposite))
            }
        };
        StepOutcome { next, reward, done }
    }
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
        };
        (g, vec![0.2, 0.5, 0.5])
    }

    #[test]
    fn eq5_rewards_by_hand() {
        let (g, m) = line();
        let env = ViewEnv { grid: &g, matrix: &m, max_steps: 3, reward: Reward::Eq5 { alpha: 0.5 } };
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
    }

    #[test]
    fn at_the_grid_edge_the_state_and_record_follow_the_move() {
        let g = ViewGrid::carla_aod();
        let m: Vec<f64> = (0..2 * g.len()).map(|i| i as f64 / 240.0).collect();
        let env = ViewEnv { grid: &g, matrix: &m, max_steps: 10, reward: Reward::Eq5 { alpha: 0.0 } };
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
