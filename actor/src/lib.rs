//! Actor side of DAIL-GAN: environments, the rollout worker and deterministic evaluation.
//!
//! - [`env`](mod@env): CartPole-v1, Acrobot-v1 and Pendulum-v1 exactly as Gymnasium 1.x defines them;
//! - [`worker`]: the actor process — env copies, batched policy forward, fragments into shared
//!   memory, weights from the learner;
//! - [`eval`]: deterministic evaluation episodes;
//! - [`expert`]: expert demonstrations (successful episodes only);
//! - [`swingup_controller`], [`acrobot_planner`]: the hand-made experts of dm_control's pendulum
//!   and acrobot swing-ups;
//! - [`seeding`]: the per-actor, per-env random streams.
//!
//! Architecture Invariant: the actor never updates a network; it only loads weights it receives.
pub mod acrobot_planner;
pub mod env;
pub mod error;
pub mod eval;
pub mod expert;
pub mod swingup_controller;
pub mod worker;

use dail_common::config::Config;

pub use dail_common::seeding;
pub use error::ActorError;

use crate::env::AdroitDomain;

/// The physics of a run's learner domain (`[learner_domain]`): every env an actor steps and
/// every evaluation is built with it.
pub fn learner_domain(cfg: &Config) -> AdroitDomain {
    (&cfg.learner_domain).into()
}

/// The physics of a run's expert domain (`[expert_domain]`), where demonstrations come from.
pub fn expert_domain(cfg: &Config) -> AdroitDomain {
    (&cfg.expert_domain).into()
}
