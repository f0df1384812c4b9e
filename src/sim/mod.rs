//! The simulated task: robot kinematics, MJCF composition, MuJoCo physics, the hybrid
//! controller, IK and the peg-in-hole environment.

pub mod bench;
pub mod controller;
pub mod env;
pub mod ik;
pub mod kinematics;
pub mod mjlog;
pub mod physics;
pub mod scene;
pub mod scripted;
pub mod task;

pub use env::PegInHoleEnv;
