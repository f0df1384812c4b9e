//! The MuJoCo side of the task: loads the composed MJCF, resolves ids once, steps the
//! physics and exposes named readouts (peg tip, flange orientation, F/T sensor, Jacobian,
//! contacts). With `render.rs` (the offscreen pictures, which reads this file's model and
//! data), the only file that talks to mujoco-rs.

use std::ffi::CStr;

use mujoco_rs::mujoco_c::mj_versionString;
use mujoco_rs::prelude::*;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::config::{RobotProfile, TaskConfig};
use crate::error::{Error, Result};
use crate::sim::scene;

/// The MuJoCo version the bindings are built for.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// Checks the linked libmujoco before any model is loaded (the bindings panic on a mismatch).
pub fn check_mujoco_version() -> Result<()> {
    // SAFETY: plain C getters with no arguments.
    let text = unsafe { CStr::from_ptr(mj_versionString()) };
    if text.to_string_lossy() != MUJOCO_VERSION {
        return Err(Error::Simulation(format!(
            "linked libmujoco is {} but pegrl needs 3.17.0; run `make setup`",
            text.to_string_lossy()
        )));
    }
    Ok(())
}

/// One arm in the task scene.
pub struct Physics {
    data: MjData<Box<MjModel>>,
    /// qpos / qvel addresses of the arm joints, and the actuator ids, in profile order.
    qpos_adr: Vec<usize>,
    dof_adr: Vec<usize>,
    actuator_ids: Vec<usize>,
    joint_range: Vec<[f64; 2]>,
    tip_site: usize,
    ft_site: usize,
    force_adr: usize,
    torque_adr: usize,
    /// Body of the peg's geoms (cylinder and rounded edge).
    peg_body: usize,
    geom_body: Vec<usize>,
    substeps: usize,
    jacp: Vec<f64>,
    jacr: Vec<f64>,
}

fn id(
    model: &MjModel,
    kind: MjtObjBase,
    name: &str,
    what: &str,
    path: &std::path::Path,
) -> Result<usize> {
    model.name_to_id(kind, name).ok_or_else(|| Error::Model {
        path: path.to_path_buf(),
        message: format!("no {what} named '{name}'"),
    })
}

/// Actuator ids of the profile, in profile order.
fn actuator_ids(
    model: &MjModel,
    profile: &RobotProfile,
    path: &std::path::Path,
) -> Result<Vec<usize>> {
    profile
        .actuators
        .iter()
        .map(|a| id(model, MjtObjBase::mjOBJ_ACTUATOR, a, "actuator", path))
        .collect()
}

/// Scale each arm servo's stiffness (gain and position bias, kp) and damping (velocity bias, kv):
/// the arm's response to a command, for randomized training and the robustness variants.
fn scale_servos(model: &mut MjModel, actuators: &[usize], physics: &crate::config::PhysicsConfig) {
    let (kp, kv) = (physics.servo_stiffness, physics.servo_damping);
    if kp == 1.0 && kv == 1.0 {
        return;
    }
    const NGAIN: usize = mujoco_rs::mujoco_c::mjNGAIN as usize;
    const NBIAS: usize = mujoco_rs::mujoco_c::mjNBIAS as usize;
    // SAFETY: the model is owned here and not yet shared with any data; the ids are valid
    // actuator ids and the arrays hold nactuator × mjNGAIN / mjNBIAS values.
    unsafe {
        let m = model.ffi_mut();
        for &a in actuators {
            *m.actuator_gainprm.add(a * NGAIN) *= kp;
            *m.actuator_biasprm.add(a * NBIAS + 1) *= kp;
            *m.actuator_biasprm.add(a * NBIAS + 2) *= kv;
        }
    }
}

/// The arm of `profile` in the scene of `task`, compiled by MuJoCo.
fn load_scene(profile: &RobotProfile, task: &TaskConfig) -> Result<Box<MjModel>> {
    let path = &profile.model;
    let robot_xml = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.clone(),
        source,
    })?;
    let xml = scene::compose(&robot_xml, profile, task)?;
    // All of MuJoCo's message on one line (its element and line number come last); the
    // scene is composed from the arm's MJCF and the task, so both are named.
    let model = MjModel::from_xml_string(&xml).map_err(|e| Error::Model {
        path: path.clone(),
        message: format!(
            "with the task's scene: {}",
            e.to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
        ),
    })?;
    Ok(Box::new(model))
}

/// Per profile joint: its qpos address, its dof address and its range.
type JointAddresses = (Vec<usize>, Vec<usize>, Vec<[f64; 2]>);

fn joint_addresses(
    model: &MjModel,
    profile: &RobotProfile,
    path: &std::path::Path,
) -> Result<JointAddresses> {
    let mut qpos_adr = Vec::new();
    let mut dof_adr = Vec::new();
    let mut joint_range = Vec::new();
    for name in &profile.joints {
        let j = id(model, MjtObjBase::mjOBJ_JOINT, name, "joint", path)?;
        qpos_adr.push(model.jnt_qposadr()[j] as usize);
        dof_adr.push(model.jnt_dofadr()[j] as usize);
        joint_range.push(model.jnt_range()[j]);
    }
    Ok((qpos_adr, dof_adr, joint_range))
}

impl Physics {
    /// Load the arm of `profile` into the scene of `task`.
    pub fn new(profile: &RobotProfile, task: &TaskConfig) -> Result<Self> {
        check_mujoco_version()?;
        crate::sim::mjlog::install();
        let path = &profile.model;
        let mut model = load_scene(profile, task)?;
        let actuator_ids = actuator_ids(&model, profile, path)?;
        scale_servos(&mut model, &actuator_ids, &task.physics);
        let (qpos_adr, dof_adr, joint_range) = joint_addresses(&model, profile, path)?;
        let tip_site = id(
            &model,
            MjtObjBase::mjOBJ_SITE,
            scene::PEG_TIP_SITE,
            "site",
            path,
        )?;
        let ft_site = id(&model, MjtObjBase::mjOBJ_SITE, scene::FT_SITE, "site", path)?;
        let force = id(
            &model,
            MjtObjBase::mjOBJ_SENSOR,
            scene::FT_FORCE_SENSOR,
            "sensor",
            path,
        )?;
        let torque = id(
            &model,
            MjtObjBase::mjOBJ_SENSOR,
            scene::FT_TORQUE_SENSOR,
            "sensor",
            path,
        )?;
        let force_adr = model.sensor_adr()[force] as usize;
        let torque_adr = model.sensor_adr()[torque] as usize;
        let peg_body = id(
            &model,
            MjtObjBase::mjOBJ_BODY,
            scene::PEG_BODY,
            "body",
            path,
        )?;
        let geom_body: Vec<usize> = model.geom_bodyid().iter().map(|&b| b as usize).collect();
        let nv = model.ffi().nv as usize;
        if model.ffi().nv as usize != profile.joints.len() {
            return Err(Error::Model {
                path: path.clone(),
                message: format!(
                    "model has {} degrees of freedom but the profile lists {} joints",
                    nv,
                    profile.joints.len()
                ),
            });
        }
        let data = MjData::new(model);
        Ok(Self {
            data,
            qpos_adr,
            dof_adr,
            actuator_ids,
            joint_range,
            tip_site,
            ft_site,
            force_adr,
            torque_adr,
            peg_body,
            geom_body,
            substeps: task.physics.substeps,
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
        })
    }

    /// The MuJoCo data (its model inside), for the offscreen renderer only.
    pub(super) fn mj_data_mut(&mut self) -> &mut MjData<Box<MjModel>> {
        &mut self.data
    }

    pub fn dof(&self) -> usize {
        self.qpos_adr.len()
    }

    pub fn joint_range(&self) -> &[[f64; 2]] {
        &self.joint_range
    }

    pub fn timestep(&self) -> f64 {
        self.data.model().opt().timestep
    }

    /// Physics steps per control tick.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Reset to the model's default state, then place the arm at `q` at rest with the servos
    /// holding it there.
    pub fn reset_to(&mut self, q: &[f64]) {
        self.data.reset();
        self.set_joint_positions(q);
        self.set_targets(q);
        self.data.forward();
    }

    /// Overwrite the arm's joint angles (velocities zero) and recompute kinematics.
    pub fn set_joint_positions(&mut self, q: &[f64]) {
        for (&a, &v) in self.qpos_adr.iter().zip(q) {
            self.data.qpos_mut()[a] = v;
        }
        for &a in &self.dof_adr {
            self.data.qvel_mut()[a] = 0.0;
        }
        self.update_kinematics();
    }

    /// Servo targets (rad).
    pub fn set_targets(&mut self, q: &[f64]) {
        for (&a, &v) in self.actuator_ids.iter().zip(q) {
            self.data.ctrl_mut()[a] = v;
        }
    }

    pub fn joint_positions(&self) -> Vec<f64> {
        self.qpos_adr.iter().map(|&a| self.data.qpos()[a]).collect()
    }

    pub fn joint_velocities(&self) -> Vec<f64> {
        self.dof_adr.iter().map(|&a| self.data.qvel()[a]).collect()
    }

    /// Recompute positions and the quantities Jacobians need (mj_kinematics + mj_comPos).
    pub fn update_kinematics(&mut self) {
        self.data.kinematics();
        self.data.com_pos();
    }

    /// Simulated time since the last reset (s).
    pub fn time(&self) -> f64 {
        self.data.ffi().time
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.data.step();
    }

    /// `n` bare physics steps with the current controls (benchmark reference).
    pub fn bare_steps(&mut self, n: usize) {
        for _ in 0..n {
            self.data.step();
        }
    }

    /// Peg tip position in the world (m).
    pub fn tip_position(&self) -> Vector3<f64> {
        Vector3::from(self.data.site_xpos()[self.tip_site])
    }

    /// F/T sensor site (flange) position in the world (m).
    pub fn ft_position(&self) -> Vector3<f64> {
        Vector3::from(self.data.site_xpos()[self.ft_site])
    }

    /// Peg (flange) orientation in the world; its z axis is the peg axis, pointing to the tip.
    pub fn peg_rotation(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.data.site_xmat()[self.ft_site])
    }

    /// The 6×n Jacobian of the peg tip (rows: linear xyz, then angular xyz; columns: arm
    /// joints in profile order). Needs `update_kinematics` after the last state change.
    pub fn tip_jacobian(&mut self) -> DMatrix<f64> {
        let nv = self.jacp.len() / 3;
        // SAFETY: buffers are 3×nv; the model and data pointers are valid for this call.
        unsafe {
            mujoco_rs::mujoco_c::mj_jacSite(
                self.data.model().ffi(),
                self.data.ffi(),
                self.jacp.as_mut_ptr(),
                self.jacr.as_mut_ptr(),
                self.tip_site as i32,
            );
        }
        let n = self.dof();
        DMatrix::from_fn(6, n, |r, c| {
            let col = self.dof_adr[c];
            if r < 3 {
                self.jacp[r * nv + col]
            } else {
                self.jacr[(r - 3) * nv + col]
            }
        })
    }

    /// Peg tip linear velocity in the world (m/s), from the Jacobian and joint velocities.
    pub fn tip_velocity(&self, jacobian: &DMatrix<f64>) -> Vector3<f64> {
        let qd = DVector::from_vec(self.joint_velocities());
        let v = jacobian.rows(0, 3) * qd;
        Vector3::new(v[0], v[1], v[2])
    }

    /// Raw F/T sensor reading rotated into the world frame: (force N, torque N·m) that the
    /// flange exerts on the peg, including the peg's weight.
    pub fn ft_world(&self) -> (Vector3<f64>, Vector3<f64>) {
        let s = self.data.sensordata();
        let f = Vector3::new(
            s[self.force_adr],
            s[self.force_adr + 1],
            s[self.force_adr + 2],
        );
        let t = Vector3::new(
            s[self.torque_adr],
            s[self.torque_adr + 1],
            s[self.torque_adr + 2],
        );
        let r = self.peg_rotation();
        (r * f, r * t)
    }

    /// The full integration state (positions, velocities, controls, warm start, time).
    pub fn save_state(&self) -> Box<[f64]> {
        self.data.state(MjtState::mjSTATE_INTEGRATION as u32)
    }

    /// Restore a state from [`Physics::save_state`] and recompute derived quantities.
    pub fn restore_state(&mut self, state: &[f64]) -> Result<()> {
        self.data
            .set_state(state, MjtState::mjSTATE_INTEGRATION as u32)
            .map_err(|e| Error::Simulation(format!("restore state: {e}")))?;
        self.data.forward();
        Ok(())
    }

    /// Whether any contact involves something other than the peg: a robot link touching the
    /// scene (scene geoms never collide with each other, robot geoms never with the robot).
    pub fn robot_in_contact(&self) -> bool {
        self.data.contact().iter().any(|c| {
            self.geom_body[c.geom1 as usize] != self.peg_body
                && self.geom_body[c.geom2 as usize] != self.peg_body
        })
    }

    /// Contact points (world) and the normal force of each (N), for diagnostics.
    pub fn contact_points(&self) -> Vec<([f64; 3], f64)> {
        (0..self.data.contact().len())
            .map(|i| (self.data.contact()[i].pos, self.data.contact_force(i)[0]))
            .collect()
    }

    /// Number of contacts.
    pub fn contacts(&self) -> usize {
        self.data.contact().len()
    }

    /// MuJoCo raised a warning (bad accelerations, solver trouble) or the state is not finite.
    pub fn unstable(&self) -> bool {
        let warned = self.data.ffi().warning.iter().any(|w| w.number > 0);
        warned
            || self
                .data
                .qpos()
                .iter()
                .chain(self.data.qvel())
                .any(|v| !v.is_finite())
    }
}
