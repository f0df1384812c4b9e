//! The task's pure rules: observation, reward (paper eq. 3–4), success and collision, and the
//! episode starts. No MuJoCo: the environment (`env.rs`) feeds measured quantities in.
//!
//! All quantities are in the task frame: origin at the hole's top centre, z up the hole axis.

use nalgebra::Vector3;
use rand::Rng;

use crate::config::{EpisodeStart, ObservationConfig, RewardConfig, StartConfig, TaskConfig};

/// Observation layout: coarse goal error (3), fine goal error (3), velocity (3), force (3),
/// torque (3), previous action (9).
pub const OBSERVATION_SIZE: usize = 24;
/// Observations are clipped to ±this after scaling.
pub const OBSERVATION_CLIP: f32 = 5.0;

/// What the policy may know in one step (no true hole position).
#[derive(Debug, Clone, Copy)]
pub struct ObservationInput<'a> {
    /// The goal point given to the policy (hole estimate, at the success depth).
    pub goal: Vector3<f64>,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub force: Vector3<f64>,
    pub torque: Vector3<f64>,
    pub last_action: &'a [f32],
}

pub fn observation(cfg: &ObservationConfig, input: &ObservationInput) -> Vec<f32> {
    let mut obs = Vec::with_capacity(OBSERVATION_SIZE);
    let error = input.goal - input.position;
    let mut push = |v: f64| obs.push((v as f32).clamp(-OBSERVATION_CLIP, OBSERVATION_CLIP));
    for i in 0..3 {
        push(error[i] / cfg.position);
    }
    for i in 0..3 {
        push((error[i] / cfg.position_fine).tanh());
    }
    for i in 0..3 {
        push(input.velocity[i] / cfg.velocity);
    }
    for i in 0..3 {
        push(input.force[i] / cfg.force);
    }
    for i in 0..3 {
        push(input.torque[i] / cfg.torque);
    }
    for &a in input.last_action {
        push(f64::from(a));
    }
    debug_assert_eq!(obs.len(), OBSERVATION_SIZE);
    obs
}

/// The goal error seen by the policy, recovered from an observation (m).
pub fn goal_error_from_observation(cfg: &ObservationConfig, obs: &[f32]) -> Vector3<f64> {
    Vector3::new(f64::from(obs[0]), f64::from(obs[1]), f64::from(obs[2])) * cfg.position
}

/// The force F_m from an observation (N).
pub fn force_from_observation(cfg: &ObservationConfig, obs: &[f32]) -> Vector3<f64> {
    Vector3::new(f64::from(obs[9]), f64::from(obs[10]), f64::from(obs[11])) * cfg.force
}

/// The moment about the peg tip from an observation (N·m).
pub fn torque_from_observation(cfg: &ObservationConfig, obs: &[f32]) -> Vector3<f64> {
    Vector3::new(f64::from(obs[12]), f64::from(obs[13]), f64::from(obs[14])) * cfg.torque
}

/// Dense reward (paper eq. 4, as a cost): −(α₁‖x_g − x_m‖ + α₂‖F_g − F_m‖), with x_g the true
/// goal point (rewards may use the true hole position; observations may not).
pub fn dense_reward(
    cfg: &RewardConfig,
    goal: &Vector3<f64>,
    position: &Vector3<f64>,
    force_error: &Vector3<f64>,
) -> f64 {
    -(cfg.alpha_position * (goal - position).norm() + cfg.alpha_force * force_error.norm())
}

/// Shaping potential Φ = −β_xy‖x_m,xy‖ − β_z|z_m + d| of the error to the true goal point
/// (lateral to the hole axis, vertical to the success depth d).
pub fn shaping_potential(cfg: &RewardConfig, position: &Vector3<f64>) -> f64 {
    -cfg.lateral_shaping * position.xy().norm()
        - cfg.vertical_shaping * (position.z + cfg.goal_depth).abs()
}

/// Potential-based shaping γΦ(s′) − Φ(s), with Φ(s′) = 0 when s′ is terminal.
pub fn shaping_reward(
    cfg: &RewardConfig,
    before: &Vector3<f64>,
    after: &Vector3<f64>,
    terminal: bool,
) -> f64 {
    let next = if terminal {
        0.0
    } else {
        shaping_potential(cfg, after)
    };
    cfg.shaping_gamma * next - shaping_potential(cfg, before)
}

/// Success: the tip at least `success_depth` below the top face and inside the hole.
pub fn inserted(task: &TaskConfig, tip: &Vector3<f64>) -> bool {
    tip.z <= -task.reward.success_depth && tip.xy().norm() < task.hole_radius()
}

/// The true goal point: on the hole axis, `goal_depth` below the top face.
pub fn true_goal(task: &TaskConfig) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -task.reward.goal_depth)
}

/// The goal given to controller and policy for a start: true goal + hole-position error.
pub fn given_goal(task: &TaskConfig, start: &EpisodeStart) -> Vector3<f64> {
    true_goal(task) + Vector3::new(start.goal_error[0], start.goal_error[1], 0.0)
}

/// A training start: tip height uniform in `height`, horizontal offset uniform in ±off_axis,
/// hole-position error uniform in a disk of `goal_error_radius`.
pub fn sample_start<R: Rng>(cfg: &StartConfig, rng: &mut R) -> EpisodeStart {
    let x = rng.gen_range(-cfg.off_axis..=cfg.off_axis);
    let y = rng.gen_range(-cfg.off_axis..=cfg.off_axis);
    let z = rng.gen_range(cfg.height[0]..=cfg.height[1]);
    // Uniform in a disk: radius ∝ √u.
    let r = cfg.goal_error_radius * rng.gen_range(0.0f64..1.0).sqrt();
    let phi = rng.gen_range(0.0..std::f64::consts::TAU);
    EpisodeStart {
        tip: [x, y, z],
        goal_error: [r * phi.cos(), r * phi.sin()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{SeedableRng, rngs::StdRng};

    fn task() -> TaskConfig {
        TaskConfig::load(&TaskConfig::default_path()).unwrap()
    }

    #[test]
    fn dense_reward_is_a_weighted_cost() {
        let t = task();
        let r = dense_reward(
            &t.reward,
            &Vector3::zeros(),
            &Vector3::new(0.03, 0.0, 0.04),
            &Vector3::new(0.0, 0.0, -5.0),
        );
        let expected = -(t.reward.alpha_position * 0.05 + t.reward.alpha_force * 5.0);
        assert!((r - expected).abs() < 1e-12);
        assert_eq!(
            dense_reward(
                &t.reward,
                &Vector3::zeros(),
                &Vector3::zeros(),
                &Vector3::zeros()
            ),
            0.0
        );
    }

    #[test]
    fn shaping_rewards_lateral_progress_and_telescopes() {
        let t = task();
        let cfg = &t.reward;
        let far = Vector3::new(0.004, 0.0, 0.01);
        let near = Vector3::new(0.001, 0.0, 0.01);
        assert!(shaping_reward(cfg, &far, &near, false) > 0.0);
        assert!(shaping_reward(cfg, &near, &far, false) < 0.0);
        // Along a path the discounted sum telescopes to γ^n Φ(s_n) − Φ(s_0): no free reward
        // for going back and forth.
        let path = [far, near, far, near];
        let g = cfg.shaping_gamma;
        let sum: f64 = path
            .windows(2)
            .enumerate()
            .map(|(k, w)| g.powi(k as i32) * shaping_reward(cfg, &w[0], &w[1], false))
            .sum();
        let expected = g.powi(3) * shaping_potential(cfg, &near) - shaping_potential(cfg, &far);
        assert!((sum - expected).abs() < 1e-12);
    }

    #[test]
    fn success_needs_depth_and_footprint() {
        let t = task();
        let d = t.reward.success_depth;
        assert!(inserted(&t, &Vector3::new(0.0, 0.0, -d - 1e-4)));
        assert!(
            !inserted(&t, &Vector3::new(0.0, 0.0, -d + 1e-4)),
            "not deep enough"
        );
        assert!(
            !inserted(&t, &Vector3::new(0.02, 0.0, -d - 0.001)),
            "outside the hole"
        );
    }

    #[test]
    fn starts_stay_in_their_ranges_and_fill_the_disk() {
        let t = task();
        let mut rng = StdRng::seed_from_u64(1);
        let mut max_r: f64 = 0.0;
        for _ in 0..2000 {
            let s = sample_start(&t.start, &mut rng);
            assert!(s.tip[0].abs() <= t.start.off_axis && s.tip[1].abs() <= t.start.off_axis);
            assert!(s.tip[2] >= t.start.height[0] && s.tip[2] <= t.start.height[1]);
            let r = (s.goal_error[0].powi(2) + s.goal_error[1].powi(2)).sqrt();
            assert!(r <= t.start.goal_error_radius + 1e-12);
            max_r = max_r.max(r);
        }
        assert!(max_r > 0.95 * t.start.goal_error_radius);
    }

    #[test]
    fn observation_has_fixed_size_and_recovers_goal_error_and_force() {
        let t = task();
        let input = ObservationInput {
            goal: Vector3::new(0.001, 0.0, -0.02),
            position: Vector3::new(0.011, -0.004, 0.03),
            velocity: Vector3::zeros(),
            force: Vector3::new(0.0, 1.0, -4.0),
            torque: Vector3::zeros(),
            last_action: &[0.0; 9],
        };
        let obs = observation(&t.observation, &input);
        assert_eq!(obs.len(), OBSERVATION_SIZE);
        let e = goal_error_from_observation(&t.observation, &obs);
        assert!((e - (input.goal - input.position)).norm() < 1e-7);
        let f = force_from_observation(&t.observation, &obs);
        assert!((f - input.force).norm() < 1e-5);
    }
}
