//! The error type of `dail-common`. Every message is one line that names the file, key or
//! service at fault.

/// Errors raised by configuration, wire validation and transport.
#[derive(Debug, thiserror::Error)]
pub enum CommonError {
    /// A configuration value is missing, unknown, of the wrong type or out of range.
    #[error("{origin}: {msg}")]
    Config {
        /// File (or "config") the problem came from.
        origin: String,
        /// What is wrong, naming the key.
        msg: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {msg}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        msg: String,
    },
    /// iceoryx2 refused to create or open a node, service or port.
    #[error("transport: {what}: {msg}")]
    Transport {
        /// What was being built or used (names the service).
        what: String,
        /// iceoryx2's error.
        msg: String,
    },
    /// A received message does not belong to this run or has another layout.
    #[error("wire: {0}")]
    Wire(String),
    /// An environment id that is not registered.
    #[error(transparent)]
    UnknownEnv(#[from] crate::env_spec::UnknownEnv),
    /// A network shape mismatch.
    #[error(transparent)]
    Nn(#[from] crate::nn::NnError),
}

impl CommonError {
    /// Wraps an iceoryx2 error with the name of what was being done.
    pub fn transport(what: impl Into<String>, err: impl std::fmt::Debug) -> Self {
        CommonError::Transport {
            what: what.into(),
            msg: format!("{err:?}"),
        }
    }
}
