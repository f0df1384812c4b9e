//! pegrl's integration tests: one binary, one module per concern.

mod sim_env;
mod sim_models;
