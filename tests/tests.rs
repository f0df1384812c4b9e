//! pegrl's integration tests: one binary, one module per concern.

mod sim_models;
mod probe;
mod probe2;
