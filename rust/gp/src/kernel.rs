//! Covariance functions k(a, b) of the latent reward g (paper §III-C, §V-C):
//! squared exponential (isotropic and ARD) and rational quadratic
//! (Rasmussen & Williams eq. 4.19), each scaled by a signal variance σ_f².
//!
//! Parameters are positive and optimised in log space; [`Kernel::log_params`]
//! gives them in the order `[ln σ_f², ln ℓ…, (ln α)]`, which is also the
//! order of scikit-learn's `ConstantKernel * RBF/RationalQuadratic` `theta`.

use crate::error::{Error, Result};

/// Kind of kernel, without values (used by [`crate::GpConfig`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelKind {
    /// Squared exponential with one lengthscale.
    SeIso,
    /// Squared exponential with one lengthscale per input dimension.
    SeArd,
    /// Rational quadratic with one lengthscale and shape α.
    RationalQuadratic,
}

/// A stationary kernel with its parameter values.
#[derive(Clone, Debug, PartialEq)]
pub enum Kernel {
    /// k = σ_f² exp(−|a−b|² / (2ℓ²)).
    SeIso {
        /// Signal variance σ_f².
        variance: f64,
        /// Lengthscale ℓ.
        lengthscale: f64,
    },
    /// k = σ_f² exp(−Σ_d (a_d−b_d)² / (2ℓ_d²)).
    SeArd {
        /// Signal variance σ_f².
        variance: f64,
        /// One lengthscale per input dimension.
        lengthscales: Vec<f64>,
    },
    /// k = σ_f² (1 + |a−b|² / (2αℓ²))^(−α).
    RationalQuadratic {
        /// Signal variance σ_f².
        variance: f64,
        /// Lengthscale ℓ.
        lengthscale: f64,
        /// Shape α (large α tends to the SE kernel).
        alpha: f64,
    },
}

fn check_pos(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: name.to_string(),
            value: v,
            why: "must be finite and > 0".into(),
        })
    }
}

impl Kernel {
    /// The kind of this kernel.
    pub fn kind(&self) -> KernelKind {
        match self {
            Kernel::SeIso { .. } => KernelKind::SeIso,
            Kernel::SeArd { .. } => KernelKind::SeArd,
            Kernel::RationalQuadratic { .. } => KernelKind::RationalQuadratic,
        }
    }

    /// Signal variance σ_f² (= k(x, x)).
    pub fn variance(&self) -> f64 {
        match self {
            Kernel::SeIso { variance, .. }
            | Kernel::SeArd { variance, .. }
            | Kernel::RationalQuadratic { variance, .. } => *variance,
        }
    }

    /// Checks every parameter is finite and positive and, for ARD, that the
    /// number of lengthscales is `dim`.
    pub fn validate(&self, dim: usize) -> Result<()> {
        check_pos("kernel variance", self.variance())?;
        match self {
            Kernel::SeIso { lengthscale, .. } => check_pos("kernel lengthscale", *lengthscale),
            Kernel::SeArd { lengthscales, .. } => {
                if lengthscales.len() != dim {
                    return Err(Error::Dimension {
                        what: "ARD lengthscales".into(),
                        expected: dim,
                        got: lengthscales.len(),
                    });
                }
                for (d, l) in lengthscales.iter().enumerate() {
                    check_pos(&format!("kernel lengthscale[{d}]"), *l)?;
                }
                Ok(())
            }
            Kernel::RationalQuadratic {
                lengthscale, alpha, ..
            } => {
                check_pos("kernel lengthscale", *lengthscale)?;
                check_pos("kernel alpha", *alpha)
            }
        }
    }

    /// Number of (log) parameters.
    pub fn n_params(&self) -> usize {
        match self {
            Kernel::SeIso { .. } => 2,
            Kernel::SeArd { lengthscales, .. } => 1 + lengthscales.len(),
            Kernel::RationalQuadratic { .. } => 3,
        }
    }

    /// Names of the parameters, in [`Kernel::log_params`] order.
    pub fn param_names(&self) -> Vec<String> {
        match self {
            Kernel::SeIso { .. } => vec!["variance".into(), "lengthscale".into()],
            Kernel::SeArd { lengthscales, .. } => {
                let mut v = vec!["variance".to_string()];
                v.extend((0..lengthscales.len()).map(|d| format!("lengthscale[{d}]")));
                v
            }
            Kernel::RationalQuadratic { .. } => {
                vec!["variance".into(), "lengthscale".into(), "alpha".into()]
            }
        }
    }

    /// Parameters in log space: `[ln σ_f², ln ℓ…, (ln α)]`.
    pub fn log_params(&self) -> Vec<f64> {
        match self {
            Kernel::SeIso {
                variance,
                lengthscale,
            } => vec![variance.ln(), lengthscale.ln()],
            Kernel::SeArd {
                variance,
                lengthscales,
            } => {
                let mut v = vec![variance.ln()];
                v.extend(lengthscales.iter().map(|l| l.ln()));
                v
            }
            Kernel::RationalQuadratic {
                variance,
                lengthscale,
                alpha,
            } => vec![variance.ln(), lengthscale.ln(), alpha.ln()],
        }
    }

    /// Sets the parameters from log space (`p.len()` must be [`Kernel::n_params`]).
    pub fn set_log_params(&mut self, p: &[f64]) -> Result<()> {
        if p.len() != self.n_params() {
            return Err(Error::Dimension {
                what: "kernel log parameters".into(),
                expected: self.n_params(),
                got: p.len(),
            });
        }
        match self {
            Kernel::SeIso {
                variance,
                lengthscale,
            } => {
                *variance = p[0].exp();
                *lengthscale = p[1].exp();
            }
            Kernel::SeArd {
                variance,
                lengthscales,
            } => {
                *variance = p[0].exp();
                for (l, q) in lengthscales.iter_mut().zip(&p[1..]) {
                    *l = q.exp();
                }
            }
            Kernel::RationalQuadratic {
                variance,
                lengthscale,
                alpha,
            } => {
                *variance = p[0].exp();
                *lengthscale = p[1].exp();
                *alpha = p[2].exp();
            }
        }
        Ok(())
    }

    /// Returns the same kernel with σ_f² multiplied by `f` (output rescaling).
    pub fn with_variance_scaled(&self, f: f64) -> Kernel {
        let mut k = self.clone();
        match &mut k {
            Kernel::SeIso { variance, .. }
            | Kernel::SeArd { variance, .. }
            | Kernel::RationalQuadratic { variance, .. } => *variance *= f,
        }
        k
    }

    /// Scaled squared distance r² = Σ (a_d−b_d)²/ℓ_d².
    #[inline]
    fn r2(&self, a: &[f64], b: &[f64]) -> f64 {
        match self {
            Kernel::SeIso { lengthscale, .. } | Kernel::RationalQuadratic { lengthscale, .. } => {
                let s: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
                s / (lengthscale * lengthscale)
            }
            Kernel::SeArd { lengthscales, .. } => a
                .iter()
                .zip(b)
                .zip(lengthscales)
                .map(|((x, y), l)| {
                    let t = (x - y) / l;
                    t * t
                })
                .sum(),
        }
    }

    /// k(a, b). `a` and `b` must have the input dimension (not checked here:
    /// the GP validates once).
    #[inline]
    pub fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        let r2 = self.r2(a, b);
        match self {
            Kernel::SeIso { variance, .. } | Kernel::SeArd { variance, .. } => {
                variance * (-0.5 * r2).exp()
            }
            Kernel::RationalQuadratic {
                variance, alpha, ..
            } => variance * (1.0 + 0.5 * r2 / alpha).powf(-alpha),
        }
    }

    /// k(a, b) and its gradient with respect to the log parameters, written
    /// into `grad` (length [`Kernel::n_params`]).
    pub fn eval_grad_params(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64 {
        match self {
            Kernel::SeIso { .. } => {
                let r2 = self.r2(a, b);
                let k = self.variance() * (-0.5 * r2).exp();
                grad[0] = k;
                grad[1] = k * r2;
                k
            }
            Kernel::SeArd {
                variance,
                lengthscales,
            } => {
                let mut r2 = 0.0;
                for (d, l) in lengthscales.iter().enumerate() {
                    let t = (a[d] - b[d]) / l;
                    grad[1 + d] = t * t;
                    r2 += t * t;
                }
                let k = variance * (-0.5 * r2).exp();
                grad[0] = k;
                for g in &mut grad[1..] {
                    *g *= k;
                }
                k
            }
            Kernel::RationalQuadratic {
                variance, alpha, ..
            } => {
                let r2 = self.r2(a, b);
                let t = 1.0 + 0.5 * r2 / alpha;
                let k = variance * t.powf(-alpha);
                grad[0] = k;
                // ∂k/∂ln ℓ = σ_f² t^(−α−1) r²
                grad[1] = k * r2 / t;
                // ∂k/∂ln α = k α ((t−1)/t − ln t)
                grad[2] = k * alpha * ((t - 1.0) / t - t.ln());
                k
            }
        }
    }

    /// The gradient of k(a, b) with respect to the log parameters given the
    /// value `k` = k(a, b) already computed (the likelihood gradient reuses
    /// the covariance matrix instead of recomputing an exponential per pair).
    #[inline]
    pub(crate) fn grad_params_from_value(&self, a: &[f64], b: &[f64], k: f64, grad: &mut [f64]) {
        match self {
            Kernel::SeIso { .. } => {
                grad[0] = k;
                grad[1] = k * self.r2(a, b);
            }
            Kernel::SeArd { lengthscales, .. } => {
                grad[0] = k;
                for (d, l) in lengthscales.iter().enumerate() {
                    let t = (a[d] - b[d]) / l;
                    grad[1 + d] = k * t * t;
                }
            }
            Kernel::RationalQuadratic { alpha, .. } => {
                let r2 = self.r2(a, b);
                let t = 1.0 + 0.5 * r2 / alpha;
                grad[0] = k;
                grad[1] = k * r2 / t;
                grad[2] = k * alpha * ((t - 1.0) / t - t.ln());
            }
        }
    }

    /// k(a, b) and its gradient with respect to `a`, written into `grad`
    /// (length of `a`). Used for ∇μ and ∇σ of the posterior.
    #[inline]
    pub fn eval_grad_x(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64 {
        match self {
            Kernel::SeIso { lengthscale, .. } => {
                let k = self.eval(a, b);
                let c = -k / (lengthscale * lengthscale);
                for d in 0..a.len() {
                    grad[d] = c * (a[d] - b[d]);
                }
                k
            }
            Kernel::SeArd { lengthscales, .. } => {
                let k = self.eval(a, b);
                for d in 0..a.len() {
                    grad[d] = -k * (a[d] - b[d]) / (lengthscales[d] * lengthscales[d]);
                }
                k
            }
            Kernel::RationalQuadratic {
                variance,
                lengthscale,
                alpha,
            } => {
                let r2 = self.r2(a, b);
                let t = 1.0 + 0.5 * r2 / alpha;
                let k = variance * t.powf(-alpha);
                // ∂k/∂a = −σ_f² t^(−α−1) (a−b)/ℓ²
                let c = -k / t / (lengthscale * lengthscale);
                for d in 0..a.len() {
                    grad[d] = c * (a[d] - b[d]);
                }
                k
            }
        }
    }
}
