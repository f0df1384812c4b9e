//! pegrl: Soft Actor-Critic peg-in-hole insertion through an adaptive hybrid motion/force
//! controller on simulated UR5e and Franka Panda arms (MuJoCo), with cross-robot transfer.
//!
//! - [`sim`]: the MuJoCo task (models, scene, physics, controller, IK, environment, scripts);
//! - [`sac`]: Soft Actor-Critic in Burn (networks, losses, buffer, agent, checkpoints);
//! - [`classic`]: Pendulum, to validate the learner on a known task;
//! - [`study`]: the training loop, recipes and their driver, evaluation, the transfer
//!   scenarios, reports and plots.
//!
//! The learner only sees [`Environment`], so it never depends on MuJoCo.

// The global allocator (mimalloc) is the binary's choice: `src/main.rs`.
#![warn(clippy::too_many_lines)]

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
