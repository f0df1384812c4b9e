//! [`SacAgent`]: the actor, twin critics, target critics, entropy coefficient and their
//! optimizers, with `act` for one observation and `update` for one gradient step.
//!
//! The update follows SB3 `sac/sac.py` `SAC.train` step by step (α first, then critics, then
//! actor, then Polyak; same losses, same detach points), with the speed-ups measured in
//! `docs/performance.md`: next actions and target critics on the inner backend
//! (no graph), the actor loss through a `no_grad()` copy of the critics (the gradient still
//! flows to the action, but no critic weight gradients are computed), Polyak in tensors.

use burn::module::{AutodiffModule, Module};
use burn::optim::adaptor::OptimizerAdaptor;
use burn::optim::{GradientsParams, Optimizer};
use burn::tensor::backend::AutodiffBackend;
use burn::tensor::{ElementConversion, Int, Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::adam::FusedAdam;
use super::buffer::Batch;
use super::config::SacConfig;
use super::distribution::sample_squashed;
use super::losses::{
    actor_loss, bc_loss, critic_loss, entropy_coef_grad, entropy_coef_loss, soft_target,
};
use super::networks::{Actor, TwinCritic};
use super::polyak::{soft_update, soft_update_inner};
use crate::error::{Error, Result};

/// Losses and statistics of one gradient step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    pub critic_loss: f32,
    pub actor_loss: f32,
    pub entropy_coef_loss: f32,
    /// α used in this step's losses (its value before this step's α update, as SB3).
    pub alpha: f32,
    /// Policy entropy estimate `−mean log π(a|s)` over the batch.
    pub entropy: f32,
}

/// Adam on one scalar (log α), exactly PyTorch's `torch.optim.Adam` update (SB3's optimizer for
/// `log_ent_coef`). A Burn optimizer over a one-element module would cost several tensor ops
/// per step for the same arithmetic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ScalarAdam {
    pub m: f64,
    pub v: f64,
    pub t: u64,
}

impl ScalarAdam {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;

    /// One step on `param` with gradient `grad`.
    pub fn step(&mut self, param: &mut f32, grad: f32, lr: f64, eps: f64) {
        let g = grad as f64;
        self.t += 1;
        self.m = Self::BETA1 * self.m + (1.0 - Self::BETA1) * g;
        self.v = Self::BETA2 * self.v + (1.0 - Self::BETA2) * g * g;
        let bc1 = 1.0 - Self::BETA1.powi(self.t as i32);
        let bc2 = 1.0 - Self::BETA2.powi(self.t as i32);
        let denom = (self.v.sqrt() / bc2.sqrt()) + eps;
        *param = (*param as f64 - lr / bc1 * self.m / denom) as f32;
    }
}

/// One minibatch on the device, with the step's noise draws.
struct StepInputs<B: AutodiffBackend> {
    obs: Tensor<B, 2>,
    actions: Tensor<B, 2>,
    next_obs: Tensor<B::InnerBackend, 2>,
    rewards: Tensor<B::InnerBackend, 2>,
    terminated: Tensor<B::InnerBackend, 2>,
    horizon_discount: Tensor<B::InnerBackend, 2>,
    /// Indices of the demonstration rows; `None` when cloning is off or none are in the batch.
    demo_rows: Option<Tensor<B, 1, Int>>,
    noise_pi: Tensor<B, 2>,
    noise_next: Tensor<B::InnerBackend, 2>,
}

/// The current policy on a batch: sampled actions with their log-probabilities (graph kept),
/// and `tanh(mean)` on the demonstration rows, where it is cloned toward them.
struct PolicySample<B: AutodiffBackend> {
    actions: Tensor<B, 2>,
    log_prob: Tensor<B, 2>,
    deterministic: Option<Tensor<B, 2>>,
    /// `tanh(mean)` on every row, graph kept, when the anchor term is on.
    anchored: Option<Tensor<B, 2>>,
    mean_log_prob: f32,
}

/// Soft Actor-Critic (Haarnoja et al. 2018, arXiv:1812.05905) for actions in [−1, 1]^n.
pub struct SacAgent<B: AutodiffBackend> {
    pub(crate) config: SacConfig,
    pub(crate) obs_size: usize,
    pub(crate) action_size: usize,
    pub(crate) actor: Slot<Actor<B>>,
    pub(crate) critic: Slot<TwinCritic<B>>,
    pub(crate) target: Slot<TwinCritic<B::InnerBackend>>,
    pub(crate) actor_optim: OptimizerAdaptor<FusedAdam, Actor<B>, B>,
    pub(crate) critic_optim: OptimizerAdaptor<FusedAdam, TwinCritic<B>, B>,
    pub(crate) log_alpha: f32,
    pub(crate) alpha_optim: ScalarAdam,
    pub(crate) device: B::Device,
    /// Noise source for sampling (exploration and the update's reparameterization).
    rng: StdRng,
    /// Inner-backend copy of the actor for `act`, rebuilt after each update.
    policy: Option<Actor<B::InnerBackend>>,
    /// The averaged actor (`SacConfig::policy_average_tau` > 0): the deterministic policy.
    pub(crate) average: Option<Actor<B::InnerBackend>>,
    /// Share of `actor_lr` the actor's updates take (the training loop's warm-up; 1 = full).
    actor_lr_scale: f64,
}

impl<B: AutodiffBackend> SacAgent<B> {
    /// A fresh agent; all weights from `seed`.
    pub fn new(
        config: SacConfig,
        obs_size: usize,
        action_size: usize,
        seed: u64,
        device: &B::Device,
    ) -> Result<Self> {
        config.validate()?;
        if obs_size == 0 || action_size == 0 {
            return Err(Error::Invalid(format!(
                "observation and action sizes must be positive, got {obs_size} and {action_size}"
            )));
        }
        let params = config.parameter_count(obs_size, action_size);
        if params > super::config::MAX_PARAMETERS {
            return Err(Error::Invalid(format!(
                "networks actor {:?}, critic {:?} have {params} parameters, more than {}",
                config.actor_hidden,
                config.critic_hidden,
                super::config::MAX_PARAMETERS
            )));
        }
        let mut init_rng = StdRng::seed_from_u64(seed);
        let actor = Actor::new(
            obs_size,
            &config.actor_hidden,
            action_size,
            &mut init_rng,
            device,
        );
        let critic = TwinCritic::new(
            obs_size,
            action_size,
            &config.critic_hidden,
            config.critic_layer_norm,
            &mut init_rng,
            device,
        );
        // Parameters are created eagerly (no lazy init), so the target is an exact copy with
        // the same parameter ids (SB3 `critic_target.load_state_dict(critic.state_dict())`).
        let target = critic.valid();
        let average = (config.policy_average_tau > 0.0).then(|| actor.valid());
        let log_alpha = config.ent_coef_init.ln();
        let actor_optim = Self::adam(&config);
        let critic_optim = Self::adam(&config);
        Ok(Self {
            obs_size,
            action_size,
            actor: Slot::new(actor),
            critic: Slot::new(critic),
            target: Slot::new(target),
            actor_optim,
            critic_optim,
            log_alpha,
            alpha_optim: ScalarAdam::default(),
            device: device.clone(),
            rng: StdRng::seed_from_u64(seed ^ 0x5AC0_5AC0_5AC0_5AC0),
            policy: None,
            average,
            actor_lr_scale: 1.0,
            config,
        })
    }

    pub(crate) fn adam<M: AutodiffModule<B>>(
        config: &SacConfig,
    ) -> OptimizerAdaptor<FusedAdam, M, B> {
        FusedAdam::new(config.adam_eps).init()
    }

    pub fn config(&self) -> &SacConfig {
        &self.config
    }
    pub fn observation_size(&self) -> usize {
        self.obs_size
    }
    pub fn action_size(&self) -> usize {
        self.action_size
    }
    /// Scale the actor's learning rate by `scale` (in [0, 1]) from the next update on: the
    /// training loop's warm-up after a critic-only phase. Not stored in checkpoints.
    pub fn set_actor_lr_scale(&mut self, scale: f64) {
        self.actor_lr_scale = scale.clamp(0.0, 1.0);
    }

    /// Current entropy coefficient α = exp(log α).
    pub fn alpha(&self) -> f32 {
        self.log_alpha.exp()
    }
    pub fn log_alpha(&self) -> f32 {
        self.log_alpha
    }
    pub fn actor(&self) -> &Actor<B> {
        &self.actor
    }
    pub fn critic(&self) -> &TwinCritic<B> {
        &self.critic
    }
    pub fn target_critic(&self) -> &TwinCritic<B::InnerBackend> {
        &self.target
    }
    pub fn device(&self) -> &B::Device {
        &self.device
    }

    /// Reseed the sampling noise (e.g. when resuming a run at a given step).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = StdRng::seed_from_u64(seed);
    }

    /// Replace the optimizer moments with fresh ones (fine-tuning on another robot).
    pub fn reset_optimizers(&mut self) {
        self.actor_optim = Self::adam(&self.config);
        self.critic_optim = Self::adam(&self.config);
        self.alpha_optim = ScalarAdam::default();
    }

    /// Replace the learning hyperparameters (not the network sizes) of a loaded agent.
    pub fn set_learning_config(&mut self, config: SacConfig) -> Result<()> {
        config.validate()?;
        if config.actor_hidden != self.config.actor_hidden
            || config.critic_hidden != self.config.critic_hidden
        {
            return Err(Error::Invalid(format!(
                "network sizes differ from the loaded model (actor {:?} vs {:?}, critic {:?} vs {:?})",
                config.actor_hidden,
                self.config.actor_hidden,
                config.critic_hidden,
                self.config.critic_hidden
            )));
        }
        if config.critic_layer_norm != self.config.critic_layer_norm {
            return Err(Error::Invalid(format!(
                "critic_layer_norm = {} differs from the loaded model's {}",
                config.critic_layer_norm, self.config.critic_layer_norm
            )));
        }
        let averaging = config.policy_average_tau > 0.0;
        if config.adam_eps != self.config.adam_eps {
            self.config = config;
            self.reset_optimizers();
        } else {
            self.config = config;
        }
        // A fine-tune's average starts from the loaded policy (its own average if it had one).
        // One that does not average starts from the loaded deterministic policy, which for an
        // averaging checkpoint is its average, not the online actor.
        match (averaging, self.average.take()) {
            (true, None) => self.average = Some(self.actor.valid()),
            (true, Some(average)) => self.average = Some(average),
            (false, Some(average)) => {
                self.actor = Slot::new(Actor::from_inner(average));
                self.policy = None;
            }
            (false, None) => {}
        }
        Ok(())
    }

    /// The averaged actor, if the agent keeps one.
    pub fn average_actor(&self) -> Option<&Actor<B::InnerBackend>> {
        self.average.as_ref()
    }

    /// `rows × action_size` standard-normal draws from the agent's stream.
    fn noise_draws(&mut self, rows: usize) -> Vec<f32> {
        let n = rows * self.action_size;
        (0..n)
            .map(|_| <StandardNormal as Distribution<f32>>::sample(&StandardNormal, &mut self.rng))
            .collect()
    }

    fn noise<BB: burn::tensor::backend::Backend>(
        &mut self,
        rows: usize,
        device: &BB::Device,
    ) -> Tensor<BB, 2> {
        let draws = self.noise_draws(rows);
        Tensor::from_data(TensorData::new(draws, [rows, self.action_size]), device)
    }

    fn policy(&mut self) -> &Actor<B::InnerBackend> {
        if self.policy.is_none() {
            self.policy = Some(self.actor.valid());
        }
        // Just filled above.
        self.policy.as_ref().unwrap_or_else(|| unreachable!())
    }

    /// Action in [−1, 1]^n for one observation: `tanh(mean)` if `deterministic` (SB3
    /// `predict(deterministic=True)`), of the averaged actor when the agent keeps one; else a
    /// sample of the online actor's squashed Gaussian.
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> Vec<f32> {
        let averaged = deterministic && self.average.is_some();
        let noise = (!deterministic).then(|| self.noise_draws(1));
        self.act_with(obs, noise, averaged)
    }

    /// `tanh(mean)` of the online actor, even when the agent keeps an average (to compare
    /// the two during training).
    pub fn act_online_mean(&mut self, obs: &[f32]) -> Vec<f32> {
        self.act_with(obs, None, false)
    }

    /// A sample of the policy whose mean [`act`](Self::act) gives as deterministic (the
    /// averaged actor when the agent keeps one), squashed from the caller's standard-normal
    /// draws `noise` (one per action dimension). The agent's own random stream is untouched,
    /// so acting this way during training does not change what it learns.
    pub fn act_sampled(&mut self, obs: &[f32], noise: &[f32]) -> Vec<f32> {
        assert_eq!(noise.len(), self.action_size, "noise size");
        let averaged = self.average.is_some();
        self.act_with(obs, Some(noise.to_vec()), averaged)
    }

    fn act_with(&mut self, obs: &[f32], noise: Option<Vec<f32>>, averaged: bool) -> Vec<f32> {
        assert_eq!(obs.len(), self.obs_size, "observation size");
        let device = self.device.clone();
        let inner_device = device.clone();
        let x = Tensor::<B::InnerBackend, 2>::from_data(
            TensorData::new(obs.to_vec(), [1, self.obs_size]),
            &inner_device,
        );
        let (lo, hi) = (self.config.log_std_min, self.config.log_std_max);
        let action_size = self.action_size;
        let (mean, log_std) = match self.average.as_ref().filter(|_| averaged) {
            Some(average) => average.forward(x),
            None => self.policy().forward(x),
        };
        let action = match noise {
            None => mean.tanh(),
            Some(eps) => {
                let eps = Tensor::from_data(TensorData::new(eps, [1, action_size]), &inner_device);
                sample_squashed(mean, log_std.clamp(lo, hi), eps).0
            }
        };
        action.into_data().to_vec::<f32>().unwrap_or_default()
    }

    /// One SAC gradient step on `batch` (SB3 `SAC.train`, one iteration of its loop):
    /// entropy coefficient, critics, actor, targets, in SB3's order. The losses of the step
    /// use α from before its update, as SB3's do.
    pub fn update(&mut self, batch: &Batch) -> UpdateStats {
        let step = self.step_inputs(batch);
        let alpha = self.alpha();
        let policy = self.sample_policy(&step);
        let mean_log_prob = policy.mean_log_prob;
        let entropy_coef_loss = self.update_entropy(mean_log_prob);
        let critic_loss = self.update_critics(&step, alpha);
        let actor_loss = self.update_actor(step, policy, alpha);
        self.soft_update_targets();
        UpdateStats {
            critic_loss,
            actor_loss,
            entropy_coef_loss,
            alpha,
            entropy: -mean_log_prob,
        }
    }

    /// A gradient step of the critics (and their targets) alone: actor and entropy
    /// coefficient stay as they are (`actor_loss`, `entropy_coef_loss` and `entropy` are NaN).
    /// Fine-tuning on a new robot starts with these, so the actor is first steered by a critic
    /// that has seen the new robot; which steps are critic-only is the training loop's call.
    pub fn update_critic(&mut self, batch: &Batch) -> UpdateStats {
        let step = self.step_inputs(batch);
        let alpha = self.alpha();
        let critic_loss = self.update_critics(&step, alpha);
        self.soft_update_targets();
        UpdateStats {
            critic_loss,
            actor_loss: f32::NAN,
            entropy_coef_loss: f32::NAN,
            alpha,
            entropy: f32::NAN,
        }
    }

    /// The batch as tensors, and the step's two noise draws (policy, then next state). Both are
    /// drawn whichever parts of the update run, so the noise stream does not depend on them.
    fn step_inputs(&mut self, batch: &Batch) -> StepInputs<B> {
        let n = batch.size;
        let (o, a) = (self.obs_size, self.action_size);
        let device = self.device.clone();
        let inner = |v: &[f32], cols: usize| {
            Tensor::<B::InnerBackend, 2>::from_data(TensorData::new(v.to_vec(), [n, cols]), &device)
        };
        let demo_rows: Vec<i64> = (0..n)
            .filter(|&i| batch.demo.get(i).is_some_and(|&d| d > 0.0))
            .map(|i| i as i64)
            .collect();
        let cloning = self.config.bc_weight > 0.0 && !demo_rows.is_empty();
        let rows = demo_rows.len();
        StepInputs {
            obs: Tensor::from_data(TensorData::new(batch.obs.clone(), [n, o]), &device),
            actions: Tensor::from_data(TensorData::new(batch.actions.clone(), [n, a]), &device),
            next_obs: inner(&batch.next_obs, o),
            rewards: inner(&batch.rewards, 1),
            terminated: inner(&batch.terminated, 1),
            horizon_discount: inner(&batch.horizon_discount, 1),
            demo_rows: cloning
                .then(|| Tensor::from_data(TensorData::new(demo_rows, [rows]), &device)),
            noise_pi: self.noise::<B>(n, &device),
            noise_next: self.noise::<B::InnerBackend>(n, &device),
        }
    }

    /// Reparameterized actions of the current policy, graph kept for the actor loss. Only a
    /// full step builds it: a graph that never reaches `backward` is never freed by Burn's
    /// autodiff (measured: a fine-tune slowed from 40 to 9 steps/s).
    fn sample_policy(&mut self, step: &StepInputs<B>) -> PolicySample<B> {
        let (lo, hi) = (self.config.log_std_min, self.config.log_std_max);
        let (mean, log_std) = self.actor.forward(step.obs.clone());
        let deterministic =
            (step.demo_rows.as_ref()).map(|rows| mean.clone().select(0, rows.clone()).tanh());
        let anchored = (self.config.policy_anchor_weight > 0.0 && self.average.is_some())
            .then(|| mean.clone().tanh());
        let (actions, log_prob) =
            sample_squashed(mean, log_std.clamp(lo, hi), step.noise_pi.clone());
        let mean_log_prob = log_prob.clone().inner().mean().into_scalar().elem::<f32>();
        PolicySample {
            actions,
            log_prob,
            deterministic,
            anchored,
            mean_log_prob,
        }
    }

    /// Adam on log α with the detached mean log-probability; returns the loss at the α the
    /// step started from.
    fn update_entropy(&mut self, mean_log_prob: f32) -> f32 {
        let target_entropy = self.config.target_entropy(self.action_size);
        let loss = entropy_coef_loss(self.log_alpha, mean_log_prob, target_entropy);
        let grad = entropy_coef_grad(mean_log_prob, target_entropy);
        let (lr, eps) = (self.config.entropy_lr, self.config.adam_eps as f64);
        self.alpha_optim.step(&mut self.log_alpha, grad, lr, eps);
        loss
    }

    /// Critic step toward the soft Bellman target (or, with `mean_action_targets`, the target
    /// at the mean action), which is computed entirely on the inner backend (SB3
    /// `th.no_grad()`); returns the critic loss. The next-state noise is drawn either way.
    fn update_critics(&mut self, step: &StepInputs<B>, alpha: f32) -> f32 {
        let (lo, hi) = (self.config.log_std_min, self.config.log_std_max);
        let (next_mean, next_log_std) = self.actor.valid().forward(step.next_obs.clone());
        let (next_actions, next_log_prob) = if self.config.mean_action_targets {
            let rows = next_mean.dims()[0];
            let no_entropy = Tensor::zeros([rows, 1], &next_mean.device());
            (next_mean.tanh(), no_entropy)
        } else {
            sample_squashed(
                next_mean,
                next_log_std.clamp(lo, hi),
                step.noise_next.clone(),
            )
        };
        let next_q = self.target.min_q(step.next_obs.clone(), next_actions);
        let target_q = soft_target(
            step.rewards.clone(),
            step.terminated.clone(),
            step.horizon_discount.clone(),
            next_q,
            next_log_prob,
            self.config.gamma,
            alpha,
        );
        let q = self.critic.forward(step.obs.clone(), step.actions.clone());
        let loss = critic_loss(q, Tensor::from_inner(target_q));
        let loss_value: f32 = loss.clone().inner().into_scalar().elem::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &*self.critic);
        let (optim, lr) = (&mut self.critic_optim, self.config.critic_lr);
        self.critic
            .replace_with(|critic| optim.step(lr, critic, grads));
        loss_value
    }

    /// Actor step through the updated critics (SB3 evaluates them after the critic step),
    /// plus the behaviour-cloning term when the batch has demonstrations; returns the loss.
    /// `no_grad()` makes the critic weights constants: the gradient reaches the actions, and no
    /// critic weight gradients are built (measured: ~4 ms saved, docs/performance.md).
    fn update_actor(&mut self, step: StepInputs<B>, policy: PolicySample<B>, alpha: f32) -> f32 {
        let frozen = self.critic.clone().no_grad();
        let min_q_pi = frozen.min_q(step.obs.clone(), policy.actions);
        let mut loss = actor_loss(policy.log_prob, min_q_pi.clone(), alpha);
        if let Some(online) = policy.anchored {
            loss = loss + self.anchor_term(&step.obs, online, &min_q_pi);
        }
        if let (Some(pi), Some(rows)) = (policy.deterministic, step.demo_rows) {
            loss = loss + self.cloning_term(&frozen, step.obs, step.actions, pi, min_q_pi, rows);
        }
        let loss_value: f32 = loss.clone().inner().into_scalar().elem::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &*self.actor);
        let (optim, lr) = (
            &mut self.actor_optim,
            self.config.actor_lr * self.actor_lr_scale,
        );
        self.actor
            .replace_with(|actor| optim.step(lr, actor, grads));
        self.policy = None;
        self.update_average();
        loss_value
    }

    /// `θ̄ ← (1 − τ)·θ̄ + τ·θ` for the averaged actor, if there is one.
    fn update_average(&mut self) {
        let Some(average) = self.average.take() else {
            return;
        };
        let tau = self.config.policy_average_tau;
        let (average, missing) = soft_update_inner(average, self.policy(), tau);
        debug_assert_eq!(missing, 0, "averaged and online actor parameter ids differ");
        self.average = Some(average);
    }

    /// The proximal term toward the averaged actor: the squared distance of the online and
    /// averaged mean actions on every batch state, weighted like the cloning term.
    fn anchor_term(
        &self,
        obs: &Tensor<B, 2>,
        online: Tensor<B, 2>,
        min_q_pi: &Tensor<B, 2>,
    ) -> Tensor<B, 1> {
        let Some(average) = self.average.as_ref() else {
            return Tensor::zeros([1], &self.device);
        };
        let anchor = Tensor::from_inner(average.forward(obs.clone().inner()).0.tanh());
        let every_row = Tensor::ones([online.dims()[0], 1], &self.device);
        let scale: f32 = min_q_pi
            .clone()
            .inner()
            .abs()
            .mean()
            .into_scalar()
            .elem::<f32>();
        bc_loss(online, anchor, every_row)
            .mul_scalar(self.config.policy_anchor_weight * scale.max(1e-3))
    }

    /// Q-filtered behaviour cloning (Nair et al. 2018): clone a demonstration only where the
    /// critic rates its action above the policy's, weighted like TD3+BC by the batch's mean |Q|.
    /// The filter's critic pass runs on the demonstration rows alone (a quarter of the batch).
    fn cloning_term(
        &self,
        frozen: &TwinCritic<B>,
        obs: Tensor<B, 2>,
        actions: Tensor<B, 2>,
        policy_action: Tensor<B, 2>,
        min_q_pi: Tensor<B, 2>,
        rows: Tensor<B, 1, Int>,
    ) -> Tensor<B, 1> {
        let demo_actions = actions.select(0, rows.clone());
        let q_demo = frozen
            .min_q(obs.select(0, rows.clone()), demo_actions.clone())
            .inner();
        let q_pi = min_q_pi.inner();
        let q_pi_demo = q_pi.clone().select(0, rows.inner());
        let mask = Tensor::from_inner(q_demo.greater(q_pi_demo).float());
        let scale: f32 = q_pi.abs().mean().into_scalar().elem::<f32>();
        bc_loss(policy_action, demo_actions, mask)
            .mul_scalar(self.config.bc_weight * scale.max(1e-3))
    }

    /// Polyak averaging of the target critics toward the critics (SB3
    /// `target_update_interval` = 1). Both come from one module, so no parameter is missing.
    fn soft_update_targets(&mut self) {
        let (critic, tau) = (&*self.critic, self.config.tau);
        self.target.replace_with(|target| {
            let (target, missing) = soft_update::<B, TwinCritic<B>>(target, critic, tau);
            debug_assert_eq!(missing, 0, "target and critic parameters match by id");
            target
        });
    }
}

/// A module that optimizer steps take by value and give back: `replace_with` moves it out and
/// puts the result in, so no stand-in module has to be built for the time between.
pub(crate) struct Slot<M>(Option<M>);

impl<M> Slot<M> {
    pub(crate) fn new(module: M) -> Self {
        Self(Some(module))
    }

    /// Replace the module by `f(module)`.
    pub(crate) fn replace_with(&mut self, f: impl FnOnce(M) -> M) {
        let module = self
            .0
            .take()
            .unwrap_or_else(|| unreachable!("a slot is never left empty"));
        self.0 = Some(f(module));
    }
}

impl<M> std::ops::Deref for Slot<M> {
    type Target = M;
    fn deref(&self) -> &M {
        // Only `replace_with` empties the slot, and it refills it before returning.
        self.0
            .as_ref()
            .unwrap_or_else(|| unreachable!("a slot is never left empty"))
    }
}
