//! Observation-noise models: homoscedastic σ_n, and the paper's parametric
//! heteroscedastic model for the noise *standard deviation*
//! σ_ν(x) = z·exp(βᵀφ(x)) + ζ (paper §IV-B), Σ_ν = diag(σ_ν(x_i)²).
//!
//! Learnt in the parametrisation `[ln z, β…, ln ζ, centres…]`: z and ζ are
//! positive (ζ ≥ 0 in the paper; a tiny ζ lower bound is used in the fit),
//! β and kernel-feature centres are unconstrained.

use crate::error::{Error, Result};
use crate::features::Features;
use crate::FeatureMap;

/// What noise model to learn (no values; see [`NoiseModel`] for values).
#[derive(Clone, Debug, PartialEq)]
pub enum NoiseSpec {
    /// Constant σ_n.
    Homoscedastic,
    /// σ_ν(x) = z·exp(βᵀφ(x)) + ζ with the given feature map.
    Parametric(Features),
}

/// A noise model with values.
#[derive(Clone, Debug, PartialEq)]
pub enum NoiseModel {
    /// Constant noise standard deviation σ_n.
    Homoscedastic {
        /// σ_n > 0.
        sigma: f64,
    },
    /// σ_ν(x) = z·exp(βᵀφ(x)) + ζ.
    Parametric {
        /// Scale z > 0.
        z: f64,
        /// Weights β (length m).
        beta: Vec<f64>,
        /// Offset ζ ≥ 0.
        zeta: f64,
        /// The feature map φ (its learnt centres, if any, are fitted values).
        features: Features,
    },
}

impl NoiseModel {
    /// Checks values are finite and in their domain.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: f64, why: &str| Error::InvalidParameter {
            name: name.into(),
            value,
            why: why.into(),
        };
        match self {
            NoiseModel::Homoscedastic { sigma } => {
                if !(sigma.is_finite() && *sigma > 0.0) {
                    return Err(bad("noise sigma", *sigma, "must be finite and > 0"));
                }
            }
            NoiseModel::Parametric {
                z,
                beta,
                zeta,
                features,
            } => {
                if !(z.is_finite() && *z > 0.0) {
                    return Err(bad("noise z", *z, "must be finite and > 0"));
                }
                if !(zeta.is_finite() && *zeta >= 0.0) {
                    return Err(bad("noise zeta", *zeta, "must be finite and >= 0"));
                }
                if beta.len() != features.dim() {
                    return Err(Error::Dimension {
                        what: "noise beta".into(),
                        expected: features.dim(),
                        got: beta.len(),
                    });
                }
                if let Some((k, b)) = beta.iter().enumerate().find(|(_, b)| !b.is_finite()) {
                    return Err(bad(&format!("noise beta[{k}]"), *b, "must be finite"));
                }
            }
        }
        Ok(())
    }

    /// The spec (kind and feature map) of this model.
    pub fn spec(&self) -> NoiseSpec {
        match self {
            NoiseModel::Homoscedastic { .. } => NoiseSpec::Homoscedastic,
            NoiseModel::Parametric { features, .. } => NoiseSpec::Parametric(features.clone()),
        }
    }

    /// σ_ν given the feature vector φ(x) (ignored for homoscedastic noise).
    #[inline]
    pub fn std_from_features(&self, phi: &[f64]) -> f64 {
        match self {
            NoiseModel::Homoscedastic { sigma } => *sigma,
            NoiseModel::Parametric { z, beta, zeta, .. } => {
                let s: f64 = beta.iter().zip(phi).map(|(b, p)| b * p).sum();
                z * s.exp() + zeta
            }
        }
    }

    /// σ_ν(x) for built-in feature maps (custom maps: use [`NoiseModel::std_with`]).
    pub fn std(&self, x: &[f64]) -> Result<f64> {
        match self {
            NoiseModel::Homoscedastic { sigma } => Ok(*sigma),
            NoiseModel::Parametric { features, .. } => {
                let mut phi = vec![0.0; features.dim()];
                features.eval(x, &mut phi)?;
                Ok(self.std_from_features(&phi))
            }
        }
    }

    /// σ_ν(x) evaluating φ with `map` when the model's features are custom
    /// (built-in features ignore `map`).
    pub fn std_with(&self, x: &[f64], map: &dyn FeatureMap) -> Result<f64> {
        match self {
            NoiseModel::Parametric {
                features: Features::Custom { dim },
                ..
            } => {
                if map.dim() != *dim {
                    return Err(Error::Dimension {
                        what: "custom feature map".into(),
                        expected: *dim,
                        got: map.dim(),
                    });
                }
                let mut phi = vec![0.0; *dim];
                map.eval(x, &mut phi).map_err(|source| Error::FeatureMap {
                    index: usize::MAX,
                    source,
                })?;
                if phi.iter().any(|v| !v.is_finite()) {
                    return Err(Error::FeatureMap {
                        index: usize::MAX,
                        source: format!("non-finite feature value at {x:?}").into(),
                    });
                }
                Ok(self.std_from_features(&phi))
            }
            _ => self.std(x),
        }
    }

    /// Returns the same model with its output-unit parameters (σ_n, z, ζ)
    /// multiplied by `f`.
    pub fn scaled(&self, f: f64) -> NoiseModel {
        match self {
            NoiseModel::Homoscedastic { sigma } => NoiseModel::Homoscedastic { sigma: sigma * f },
            NoiseModel::Parametric {
                z,
                beta,
                zeta,
                features,
            } => NoiseModel::Parametric {
                z: z * f,
                beta: beta.clone(),
                zeta: zeta * f,
                features: features.clone(),
            },
        }
    }
}
