//! pegrl: Soft Actor-Critic peg-in-hole insertion through an adaptive hybrid motion/force
//! controller on simulated UR5e and Franka Panda arms (MuJoCo), with cross-robot transfer.

pub mod env;
pub mod error;

pub use env::{Environment, Outcome, Step};
pub use error::{Error, Result};
pub mod classic;
pub mod sac;
pub mod study;
