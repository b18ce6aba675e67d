//! Shared pieces of DAIL-GAN.
pub mod nn;
