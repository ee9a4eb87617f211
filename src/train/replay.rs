//! The replay buffer of Double DQN: a ring of transitions, sampled uniformly with a seeded rng.

use crate::grid::Action;
use crate::policy::input::Observation;
use anyhow::{Result, bail};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// One transition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    /// The observation before the action.
    pub obs: Observation,
    /// The action taken.
    pub action: Action,
    /// Eq. 5's reward (kept as its bits in a saved buffer).
    #[serde(with = "super::checkpoint::f32_bits")]
    pub reward: f32,
    /// The observation after it (the same image after `stop`).
    pub next: Observation,
    /// Whether the episode ended here (stop or the step cap: both are true terminals).
    pub done: bool,
}

/// A fixed-capacity ring of transitions (saved and read back by [`super::checkpoint`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayBuffer {
    items: Vec<Transition>,
    capacity: usize,
    next: usize,
}

impl ReplayBuffer {
    /// An empty buffer holding at most `capacity` transitions.
    ///
    /// # Panics
    /// If `capacity` is 0.
    pub fn new(capacity: usize) -> Self {
        assert!(capacity > 0, "a replay buffer holds at least one transition");
        Self { items: Vec::with_capacity(capacity.min(1 << 20)), capacity, next: 0 }
    }

    /// Adds `t`, replacing the oldest when full.
    pub fn push(&mut self, t: Transition) {
        if self.items.len() < self.capacity {
            self.items.push(t);
        } else {
            self.items[self.next] = t;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Whether a buffer read from a file is one of `capacity` transitions, consistent with itself.
    pub fn check(&self, capacity: usize) -> Result<()> {
        if self.capacity != capacity {
            bail!("it holds a capacity of {} transitions, the config's replay_capacity is {capacity}", self.capacity);
        }
        if self.items.len() > capacity
            || self.next >= capacity
            || (self.items.len() < capacity && self.next != self.items.len())
        {
            bail!(
                "its ring is inconsistent: {} transitions, next slot {}, capacity {capacity}",
                self.items.len(),
                self.next
            );
        }
        Ok(())
    }

    /// `n` transitions drawn uniformly with replacement.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<Transition> {
        assert!(!self.items.is_empty(), "sampling from an empty replay buffer");
        (0..n).map(|_| self.items[rng.random_range(0..self.items.len())]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::CameraState;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn t(record: usize) -> Transition {
        let obs = Observation { record, state: CameraState::new(0, 0, 0), history: [None; 3] };
        Transition { obs, action: Action::Stop, reward: record as f32, next: obs, done: true }
    }

    #[test]
    fn the_ring_keeps_the_newest_and_samples_repeat_with_the_seed() {
        let mut b = ReplayBuffer::new(3);
        for r in 0..5 {
            b.push(t(r));
        }
        assert_eq!(b.len(), 3);
        let mut held: Vec<usize> = b.items.iter().map(|x| x.obs.record).collect();
        held.sort_unstable();
        assert_eq!(held, [2, 3, 4]);
        let s1 = b.sample(20, &mut StdRng::seed_from_u64(1));
        let s2 = b.sample(20, &mut StdRng::seed_from_u64(1));
        assert_eq!(s1, s2);
        assert!(s1.iter().all(|x| x.obs.record >= 2));
    }

    #[test]
    fn sampling_is_uniform_over_the_held_transitions() {
        let mut b = ReplayBuffer::new(4);
        for r in 0..4 {
            b.push(t(r));
        }
        let mut counts = [0usize; 4];
        for x in b.sample(40_000, &mut StdRng::seed_from_u64(9)) {
            counts[x.obs.record] += 1;
        }
        // 10,000 expected each; the binomial standard deviation is about 87: 5 sigma is 435.
        for c in counts {
            assert!(c.abs_diff(10_000) < 435, "{counts:?}");
        }
    }
}
