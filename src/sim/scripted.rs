//! Hand-written insertion policies in the same 9-D action space as the learned one: the
//! baseline that learning must beat, and the proof that the task is solvable and stable.
//!
//! `SpiralSearch`: move above the given goal, descend slowly until contact, then press lightly
//! while following an Archimedean spiral around the goal until the peg drops, then push in.
//! `StraightDescent`: the same without the search (it succeeds only when the hole-position
//! error is within the clearance).
//! Both read only the observation (goal error and force), like the learned policy.

use nalgebra::Vector3;

use crate::config::TaskConfig;
use crate::env::Policy;
use crate::sim::controller::{ACTION_SIZE, ActionMap};
use crate::sim::task::{
    force_from_observation, goal_error_from_observation, torque_from_observation,
};

/// Script constants (SI units).
#[derive(Debug, Clone)]
pub struct ScriptParams {
    /// Hover height above the top face before descending (m).
    pub hover: f64,
    /// Descent per learning step until contact (m), and within `slow_zone` of the surface.
    pub descent: f64,
    pub slow_descent: f64,
    pub slow_zone: f64,
    /// Contact detected when F_m,z drops below −this (N).
    pub touch_force: f64,
    /// Press force during the search (N), held by moving the height target by `press_gain`
    /// metres per newton of force error per learning step.
    pub press_force: f64,
    pub press_gain: f64,
    /// Spiral pitch (m per turn) and path speed (m per learning step).
    pub pitch: f64,
    pub path_speed: f64,
    /// Largest spiral radius before it restarts (m).
    pub max_radius: f64,
    /// The tip this far below the top face means the peg found the hole (m).
    pub drop: f64,
    /// Largest push while inserting (N).
    pub insert_force: f64,
    /// While inserting, move sideways by this much per newton of lateral force, away from
    /// the rim the peg leans on (m/N).
    pub lateral_compliance: f64,
    /// Constant gains: Kp_x (m/m) and Kp_f (m/N).
    pub kp_x: f64,
    pub kp_f: f64,
    /// Search at all (false = straight descent).
    pub search: bool,
    /// Moment-guided search: while the moment about the tip exceeds `moment_min` (N·m), step
    /// this far (m per learning step) along ẑ × τ, which points from the tip towards the
    /// hole when the peg rests on the rim on the side away from it. 0: spiral only.
    pub moment_step: f64,
    pub moment_min: f64,
}

impl ScriptParams {
    pub fn spiral() -> Self {
        Self {
            hover: 0.003,
            descent: 0.0015,
            slow_descent: 0.0003,
            slow_zone: 0.0015,
            touch_force: 1.0,
            press_force: 3.0,
            press_gain: 1.5e-5,
            pitch: 0.0005,
            path_speed: 0.0006,
            max_radius: 0.0025,
            drop: 0.00015,
            lateral_compliance: 5e-5,
            insert_force: 10.0,
            kp_x: 0.3,
            // Small enough that the force loop (gain ≈ servo stiffness × Kp_f, with a one-tick
            // delay) stays stable on the stiffer Panda.
            kp_f: 0.00005,
            search: true,
            moment_step: 0.0,
            moment_min: 0.005,
        }
    }

    pub fn moment() -> Self {
        Self {
            moment_step: 0.0005,
            ..Self::spiral()
        }
    }

    pub fn straight() -> Self {
        Self {
            search: false,
            ..Self::spiral()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Approach,
    Descend,
    Search { angle: f64 },
    Insert,
}

/// The scripted policy.
pub struct ScriptedPolicy {
    params: ScriptParams,
    delta: Vector3<f64>,
    kp_x_range: [f64; 2],
    kp_f_range: [f64; 2],
    goal_depth: f64,
    obs_cfg: crate::config::ObservationConfig,
    phase: Phase,
    /// Search centre relative to the tip when contact was made.
    centre: Vector3<f64>,
    /// How far below the tip the height target sits while pressing (m).
    press_offset: f64,
}

impl ScriptedPolicy {
    pub fn new(task: &TaskConfig, params: ScriptParams) -> Self {
        Self {
            params,
            delta: ActionMap::new(&task.controller).delta(),
            kp_x_range: task.controller.kp_x,
            kp_f_range: task.controller.kp_f,
            goal_depth: task.reward.goal_depth,
            obs_cfg: task.observation.clone(),
            phase: Phase::Approach,
            centre: Vector3::zeros(),
            press_offset: 0.0,
        }
    }

    pub fn spiral(task: &TaskConfig) -> Self {
        Self::new(task, ScriptParams::spiral())
    }

    pub fn straight(task: &TaskConfig) -> Self {
        Self::new(task, ScriptParams::straight())
    }

    fn action(&mut self, displacement: Vector3<f64>, press: Option<f64>) -> Vec<f32> {
        let mut a = vec![0.0f32; ACTION_SIZE];
        for i in 0..3 {
            a[i] = (displacement[i] / self.delta[i]).clamp(-1.0, 1.0) as f32;
        }
        let kx = ActionMap::action_for_gain(self.params.kp_x, self.kp_x_range);
        let kf = ActionMap::action_for_gain(self.params.kp_f, self.kp_f_range);
        a[3..6].fill(kx);
        a[6..9].fill(kf);
        if let Some(force_z) = press {
            // Integral press: push deeper while the contact force is below the target.
            let error = self.params.press_force + force_z;
            self.press_offset =
                (self.press_offset + self.params.press_gain * error).clamp(0.0, self.delta[2]);
            a[2] = (-self.press_offset / self.delta[2]) as f32;
        }
        a
    }
}

impl Policy for ScriptedPolicy {
    fn begin_episode(&mut self) {
        self.phase = Phase::Approach;
        self.centre = Vector3::zeros();
        self.press_offset = 0.0;
    }

    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        let p = self.params.clone();
        // Goal error e = x_g − x_m; x_g sits `goal_depth` below the top face.
        let e = goal_error_from_observation(&self.obs_cfg, obs);
        let height = -self.goal_depth - e.z; // tip above the top face
        let force = force_from_observation(&self.obs_cfg, obs);
        let torque = torque_from_observation(&self.obs_cfg, obs);
        if height < -p.drop {
            self.phase = Phase::Insert;
        }
        match self.phase {
            Phase::Approach => {
                let d = Vector3::new(e.x, e.y, p.hover - height);
                if e.xy().norm() < 3e-4 && (p.hover - height).abs() < 5e-4 {
                    self.phase = Phase::Descend;
                }
                self.action(d, None)
            }
            Phase::Descend => {
                if force.z < -p.touch_force {
                    if p.search {
                        self.phase = Phase::Search { angle: 0.0 };
                        self.centre = Vector3::new(e.x, e.y, 0.0);
                    }
                    return self.action(Vector3::new(e.x, e.y, 0.0), Some(force.z));
                }
                let rate = if height < p.slow_zone {
                    p.slow_descent
                } else {
                    p.descent
                };
                self.action(Vector3::new(e.x, e.y, -rate), None)
            }
            Phase::Search { .. } if p.moment_step > 0.0 && torque.xy().norm() > p.moment_min => {
                let towards = Vector3::new(-torque.y, torque.x, 0.0).normalize() * p.moment_step;
                let side = -p.lateral_compliance * force;
                let d = Vector3::new(towards.x + side.x, towards.y + side.y, 0.0);
                self.action(d, Some(force.z))
            }
            Phase::Search { angle } => {
                // Archimedean spiral r = pitch·θ/2π around the goal, constant path speed.
                let r = p.pitch * angle / std::f64::consts::TAU;
                let step = p.path_speed / r.max(p.pitch);
                let mut next = angle + step;
                if p.pitch * next / std::f64::consts::TAU > p.max_radius {
                    next = 0.0;
                }
                self.phase = Phase::Search { angle: next };
                let rn = p.pitch * next / std::f64::consts::TAU;
                let point = Vector3::new(rn * next.cos(), rn * next.sin(), 0.0);
                // Goal-relative point → displacement from the tip, yielding to side loads so
                // a rim caught by the sinking peg is not dragged along.
                let side = -p.lateral_compliance * force;
                let d = Vector3::new(e.x + point.x + side.x, e.y + point.y + side.y, 0.0);
                self.action(d, Some(force.z))
            }
            Phase::Insert => {
                // Push in at full speed while free, slowing to a stop at `insert_force`.
                let side = -p.lateral_compliance * force;
                let push = ((p.insert_force + force.z) / p.insert_force).clamp(-0.5, 1.0);
                self.action(Vector3::new(side.x, side.y, -push * self.delta.z), None)
            }
        }
    }
}
