//! SAC hyperparameters ([`SacConfig`]): serde + TOML, Stable-Baselines3 defaults.
//!
//! Read by `agent.rs` (the update), `networks.rs` (layer sizes) and `checkpoint.rs` (stored in
//! every checkpoint's metadata so a model can be rebuilt and checked before loading).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Soft Actor-Critic hyperparameters. Defaults follow SB3 `sac/sac.py` (`SAC.__init__`) and the
/// paper's networks (SPEC "SAC"); every field can be set from TOML, missing fields take defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Adam learning rate of the actor (SB3 `learning_rate` = 3e-4).
    pub actor_lr: f64,
    /// Adam learning rate of the twin critics (SB3 uses the same 3e-4).
    pub critic_lr: f64,
    /// Adam learning rate of log α (SB3 uses the same 3e-4).
    pub entropy_lr: f64,
    /// Replay buffer capacity in transitions (SB3 `buffer_size` = 1e6).
    pub buffer_size: usize,
    /// Minibatch size per gradient step (SB3 `batch_size` = 256).
    pub batch_size: usize,
    /// Polyak coefficient of the target critics (SB3 `tau` = 0.005).
    pub tau: f32,
    /// Discount factor (SB3 `gamma` = 0.99).
    pub gamma: f32,
    /// Rewards summed per critic target before it bootstraps (n-step returns, uncorrected as
    /// in Rainbow and DrQ-v2; SB3 and the paper use 1). A longer horizon carries an outcome n
    /// steps back per update and corrects a state whose value is its own target γⁿ at a time.
    pub n_step: usize,
    /// Gradient steps per environment step (SB3 `train_freq` 1, `gradient_steps` 1).
    pub gradient_steps: usize,
    /// Uniform random-action steps before learning when training from scratch (SPEC: 1000;
    /// SB3's own default is 100).
    pub learning_starts: u64,
    /// Initial entropy coefficient α (SB3 `ent_coef="auto"` starts at 1.0).
    pub ent_coef_init: f32,
    /// Target entropy; `None` means SB3's `"auto"` = −dim(A).
    pub target_entropy: Option<f32>,
    /// Lower clamp of the actor's log-std (SB3 `LOG_STD_MIN` = −20, `sac/policies.py`).
    pub log_std_min: f32,
    /// Upper clamp of the actor's log-std (SB3 `LOG_STD_MAX` = 2).
    pub log_std_max: f32,
    /// Hidden layer widths of the actor (paper: 64, 64; ReLU).
    pub actor_hidden: Vec<usize>,
    /// Hidden layer widths of each critic (paper: 300 then 400; ReLU).
    pub critic_hidden: Vec<usize>,
    /// LayerNorm (no learned gain or bias) before each ReLU of the critics, as RLPD (Ball et
    /// al. 2023) uses to keep learning from prior data stable. Off in SB3 and the paper.
    pub critic_layer_norm: bool,
    /// Adam epsilon. PyTorch/SB3 use 1e-8; Burn's default is 1e-5, so it is set explicitly.
    pub adam_eps: f32,
    /// Weight of the Q-filtered behaviour-cloning term on demonstrated transitions (Nair et
    /// al. 2018), relative to the batch's mean |Q| (as TD3+BC scales it). 0 = plain SAC.
    pub bc_weight: f32,
    /// Share of each minibatch drawn from the demonstrations (kept apart from the replay; with
    /// `clone_successes_below` the run's own gentle successes join them), when a run has them.
    pub demo_fraction: f32,
    /// Polyak coefficient of the averaged actor (weight averaging of the policy, Nikishin et
    /// al. 2018): `θ̄ ← (1 − τ)·θ̄ + τ·θ` after each actor update. When positive, the
    /// deterministic policy (evaluation, validation, the saved agent's behaviour) is the
    /// averaged actor; exploration and learning still use the online one. 0 = off.
    pub policy_average_tau: f32,
    /// Weight of a proximal term that pulls the online actor's mean action toward the averaged
    /// actor's on every batch state, relative to the batch's mean |Q| (as `bc_weight`); it
    /// needs `policy_average_tau` > 0. In a fine-tune the average starts at the loaded policy,
    /// so the term first holds the actor near what it brought. 0 = off.
    pub policy_anchor_weight: f32,
    /// Critic targets bootstrap from the actor's mean action `tanh(μ(s'))`, with no entropy
    /// term: the critics value the deterministic policy that is evaluated and shipped (as
    /// TD3's critics value theirs), where SAC's value its stochastic policy. Near the hole the
    /// stochastic policy's noise finishes an insertion its mean would not, so SAC's critics
    /// can be flat in the mean action where the mean stalls (docs/experiments.md). Off = SAC.
    pub mean_action_targets: bool,
    /// Self-imitation (Oh et al. 2018): a training episode that inserts with a peak contact
    /// force at or under this bound (N) joins the demonstrations, so the Q-filtered cloning
    /// also pulls the deterministic mean toward the run's own gentle insertions. Where the
    /// mean hovers, the policy's noise is what finished those episodes (docs/experiments.md).
    /// Needs `bc_weight` > 0. Absent = off.
    pub clone_successes_below: Option<f32>,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            entropy_lr: 3e-4,
            buffer_size: 1_000_000,
            batch_size: 256,
            tau: 0.005,
            gamma: 0.99,
            n_step: 1,
            gradient_steps: 1,
            learning_starts: 1000,
            ent_coef_init: 1.0,
            target_entropy: None,
            log_std_min: -20.0,
            log_std_max: 2.0,
            actor_hidden: vec![64, 64],
            critic_hidden: vec![300, 400],
            critic_layer_norm: false,
            adam_eps: 1e-8,
            bc_weight: 0.0,
            demo_fraction: 0.25,
            policy_average_tau: 0.0,
            policy_anchor_weight: 0.0,
            mean_action_targets: false,
            clone_successes_below: None,
        }
    }
}

/// Upper bounds of the sizes a config may ask for, checked before anything is allocated (a
/// size beyond them would exhaust memory or abort the process rather than fail).
pub const MAX_BATCH_SIZE: usize = 16_384;
pub const MAX_GRADIENT_STEPS: usize = 1_000;
/// Longest n-step horizon (the shipped episodes last at most 200 learning steps).
pub const MAX_N_STEP: usize = 200;
pub const MAX_LAYER_WIDTH: usize = 4_096;
pub const MAX_HIDDEN_LAYERS: usize = 8;
/// Largest actor + twin critics: 10M parameters, 40 MB per copy (the agent keeps about six:
/// weights, targets, two Adam moments, gradients).
pub const MAX_PARAMETERS: u128 = 10_000_000;

impl SacConfig {
    /// Parse a TOML string (all fields optional: each has the documented default above; an
    /// unknown key or a non-finite number is an error naming it) and validate it; `origin`
    /// names the file in errors.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self> {
        let config_err = |message: String| Error::Config {
            path: origin.to_path_buf(),
            message,
        };
        let message = |e: toml::de::Error| config_err(crate::config::toml_message(text, &e));
        let value: toml::Table = toml::from_str(text).map_err(message)?;
        crate::config::check_finite(&value).map_err(config_err)?;
        // From the text again, not the table: errors then carry the line they come from.
        let config: Self = toml::from_str(text).map_err(message)?;
        config.validate().map_err(|e| match e {
            Error::Invalid(message) => config_err(message),
            other => other,
        })?;
        Ok(config)
    }

    /// Read and validate a TOML file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_toml_str(&crate::config::read(path)?, path)
    }

    /// The config as TOML text (for logs and run folders).
    pub fn to_toml_string(&self) -> String {
        // Serializing a plain struct of numbers and vectors cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// The replay horizon of the critic targets.
    pub fn horizon(&self) -> crate::sac::buffer::Horizon {
        crate::sac::buffer::Horizon {
            steps: self.n_step,
            gamma: self.gamma,
        }
    }

    /// The entropy target for an action space of `action_size` dimensions.
    pub fn target_entropy(&self, action_size: usize) -> f32 {
        self.target_entropy.unwrap_or(-(action_size as f32))
    }

    /// Parameters of actor and twin critics for these sizes (the networks of `networks.rs`),
    /// computed without building them.
    pub fn parameter_count(&self, obs_size: usize, action_size: usize) -> u128 {
        let dense = |i: usize, o: usize| (i as u128 + 1) * o as u128;
        let chain = |input: usize, hidden: &[usize]| {
            let mut n = 0;
            let mut width = input;
            for &h in hidden {
                n += dense(width, h);
                width = h;
            }
            (n, width)
        };
        let (actor, last) = chain(obs_size, &self.actor_hidden);
        let actor = actor + 2 * dense(last, action_size);
        let (critic, last) = chain(obs_size + action_size, &self.critic_hidden);
        actor + 2 * (critic + dense(last, 1))
    }

    /// Check ranges once, at the edge; the learner trusts a validated config. A bad value is
    /// an [`Error::Invalid`] naming its key.
    pub fn validate(&self) -> Result<()> {
        self.validate_bounds().map_err(Error::Invalid)?;
        self.validate_values().map_err(Error::Invalid)
    }

    fn validate_values(&self) -> std::result::Result<(), String> {
        let positive = [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("entropy_lr", self.entropy_lr),
            ("ent_coef_init", self.ent_coef_init as f64),
            ("adam_eps", self.adam_eps as f64),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(format!("{name} must be a positive number, got {value}"));
            }
        }
        if self.batch_size == 0
            || self.buffer_size == 0
            || self.gradient_steps == 0
            || self.n_step == 0
        {
            return Err(
                "batch_size, buffer_size, gradient_steps and n_step must be at least 1".into(),
            );
        }
        if self.batch_size > self.buffer_size {
            return Err(format!(
                "batch_size {} exceeds buffer_size {}",
                self.batch_size, self.buffer_size
            ));
        }
        if !(0.0..=1.0).contains(&self.policy_average_tau) {
            return Err(format!(
                "policy_average_tau must lie in [0, 1], got {}",
                self.policy_average_tau
            ));
        }
        if !(self.policy_anchor_weight.is_finite() && self.policy_anchor_weight >= 0.0) {
            return Err(format!(
                "policy_anchor_weight must be ≥ 0, got {}",
                self.policy_anchor_weight
            ));
        }
        if self.policy_anchor_weight > 0.0 && self.policy_average_tau == 0.0 {
            return Err(format!(
                "policy_anchor_weight = {} needs an averaged actor to pull toward (policy_average_tau > 0)",
                self.policy_anchor_weight
            ));
        }
        if !(0.0..=1.0).contains(&self.tau) || !(0.0..=1.0).contains(&self.gamma) {
            return Err(format!(
                "tau ({}) and gamma ({}) must lie in [0, 1]",
                self.tau, self.gamma
            ));
        }
        if self.log_std_min.partial_cmp(&self.log_std_max) != Some(std::cmp::Ordering::Less) {
            return Err(format!(
                "log_std_min ({}) must be below log_std_max ({})",
                self.log_std_min, self.log_std_max
            ));
        }
        if self.actor_hidden.is_empty()
            || self.critic_hidden.is_empty()
            || self.actor_hidden.contains(&0)
            || self.critic_hidden.contains(&0)
        {
            return Err("actor_hidden and critic_hidden need at least one non-zero layer".into());
        }
        self.validate_cloning()?;
        if let Some(t) = self.target_entropy
            && !t.is_finite()
        {
            return Err(format!("target_entropy must be finite, got {t}"));
        }
        Ok(())
    }

    /// Behaviour cloning: its weight, its share of a batch and the successes it may take.
    fn validate_cloning(&self) -> std::result::Result<(), String> {
        if !(self.bc_weight.is_finite() && self.bc_weight >= 0.0) {
            return Err(format!("bc_weight must be ≥ 0, got {}", self.bc_weight));
        }
        if !(0.0..1.0).contains(&self.demo_fraction) {
            return Err(format!(
                "demo_fraction must be in [0, 1), got {}",
                self.demo_fraction
            ));
        }
        if let Some(f) = self.clone_successes_below {
            if !(f.is_finite() && f > 0.0) {
                return Err(format!(
                    "clone_successes_below must be a positive force in N, got {f}"
                ));
            }
            if self.bc_weight == 0.0 {
                return Err(format!(
                    "clone_successes_below = {f} needs bc_weight > 0 to clone the successes"
                ));
            }
        }
        Ok(())
    }

    /// The documented upper bounds of every size.
    fn validate_bounds(&self) -> std::result::Result<(), String> {
        let sizes = [
            (
                "buffer_size",
                self.buffer_size,
                crate::sac::buffer::MAX_TRANSITIONS,
            ),
            ("batch_size", self.batch_size, MAX_BATCH_SIZE),
            ("gradient_steps", self.gradient_steps, MAX_GRADIENT_STEPS),
            ("n_step", self.n_step, MAX_N_STEP),
        ];
        for (name, value, max) in sizes {
            if value > max {
                return Err(format!("{name} = {value} exceeds its upper bound {max}"));
            }
        }
        for (name, layers) in [
            ("actor_hidden", &self.actor_hidden),
            ("critic_hidden", &self.critic_hidden),
        ] {
            if layers.len() > MAX_HIDDEN_LAYERS {
                return Err(format!(
                    "{name} has {} layers, more than {MAX_HIDDEN_LAYERS}",
                    layers.len()
                ));
            }
            if let Some(w) = layers.iter().find(|&&w| w > MAX_LAYER_WIDTH) {
                return Err(format!(
                    "{name} = {layers:?}: width {w} exceeds {MAX_LAYER_WIDTH}"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_sb3_and_paper() {
        let c = SacConfig::default();
        assert_eq!(c.critic_hidden, vec![300, 400]);
        assert_eq!(c.actor_hidden, vec![64, 64]);
        assert_eq!(c.target_entropy(9), -9.0);
        assert!(c.validate().is_ok());
    }

    #[test]
    fn toml_partial_and_errors() {
        let p = Path::new("x.toml");
        let c = SacConfig::from_toml_str("actor_lr = 1e-3\nbatch_size = 64\n", p).unwrap();
        assert_eq!(c.actor_lr, 1e-3);
        assert_eq!(c.batch_size, 64);
        assert_eq!(c.tau, 0.005);
        assert!(SacConfig::from_toml_str("tau = 2.0", p).is_err());
        assert!(SacConfig::from_toml_str("nonsense = 1", p).is_err());
        assert!(SacConfig::from_toml_str("batch_size = \"x\"", p).is_err());
        for (text, named) in [
            ("actor_lr = nan", "actor_lr = NaN is not a finite number"),
            ("tau = inf", "tau = inf is not a finite number"),
            (
                "batch_size = 100000000000\nbuffer_size = 100000000000",
                "exceeds its upper bound",
            ),
            ("actor_hidden = [100000000, 64]", "width 100000000 exceeds"),
            ("n_step = 0", "n_step must be at least 1"),
            ("n_step = 201", "n_step = 201 exceeds its upper bound 200"),
            (
                "bc_weight = 0.4\nclone_successes_below = -1.0",
                "clone_successes_below must be a positive force in N, got -1",
            ),
            (
                "clone_successes_below = 5.0",
                "clone_successes_below = 5 needs bc_weight > 0",
            ),
        ] {
            let err = SacConfig::from_toml_str(text, p).unwrap_err().to_string();
            assert!(err.contains(named), "{text}: {err}");
        }
        let back = SacConfig::from_toml_str(&c.to_toml_string(), p).unwrap();
        assert_eq!(back, c);
    }
}
