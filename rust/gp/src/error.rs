//! The crate's error type.

use crate::BoxError;

/// Errors of hetbo-gp. Each names what was wrong and where.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Input data is unusable (non-finite value, ragged rows, empty set).
    #[error("invalid data: {0}")]
    InvalidData(String),
    /// Fewer observations than the learning method needs.
    #[error("too few points: {n} observations for {needed} (needs at least {needed_points}) ")]
    TooFewPoints {
        /// Observations given.
        n: usize,
        /// What needs them, e.g. "7 free parameters".
        needed: String,
        /// Minimum number of observations.
        needed_points: usize,
    },
    /// A vector or point has the wrong length.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: String,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A model parameter is out of its domain (for instance a negative lengthscale).
    #[error("invalid parameter {name} = {value}: {why}")]
    InvalidParameter {
        /// Parameter name.
        name: String,
        /// Offending value.
        value: f64,
        /// Why it is rejected.
        why: String,
    },
    /// K + Σ stayed non positive-definite even with the largest allowed jitter.
    #[error(
        "covariance matrix not positive definite even with relative jitter {jitter:e} (n = {n})"
    )]
    NotPositiveDefinite {
        /// Largest relative jitter tried.
        jitter: f64,
        /// Matrix size.
        n: usize,
    },
    /// A user-supplied feature map failed or returned non-finite values.
    #[error("feature map failed at point {index}: {source}")]
    FeatureMap {
        /// Index of the point (or `usize::MAX` for a prediction point).
        index: usize,
        /// The map's own error.
        #[source]
        source: BoxError,
    },
    /// The noise model uses a custom feature map and no features were supplied.
    #[error("the noise model uses a custom feature map: {0}")]
    FeatureMapRequired(String),
    /// Every restart of the hyperparameter optimiser failed.
    #[error("hyperparameter optimisation failed: {0}")]
    Optimisation(String),
}

/// Result alias of hetbo-gp.
pub type Result<T> = std::result::Result<T, Error>;
