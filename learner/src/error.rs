//! The error types of `dail-learner`: every error keeps what caused it as its source.

use dail_common::checkpoint::CheckpointError;
use dail_common::demos::DemoError;
use dail_common::nn::NnError;
use dail_common::torch_names::TorchNamesError;

use crate::dail_gan::StateMismatch;

/// Errors of the learner process.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// Configuration, transport or wire problems.
    #[error(transparent)]
    Common(#[from] dail_common::CommonError),
    /// A run file could not be read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong (an I/O, JSON or CSV error).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Demonstrations are missing or invalid.
    #[error("demonstrations{hint}")]
    Demos {
        /// How to make them, where that helps (or empty).
        hint: String,
        /// Why they could not be used.
        #[source]
        source: DemoError,
    },
    /// GWIL's expert trajectory cannot be made from the expert-domain demonstrations.
    #[error("gwil: {0}")]
    GwilExpert(String),
    /// GAMA-PA has too little data for its alignment.
    #[error(
        "gama-pa needs learner-domain transitions ({dynamics}), expert-domain transitions \
         ({expert}) and learner-domain alignment rows ({alignment}): raise run.total_env_steps"
    )]
    GamaPaData {
        /// Learner-domain transitions for the dynamics model.
        dynamics: usize,
        /// Expert-domain transition pairs.
        expert: usize,
        /// Learner-domain alignment rows.
        alignment: usize,
    },
    /// The run was stopped (SIGINT / SIGTERM) before its final evaluation.
    #[error(
        "stopped before the final evaluation: no summary written (resume the run to finish it)"
    )]
    NoFinalEvaluation,
    /// The value fit running beside collection died (a panic: a bug, since the fit's shapes
    /// are fixed by the config).
    #[error("the value fit running beside collection died")]
    ValueFitPanicked,
    /// A checkpoint could not be written or read.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// `--resume` found no checkpoint.
    #[error("no checkpoint in {dir} to resume from")]
    NoCheckpoint {
        /// The checkpoint folder.
        dir: String,
    },
    /// A valid checkpoint does not fit this run.
    #[error("checkpoint {path}")]
    Restore {
        /// The checkpoint file.
        path: String,
        /// What does not fit.
        #[source]
        source: RestoreError,
    },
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

/// Why a checkpoint cannot be restored into this run.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    /// A tensor the run needs is not in the file.
    #[error("tensor `{0}` missing")]
    MissingTensor(String),
    /// A metadata entry the run needs is missing or not a number.
    #[error("metadata `{0}` missing")]
    MissingMeta(String),
    /// The file's tensors do not describe this run's networks.
    #[error("{what}")]
    Layout {
        /// Which network.
        what: String,
        /// How they differ.
        #[source]
        source: TorchNamesError,
    },
    /// Parameters that do not fit a network.
    #[error("{what}")]
    Net {
        /// Which network.
        what: String,
        /// The shape error.
        #[source]
        source: NnError,
    },
    /// A metadata entry that does not parse.
    #[error("metadata `{what}`")]
    Json {
        /// Which entry.
        what: String,
        /// The parse error.
        #[source]
        source: serde_json::Error,
    },
    /// State of the wrong size for this run.
    #[error("{0} has the wrong length")]
    Shape(&'static str),
    /// DAIL-GAN's networks or statistics do not fit.
    #[error("DAIL-GAN state")]
    Gan(#[source] StateMismatch),
    /// Third-person DAIL-GAN's networks or statistics do not fit.
    #[error("third-person DAIL-GAN state")]
    Tp(#[source] StateMismatch),
}

impl LearnerError {
    /// An I/O (or encoding) error on `path`.
    pub fn io(
        path: &std::path::Path,
        e: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        LearnerError::Io {
            path: path.display().to_string(),
            source: e.into(),
        }
    }
}

/// Bad input to the optimal-transport solvers ([`crate::emd`], [`crate::gromov`]), or a
/// network simplex that ended without a plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    /// A structure matrix that is not square.
    #[error("{which} is {rows} x {cols}, not square")]
    NotSquare {
        /// Which matrix (`C1`, `C2`).
        which: &'static str,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
    },
    /// A matrix or weight vector with no entries.
    #[error("{0} is empty")]
    Empty(&'static str),
    /// Weights whose length does not fit the matrix.
    #[error("{which} has {got} weights, the matrix needs {expected}")]
    WeightLength {
        /// Which weights (`p`, `q`, `a`, `b`).
        which: &'static str,
        /// Length the matrix needs.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A negative weight.
    #[error("{which}[{index}] = {value} is negative")]
    NegativeWeight {
        /// Which weights.
        which: &'static str,
        /// Its index.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// Weights that do not sum to 1 (the Gromov–Wasserstein solvers).
    #[error("{which} sums to {sum}, not 1 (within {tol:e})")]
    NotNormalised {
        /// Which weights.
        which: &'static str,
        /// Their sum.
        sum: f64,
        /// The tolerance.
        tol: f64,
    },
    /// Weights of different total mass (exact optimal transport).
    #[error("a sums to {a}, b to {b}: not the same mass")]
    MassMismatch {
        /// Total of `a`.
        a: f64,
        /// Total of `b`.
        b: f64,
    },
    /// Weights with no mass (exact optimal transport).
    #[error("{0} has no mass")]
    ZeroMass(&'static str),
    /// A coupling whose shape does not fit the weights.
    #[error("the coupling is {rows} x {cols}, the weights need {expected_rows} x {expected_cols}")]
    PlanShape {
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
        /// `p.len()`.
        expected_rows: usize,
        /// `q.len()`.
        expected_cols: usize,
    },
    /// A NaN or infinite entry.
    #[error("{0} has a NaN or infinite entry")]
    NonFinite(&'static str),
    /// An entropic regularisation that is not a positive number.
    #[error("epsilon = {0} is not positive")]
    BadEpsilon(f64),
    /// A fused GW trade-off outside [0, 1].
    #[error("alpha = {0} is not in [0, 1]")]
    BadAlpha(f64),
    /// The network simplex found the problem infeasible or unbounded (round-off on valid
    /// input; POT returns a zero plan then, with a warning).
    #[error("network simplex: problem {0}")]
    Simplex(&'static str),
}
