//! Preallocated ring replay buffer of f32 transitions (SB3 `common/buffers.py` `ReplayBuffer`).
//!
//! `terminated` and `truncated` are stored apart (SB3 keeps `timeouts` beside `dones`); a batch
//! exposes only `terminated` as the "done" mask, so a time-limit cut still bootstraps. Sampling
//! is uniform with replacement (as SB3's `np.random.randint`) from the caller's seeded `StdRng`,
//! so a seed reproduces the batches exactly.
//!
//! With an n-step horizon ([`ReplayBuffer::set_horizon`]) a sampled row sums up to `n`
//! discounted rewards of its episode and bootstraps from the state after the last of them
//! (Sutton & Barto §7.1; the uncorrected form of Rainbow, D4PG and DrQ-v2). Rows never cross an
//! episode's end or the write position, so the sum stops early there.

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
    /// `[size]`: γ^(m−1) for a row that sums m rewards, so the bootstrap is discounted by
    /// γ · this (1.0 with a one-step horizon).
    pub horizon_discount: Vec<f32>,
    /// `[size]`: 1.0 for rows drawn from demonstrations (behaviour-cloning targets).
    pub demo: Vec<f32>,
}

impl Batch {
    fn clear(&mut self) {
        self.size = 0;
        self.obs.clear();
        self.next_obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.terminated.clear();
        self.horizon_discount.clear();
        self.demo.clear();
    }
}

/// How many rewards a sampled row sums, and their discount.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    /// Rewards per row, at least 1 (1 = the one-step target of SB3 and the paper).
    pub steps: usize,
    /// The learner's discount factor.
    pub gamma: f32,
}

impl Horizon {
    pub const ONE_STEP: Self = Self {
        steps: 1,
        gamma: 1.0,
    };
}

/// Largest replay buffer, in transitions (SB3's default is 1e6). With the peg-in-hole sizes a
/// transition takes 234 bytes, so this bound keeps a buffer under 2.4 GB.
pub const MAX_TRANSITIONS: usize = 10_000_000;
/// Largest observation or action vector a buffer stores.
pub const MAX_VECTOR: usize = 4096;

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
    horizon: Horizon,
}

impl ReplayBuffer {
    /// Allocate all storage up front (zeroed pages are only touched when written).
    pub fn new(capacity: usize, obs_size: usize, action_size: usize) -> Result<Self> {
        if capacity == 0 || obs_size == 0 || action_size == 0 {
            return Err(Error::Invalid(format!(
                "replay buffer needs positive capacity and sizes, got {capacity}, {obs_size}, {action_size}"
            )));
        }
        // Checked before allocating: an unchecked size aborts the process instead of failing.
        if capacity > MAX_TRANSITIONS || obs_size > MAX_VECTOR || action_size > MAX_VECTOR {
            return Err(Error::Invalid(format!(
                "replay buffer of {capacity} transitions of sizes ({obs_size}, {action_size}) exceeds the bounds ({MAX_TRANSITIONS} transitions, vectors of {MAX_VECTOR})"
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
            horizon: Horizon::ONE_STEP,
        })
    }

    /// Sample rows of `horizon.steps` rewards from now on (the stored transitions are the same
    /// whatever the horizon; it is not saved with them).
    pub fn set_horizon(&mut self, horizon: Horizon) {
        self.horizon = Horizon {
            steps: horizon.steps.max(1),
            ..horizon
        };
    }

    /// Mark the newest transition as the end of its episode: the next one pushed starts
    /// another (a resumed run resets its environment), so no n-step row may join the two.
    pub fn cut_episode(&mut self) {
        if self.len > 0 {
            let newest = (self.pos + self.capacity - 1) % self.capacity;
            // An episode that ended there already keeps its own flag.
            if !self.terminated[newest] {
                self.truncated[newest] = true;
            }
        }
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

    /// The slot of the oldest stored transition (0 until the ring is full).
    pub fn oldest(&self) -> usize {
        if self.len < self.capacity {
            0
        } else {
            self.pos
        }
    }

    /// The `i`-th stored slot (in storage order; the oldest is at [`Self::oldest`]), or `None`
    /// past the filled rows. For diagnostics of what a run explored.
    pub fn transition(&self, i: usize) -> Option<Transition<'_>> {
        if i >= self.len {
            return None;
        }
        let (o, a) = (self.obs_size, self.action_size);
        Some(Transition {
            obs: &self.obs[i * o..(i + 1) * o],
            action: &self.actions[i * a..(i + 1) * a],
            reward: self.rewards[i],
            next_obs: &self.next_obs[i * o..(i + 1) * o],
            terminated: self.terminated[i],
            truncated: self.truncated[i],
        })
    }

    /// Push the newest `n` transitions (oldest first) into `dst`: a finished episode copied
    /// whole, its end flags with it. `n` beyond the stored count copies what is stored.
    pub fn copy_newest_into(&self, n: usize, dst: &mut ReplayBuffer) {
        let n = n.min(self.len);
        for k in (1..=n).rev() {
            let i = (self.pos + self.capacity - k) % self.capacity;
            if let Some(t) = self.transition(i) {
                dst.push(t);
            }
        }
    }

    /// Whether the `i`-th stored slot was a truncation (for tests and diagnostics).
    pub fn truncated_at(&self, i: usize) -> bool {
        self.truncated[i]
    }

    /// Sample `size` transitions uniformly with replacement into `out` (reused allocation).
    pub fn sample_into(&self, size: usize, rng: &mut StdRng, out: &mut Batch) {
        out.clear();
        self.append_sample(size, rng, out, false);
    }

    /// `demo_rows` rows from `demos`, the rest from `self`, in one batch of `size` rows
    /// marked by [`Batch::demo`].
    pub fn sample_mixed_into(
        &self,
        demos: &ReplayBuffer,
        demo_rows: usize,
        size: usize,
        rng: &mut StdRng,
        out: &mut Batch,
    ) {
        out.clear();
        let demo_rows = demo_rows.min(size);
        self.append_sample(size - demo_rows, rng, out, false);
        demos.append_sample(demo_rows, rng, out, true);
    }

    fn append_sample(&self, rows: usize, rng: &mut StdRng, out: &mut Batch, demo: bool) {
        if rows == 0 {
            return;
        }
        assert!(self.len > 0, "sampling from an empty replay buffer");
        let (o, a) = (self.obs_size, self.action_size);
        out.size += rows;
        for _ in 0..rows {
            let i = rng.gen_range(0..self.len);
            let (last, reward, discount) = self.n_step_return(i);
            out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.next_obs
                .extend_from_slice(&self.next_obs[last * o..(last + 1) * o]);
            out.actions
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            out.rewards.push(reward);
            out.terminated
                .push(if self.terminated[last] { 1.0 } else { 0.0 });
            out.horizon_discount.push(discount);
            out.demo.push(if demo { 1.0 } else { 0.0 });
        }
    }

    /// From slot `first`: the slot of the last transition summed, the discounted sum of the
    /// rewards up to it, and γ^(m−1) for m rewards. The sum stops at the horizon, at an
    /// episode's end and before the write position (the slot after it is not its successor).
    fn n_step_return(&self, first: usize) -> (usize, f32, f32) {
        // The first reward as stored, so that one-step rows are the stored transitions exactly.
        let (mut slot, mut reward, mut discount) = (first, self.rewards[first], 1.0f32);
        for _ in 1..self.horizon.steps {
            let next = (slot + 1) % self.capacity;
            if self.terminated[slot] || self.truncated[slot] || next == self.pos {
                break;
            }
            discount *= self.horizon.gamma;
            slot = next;
            reward += discount * self.rewards[slot];
        }
        (slot, reward, discount)
    }

    /// Sample a fresh batch.
    pub fn sample(&self, size: usize, rng: &mut StdRng) -> Batch {
        let mut b = Batch::default();
        self.sample_into(size, rng, &mut b);
        b
    }

    /// The stored transitions as bytes (little-endian; only the filled rows), so a resumed
    /// run continues with the same replay memory.
    pub fn to_bytes(&self) -> Vec<u8> {
        let (n, o, a) = (self.len, self.obs_size, self.action_size);
        let mut out = Vec::with_capacity(BUFFER_MAGIC.len() + 40 + n * (2 * o + a + 3) * 4);
        out.extend_from_slice(BUFFER_MAGIC);
        for v in [self.capacity, o, a, self.pos, n] {
            out.extend_from_slice(&(v as u64).to_le_bytes());
        }
        let floats = [
            &self.obs[..n * o],
            &self.next_obs[..n * o],
            &self.actions[..n * a],
            &self.rewards[..n],
        ];
        for x in floats.into_iter().flatten() {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out.extend(self.terminated[..n].iter().map(|&b| b as u8));
        out.extend(self.truncated[..n].iter().map(|&b| b as u8));
        out
    }

    /// Rebuild a buffer from [`Self::to_bytes`]; any inconsistency is an error, never a panic.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |why: &str| Error::Invalid(format!("replay buffer file: {why}"));
        let rest = bytes
            .strip_prefix(BUFFER_MAGIC)
            .ok_or_else(|| bad("not a pegrl replay buffer (wrong header)"))?;
        if rest.len() < 40 {
            return Err(bad("truncated header"));
        }
        let word = |i: usize| -> u64 {
            u64::from_le_bytes(rest[8 * i..8 * i + 8].try_into().expect("8 bytes"))
        };
        let [capacity, o, a, pos, n] = [0, 1, 2, 3, 4].map(|i| word(i) as usize);
        if capacity == 0 || o == 0 || a == 0 || n > capacity || pos >= capacity {
            return Err(bad("inconsistent sizes"));
        }
        if capacity > MAX_TRANSITIONS || o > MAX_VECTOR || a > MAX_VECTOR {
            return Err(bad(&format!(
                "capacity {capacity} or sizes ({o}, {a}) beyond the bounds ({MAX_TRANSITIONS} transitions, vectors of {MAX_VECTOR})"
            )));
        }
        if n < capacity && pos != n {
            return Err(bad("inconsistent write position"));
        }
        let body = &rest[40..];
        let floats = n
            .checked_mul(2 * o + a + 1)
            .ok_or_else(|| bad("sizes overflow"))?;
        if body.len() != floats * 4 + 2 * n {
            return Err(bad("truncated or padded data"));
        }
        let mut buf = Self::new(capacity, o, a)?;
        let mut values = body[..floats * 4]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")));
        for (dst, len) in [
            (&mut buf.obs, n * o),
            (&mut buf.next_obs, n * o),
            (&mut buf.actions, n * a),
            (&mut buf.rewards, n),
        ] {
            for (d, v) in dst[..len].iter_mut().zip(values.by_ref()) {
                *d = v;
            }
        }
        let flags = &body[floats * 4..];
        for i in 0..n {
            buf.terminated[i] = flags[i] != 0;
            buf.truncated[i] = flags[n + i] != 0;
        }
        buf.pos = pos;
        buf.len = n;
        if let Some(what) = buf.first_non_finite() {
            return Err(bad(&format!("{what} is not finite")));
        }
        Ok(buf)
    }

    /// The first stored value that is NaN or infinite, as "the reward of transition 17", or
    /// `None`. A single one makes every critic update NaN from the batch that samples it.
    pub fn first_non_finite(&self) -> Option<String> {
        let (n, o, a) = (self.len, self.obs_size, self.action_size);
        let fields: [(&str, &[f32], usize); 4] = [
            ("the observation", &self.obs[..n * o], o),
            ("the next observation", &self.next_obs[..n * o], o),
            ("the action", &self.actions[..n * a], a),
            ("the reward", &self.rewards[..n], 1),
        ];
        fields.into_iter().find_map(|(name, values, width)| {
            let i = values.iter().position(|v| !v.is_finite())?;
            Some(format!("{name} of transition {}", i / width))
        })
    }

    /// A copy with another capacity, oldest transitions first (dropping the oldest if it
    /// shrinks): a resumed run may be asked for more steps than the first one planned.
    pub fn resized(&self, capacity: usize) -> Result<Self> {
        let mut out = Self::new(capacity, self.obs_size, self.action_size)?;
        out.horizon = self.horizon;
        let oldest = self.oldest();
        for k in 0..self.len {
            let t = self.transition((oldest + k) % self.capacity);
            out.push(t.expect("k < len"));
        }
        Ok(out)
    }

    /// Observation and action sizes.
    pub fn sizes(&self) -> (usize, usize) {
        (self.obs_size, self.action_size)
    }
}

const BUFFER_MAGIC: &[u8; 8] = b"PEGRLRB1";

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
    fn transition_reads_back_each_slot_in_storage_order() {
        let mut b = ReplayBuffer::new(3, 2, 1).unwrap();
        for k in 0..4 {
            push(&mut b, k as f32, k == 1, k == 2);
        }
        // Slot 0 was overwritten by the fourth push.
        let rewards: Vec<f32> = (0..3).map(|i| b.transition(i).unwrap().reward).collect();
        assert_eq!(rewards, vec![3.0, 1.0, 2.0]);
        let t = b.transition(1).unwrap();
        assert_eq!((t.obs[0], t.next_obs[0], t.action[0]), (1.0, 1.5, 1.0));
        assert!(t.terminated && !t.truncated);
        assert!(b.transition(2).unwrap().truncated);
        assert!(b.transition(3).is_none());
        assert_eq!(b.oldest(), 1);
        assert_eq!(ReplayBuffer::new(3, 2, 1).unwrap().oldest(), 0);
    }

    /// Each sampled row's (first reward k, summed reward, bootstrap k, terminated, discount),
    /// one per distinct first slot.
    fn rows_by_first(b: &ReplayBuffer) -> Vec<(f32, f32, f32, f32, f32)> {
        let batch = b.sample(400, &mut StdRng::seed_from_u64(5));
        let mut rows: Vec<_> = (0..batch.size)
            .map(|i| {
                let (first, next) = (batch.obs[2 * i], batch.next_obs[2 * i] - 0.5);
                let d = batch.horizon_discount[i];
                (first, batch.rewards[i], next, batch.terminated[i], d)
            })
            .collect();
        rows.sort_by(|x, y| x.0.total_cmp(&y.0));
        rows.dedup_by(|x, y| x.0 == y.0);
        rows
    }

    #[test]
    fn an_n_step_row_sums_its_episode_and_stops_at_its_end_and_at_the_write_position() {
        // Episode A: rewards 1, 2, 3 (terminated). Episode B: 4, 5 (truncated). Then 6, 7, the
        // newest, whose successor is not stored yet.
        let mut b = ReplayBuffer::new(10, 2, 1).unwrap();
        for k in 1..=7 {
            push(&mut b, k as f32, k == 3, k == 5);
        }
        b.set_horizon(Horizon {
            steps: 3,
            gamma: 0.5,
        });
        let rows = rows_by_first(&b);
        let expect = [
            (1.0, 1.0 + 0.5 * 2.0 + 0.25 * 3.0, 3.0, 1.0, 0.25),
            (2.0, 2.0 + 0.5 * 3.0, 3.0, 1.0, 0.5),
            (3.0, 3.0, 3.0, 1.0, 1.0),
            (4.0, 4.0 + 0.5 * 5.0, 5.0, 0.0, 0.5),
            (5.0, 5.0, 5.0, 0.0, 1.0),
            (6.0, 6.0 + 0.5 * 7.0, 7.0, 0.0, 0.5),
            (7.0, 7.0, 7.0, 0.0, 1.0),
        ];
        assert_eq!(rows, expect);
        // The same transitions with a one-step horizon are the stored ones, exactly.
        b.set_horizon(Horizon::ONE_STEP);
        for (first, reward, next, _, d) in rows_by_first(&b) {
            assert_eq!((reward, next, d), (first, first, 1.0));
        }
    }

    #[test]
    fn an_n_step_row_does_not_wrap_into_the_oldest_slot_or_across_a_cut() {
        // Capacity 4 after 6 pushes holds 3, 4, 5, 6 with 6 in slot 1 and 3 (the oldest) in slot 2.
        let mut b = ReplayBuffer::new(4, 2, 1).unwrap();
        for k in 1..=6 {
            push(&mut b, k as f32, false, false);
        }
        b.set_horizon(Horizon {
            steps: 2,
            gamma: 0.5,
        });
        let rows = rows_by_first(&b);
        let expect = [
            (3.0, 3.0 + 0.5 * 4.0, 4.0, 0.0, 0.5),
            (4.0, 4.0 + 0.5 * 5.0, 5.0, 0.0, 0.5),
            (5.0, 5.0 + 0.5 * 6.0, 6.0, 0.0, 0.5),
            (6.0, 6.0, 6.0, 0.0, 1.0),
        ];
        assert_eq!(rows, expect);
        // A resumed run starts a new episode after the newest stored transition.
        b.cut_episode();
        push(&mut b, 7.0, false, false);
        let rows = rows_by_first(&b);
        assert_eq!(rows[2], (6.0, 6.0, 6.0, 0.0, 1.0));
        assert_eq!(rows[1], (5.0, 5.0 + 0.5 * 6.0, 6.0, 0.0, 0.5));
        // A copy keeps the horizon; a cut leaves a terminal slot as it was.
        assert_eq!(rows_by_first(&b.resized(8).unwrap()), rows);
        push(&mut b, 8.0, true, false);
        b.cut_episode();
        let newest = b.transition(3).unwrap();
        assert!(newest.terminated && !newest.truncated);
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
    fn bytes_round_trip_exactly_and_reject_damage() {
        let mut b = ReplayBuffer::new(5, 2, 1).unwrap();
        for k in 0..7 {
            push(&mut b, k as f32 + 0.25, k % 3 == 0, k % 2 == 0);
        }
        let bytes = b.to_bytes();
        let c = ReplayBuffer::from_bytes(&bytes).unwrap();
        assert_eq!(c.to_bytes(), bytes);
        assert_eq!((c.len(), c.pos, c.capacity()), (5, 2, 5));
        let x = b.sample(64, &mut StdRng::seed_from_u64(1));
        let y = c.sample(64, &mut StdRng::seed_from_u64(1));
        assert_eq!(
            (x.obs, x.rewards, x.terminated),
            (y.obs, y.rewards, y.terminated)
        );
        for i in 0..5 {
            assert_eq!(b.truncated_at(i), c.truncated_at(i));
        }
        assert!(ReplayBuffer::from_bytes(&bytes[..bytes.len() - 1]).is_err());
        assert!(ReplayBuffer::from_bytes(&bytes[..20]).is_err());
        assert!(ReplayBuffer::from_bytes(b"PEGRLRB0rest").is_err());
        let mut wrong = bytes.clone();
        wrong[8 + 32] = 9; // len > capacity
        assert!(ReplayBuffer::from_bytes(&wrong).is_err());
    }

    /// Issue 13, items 6 and 10: a NaN in a stored reward and a capacity field of 1e15 are
    /// errors that say so, before anything is allocated for them.
    #[test]
    fn bytes_with_nan_or_a_huge_capacity_are_refused() {
        let mut b = ReplayBuffer::new(4, 2, 1).unwrap();
        for k in 0..3 {
            push(&mut b, k as f32, false, false);
        }
        let bytes = b.to_bytes();
        let floats_at = 8 + 40;
        let reward_of = |i: usize| floats_at + (2 * 3 * 2 + 3 + i) * 4;
        let mut nan = bytes.clone();
        nan[reward_of(2)..reward_of(2) + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let err = ReplayBuffer::from_bytes(&nan).unwrap_err().to_string();
        assert!(
            err.contains("the reward of transition 2 is not finite"),
            "{err}"
        );
        let mut huge = bytes.clone();
        huge[8..16].copy_from_slice(&1_000_000_000_000_000u64.to_le_bytes());
        let err = ReplayBuffer::from_bytes(&huge).unwrap_err().to_string();
        assert!(err.contains("capacity 1000000000000000"), "{err}");
        assert!(ReplayBuffer::new(MAX_TRANSITIONS + 1, 2, 1).is_err());
    }

    #[test]
    fn resizing_keeps_the_newest_in_order() {
        let mut b = ReplayBuffer::new(3, 2, 1).unwrap();
        for k in 0..5 {
            push(&mut b, k as f32, false, false);
        }
        let grown = b.resized(6).unwrap();
        assert_eq!(grown.len(), 3);
        assert_eq!(grown.rewards[..3], [2.0, 3.0, 4.0]);
        let shrunk = b.resized(2).unwrap();
        let mut r = shrunk.rewards.clone();
        r.sort_by(f32::total_cmp);
        assert_eq!(r, [3.0, 4.0]);
    }

    #[test]
    fn mixed_batches_mark_the_demonstrations() {
        let mut main = ReplayBuffer::new(10, 2, 1).unwrap();
        let mut demos = ReplayBuffer::new(10, 2, 1).unwrap();
        push(&mut main, 1.0, false, false);
        push(&mut demos, 7.0, false, false);
        let mut batch = Batch::default();
        main.sample_mixed_into(&demos, 3, 8, &mut StdRng::seed_from_u64(0), &mut batch);
        assert_eq!(batch.size, 8);
        for i in 0..8 {
            let from_demo = batch.rewards[i] == 7.0;
            assert_eq!(batch.demo[i], if from_demo { 1.0 } else { 0.0 });
            assert_eq!(from_demo, i >= 5);
        }
        main.sample_into(4, &mut StdRng::seed_from_u64(0), &mut batch);
        assert_eq!((batch.size, batch.demo.len()), (4, 4));
        assert!(batch.demo.iter().all(|&d| d == 0.0));
    }

    #[test]
    fn copying_the_newest_keeps_order_and_end_flags_across_the_ring_seam() {
        let mut ring = ReplayBuffer::new(4, 2, 1).unwrap();
        for k in 0..6 {
            push(&mut ring, k as f32, k == 5, k == 2);
        }
        let mut dst = ReplayBuffer::new(10, 2, 1).unwrap();
        ring.copy_newest_into(3, &mut dst);
        let copied: Vec<(f32, bool, bool)> = (0..dst.len())
            .filter_map(|i| dst.transition(i))
            .map(|t| (t.reward, t.terminated, t.truncated))
            .collect();
        assert_eq!(
            copied,
            [(3.0, false, false), (4.0, false, false), (5.0, true, false)]
        );
        // More than is stored: the four stored, oldest first.
        let mut all = ReplayBuffer::new(10, 2, 1).unwrap();
        ring.copy_newest_into(9, &mut all);
        let rewards: Vec<f32> = (0..all.len())
            .filter_map(|i| all.transition(i))
            .map(|t| t.reward)
            .collect();
        assert_eq!(rewards, [2.0, 3.0, 4.0, 5.0]);
        assert!(all.truncated_at(0));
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
