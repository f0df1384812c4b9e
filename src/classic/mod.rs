//! Classic-control tasks for validating the learner on a task with published figures
//! ([`Pendulum`]; the benchmark that trains on it is `study::pendulum`).

pub mod pendulum;

pub use pendulum::Pendulum;
