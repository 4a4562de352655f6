//! Acquisition functions on the latent function f (not on noisy y):
//! UCB (paper eq. 6, h(x) = μ(x) + κσ(x), κ = 1.2 in §V-C) and the log of
//! expected improvement, computed stably far into the tail (Ament et al.,
//! "Unexpected improvements to expected improvement", 2023), where plain EI
//! underflows to 0 and has no useful gradient.
//!
//! Augmented EI (Huang, Allen, Notz and Zeng 2006) is the noise-aware one:
//! EI against the *effective best* — the evaluated point maximising
//! μ(x) − σ(x) — times 1 − σ_n(x)/√(σ(x)² + σ_n(x)²), σ_n(x) the noise of
//! one more evaluation there. Where σ_ν makes an evaluation uninformative
//! (σ_n ≫ σ) the factor goes to 0, so a loud region is sampled only when
//! its mean is worth it; with σ_n → 0 it is plain EI. BO-hetero passes its
//! learnt σ_ν(x)/√n_r; BO-homo a constant.

use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, SQRT_2};

/// An acquisition function of the latent posterior N(μ, σ²) (maximised).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Acquisition {
    /// Upper confidence bound μ + κσ.
    Ucb {
        /// Exploration weight κ ≥ 0 (paper: 1.2).
        kappa: f64,
    },
    /// log EI(x) = log E[max(f(x) − f* − ξ, 0)], f* the incumbent.
    LogEi {
        /// Improvement margin ξ ≥ 0 (in units of y).
        xi: f64,
    },
    /// log of augmented EI: log EI against the effective best plus
    /// ln(1 − σ_n/√(σ² + σ_n²)) (see the module doc).
    AugmentedEi,
}

impl Default for Acquisition {
    fn default() -> Self {
        Acquisition::Ucb { kappa: 1.2 }
    }
}

/// Smallest σ used by EI, so that log EI stays finite at data points.
const SIGMA_MIN: f64 = 1e-12;

impl Acquisition {
    /// Value and partial derivatives (∂/∂μ, ∂/∂σ) at latent mean `mu`, latent
    /// standard deviation `sigma`; `incumbent` is f* for EI (ignored by UCB).
    pub fn eval(&self, mu: f64, sigma: f64, incumbent: f64) -> (f64, f64, f64) {
        match *self {
            Acquisition::AugmentedEi => Acquisition::LogEi { xi: 0.0 }.eval(mu, sigma, incumbent),
            Acquisition::Ucb { kappa } => (mu + kappa * sigma, 1.0, kappa),
            Acquisition::LogEi { xi } => {
                let s = sigma.max(SIGMA_MIN);
                let z = (mu - incumbent - xi) / s;
                let r = phi_over_h(z);
                let v = s.ln() + log_h(z);
                let dsigma = if sigma > SIGMA_MIN {
                    (1.0 - r * z) / s
                } else {
                    0.0
                };
                (v, r / s, dsigma)
            }
        }
    }
}

/// ln(1 − σ_n/√(σ² + σ_n²)), augmented EI's noise factor, with its
/// derivatives (∂/∂σ, ∂/∂σ_n). Floored where σ → 0 (an evaluated point
/// under noise: no information left to gain there).
pub fn log_noise_factor(sigma: f64, noise: f64) -> (f64, f64, f64) {
    let s = sigma.max(SIGMA_MIN);
    let n = noise.max(0.0);
    let r2 = s * s + n * n;
    let r = r2.sqrt();
    // 1 − n/r written as s²/(r(r + n)) stays accurate when n ≪ s.
    let p = (s * s / (r * (r + n))).max(1e-300);
    let r3 = r2 * r;
    (p.ln(), (n * s / r3) / p, (-s * s / r3) / p)
}

/// Standard normal density.
pub fn norm_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * PI).sqrt()
}

/// Standard normal distribution function, accurate in both tails.
pub fn norm_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / SQRT_2)
}

/// 1 − t·R(t) for t ≥ 5, with R the Mills ratio Φ(−t)/φ(t). Positive and
/// ≈ 1/t² for large t; computed from erfc below 30, from the asymptotic
/// series above (where its truncation error is < 1e-13 relative).
fn one_minus_t_mills(t: f64) -> f64 {
    if t < 30.0 {
        let r = norm_cdf(-t) / norm_pdf(t);
        1.0 - t * r
    } else {
        let u = 1.0 / (t * t);
        // 1/t² − 3/t⁴ + 15/t⁶ − 105/t⁸ + 945/t¹⁰ − 10395/t¹²
        u * (1.0 - u * (3.0 - u * (15.0 - u * (105.0 - u * (945.0 - u * 10395.0)))))
    }
}

/// log h(z) with h(z) = φ(z) + zΦ(z) = EI / σ.
pub fn log_h(z: f64) -> f64 {
    if z > -5.0 {
        (norm_pdf(z) + z * norm_cdf(z)).ln()
    } else {
        let t = -z;
        -0.5 * z * z - 0.5 * (2.0 * PI).ln() + one_minus_t_mills(t).ln()
    }
}

/// Φ(z) / h(z) = d log h / dz.
pub fn phi_over_h(z: f64) -> f64 {
    if z > -5.0 {
        norm_cdf(z) / (norm_pdf(z) + z * norm_cdf(z))
    } else {
        let t = -z;
        let q = one_minus_t_mills(t);
        // R(t) = (1 − q) / t
        (1.0 - q) / (t * q)
    }
}
