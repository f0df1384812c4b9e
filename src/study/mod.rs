//! Training and evaluation drivers over any [`crate::Environment`].

pub mod eval;
pub mod train;
