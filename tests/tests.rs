//! pegrl's one integration-test binary (`autotests = false`); one module per concern.

mod backend;
mod bad_input;
mod cli_support;
mod crash;
mod escape;
mod render;
mod sac_adam;
mod sac_agent;
mod sac_checkpoint;
mod sac_train;
mod shipped;
mod sim_env;
mod sim_models;
mod sim_randomize;
mod study;
mod study_seeds;

/// The binary's allocator, so the tests that train time and behave as `pegrl` does.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
