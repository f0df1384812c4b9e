//! [`SacAgent`]: the actor, twin critics, target critics, entropy coefficient and their
//! optimizers, with `act` for one observation and `update` for one gradient step.
//!
//! The update follows SB3 `sac/sac.py` `SAC.train` step by step (α first, then critics, then
//! actor, then Polyak; same losses, same detach points), with the speed-ups measured in
//! `shared/notes/mujoco-rs-and-burn.md`: next actions and target critics on the inner backend
//! (no graph), the actor loss through a `no_grad()` copy of the critics (the gradient still
//! flows to the action, but no critic weight gradients are computed), Polyak in tensors.

use burn::module::{AutodiffModule, Module};
use burn::optim::adaptor::OptimizerAdaptor;
use burn::optim::{Adam, AdamConfig, GradientsParams, Optimizer};
use burn::tensor::backend::AutodiffBackend;
use burn::tensor::{ElementConversion, Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::buffer::Batch;
use super::config::SacConfig;
use super::distribution::sample_squashed;
use super::losses::{
    actor_loss, bc_loss, critic_loss, entropy_coef_grad, entropy_coef_loss, soft_target,
};
use super::networks::{Actor, TwinCritic};
use super::polyak::soft_update;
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

/// Soft Actor-Critic (Haarnoja et al. 2018, arXiv:1812.05905) for actions in [−1, 1]^n.
pub struct SacAgent<B: AutodiffBackend> {
    pub(crate) config: SacConfig,
    pub(crate) obs_size: usize,
    pub(crate) action_size: usize,
    pub(crate) actor: Actor<B>,
    pub(crate) critic: TwinCritic<B>,
    pub(crate) target: TwinCritic<B::InnerBackend>,
    pub(crate) actor_optim: OptimizerAdaptor<Adam, Actor<B>, B>,
    pub(crate) critic_optim: OptimizerAdaptor<Adam, TwinCritic<B>, B>,
    pub(crate) log_alpha: f32,
    pub(crate) alpha_optim: ScalarAdam,
    pub(crate) device: B::Device,
    /// Noise source for sampling (exploration and the update's reparameterization).
    rng: StdRng,
    /// Inner-backend copy of the actor for `act`, rebuilt after each update.
    policy: Option<Actor<B::InnerBackend>>,
    noise_buf: Vec<f32>,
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
        config.validate().map_err(Error::Invalid)?;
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
            &mut init_rng,
            device,
        );
        // Parameters are created eagerly (no lazy init), so the target is an exact copy with
        // the same parameter ids (SB3 `critic_target.load_state_dict(critic.state_dict())`).
        let target = critic.valid();
        let log_alpha = config.ent_coef_init.ln();
        let actor_optim = Self::adam(&config);
        let critic_optim = Self::adam(&config);
        Ok(Self {
            obs_size,
            action_size,
            actor,
            critic,
            target,
            actor_optim,
            critic_optim,
            log_alpha,
            alpha_optim: ScalarAdam::default(),
            device: device.clone(),
            rng: StdRng::seed_from_u64(seed ^ 0x5AC0_5AC0_5AC0_5AC0),
            policy: None,
            noise_buf: Vec::new(),
            config,
        })
    }

    pub(crate) fn adam<M: AutodiffModule<B>>(config: &SacConfig) -> OptimizerAdaptor<Adam, M, B> {
        AdamConfig::new().with_epsilon(config.adam_eps).init()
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
        config.validate().map_err(Error::Invalid)?;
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
        if config.adam_eps != self.config.adam_eps {
            self.config = config;
            self.reset_optimizers();
        } else {
            self.config = config;
        }
        Ok(())
    }

    fn noise<BB: burn::tensor::backend::Backend>(
        &mut self,
        rows: usize,
        device: &BB::Device,
    ) -> Tensor<BB, 2> {
        let n = rows * self.action_size;
        self.noise_buf.clear();
        self.noise_buf.extend((0..n).map(|_| {
            <StandardNormal as Distribution<f32>>::sample(&StandardNormal, &mut self.rng)
        }));
        Tensor::from_data(
            TensorData::new(self.noise_buf.clone(), [rows, self.action_size]),
            device,
        )
    }

    fn policy(&mut self) -> &Actor<B::InnerBackend> {
        if self.policy.is_none() {
            self.policy = Some(self.actor.valid());
        }
        // Just filled above.
        self.policy.as_ref().unwrap_or_else(|| unreachable!())
    }

    /// Action in [−1, 1]^n for one observation: `tanh(mean)` if `deterministic` (SB3
    /// `predict(deterministic=True)`), else a sample of the squashed Gaussian.
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> Vec<f32> {
        assert_eq!(obs.len(), self.obs_size, "observation size");
        let device = self.device.clone();
        let inner_device = device.clone();
        let x = Tensor::<B::InnerBackend, 2>::from_data(
            TensorData::new(obs.to_vec(), [1, self.obs_size]),
            &inner_device,
        );
        let (lo, hi) = (self.config.log_std_min, self.config.log_std_max);
        let noise = if deterministic {
            None
        } else {
            Some(self.noise::<B::InnerBackend>(1, &inner_device))
        };
        let (mean, log_std) = self.policy().forward(x);
        let action = match noise {
            None => mean.tanh(),
            Some(eps) => sample_squashed(mean, log_std.clamp(lo, hi), eps).0,
        };
        action.into_data().to_vec::<f32>().unwrap_or_default()
    }

    /// One SAC gradient step on `batch` (SB3 `SAC.train`, one iteration of its loop).
    pub fn update(&mut self, batch: &Batch) -> UpdateStats {
        self.update_parts(batch, true)
    }

    /// A gradient step of the critics (and their targets) alone: actor and entropy
    /// coefficient stay as they are. Fine-tuning on a new robot starts with these, so the
    /// actor is first steered by a critic that has seen the new robot (`actor_loss` is NaN).
    pub fn update_critic(&mut self, batch: &Batch) -> UpdateStats {
        self.update_parts(batch, false)
    }

    fn update_parts(&mut self, batch: &Batch, train_actor: bool) -> UpdateStats {
        let n = batch.size;
        let (o, a) = (self.obs_size, self.action_size);
        let device = self.device.clone();
        let inner_device = device.clone();
        let (lo, hi) = (self.config.log_std_min, self.config.log_std_max);
        let target_entropy = self.config.target_entropy(a);

        let obs = Tensor::<B, 2>::from_data(TensorData::new(batch.obs.clone(), [n, o]), &device);
        let actions =
            Tensor::<B, 2>::from_data(TensorData::new(batch.actions.clone(), [n, a]), &device);
        let next_obs = Tensor::<B::InnerBackend, 2>::from_data(
            TensorData::new(batch.next_obs.clone(), [n, o]),
            &inner_device,
        );
        let rewards = Tensor::<B::InnerBackend, 2>::from_data(
            TensorData::new(batch.rewards.clone(), [n, 1]),
            &inner_device,
        );
        let terminated = Tensor::<B::InnerBackend, 2>::from_data(
            TensorData::new(batch.terminated.clone(), [n, 1]),
            &inner_device,
        );
        let noise_pi = self.noise::<B>(n, &device);
        let noise_next = self.noise::<B::InnerBackend>(n, &inner_device);

        // 1. Reparameterized actions of the current policy (graph kept for the actor loss).
        //    Critic-only steps build no actor graph: one that never reaches `backward` is
        //    never freed by Burn's autodiff (measured: a fine-tune slowed from 40 to 9 steps/s).
        let cloning =
            train_actor && self.config.bc_weight > 0.0 && batch.demo.iter().any(|&d| d > 0.0);
        let policy = train_actor.then(|| {
            let (mean, log_std) = self.actor.forward(obs.clone());
            let policy_action = cloning.then(|| mean.clone().tanh());
            let (actions_pi, log_prob) = sample_squashed(mean, log_std.clamp(lo, hi), noise_pi);
            (actions_pi, log_prob, policy_action)
        });

        // 2. Entropy coefficient first, with the detached log-probabilities (SB3 order; the
        //    losses of this step use α before its update).
        let (log_alpha, alpha) = (self.log_alpha, self.log_alpha.exp());
        let mut mean_log_prob = f32::NAN;
        if let Some((_, log_prob, _)) = &policy {
            mean_log_prob = log_prob.clone().inner().mean().into_scalar().elem::<f32>();
            let grad = entropy_coef_grad(mean_log_prob, target_entropy);
            self.alpha_optim.step(
                &mut self.log_alpha,
                grad,
                self.config.entropy_lr,
                self.config.adam_eps as f64,
            );
        }

        // 3. Soft Bellman target, entirely on the inner backend (SB3 `th.no_grad()`).
        let actor_inner = self.actor.valid();
        let (next_mean, next_log_std) = actor_inner.forward(next_obs.clone());
        let (next_actions, next_log_prob) =
            sample_squashed(next_mean, next_log_std.clamp(lo, hi), noise_next);
        if policy.is_none() {
            mean_log_prob = next_log_prob.clone().mean().into_scalar().elem::<f32>();
        }
        let alpha_loss = entropy_coef_loss(log_alpha, mean_log_prob, target_entropy);
        let next_q = self.target.min_q(next_obs, next_actions);
        let target_q = soft_target(
            rewards,
            terminated,
            next_q,
            next_log_prob,
            self.config.gamma,
            alpha,
        );

        // 4. Critic step.
        let demo_actions = cloning.then(|| actions.clone());
        let q = self.critic.forward(obs.clone(), actions);
        let loss_c = critic_loss(q, Tensor::from_inner(target_q));
        let critic_loss_value: f32 = loss_c.clone().inner().into_scalar().elem::<f32>();
        let grads = GradientsParams::from_grads(loss_c.backward(), &self.critic);
        let placeholder = self.critic_placeholder();
        let critic = std::mem::replace(&mut self.critic, placeholder);
        self.critic = self.critic_optim.step(self.config.critic_lr, critic, grads);

        // 5. Actor step through the updated critics (SB3 evaluates them after the critic
        //    step). `no_grad()` makes the critic weights constants: the gradient reaches the
        //    actions, and no critic weight gradients are built (notes: ~4 ms saved).
        let actor_loss_value = match policy {
            Some((actions_pi, log_prob, policy_action)) => self.actor_step(
                obs,
                actions_pi,
                log_prob,
                alpha,
                policy_action,
                demo_actions,
                batch,
            ),
            None => f32::NAN,
        };

        // 6. Target critics (SB3 `target_update_interval` = 1).
        let placeholder = self.critic_placeholder().valid();
        let target = std::mem::replace(&mut self.target, placeholder);
        let (target, _missing) =
            soft_update::<B, TwinCritic<B>>(target, &self.critic, self.config.tau);
        self.target = target;

        UpdateStats {
            critic_loss: critic_loss_value,
            actor_loss: actor_loss_value,
            entropy_coef_loss: alpha_loss,
            alpha,
            entropy: -mean_log_prob,
        }
    }

    /// The actor's loss and optimizer step; returns the loss.
    #[allow(clippy::too_many_arguments)]
    fn actor_step(
        &mut self,
        obs: Tensor<B, 2>,
        actions_pi: Tensor<B, 2>,
        log_prob: Tensor<B, 2>,
        alpha: f32,
        policy_action: Option<Tensor<B, 2>>,
        demo_actions: Option<Tensor<B, 2>>,
        batch: &Batch,
    ) -> f32 {
        let n = batch.size;
        let inner_device = self.device.clone();
        let frozen = self.critic.clone().no_grad();
        let min_q_pi = frozen.min_q(obs.clone(), actions_pi);
        let mut loss_a = actor_loss(log_prob, min_q_pi.clone(), alpha);
        if let (Some(pi), Some(demo_actions)) = (policy_action, demo_actions) {
            // Clone a demonstration only where the critic rates its action above the
            // policy's (the Q-filter), weighted like TD3+BC by the batch's mean |Q|.
            let q_demo = frozen.min_q(obs, demo_actions.clone()).inner();
            let q_pi = min_q_pi.inner();
            let better = q_demo.greater(q_pi.clone()).float();
            let demo = Tensor::<B::InnerBackend, 2>::from_data(
                TensorData::new(batch.demo.clone(), [n, 1]),
                &inner_device,
            );
            let mask = Tensor::from_inner(better * demo);
            let scale: f32 = q_pi.abs().mean().into_scalar().elem::<f32>();
            let bc = bc_loss(pi, demo_actions, mask);
            loss_a = loss_a + bc.mul_scalar(self.config.bc_weight * scale.max(1e-3));
        }
        let actor_loss_value: f32 = loss_a.clone().inner().into_scalar().elem::<f32>();
        let grads = GradientsParams::from_grads(loss_a.backward(), &self.actor);
        let placeholder = self.actor_placeholder();
        let actor = std::mem::replace(&mut self.actor, placeholder);
        self.actor = self.actor_optim.step(self.config.actor_lr, actor, grads);
        self.policy = None;
        actor_loss_value
    }

    /// A tiny stand-in used while a module is moved through an optimizer step.
    fn critic_placeholder(&self) -> TwinCritic<B> {
        let mut rng = StdRng::seed_from_u64(0);
        TwinCritic::new(1, 1, &[1], &mut rng, &self.device)
    }
    fn actor_placeholder(&self) -> Actor<B> {
        let mut rng = StdRng::seed_from_u64(0);
        Actor::new(1, &[1], 1, &mut rng, &self.device)
    }

    /// Critic loss on `batch` without changing anything (for tests and diagnostics).
    pub fn critic_loss_on(&mut self, batch: &Batch) -> f32 {
        let n = batch.size;
        let (o, a) = (self.obs_size, self.action_size);
        let dev = self.device.clone();
        let t = |v: &Vec<f32>, cols: usize| {
            Tensor::<B::InnerBackend, 2>::from_data(TensorData::new(v.clone(), [n, cols]), &dev)
        };
        let (lo, hi) = (self.config.log_std_min, self.config.log_std_max);
        let noise = self.noise::<B::InnerBackend>(n, &dev);
        let actor = self.actor.valid();
        let (m, s) = actor.forward(t(&batch.next_obs, o));
        let (na, nlp) = sample_squashed(m, s.clamp(lo, hi), noise);
        let nq = self.target.min_q(t(&batch.next_obs, o), na);
        let y = soft_target(
            t(&batch.rewards, 1),
            t(&batch.terminated, 1),
            nq,
            nlp,
            self.config.gamma,
            self.alpha(),
        );
        let q = self
            .critic
            .valid()
            .forward(t(&batch.obs, o), t(&batch.actions, a));
        critic_loss(q, y).into_scalar().elem::<f32>()
    }
}
