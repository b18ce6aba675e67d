//! The error type of `dail-actor`.

use crate::env::EnvError;

/// Errors of environments, rollouts and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// An environment refused a request.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// Configuration, transport or wire problems.
    #[error(transparent)]
    Common(#[from] dail_common::CommonError),
    /// Demonstrations could not be collected.
    #[error("demos")]
    Demos(#[source] crate::expert::ExpertError),
    /// `dail demos --scripted` for an env without a hand-made expert.
    #[error(
        "no scripted expert for {0} (only dm_control/pendulum-swingup-v0 and \
         dm_control/acrobot-swingup-v0 have one)"
    )]
    NoScriptedExpert(String),
    /// Weights of the wrong shape or another run arrived.
    #[error("actor {actor}: {msg}")]
    BadWeights {
        /// Actor index.
        actor: usize,
        /// What was wrong.
        msg: String,
    },
}
