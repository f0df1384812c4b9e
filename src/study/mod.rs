//! The study: the training loop and evaluation over any [`crate::Environment`], training
//! recipes and their driver, the paper's transfer scenarios and their report, robustness,
//! the benchmarks (arms and Pendulum), traces, media and plots.

pub mod bench;
pub mod collect;
pub mod driver;
pub mod dynamics;
pub mod escape;
pub mod eval;
pub mod heatmap;
pub mod media;
pub mod pendulum;
pub mod pick;
pub mod plots;
pub mod recipe;
pub mod report;
pub mod robustness;
pub mod run_files;
pub mod scenarios;
pub mod seeds;
pub mod stats;
pub mod trace;
pub mod trace_plot;
pub mod train;
