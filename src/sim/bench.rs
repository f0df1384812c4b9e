//! Benchmark of the environment's overhead: one learning step (ticks × (controller + IK +
//! substeps)) against the bare `mj_step` calls it contains, measured side by side from the
//! same physics states along scripted episodes.

use std::time::Instant;

use crate::env::{Environment, Policy};
use crate::error::Result;
use crate::sim::PegInHoleEnv;
use crate::sim::scripted::ScriptedPolicy;

/// Medians of one benchmark run, in microseconds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EnvBench {
    pub robot: String,
    pub samples: usize,
    /// One `env.step` (learning step).
    pub env_step_us: f64,
    /// The same number of bare `mj_step` calls from the same state.
    pub bare_physics_us: f64,
    /// env / bare.
    pub ratio: f64,
    /// mj_step calls per learning step.
    pub mj_steps_per_step: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Time `samples` learning steps of the scripted policy, each paired with the bare physics
/// steps from the same saved state.
pub fn bench_env(env: &mut PegInHoleEnv, samples: usize) -> Result<EnvBench> {
    let task = env.task().clone();
    let mj_steps = task.physics.substeps * task.physics.ticks_per_step;
    let mut policy = ScriptedPolicy::spiral(&task);
    let (mut t_env, mut t_bare) = (Vec::with_capacity(samples), Vec::with_capacity(samples));
    let mut episode = 0;
    let mut obs = env.reset_eval(episode)?;
    policy.begin_episode();
    while t_env.len() < samples {
        let action = policy.act(&obs);
        let state = env.physics().save_state();
        let start = Instant::now();
        env.physics_mut().bare_steps(mj_steps);
        t_bare.push(start.elapsed().as_secs_f64() * 1e6);
        env.physics_mut().restore_state(&state)?;
        let start = Instant::now();
        let step = env.step(&action);
        t_env.push(start.elapsed().as_secs_f64() * 1e6);
        let done = step.done();
        obs = step.observation;
        if done {
            episode = (episode + 1) % env.eval_starts();
            obs = env.reset_eval(episode)?;
            policy.begin_episode();
        }
    }
    let env_step_us = median(t_env);
    let bare_physics_us = median(t_bare);
    Ok(EnvBench {
        robot: env.profile().name.clone(),
        samples,
        env_step_us,
        bare_physics_us,
        ratio: env_step_us / bare_physics_us,
        mj_steps_per_step: mj_steps,
    })
}
