//! Integration tests: every module launches the real `dail` binary.
mod bad_input;
mod checkpoints;
mod env_replay;
mod fault_injection;
mod isolation;
mod scaling;
mod train;
