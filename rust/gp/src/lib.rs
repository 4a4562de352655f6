//! # hetbo-gp
//!
//! Gaussian processes with heteroscedastic noise σ_ν(x) = z·exp(βᵀφ(x)) + ζ
//! (paper §III-C, §IV-B).

#![warn(missing_docs)]

/// Boxed error of a user-supplied feature map (for instance a Lua function).
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A noise feature map φ: X → R^m, as in σ_ν(x) = z·exp(βᵀφ(x)) + ζ.
///
/// One required pair of methods; a Lua function implements it in
/// `hetbo-script`. It need not be `Send` or `Sync` (a Lua state is neither).
pub trait FeatureMap {
    /// Number of features m.
    fn dim(&self) -> usize;
    /// Writes φ(x) into `out` (length [`FeatureMap::dim`]). `x` is in the
    /// search space's own units.
    fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<(), BoxError>;
}
