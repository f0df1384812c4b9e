//! Configuration files: robot profiles and the task, parsed from TOML then validated once.
//!
//! Downstream code (scene, physics, controller, environment) never re-checks these values.
//! Every length is in metres, force in newtons, time in seconds, angle in radians.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Root of the project's data (models/, configs/, checkpoints/): the current directory if it
/// has a `configs/` folder, else the first folder above the executable that has one (a
/// binary in `target/release/` or copied into a tree), else `PEGRL_ROOT`.
pub fn find_project_root() -> Result<PathBuf> {
    let has_configs = |dir: &Path| dir.join("configs").is_dir();
    let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
    if has_configs(&cwd) {
        return Ok(cwd);
    }
    let exe = std::env::current_exe().ok();
    if let Some(dir) = exe
        .as_deref()
        .and_then(|exe| exe.ancestors().skip(1).find(|dir| has_configs(dir)))
    {
        return Ok(dir.to_path_buf());
    }
    let env_root = std::env::var_os("PEGRL_ROOT").map(PathBuf::from);
    if let Some(root) = env_root.as_ref().filter(|root| has_configs(root)) {
        return Ok(root.clone());
    }
    Err(Error::NoProjectRoot(format!(
        "not in the current directory {}, nor above the executable {}, nor in PEGRL_ROOT ({})",
        cwd.display(),
        exe.as_deref()
            .map_or("(unknown)".into(), |e| e.display().to_string()),
        env_root.map_or("not set".into(), |r| r.display().to_string())
    )))
}

/// [`find_project_root`], or the current directory when there is none (every file then
/// read from it names its path when missing; the binary checks the root first).
pub fn project_root() -> PathBuf {
    find_project_root()
        .unwrap_or_else(|_| std::env::current_dir().unwrap_or_else(|_| PathBuf::from(".")))
}

/// A config file's text. A folder or FIFO is refused before it is opened (reading a FIFO
/// would wait forever for a writer).
pub fn read(path: &Path) -> Result<String> {
    let bytes = crate::durable::read_regular(path)?;
    String::from_utf8(bytes).map_err(|e| Error::Config {
        path: path.to_path_buf(),
        message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })
}

pub(crate) fn parse<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    parse_str(&read(path)?, path)
}

/// TOML text to `T`, refusing unknown keys (every config struct denies them), missing keys
/// without a documented default, and any NaN or infinity, each named by its key.
pub(crate) fn parse_str<T: for<'de> Deserialize<'de>>(text: &str, path: &Path) -> Result<T> {
    let config_err = |message: String| Error::Config {
        path: path.to_path_buf(),
        message,
    };
    let table: toml::Table =
        toml::from_str(text).map_err(|e| config_err(toml_message(text, &e)))?;
    check_finite(&table).map_err(config_err)?;
    // From the text again, not the table: errors then carry the line they come from.
    toml::from_str(text).map_err(|e| config_err(toml_message(text, &e)))
}

/// A TOML error on one line, with the line it points at (`invalid floating-point number
/// (line 3: ``actor_lr = 1e400``)`), so the bad key is named even where the parser's message
/// does not name it.
pub fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    let Some(span) = e.span() else {
        return message;
    };
    let line_no = text
        .get(..span.start)
        .map_or(0, |t| t.matches('\n').count())
        + 1;
    let line = text.lines().nth(line_no - 1).unwrap_or("").trim();
    format!("{message} (line {line_no}: `{line}`)")
}

/// A number for a message: plain when short (`0.03`), in exponent form when not (`1e300`).
pub fn show(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 12 {
        plain
    } else {
        format!("{v:e}")
    }
}

/// The first float of `table` (at any depth) that is NaN or infinite, as an error naming its
/// key (`reward.success_bonus = inf is not a finite number`). Serde would pass them through,
/// and one such number silently turns rewards or the physics into garbage.
pub fn check_finite(table: &toml::Table) -> std::result::Result<(), String> {
    fn walk(value: &toml::Value, key: &str) -> std::result::Result<(), String> {
        match value {
            toml::Value::Float(f) if !f.is_finite() => {
                Err(format!("{key} = {f} is not a finite number"))
            }
            toml::Value::Array(items) => items
                .iter()
                .enumerate()
                .try_for_each(|(i, v)| walk(v, &format!("{key}[{i}]"))),
            toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| walk(v, &join(key, k))),
            _ => Ok(()),
        }
    }
    fn join(prefix: &str, key: &str) -> String {
        if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        }
    }
    table.iter().try_for_each(|(k, v)| walk(v, k))
}

fn check(ok: bool, path: &Path, message: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::Config {
            path: path.to_path_buf(),
            message: message(),
        })
    }
}

/// One row of a DH table (lengths in metres, angles in radians).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
pub struct DhRow {
    pub a: f64,
    pub d: f64,
    pub alpha: f64,
}

/// Which DH convention a table uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DhConvention {
    /// T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (UR's published table).
    Standard,
    /// T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i), Craig's (Franka's published table);
    /// row i holds (a_{i-1}, d_i, alpha_{i-1}).
    Modified,
}

/// A serial arm's DH table plus a fixed flange transform after the last joint (its forward
/// kinematics: `sim::kinematics`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct DhTable {
    pub convention: DhConvention,
    pub rows: Vec<DhRow>,
    /// Extra translation along the last frame's z to the flange (Franka's d_F = 0.107 m).
    #[serde(default)]
    pub flange_d: f64,
}

/// An arm: its MJCF, names, home posture and mounting (`configs/robots/<name>.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    pub name: String,
    /// MJCF file of the arm alone, relative to the profile file (absolute after loading).
    pub model: PathBuf,
    pub joints: Vec<String>,
    pub actuators: Vec<String>,
    /// Site at the origin of the flange body; the peg and its F/T sensor hang from it.
    pub flange_site: String,
    /// Home joint angles (rad).
    pub home: Vec<f64>,
    /// Robot base position in the world (m).
    pub mount_pos: [f64; 3],
    /// Robot base yaw about the world z axis (rad).
    pub mount_yaw: f64,
    /// Damping of the damped-least-squares IK (m).
    pub ik_damping: f64,
    /// Null-space pull toward home per control tick (dimensionless, 0 = off).
    pub nullspace_gain: f64,
    /// The official DH table (kinematics test).
    pub dh: DhTable,
}

impl RobotProfile {
    /// The profile file of a robot by name, e.g. `ur5e` → `configs/robots/ur5e.toml`.
    pub fn path_for(name: &str) -> PathBuf {
        project_root()
            .join("configs/robots")
            .join(format!("{name}.toml"))
    }

    /// Names of the robots that have a profile.
    pub fn available() -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(project_root().join("configs/robots"))
            .map(|dir| {
                dir.filter_map(|e| e.ok())
                    .filter_map(|e| {
                        let p = e.path();
                        (p.extension()? == "toml")
                            .then(|| p.file_stem()?.to_str().map(String::from))?
                    })
                    .collect()
            })
            .unwrap_or_default();
        names.sort();
        names
    }

    /// Load a robot by name; an unknown name lists the known ones.
    pub fn by_name(name: &str) -> Result<Self> {
        let path = Self::path_for(name);
        if !path.is_file() {
            return Err(Error::Invalid(format!(
                "unknown robot '{name}' (known: {})",
                Self::available().join(", ")
            )));
        }
        Self::load(&path)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let mut profile: RobotProfile = parse(path)?;
        if profile.model.is_relative() {
            let dir = path.parent().unwrap_or(Path::new("."));
            profile.model = dir.join(&profile.model);
        }
        profile.validate(path)?;
        Ok(profile)
    }

    fn validate(&self, path: &Path) -> Result<()> {
        let n = self.joints.len();
        check(n > 0, path, || "joints must not be empty".into())?;
        for (what, names) in [("joints", &self.joints), ("actuators", &self.actuators)] {
            let dup = names
                .iter()
                .enumerate()
                .find(|(i, x)| names[..*i].contains(x));
            check(dup.is_none(), path, || {
                format!("{what} lists '{}' twice", dup.map_or("", |d| d.1))
            })?;
        }
        check(self.actuators.len() == n, path, || {
            format!("{} actuators for {n} joints", self.actuators.len())
        })?;
        check(self.home.len() == n, path, || {
            format!("home has {} angles for {n} joints", self.home.len())
        })?;
        check(self.dh.rows.len() == n, path, || {
            format!("DH table has {} rows for {n} joints", self.dh.rows.len())
        })?;
        check(self.ik_damping > 0.0 && self.ik_damping < 1.0, path, || {
            format!("ik_damping {} must be in (0, 1)", self.ik_damping)
        })?;
        check((0.0..=1.0).contains(&self.nullspace_gain), path, || {
            format!("nullspace_gain {} must be in [0, 1]", self.nullspace_gain)
        })?;
        check(self.model.is_file(), path, || {
            format!("model file {} not found", self.model.display())
        })?;
        Ok(())
    }
}

/// The peg: a rigid cylinder hanging from the flange, axis along the flange z (down).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PegConfig {
    /// Diameter (m).
    pub diameter: f64,
    /// Length from flange to tip (m).
    pub length: f64,
    /// Mass (kg).
    pub mass: f64,
}

/// The hole: a polygon of convex boxes in a fixed block.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HoleConfig {
    /// Diametral clearance between peg and hole (m).
    pub clearance: f64,
    /// Depth (m).
    pub depth: f64,
    /// Number of wall boxes around the hole (sides of the polygon).
    pub sides: usize,
    /// Radial thickness of the wall around the hole (m).
    pub wall: f64,
    /// Top centre of the hole in the robot base frame (m); the task frame's origin.
    pub position: [f64; 3],
}

/// Simulation rates and contact parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Control ticks per second (Hz).
    pub control_hz: f64,
    /// Physics steps per control tick (timestep = 1 / (control_hz · substeps)).
    pub substeps: usize,
    /// Control ticks per learning step (60 Hz / 3 = 20 Hz learning).
    pub ticks_per_step: usize,
    /// Sliding friction coefficient of peg and hole.
    pub friction: f64,
    /// Ratio of frictional to normal constraint impedance (elliptic cones).
    pub impratio: f64,
    /// Contact solref (time constant s, damping ratio).
    pub solref: [f64; 2],
    /// Contact solimp (dmin, dmax, width m).
    pub solimp: [f64; 3],
    /// Scale of every joint servo's stiffness kp (1 = the arm's own MJCF). With
    /// `servo_damping` it sets how fast the arm follows a command and how stiff it is in contact.
    pub servo_stiffness: f64,
    /// Scale of every joint servo's damping kv (1 = the arm's own MJCF).
    pub servo_damping: f64,
    /// The arm's servo-rate reflex (N; 0 = off): at the first physics step of a control tick
    /// whose contact force exceeds it, the joint targets hold the joints where they are for the
    /// rest of the tick, as a real arm's collision reflex acts between two commands.
    #[serde(default)]
    pub reflex_force: f64,
    /// Standard deviation of the F/T sensor's noise on every control tick's reading:
    /// [force N, torque N·m], Gaussian per axis ([0, 0] = a perfect sensor; absent in the
    /// shipped tasks). It reaches what the controller and the policy read, not the contact
    /// force that ends, scores or reflexes an episode.
    #[serde(default)]
    pub ft_noise: [f64; 2],
}

impl PhysicsConfig {
    pub fn timestep(&self) -> f64 {
        1.0 / (self.control_hz * self.substeps as f64)
    }
    pub fn tick(&self) -> f64 {
        1.0 / self.control_hz
    }
}

/// The hybrid motion/force controller's action mapping (paper eq. 1–2).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Largest displacement of x̂_a from x_m per learning step, per task axis (m).
    pub delta: [f64; 3],
    /// Range of the motion gain Kp_x (dimensionless: m of command per m of error).
    pub kp_x: [f64; 2],
    /// Range of the force gain Kp_f (m of command per N of force error).
    pub kp_f: [f64; 2],
    /// Anti-windup bound on |∫F_e dt| (N·s).
    pub integral_limit: f64,
    /// Weight of the newest sample in the force filter, per control tick (0, 1].
    pub force_filter: f64,
    /// Force goal F_g along the task z axis (N); 0 = no net push.
    pub force_goal: f64,
}

/// Reward terms (paper eq. 3–4) and episode limits.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    /// Weight of the distance to the goal point (1/m).
    pub alpha_position: f64,
    /// Weight of the force error (1/N).
    pub alpha_force: f64,
    pub success_bonus: f64,
    pub collision_penalty: f64,
    pub timeout_penalty: f64,
    /// Learning steps per episode before truncation.
    pub max_steps: usize,
    /// |F_m| above this is a collision (N).
    pub force_limit: f64,
    /// Success: peg tip at least this far below the hole's top face (m).
    pub success_depth: f64,
    /// Depth of the goal point x_g below the hole's top face (m): the point the dense term
    /// and the shaping pull toward, and that the policy sees (plus the hole-position error).
    pub goal_depth: f64,
    /// Weight β of the potential-based shaping term on the lateral error to the true hole
    /// (1/m): γ·Φ(s′) − Φ(s) with Φ = −β‖x_m,xy‖ and Φ = 0 at terminal states (Ng, Harada &
    /// Russell 1999: it does not change the optimal policy). 0 = off.
    pub lateral_shaping: f64,
    /// Weight of the same potential on the height above the success depth (1/m):
    /// Φ = −β_xy‖x_m,xy‖ − β_z |z_m + success_depth|.
    pub vertical_shaping: f64,
    /// γ of the shaping term; must equal the learner's discount.
    pub shaping_gamma: f64,
    /// Contact force an episode may reach without cost (N); above it every newton of the
    /// episode's peak force (up to `force_limit`) costs `alpha_force_excess`, charged at the
    /// step the peak rises. Gentle contact: the limit is what a careful search needs.
    pub force_soft_limit: f64,
    /// Cost per newton of the episode's peak force above `force_soft_limit` (1/N); 0 = off.
    /// α·(force_limit − force_soft_limit) must stay below success_bonus − collision_penalty.
    pub alpha_force_excess: f64,
    /// Cost of every learning step (a price of time): with it, waiting in place until the time
    /// limit is worth about −step_cost / (1 − γ) to the bootstrapped critic instead of nearly
    /// nothing. Optional, 0 = off (the paper's reward). With the collision penalty at −5 it
    /// makes a link contact (no force cost) pay more than a wait once more than
    /// |penalty| / step_cost steps are left.
    #[serde(default)]
    pub step_cost: f64,
}

/// Episode starts.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartConfig {
    /// Range of the peg tip's start height above the hole's top face (m).
    pub height: [f64; 2],
    /// Largest start offset from the hole axis, per horizontal axis (m).
    pub off_axis: f64,
    /// Radius of the disk the hole-position error is drawn from (m).
    pub goal_error_radius: f64,
}

/// Scales that bring observations to about unit range.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObservationConfig {
    /// Coarse position-error scale (m).
    pub position: f64,
    /// Fine position-error scale (m), squashed by tanh.
    pub position_fine: f64,
    /// Velocity scale (m/s).
    pub velocity: f64,
    /// Force scale (N).
    pub force: f64,
    /// Torque scale (N·m).
    pub torque: f64,
    /// Also observe the fraction of the time limit elapsed (one more input), and end an
    /// episode at its time limit as a terminal state rather than a truncation: with the time
    /// in the state, the limit is part of the task (Pardo et al. 2018, "Time limits in
    /// reinforcement learning"), and a wait can no longer be its own critic target.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub time: bool,
}

/// Upper bounds of the task's sizes (checked at load; documented in the README).
pub const MAX_HOLE_SIDES: usize = 256;
pub const MAX_SUBSTEPS: usize = 1_000;
pub const MAX_TICKS_PER_STEP: usize = 100;
pub const MAX_EPISODE_STEPS: usize = 100_000;
/// Largest length of the task: peg, hole, start ranges, step size (m).
pub const MAX_LENGTH: f64 = 1.0;
pub const MAX_CONTROL_HZ: f64 = 10_000.0;
/// Largest collision reflex threshold a randomization may draw (N).
pub const MAX_REFLEX_FORCE: f64 = 1_000.0;

/// Domain randomization: the cell each training episode is drawn from (`[randomize]`).
/// Evaluation never draws from it; it always runs on the nominal cell (or on a variant that
/// `pegrl robustness` names).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RandomizeConfig {
    /// Sliding friction of peg and hole, uniform in [lo, hi].
    pub friction: [f64; 2],
    /// Hole moved from `hole.position` by an offset uniform in ±this per axis (m; x, y, z).
    pub hole_offset: [f64; 3],
    /// Diametral clearance, uniform in [lo, hi] (m).
    pub clearance: [f64; 2],
    /// Radius of the hole-position-error disk, uniform in [lo, hi] (m).
    pub goal_error_radius: [f64; 2],
    /// Servo stiffness scale kp (`physics.servo_stiffness`), log-uniform in [lo, hi].
    pub servo_stiffness: [f64; 2],
    /// Servo time-constant scale kv/kp, log-uniform in [lo, hi]; the damping scale
    /// (`physics.servo_damping`) is stiffness × this. The Panda follows a command about twice
    /// as fast as the UR5e (kv/kp 0.1 s against 0.2 s) and is 2.25× stiffer in contact.
    pub servo_time_constant: [f64; 2],
    /// F/T sensor noise (`physics.ft_noise`) from `[lo, hi]`, each `[force N, torque N·m]`:
    /// one uniform draw places both between lo and hi. Absent: the nominal sensor, and no
    /// draw, so a task without it trains as before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ft_noise: Option<[[f64; 2]; 2]>,
    /// Collision reflex threshold (`physics.reflex_force`, N), uniform in [lo, hi]: a policy
    /// cannot count on where the arm stops it. Absent: the nominal reflex, and no draw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reflex_force: Option<[f64; 2]>,
}

/// The whole task (`configs/task.toml`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    pub peg: PegConfig,
    pub hole: HoleConfig,
    pub physics: PhysicsConfig,
    pub controller: ControllerConfig,
    pub reward: RewardConfig,
    pub start: StartConfig,
    pub observation: ObservationConfig,
    /// Absent: every training episode runs on the nominal cell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub randomize: Option<RandomizeConfig>,
}

impl TaskConfig {
    pub fn default_path() -> PathBuf {
        project_root().join("configs/task.toml")
    }

    pub fn load(path: &Path) -> Result<Self> {
        let cfg: TaskConfig = parse(path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    pub fn from_toml_str(text: &str) -> Result<Self> {
        let path = Path::new("<string>");
        let cfg: TaskConfig = parse_str(text, path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    pub fn validate(&self, path: &Path) -> Result<()> {
        self.validate_bounds(path)?;
        self.validate_cell(path)?;
        self.validate_physics(path)?;
        self.validate_reward(path)?;
        self.validate_start(path)?;
        if let Some(r) = &self.randomize {
            r.validate(path, self.peg.diameter)?;
        }
        Ok(())
    }

    /// Peg and hole sizes.
    fn validate_cell(&self, path: &Path) -> Result<()> {
        let pos = |v: f64, name: &str| {
            check(v.is_finite() && v > 0.0, path, || {
                format!("{name} = {v} must be positive")
            })
        };
        pos(self.peg.diameter, "peg.diameter")?;
        pos(self.peg.length, "peg.length")?;
        pos(self.peg.mass, "peg.mass")?;
        pos(self.hole.clearance, "hole.clearance")?;
        pos(self.hole.depth, "hole.depth")?;
        pos(self.hole.wall, "hole.wall")?;
        check(self.hole.sides >= 8, path, || {
            format!("hole.sides = {} must be at least 8", self.hole.sides)
        })?;
        check(
            self.hole.position.iter().all(|v| v.is_finite()),
            path,
            || "hole.position must be finite".into(),
        )?;
        Ok(())
    }

    /// Rates, contact and servo parameters, and the controller's ranges.
    fn validate_physics(&self, path: &Path) -> Result<()> {
        let pos = |v: f64, name: &str| {
            check(v.is_finite() && v > 0.0, path, || {
                format!("{name} = {v} must be positive")
            })
        };
        pos(self.physics.control_hz, "physics.control_hz")?;
        check(self.physics.substeps >= 1, path, || {
            "physics.substeps must be ≥ 1".into()
        })?;
        check(self.physics.ticks_per_step >= 1, path, || {
            "physics.ticks_per_step must be ≥ 1".into()
        })?;
        check(self.physics.friction >= 0.0, path, || {
            "physics.friction must be ≥ 0".into()
        })?;
        pos(self.physics.impratio, "physics.impratio")?;
        pos(self.physics.solref[0], "physics.solref[0]")?;
        for (i, &d) in self.controller.delta.iter().enumerate() {
            pos(d, &format!("controller.delta[{i}]"))?;
        }
        for (name, r) in [
            ("controller.kp_x", self.controller.kp_x),
            ("controller.kp_f", self.controller.kp_f),
        ] {
            check(r[0] >= 0.0 && r[1] >= r[0], path, || {
                format!("{name} = {r:?} must be a range [lo, hi] with 0 ≤ lo ≤ hi")
            })?;
        }
        check(self.controller.integral_limit >= 0.0, path, || {
            "controller.integral_limit must be ≥ 0".into()
        })?;
        check(
            self.controller.force_filter > 0.0 && self.controller.force_filter <= 1.0,
            path,
            || {
                format!(
                    "controller.force_filter = {} must be in (0, 1]",
                    self.controller.force_filter
                )
            },
        )?;
        pos(self.physics.servo_stiffness, "physics.servo_stiffness")?;
        pos(self.physics.servo_damping, "physics.servo_damping")?;
        let reflex = self.physics.reflex_force;
        check(reflex.is_finite() && reflex >= 0.0, path, || {
            format!("physics.reflex_force = {reflex} must be ≥ 0 (0 = off)")
        })?;
        let noise = self.physics.ft_noise;
        check(
            noise.iter().all(|v| v.is_finite() && *v >= 0.0),
            path,
            || format!("physics.ft_noise = {noise:?} must be [force N, torque N·m], both ≥ 0"),
        )?;
        Ok(())
    }

    /// Reward terms and episode limits.
    fn validate_reward(&self, path: &Path) -> Result<()> {
        let pos = |v: f64, name: &str| {
            check(v.is_finite() && v > 0.0, path, || {
                format!("{name} = {v} must be positive")
            })
        };
        check(self.reward.max_steps >= 1, path, || {
            "reward.max_steps must be ≥ 1".into()
        })?;
        pos(self.reward.force_limit, "reward.force_limit")?;
        pos(self.reward.success_depth, "reward.success_depth")?;
        check(
            self.reward.goal_depth >= 0.0 && self.reward.goal_depth <= self.hole.depth,
            path,
            || "reward.goal_depth must be in [0, hole.depth]".into(),
        )?;
        check(self.reward.lateral_shaping >= 0.0, path, || {
            "reward.lateral_shaping must be ≥ 0".into()
        })?;
        check(self.reward.vertical_shaping >= 0.0, path, || {
            "reward.vertical_shaping must be ≥ 0".into()
        })?;
        check(
            (0.0..=1.0).contains(&self.reward.shaping_gamma),
            path,
            || "reward.shaping_gamma must be in [0, 1]".into(),
        )?;
        check(self.reward.success_depth < self.hole.depth, path, || {
            "reward.success_depth must be less than hole.depth".into()
        })?;
        check(
            self.reward.force_soft_limit >= 0.0 && self.reward.force_soft_limit.is_finite(),
            path,
            || {
                format!(
                    "reward.force_soft_limit = {} must be ≥ 0",
                    self.reward.force_soft_limit
                )
            },
        )?;
        check(
            self.reward.alpha_force_excess >= 0.0 && self.reward.alpha_force_excess.is_finite(),
            path,
            || {
                format!(
                    "reward.alpha_force_excess = {} must be ≥ 0",
                    self.reward.alpha_force_excess
                )
            },
        )?;
        check(
            self.reward.step_cost >= 0.0 && self.reward.step_cost.is_finite(),
            path,
            || format!("reward.step_cost = {} must be ≥ 0", self.reward.step_cost),
        )?;
        // Charged on the rise of the episode's peak, the force cost is bounded; a success,
        // however hard it pressed, must still return more than a collision.
        let r = &self.reward;
        let worst_force_cost = r.alpha_force_excess * (r.force_limit - r.force_soft_limit).max(0.0);
        let margin = r.success_bonus - r.collision_penalty;
        check(
            r.alpha_force_excess == 0.0 || worst_force_cost < margin,
            path,
            || {
                format!(
                    "reward.alpha_force_excess = {} lets an episode's force cost reach {worst_force_cost} \
                     (α·(force_limit − force_soft_limit)), not below success_bonus − collision_penalty \
                     = {margin}: a hard success would return less than a collision",
                    r.alpha_force_excess
                )
            },
        )?;
        Ok(())
    }

    /// Start ranges and observation scales.
    fn validate_start(&self, path: &Path) -> Result<()> {
        let pos = |v: f64, name: &str| {
            check(v.is_finite() && v > 0.0, path, || {
                format!("{name} = {v} must be positive")
            })
        };
        check(
            self.start.height[0] > 0.0 && self.start.height[1] >= self.start.height[0],
            path,
            || {
                format!(
                    "start.height = {:?} must be a positive range",
                    self.start.height
                )
            },
        )?;
        check(self.start.off_axis >= 0.0, path, || {
            "start.off_axis must be ≥ 0".into()
        })?;
        check(self.start.goal_error_radius >= 0.0, path, || {
            "start.goal_error_radius must be ≥ 0".into()
        })?;
        pos(self.observation.position, "observation.position")?;
        pos(self.observation.position_fine, "observation.position_fine")?;
        pos(self.observation.velocity, "observation.velocity")?;
        pos(self.observation.force, "observation.force")?;
        pos(self.observation.torque, "observation.torque")?;
        Ok(())
    }

    /// Upper bounds on every size and length: past them the scene, the physics loop or the
    /// start sampler would eat memory, spin, or overflow rather than fail.
    fn validate_bounds(&self, path: &Path) -> Result<()> {
        let counts = [
            ("hole.sides", self.hole.sides, MAX_HOLE_SIDES),
            ("physics.substeps", self.physics.substeps, MAX_SUBSTEPS),
            (
                "physics.ticks_per_step",
                self.physics.ticks_per_step,
                MAX_TICKS_PER_STEP,
            ),
            ("reward.max_steps", self.reward.max_steps, MAX_EPISODE_STEPS),
        ];
        for (name, value, max) in counts {
            check(value <= max, path, || {
                format!("{name} = {value} exceeds its upper bound {max}")
            })?;
        }
        let lengths = [
            ("peg.diameter", self.peg.diameter),
            ("peg.length", self.peg.length),
            ("hole.depth", self.hole.depth),
            ("hole.wall", self.hole.wall),
            ("start.height[0]", self.start.height[0]),
            ("start.height[1]", self.start.height[1]),
            ("start.off_axis", self.start.off_axis),
            ("start.goal_error_radius", self.start.goal_error_radius),
        ];
        let deltas = self
            .controller
            .delta
            .iter()
            .map(|&d| ("controller.delta", d));
        for (name, v) in lengths.into_iter().chain(deltas) {
            check(v.abs() <= MAX_LENGTH, path, || {
                format!("{name} = {} m exceeds {MAX_LENGTH} m", show(v))
            })?;
        }
        check(self.physics.control_hz <= MAX_CONTROL_HZ, path, || {
            format!(
                "physics.control_hz = {} exceeds {MAX_CONTROL_HZ}",
                show(self.physics.control_hz)
            )
        })?;
        check(self.hole.clearance < self.peg.diameter, path, || {
            format!(
                "hole.clearance = {} must be smaller than peg.diameter = {}",
                self.hole.clearance, self.peg.diameter
            )
        })
    }

    /// Radius of the hole (m).
    pub fn hole_radius(&self) -> f64 {
        0.5 * (self.peg.diameter + self.hole.clearance)
    }
}

impl RandomizeConfig {
    fn validate(&self, path: &Path, peg_diameter: f64) -> Result<()> {
        let range = |r: [f64; 2], lo_min: f64, name: &str| {
            check(
                r.iter().all(|v| v.is_finite()) && r[0] >= lo_min && r[1] >= r[0],
                path,
                || {
                    format!(
                        "randomize.{name} = {r:?} must be a finite range [lo, hi] with lo ≥ {lo_min}"
                    )
                },
            )
        };
        range(self.friction, 0.0, "friction")?;
        range(self.goal_error_radius, 0.0, "goal_error_radius")?;
        range(self.clearance, 0.0, "clearance")?;
        check(
            self.clearance[0] > 0.0 && self.clearance[1] < peg_diameter,
            path,
            || {
                format!(
                    "randomize.clearance = {:?} must lie in (0, peg.diameter)",
                    self.clearance
                )
            },
        )?;
        for (name, r) in [
            ("servo_stiffness", self.servo_stiffness),
            ("servo_time_constant", self.servo_time_constant),
        ] {
            range(r, f64::MIN_POSITIVE, name)?;
        }
        if let Some([lo, hi]) = self.ft_noise {
            let ok = (0..2).all(|i| hi[i].is_finite() && 0.0 <= lo[i] && lo[i] <= hi[i]);
            check(ok, path, || {
                format!(
                    "randomize.ft_noise = {:?} must be [lo, hi], each [force N, torque N·m], with 0 ≤ lo ≤ hi",
                    [lo, hi]
                )
            })?;
        }
        if let Some([lo, hi]) = self.reflex_force {
            let ok = hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= MAX_REFLEX_FORCE;
            check(ok, path, || {
                format!(
                    "randomize.reflex_force = {:?} must be [lo, hi] N with 0 ≤ lo ≤ hi ≤ {MAX_REFLEX_FORCE}",
                    [lo, hi]
                )
            })?;
        }
        check(
            self.hole_offset
                .iter()
                .all(|v| v.is_finite() && *v >= 0.0 && *v <= 0.2),
            path,
            || {
                format!(
                    "randomize.hole_offset = {:?} must be in [0, 0.2] m per axis",
                    self.hole_offset
                )
            },
        )
    }
}

/// One fixed evaluation start, in the task frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EpisodeStart {
    /// Peg tip start position (m), task frame (origin at the hole's top centre).
    pub tip: [f64; 3],
    /// Hole-position error (m): the goal given to controller and policy is the true hole
    /// centre plus this horizontal offset.
    pub goal_error: [f64; 2],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EvalStartsFile {
    start: Vec<EpisodeStart>,
}

/// The fixed evaluation starts (`configs/eval_starts.toml`), the same for every scenario.
pub fn load_eval_starts(path: &Path) -> Result<Vec<EpisodeStart>> {
    let file: EvalStartsFile = parse(path)?;
    check(!file.start.is_empty(), path, || {
        "no [[start]] entries".into()
    })?;
    for (i, s) in file.start.iter().enumerate() {
        check(
            s.tip
                .iter()
                .chain(s.goal_error.iter())
                .all(|v| v.is_finite())
                && s.tip[2] > 0.0,
            path,
            || format!("start {i}: tip must be finite and above the hole"),
        )?;
    }
    Ok(file.start)
}

/// Radius (m) of the disk the fixed starts' hole-position errors were drawn in.
pub const EVAL_STARTS_ERROR_RADIUS: f64 = 0.0015;

pub fn default_eval_starts_path() -> PathBuf {
    project_root().join("configs/eval_starts.toml")
}
