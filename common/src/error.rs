//! The error type of `dail-common`. Every message is one line that names the file, key or
//! service at fault; an underlying error (the OS's, the TOML parser's) is kept as the
//! [`std::error::Error::source`], which the `dail` binary prints after it.

/// Errors raised by configuration, wire validation and transport.
#[derive(Debug, thiserror::Error)]
pub enum CommonError {
    /// A configuration value is missing, unknown or out of range (no underlying error: `msg`
    /// says what is wrong).
    #[error("{origin}: {msg}")]
    Config {
        /// File (or "config") the problem came from.
        origin: String,
        /// What is wrong, naming the key.
        msg: String,
    },
    /// A configuration file is not valid TOML, or its values do not fit the config's types.
    #[error("{origin}")]
    Toml {
        /// File (or "config") the problem came from.
        origin: String,
        /// The parser's error (names the key, line and column).
        #[source]
        source: toml::de::Error,
    },
    /// A configuration could not be written as TOML.
    #[error("{what}: cannot write as TOML")]
    TomlWrite {
        /// What was being written.
        what: String,
        /// The serialiser's error.
        #[source]
        source: toml::ser::Error,
    },
    /// A file could not be read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// iceoryx2 refused to create or open a node, service or port.
    #[error("transport: {what}: {msg}")]
    Transport {
        /// What was being built or used (names the service).
        what: String,
        /// iceoryx2's error.
        msg: String,
    },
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

/// An error and its sources as one line, `outer: cause: root cause` (what the `dail` binary
/// prints), for the places that must keep an error as text, such as a log line.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut parts = vec![crate::config::one_line(&e.to_string())];
    let mut cur = e.source();
    while let Some(c) = cur {
        parts.push(crate::config::one_line(&c.to_string()));
        cur = c.source();
    }
    parts.join(": ")
}
