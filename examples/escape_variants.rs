//! Probe: the stall escape's condition in three variants on one checkpoint's fixed starts.
//! `shipped`: out of contact and no progress to the goal for 20 steps; `any`: no progress,
//! in contact or not; `still`: shipped, or in contact with the tip within 1 mm of where it
//! stood 20 steps ago for all of them.
//!
//! cargo run --release --example escape_variants -- ROBOT TASK.toml MODEL.mpk EPISODES

use std::collections::VecDeque;
use std::path::Path;

use pegrl::config::{ObservationConfig, TaskConfig};
use pegrl::env::Policy;
use pegrl::error::{Error, Result};
use pegrl::sac::{Backend, SacAgent};
use pegrl::sim::env::PegInHoleEnv;
use pegrl::sim::task::{force_from_observation, goal_error_from_observation};
use pegrl::study::escape::{CONTACT_N, PATIENCE_STEPS, ProgressWatch};
use pegrl::study::eval::evaluate;
use pegrl::study::scenarios::load_agent;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

#[derive(Clone, Copy, Debug)]
enum Variant {
    Shipped,
    Any,
    Still,
}

struct Probe {
    agent: SacAgent<Backend>,
    observation: ObservationConfig,
    variant: Variant,
    watch: ProgressWatch,
    recent: VecDeque<[f64; 3]>,
    rng: StdRng,
}

impl Probe {
    fn still_in_contact(&mut self, tip: [f64; 3], in_contact: bool) -> bool {
        if !in_contact {
            self.recent.clear();
            return false;
        }
        self.recent.push_back(tip);
        if self.recent.len() > PATIENCE_STEPS {
            self.recent.pop_front();
        }
        let first = self.recent[0];
        self.recent.len() == PATIENCE_STEPS
            && self.recent.iter().all(|p| {
                ((p[0] - first[0]).powi(2) + (p[1] - first[1]).powi(2) + (p[2] - first[2]).powi(2))
                    .sqrt()
                    < 1e-3
            })
    }
}

impl Policy for Probe {
    fn begin_episode(&mut self) {
        self.watch.reset();
        self.recent.clear();
    }

    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        let error = goal_error_from_observation(&self.observation, obs);
        let in_contact = force_from_observation(&self.observation, obs).norm() >= CONTACT_N;
        let stuck = match self.variant {
            Variant::Shipped => self.watch.stuck(error.norm(), in_contact),
            Variant::Any => self.watch.stuck(error.norm(), false),
            Variant::Still => {
                let hover = self.watch.stuck(error.norm(), in_contact);
                let still = self.still_in_contact([error.x, error.y, error.z], in_contact);
                hover || still
            }
        };
        if !stuck {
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
    for variant in [Variant::Shipped, Variant::Any, Variant::Still] {
        let mut probe = Probe {
            agent: load_agent(Path::new(model))?,
            observation: task.observation.clone(),
            variant,
            watch: ProgressWatch::default(),
            recent: VecDeque::new(),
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
