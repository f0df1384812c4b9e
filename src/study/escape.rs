//! The stall escape, how agents act unless `--acting mean` says otherwise: `tanh(mean)`
//! while the episode makes progress, and a sample of the agent's own stochastic policy while it
//! makes none. Progress is the distance to the given goal shrinking, or, with the peg on
//! something, the tip moving along it: a search on the face moves away from the given goal on
//! purpose and is left alone, a peg that rests or bounces at one spot is not.
//!
//! Why: SAC's critics value the stochastic policy, whose noise moves it on from a hover (or
//! from a light press beside the hole) within a few steps, so there the critics hardly rank the
//! mean's action and the mean gets no push; the deterministic policy can then wait, circle or
//! bounce until the time limit while the policy that trained inserts (docs/experiments.md). The
//! escape acts as that policy only where the mean makes no progress, so an agent that never
//! stalls acts exactly as without it.

use std::borrow::BorrowMut;
use std::marker::PhantomData;

use burn::tensor::backend::AutodiffBackend;
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use serde::Serialize;

use crate::config::ObservationConfig;
use crate::env::Policy;
use crate::error::Result;
use crate::sac::{Backend, Deterministic, SacAgent};
use crate::sim::PegInHoleEnv;
use crate::sim::task::{force_from_observation, goal_error_from_observation};
use crate::study::eval::{EvalReport, evaluate};

/// Progress: the distance to the given goal shrinks by at least this much (m)…
pub const PROGRESS_M: f64 = 5e-4;
/// …or, in contact, the tip moves at least this far across (m, in the face's plane)…
pub const SEARCH_M: f64 = 1e-3;
/// …within this many steps (1 s at 20 Hz), or the episode counts as stuck…
pub const PATIENCE_STEPS: usize = 20;
/// …where the peg is in contact when the measured force is at least this (N).
pub const CONTACT_N: f64 = 1.0;

/// Whether an episode is stuck: its distance to the goal has not shrunk by `progress` below the
/// episode's best for `patience` steps, and no step in contact has taken the tip `search`
/// across from where it stood at the last progress. Pure bookkeeping, no policy.
#[derive(Debug, Clone)]
pub struct ProgressWatch {
    progress: f64,
    search: f64,
    patience: usize,
    best: f64,
    anchor: Option<[f64; 2]>,
    since_progress: usize,
}

impl ProgressWatch {
    pub fn new(progress: f64, search: f64, patience: usize) -> Self {
        Self {
            progress,
            search,
            patience,
            best: f64::INFINITY,
            anchor: None,
            since_progress: 0,
        }
    }

    /// Forget the episode (call at its start).
    pub fn reset(&mut self) {
        self.best = f64::INFINITY;
        self.anchor = None;
        self.since_progress = 0;
    }

    /// Record this step's tip-to-goal vector (m) and whether the peg touches something; true
    /// while the episode is stuck.
    pub fn stuck(&mut self, error: &Vector3<f64>, in_contact: bool) -> bool {
        let distance = error.norm();
        let across = [error.x, error.y];
        let anchor = *self.anchor.get_or_insert(across);
        let moved = (across[0] - anchor[0]).hypot(across[1] - anchor[1]);
        if distance < self.best - self.progress || (in_contact && moved >= self.search) {
            self.best = self.best.min(distance);
            self.anchor = Some(across);
            self.since_progress = 0;
        } else {
            self.since_progress += 1;
        }
        self.since_progress >= self.patience
    }
}

impl Default for ProgressWatch {
    fn default() -> Self {
        Self::new(PROGRESS_M, SEARCH_M, PATIENCE_STEPS)
    }
}

/// The deterministic policy of an agent with the stall escape. Its noise comes from its own
/// seeded stream, apart from the agent's: an evaluation is repeatable and leaves the agent's
/// training stream as it was.
/// `A` is the agent or a borrow of it.
pub struct StallEscape<B: AutodiffBackend, A: BorrowMut<SacAgent<B>>> {
    agent: A,
    observation: ObservationConfig,
    watch: ProgressWatch,
    rng: StdRng,
    /// The last action was a sample.
    sampled: bool,
    backend: PhantomData<B>,
}

/// How a learned agent acts in an evaluation: `tanh(mean)`, or with the stall escape.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Acting {
    Mean,
    /// How agents act unless told otherwise: the stall escape changes nothing while the mean
    /// makes progress, and takes the agents out of the stalls their means fall into.
    #[default]
    StallEscape,
}

impl Acting {
    /// The other way of acting.
    pub fn other(self) -> Self {
        match self {
            Self::Mean => Self::StallEscape,
            Self::StallEscape => Self::Mean,
        }
    }

    /// "mean" or "escape", as reports name it.
    pub fn label(self) -> &'static str {
        match self {
            Self::Mean => "mean",
            Self::StallEscape => "escape",
        }
    }

    /// Evaluate `agent`, acting this way, on the first `episodes` starts of `env`.
    pub fn evaluate(
        self,
        env: &mut PegInHoleEnv,
        agent: &mut SacAgent<Backend>,
        episodes: usize,
    ) -> Result<EvalReport> {
        match self {
            Self::Mean => evaluate(env, &mut Deterministic(agent), episodes),
            Self::StallEscape => {
                let observation = env.task().observation.clone();
                evaluate(env, &mut StallEscape::new(agent, observation), episodes)
            }
        }
    }
}

/// Seed of the escape's noise stream.
const ESCAPE_SEED: u64 = 0x5747_4c4c;

impl<B: AutodiffBackend, A: BorrowMut<SacAgent<B>>> StallEscape<B, A> {
    pub fn new(agent: A, observation: ObservationConfig) -> Self {
        Self {
            agent,
            observation,
            watch: ProgressWatch::default(),
            rng: StdRng::seed_from_u64(ESCAPE_SEED),
            sampled: false,
            backend: PhantomData,
        }
    }
}

impl<B: AutodiffBackend, A: BorrowMut<SacAgent<B>>> Policy for StallEscape<B, A> {
    fn begin_episode(&mut self) {
        self.watch.reset();
    }

    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        let error = goal_error_from_observation(&self.observation, obs);
        let in_contact = force_from_observation(&self.observation, obs).norm() >= CONTACT_N;
        let agent = self.agent.borrow_mut();
        self.sampled = self.watch.stuck(&error, in_contact);
        if !self.sampled {
            return agent.act(obs, true);
        }
        let noise: Vec<f32> = (0..agent.action_size())
            .map(|_| self.rng.sample(StandardNormal))
            .collect();
        agent.act_sampled(obs, &noise)
    }

    fn sampled(&self) -> bool {
        self.sampled
    }

    fn observation_size(&self) -> Option<usize> {
        Some(self.agent.borrow().observation_size())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tip `depth` above the goal along z, `across` from it in x.
    fn at(across: f64, depth: f64) -> Vector3<f64> {
        Vector3::new(across, 0.0, depth)
    }

    #[test]
    fn steady_approach_is_never_stuck() {
        let mut watch = ProgressWatch::new(5e-4, 1e-3, 3);
        // 1 mm closer every step: progress at every step.
        assert!((0..50).all(|k| !watch.stuck(&at(0.0, 0.05 - 1e-3 * f64::from(k)), false)));
    }

    #[test]
    fn a_hover_is_stuck_after_patience_and_progress_clears_it() {
        let mut watch = ProgressWatch::new(5e-4, 1e-3, 3);
        assert!(!watch.stuck(&at(0.0, 0.010), false));
        // Three steps within 0.5 mm of the best: stuck at the third.
        assert!(!watch.stuck(&at(0.0, 0.0098), false));
        assert!(!watch.stuck(&at(0.0, 0.0101), false));
        assert!(watch.stuck(&at(0.0, 0.0097), false));
        assert!(watch.stuck(&at(0.0, 0.0099), false));
        // 1 mm below the best: progress, no longer stuck.
        assert!(!watch.stuck(&at(0.0, 0.009), false));
    }

    #[test]
    fn a_circling_hover_is_stuck_and_reset_forgets_the_episode() {
        let mut watch = ProgressWatch::new(5e-4, 1e-3, 5);
        // A cycle between 5 and 6.5 mm never beats its best by 0.5 mm.
        let cycle = [0.0065, 0.0058, 0.0052, 0.0055, 0.0061];
        let stuck: Vec<bool> = (0..20)
            .map(|k| watch.stuck(&at(0.0, cycle[k % 5]), false))
            .collect();
        assert!(stuck[..4].iter().all(|s| !s), "{stuck:?}");
        assert!(stuck[8..].iter().all(|s| *s), "{stuck:?}");
        watch.reset();
        assert!(!watch.stuck(&at(0.0, 0.006), false));
    }

    #[test]
    fn a_search_across_the_face_is_never_stuck() {
        let mut watch = ProgressWatch::new(5e-4, 1e-3, 5);
        assert!(!watch.stuck(&at(0.0, 0.020), false));
        // On the face, 20 mm above the goal, sliding 0.4 mm a step away from it (1 mm across
        // every third step), for as long as it takes; the last step, 19.2 mm across, is progress.
        assert!((0..=48).all(|k| !watch.stuck(&at(4e-4 * f64::from(k), 0.020), true)));
        // Lifted off and hovering: stuck after the patience.
        let lifted: Vec<bool> = (0..6)
            .map(|_| watch.stuck(&at(0.02, 0.027), false))
            .collect();
        assert_eq!(lifted, [false, false, false, false, true, true]);
    }

    #[test]
    fn a_peg_bouncing_at_one_spot_on_the_face_is_stuck() {
        let mut watch = ProgressWatch::new(5e-4, 1e-3, 3);
        // Touching, lifting 0.5 mm and touching again, within 0.6 mm across: no progress.
        let bounce = [
            (0.0, 0.020, true),
            (3e-4, 0.0205, false),
            (6e-4, 0.020, true),
        ];
        let stuck: Vec<bool> = (0..9)
            .map(|k| {
                let (x, z, contact) = bounce[k % 3];
                watch.stuck(&at(x, z), contact)
            })
            .collect();
        assert_eq!(stuck[..3], [false, false, false], "{stuck:?}");
        assert!(stuck[3..].iter().all(|s| *s), "{stuck:?}");
    }
}
