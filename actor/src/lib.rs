//! Actor side of DAIL-GAN: environments and the rollout worker.
pub mod env;
