//! A SAC agent as a [`Policy`] of the environment layer, so evaluation and the drivers act
//! through the trait and never name Burn.

use burn::tensor::backend::AutodiffBackend;

use super::SacAgent;
use crate::env::Policy;

/// The deterministic policy of a borrowed SAC agent, `tanh(mean)` (SB3
/// `predict(deterministic=True)`).
pub struct Deterministic<'a, B: AutodiffBackend>(pub &'a mut SacAgent<B>);

impl<B: AutodiffBackend> Policy for Deterministic<'_, B> {
    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        self.0.act(obs, true)
    }

    fn observation_size(&self) -> Option<usize> {
        Some(self.0.observation_size())
    }
}

/// The deterministic policy of an agent it owns (a loaded checkpoint).
pub struct DeterministicAgent<B: AutodiffBackend>(pub SacAgent<B>);

impl<B: AutodiffBackend> Policy for DeterministicAgent<B> {
    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        Deterministic(&mut self.0).act(obs)
    }

    fn observation_size(&self) -> Option<usize> {
        Some(self.0.observation_size())
    }
}

/// The online actor's deterministic policy, even when the agent's own deterministic policy is
/// its averaged actor (training logs both).
pub struct OnlineMean<'a, B: AutodiffBackend>(pub &'a mut SacAgent<B>);

impl<B: AutodiffBackend> Policy for OnlineMean<'_, B> {
    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        self.0.act_online_mean(obs)
    }

    fn observation_size(&self) -> Option<usize> {
        Some(self.0.observation_size())
    }
}
