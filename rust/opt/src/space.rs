//! Search spaces: named dimensions with box bounds, linear or log scale and
//! optional integer values, mapped to and from the unit cube in which the GP
//! and the optimisers work.

use crate::error::{OptError, Result};
use serde::{Deserialize, Serialize};

/// How a dimension maps to the unit interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// u = (x − lo) / (hi − lo).
    #[default]
    Linear,
    /// u = (ln x − ln lo) / (ln hi − ln lo); needs lo > 0.
    Log,
}

/// One dimension as written in an experiment script (not yet validated).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DimSpec {
    /// Name (for instance `lambda`, `sigma`, `horizon`).
    pub name: String,
    /// Lower bound (inclusive).
    pub lo: f64,
    /// Upper bound (inclusive).
    pub hi: f64,
    /// Linear or log scale.
    #[serde(default)]
    pub scale: Scale,
    /// Integer-valued dimension (horizon T, rollouts M); bounds must be integers.
    #[serde(default)]
    pub integer: bool,
}

impl DimSpec {
    /// A continuous linear dimension.
    pub fn linear(name: impl Into<String>, lo: f64, hi: f64) -> Self {
        Self {
            name: name.into(),
            lo,
            hi,
            scale: Scale::Linear,
            integer: false,
        }
    }
    /// A continuous log-scale dimension.
    pub fn log(name: impl Into<String>, lo: f64, hi: f64) -> Self {
        Self {
            scale: Scale::Log,
            ..Self::linear(name, lo, hi)
        }
    }
    /// The same dimension, integer-valued.
    pub fn integer(mut self) -> Self {
        self.integer = true;
        self
    }
    /// On a log scale.
    pub fn is_log(&self) -> bool {
        self.scale == Scale::Log
    }

    fn validate(&self) -> Result<()> {
        let err = |reason: String| OptError::InvalidDim {
            name: self.name.clone(),
            reason,
        };
        if self.name.trim().is_empty() {
            return Err(OptError::InvalidSpace(
                "a dimension has an empty name".into(),
            ));
        }
        if !self.lo.is_finite() || !self.hi.is_finite() {
            return Err(err(format!(
                "bounds must be finite, got [{}, {}]",
                self.lo, self.hi
            )));
        }
        if self.lo >= self.hi {
            return Err(err(format!(
                "lower bound {} must be below upper bound {}",
                self.lo, self.hi
            )));
        }
        if self.scale == Scale::Log && self.lo <= 0.0 {
            return Err(err(format!(
                "log scale needs a positive lower bound, got {}",
                self.lo
            )));
        }
        if self.integer && (self.lo.fract() != 0.0 || self.hi.fract() != 0.0) {
            return Err(err(format!(
                "integer dimension needs integer bounds, got [{}, {}]",
                self.lo, self.hi
            )));
        }
        Ok(())
    }

    /// Natural value → unit interval (no clamping).
    fn x_to_u(&self, x: f64) -> f64 {
        match self.scale {
            Scale::Linear => (x - self.lo) / (self.hi - self.lo),
            Scale::Log => (x.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln()),
        }
    }

    /// Unit interval → natural value, clamped to the bounds, rounded if integer.
    fn u_to_x(&self, u: f64) -> f64 {
        let u = if u.is_nan() { 0.5 } else { u.clamp(0.0, 1.0) };
        // The bounds themselves are exact (ln/exp would perturb them).
        if u == 0.0 {
            return self.lo;
        }
        if u == 1.0 {
            return self.hi;
        }
        let x = match self.scale {
            Scale::Linear => self.lo + u * (self.hi - self.lo),
            Scale::Log => (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp(),
        };
        // exp/ln round-off can leave x a hair outside the box.
        let x = x.clamp(self.lo, self.hi);
        if self.integer {
            x.round().clamp(self.lo, self.hi)
        } else {
            x
        }
    }
}

/// A validated search space. All tuners work in the unit cube `[0, 1]^d`
/// and hand out points in natural units through [`Space::from_unit`].
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    dims: Vec<DimSpec>,
}

impl Space {
    /// Validates the dimensions: at least one, unique non-empty names,
    /// finite bounds with lo < hi, lo > 0 on log scale, integer bounds on
    /// integer dimensions.
    pub fn new(dims: Vec<DimSpec>) -> Result<Self> {
        if dims.is_empty() {
            return Err(OptError::InvalidSpace("no dimensions".into()));
        }
        for (i, d) in dims.iter().enumerate() {
            d.validate()?;
            if dims[..i].iter().any(|e| e.name == d.name) {
                return Err(OptError::InvalidSpace(format!(
                    "dimension name `{}` appears twice",
                    d.name
                )));
            }
        }
        Ok(Self { dims })
    }

    /// Number of dimensions d.
    pub fn dim(&self) -> usize {
        self.dims.len()
    }

    /// The dimensions.
    pub fn dims(&self) -> &[DimSpec] {
        &self.dims
    }

    /// Index of the dimension called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.dims.iter().position(|d| d.name == name)
    }

    /// Checks that `x` (natural units) has the right length, is finite,
    /// within bounds (up to a relative slack of 1e-9 of the range) and
    /// integral on integer dimensions.
    pub fn check(&self, x: &[f64]) -> Result<()> {
        if x.len() != self.dims.len() {
            return Err(OptError::DimMismatch {
                expected: self.dims.len(),
                got: x.len(),
            });
        }
        for (d, &v) in self.dims.iter().zip(x) {
            let slack = 1e-9 * (d.hi - d.lo);
            if !v.is_finite() || v < d.lo - slack || v > d.hi + slack {
                return Err(OptError::OutOfBounds {
                    name: d.name.clone(),
                    value: v,
                    lo: d.lo,
                    hi: d.hi,
                });
            }
            if d.integer && (v - v.round()).abs() > 1e-9 {
                return Err(OptError::NotInteger {
                    name: d.name.clone(),
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// Natural units → unit cube, after [`Space::check`]. Values within the
    /// slack outside the box are clamped to it.
    pub fn to_unit(&self, x: &[f64]) -> Result<Vec<f64>> {
        self.check(x)?;
        Ok(self
            .dims
            .iter()
            .zip(x)
            .map(|(d, &v)| d.x_to_u(v.clamp(d.lo, d.hi)).clamp(0.0, 1.0))
            .collect())
    }

    /// Unit cube → natural units. Coordinates are clamped to `[0, 1]` (NaN
    /// becomes the centre) and integer dimensions are rounded, so the result
    /// always passes [`Space::check`].
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        self.dims.iter().zip(u).map(|(d, &v)| d.u_to_x(v)).collect()
    }

    /// The unit-cube image of the natural point nearest to `u`: integer
    /// dimensions land on their representable values. Used so that the GP
    /// sees exactly the point that is evaluated.
    pub fn snap_unit(&self, u: &[f64]) -> Vec<f64> {
        self.dims
            .iter()
            .zip(u)
            .map(|(d, &v)| d.x_to_u(d.u_to_x(v)).clamp(0.0, 1.0))
            .collect()
    }
}
