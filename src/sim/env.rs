//! The peg-in-hole environment: one learning step = `ticks_per_step` control ticks of the
//! hybrid controller, each followed by damped-least-squares IK and `substeps` physics steps.
//!
//! Built from `physics.rs` (MuJoCo), `controller.rs`, `ik.rs` and `task.rs` (pure rules).
//! Implements [`crate::Environment`], so the learner never sees MuJoCo.

use nalgebra::{Matrix3, Rotation3, Vector3, Vector6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::config::{EpisodeStart, RobotProfile, TaskConfig};
use crate::env::{Environment, Outcome, Step};
use crate::error::{Error, Result};
use crate::sim::controller::{ACTION_SIZE, ActionMap, HybridController, Measurement, Setpoint};
use crate::sim::ik::{clamp_to_limits, dls_step, orientation_error};
use crate::sim::physics::Physics;
use crate::sim::scene::hole_in_world;
use crate::sim::task::{self, ObservationInput};

/// Height of the ready posture's tip above the hole (m).
const READY_HEIGHT: f64 = 0.035;
/// IK placement at reset: iterations and tolerance (m).
const PLACE_ITERATIONS: usize = 200;
const PLACE_TOLERANCE: f64 = 2e-5;
/// Free-space settling before the F/T sensor is tared (control ticks).
const SETTLE_TICKS: usize = 6;

/// What one episode has seen so far, for reports.
#[derive(Debug, Clone, Copy, Default)]
pub struct EpisodeStats {
    pub steps: usize,
    /// Largest tick-averaged |F_m| (N).
    pub peak_force: f64,
}

/// What depends on the cell being simulated: the physics, where the hole is, the held peg
/// orientation, and the tip at home.
struct Cell {
    physics: Physics,
    hole_world: Vector3<f64>,
    desired_rotation: Matrix3<f64>,
    home_tip: Vector3<f64>,
}

impl Cell {
    fn build(profile: &RobotProfile, task: &TaskConfig) -> Result<Self> {
        let mut physics = Physics::new(profile, task)?;
        let hole_world = Vector3::from(hole_in_world(profile, task));
        physics.reset_to(&profile.home);
        let home_tip = physics.tip_position();
        let home_rotation = physics.peg_rotation();
        if home_rotation[(2, 2)] > -0.99 {
            return Err(Error::Model {
                path: profile.model.clone(),
                message: "at home the flange z axis must point down (the peg hangs vertically)"
                    .into(),
            });
        }
        // Keep the home orientation, turned about the base axis toward the hole.
        let base = Vector3::from(profile.mount_pos);
        let phi = |p: &Vector3<f64>| (p.y - base.y).atan2(p.x - base.x);
        let yaw = phi(&hole_world) - phi(&home_tip);
        let desired_rotation =
            Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner() * home_rotation;
        Ok(Self {
            physics,
            hole_world,
            desired_rotation,
            home_tip,
        })
    }
}

pub struct PegInHoleEnv {
    /// The cell simulated now: `nominal`, or a training cell drawn from its `[randomize]`.
    task: TaskConfig,
    nominal: TaskConfig,
    on_nominal: bool,
    profile: RobotProfile,
    physics: Physics,
    hole_world: Vector3<f64>,
    desired_rotation: Matrix3<f64>,
    ready_q: Vec<f64>,
    action_map: ActionMap,
    controller: HybridController,
    eval_starts: Vec<EpisodeStart>,
    // Episode state.
    goal_given: Vector3<f64>,
    setpoint: Setpoint,
    last_action: [f32; ACTION_SIZE],
    force_tare: Vector3<f64>,
    torque_tare: Vector3<f64>,
    force: Vector3<f64>,
    torque: Vector3<f64>,
    /// The F/T sensor's noise stream (`physics.ft_noise`), reseeded from every start.
    sensor_rng: StdRng,
    stats: EpisodeStats,
    done: bool,
}

impl PegInHoleEnv {
    pub fn new(
        profile: RobotProfile,
        task: TaskConfig,
        eval_starts: Vec<EpisodeStart>,
    ) -> Result<Self> {
        let cell = Cell::build(&profile, &task)?;
        let action_map = ActionMap::new(&task.controller);
        let controller = HybridController::new(&task.controller);
        let mut env = Self {
            goal_given: task::true_goal(&task),
            setpoint: Setpoint {
                target: Vector3::zeros(),
                kp_x: Vector3::zeros(),
                kp_f: Vector3::zeros(),
            },
            nominal: task.clone(),
            on_nominal: true,
            task,
            physics: cell.physics,
            hole_world: cell.hole_world,
            desired_rotation: cell.desired_rotation,
            ready_q: profile.home.clone(),
            profile,
            action_map,
            controller,
            eval_starts,
            last_action: [0.0; ACTION_SIZE],
            force_tare: Vector3::zeros(),
            torque_tare: Vector3::zeros(),
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
            sensor_rng: StdRng::seed_from_u64(0),
            stats: EpisodeStats::default(),
            done: true,
        };
        env.ready_q = env.move_home_to_ready(cell.home_tip)?;
        Ok(env)
    }

    /// Replace the simulated cell (friction, hole, clearance, servos: anything in `task`) and
    /// move the arm to its ready posture above the new hole.
    fn load_cell(&mut self, task: TaskConfig) -> Result<()> {
        let cell = Cell::build(&self.profile, &task)?;
        self.physics = cell.physics;
        self.hole_world = cell.hole_world;
        self.desired_rotation = cell.desired_rotation;
        self.task = task;
        self.ready_q = self.profile.home.clone();
        self.ready_q = self.move_home_to_ready(cell.home_tip)?;
        Ok(())
    }

    /// Load a robot by name with `task` and the fixed evaluation starts, their hole-position
    /// errors scaled to the task's `goal_error_radius` (the file's are drawn in a 1.5 mm disk):
    /// a task without error is evaluated on the exact hole, the nominal one unchanged.
    pub fn by_name(robot: &str, task: TaskConfig) -> Result<Self> {
        let profile = RobotProfile::by_name(robot)?;
        let scale = task.start.goal_error_radius / crate::config::EVAL_STARTS_ERROR_RADIUS;
        let starts = crate::config::load_eval_starts(&crate::config::default_eval_starts_path())?
            .into_iter()
            .map(|s| EpisodeStart {
                tip: s.tip,
                goal_error: s.goal_error.map(|e| e * scale),
            })
            .collect();
        Self::new(profile, task, starts)
    }

    pub fn task(&self) -> &TaskConfig {
        &self.task
    }

    pub fn profile(&self) -> &RobotProfile {
        &self.profile
    }

    pub fn physics(&self) -> &Physics {
        &self.physics
    }

    pub fn physics_mut(&mut self) -> &mut Physics {
        &mut self.physics
    }

    pub fn stats(&self) -> EpisodeStats {
        self.stats
    }

    pub fn hole_world(&self) -> Vector3<f64> {
        self.hole_world
    }

    /// Peg tip in the task frame (m).
    pub fn tip(&self) -> Vector3<f64> {
        self.physics.tip_position() - self.hole_world
    }

    /// Tared, filtered moment about the peg tip (N·m), task frame.
    pub fn torque(&self) -> Vector3<f64> {
        self.torque
    }

    /// Tared, filtered force the peg applies to its surroundings (N), task frame.
    pub fn force(&self) -> Vector3<f64> {
        self.force
    }

    /// The goal given to controller and policy this episode (task frame).
    pub fn given_goal(&self) -> Vector3<f64> {
        self.goal_given
    }

    /// Kinematically place the peg tip at `target` (task frame) with the held orientation;
    /// returns the remaining position error (m) and orientation error (rad).
    pub fn place_tip(&mut self, target: &Vector3<f64>) -> (f64, f64) {
        self.physics.reset_to(&self.ready_q);
        let world = target + self.hole_world;
        self.place(&world, PLACE_ITERATIONS);
        let e = self.pose_error(&world);
        (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
    }

    /// Iterate DLS IK on the arm's own state until the tip is at `target` (world) with the
    /// desired orientation. Moves the arm kinematically (no dynamics).
    fn place(&mut self, target: &Vector3<f64>, iterations: usize) -> f64 {
        let mut q = self.physics.joint_positions();
        let mut err = f64::INFINITY;
        for _ in 0..iterations {
            self.physics.set_joint_positions(&q);
            let e = self.pose_error(target);
            err = e.fixed_rows::<3>(0).norm() + 0.05 * e.fixed_rows::<3>(3).norm();
            if err < PLACE_TOLERANCE {
                break;
            }
            let dq = self.ik_step(&e, &q);
            for (v, d) in q.iter_mut().zip(dq.iter()) {
                *v += d.clamp(-0.2, 0.2);
            }
            clamp_to_limits(&mut q, self.physics.joint_range());
        }
        self.physics.set_joint_positions(&q);
        err
    }

    /// One damped-least-squares step on the current tip Jacobian (kinematics up to date).
    fn ik_step(&mut self, error: &Vector6<f64>, q: &[f64]) -> nalgebra::DVector<f64> {
        let jac = self.physics.tip_jacobian();
        dls_step(
            &jac,
            error,
            self.profile.ik_damping,
            q,
            &self.profile.home,
            self.profile.nullspace_gain,
        )
    }

    fn pose_error(&self, target_world: &Vector3<f64>) -> Vector6<f64> {
        let p = target_world - self.physics.tip_position();
        let r = orientation_error(&self.physics.peg_rotation(), &self.desired_rotation);
        Vector6::new(p.x, p.y, p.z, r.x, r.y, r.z)
    }

    /// From home to the ready posture above the hole along a path in cylindrical coordinates
    /// about the base axis, so the IK keeps its branch.
    fn move_home_to_ready(&mut self, home_tip: Vector3<f64>) -> Result<Vec<f64>> {
        let base = Vector3::from(self.profile.mount_pos);
        let ready = self.hole_world + Vector3::new(0.0, 0.0, READY_HEIGHT);
        let cyl = |p: &Vector3<f64>| {
            let d = p - base;
            (d.xy().norm(), d.y.atan2(d.x), d.z)
        };
        let (r0, mut a0, z0) = cyl(&home_tip);
        let (r1, a1, z1) = cyl(&ready);
        let home_rotation = self.physics.peg_rotation();
        let final_rotation = self.desired_rotation;
        let mut da = a1 - a0;
        if da > std::f64::consts::PI {
            a0 += std::f64::consts::TAU;
            da -= std::f64::consts::TAU;
        } else if da < -std::f64::consts::PI {
            a0 -= std::f64::consts::TAU;
            da += std::f64::consts::TAU;
        }
        const WAYPOINTS: usize = 60;
        for k in 1..=WAYPOINTS {
            let t = k as f64 / WAYPOINTS as f64;
            let (r, a, z) = (r0 + t * (r1 - r0), a0 + t * da, z0 + t * (z1 - z0));
            let p = base + Vector3::new(r * a.cos(), r * a.sin(), z);
            self.desired_rotation =
                Rotation3::from_axis_angle(&Vector3::z_axis(), t * da).into_inner() * home_rotation;
            self.place(&p, 20);
        }
        self.desired_rotation = final_rotation;
        let err = self.place(&ready, PLACE_ITERATIONS);
        if err > 1e-4 {
            return Err(Error::Simulation(format!(
                "{}: IK cannot reach the ready posture above the hole (error {:.1} mm)",
                self.profile.name,
                err * 1e3
            )));
        }
        Ok(self.physics.joint_positions())
    }

    /// Tick-averaged raw F/T (world) over `substeps` physics steps, plus contact checks.
    fn run_substeps(&mut self) -> (Vector3<f64>, Vector3<f64>, bool) {
        let n = self.physics.substeps();
        let mut f_sum = Vector3::zeros();
        let mut t_sum = Vector3::zeros();
        let mut robot_contact = false;
        let reflex = self.task.physics.reflex_force;
        let mut held = false;
        for _ in 0..n {
            self.physics.step();
            let (f, t) = self.physics.ft_world();
            if reflex > 0.0 && !held && (f - self.force_tare).norm() > reflex {
                // Faster than any per-tick command: the joints stop where they are.
                let q = self.physics.joint_positions();
                self.physics.set_targets(&q);
                held = true;
            }
            f_sum += f;
            t_sum += t;
            robot_contact |= self.physics.robot_in_contact();
        }
        (f_sum / n as f64, t_sum / n as f64, robot_contact)
    }

    /// Start an episode from `start` (task frame).
    pub fn reset_to_start(&mut self, start: &EpisodeStart) -> Result<Vec<f32>> {
        self.physics.reset_to(&self.ready_q);
        let target = self.hole_world + Vector3::from(start.tip);
        let err = self.place(&target, PLACE_ITERATIONS);
        if err > 1e-4 {
            return Err(Error::Simulation(format!(
                "{}: IK cannot place the peg tip at {:?} (error {:.2} mm)",
                self.profile.name,
                start.tip,
                err * 1e3
            )));
        }
        let q = self.physics.joint_positions();
        self.physics.set_targets(&q);
        self.physics.update_kinematics();
        // Settle in free space, then tare the sensor: the peg's weight reads zero.
        let (mut f, mut t) = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..SETTLE_TICKS {
            (f, t, _) = self.run_substeps();
        }
        self.force_tare = f;
        self.torque_tare = t;
        self.force = Vector3::zeros();
        self.torque = Vector3::zeros();
        // The same start always meets the same noise, in evaluation as in training, and the
        // training stream is never drawn from.
        self.sensor_rng = StdRng::seed_from_u64(start_seed(start));
        self.controller.reset();
        self.goal_given = task::given_goal(&self.task, start);
        self.last_action = [0.0; ACTION_SIZE];
        self.stats = EpisodeStats::default();
        self.done = false;
        self.physics.update_kinematics();
        Ok(self.observe())
    }

    fn measure(&mut self) -> Measurement {
        self.physics.update_kinematics();
        let jac = self.physics.tip_jacobian();
        Measurement {
            position: self.tip(),
            velocity: self.physics.tip_velocity(&jac),
            force: self.force,
        }
    }

    fn observe(&mut self) -> Vec<f32> {
        let m = self.measure();
        task::observation(
            &self.task.observation,
            &ObservationInput {
                goal: self.goal_given,
                position: m.position,
                velocity: m.velocity,
                force: m.force,
                torque: self.torque,
                last_action: &self.last_action,
                elapsed: self.stats.steps as f64 / self.task.reward.max_steps.max(1) as f64,
            },
        )
    }

    /// One control tick: controller → IK → servo targets → physics. Returns (|F| of the
    /// tick-averaged force, robot link in contact).
    fn control_tick(&mut self) -> (f64, bool) {
        let m = self.measure();
        let dt = self.task.physics.tick();
        let x_c = self.controller.command(&self.setpoint, &m, dt);
        let e = self.pose_error(&(x_c + self.hole_world));
        let q = self.physics.joint_positions();
        let dq = self.ik_step(&e, &q);
        let mut q_cmd: Vec<f64> = q.iter().zip(dq.iter()).map(|(a, b)| a + b).collect();
        clamp_to_limits(&mut q_cmd, self.physics.joint_range());
        self.physics.set_targets(&q_cmd);
        let (f, t, contact) = self.run_substeps();
        // The sensor gives the force the flange exerts on the peg; the force the peg applies
        // to its surroundings is the change of it since the tare: pressing down on a surface,
        // the flange pushes the peg down harder, so F_m,z < 0.
        let f_true = f - self.force_tare;
        let (f_noise, t_noise) = self.sensor_noise();
        let f_m = f_true + f_noise;
        // Moment about the peg tip rather than the flange: a flat peg resting on the rim only
        // on the side away from the hole reads a moment F_z × offset, pointing the way.
        let lever = self.physics.tip_position() - self.physics.ft_position();
        let t_m = (t - self.torque_tare + t_noise) - lever.cross(&f_m);
        let w = self.task.controller.force_filter;
        self.force = w * f_m + (1.0 - w) * self.force;
        self.torque = w * t_m + (1.0 - w) * self.torque;
        (f_true.norm(), contact)
    }

    /// One reading's sensor noise (force, torque); no draw for a perfect sensor.
    fn sensor_noise(&mut self) -> (Vector3<f64>, Vector3<f64>) {
        let [force, torque] = self.task.physics.ft_noise;
        if force == 0.0 && torque == 0.0 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let rng = &mut self.sensor_rng;
        let mut draw = |sd: f64| Vector3::from_fn(|_, _| sd * rng.sample::<f64, _>(StandardNormal));
        (draw(force), draw(torque))
    }
}

/// A seed from a start's coordinates (FNV-1a over their bits).
fn start_seed(start: &EpisodeStart) -> u64 {
    let bits = start
        .tip
        .iter()
        .chain(&start.goal_error)
        .map(|v| v.to_bits());
    bits.fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl Environment for PegInHoleEnv {
    fn observation_size(&self) -> usize {
        task::observation_size(&self.task.observation)
    }

    fn action_size(&self) -> usize {
        ACTION_SIZE
    }

    fn reset(&mut self, rng: &mut StdRng) -> Result<Vec<f32>> {
        if let Some(ranges) = &self.nominal.randomize {
            let cell = task::sample_cell(&self.nominal, ranges, rng);
            self.load_cell(cell)?;
            self.on_nominal = false;
        }
        let start = task::sample_start(&self.task.start, rng);
        self.reset_to_start(&start)
    }

    fn eval_starts(&self) -> usize {
        self.eval_starts.len()
    }

    fn reset_eval(&mut self, index: usize) -> Result<Vec<f32>> {
        let start = *self.eval_starts.get(index).ok_or_else(|| {
            Error::Invalid(format!(
                "evaluation start {index} of {}",
                self.eval_starts.len()
            ))
        })?;
        if !self.on_nominal {
            self.load_cell(self.nominal.clone())?;
            self.on_nominal = true;
        }
        self.reset_to_start(&start)
    }

    fn step(&mut self, action: &[f32]) -> Step {
        assert!(!self.done, "step() after the episode ended; call reset()");
        if action.len() != ACTION_SIZE || action.iter().any(|a| !a.is_finite()) {
            // A diverged policy: end the episode as an unstable failure, do not simulate.
            self.done = true;
            self.stats.steps += 1;
            return Step {
                observation: vec![0.0; self.observation_size()],
                reward: self.task.reward.collision_penalty as f32,
                terminated: true,
                truncated: false,
                outcome: Some(Outcome::Unstable),
                peak_force: 0.0,
                force_cost: 0.0,
            };
        }
        let m = self.measure();
        let tip_before = m.position;
        self.setpoint = self.action_map.setpoint(action, &m.position);
        let mut peak: f64 = 0.0;
        let mut contact = false;
        for _ in 0..self.task.physics.ticks_per_step {
            let (f, c) = self.control_tick();
            peak = peak.max(f);
            contact |= c;
            // A protective stop, as a real arm's force limit: the tick that ends the episode
            // is the last one simulated, so the arm does not press on for the rest of the step.
            if self.physics.unstable() || task::collides(&self.task.reward, c, f) {
                break;
            }
        }
        for (dst, &a) in self.last_action.iter_mut().zip(action) {
            *dst = a.clamp(-1.0, 1.0);
        }
        self.stats.steps += 1;
        let episode_peak_before = self.stats.peak_force;
        self.stats.peak_force = self.stats.peak_force.max(peak);
        let unstable = self.physics.unstable();
        let observation = if unstable {
            vec![0.0; self.observation_size()]
        } else {
            self.observe()
        };
        let tip = self.tip();
        let force_error = Vector3::new(0.0, 0.0, self.task.controller.force_goal) - self.force;
        let outcome = task::outcome(
            &self.task,
            &task::StepEvents {
                unstable,
                contact,
                peak_force: peak,
                steps: self.stats.steps,
            },
            &tip,
        );
        let motion = task::StepMotion {
            tip_before,
            tip,
            force_error,
            episode_peak_before,
            episode_peak_after: self.stats.peak_force,
        };
        let reward = task::step_reward(&self.task, &motion, outcome);
        self.done = outcome.is_some();
        // With the time observed, the time limit is a state of the task like any other end.
        let timeout = outcome == Some(Outcome::Timeout);
        let timed = self.task.observation.time;
        Step {
            observation,
            reward: reward.total as f32,
            terminated: matches!(
                outcome,
                Some(Outcome::Success | Outcome::Collision | Outcome::Unstable)
            ) || (timeout && timed),
            truncated: timeout && !timed,
            outcome,
            peak_force: peak as f32,
            force_cost: reward.force_cost as f32,
        }
    }
}
