//! `pegrl bench`: the SPEC's performance figures, measured side by side in one run.
//!
//! - one SAC gradient step of the shipped configuration (`configs/sac.toml`: batch 256, paper
//!   networks, critic + actor + entropy + Polyak, behaviour cloning on a quarter of the batch);
//! - per robot, one environment learning step against the bare `mj_step` calls it contains;
//! - per robot, end-to-end training steps/s (act + env step + buffer + one gradient step).

use std::time::Instant;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::config::TaskConfig;
use crate::env::Environment;
use crate::error::Result;
use crate::sac::{Backend, Batch, ReplayBuffer, SacAgent, SacConfig};
use crate::sim::PegInHoleEnv;
use crate::sim::bench::{EnvBench, bench_env};
use crate::study::train::transition;

/// Everything `pegrl bench` measures.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub gradient_step_ms: f64,
    pub gradient_steps_timed: usize,
    pub env: Vec<EnvBench>,
    /// (robot, training steps per second).
    pub training_steps_per_s: Vec<(String, f64)>,
}

/// End-to-end training throughput on `env` over `steps` steps after a 300-step warm fill.
pub fn training_throughput(env: &mut dyn Environment, cfg: &SacConfig, steps: u64) -> Result<f64> {
    let (o, a) = (env.observation_size(), env.action_size());
    let mut agent = SacAgent::<Backend>::new(cfg.clone(), o, a, 0, &Default::default())?;
    let mut buffer = ReplayBuffer::new(100_000, o, a)?;
    // Demonstration rows come from the warm-up transitions, as many as the recipe's fraction.
    let mut demos = ReplayBuffer::new(10_000, o, a)?;
    let demo_rows = (cfg.demo_fraction * cfg.batch_size as f32).round() as usize;
    let mut rng = StdRng::seed_from_u64(0);
    let mut batch = Batch::default();
    let mut obs = env.reset(&mut rng)?;
    let warm = cfg.batch_size as u64 + 44;
    let mut start = Instant::now();
    for step in 0..warm + steps {
        if step == warm {
            start = Instant::now();
        }
        let action: Vec<f32> = if step < warm {
            (0..a).map(|_| rng.gen_range(-1.0..1.0)).collect()
        } else {
            agent.act(&obs, false)
        };
        let s = env.step(&action);
        let t = transition(&obs, &action, &s);
        if step < warm {
            demos.push(t);
        }
        buffer.push(t);
        if step >= warm {
            buffer.sample_mixed_into(&demos, demo_rows, cfg.batch_size, &mut rng, &mut batch);
            agent.update(&batch);
        }
        obs = if s.done() {
            env.reset(&mut rng)?
        } else {
            s.observation
        };
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

pub fn run_bench(gradient_steps: usize, env_steps: usize, train_steps: u64) -> Result<BenchReport> {
    let task = TaskConfig::load(&TaskConfig::default_path())?;
    let sac = SacConfig::load(&crate::config::project_root().join("configs/sac.toml"))?;
    eprintln!("timing {gradient_steps} SAC gradient steps of configs/sac.toml …");
    let grad = crate::sac::bench::gradient_step_median(&sac, gradient_steps)?;
    let mut env_reports = Vec::new();
    let mut train_reports = Vec::new();
    for robot in ["ur5e", "panda"] {
        let mut env = PegInHoleEnv::by_name(robot, task.clone())?;
        eprintln!("timing {env_steps} environment steps on {robot} …");
        env_reports.push(bench_env(&mut env, env_steps)?);
        eprintln!("timing {train_steps} training steps on {robot} …");
        train_reports.push((
            robot.to_string(),
            training_throughput(&mut env, &sac, train_steps)?,
        ));
    }
    let report = BenchReport {
        gradient_step_ms: grad.as_secs_f64() * 1e3,
        gradient_steps_timed: gradient_steps,
        env: env_reports,
        training_steps_per_s: train_reports,
    };
    println!(
        "SAC gradient step of configs/sac.toml (batch {}, actor {:?}, critics {:?}, obs 24, act 9, cloning weight {} on {:.0} % demonstrations): median {:.2} ms over {} steps (target ≤ 8 ms)",
        sac.batch_size,
        sac.actor_hidden,
        sac.critic_hidden,
        sac.bc_weight,
        100.0 * sac.demo_fraction,
        report.gradient_step_ms,
        gradient_steps
    );
    println!(
        "| robot | env learning step (µs) | bare mj_step × {} (µs) | ratio (target ≤ 1.25) | training steps/s |",
        report.env.first().map_or(0, |e| e.mj_steps_per_step)
    );
    println!("|---|---|---|---|---|");
    for (e, (_, sps)) in report.env.iter().zip(&report.training_steps_per_s) {
        println!(
            "| {} | {:.1} | {:.1} | {:.3} | {:.1} |",
            e.robot, e.env_step_us, e.bare_physics_us, e.ratio, sps
        );
    }
    Ok(report)
}
