//! pegrl: Soft Actor-Critic peg-in-hole insertion through an adaptive hybrid motion/force
//! controller on simulated UR5e and Franka Panda arms (MuJoCo), with cross-robot transfer.
//!
//! - [`sim`]: the MuJoCo task (models, scene, physics, controller, IK, environment, scripts);
//! - [`sac`]: Soft Actor-Critic in Burn (networks, losses, buffer, agent, checkpoints);
//! - [`classic`]: Pendulum, to validate the learner on a known task;
//! - [`study`]: training and evaluation drivers, the transfer scenarios, reports and plots.
//!
//! The learner only sees [`Environment`], so it never depends on MuJoCo.

/// mimalloc as the global allocator: a SAC step allocates and frees hundreds of tensors of
/// 0.1–1 MB, which glibc's malloc serves with fresh pages (page faults) far more often
/// (measured side by side: 14.0–14.5 ms → 12.7–13.1 ms per gradient step).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

pub mod classic;
pub mod config;
pub mod durable;
pub mod env;
pub mod error;
pub mod sac;
pub mod sim;
pub mod study;

pub use env::{Environment, Outcome, Policy, Step};
pub use error::{Error, Result};
