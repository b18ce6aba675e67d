//! The error type of `dail-learner`.

/// Errors of the learner process.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// Configuration, transport or wire problems.
    #[error(transparent)]
    Common(#[from] dail_common::CommonError),
    /// A run file could not be read or written.
    #[error("{path}: {msg}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        msg: String,
    },
    /// Demonstrations are missing or invalid.
    #[error("{0}")]
    Demos(String),
    /// An algorithm cannot run on the data it was given.
    #[error("{0}")]
    Algorithm(String),
    /// A checkpoint could not be written, read or restored.
    #[error("{0}")]
    Checkpoint(String),
    /// Actors did not join in time.
    #[error("only {joined} of {expected} actors joined within {secs} s (did an actor process fail to start?)")]
    ActorsMissing {
        /// Actors seen.
        joined: usize,
        /// Actors expected.
        expected: usize,
        /// Seconds waited.
        secs: u64,
    },
    /// Every actor went silent.
    #[error("no live actor for {secs} s: all actors died or stopped")]
    NoActors {
        /// Seconds without a live actor.
        secs: u64,
    },
}

impl LearnerError {
    /// An I/O error on `path`.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        LearnerError::Io {
            path: path.display().to_string(),
            msg: e.to_string(),
        }
    }
}
