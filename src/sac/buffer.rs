//! Preallocated ring replay buffer of f32 transitions (SB3 `common/buffers.py` `ReplayBuffer`).
//!
//! `terminated` and `truncated` are stored apart (SB3 keeps `timeouts` beside `dones`); a batch
//! exposes only `terminated` as the "done" mask, so a time-limit cut still bootstraps. Sampling
//! is uniform with replacement (as SB3's `np.random.randint`) from the caller's seeded `StdRng`,
//! so a seed reproduces the batches exactly.

use rand::Rng;
use rand::rngs::StdRng;

use crate::error::{Error, Result};

/// One transition `(s, a, r, s', terminated, truncated)`; `a` in [−1, 1].
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub truncated: bool,
}

/// A sampled minibatch, row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub size: usize,
    /// `[size, obs]`
    pub obs: Vec<f32>,
    /// `[size, act]`
    pub actions: Vec<f32>,
    /// `[size]`
    pub rewards: Vec<f32>,
    /// `[size, obs]`
    pub next_obs: Vec<f32>,
    /// `[size]`: 1.0 where the episode ended in a terminal state. Truncations are 0 here.
    pub terminated: Vec<f32>,
}

/// Fixed-capacity ring buffer; the oldest transition is overwritten when full.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_size: usize,
    action_size: usize,
    pos: usize,
    len: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

impl ReplayBuffer {
    /// Allocate all storage up front (zeroed pages are only touched when written).
    pub fn new(capacity: usize, obs_size: usize, action_size: usize) -> Result<Self> {
        if capacity == 0 || obs_size == 0 || action_size == 0 {
            return Err(Error::Invalid(format!(
                "replay buffer needs positive capacity and sizes, got {capacity}, {obs_size}, {action_size}"
            )));
        }
        Ok(Self {
            capacity,
            obs_size,
            action_size,
            pos: 0,
            len: 0,
            obs: vec![0.0; capacity * obs_size],
            next_obs: vec![0.0; capacity * obs_size],
            actions: vec![0.0; capacity * action_size],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
            truncated: vec![false; capacity],
        })
    }

    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Store one transition. Panics only on a size mismatch, which is a programming error of
    /// the training loop (sizes come from the environment that built the buffer).
    pub fn push(&mut self, t: Transition<'_>) {
        assert_eq!(t.obs.len(), self.obs_size, "observation size");
        assert_eq!(t.next_obs.len(), self.obs_size, "next observation size");
        assert_eq!(t.action.len(), self.action_size, "action size");
        let i = self.pos;
        let (o, a) = (self.obs_size, self.action_size);
        self.obs[i * o..(i + 1) * o].copy_from_slice(t.obs);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(t.next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(t.action);
        self.rewards[i] = t.reward;
        self.terminated[i] = t.terminated;
        self.truncated[i] = t.truncated;
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Whether the `i`-th stored slot was a truncation (for tests and diagnostics).
    pub fn truncated_at(&self, i: usize) -> bool {
        self.truncated[i]
    }

    /// Sample `size` transitions uniformly with replacement into `out` (reused allocation).
    pub fn sample_into(&self, size: usize, rng: &mut StdRng, out: &mut Batch) {
        assert!(self.len > 0, "sampling from an empty replay buffer");
        let (o, a) = (self.obs_size, self.action_size);
        out.size = size;
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        for _ in 0..size {
            let i = rng.gen_range(0..self.len);
            out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.actions
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            out.rewards.push(self.rewards[i]);
            out.terminated
                .push(if self.terminated[i] { 1.0 } else { 0.0 });
        }
    }

    /// Sample a fresh batch.
    pub fn sample(&self, size: usize, rng: &mut StdRng) -> Batch {
        let mut b = Batch::default();
        self.sample_into(size, rng, &mut b);
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn push(buf: &mut ReplayBuffer, k: f32, terminated: bool, truncated: bool) {
        buf.push(Transition {
            obs: &[k, k],
            action: &[k],
            reward: k,
            next_obs: &[k + 0.5, k + 0.5],
            terminated,
            truncated,
        });
    }

    #[test]
    fn wraps_around_and_keeps_newest() {
        let mut b = ReplayBuffer::new(3, 2, 1).unwrap();
        for k in 0..5 {
            push(&mut b, k as f32, false, false);
        }
        assert_eq!(b.len(), 3);
        let mut rng = StdRng::seed_from_u64(0);
        let batch = b.sample(200, &mut rng);
        let mut seen: Vec<i32> = batch.rewards.iter().map(|&r| r as i32).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen, vec![2, 3, 4]);
        for i in 0..batch.size {
            assert_eq!(batch.obs[2 * i], batch.rewards[i]);
            assert_eq!(batch.next_obs[2 * i], batch.rewards[i] + 0.5);
            assert_eq!(batch.actions[i], batch.rewards[i]);
        }
    }

    #[test]
    fn truncation_is_not_termination() {
        let mut b = ReplayBuffer::new(4, 2, 1).unwrap();
        push(&mut b, 0.0, false, true);
        push(&mut b, 1.0, true, false);
        assert!(b.truncated_at(0));
        let batch = b.sample(100, &mut StdRng::seed_from_u64(3));
        for i in 0..batch.size {
            let expected = if batch.rewards[i] == 1.0 { 1.0 } else { 0.0 };
            assert_eq!(batch.terminated[i], expected);
        }
    }

    #[test]
    fn same_seed_same_samples() {
        let mut b = ReplayBuffer::new(100, 2, 1).unwrap();
        for k in 0..100 {
            push(&mut b, k as f32, false, false);
        }
        let x = b.sample(32, &mut StdRng::seed_from_u64(9)).rewards;
        let y = b.sample(32, &mut StdRng::seed_from_u64(9)).rewards;
        let z = b.sample(32, &mut StdRng::seed_from_u64(10)).rewards;
        assert_eq!(x, y);
        assert_ne!(x, z);
    }
}
