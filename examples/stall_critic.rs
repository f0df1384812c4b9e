//! What the critics believe at a stall, against what happens. Runs a checkpoint's online
//! actor's deterministic policy from one fixed start until the tip has stood still for 10 steps
//! with under 1 N of contact force, then at that state (1) prints the twin critics' Q for the
//! policy's action with its z component replaced by other values, and (2) replays the same
//! start, forces each of those z actions for 10 steps from the stall and lets the policy go
//! on, and prints the outcome and the discounted return from the stall
//! (docs/results.md, "Why the evaluations fall to zero").
//!
//! cargo run --release --example stall_critic -- ROBOT TASK.toml MODEL.mpk START

use std::path::Path;

use burn::tensor::{Tensor, TensorData};
use pegrl::config::TaskConfig;
use pegrl::env::{Environment, Outcome};
use pegrl::error::{Error, Result};
use pegrl::sac::{Backend, SacAgent};
use pegrl::sim::env::PegInHoleEnv;
use pegrl::study::scenarios::load_agent;

const Z: usize = 2;
const STILL_STEPS: usize = 10;
const FORCED_STEPS: usize = 10;
const Z_ACTIONS: [f32; 6] = [-1.0, -0.6, -0.3, -0.1, 0.0, 0.3];

fn main() {
    if let Err(e) = run() {
        eprintln!("stall_critic: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [robot, task, model, start] = args.as_slice() else {
        return Err(Error::Invalid(
            "usage: stall_critic ROBOT TASK.toml MODEL.mpk START".into(),
        ));
    };
    let start: usize = start
        .parse()
        .map_err(|_| Error::Invalid(format!("START = {start:?} is not a whole number")))?;
    let task = TaskConfig::load(Path::new(task))?;
    let mut env = PegInHoleEnv::by_name(robot, task)?;
    let mut agent = load_agent(Path::new(model))?;
    let gamma = f64::from(agent.config().gamma);
    let Some(Stall {
        step: t_stall,
        obs,
        action,
    }) = find_stall(&mut env, &mut agent, start)?
    else {
        println!("start {start}: no stall (the episode ended or kept moving)");
        return Ok(());
    };
    let tip = env.tip();
    println!(
        "start {start}: still from step {t_stall}, tip ({:.2}, {:.2}, {:.2}) mm, force {:.2} N, policy a_z {:+.3}",
        tip.x * 1e3,
        tip.y * 1e3,
        tip.z * 1e3,
        env.force().norm(),
        action[Z]
    );
    println!("a_z,q1,q2,min_q,outcome,steps_after_stall,return_from_stall,peak_n");
    let mut candidates: Vec<f32> = Z_ACTIONS.to_vec();
    candidates.push(action[Z]);
    for &az in &candidates {
        let mut a = action.clone();
        a[Z] = az;
        let (q1, q2) = critic_q(&agent, &obs, &a)?;
        let (outcome, steps, ret, peak) =
            forced_rollout(&mut env, &mut agent, start, t_stall, az, gamma)?;
        println!(
            "{az:+.3},{q1:.2},{q2:.2},{:.2},{outcome:?},{steps},{ret:.2},{peak:.1}",
            q1.min(q2)
        );
    }
    Ok(())
}

/// Where the policy stood still: the step index, the observation and the policy's action.
struct Stall {
    step: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
}

/// Steps the deterministic policy until the tip has moved less than 0.02 mm over the last
/// `STILL_STEPS` steps under 1 N of force; returns the step index, observation and action.
fn find_stall(
    env: &mut PegInHoleEnv,
    agent: &mut SacAgent<Backend>,
    start: usize,
) -> Result<Option<Stall>> {
    let mut obs = env.reset_eval(start)?;
    let mut tips = vec![env.tip()];
    for t in 0.. {
        let action = agent.act_online_mean(&obs);
        let still = t >= STILL_STEPS && (tips[t] - tips[t - STILL_STEPS]).norm() < 2e-5;
        if still && env.force().norm() < 1.0 {
            return Ok(Some(Stall {
                step: t,
                obs,
                action,
            }));
        }
        let step = env.step(&action);
        if step.done() {
            return Ok(None);
        }
        obs = step.observation;
        tips.push(env.tip());
    }
    unreachable!("the loop returns")
}

fn critic_q(agent: &SacAgent<Backend>, obs: &[f32], action: &[f32]) -> Result<(f32, f32)> {
    let device = *agent.device();
    let o = Tensor::<Backend, 2>::from_data(TensorData::new(obs.to_vec(), [1, obs.len()]), &device);
    let a = Tensor::<Backend, 2>::from_data(
        TensorData::new(action.to_vec(), [1, action.len()]),
        &device,
    );
    let q: Vec<f32> = agent
        .critic()
        .forward(o, a)
        .into_data()
        .to_vec::<f32>()
        .map_err(|e| Error::Invalid(format!("critic output: {e:?}")))?;
    match q.as_slice() {
        [q1, q2] => Ok((*q1, *q2)),
        _ => Err(Error::Invalid(format!(
            "critic output of {} values, not 2",
            q.len()
        ))),
    }
}

/// Replays `start` to the stall, forces `az` for `FORCED_STEPS` steps (the rest of the action
/// the policy's), then the policy alone to the episode's end.
fn forced_rollout(
    env: &mut PegInHoleEnv,
    agent: &mut SacAgent<Backend>,
    start: usize,
    t_stall: usize,
    az: f32,
    gamma: f64,
) -> Result<(Outcome, usize, f64, f32)> {
    let mut obs = env.reset_eval(start)?;
    let (mut ret, mut discount, mut peak) = (0.0, 1.0, 0.0_f32);
    for t in 0.. {
        let mut action = agent.act_online_mean(&obs);
        if t >= t_stall && t < t_stall + FORCED_STEPS {
            action[Z] = az;
        }
        let step = env.step(&action);
        if t >= t_stall {
            ret += discount * f64::from(step.reward);
            discount *= gamma;
            peak = peak.max(step.peak_force);
        }
        if let Some(outcome) = step.outcome {
            if t < t_stall {
                return Err(Error::Invalid(format!(
                    "the replay of start {start} ended at step {t}, before the stall at {t_stall}"
                )));
            }
            return Ok((outcome, t + 1 - t_stall, ret, peak));
        }
        obs = step.observation;
    }
    unreachable!("every episode ends")
}
