//! One episode recorded step by step (tip position, goal, force, moment, action, reward, and
//! the tracking error of the position target), for looking at what a policy does and at why a
//! policy behaves differently on another arm.

use std::fmt::Write as _;
use std::path::Path;

use crate::env::{Environment, Policy};
use crate::error::{Error, Result};
use crate::sim::PegInHoleEnv;

/// Run `policy` from evaluation start `start` and return the CSV text of the episode.
pub fn trace_episode(
    env: &mut PegInHoleEnv,
    policy: &mut dyn Policy,
    start: usize,
) -> Result<String> {
    let mut csv = String::from(
        "step,tip_x,tip_y,tip_z,goal_x,goal_y,goal_z,fx,fy,fz,tx,ty,tz,target_x,target_y,target_z,tracking_error,a0,a1,a2,a3,a4,a5,a6,a7,a8,reward,outcome\n",
    );
    let mut obs = env.reset_eval(start)?;
    policy.begin_episode();
    let delta = nalgebra::Vector3::from(env.task().controller.delta);
    loop {
        let action = policy.act(&obs);
        let before = env.tip();
        let target = before
            + nalgebra::Vector3::new(
                delta.x * f64::from(action[0].clamp(-1.0, 1.0)),
                delta.y * f64::from(action[1].clamp(-1.0, 1.0)),
                delta.z * f64::from(action[2].clamp(-1.0, 1.0)),
            );
        let step = env.step(&action);
        let (tip, goal, f, t) = (env.tip(), env.given_goal(), env.force(), env.torque());
        let _ = write!(
            csv,
            "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.3},{:.3},{:.3},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6}",
            env.stats().steps,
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
            (target - tip).norm()
        );
        for a in &action {
            let _ = write!(csv, ",{a:.4}");
        }
        let _ = writeln!(
            csv,
            ",{:.4},{}",
            step.reward,
            step.outcome.map_or(String::new(), |o| format!("{o:?}"))
        );
        if step.done() {
            return Ok(csv);
        }
        obs = step.observation;
    }
}

pub fn write_trace(path: &Path, csv: &str) -> Result<()> {
    std::fs::write(path, csv).map_err(|source| Error::Write {
        path: path.to_path_buf(),
        source,
    })
}
