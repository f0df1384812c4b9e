//! Soft Actor-Critic: config, networks, distribution, losses, replay buffer, Polyak update,
//! agent, checkpoints and the gradient-step benchmark. Only this folder imports Burn; it knows
//! nothing of MuJoCo.

pub mod adam;
pub mod agent;
pub mod bench;
pub mod buffer;
pub mod checkpoint;
pub mod config;
pub mod distribution;
pub mod losses;
pub mod networks;
pub mod normed_relu;
pub mod policy;
pub mod polyak;
pub mod pool;

pub use agent::{SacAgent, UpdateStats};
pub use buffer::{Batch, Horizon, ReplayBuffer, Transition};
pub use checkpoint::{CheckpointMeta, LoadOptions};
pub use config::SacConfig;
pub use networks::Backend;
pub use policy::{Deterministic, DeterministicAgent, OnlineMean};
