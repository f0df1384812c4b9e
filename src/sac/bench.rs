//! `gradient_step_median`: the SPEC's performance figure for one SAC gradient step (batch 256,
//! observation 24, action 9, paper networks: critic + actor + entropy + Polyak).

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
/// over `iterations` steps, with the default (paper) [`SacConfig`].
pub fn gradient_step_median(iterations: usize) -> Result<Duration> {
    gradient_step_median_with(&SacConfig::default(), BENCH_OBS, BENCH_ACT, iterations)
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
    let capacity = 10_000.max(config.batch_size);
    let mut buffer = ReplayBuffer::new(capacity, obs_size, action_size)?;
    let mut rng = StdRng::seed_from_u64(1);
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
    let mut batch = Batch::default();
    for _ in 0..10 {
        buffer.sample_into(config.batch_size, &mut rng, &mut batch);
        agent.update(&batch);
    }
    let mut times = Vec::with_capacity(iterations.max(1));
    for _ in 0..iterations.max(1) {
        let start = Instant::now();
        buffer.sample_into(config.batch_size, &mut rng, &mut batch);
        agent.update(&batch);
        times.push(start.elapsed());
    }
    times.sort();
    Ok(times[times.len() / 2])
}
