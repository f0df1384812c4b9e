//! A checkpoint on cells drawn from a task's `[randomize]` table, one CSV row per episode: the
//! cell (friction, hole offset, clearance, hole-position error radius, servo scales), the
//! outcome, the length, the peak force, and where the episode ended (tip, last z action,
//! filtered force). Used to split an agent's failures by cell parameter
//! (docs/experiments.md, 2026-12-16).
//!
//! cargo run --release --example cell_split -- ROBOT TASK.toml MODEL.mpk EPISODES SEED > cells.csv

use std::path::Path;

use pegrl::config::TaskConfig;
use pegrl::env::{Environment, Policy};
use pegrl::error::{Error, Result};
use pegrl::sac::policy::DeterministicAgent;
use pegrl::sim::env::PegInHoleEnv;
use pegrl::study::scenarios::load_agent;
use rand::SeedableRng;
use rand::rngs::StdRng;

fn main() {
    if let Err(e) = run() {
        eprintln!("cell_split: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [robot, task, model, episodes, seed] = args.as_slice() else {
        return Err(Error::Invalid(
            "usage: cell_split ROBOT TASK.toml MODEL.mpk EPISODES SEED".into(),
        ));
    };
    let number = |name: &str, v: &str| {
        v.parse::<u64>()
            .map_err(|_| Error::Invalid(format!("{name} = {v:?} is not a whole number")))
    };
    let (episodes, seed) = (number("EPISODES", episodes)?, number("SEED", seed)?);
    let task = TaskConfig::load(Path::new(task))?;
    let nominal = task.hole.position;
    let mut env = PegInHoleEnv::by_name(robot, task)?;
    let mut policy = DeterministicAgent(load_agent(Path::new(model))?);
    println!(
        "friction,dx,dy,dz,clearance,goal_err,kp,kv,outcome,steps,peak,tip_x,tip_y,tip_z,last_az,fx,fy,fz"
    );
    for i in 0..episodes {
        let mut obs = env.reset(&mut StdRng::seed_from_u64(seed + i))?;
        let t = env.task().clone();
        policy.begin_episode();
        let (mut steps, mut peak) = (0, 0.0f32);
        let mut last_az: f32;
        let outcome = loop {
            let action = policy.act(&obs);
            last_az = action[2];
            let s = env.step(&action);
            steps += 1;
            peak = peak.max(s.peak_force);
            if s.done() {
                break s.outcome;
            }
            obs = s.observation;
        };
        let (tip, f) = (env.tip(), env.force());
        println!(
            "{:.3},{:.3},{:.3},{:.3},{:.5},{:.4},{:.3},{:.3},{outcome:?},{steps},{peak:.1},{:.5},{:.5},{:.5},{last_az:.2},{:.1},{:.1},{:.1}",
            t.physics.friction,
            t.hole.position[0] - nominal[0],
            t.hole.position[1] - nominal[1],
            t.hole.position[2] - nominal[2],
            t.hole.clearance,
            t.start.goal_error_radius,
            t.physics.servo_stiffness,
            t.physics.servo_damping,
            tip.x,
            tip.y,
            tip.z,
            f.x,
            f.y,
            f.z,
        );
    }
    Ok(())
}
