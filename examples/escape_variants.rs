//! Probe: the stall escape's condition in three variants on one checkpoint's fixed starts.
//! `contact_is_progress`: the rule before 2026-12-25, stuck only out of contact with no
//! progress to the goal for 20 steps; `no_contact_condition`: no progress to the goal, in
//! contact or not; `shipped`: no progress to the goal and, in contact, no move of 1 mm across
//! (`study::escape`).
//!
//! cargo run --release --example escape_variants -- ROBOT TASK.toml MODEL.mpk EPISODES

use std::path::Path;

use pegrl::config::{ObservationConfig, TaskConfig};
use pegrl::env::Policy;
use pegrl::error::{Error, Result};
use pegrl::sac::{Backend, SacAgent};
use pegrl::sim::env::PegInHoleEnv;
use pegrl::sim::task::{force_from_observation, goal_error_from_observation};
use pegrl::study::escape::{CONTACT_N, PATIENCE_STEPS, PROGRESS_M, ProgressWatch};
use pegrl::study::eval::evaluate;
use pegrl::study::scenarios::load_agent;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

#[derive(Clone, Copy, Debug)]
enum Variant {
    ContactIsProgress,
    NoContactCondition,
    Shipped,
}

struct Probe {
    agent: SacAgent<Backend>,
    observation: ObservationConfig,
    variant: Variant,
    watch: ProgressWatch,
    rng: StdRng,
}

impl Policy for Probe {
    fn begin_episode(&mut self) {
        self.watch.reset();
    }

    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        let e = goal_error_from_observation(&self.observation, obs);
        let in_contact = force_from_observation(&self.observation, obs).norm() >= CONTACT_N;
        let in_contact = in_contact && !matches!(self.variant, Variant::NoContactCondition);
        if !self.watch.stuck(&e, in_contact) {
            return self.agent.act(obs, true);
        }
        let noise: Vec<f32> = (0..self.agent.action_size())
            .map(|_| self.rng.sample(StandardNormal))
            .collect();
        self.agent.act_sampled(obs, &noise)
    }
}

fn main() {
    if let Err(e) = run() {
        eprintln!("escape_variants: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [robot, task, model, episodes] = args.as_slice() else {
        return Err(Error::Invalid(
            "usage: escape_variants ROBOT TASK.toml MODEL.mpk EPISODES".into(),
        ));
    };
    let episodes: usize = episodes
        .parse()
        .map_err(|_| Error::Invalid(format!("EPISODES = {episodes:?} is not a whole number")))?;
    let task = TaskConfig::load(Path::new(task))?;
    let mut env = PegInHoleEnv::by_name(robot, task.clone())?;
    println!("variant,success_pct,timeouts,collisions,mean_steps,mean_peak_n,max_peak_n");
    for variant in [
        Variant::ContactIsProgress,
        Variant::NoContactCondition,
        Variant::Shipped,
    ] {
        // A move of 0 m across is progress at every step in contact: the rule before.
        let watch = match variant {
            Variant::ContactIsProgress => ProgressWatch::new(PROGRESS_M, 0.0, PATIENCE_STEPS),
            _ => ProgressWatch::default(),
        };
        let mut probe = Probe {
            agent: load_agent(Path::new(model))?,
            observation: task.observation.clone(),
            variant,
            watch,
            rng: StdRng::seed_from_u64(0x5747_4c4c),
        };
        let r = evaluate(&mut env, &mut probe, episodes)?;
        println!(
            "{variant:?},{:.0},{},{},{:.1},{:.1},{:.1}",
            r.success_rate_pct,
            r.timeouts,
            r.collisions,
            r.mean_steps,
            r.mean_peak_force,
            r.max_peak_force
        );
    }
    Ok(())
}
