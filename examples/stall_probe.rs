//! Whether a checkpoint's failures on the fixed starts are a stall of its deterministic policy:
//! the same starts under `tanh(mean)`, under `tanh(mean)` plus small Gaussian noise on each
//! action, and under the agent's own stochastic policy (the one that trained). A policy that
//! waits at a fixed point times out deterministically and inserts once anything moves it on
//! (docs/results.md, "Why the evaluations fall to zero").
//!
//! A last row acts with the stall escape of `pegrl eval --stall-escape` (`study::escape`).
//!
//! cargo run --release --example stall_probe -- ROBOT TASK.toml MODEL.mpk EPISODES NOISE_STD

use std::path::Path;

use pegrl::config::TaskConfig;
use pegrl::env::Policy;
use pegrl::error::{Error, Result};
use pegrl::sac::{Backend, SacAgent};
use pegrl::sim::env::PegInHoleEnv;
use pegrl::study::escape::StallEscape;
use pegrl::study::eval::{EvalReport, evaluate};
use pegrl::study::scenarios::load_agent;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// How the probe acts: the mean, the mean with fixed noise, or a sample of the policy.
#[derive(Clone, Copy)]
enum Mode {
    Mean,
    MeanPlusNoise,
    Sample,
}

struct Probe {
    agent: SacAgent<Backend>,
    mode: Mode,
    noise_std: f32,
    rng: StdRng,
}

impl Policy for Probe {
    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        match self.mode {
            Mode::Mean => self.agent.act(obs, true),
            Mode::Sample => self.agent.act(obs, false),
            Mode::MeanPlusNoise => {
                let (std, rng) = (self.noise_std, &mut self.rng);
                self.agent
                    .act(obs, true)
                    .into_iter()
                    .map(|a| (a + std * rng.sample::<f32, _>(StandardNormal)).clamp(-1.0, 1.0))
                    .collect()
            }
        }
    }
}

fn main() {
    if let Err(e) = run() {
        eprintln!("stall_probe: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [robot, task, model, episodes, std] = args.as_slice() else {
        return Err(Error::Invalid(
            "usage: stall_probe ROBOT TASK.toml MODEL.mpk EPISODES NOISE_STD".into(),
        ));
    };
    let episodes: usize = episodes
        .parse()
        .map_err(|_| Error::Invalid(format!("EPISODES = {episodes:?} is not a whole number")))?;
    let std: f32 = std
        .parse()
        .ok()
        .filter(|s: &f32| s.is_finite() && *s >= 0.0)
        .ok_or_else(|| Error::Invalid(format!("NOISE_STD = {std:?} is not a number ≥ 0")))?;
    let task = TaskConfig::load(Path::new(task))?;
    let mut env = PegInHoleEnv::by_name(robot, task.clone())?;
    let modes = [
        ("tanh(mean)", Mode::Mean),
        ("tanh(mean) + noise", Mode::MeanPlusNoise),
        ("stochastic policy", Mode::Sample),
    ];
    println!("mode,success_pct,timeouts,collisions,mean_steps,mean_peak_n");
    let print = |name: &str, r: &EvalReport| {
        println!(
            "{name},{:.0},{},{},{:.1},{:.1}",
            r.success_rate_pct, r.timeouts, r.collisions, r.mean_steps, r.mean_peak_force
        )
    };
    for (name, mode) in modes {
        let mut probe = Probe {
            agent: load_agent(Path::new(model))?,
            mode,
            noise_std: std,
            rng: StdRng::seed_from_u64(0),
        };
        print(name, &evaluate(&mut env, &mut probe, episodes)?);
    }
    let mut escape = StallEscape::new(load_agent(Path::new(model))?, task.observation.clone());
    print("stall escape", &evaluate(&mut env, &mut escape, episodes)?);
    Ok(())
}
