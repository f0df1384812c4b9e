//! The task's pure rules: observation, reward (paper eq. 3–4), success and collision, and the
//! episode starts. No MuJoCo: the environment (`env.rs`) feeds measured quantities in.
//!
//! All quantities are in the task frame: origin at the hole's top centre, z up the hole axis.

use nalgebra::Vector3;
use rand::Rng;

use crate::env::Outcome;

use crate::config::{
    EpisodeStart, ObservationConfig, RandomizeConfig, RewardConfig, StartConfig, TaskConfig,
};

/// Observation layout: coarse goal error (3), fine goal error (3), velocity (3), force (3),
/// torque (3), previous action (9); with `[observation] time`, then the fraction of the time
/// limit elapsed (1).
pub const OBSERVATION_SIZE: usize = 24;

/// The observation's length under `cfg`.
pub fn observation_size(cfg: &ObservationConfig) -> usize {
    OBSERVATION_SIZE + usize::from(cfg.time)
}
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
    /// Steps taken over the time limit, in [0, 1].
    pub elapsed: f64,
}

pub fn observation(cfg: &ObservationConfig, input: &ObservationInput) -> Vec<f32> {
    let mut obs = Vec::with_capacity(observation_size(cfg));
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
    if cfg.time {
        push(input.elapsed);
    }
    debug_assert_eq!(obs.len(), observation_size(cfg));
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

/// Cost of a rise of the episode's peak contact force above the soft limit:
/// −α·(e(F_after) − e(F_before)) with e(F) = clamp(F, F_soft, F_limit) − F_soft and F the
/// episode's running peak before and after the step. Summed over an episode it is
/// −α·e(episode peak), at most α·(F_limit − F_soft) whatever happens, so with α below
/// |collision penalty| / (F_limit − F_soft) a collision never costs less than pressing: a
/// per-step cost did, and doubled the collisions (docs/experiments.md, 2026-12-14).
pub fn force_excess_reward(cfg: &RewardConfig, peak_before: f64, peak_after: f64) -> f64 {
    let excess = |f: f64| f.clamp(cfg.force_soft_limit, cfg.force_limit) - cfg.force_soft_limit;
    -cfg.alpha_force_excess * (excess(peak_after) - excess(peak_before)).max(0.0)
}

/// What happened in one learning step that decides its outcome.
#[derive(Debug, Clone, Copy)]
pub struct StepEvents {
    /// The physics went unstable (MuJoCo warning or non-finite state).
    pub unstable: bool,
    /// A link touched the scene.
    pub contact: bool,
    /// The step's peak contact force (N).
    pub peak_force: f64,
    /// Learning steps of the episode so far, this one included.
    pub steps: usize,
}

/// A collision: a robot link touches the scene or the contact force passes the limit. The
/// environment also stops the arm at the control tick where this first holds.
pub fn collides(cfg: &RewardConfig, contact: bool, force: f64) -> bool {
    contact || force > cfg.force_limit
}

/// The episode's outcome after a step, or `None` while it goes on; in this order of precedence:
/// unstable, collision (a link contact or a force above the limit), success, timeout.
pub fn outcome(task: &TaskConfig, e: &StepEvents, tip: &Vector3<f64>) -> Option<Outcome> {
    if e.unstable {
        Some(Outcome::Unstable)
    } else if collides(&task.reward, e.contact, e.peak_force) {
        Some(Outcome::Collision)
    } else if inserted(task, tip) {
        Some(Outcome::Success)
    } else if e.steps >= task.reward.max_steps {
        Some(Outcome::Timeout)
    } else {
        None
    }
}

/// Where the tip went in one learning step and what force it met, for the reward.
#[derive(Debug, Clone, Copy)]
pub struct StepMotion {
    pub tip_before: Vector3<f64>,
    pub tip: Vector3<f64>,
    /// F_g − F_m at the step's end (N).
    pub force_error: Vector3<f64>,
    /// The episode's running peak force before and after the step (N).
    pub episode_peak_before: f64,
    pub episode_peak_after: f64,
}

/// A step's reward and the part of it that prices contact force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReward {
    pub total: f64,
    /// The gentle-contact cost within `total` (≤ 0), so a training loop can leave it out.
    pub force_cost: f64,
}

/// A step's reward: the dense cost, the shaping term, the gentle-contact cost, the step cost and the
/// outcome's bonus or penalty. A non-finite sum counts as a collision (and prices no force).
pub fn step_reward(task: &TaskConfig, m: &StepMotion, outcome: Option<Outcome>) -> StepReward {
    let cfg = &task.reward;
    let terminal = matches!(
        outcome,
        Some(Outcome::Success | Outcome::Collision | Outcome::Unstable)
    );
    let force_cost = force_excess_reward(cfg, m.episode_peak_before, m.episode_peak_after);
    let total = dense_reward(cfg, &true_goal(task), &m.tip, &m.force_error)
        + shaping_reward(cfg, &m.tip_before, &m.tip, terminal)
        + force_cost
        - cfg.step_cost
        + match outcome {
            Some(Outcome::Success) => cfg.success_bonus,
            Some(Outcome::Collision | Outcome::Unstable) => cfg.collision_penalty,
            Some(Outcome::Timeout) => cfg.timeout_penalty,
            None => 0.0,
        };
    if total.is_finite() && force_cost.is_finite() {
        StepReward { total, force_cost }
    } else {
        StepReward {
            total: cfg.collision_penalty,
            force_cost: 0.0,
        }
    }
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

/// A training cell drawn from `ranges` around `nominal`: friction, hole position, clearance,
/// hole-position-error radius, the arm's servo response and, when ranged, the F/T noise and
/// the collision reflex. Everything else stays nominal.
pub fn sample_cell<R: Rng>(
    nominal: &TaskConfig,
    ranges: &RandomizeConfig,
    rng: &mut R,
) -> TaskConfig {
    let mut cell = nominal.clone();
    let uniform = |rng: &mut R, r: [f64; 2]| {
        if r[1] > r[0] {
            rng.gen_range(r[0]..=r[1])
        } else {
            r[0]
        }
    };
    // Scales are drawn log-uniformly so that ×0.5 and ×2 are as likely as each other.
    let log_uniform = |rng: &mut R, r: [f64; 2]| uniform(rng, [r[0].ln(), r[1].ln()]).exp();
    cell.physics.friction = uniform(rng, ranges.friction);
    for (p, &d) in cell.hole.position.iter_mut().zip(&ranges.hole_offset) {
        *p += uniform(rng, [-d, d]);
    }
    cell.hole.clearance = uniform(rng, ranges.clearance);
    cell.start.goal_error_radius = uniform(rng, ranges.goal_error_radius);
    cell.physics.servo_stiffness =
        nominal.physics.servo_stiffness * log_uniform(rng, ranges.servo_stiffness);
    let time_constant = log_uniform(rng, ranges.servo_time_constant);
    cell.physics.servo_damping = cell.physics.servo_stiffness * time_constant;
    if let Some([lo, hi]) = ranges.ft_noise {
        let u = rng.gen_range(0.0..=1.0);
        cell.physics.ft_noise = [0, 1].map(|i| lo[i] + u * (hi[i] - lo[i]));
    }
    if let Some(r) = ranges.reflex_force {
        cell.physics.reflex_force = uniform(rng, r);
    }
    cell.randomize = None;
    cell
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
    fn outcome_precedence_and_a_non_finite_reward() {
        let t = TaskConfig::load(&TaskConfig::default_path()).unwrap();
        let deep = Vector3::new(0.0, 0.0, -0.03);
        let above = Vector3::new(0.0, 0.0, 0.01);
        let ev = |unstable, contact, peak_force, steps| StepEvents {
            unstable,
            contact,
            peak_force,
            steps,
        };
        assert_eq!(
            outcome(&t, &ev(true, true, 0.0, 1), &deep),
            Some(Outcome::Unstable)
        );
        assert_eq!(
            outcome(&t, &ev(false, true, 0.0, 1), &deep),
            Some(Outcome::Collision)
        );
        assert_eq!(
            outcome(&t, &ev(false, false, 51.0, 1), &deep),
            Some(Outcome::Collision)
        );
        assert_eq!(
            outcome(&t, &ev(false, false, 49.0, 1), &deep),
            Some(Outcome::Success)
        );
        let last = t.reward.max_steps;
        assert_eq!(
            outcome(&t, &ev(false, false, 0.0, last), &above),
            Some(Outcome::Timeout)
        );
        assert_eq!(outcome(&t, &ev(false, false, 0.0, last - 1), &above), None);
        let m = StepMotion {
            tip_before: above,
            tip: Vector3::new(f64::NAN, 0.0, 0.0),
            force_error: Vector3::zeros(),
            episode_peak_before: 0.0,
            episode_peak_after: 0.0,
        };
        assert_eq!(step_reward(&t, &m, None).total, t.reward.collision_penalty);
        let still = StepMotion { tip: above, ..m };
        let bonus = step_reward(&t, &still, Some(Outcome::Success)).total
            - step_reward(&t, &still, None).total;
        assert!((bonus - t.reward.success_bonus).abs() < 0.5, "{bonus}");
    }

    #[test]
    fn the_step_cost_is_charged_on_every_step_whatever_its_outcome() {
        let mut t = TaskConfig::load(&TaskConfig::default_path()).unwrap();
        let above = Vector3::new(0.001, 0.0, 0.01);
        let m = StepMotion {
            tip_before: above,
            tip: above,
            force_error: Vector3::new(0.0, 0.0, 0.4),
            episode_peak_before: 0.4,
            episode_peak_after: 0.4,
        };
        let outcomes = [None, Some(Outcome::Success), Some(Outcome::Timeout)];
        let free: Vec<f64> = outcomes
            .iter()
            .map(|&o| step_reward(&t, &m, o).total)
            .collect();
        t.reward.step_cost = 0.25;
        for (&o, r) in outcomes.iter().zip(free) {
            let cost = r - step_reward(&t, &m, o).total;
            assert!((cost - 0.25).abs() < 1e-12, "{o:?}: {cost}");
        }
    }

    #[test]
    fn a_step_reward_names_its_price_of_force() {
        let mut t = TaskConfig::load(&TaskConfig::default_path()).unwrap();
        t.reward.force_soft_limit = 5.0;
        t.reward.alpha_force_excess = 2.0;
        let above = Vector3::new(0.001, 0.0, 0.01);
        let pressing = StepMotion {
            tip_before: above,
            tip: above,
            force_error: Vector3::new(0.0, 0.0, 15.0),
            episode_peak_before: 5.0,
            episode_peak_after: 15.0,
        };
        let priced = step_reward(&t, &pressing, None);
        assert!((priced.force_cost + 20.0).abs() < 1e-12, "{priced:?}");
        t.reward.alpha_force_excess = 0.0;
        let free = step_reward(&t, &pressing, None);
        assert_eq!(free.force_cost, 0.0);
        assert!((priced.total - priced.force_cost - free.total).abs() < 1e-12);
    }

    #[test]
    fn force_excess_costs_only_above_the_soft_limit() {
        let mut cfg = task().reward;
        cfg.force_soft_limit = 8.0;
        cfg.alpha_force_excess = 0.05;
        cfg.force_limit = 50.0;
        assert_eq!(force_excess_reward(&cfg, 0.0, 8.0), 0.0);
        // The episode's peak rises from 8 to 28 N: 20 N above the soft limit.
        assert!((force_excess_reward(&cfg, 8.0, 28.0) + 1.0).abs() < 1e-12);
        // Pressing again at the same peak costs nothing more.
        assert_eq!(force_excess_reward(&cfg, 28.0, 28.0), 0.0);
        // A rise from 28 to 40 N costs the 12 N of the rise.
        assert!((force_excess_reward(&cfg, 28.0, 40.0) + 0.6).abs() < 1e-12);
        // Above the force limit nothing more is charged (the collision penalty takes over),
        // so the whole episode costs at most α·(F_limit − F_soft).
        let total = force_excess_reward(&cfg, 0.0, 30.0) + force_excess_reward(&cfg, 30.0, 250.0);
        assert!((total + 0.05 * 42.0).abs() < 1e-12, "{total}");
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

    /// A noise range draws one level for force and torque; without one the stream of draws,
    /// and so every cell, is what it was before the range existed.
    #[test]
    fn sensor_noise_is_drawn_only_when_ranged() {
        let path = crate::config::project_root().join("configs/task-randomized.toml");
        let t = TaskConfig::load(&path).unwrap();
        let mut ranges = t.randomize.clone().unwrap();
        let mut plain = StdRng::seed_from_u64(5);
        let first = sample_cell(&t, &ranges, &mut plain);
        assert_eq!(first.physics.ft_noise, [0.0, 0.0]);
        ranges.ft_noise = Some([[0.0, 0.0], [2.0, 0.05]]);
        let mut noisy = StdRng::seed_from_u64(5);
        let cell = sample_cell(&t, &ranges, &mut noisy);
        assert_eq!(cell.physics.friction, first.physics.friction);
        let [f, tq] = cell.physics.ft_noise;
        assert!(f > 0.0 && f <= 2.0, "force noise {f}");
        assert!(
            (tq - f * 0.025).abs() < 1e-12,
            "torque noise {tq} for force {f}"
        );
        let levels: Vec<f64> = (0..200)
            .map(|_| sample_cell(&t, &ranges, &mut noisy).physics.ft_noise[0])
            .collect();
        assert!(levels.iter().any(|&v| v < 0.2) && levels.iter().any(|&v| v > 1.8));
    }

    /// The fine-tune's cells draw each threshold from their reflex range, after every other
    /// draw: without the range the same seed gives the same cells with the nominal reflex.
    #[test]
    fn the_reflex_is_drawn_only_when_ranged() {
        let path =
            crate::config::project_root().join("configs/task-randomized-panda-disk-reflex.toml");
        let t = TaskConfig::load(&path).unwrap();
        let ranged = t.randomize.clone().unwrap();
        assert_eq!(ranged.reflex_force, Some([30.0, 90.0]));
        let unranged = RandomizeConfig {
            reflex_force: None,
            ..ranged.clone()
        };
        let draw =
            |ranges: &RandomizeConfig| sample_cell(&t, ranges, &mut StdRng::seed_from_u64(9));
        let (with, without) = (draw(&ranged), draw(&unranged));
        assert_eq!(without.physics.reflex_force, t.physics.reflex_force);
        assert_eq!(with.physics.friction, without.physics.friction);
        assert_eq!(with.physics.servo_damping, without.physics.servo_damping);
        let mut rng = StdRng::seed_from_u64(10);
        let thresholds: Vec<f64> = (0..200)
            .map(|_| sample_cell(&t, &ranged, &mut rng).physics.reflex_force)
            .collect();
        assert!(thresholds.iter().all(|f| (30.0..=90.0).contains(f)));
        assert!(thresholds.iter().any(|&f| f < 34.0) && thresholds.iter().any(|&f| f > 86.0));
    }

    #[test]
    fn cells_stay_in_their_ranges_and_cover_them() {
        let path = crate::config::project_root().join("configs/task-randomized.toml");
        let t = TaskConfig::load(&path).unwrap();
        let ranges = t
            .randomize
            .clone()
            .expect("task-randomized.toml randomizes training");
        let mut rng = StdRng::seed_from_u64(3);
        let cells: Vec<TaskConfig> = (0..500)
            .map(|_| sample_cell(&t, &ranges, &mut rng))
            .collect();
        let within = |v: f64, r: [f64; 2]| v >= r[0] - 1e-12 && v <= r[1] + 1e-12;
        for c in &cells {
            assert!(within(c.physics.friction, ranges.friction));
            assert!(within(c.hole.clearance, ranges.clearance));
            assert!(within(c.physics.servo_stiffness, ranges.servo_stiffness));
            let tc = c.physics.servo_damping / c.physics.servo_stiffness;
            assert!(within(tc, ranges.servo_time_constant));
            for i in 0..3 {
                assert!(
                    (c.hole.position[i] - t.hole.position[i]).abs()
                        <= ranges.hole_offset[i] + 1e-12
                );
            }
            assert!(c.randomize.is_none());
            assert_eq!(c.peg, t.peg);
            assert_eq!(c.reward, t.reward);
        }
        // Both ends of the log-uniform servo range are reached, and its median is the geometric mean.
        let mut k: Vec<f64> = cells.iter().map(|c| c.physics.servo_stiffness).collect();
        k.sort_by(f64::total_cmp);
        let [lo, hi] = ranges.servo_stiffness;
        assert!(k[0] < lo * 1.1 && k[499] > hi / 1.1);
        let geo = (lo * hi).sqrt();
        assert!(
            (k[250] / geo).ln().abs() < 0.15,
            "median {} vs {geo}",
            k[250]
        );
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
            elapsed: 0.25,
        };
        let obs = observation(&t.observation, &input);
        assert_eq!(obs.len(), OBSERVATION_SIZE);
        // With the time observed, it comes last and nothing else moves.
        let mut timed = t.observation.clone();
        timed.time = true;
        let with_time = observation(&timed, &input);
        assert_eq!(with_time.len(), observation_size(&timed));
        assert_eq!(with_time[..OBSERVATION_SIZE], obs[..]);
        assert_eq!(with_time[OBSERVATION_SIZE], 0.25);
        let e = goal_error_from_observation(&t.observation, &obs);
        assert!((e - (input.goal - input.position)).norm() < 1e-7);
        let f = force_from_observation(&t.observation, &obs);
        assert!((f - input.force).norm() < 1e-5);
    }
}
