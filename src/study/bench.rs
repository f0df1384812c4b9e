//! `pegrl bench`: the SPEC's performance figures, measured side by side in one run.
//!
//! - one SAC gradient step of the shipped configuration (`configs/sac.toml`: batch 256, paper
//!   networks, critic + actor + entropy + Polyak, behaviour cloning on a quarter of the batch);
//! - per robot, one environment learning step against the bare `mj_step` calls it contains;
//! - per robot, end-to-end training steps/s through the training loop (act + env step + buffer
//!   + one gradient step + logging and checks).

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::config::TaskConfig;
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::sac::SacConfig;
use crate::sim::PegInHoleEnv;
use crate::sim::bench::{EnvBench, bench_env};
use crate::sim::scripted::{ScriptParams, ScriptedPolicy};
use crate::study::train::{JudgingCells, TrainOptions, train_with_demonstrator};

/// Everything `pegrl bench` measures.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub gradient_step_ms: f64,
    pub gradient_steps_timed: usize,
    pub env: Vec<EnvBench>,
    /// (robot, training steps per second).
    pub training_steps_per_s: Vec<(String, f64)>,
}

/// End-to-end training steps/s through the training loop itself (`train_with_demonstrator`
/// with the shipped SAC configuration and moment-guided demonstrations): two runs from the
/// same seed, `warm` and `warm + steps` env steps long, timed whole, so that what both share
/// (set-up, demonstrations, the final evaluation) cancels in the difference.
pub fn training_throughput(
    env: &mut dyn Environment,
    task: &TaskConfig,
    cfg: &SacConfig,
    steps: u64,
) -> Result<f64> {
    // Past the demonstrations (at most DEMOS whole episodes) and the random warm-up, so
    // every step of the difference learns.
    const DEMOS: usize = 5;
    let warm = cfg.learning_starts + (DEMOS * task.reward.max_steps) as u64;
    let mut timed_run = |total: u64| -> Result<f64> {
        let mut opts = TrainOptions::new(total, 0);
        opts.progress = false;
        opts.eval_every = 0;
        opts.eval_episodes = 1;
        opts.demo_episodes = DEMOS;
        let mut script = ScriptedPolicy::new(task, ScriptParams::moment());
        let start = Instant::now();
        train_with_demonstrator(env, cfg, &opts, Some(&mut script), JudgingCells::default())?;
        Ok(start.elapsed().as_secs_f64())
    };
    let short = timed_run(warm)?;
    let long = timed_run(warm + steps)?;
    if long <= short {
        return Err(Error::Invalid(format!(
            "training rate not measurable: {} more steps took no longer ({long:.3} s against \
             {short:.3} s); time more of them (--train-steps)",
            steps
        )));
    }
    Ok(steps as f64 / (long - short))
}

/// The figures for the SAC configuration in `sac_path` (`None`: the shipped `configs/sac.toml`).
pub fn run_bench(
    sac_path: Option<&Path>,
    gradient_steps: usize,
    env_steps: usize,
    train_steps: u64,
) -> Result<BenchReport> {
    let task = TaskConfig::load(&TaskConfig::default_path())?;
    let shipped = crate::config::project_root().join("configs/sac.toml");
    let sac = SacConfig::load(sac_path.unwrap_or(&shipped))?;
    let name = sac_path.map_or("configs/sac.toml".into(), |p| p.display().to_string());
    eprintln!("timing {gradient_steps} SAC gradient steps of {name} …");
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
            training_throughput(&mut env, &task, &sac, train_steps)?,
        ));
    }
    let report = BenchReport {
        gradient_step_ms: grad.as_secs_f64() * 1e3,
        gradient_steps_timed: gradient_steps,
        env: env_reports,
        training_steps_per_s: train_reports,
    };
    println!(
        "SAC gradient step of {name} (batch {}, actor {:?}, critics {:?}{}, obs 24, act 9, cloning weight {} on {:.0} % demonstrations): median {:.2} ms over {} steps (target ≤ 8 ms)",
        sac.batch_size,
        sac.actor_hidden,
        sac.critic_hidden,
        if sac.critic_layer_norm {
            " with LayerNorm"
        } else {
            ""
        },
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
