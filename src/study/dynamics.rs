//! Measured differences between the arms that a policy trained on one meets on the other:
//! how far the peg tip follows a position target within one learning step in free space, and
//! how stiff the arm is against the table (N per mm of commanded penetration), both through
//! the same controller and action mapping the policy uses.

use serde::Serialize;

use crate::config::{EpisodeStart, TaskConfig};
use crate::env::Environment;
use crate::error::Result;
use crate::sim::PegInHoleEnv;

#[derive(Debug, Clone, Serialize)]
pub struct ArmResponse {
    pub robot: String,
    /// Fraction of a 4 mm lateral target jump covered after 1, 2 and 5 learning steps
    /// (Kp_x at mid-range).
    pub lateral_follow: [f64; 3],
    /// Contact force per mm of commanded penetration below the top face, pure position
    /// control (Kp_f = 0) (N/mm).
    pub contact_stiffness: f64,
}

fn action(a_pos: [f32; 3], kx: f32, kf: f32) -> [f32; 9] {
    [a_pos[0], a_pos[1], a_pos[2], kx, kx, kx, kf, kf, kf]
}

pub fn measure(robot: &str, task: &TaskConfig) -> Result<ArmResponse> {
    let mut env = PegInHoleEnv::by_name(robot, task.clone())?;
    // Free space: one jump of Δ = 4 mm along x, then hold the same target.
    let start = EpisodeStart {
        tip: [-0.01, 0.0, 0.03],
        goal_error: [0.0, 0.0],
    };
    env.reset_to_start(&start)?;
    let x0 = env.tip().x;
    let target = x0 + task.controller.delta[0];
    let mut follow = [0.0; 3];
    for k in 1..=5 {
        let a = ((target - env.tip().x) / task.controller.delta[0]) as f32;
        env.step(&action([a, 0.0, 0.0], 0.0, -1.0));
        let covered = (env.tip().x - x0) / task.controller.delta[0];
        match k {
            1 => follow[0] = covered,
            2 => follow[1] = covered,
            5 => follow[2] = covered,
            _ => {}
        }
    }
    // Contact: on the top face 5 mm off the hole, command 0.5 mm below the face.
    let start = EpisodeStart {
        tip: [0.005, 0.0, 0.003],
        goal_error: [0.0, 0.0],
    };
    env.reset_to_start(&start)?;
    let depth = 0.0005;
    for _ in 0..30 {
        let a = ((-depth - env.tip().z) / task.controller.delta[2]) as f32;
        env.step(&action([0.0, 0.0, a.clamp(-1.0, 1.0)], -1.0, -1.0));
    }
    // With Kp_f = 0 the command x_c,z is the target −depth; the tip rests near z = 0, so the
    // commanded penetration is z_m + depth, and the force reads what it buys.
    let penetration = env.tip().z + depth;
    let stiffness = -env.force().z / (penetration * 1e3);
    Ok(ArmResponse {
        robot: robot.to_string(),
        lateral_follow: follow,
        contact_stiffness: stiffness,
    })
}
