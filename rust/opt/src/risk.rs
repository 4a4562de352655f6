//! Objectives over the episode distribution, and safe exploration.
//!
//! The paper's tuners maximise the mean return of n_r episodes. A robot
//! engineer often wants the setting whose *bad* episodes are still good:
//! a low quantile of one episode's return, or mean − k·std. Two settings
//! with the same mean differ in these only through their spread, and only
//! a model of how the spread changes over the space can tell them apart
//! between evaluated points. BO-hetero has that model: σ_ν(x) is one
//! episode's standard deviation at x.
//!
//! **Distributional assumption.** On the GP's scale (the returns after the
//! output warp, when there is one) one episode's return at x is normal,
//! y ~ N(f(x), σ_ν(x)²). Every objective is then f(x) + c·σ_ν(x) with a
//! constant c ([`Objective::noise_coefficient`]): Φ⁻¹(q) for the
//! q-quantile, −k for mean − k·std, −φ(Φ⁻¹(α))/α for the CVaR at level α
//! (the mean of the worst α of episodes; −1.755 at α = 0.1). The warp is
//! monotone, so a quantile on the warped scale *is* the warped quantile of
//! the return: the quantile objective is exact under the assumption
//! whatever the warp. Mean − k·std and the CVaR are taken on the GP's
//! scale (with a warp, risk-averse scores of the same kind, not the
//! natural-unit statistics).
//!
//! **The CVaR's empirical estimate** needs many episodes: of n episodes
//! it averages the worst αn (the minimum alone while αn ≤ 1), and the
//! minimum of 5 normal episodes lies 1.16 σ below their mean on average,
//! not the CVaR's 1.755 σ at α = 0.1. A model-free tuner told it at
//! n_r = 5 optimises a milder statistic than the one re-evaluated over 50
//! episodes; BO-hetero's σ_ν pools every point's episodes and is not held
//! to n_r (tests/opt/risk.rs measures both).
//!
//! How each tuner handles an objective ([`aim`]):
//! * BO with a heteroscedastic noise model models it: its acquisition and
//!   its recommendation aim at the posterior of f(x) + c·σ_ν(x).
//! * Every other tuner (BO-homo, CMA-ES, random, grid) is told the
//!   empirical statistic of each point's n_r episodes
//!   ([`Objective::empirical`]) in place of their mean.
//!
//! **Safety** ([`Safety`]): never propose a point whose predicted
//! probability of an episode below `min_return` exceeds `probability`:
//! P(y < R | x) = Φ((ψ(R) − μ(x)) / √(s²(x) + σ_ν(x)²)) under the same
//! assumption, μ and s² the GP's latent posterior, ψ the warp. A point the
//! model is unsure of has a large s and so a failure probability near ½:
//! it is refused until nearby observations make it certain. Where no
//! point is predicted safe, or no model can be fitted yet, proposals stay
//! within [`SAFE_RADIUS`] (unit cube) of points already *seen* safe (their
//! failed fraction of episodes at most `probability`); the start point is
//! the first of those, so BO with safety needs one. Model-free tuners
//! cannot predict and ignore safety; the runner counts every tuning
//! episode below `min_return` as a failure, for every method.

use crate::acq::{norm_cdf, norm_pdf};
use crate::error::{OptError, Result};
use crate::tuner::{Recommendation, Source, Tuner, TunerEvent};
use serde::{Deserialize, Serialize};

/// How far from a point seen safe (Euclidean, unit cube) a proposal may go
/// while the model cannot say whether it is safe.
pub const SAFE_RADIUS: f64 = 0.1;

/// What a tuner maximises over the distribution of one episode's return
/// at a setting x.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Objective {
    /// The expected return (the paper's objective).
    #[default]
    Mean,
    /// The q-quantile of one episode's return, 0 < q < 1 (q = 0.1: what
    /// the worst tenth of episodes still reach).
    Quantile {
        /// Level q.
        q: f64,
    },
    /// mean − k·std of one episode's return, k ≥ 0.
    MeanMinusStd {
        /// Weight k of the standard deviation.
        k: f64,
    },
    /// The conditional value at risk at level α, 0 < α < 1: the expected
    /// return of the worst α of episodes (α = 0.1: the mean of the worst
    /// tenth), the lower-tail expectation E[y | y ≤ q_α].
    Cvar {
        /// Level α.
        alpha: f64,
    },
}

impl Objective {
    /// Checks the objective's parameter.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Objective::Mean => Ok(()),
            Objective::Quantile { q } if q.is_finite() && q > 0.0 && q < 1.0 => Ok(()),
            Objective::Quantile { q } => Err(OptError::InvalidRisk {
                what: "objective quantile(q)",
                reason: format!("q must be strictly between 0 and 1, got {q}"),
            }),
            Objective::MeanMinusStd { k } if k.is_finite() && k >= 0.0 => Ok(()),
            Objective::MeanMinusStd { k } => Err(OptError::InvalidRisk {
                what: "objective mean_minus_std(k)",
                reason: format!("k must be finite and >= 0, got {k}"),
            }),
            Objective::Cvar { alpha } if alpha.is_finite() && alpha > 0.0 && alpha < 1.0 => Ok(()),
            Objective::Cvar { alpha } => Err(OptError::InvalidRisk {
                what: "objective cvar(alpha)",
                reason: format!("alpha must be strictly between 0 and 1, got {alpha}"),
            }),
        }
    }

    /// Whether this is the mean (what every tuner does without an objective).
    pub fn is_mean(&self) -> bool {
        matches!(self, Objective::Mean)
    }

    /// Episodes per point the empirical statistic needs (a spread needs 2).
    pub fn min_episodes(&self) -> usize {
        if self.is_mean() {
            1
        } else {
            2
        }
    }

    /// c in f(x) + c·σ_ν(x), the objective of a normal episode return with
    /// mean f and standard deviation σ_ν: Φ⁻¹(q) for a quantile, −k for
    /// mean − k·std, −φ(Φ⁻¹(α))/α for the CVaR, 0 for the mean.
    pub fn noise_coefficient(&self) -> f64 {
        match *self {
            Objective::Mean => 0.0,
            Objective::Quantile { q } => norm_quantile(q),
            Objective::MeanMinusStd { k } => -k,
            Objective::Cvar { alpha } => -norm_pdf(norm_quantile(alpha)) / alpha,
        }
    }

    /// The statistic of observed episode returns `ys`: their mean, their
    /// q-quantile (linear between order statistics, NumPy's default),
    /// mean − k·(sample std, n − 1 in the denominator), or the CVaR: the
    /// mean of the lowest αn returns, the last of them weighed by the
    /// fraction of it inside αn (Acerbi and Tasche's estimator; the
    /// minimum while αn ≤ 1).
    pub fn empirical(&self, ys: &[f64]) -> Result<f64> {
        if ys.len() < self.min_episodes() {
            return Err(OptError::InvalidRisk {
                what: "objective",
                reason: format!(
                    "{} needs at least {} episodes per point, got {}",
                    self.label(),
                    self.min_episodes(),
                    ys.len()
                ),
            });
        }
        if let Some(y) = ys.iter().find(|y| !y.is_finite()) {
            return Err(OptError::NonFiniteY(*y));
        }
        let n = ys.len() as f64;
        let mean = ys.iter().sum::<f64>() / n;
        Ok(match *self {
            Objective::Mean => mean,
            Objective::Quantile { q } => {
                let mut s = ys.to_vec();
                s.sort_by(f64::total_cmp);
                let h = q * (s.len() - 1) as f64;
                let i = h.floor() as usize;
                let j = (i + 1).min(s.len() - 1);
                s[i] + (h - i as f64) * (s[j] - s[i])
            }
            Objective::MeanMinusStd { k } => {
                let var = ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / (n - 1.0);
                mean - k * var.sqrt()
            }
            Objective::Cvar { alpha } => {
                let mut s = ys.to_vec();
                s.sort_by(f64::total_cmp);
                // The tail's size in episodes; at least the worst one.
                let m = (alpha * n).max(1.0);
                let whole = m.floor() as usize;
                let part = m - whole as f64;
                let sum: f64 =
                    s[..whole].iter().sum::<f64>() + if part > 0.0 { part * s[whole] } else { 0.0 };
                sum / m
            }
        })
    }

    /// Short name for tables and journals: `mean`, `quantile(0.1)`,
    /// `mean_minus_std(1)`.
    pub fn label(&self) -> String {
        match *self {
            Objective::Mean => "mean".into(),
            Objective::Quantile { q } => format!("quantile({q})"),
            Objective::MeanMinusStd { k } => format!("mean_minus_std({k})"),
            Objective::Cvar { alpha } => format!("cvar({alpha})"),
        }
    }
}

/// Safe exploration: episodes below `min_return` are failures, and no
/// point is proposed whose predicted failure probability exceeds
/// `probability`. With `probability = 1` nothing is refused: failures are
/// only counted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Safety {
    /// An episode whose return is below this failed.
    pub min_return: f64,
    /// Largest predicted probability of a failed episode a proposal may
    /// have, 0 < p ≤ 1 (1: count failures, refuse nothing).
    pub probability: f64,
}

impl Safety {
    /// Checks the bounds.
    pub fn validate(&self) -> Result<()> {
        if !self.min_return.is_finite() {
            return Err(OptError::InvalidRisk {
                what: "safety.min_return",
                reason: format!("must be finite, got {}", self.min_return),
            });
        }
        if !(self.probability.is_finite() && self.probability > 0.0 && self.probability <= 1.0) {
            return Err(OptError::InvalidRisk {
                what: "safety.probability",
                reason: format!(
                    "must be in (0, 1] (1: only count failures), got {}",
                    self.probability
                ),
            });
        }
        Ok(())
    }

    /// Whether proposals are refused (`probability` < 1), or failures only
    /// counted.
    pub fn enforced(&self) -> bool {
        self.probability < 1.0
    }

    /// Episodes among `ys` that failed (return below `min_return`).
    pub fn failures(&self, ys: &[f64]) -> usize {
        ys.iter().filter(|&&y| y < self.min_return).count()
    }

    /// Whether observed episodes `ys` make their point safe: at most
    /// `probability` of them failed.
    pub fn seen_safe(&self, ys: &[f64]) -> bool {
        !ys.is_empty() && self.failures(ys) as f64 <= self.probability * ys.len() as f64
    }

    /// P(y < threshold) for y ~ N(mean, var) (threshold on the same scale).
    pub fn failure_probability(threshold: f64, mean: f64, var: f64) -> f64 {
        let sd = var.max(0.0).sqrt();
        if sd == 0.0 {
            return if mean < threshold { 1.0 } else { 0.0 };
        }
        norm_cdf((threshold - mean) / sd)
    }
}

/// An experiment's objective with its optional safety bound: what the
/// runner hands every tuner.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Risk {
    /// What is maximised.
    #[serde(default)]
    pub objective: Objective,
    /// Safe exploration, if asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<Safety>,
}

impl Risk {
    /// Checks both parts.
    pub fn validate(&self) -> Result<()> {
        self.objective.validate()?;
        if let Some(s) = &self.safety {
            s.validate()?;
        }
        Ok(())
    }

    /// Whether this is the paper's plain mean without safety (every tuner
    /// runs exactly as without a risk setting).
    pub fn is_neutral(&self) -> bool {
        self.objective.is_mean() && self.safety.is_none()
    }
}

/// How a tuner took an experiment's [`Risk`], for the summary: a method
/// that cannot do what was asked says so.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Handling {
    /// Nothing to do (the mean; no safety).
    NotAsked,
    /// The tuner's model handles it (BO-hetero's σ_ν; BO's failure
    /// prediction).
    Modelled,
    /// The tuner is told the empirical statistic of each point's episodes.
    Empirical,
    /// The tuner cannot honour it (a model-free tuner cannot predict a
    /// failure); failures are still counted.
    NotApplied,
}

/// What [`aim`] did with the objective and with the safety bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RiskHandling {
    /// The objective's handling.
    pub objective: Handling,
    /// The safety bound's handling.
    pub safety: Handling,
}

/// Hands `risk` to `tuner`. A tuner that models the objective itself
/// (BO-hetero) takes it through [`Tuner::set_risk`]; any other is wrapped
/// so that it is told the empirical statistic of each point's episodes.
/// The neutral risk (mean, no safety) leaves the tuner untouched, so runs
/// without a risk setting are bit for bit what they were.
pub fn aim(mut tuner: Box<dyn Tuner>, risk: Risk) -> Result<(Box<dyn Tuner>, RiskHandling)> {
    risk.validate()?;
    if risk.is_neutral() {
        let h = RiskHandling {
            objective: Handling::NotAsked,
            safety: Handling::NotAsked,
        };
        return Ok((tuner, h));
    }
    let taken = tuner.set_risk(&risk)?;
    let objective = match (risk.objective.is_mean(), taken.objective) {
        (true, _) => Handling::NotAsked,
        (false, true) => Handling::Modelled,
        (false, false) => Handling::Empirical,
    };
    let safety = match (risk.safety.is_some_and(|s| s.enforced()), taken.safety) {
        (false, _) => Handling::NotAsked,
        (true, true) => Handling::Modelled,
        (true, false) => Handling::NotApplied,
    };
    let tuner: Box<dyn Tuner> = if objective == Handling::Empirical {
        Box::new(EmpiricalObjective {
            inner: tuner,
            objective: risk.objective,
        })
    } else {
        tuner
    };
    Ok((tuner, RiskHandling { objective, safety }))
}

/// What a tuner's [`Tuner::set_risk`] took on itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Taken {
    /// It models the objective (it keeps the replicates and aims at the
    /// statistic through its model).
    pub objective: bool,
    /// It keeps its proposals out of predicted failures.
    pub safety: bool,
}

/// A tuner told the empirical statistic of each point's episodes.
struct EmpiricalObjective {
    inner: Box<dyn Tuner>,
    objective: Objective,
}

impl Tuner for EmpiricalObjective {
    fn ask(&mut self) -> Result<Vec<f64>> {
        self.inner.ask()
    }
    fn tell(&mut self, x: &[f64], y: f64) -> Result<()> {
        self.inner.tell(x, y)
    }
    fn tell_replicates(&mut self, x: &[f64], ys: &[f64]) -> Result<()> {
        let y = self.objective.empirical(ys)?;
        self.inner.tell(x, y)
    }
    fn last_source(&self) -> Source {
        self.inner.last_source()
    }
    fn take_events(&mut self) -> Vec<TunerEvent> {
        self.inner.take_events()
    }
    fn ask_batch(&mut self, q: usize) -> Result<Vec<Vec<f64>>> {
        self.inner.ask_batch(q)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn best(&self) -> Option<Recommendation> {
        self.inner.best()
    }
    fn n_told(&self) -> usize {
        self.inner.n_told()
    }
}

/// Φ⁻¹(p), the standard normal quantile, to about 1e-15: a rational
/// first guess (Abramowitz & Stegun 26.2.23 on the smaller tail) refined
/// by Halley steps on the accurate [`norm_cdf`].
pub fn norm_quantile(p: f64) -> f64 {
    if p.is_nan() || p <= 0.0 || p >= 1.0 {
        return if p == 0.0 {
            f64::NEG_INFINITY
        } else if p == 1.0 {
            f64::INFINITY
        } else {
            f64::NAN
        };
    }
    let lower = p < 0.5;
    let tail = if lower { p } else { 1.0 - p };
    let t = (-2.0 * tail.ln()).sqrt();
    let mut z = t
        - (2.515517 + 0.802853 * t + 0.010328 * t * t)
            / (1.0 + 1.432788 * t + 0.189269 * t * t + 0.001308 * t * t * t);
    if lower {
        z = -z;
    }
    for _ in 0..3 {
        let e = norm_cdf(z) - p;
        let u = e / norm_pdf(z);
        z -= u / (1.0 + 0.5 * z * u);
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_quantile_matches_an_independent_implementation() {
        // Python's statistics.NormalDist().inv_cdf (Wichura's AS241)
        for (p, want) in [
            (0.1, -1.2815515655446004),
            (0.05, -1.6448536269514729),
            (0.5, 0.0),
            (0.9, 1.2815515655446004),
            (1e-6, -4.753424308822899),
            (0.975, 1.959963984540054),
        ] {
            let z = norm_quantile(p);
            assert!((z - want).abs() < 1e-12, "Φ⁻¹({p}) = {z}, want {want}");
        }
        assert_eq!(norm_quantile(0.0), f64::NEG_INFINITY);
        assert!(norm_quantile(1.5).is_nan());
    }

    #[test]
    fn empirical_statistics_match_numpy() {
        let ys = [3.0, -1.0, 7.5, 0.25, 2.0];
        // np.quantile(ys, 0.1) (linear); statistics.mean(ys) - 2 * statistics.stdev(ys)
        let q = Objective::Quantile { q: 0.1 }.empirical(&ys).unwrap();
        assert!((q - -0.5).abs() < 1e-12, "{q}");
        let q9 = Objective::Quantile { q: 0.9 }.empirical(&ys).unwrap();
        assert!((q9 - 5.7).abs() < 1e-12, "{q9}");
        let m = Objective::MeanMinusStd { k: 2.0 }.empirical(&ys).unwrap();
        assert!((m - (2.35 - 2.0 * 3.2672618505409083)).abs() < 1e-12, "{m}");
        assert_eq!(Objective::Mean.empirical(&ys).unwrap(), 2.35);
        let e = Objective::Quantile { q: 0.1 }
            .empirical(&[1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("at least 2 episodes"), "{e}");
    }

    #[test]
    fn the_cvar_is_the_mean_of_the_worst_alpha_of_episodes() {
        let ys = [3.0, -1.0, 7.5, 0.25, 2.0];
        // Sorted −1, 0.25, 2, 3, 7.5. α = 0.5: the worst 2.5 of 5,
        // (−1 + 0.25 + 0.5·2) / 2.5; α = 0.4: the worst two; α = 0.1:
        // 0.5 of an episode, so the worst one alone.
        let cvar = |alpha| Objective::Cvar { alpha }.empirical(&ys).unwrap();
        assert!((cvar(0.5) - 0.1).abs() < 1e-12, "{}", cvar(0.5));
        assert!((cvar(0.4) - -0.375).abs() < 1e-12, "{}", cvar(0.4));
        assert_eq!(cvar(0.1), -1.0);
        // Python: -NormalDist().pdf(NormalDist().inv_cdf(a)) / a
        for (alpha, want) in [
            (0.1, -1.7549833193248672),
            (0.05, -2.062712807507426),
            (0.25, -1.271106290736428),
        ] {
            let c = Objective::Cvar { alpha }.noise_coefficient();
            assert!(
                (c - want).abs() < 1e-12,
                "CVaR({alpha}) of N(0, 1) = {c}, want {want}"
            );
        }
        // Many normal episodes: the estimate tends to the normal's CVaR.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let big: Vec<f64> = (0..200_000)
            .map(|_| 2.0 + 3.0 * norm_quantile(uniform()))
            .collect();
        let got = Objective::Cvar { alpha: 0.1 }.empirical(&big).unwrap();
        assert!(
            (got - (2.0 - 3.0 * 1.7549833193248672)).abs() < 0.03,
            "{got}"
        );
        for bad in [0.0, 1.0, -0.2, f64::NAN] {
            let e = Objective::Cvar { alpha: bad }
                .validate()
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("cvar(alpha)") && e.contains("between 0 and 1"),
                "{e}"
            );
        }
        assert_eq!(Objective::Cvar { alpha: 0.1 }.label(), "cvar(0.1)");
    }

    #[test]
    fn bad_objectives_and_bounds_are_named() {
        let e = Objective::Quantile { q: 1.0 }.validate().unwrap_err();
        assert!(e.to_string().contains("quantile(q)"), "{e}");
        let e = Objective::MeanMinusStd { k: -1.0 }.validate().unwrap_err();
        assert!(e.to_string().contains("mean_minus_std"), "{e}");
        let s = Safety {
            min_return: -10.0,
            probability: 0.0,
        };
        let count_only = Safety {
            min_return: -10.0,
            probability: 1.0,
        };
        assert!(count_only.validate().is_ok() && !count_only.enforced());
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("probability"));
        let s = Safety {
            min_return: f64::NAN,
            probability: 0.1,
        };
        assert!(s.validate().unwrap_err().to_string().contains("min_return"));
    }

    #[test]
    fn failures_are_counted_below_the_bound() {
        let s = Safety {
            min_return: 0.0,
            probability: 0.2,
        };
        assert_eq!(s.failures(&[-1.0, 0.0, 2.0, -0.5]), 2);
        assert!(s.seen_safe(&[1.0, 2.0, 3.0, 4.0, -1.0]));
        assert!(!s.seen_safe(&[1.0, 2.0, 3.0, -4.0, -1.0]));
        let p = Safety::failure_probability(0.0, 1.2815515655446004, 1.0);
        assert!((p - 0.1).abs() < 1e-12, "{p}");
    }
}
