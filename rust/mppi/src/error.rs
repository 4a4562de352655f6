//! Errors of the controller and of the traits it calls.

/// Boxed error returned by a [`crate::Dynamics`] or [`crate::Cost`] implementation.
///
/// Implementations live in other crates (Lua costs, remote models), so their
/// errors travel as trait objects and keep their own messages.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Everything that can go wrong in `hetbo-mppi`.
#[derive(Debug, thiserror::Error)]
pub enum MppiError {
    /// A parameter is outside its domain (λ ≤ 0, σ_ε ≤ 0, M = 0, NaN, …).
    #[error("invalid MPPI parameter `{name}`: {reason}")]
    InvalidParam {
        /// Parameter name as the user writes it.
        name: &'static str,
        /// What is wrong with the value.
        reason: String,
    },
    /// Two pieces of data disagree on a dimension.
    #[error("dimension mismatch for {what}: expected {expected}, got {got}")]
    Dim {
        /// What was measured.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The rollout model failed.
    #[error("rollout model failed: {0}")]
    Dynamics(#[source] BoxError),
    /// The cost function failed.
    #[error("cost function failed: {0}")]
    Cost(#[source] BoxError),
    /// The cost returned a value that is not a finite number.
    #[error("cost function returned a non-finite value {value} for rollout {rollout}")]
    NonFiniteCost {
        /// Rollout index.
        rollout: usize,
        /// Offending value.
        value: f64,
    },
    /// A cost program that cannot be evaluated (see [`crate::expr::Program`]).
    #[error("invalid cost program: instruction {at}: {reason}")]
    InvalidProgram {
        /// Index of the offending instruction.
        at: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// An unknown built-in model name.
    #[error("unknown built-in model `{0}` (known: pendulum, cartpole, acrobot, unicycle)")]
    UnknownModel(String),
}

/// Result alias of this crate.
pub type Result<T, E = MppiError> = std::result::Result<T, E>;
