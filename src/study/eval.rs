//! Evaluation of any [`Policy`] over an environment's first N fixed starts
//! (SB3 `common/evaluation.py` `evaluate_policy`, deterministic), as a serializable report.

use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

use crate::env::{Environment, Outcome};
use crate::error::{Error, Result};
use crate::study::recipe::MAX_VALIDATION_EPISODES;

pub use crate::env::Policy;

impl<F: FnMut(&[f32]) -> Vec<f32>> Policy for F {
    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        self(obs)
    }
}

/// Safety cap on episode length; environments are expected to truncate long before.
pub const MAX_EPISODE_STEPS: usize = 1_000_000;

/// Aggregate results over the evaluated starts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub episodes: usize,
    pub successes: usize,
    pub success_rate_pct: f64,
    /// Mean length over all episodes.
    pub mean_steps: f64,
    /// Mean length over successful episodes only (`None` if there were none).
    pub mean_steps_success: Option<f64>,
    pub collisions: usize,
    pub timeouts: usize,
    pub unstable: usize,
    pub mean_return: f64,
    /// Population standard deviation of the episode returns.
    pub std_return: f64,
    /// Mean over episodes of each episode's peak contact force, N.
    pub mean_peak_force: f64,
    /// Largest peak contact force over all episodes, N.
    pub max_peak_force: f64,
    pub returns: Vec<f64>,
    pub lengths: Vec<usize>,
    pub outcomes: Vec<Option<Outcome>>,
    /// Episodes in which the policy acted on a sample at least once (the stall escape).
    #[serde(default)]
    pub escaped: usize,
}

/// Run `policy` from each of the first `episodes` fixed starts of `env`.
pub fn evaluate(
    env: &mut dyn Environment,
    policy: &mut dyn Policy,
    episodes: usize,
) -> Result<EvalReport> {
    if episodes == 0 || episodes > env.eval_starts() {
        return Err(Error::Invalid(format!(
            "asked for {episodes} evaluation episodes; the environment has {} fixed starts",
            env.eval_starts()
        )));
    }
    evaluate_from(env, policy, episodes, &mut |env, index| {
        env.reset_eval(index)
    })
}

/// Like [`evaluate`], from `episodes` training-distribution starts drawn with seeds
/// `seed, seed + 1, …`: fixed validation starts apart from the 100 test starts, for choosing
/// a checkpoint without looking at the test set.
pub fn validate(
    env: &mut dyn Environment,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
) -> Result<EvalReport> {
    if episodes == 0 || episodes > MAX_VALIDATION_EPISODES {
        return Err(Error::Invalid(format!(
            "asked for {episodes} episodes on drawn starts; they must be in 1..={MAX_VALIDATION_EPISODES}"
        )));
    }
    evaluate_from(env, policy, episodes, &mut |env, index| {
        env.reset(&mut StdRng::seed_from_u64(seed.wrapping_add(index as u64)))
    })
}

type ResetFn<'a> = dyn FnMut(&mut dyn Environment, usize) -> Result<Vec<f32>> + 'a;

fn evaluate_from(
    env: &mut dyn Environment,
    policy: &mut dyn Policy,
    episodes: usize,
    reset: &mut ResetFn<'_>,
) -> Result<EvalReport> {
    crate::env::check_observation_size(policy, env)?;
    let mut r = EvalReport {
        episodes,
        ..Default::default()
    };
    let mut peaks = Vec::with_capacity(episodes);
    for index in 0..episodes {
        let mut obs = reset(env, index)?;
        policy.begin_episode();
        let (mut ret, mut len, mut peak) = (0.0f64, 0usize, 0.0f64);
        let mut escaped = false;
        let outcome = loop {
            let action = policy.act(&obs);
            escaped |= policy.sampled();
            let step = env.step(&action);
            ret += step.reward as f64;
            len += 1;
            peak = peak.max(step.peak_force as f64);
            if step.done() {
                break step.outcome;
            }
            if len >= MAX_EPISODE_STEPS {
                return Err(Error::Simulation(format!(
                    "evaluation episode {index} did not end within {MAX_EPISODE_STEPS} steps"
                )));
            }
            obs = step.observation;
        };
        match outcome {
            Some(Outcome::Success) => r.successes += 1,
            Some(Outcome::Collision) => r.collisions += 1,
            Some(Outcome::Timeout) => r.timeouts += 1,
            Some(Outcome::Unstable) => r.unstable += 1,
            None => {}
        }
        r.escaped += usize::from(escaped);
        r.returns.push(ret);
        r.lengths.push(len);
        r.outcomes.push(outcome);
        peaks.push(peak);
    }
    let n = episodes as f64;
    r.success_rate_pct = 100.0 * r.successes as f64 / n;
    r.mean_steps = r.lengths.iter().sum::<usize>() as f64 / n;
    let succ: Vec<usize> = r
        .lengths
        .iter()
        .zip(&r.outcomes)
        .filter(|(_, o)| **o == Some(Outcome::Success))
        .map(|(l, _)| *l)
        .collect();
    r.mean_steps_success =
        (!succ.is_empty()).then(|| succ.iter().sum::<usize>() as f64 / succ.len() as f64);
    r.mean_return = r.returns.iter().sum::<f64>() / n;
    r.std_return = (r
        .returns
        .iter()
        .map(|x| (x - r.mean_return).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    r.mean_peak_force = peaks.iter().sum::<f64>() / n;
    r.max_peak_force = peaks.iter().copied().fold(0.0, f64::max);
    Ok(r)
}
