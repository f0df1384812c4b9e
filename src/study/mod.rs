//! The study: training and evaluation drivers over any [`crate::Environment`], the paper's
//! transfer scenarios, reports and plots.

pub mod eval;
pub mod plots;
pub mod train;
