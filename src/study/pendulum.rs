//! The learner's check on a known task: SAC on [`Pendulum`] with RL Zoo's tuned config, through
//! the same training loop as the arms, against RL Zoo's published figure (`pegrl pendulum`).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::classic::Pendulum;
use crate::error::Result;
use crate::sac::SacConfig;
use crate::study::eval::EvalReport;
use crate::study::train::{TrainOptions, train};

/// The SAC config of RL Zoo's tuned `Pendulum-v1` entry (`rl-baselines3-zoo`
/// `hyperparams/sac.yml`: `n_timesteps: 20000`, `policy: MlpPolicy`, `learning_rate: 1e-3`),
/// all else SB3 defaults: `MlpPolicy` net_arch [256, 256] for actor and critics,
/// `learning_starts` 100, buffer 1e6, batch 256, τ 0.005, γ 0.99, α auto from 1.0.
pub fn pendulum_config() -> SacConfig {
    SacConfig {
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        entropy_lr: 1e-3,
        learning_starts: 100,
        actor_hidden: vec![256, 256],
        critic_hidden: vec![256, 256],
        ..SacConfig::default()
    }
}

/// Result of [`pendulum_benchmark`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PendulumReport {
    pub steps: u64,
    pub seed: u64,
    pub config: SacConfig,
    /// Deterministic evaluation over the fixed starts after training.
    pub eval: EvalReport,
    pub wall_seconds: f64,
    /// RL Zoo's published figure for comparison.
    pub reference: String,
}

/// Train SAC on Pendulum for `steps` (RL Zoo: 20 000) with [`pendulum_config`] and evaluate the
/// deterministic policy on `eval_episodes` fixed starts. Writes nothing unless `out_dir` is given
/// (then a checkpoint and CSV log go there).
pub fn pendulum_benchmark_with(
    steps: u64,
    seed: u64,
    eval_episodes: usize,
    out_dir: Option<&std::path::Path>,
    progress: bool,
) -> Result<PendulumReport> {
    let mut env = Pendulum::new(eval_episodes);
    let config = pendulum_config();
    let mut opts = TrainOptions::new(steps, seed);
    opts.env_name = "pendulum".into();
    opts.eval_episodes = eval_episodes;
    opts.eval_every = 0;
    opts.progress = progress;
    if let Some(dir) = out_dir {
        opts.out = Some(dir.join(format!("pendulum-seed{seed}.mpk")));
        opts.log = Some(dir.join(format!("pendulum-seed{seed}.csv")));
        opts.checkpoint_every = 0;
    }
    let start = Instant::now();
    let summary = train(&mut env, &config, &opts)?;
    Ok(PendulumReport {
        steps,
        seed,
        config,
        eval: summary.final_eval,
        wall_seconds: start.elapsed().as_secs_f64(),
        reference: "RL Zoo SAC Pendulum-v1: -157 ± 89 after 20k steps".into(),
    })
}

/// [`pendulum_benchmark_with`] with 10 evaluation episodes, no files, no progress bar.
pub fn pendulum_benchmark(steps: u64, seed: u64) -> Result<PendulumReport> {
    pendulum_benchmark_with(steps, seed, 10, None, false)
}
