//! pegrl's one integration-test binary (`autotests = false`); modules per area.

mod sac_agent;
mod sac_checkpoint;
mod sac_train;
