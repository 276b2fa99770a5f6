//! The crate's one error type.
//!
//! Every fallible operation in propel returns [`Result<T>`](Result). Variants carry
//! the numbers that went wrong so that a caller can act on them (raise the jitter,
//! fix a dimension, drop a bad data point) without parsing a message.

use thiserror::Error;

/// The error type of every fallible propel operation.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// Two objects that must agree in size do not.
    #[error("dimension mismatch in {context}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being checked (a node, a matrix, a data set).
        context: String,
        /// The size that was required.
        expected: usize,
        /// The size that was supplied.
        got: usize,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("non-finite value {value} in {context} at index {index}")]
    NonFinite {
        /// What held the value.
        context: String,
        /// The flat (column-major) index of the first offending entry.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A matrix that must be symmetric is not.
    #[error("{context} is not symmetric: |A - A^T| reaches {max_asymmetry}")]
    NotSymmetric {
        /// What held the matrix.
        context: String,
        /// The largest absolute difference between mirrored entries.
        max_asymmetry: f64,
    },
    /// A covariance has a negative eigenvalue beyond rounding.
    #[error("{context} is not positive semi-definite: smallest eigenvalue {min_eigenvalue}")]
    NotPositiveSemiDefinite {
        /// What held the matrix.
        context: String,
        /// The smallest eigenvalue found.
        min_eigenvalue: f64,
    },
    /// A Cholesky factorisation failed even after jitter escalation.
    #[error("{context}: Cholesky failed at pivot {pivot} after adding jitter up to {jitter_tried}")]
    NotPositiveDefinite {
        /// What was being factorised.
        context: String,
        /// The index of the pivot that failed in the last attempt.
        pivot: usize,
        /// The largest diagonal jitter that was tried.
        jitter_tried: f64,
    },
    /// An argument is outside the values the operation accepts.
    #[error("invalid argument {name}: {reason}")]
    InvalidArgument {
        /// The argument.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A graph is malformed: a dangling or unused port, a missing cost or next state,
    /// a duplicate or unknown node name.
    #[error("graph error at {node}: {reason}")]
    Graph {
        /// The node (or graph element) concerned.
        node: String,
        /// What is wrong.
        reason: String,
    },
    /// No strategy in the preference list is supported by a node.
    #[error("node {node} supports none of the strategies {requested}: {missing}")]
    UnsupportedStrategy {
        /// The node.
        node: String,
        /// The strategies that were asked for.
        requested: String,
        /// What the node lacks.
        missing: String,
    },
    /// A node failed numerically during a rollout.
    #[error("node {node} at step {step}: {source}")]
    Rollout {
        /// The node that failed.
        node: String,
        /// The time step (1-based).
        step: usize,
        /// The underlying error.
        source: Box<Error>,
    },
    /// An optimiser failed or produced unusable numbers.
    #[error("optimisation failed: {reason}")]
    Optimisation {
        /// What went wrong.
        reason: String,
    },
    /// A data file could not be read or parsed.
    #[error("cannot load {path}: {reason}")]
    Load {
        /// The file.
        path: String,
        /// Why it failed.
        reason: String,
    },
    /// A check of the testing kit found an entry outside its tolerance
    /// (`propel::testing`, feature `testing`).
    #[error(
        "{check} failed at {what}: got {got}, want {want} (error {error:.3e} > tolerance \
         {tolerance:.3e}){}",
        seed_note(.seed)
    )]
    CheckFailed {
        /// The check and the node or graph it ran on.
        check: String,
        /// The worst entry.
        what: String,
        /// Its value.
        got: f64,
        /// The reference value.
        want: f64,
        /// |got − want|.
        error: f64,
        /// The error allowed there.
        tolerance: f64,
        /// The seed that reproduces the case, where the check drew random numbers.
        seed: Option<u64>,
    },
    /// A checkpoint was written in another format than this propel reads (by another
    /// version of it).
    #[error("{path} is in checkpoint format {found}; this propel reads format {expected}")]
    CheckpointFormat {
        /// The file.
        path: String,
        /// Its format (0: written before checkpoints carried one).
        found: u32,
        /// The format this propel reads and writes.
        expected: u32,
    },
    /// A file (a checkpoint, a report) could not be written.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The file or folder.
        path: String,
        /// Why it failed.
        reason: String,
    },
}

/// ", seed N" for a check that drew random numbers.
fn seed_note(seed: &Option<u64>) -> String {
    seed.map(|s| format!(", seed {s}")).unwrap_or_default()
}

/// The result type of every fallible propel operation.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Shorthand for [`Error::DimensionMismatch`].
    pub fn dims(context: impl Into<String>, expected: usize, got: usize) -> Self {
        Error::DimensionMismatch {
            context: context.into(),
            expected,
            got,
        }
    }

    /// Shorthand for [`Error::InvalidArgument`].
    pub fn invalid(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidArgument {
            name: name.into(),
            reason: reason.into(),
        }
    }
}
