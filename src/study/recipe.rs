//! Training recipes: everything that defines a training run (robot, starting point, length,
//! demonstrations, critic-only phase, evaluation and checkpoint intervals, seed, and the task
//! and SAC files), as data: `configs/recipes/*.toml`, or [`Recipe::default`] for a
//! `pegrl train` without `--recipe`. Flags override a recipe's values one by one.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{RobotProfile, project_root};
use crate::error::{Error, Result};
use crate::sim::scripted::ScriptParams;

/// Upper bound of `demo_episodes` (each episode reserves 1000 transitions, 234 kB on the arms).
pub const MAX_DEMO_EPISODES: usize = 1_000;
/// Upper bound of `demo_noise`, in action units (actions are clipped to [−1, 1]).
pub const MAX_DEMO_NOISE: f32 = 1.0;
/// Upper bound of `validation_episodes`: 10,000 episodes take about half an hour on one core
/// at every periodic evaluation, more than any run would spend.
pub const MAX_VALIDATION_EPISODES: usize = 10_000;
/// Upper bound of `pick_gentlest_within`, in mean validation steps (an episode's limit is 200).
pub const MAX_GENTLEST_WITHIN: f64 = 50.0;
/// Upper bound of `validation_reflex_force`, N (the task's collision limit is 50 N).
pub const MAX_VALIDATION_REFLEX: f64 = 1_000.0;

/// The scripted search whose episodes are the demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Demonstrator {
    /// Spiral search around the given goal.
    Spiral,
    /// Moment-guided search (spiral where the moment says nothing).
    Moment,
}

impl Demonstrator {
    pub fn params(self) -> ScriptParams {
        match self {
            Demonstrator::Spiral => ScriptParams::spiral(),
            Demonstrator::Moment => ScriptParams::moment(),
        }
    }
}

/// One training run's definition. In a file every key is required but `init`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    /// Robot profile name (`configs/robots/<robot>.toml`).
    pub robot: String,
    /// Fine-tune from this checkpoint's weights; absent: from scratch. In `pegrl study
    /// --train`, the study folder's checkpoint of the same file name (trained first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<PathBuf>,
    /// Total environment steps (demonstrations included).
    pub steps: u64,
    pub seed: u64,
    /// Periodic deterministic evaluation (and validation, for the best agent) every N steps.
    pub eval_every: u64,
    /// Fixed starts per periodic evaluation, and validation starts unless
    /// `validation_episodes` is given.
    pub eval_episodes: usize,
    /// Training-distribution starts per validation (the pick of the best agent); absent:
    /// `eval_episodes`. More starts cost only simulation and make the pick less noisy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_episodes: Option<usize>,
    /// Checkpoint set every N steps.
    pub checkpoint_every: u64,
    pub demonstrator: Demonstrator,
    /// Episodes of the demonstrator put in their own buffer before the first step.
    pub demo_episodes: usize,
    /// Standard deviation of the Gaussian noise on each demonstrated action (action units).
    pub demo_noise: f64,
    /// Gradient steps up to this env step update the critics only (0: off).
    pub critic_only_until: u64,
    /// Training steps before this env step leave the price of contact force out of their
    /// rewards (`force_excess_reward`); from it on they carry the task's price. For fine-tuning:
    /// the other robot's harder landings are not priced while its actor relearns (absent or 0:
    /// priced from the first step; docs/experiments.md, 2026-12-18).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub force_price_from: u64,
    /// The actor's learning rate rises linearly from 0 to `actor_lr` over this many env steps
    /// after `critic_only_until` (absent or 0: full from its first update). An experiment
    /// against the fine-tune's falls when its actor starts: it moved them and did not remove
    /// them (docs/experiments.md, 2026-12-24).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub actor_warmup: u64,
    /// The pick keeps the agent with the lowest mean peak force among those within this many
    /// mean validation steps of the fastest (`crate::study::pick`; absent or 0: the fastest).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub pick_gentlest_within: f64,
    /// The validation episodes (the pick) run the training cells with this collision reflex
    /// (N), the evaluation cell's, so the pick weighs the force of the arm as it is judged
    /// (absent or 0: the training task's own, none in the shipped cells; docs/experiments.md,
    /// 2026-12-24).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub validation_reflex_force: f64,
    /// Task configuration file; a relative path is taken from the project root.
    pub task: PathBuf,
    /// SAC hyperparameter file; a relative path is taken from the project root.
    pub sac: PathBuf,
}

impl Default for Recipe {
    /// `pegrl train` without `--recipe`, and the library's training defaults.
    fn default() -> Self {
        Self {
            robot: "ur5e".into(),
            init: None,
            steps: 200_000,
            seed: 0,
            eval_every: 10_000,
            eval_episodes: 20,
            validation_episodes: None,
            checkpoint_every: 5_000,
            demonstrator: Demonstrator::Spiral,
            demo_episodes: 50,
            demo_noise: 0.1,
            critic_only_until: 0,
            force_price_from: 0,
            actor_warmup: 0,
            pick_gentlest_within: 0.0,
            validation_reflex_force: 0.0,
            task: "configs/task.toml".into(),
            sac: "configs/sac.toml".into(),
        }
    }
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

/// Why a `pick_gentlest_within` is out of range, if it is.
pub fn gentlest_within_error(steps: f64) -> Option<String> {
    (!(0.0..=MAX_GENTLEST_WITHIN).contains(&steps))
        .then(|| format!("{steps} must be in [0, {MAX_GENTLEST_WITHIN}] (mean validation steps)"))
}

/// Why a `validation_reflex_force` is out of range, if it is.
pub fn validation_reflex_error(force: f64) -> Option<String> {
    (!(0.0..=MAX_VALIDATION_REFLEX).contains(&force))
        .then(|| format!("{force} must be in [0, {MAX_VALIDATION_REFLEX}] (N; 0: the task's own)"))
}

/// Why `demo_episodes` is out of range, if it is (shared by the recipe and the loop's checks).
pub fn demo_episodes_error(n: usize) -> Option<String> {
    (n > MAX_DEMO_EPISODES).then(|| format!("{n} exceeds its upper bound {MAX_DEMO_EPISODES}"))
}

/// Why a validation episode count is out of range, if it is.
pub fn validation_episodes_error(n: usize) -> Option<String> {
    match n {
        0 => Some("0 must be at least 1".into()),
        n if n > MAX_VALIDATION_EPISODES => Some(format!(
            "{n} exceeds its upper bound {MAX_VALIDATION_EPISODES}"
        )),
        _ => None,
    }
}

/// The env step up to which a recipe as stored in a checkpoint (parsed, possibly of an older
/// format, so read by key) updated the critics only; 0 without one.
pub fn stored_critic_only_until(recipe: Option<&toml::Table>) -> u64 {
    stored_step(recipe, "critic_only_until")
}

/// The env step a stored recipe (read by key, as [`stored_critic_only_until`]) gives under
/// `key`; 0 when absent, which is every such key's default.
pub fn stored_step(recipe: Option<&toml::Table>, key: &str) -> u64 {
    (recipe.and_then(|r| r.get(key)?.as_integer())).map_or(0, |v| v.max(0) as u64)
}

/// The number a stored recipe (read by key, as [`stored_step`]) gives under `key`, e.g. the
/// pick's `pick_gentlest_within`; 0 when absent, which is every such key's default.
pub fn stored_number(recipe: Option<&toml::Table>, key: &str) -> f64 {
    let value = recipe.and_then(|r| r.get(key));
    value
        .and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
        .unwrap_or(0.0)
}

/// Why `demo_noise` is out of range, if it is.
pub fn demo_noise_error(noise: f32) -> Option<String> {
    (!(0.0..=MAX_DEMO_NOISE).contains(&noise))
        .then(|| format!("{noise} must be in [0, {MAX_DEMO_NOISE}] (action units)"))
}

/// Recipe text on one line, `robot = "ur5e", steps = 110000, …` (for `pegrl eval`).
pub fn one_line(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    lines.join(", ")
}

impl Recipe {
    /// The shipped recipe files, in the order `pegrl study --train` runs them (the
    /// fine-tuning after the agent it starts from).
    pub fn shipped_paths() -> [PathBuf; 3] {
        ["ur5e", "panda", "panda_from_ur5e"]
            .map(|name| project_root().join(format!("configs/recipes/{name}.toml")))
    }

    /// Read and validate a recipe file (unknown or missing keys and bad values are errors
    /// naming the key).
    pub fn load(path: &Path) -> Result<Self> {
        let recipe: Self = crate::config::parse(path)?;
        recipe.validate(path)?;
        Ok(recipe)
    }

    /// Parse recipe text as stored in a checkpoint.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        crate::config::parse_str(text, Path::new("<recipe>"))
    }

    pub fn to_toml_string(&self) -> String {
        // A flat struct of numbers, strings and paths: serializing it cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// The name a run of this recipe is known by: its file's stem.
    pub fn name(path: &Path) -> String {
        path.file_stem()
            .map_or("recipe".into(), |s| s.to_string_lossy().into_owned())
    }

    /// `path` from the project root when relative.
    pub fn resolve(path: &Path) -> PathBuf {
        if path.is_relative() {
            project_root().join(path)
        } else {
            path.to_path_buf()
        }
    }

    fn validate(&self, path: &Path) -> Result<()> {
        let bad = |message: String| Error::Config {
            path: path.to_path_buf(),
            message,
        };
        if !RobotProfile::path_for(&self.robot).is_file() {
            return Err(bad(format!(
                "robot = '{}' is not a known robot (known: {})",
                self.robot,
                RobotProfile::available().join(", ")
            )));
        }
        if self.steps == 0 {
            return Err(bad("steps = 0 must be at least 1".into()));
        }
        if self.eval_episodes == 0 {
            return Err(bad("eval_episodes = 0 must be at least 1".into()));
        }
        if let Some(e) = self.validation_episodes.and_then(validation_episodes_error) {
            return Err(bad(format!("validation_episodes = {e}")));
        }
        if let Some(e) = demo_episodes_error(self.demo_episodes) {
            return Err(bad(format!("demo_episodes = {e}")));
        }
        if let Some(e) = demo_noise_error(self.demo_noise as f32) {
            return Err(bad(format!("demo_noise = {e}")));
        }
        if let Some(e) = gentlest_within_error(self.pick_gentlest_within) {
            return Err(bad(format!("pick_gentlest_within = {e}")));
        }
        if let Some(e) = validation_reflex_error(self.validation_reflex_force) {
            return Err(bad(format!("validation_reflex_force = {e}")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_critic_only_until_reads_the_key_or_gives_zero() {
        let table = |t: &str| t.parse::<toml::Table>().unwrap();
        let tuned = table("robot = \"panda\"\ncritic_only_until = 10000\n");
        assert_eq!(stored_critic_only_until(Some(&tuned)), 10_000);
        assert_eq!(
            stored_critic_only_until(Some(&table("robot = \"panda\"\n"))),
            0
        );
        assert_eq!(stored_critic_only_until(None), 0);
    }

    #[test]
    fn shipped_recipes_load_and_round_trip() {
        for path in Recipe::shipped_paths() {
            let r = Recipe::load(&path).unwrap();
            assert_eq!(Recipe::from_toml_str(&r.to_toml_string()).unwrap(), r);
        }
    }

    #[test]
    fn default_round_trips_and_names_every_key() {
        let r = Recipe::default();
        let text = r.to_toml_string();
        assert_eq!(Recipe::from_toml_str(&text).unwrap(), r);
        let line = one_line(&text);
        assert!(line.contains(", demonstrator = \"spiral\", "), "{line}");
    }
}
