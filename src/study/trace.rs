//! One episode recorded step by step (tip position, goal, force, moment, action, the gains it
//! sets, reward, and the tracking error of the position target), for looking at what a policy
//! does and at why a policy behaves differently on another arm.
//!
//! [`run_traced`] drives the episode and calls a hook after the reset and after every step,
//! which `media.rs` uses to draw frames; [`to_csv`] is `pegrl trace`'s CSV and
//! `trace_plot.rs` draws the rows as a figure.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use crate::env::{Environment, Outcome, Policy};
use crate::error::{Error, Result};
use crate::sim::PegInHoleEnv;
use crate::sim::controller::ActionMap;

/// The state after one learning step, task frame (m, N, N·m).
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRow {
    /// Learning steps taken (1 for the first step).
    pub step: usize,
    pub tip: Vector3<f64>,
    /// The goal given to controller and policy (the true goal plus the hole-position error).
    pub goal: Vector3<f64>,
    /// Tared, filtered force the peg applies to its surroundings.
    pub force: Vector3<f64>,
    /// Moment about the tip.
    pub torque: Vector3<f64>,
    /// Largest unfiltered |F| of a control tick in this step: what the force limit checks.
    pub peak_force: f64,
    /// The position target the action asked for (x̂_a = tip before + Δ ⊙ a_pos).
    pub target: Vector3<f64>,
    pub action: Vec<f32>,
    /// Kp_x (m/m) and Kp_f (m/N) per axis, as the action set them.
    pub kp_x: Vector3<f64>,
    pub kp_f: Vector3<f64>,
    pub reward: f32,
    /// Set on the last row.
    pub outcome: Option<Outcome>,
    /// The action was a sample of the agent's policy (the stall escape acting).
    pub sampled: bool,
}

impl TraceRow {
    /// How far the tip ended from the target the action asked for (m).
    pub fn tracking_error(&self) -> f64 {
        (self.target - self.tip).norm()
    }
}

/// Run `policy` from evaluation start `start`. `hook` sees the environment right after the
/// reset (`None`) and after every step (that step's row).
pub fn run_traced(
    env: &mut PegInHoleEnv,
    policy: &mut dyn Policy,
    start: usize,
    mut hook: impl FnMut(&mut PegInHoleEnv, Option<&TraceRow>) -> Result<()>,
) -> Result<Vec<TraceRow>> {
    crate::env::check_observation_size(policy, env)?;
    let mut obs = env.reset_eval(start)?;
    policy.begin_episode();
    hook(env, None)?;
    let map = ActionMap::new(&env.task().controller);
    let mut rows = Vec::new();
    loop {
        let action = policy.act(&obs);
        let sampled = policy.sampled();
        let before = env.tip();
        // The action's target and gains, as the environment maps them (clamped to [-1, 1]).
        let setpoint = (action.len() == crate::sim::controller::ACTION_SIZE)
            .then(|| map.setpoint(&action, &before));
        let step = env.step(&action);
        let row = TraceRow {
            step: env.stats().steps,
            tip: env.tip(),
            goal: env.given_goal(),
            force: env.force(),
            torque: env.torque(),
            peak_force: f64::from(step.peak_force),
            target: setpoint.map_or(before, |s| s.target),
            kp_x: setpoint.map_or(Vector3::zeros(), |s| s.kp_x),
            kp_f: setpoint.map_or(Vector3::zeros(), |s| s.kp_f),
            action,
            reward: step.reward,
            outcome: step.outcome,
            sampled,
        };
        hook(env, Some(&row))?;
        rows.push(row);
        if step.done() {
            return Ok(rows);
        }
        obs = step.observation;
    }
}

/// Run `policy` from evaluation start `start` and return its rows.
pub fn trace_episode(
    env: &mut PegInHoleEnv,
    policy: &mut dyn Policy,
    start: usize,
) -> Result<Vec<TraceRow>> {
    run_traced(env, policy, start, |_, _| Ok(()))
}

/// The CSV of `rows`: one line per step, the columns `scripts/trace-summary.awk` reads.
pub fn to_csv(rows: &[TraceRow]) -> String {
    let mut csv = String::from(
        "step,tip_x,tip_y,tip_z,goal_x,goal_y,goal_z,fx,fy,fz,tx,ty,tz,target_x,target_y,target_z,tracking_error,a0,a1,a2,a3,a4,a5,a6,a7,a8,reward,outcome,sampled\n",
    );
    for r in rows {
        let (tip, goal, f, t, target) = (r.tip, r.goal, r.force, r.torque, r.target);
        let _ = write!(
            csv,
            "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.3},{:.3},{:.3},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6}",
            r.step,
            tip.x,
            tip.y,
            tip.z,
            goal.x,
            goal.y,
            goal.z,
            f.x,
            f.y,
            f.z,
            t.x,
            t.y,
            t.z,
            target.x,
            target.y,
            target.z,
            r.tracking_error()
        );
        for a in &r.action {
            let _ = write!(csv, ",{a:.4}");
        }
        let _ = writeln!(
            csv,
            ",{:.4},{},{}",
            r.reward,
            r.outcome.map_or(String::new(), |o| format!("{o:?}")),
            u8::from(r.sampled)
        );
    }
    csv
}

pub fn write_trace(path: &Path, csv: &str) -> Result<()> {
    std::fs::write(path, csv).map_err(|source| Error::Write {
        path: path.to_path_buf(),
        source,
    })
}
