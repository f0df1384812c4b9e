//! The adaptive hybrid motion/force controller of the paper (eq. 1–2), per task axis.
//!
//! Pure math, no MuJoCo. Units: positions m, forces N. Gains: `Kp_x` m/m (dimensionless),
//! `Kp_f` m/N. The paper's ratios `Kd_x = 0.5 Kp_x` and `Ki_f = 0.001 Kp_f` are taken with time
//! counted in control periods T (1/60 s): the derivative acts on the displacement per period
//! and the integral on the force summed per period, i.e. in SI `Kd_x = 0.5 Kp_x T` (s) and
//! `Ki_f = 0.001 Kp_f / T` (m/(N·s)). Read in seconds instead, `Kd_x = 0.5 Kp_x` s makes the
//! loop ring on the Panda's servos (measured: ±1.7 N oscillation in free space).
//!
//! u = S (Kp_x x_e + Kd_x ẋ_e) + (I − S)(Kp_f F_e + Ki_f ∫F_e dt),   x_c = x̂_a + u,
//! with x_e = x̂_a − x_m, ẋ_e = −ẋ_m, F_e = F_g − F_m, and F_m the force the peg applies to
//! its surroundings (pressing down on a surface gives F_m,z < 0, so F_e,z > 0 and the command
//! moves up: the force term yields).

use nalgebra::Vector3;

use crate::config::ControllerConfig;

/// Kd_x = KD_RATIO · Kp_x (paper).
pub const KD_RATIO: f64 = 0.5;
/// Ki_f = KI_RATIO · Kp_f (paper).
pub const KI_RATIO: f64 = 0.001;
/// Size of the policy's action: [a_pos(3), a_kx(3), a_kf(3)].
pub const ACTION_SIZE: usize = 9;

/// What one learning step's action sets: the target and the gains, held for its ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// x̂_a (m), task frame.
    pub target: Vector3<f64>,
    /// Kp_x per axis (m/m); used on motion-controlled axes.
    pub kp_x: Vector3<f64>,
    /// Kp_f per axis (m/N); used on force-controlled axes.
    pub kp_f: Vector3<f64>,
}

/// Maps a policy action in [−1, 1]^9 to a [`Setpoint`] (affine, clamped).
#[derive(Debug, Clone)]
pub struct ActionMap {
    delta: Vector3<f64>,
    kp_x: [f64; 2],
    kp_f: [f64; 2],
}

fn affine(a: f32, range: [f64; 2]) -> f64 {
    let t = 0.5 * (f64::from(a).clamp(-1.0, 1.0) + 1.0);
    range[0] + t * (range[1] - range[0])
}

impl ActionMap {
    pub fn new(cfg: &ControllerConfig) -> Self {
        Self {
            delta: Vector3::from(cfg.delta),
            kp_x: cfg.kp_x,
            kp_f: cfg.kp_f,
        }
    }

    /// x̂_a = x_m + Δ ⊙ a_pos; Kp_x, Kp_f affine in a_kx, a_kf.
    pub fn setpoint(&self, action: &[f32], x_m: &Vector3<f64>) -> Setpoint {
        assert_eq!(
            action.len(),
            ACTION_SIZE,
            "action must have {ACTION_SIZE} components"
        );
        let a = |i: usize| f64::from(action[i].clamp(-1.0, 1.0));
        let step = Vector3::new(a(0), a(1), a(2)).component_mul(&self.delta);
        Setpoint {
            target: x_m + step,
            kp_x: Vector3::new(
                affine(action[3], self.kp_x),
                affine(action[4], self.kp_x),
                affine(action[5], self.kp_x),
            ),
            kp_f: Vector3::new(
                affine(action[6], self.kp_f),
                affine(action[7], self.kp_f),
                affine(action[8], self.kp_f),
            ),
        }
    }

    /// The action component that yields gain `kp` in `range` (inverse of the affine map).
    pub fn action_for_gain(kp: f64, range: [f64; 2]) -> f32 {
        if range[1] <= range[0] {
            return -1.0;
        }
        ((kp - range[0]) / (range[1] - range[0]) * 2.0 - 1.0).clamp(-1.0, 1.0) as f32
    }

    pub fn delta(&self) -> Vector3<f64> {
        self.delta
    }
}

/// The measurements of one control tick, in the task frame.
#[derive(Debug, Clone, Copy)]
pub struct Measurement {
    /// x_m: peg tip position (m).
    pub position: Vector3<f64>,
    /// ẋ_m: peg tip velocity (m/s).
    pub velocity: Vector3<f64>,
    /// F_m: force the peg applies to its surroundings, tared and filtered (N).
    pub force: Vector3<f64>,
}

/// The controller state: the selection matrix and the force integral of the episode.
#[derive(Debug, Clone)]
pub struct HybridController {
    /// S: true where the axis is motion-controlled (paper: x, y), false = force (z).
    motion_axes: [bool; 3],
    force_goal: Vector3<f64>,
    integral: Vector3<f64>,
    integral_limit: f64,
}

impl HybridController {
    pub fn new(cfg: &ControllerConfig) -> Self {
        Self {
            motion_axes: [true, true, false],
            force_goal: Vector3::new(0.0, 0.0, cfg.force_goal),
            integral: Vector3::zeros(),
            integral_limit: cfg.integral_limit,
        }
    }

    /// Start of an episode: the force integral restarts.
    pub fn reset(&mut self) {
        self.integral = Vector3::zeros();
    }

    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    /// One control tick of period `dt` (s): returns the position command x_c (task frame).
    pub fn command(&mut self, sp: &Setpoint, m: &Measurement, dt: f64) -> Vector3<f64> {
        let x_e = sp.target - m.position;
        let xdot_e = -m.velocity;
        let f_e = self.force_goal - m.force;
        let mut u = Vector3::zeros();
        for i in 0..3 {
            if self.motion_axes[i] {
                let kd = KD_RATIO * sp.kp_x[i] * dt;
                u[i] = sp.kp_x[i] * x_e[i] + kd * xdot_e[i];
            } else {
                // Anti-windup: the integral is clamped, not just its contribution.
                self.integral[i] = (self.integral[i] + f_e[i] * dt)
                    .clamp(-self.integral_limit, self.integral_limit);
                let ki = KI_RATIO * sp.kp_f[i] / dt;
                u[i] = sp.kp_f[i] * f_e[i] + ki * self.integral[i];
            }
        }
        sp.target + u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ControllerConfig {
        ControllerConfig {
            delta: [0.004, 0.004, 0.002],
            kp_x: [0.0, 1.0],
            kp_f: [0.0, 0.001],
            integral_limit: 2.0,
            force_filter: 0.5,
            force_goal: 0.0,
        }
    }

    fn at_rest(position: Vector3<f64>, force: Vector3<f64>) -> Measurement {
        Measurement {
            position,
            velocity: Vector3::zeros(),
            force,
        }
    }

    #[test]
    fn action_maps_affinely_into_the_configured_ranges() {
        let map = ActionMap::new(&cfg());
        let x_m = Vector3::new(0.01, -0.02, 0.03);
        let sp = map.setpoint(&[1.0, -1.0, 0.5, -1.0, 0.0, 1.0, -1.0, 0.0, 1.0], &x_m);
        assert!((sp.target - Vector3::new(0.014, -0.024, 0.031)).norm() < 1e-12);
        assert_eq!(sp.kp_x, Vector3::new(0.0, 0.5, 1.0));
        assert!((sp.kp_f - Vector3::new(0.0, 0.0005, 0.001)).norm() < 1e-15);
        // Out-of-range actions are clamped, not extrapolated.
        let sp = map.setpoint(&[5.0, 0.0, 0.0, 3.0, 0.0, 0.0, -7.0, 0.0, 0.0], &x_m);
        assert!((sp.target.x - 0.014).abs() < 1e-12);
        assert_eq!(sp.kp_x.x, 1.0);
        assert_eq!(sp.kp_f.x, 0.0);
        let a = ActionMap::action_for_gain(0.00025, [0.0, 0.001]);
        assert!((a + 0.5).abs() < 1e-6);
    }

    #[test]
    fn motion_axes_follow_pd_law_with_kd_half_kp() {
        let mut c = HybridController::new(&cfg());
        let sp = Setpoint {
            target: Vector3::new(0.002, 0.0, 0.0),
            kp_x: Vector3::new(0.8, 0.8, 0.8),
            kp_f: Vector3::zeros(),
        };
        let m = Measurement {
            position: Vector3::zeros(),
            velocity: Vector3::new(0.01, 0.0, 0.0),
            force: Vector3::zeros(),
        };
        let dt = 1.0 / 60.0;
        let x_c = c.command(&sp, &m, dt);
        // x_c = x̂ + Kp (x̂ − x) + 0.5 Kp T (−ẋ)
        let expected = 0.002 + 0.8 * 0.002 - 0.4 * dt * 0.01;
        assert!((x_c.x - expected).abs() < 1e-12, "{}", x_c.x);
        assert_eq!(x_c.y, 0.0);
    }

    #[test]
    fn surface_pushing_back_raises_the_command() {
        let mut c = HybridController::new(&cfg());
        let sp = Setpoint {
            target: Vector3::new(0.0, 0.0, -0.001),
            kp_x: Vector3::zeros(),
            kp_f: Vector3::new(0.0, 0.0, 0.0005),
        };
        let free = c.command(&sp, &at_rest(Vector3::zeros(), Vector3::zeros()), 0.01);
        c.reset();
        // Pressing down on a surface: the peg pushes down, F_m,z < 0.
        let pressing = c.command(
            &sp,
            &at_rest(Vector3::zeros(), Vector3::new(0.0, 0.0, -10.0)),
            0.01,
        );
        assert!(
            pressing.z > free.z,
            "command must move up: {} vs {}",
            pressing.z,
            free.z
        );
        c.reset();
        let harder = c.command(
            &sp,
            &at_rest(Vector3::zeros(), Vector3::new(0.0, 0.0, -20.0)),
            0.01,
        );
        assert!(harder.z > pressing.z);
        // Lateral forces do not move the motion-controlled axes.
        c.reset();
        let side = c.command(
            &sp,
            &at_rest(Vector3::zeros(), Vector3::new(30.0, 0.0, 0.0)),
            0.01,
        );
        assert_eq!(side.x, free.x);
    }

    #[test]
    fn force_integral_uses_ki_thousandth_and_is_bounded() {
        let mut c = HybridController::new(&cfg());
        let sp = Setpoint {
            target: Vector3::zeros(),
            kp_x: Vector3::zeros(),
            kp_f: Vector3::new(0.0, 0.0, 0.001),
        };
        let m = at_rest(Vector3::zeros(), Vector3::new(0.0, 0.0, -10.0));
        let x1 = c.command(&sp, &m, 0.1);
        // u = Kp_f·10 + (0.001·Kp_f / T)·(10·T): one period of integral adds 0.001·Kp_f·10.
        assert!((x1.z - (0.001 * 10.0 + 1e-6 * 10.0)).abs() < 1e-12);
        for _ in 0..1000 {
            c.command(&sp, &m, 0.1);
        }
        assert_eq!(c.integral().z, 2.0, "anti-windup bound");
        assert_eq!(c.integral().x, 0.0, "motion axes do not integrate force");
        c.reset();
        assert_eq!(c.integral(), Vector3::zeros());
    }
}
