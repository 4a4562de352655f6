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
    /// Whether a model chose it (BO's posterior mean); false for the best
    /// observed y, also when BO could not fit its GP.
    pub by_model: bool,
}

/// Where a proposal came from, recorded with every evaluation so a run
/// shows what acted: the start point, the initial design (or a model-free
/// tuner's own sampling), the model (GP acquisition, CMA-ES search
/// distribution), or a fallback design point because the model could not
/// be fitted (always with a [`TunerEvent::FitFailed`] saying why).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Source {
    /// The experiment's start point.
    Start,
    /// The initial design, or a model-free tuner's sample (random, grid).
    Design,
    /// The tuner's model: a GP acquisition maximiser, CMA-ES's distribution.
    Model,
    /// A design point handed out because the model fit failed.
    Fallback,
    /// With safety, the model predicted no candidate safe, so the ask
    /// stayed near a point seen safe ([`TunerEvent::NoSafePoint`]).
    Safe,
}

impl Source {
    /// Lower-case name, as written in journals and tables.
    pub fn as_str(&self) -> &'static str {
        match self {
            Source::Start => "start",
            Source::Design => "design",
            Source::Model => "model",
            Source::Fallback => "fallback",
            Source::Safe => "safe",
        }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Something a tuner did that its user must hear about.
#[derive(Debug, Clone, PartialEq)]
pub enum TunerEvent {
    /// The model could not be fitted; the ask was a [`Source::Fallback`]
    /// point (or, for [`Tuner::best`], the best observed y was used).
    FitFailed {
        /// Observations told when it happened.
        n_told: usize,
        /// The fit's error.
        reason: String,
    },
    /// With safety, no point could be shown safe by the model; the ask
    /// stayed near a point seen safe (or, with none seen safe, went where
    /// the predicted failure probability is lowest), and its source is
    /// [`Source::Safe`].
    NoSafePoint {
        /// Observations told when it happened.
        n_told: usize,
        /// Predicted failure probability of the point asked.
        probability: f64,
    },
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
    /// Reports the n_r episode returns observed at `x` (≥ 1). The default
    /// tells their mean; BO keeps them, so its noise model learns from the
    /// spread between replicates.
    fn tell_replicates(&mut self, x: &[f64], ys: &[f64]) -> Result<()> {
        if ys.is_empty() {
            return Err(OptError::NoReplicates);
        }
        self.tell(x, ys.iter().sum::<f64>() / ys.len() as f64)
    }
    /// Where the last point handed out by `ask` came from.
    fn last_source(&self) -> Source;
    /// Events since the last call (fit failures), oldest first.
    fn take_events(&mut self) -> Vec<TunerEvent> {
        Vec::new()
    }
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
    /// Takes an experiment's objective and safety bound (see
    /// [`crate::risk`]), before the first ask; says which parts the tuner
    /// handles itself. The default takes neither: [`crate::aim`] then tells
    /// the tuner the empirical statistic, and safety is not applied.
    fn set_risk(&mut self, risk: &crate::risk::Risk) -> Result<crate::risk::Taken> {
        let _ = risk;
        Ok(crate::risk::Taken::default())
    }
}

/// Observations in natural and unit coordinates, shared by the tuners.
#[derive(Debug, Clone, Default)]
pub(crate) struct History {
    pub x: Vec<Vec<f64>>,
    pub u: Vec<Vec<f64>>,
    /// Mean of each point's returns.
    pub y: Vec<f64>,
    /// Each point's returns (one entry, y itself, when told a mean).
    pub reps: Vec<Vec<f64>>,
}

impl History {
    /// Validates and records one observation; returns its unit coordinates.
    pub fn push(&mut self, space: &Space, x: &[f64], y: f64) -> Result<Vec<f64>> {
        if !y.is_finite() {
            return Err(OptError::NonFiniteY(y));
        }
        self.push_replicates(space, x, &[y])
    }

    /// Records one point with its replicate returns.
    pub fn push_replicates(&mut self, space: &Space, x: &[f64], ys: &[f64]) -> Result<Vec<f64>> {
        if ys.is_empty() {
            return Err(OptError::NoReplicates);
        }
        if let Some(y) = ys.iter().find(|y| !y.is_finite()) {
            return Err(OptError::NonFiniteY(*y));
        }
        let u = space.to_unit(x)?;
        self.x.push(x.to_vec());
        self.u.push(u.clone());
        self.y.push(ys.iter().sum::<f64>() / ys.len() as f64);
        self.reps.push(ys.to_vec());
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
            by_model: false,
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
