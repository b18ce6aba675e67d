//! Integration tests: every module but `architecture` (which reads the tree) launches the real
//! `dail` binary.
mod adroit;
mod architecture;
mod bad_input;
mod bench;
mod checkpoints;
mod cli_help;
mod dmc;
mod env_replay;
mod evaluation;
mod fault_injection;
mod isolation;
mod link;
mod outputs;
mod progress;
mod scaling;
mod torch_checkpoint;
mod train;
