//! The simulated task: robot kinematics, MJCF composition, MuJoCo physics, the hybrid
//! controller, IK, the peg-in-hole environment and offscreen pictures of it.

pub mod bench;
pub mod controller;
pub mod env;
pub mod ik;
pub mod kinematics;
pub mod mjlog;
pub mod physics;
pub mod render;
pub mod scene;
pub mod scripted;
pub mod task;

pub use env::PegInHoleEnv;
