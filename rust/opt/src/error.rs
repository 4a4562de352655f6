//! Error type of hetbo-opt.

use thiserror::Error;

/// Everything that can go wrong in hetbo-opt. Messages name the dimension,
/// field or tuner concerned so that a bad experiment script is easy to fix.
#[derive(Debug, Error)]
pub enum OptError {
    /// A search-space dimension is invalid.
    #[error("search space: dimension `{name}`: {reason}")]
    InvalidDim {
        /// Name of the dimension.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The search space as a whole is invalid (empty, duplicate names).
    #[error("search space: {0}")]
    InvalidSpace(String),
    /// A tuner configuration field is invalid.
    #[error("{tuner} config: `{field}`: {reason}")]
    InvalidConfig {
        /// Tuner kind (`bo`, `cmaes`, ...).
        tuner: &'static str,
        /// Offending field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An objective or a safety bound is invalid.
    #[error("{what}: {reason}")]
    InvalidRisk {
        /// Which setting (`objective quantile(q)`, `safety.probability`).
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A point has the wrong number of coordinates.
    #[error("point has {got} coordinates, the search space has {expected}")]
    DimMismatch {
        /// Dimension of the search space.
        expected: usize,
        /// Coordinates given.
        got: usize,
    },
    /// A coordinate is outside its bounds or not finite.
    #[error("coordinate `{name}` = {value} is outside [{lo}, {hi}] or not finite")]
    OutOfBounds {
        /// Dimension name.
        name: String,
        /// Value given.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// An integer dimension got a non-integer value.
    #[error("coordinate `{name}` = {value} must be an integer")]
    NotInteger {
        /// Dimension name.
        name: String,
        /// Value given.
        value: f64,
    },
    /// An observation is NaN or infinite.
    #[error("observation y = {0} is not finite")]
    NonFiniteY(f64),
    /// A point was told with no returns.
    #[error("a point was told with no returns (need at least one episode)")]
    NoReplicates,
    /// The grid has been fully enumerated.
    #[error("grid search exhausted: all {0} points have been asked")]
    Exhausted(usize),
    /// A numerical failure that could not be recovered.
    #[error("{0}")]
    Numerical(String),
    /// A noise model could not be learnt from its prior data.
    #[error("fitting the noise model to `{data}`: {error}")]
    Prior {
        /// Where the data came from.
        data: String,
        /// Why the fit failed.
        #[source]
        error: Box<OptError>,
    },
    /// The Gaussian process failed (fit or prediction).
    #[error("GP: {0}")]
    Gp(#[from] hetbo_gp::Error),
}

/// Result alias of hetbo-opt.
pub type Result<T> = std::result::Result<T, OptError>;
