//! Gymnasium `Pendulum-v1`, from its public equations (`gymnasium/envs/classic_control/
//! pendulum.py`), as an [`Environment`] for validating the learner before the robot task.
//!
//! State θ (0 = upright), θ̇; observation `[cos θ, sin θ, θ̇]`; action in [−1, 1] scaled to a
//! torque of ±2 N·m; reward `−(norm(θ)² + 0.1 θ̇² + 0.001 u²)`; 200 steps then truncation.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::env::{Environment, Outcome, Step};
use crate::error::{Error, Result};

/// Maximum angular speed, rad/s.
pub const MAX_SPEED: f64 = 8.0;
/// Maximum torque, N·m.
pub const MAX_TORQUE: f64 = 2.0;
/// Integration step, s.
pub const DT: f64 = 0.05;
/// Gravity, m/s².
pub const G: f64 = 10.0;
/// Mass, kg.
pub const M: f64 = 1.0;
/// Length, m.
pub const L: f64 = 1.0;
/// Time limit (Gymnasium registers Pendulum-v1 with `max_episode_steps=200`).
pub const MAX_STEPS: usize = 200;

/// Seed base of the fixed evaluation starts.
const EVAL_SEED: u64 = 0x9E3779B97F4A7C15;

/// Pendulum swing-up.
#[derive(Debug, Clone)]
pub struct Pendulum {
    theta: f64,
    theta_dot: f64,
    steps: usize,
    eval_starts: usize,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new(10)
    }
}

/// Wrap an angle to [−π, π).
fn angle_normalize(x: f64) -> f64 {
    use std::f64::consts::PI;
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    /// A pendulum with `eval_starts` fixed evaluation starts.
    pub fn new(eval_starts: usize) -> Self {
        Self {
            theta: 0.0,
            theta_dot: 0.0,
            steps: 0,
            eval_starts,
        }
    }

    fn observation(&self) -> Vec<f32> {
        vec![
            self.theta.cos() as f32,
            self.theta.sin() as f32,
            self.theta_dot as f32,
        ]
    }

    /// Gymnasium's reset: θ ~ U(−π, π), θ̇ ~ U(−1, 1).
    fn draw(&mut self, rng: &mut StdRng) -> Vec<f32> {
        use std::f64::consts::PI;
        self.theta = rng.gen_range(-PI..PI);
        self.theta_dot = rng.gen_range(-1.0..1.0);
        self.steps = 0;
        self.observation()
    }
}

impl Environment for Pendulum {
    fn observation_size(&self) -> usize {
        3
    }
    fn action_size(&self) -> usize {
        1
    }
    fn reset(&mut self, rng: &mut StdRng) -> Result<Vec<f32>> {
        Ok(self.draw(rng))
    }
    fn eval_starts(&self) -> usize {
        self.eval_starts
    }
    fn reset_eval(&mut self, index: usize) -> Result<Vec<f32>> {
        if index >= self.eval_starts {
            return Err(Error::Invalid(format!(
                "evaluation start {index} out of range (0..{})",
                self.eval_starts
            )));
        }
        let mut rng = StdRng::seed_from_u64(EVAL_SEED.wrapping_add(index as u64));
        Ok(self.draw(&mut rng))
    }
    fn step(&mut self, action: &[f32]) -> Step {
        let a = action.first().copied().unwrap_or(0.0) as f64;
        let u = (a * MAX_TORQUE).clamp(-MAX_TORQUE, MAX_TORQUE);
        let (th, thdot) = (self.theta, self.theta_dot);
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
        let new_thdot = (thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT)
            .clamp(-MAX_SPEED, MAX_SPEED);
        self.theta = th + new_thdot * DT;
        self.theta_dot = new_thdot;
        self.steps += 1;
        let truncated = self.steps >= MAX_STEPS;
        Step {
            observation: self.observation(),
            reward: -cost as f32,
            terminated: false,
            truncated,
            outcome: truncated.then_some(Outcome::Timeout),
            peak_force: 0.0,
            force_cost: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_at_rest_costs_nothing_and_truncates_at_200() {
        let mut p = Pendulum::new(3);
        p.theta = 0.0;
        p.theta_dot = 0.0;
        let s = p.step(&[0.0]);
        assert_eq!(s.reward, 0.0);
        for _ in 1..199 {
            assert!(!p.step(&[0.0]).done());
        }
        let last = p.step(&[0.0]);
        assert!(last.truncated && !last.terminated);
        assert_eq!(last.outcome, Some(Outcome::Timeout));
    }

    #[test]
    fn hanging_down_costs_pi_squared() {
        let mut p = Pendulum::new(1);
        p.theta = std::f64::consts::PI;
        p.theta_dot = 0.0;
        let s = p.step(&[1.0]);
        let expected = -(std::f64::consts::PI.powi(2) + 0.001 * 4.0);
        assert!((s.reward as f64 - expected).abs() < 1e-4);
    }

    #[test]
    fn eval_starts_are_fixed() {
        let mut p = Pendulum::new(4);
        let a = p.reset_eval(2).unwrap();
        let b = p.reset_eval(2).unwrap();
        let c = p.reset_eval(3).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(p.reset_eval(4).is_err());
    }
}
