//! The study: training and evaluation drivers over any [`crate::Environment`], the paper's
//! transfer scenarios, the benchmark, reports and plots.

pub mod bench;
pub mod dynamics;
pub mod eval;
pub mod heatmap;
pub mod media;
pub mod plots;
pub mod robustness;
pub mod run_files;
pub mod scenarios;
pub mod stats;
pub mod trace;
pub mod trace_plot;
pub mod train;
