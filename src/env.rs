//! The interface between a learner and a task: [`Environment`].
//!
//! The SAC learner (`sac/`), the training loop and the evaluator (`study/`) only see this
//! trait, so they can be tested on a classic-control task (`classic::Pendulum`) before they
//! drive the MuJoCo peg-in-hole task (`sim::PegInHoleEnv`).

use rand::rngs::StdRng;

use crate::error::Result;

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Outcome {
    /// The task was completed (terminal).
    Success,
    /// A robot link touched the scene or the contact force exceeded its limit (terminal).
    Collision,
    /// The step limit was reached (a truncation: the learner bootstraps through it).
    Timeout,
    /// The simulation went unstable (MuJoCo warning or NaN); counted as a failure (terminal).
    Unstable,
}

/// The result of one learning step.
#[derive(Debug, Clone)]
pub struct Step {
    pub observation: Vec<f32>,
    pub reward: f32,
    /// The episode ended in a terminal state: do not bootstrap from `observation`.
    pub terminated: bool,
    /// The episode was cut by the time limit: bootstrap from `observation`.
    pub truncated: bool,
    /// Set on the last step of an episode.
    pub outcome: Option<Outcome>,
    /// Largest contact force norm seen during this step, in newtons (0 where not applicable).
    pub peak_force: f32,
    /// The part of `reward` that prices contact force (≤ 0; 0 in a task without the price).
    pub force_cost: f32,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A task with a continuous action space in [-1, 1]^n.
pub trait Environment {
    fn observation_size(&self) -> usize;
    fn action_size(&self) -> usize;
    /// Start a training episode drawn from `rng`; returns the first observation.
    fn reset(&mut self, rng: &mut StdRng) -> Result<Vec<f32>>;
    /// Number of fixed evaluation starts.
    fn eval_starts(&self) -> usize;
    /// Start the `index`-th fixed evaluation episode; returns the first observation.
    fn reset_eval(&mut self, index: usize) -> Result<Vec<f32>>;
    /// Apply one action (each component in [-1, 1]) for one learning step.
    fn step(&mut self, action: &[f32]) -> Step;
}

/// Something that chooses actions from observations: a learned actor or a script.
pub trait Policy {
    /// Called before the first step of every episode (scripts reset their phase here).
    fn begin_episode(&mut self) {}
    /// The action in [-1, 1]^n for `observation`.
    fn act(&mut self, observation: &[f32]) -> Vec<f32>;
    /// Whether the last action was a sample of a learned policy rather than its deterministic
    /// choice (the stall escape acting).
    fn sampled(&self) -> bool {
        false
    }
    /// The observation length a learned policy takes (`None`: any, as a script's).
    fn observation_size(&self) -> Option<usize> {
        None
    }
}

/// A learned policy must take the environment's observations: an agent trained with another
/// observation (`[observation] time`) is refused with one line, not fed the wrong inputs.
pub fn check_observation_size(
    policy: &dyn Policy,
    env: &dyn Environment,
) -> crate::error::Result<()> {
    match policy.observation_size() {
        Some(n) if n != env.observation_size() => Err(crate::error::Error::Invalid(format!(
            "the agent observes {n} inputs, the task {} (is `[observation] time` the one it trained with?)",
            env.observation_size()
        ))),
        _ => Ok(()),
    }
}
