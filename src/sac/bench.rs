//! `gradient_step_median`: the performance figure for one SAC gradient step of a configuration
//! (the shipped one: batch 256, observation 24, action 9, paper networks, critic + actor +
//! entropy + Polyak, with `demo_fraction` of each batch from demonstrations and behaviour
//! cloning on them when `bc_weight` > 0).

use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::agent::SacAgent;
use super::buffer::{Batch, ReplayBuffer, Transition};
use super::config::SacConfig;
use super::networks::Backend;
use crate::error::Result;

/// Observation size of the peg-in-hole task used for the benchmark.
pub const BENCH_OBS: usize = 24;
/// Action size of the peg-in-hole task used for the benchmark.
pub const BENCH_ACT: usize = 9;

/// Median wall time of one full gradient step (batch sampling included), after a warm-up,
/// over `iterations` steps, of `config` on the peg-in-hole task's sizes.
pub fn gradient_step_median(config: &SacConfig, iterations: usize) -> Result<Duration> {
    gradient_step_median_with(config, BENCH_OBS, BENCH_ACT, iterations)
}

/// A buffer of `capacity` random transitions.
fn random_buffer(
    capacity: usize,
    obs_size: usize,
    action_size: usize,
    rng: &mut StdRng,
) -> Result<ReplayBuffer> {
    let mut buffer = ReplayBuffer::new(capacity, obs_size, action_size)?;
    for _ in 0..capacity {
        let obs: Vec<f32> = (0..obs_size).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let next: Vec<f32> = (0..obs_size).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let act: Vec<f32> = (0..action_size).map(|_| rng.gen_range(-1.0..1.0)).collect();
        buffer.push(Transition {
            obs: &obs,
            action: &act,
            reward: rng.gen_range(-1.0..0.0),
            next_obs: &next,
            terminated: rng.gen_bool(0.01),
            truncated: false,
        });
    }
    Ok(buffer)
}

/// The same for any config and sizes.
pub fn gradient_step_median_with(
    config: &SacConfig,
    obs_size: usize,
    action_size: usize,
    iterations: usize,
) -> Result<Duration> {
    let device = Default::default();
    let mut agent = SacAgent::<Backend>::new(config.clone(), obs_size, action_size, 0, &device)?;
    let mut rng = StdRng::seed_from_u64(1);
    let mut buffer = random_buffer(
        10_000.max(config.batch_size),
        obs_size,
        action_size,
        &mut rng,
    )?;
    let mut demos = random_buffer(5_000, obs_size, action_size, &mut rng)?;
    buffer.set_horizon(config.horizon());
    demos.set_horizon(config.horizon());
    let demo_rows = (config.demo_fraction * config.batch_size as f32).round() as usize;
    let mut batch = Batch::default();
    let mut step = |batch: &mut Batch, rng: &mut StdRng| {
        buffer.sample_mixed_into(&demos, demo_rows, config.batch_size, rng, batch);
        agent.update(batch);
    };
    for _ in 0..10 {
        step(&mut batch, &mut rng);
    }
    let mut times = Vec::with_capacity(iterations.max(1));
    for _ in 0..iterations.max(1) {
        let start = Instant::now();
        step(&mut batch, &mut rng);
        times.push(start.elapsed());
    }
    times.sort();
    Ok(times[times.len() / 2])
}
