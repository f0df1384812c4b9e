//! The study: training runs, evaluation, the paper's scenarios, reports and plots.

pub mod plots;
