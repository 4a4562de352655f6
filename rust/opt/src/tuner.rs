//! The ask/tell interface every tuner implements.

use crate::error::{OptError, Result};
use crate::space::Space;

/// A tuner's recommendation: the point it would deploy now.
#[derive(Debug, Clone, PartialEq)]
pub struct Recommendation {
    /// Point in natural units.
    pub x: Vec<f64>,
    /// The tuner's estimate of the objective there (the posterior latent
    /// mean for BO, the observed y for the model-free tuners).
    pub value: f64,
}

/// Ask/tell optimiser that **maximises** y (an expected cumulative reward).
///
/// Points are in the search space's natural units. Every implementation is
/// seeded and deterministic: the same seed and the same sequence of calls
/// give the same asks, so a killed run resumes by replaying its journal —
/// for each recorded (x, y): `ask()` then `tell(x, y)` — and continuing.
///
/// `ask` twice without `tell` hands out distinct pending points (the
/// basis of [`Tuner::ask_batch`]); `tell` accepts any point of the space,
/// also one that was never asked (it then counts as data for BO and for
/// [`Tuner::best`], and is ignored by CMA-ES's update).
pub trait Tuner {
    /// Next point to evaluate.
    fn ask(&mut self) -> Result<Vec<f64>>;
    /// Reports the observation `y` at `x`.
    fn tell(&mut self, x: &[f64], y: f64) -> Result<()>;
    /// `q` points to evaluate in parallel. The default calls `ask` q times;
    /// BO treats pending points as observed at the posterior mean (kriging
    /// believer), the model-free tuners draw independently.
    fn ask_batch(&mut self, q: usize) -> Result<Vec<Vec<f64>>> {
        (0..q).map(|_| self.ask()).collect()
    }
    /// Short name for reports (`bo-hetero`, `cmaes`, ...).
    fn name(&self) -> &str;
    /// Current recommendation, `None` before the first `tell`.
    fn best(&self) -> Option<Recommendation>;
    /// Number of observations told so far.
    fn n_told(&self) -> usize;
}

/// Observations in natural and unit coordinates, shared by the tuners.
#[derive(Debug, Clone, Default)]
pub(crate) struct History {
    pub x: Vec<Vec<f64>>,
    pub u: Vec<Vec<f64>>,
    pub y: Vec<f64>,
}

impl History {
    /// Validates and records one observation; returns its unit coordinates.
    pub fn push(&mut self, space: &Space, x: &[f64], y: f64) -> Result<Vec<f64>> {
        if !y.is_finite() {
            return Err(OptError::NonFiniteY(y));
        }
        let u = space.to_unit(x)?;
        self.x.push(x.to_vec());
        self.u.push(u.clone());
        self.y.push(y);
        Ok(u)
    }

    /// Best observed y (first one among ties).
    pub fn best_observed(&self) -> Option<Recommendation> {
        let mut best: Option<usize> = None;
        for (i, &y) in self.y.iter().enumerate() {
            if best.is_none_or(|b| y > self.y[b]) {
                best = Some(i);
            }
        }
        best.map(|i| Recommendation {
            x: self.x[i].clone(),
            value: self.y[i],
        })
    }

    pub fn len(&self) -> usize {
        self.y.len()
    }
}

/// Checks an optional start point against the space.
pub(crate) fn check_start(space: &Space, start: &Option<Vec<f64>>) -> Result<()> {
    if let Some(x) = start {
        space.check(x)?;
    }
    Ok(())
}
