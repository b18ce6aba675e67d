//! Actor side of DAIL-GAN: environments, the rollout worker and deterministic evaluation.
//!
//! - [`env`](mod@env): CartPole-v1, Acrobot-v1 and Pendulum-v1 exactly as Gymnasium 1.x defines them;
//! - [`worker`]: the actor process — env copies, batched policy forward, fragments into shared
//!   memory, weights from the learner;
//! - [`eval`]: deterministic evaluation episodes;
//! - [`expert`]: expert demonstrations (successful episodes only);
//! - [`seeding`]: the per-actor, per-env random streams.
//!
//! Architecture Invariant: the actor never updates a network; it only loads weights it receives.
pub mod env;
pub mod error;
pub mod eval;
pub mod expert;
pub mod seeding;
pub mod worker;

use dail_common::config::Config;
use dail_common::nn::Activation;
use dail_common::policy::{ActionHead, Policy};
use dail_common::transport::TransportSpec;

pub use error::ActorError;

use crate::env::{env_spec, ActionSpace, AdroitDomain, EnvSpec};

/// The physics of a run's learner domain (`[learner_domain]`): every env an actor steps and
/// every evaluation is built with it.
pub fn learner_domain(cfg: &Config) -> AdroitDomain {
    (&cfg.learner_domain).into()
}

/// The physics of a run's expert domain (`[expert_domain]`), where demonstrations come from.
pub fn expert_domain(cfg: &Config) -> AdroitDomain {
    (&cfg.expert_domain).into()
}

/// The action head matching an env's action space.
pub fn action_head(spec: &EnvSpec) -> ActionHead {
    match &spec.action_space {
        ActionSpace::Discrete(n) => ActionHead::Categorical { n: *n },
        ActionSpace::Box { low, .. } => ActionHead::Gaussian { dim: low.len() },
    }
}

/// The policy architecture of a run for an env (learner and actors build the same one).
pub fn policy_for(cfg: &Config, spec: &EnvSpec, rng: &mut impl rand::Rng) -> Policy {
    let act: Activation = cfg.policy.activation;
    Policy::new(
        spec.obs_dim,
        action_head(spec),
        &cfg.policy.hidden,
        act,
        cfg.policy.log_std_init,
        rng,
    )
}

/// The transport settings of a run (identical in every process of it).
pub fn transport_spec(cfg: &Config, run_id: &str) -> Result<TransportSpec, ActorError> {
    let spec = env_spec(cfg.env_id())?;
    Ok(TransportSpec {
        run_id: run_id.to_string(),
        task: cfg.task.clone(),
        obs_dim: spec.obs_dim,
        act_dim: spec.action_space.dim(),
        max_actors: cfg.transport.max_actors,
    })
}
