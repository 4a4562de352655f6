//! # hetbo-gp
//!
//! Gaussian processes with heteroscedastic noise σ_ν(x) = z·exp(βᵀφ(x)) + ζ
//! (paper §III-C, §IV-B).
//!
//! * Model: y_i = g(x_i) + ν_i, g ~ GP(m, k), ν ~ N(0, Σ_ν),
//!   Σ_ν = diag(σ_ν(x_i)²/c_i) (c_i replicate count, 1 by default).
//!   Posterior mean and variance are the paper's eq. (posteriors); the
//!   noise model is the paper's eq. (noise-model) for the *standard
//!   deviation* σ_ν.
//! * Kernels ([`Kernel`]): SE isotropic, SE ARD, rational quadratic, each
//!   with a signal variance; gradients in their log parameters and in x.
//! * Noise ([`NoiseModel`]): homoscedastic σ_n or parametric with feature
//!   maps ([`Features`]): polynomial ([`PolyFeatures`], Legendre, additive
//!   — d·deg features — or of total degree, inputs scaled to [−1, 1] by a
//!   box or the data range), kernel features
//!   ([`KernelFeatures`], SE or RQ, fixed or learnt centres), or any
//!   [`FeatureMap`] (fixed).
//! * Learning ([`FitMethod`]): ML-II jointly over kernel and noise with
//!   analytic gradients (Rasmussen & Williams eq. 5.9) and the bounded
//!   L-BFGS of [`lbfgs`] with seeded random restarts (positive parameters
//!   in log space; every start runs 15 iterations, then only the best one
//!   continues, so restarts are cheap); the paper's two-stage regression
//!   (the residual fit maximises the likelihood of r_i ~ N(0, σ_ν(x_i)²),
//!   so it is not biased by E|r| = σ√(2/π) as a least-squares fit of
//!   q = |r| would be); MAP with log-normal
//!   / Gaussian priors, optionally a shared-scale shrinkage prior on β
//!   ([`Shrinkage`]: β_k | τ ~ N(0, τ²), τ² inverse-gamma, integrated out)
//!   so that 5–30 points can fit a model with more β's than points; or
//!   fixed parameters (the paper fits once, then
//!   keeps θ: pass `GpConfig::fixed(gp.hyper().clone())` on later data).
//! * Input warping ([`InputWarp`], `GpConfig::input_warp`): the kernel
//!   sees w(u), a Kumaraswamy CDF of each unit-cube coordinate learnt with
//!   the other hyperparameters (MAP prior ln a, ln b ~ N(0, 0.75)), so a
//!   stationary kernel can follow a narrow ridge beside a bound; the noise
//!   features see u. Gradients in a, b and through w in x are analytic.
//! * Output scaling: with `standardize` (default) y is centred and scaled
//!   by its standard deviation internally; the paper's [0, 100] scaling of
//!   returns is then unnecessary. Everything reported — hyperparameters,
//!   predictions, LML — is in the data's own units.
//! * Repeated episodes: [`Data::from_replicates`] keeps each point's mean,
//!   count and within-point sum of squares, and the likelihood adds the
//!   χ²(n_r − 1) term of the spread (HetGP, Binois et al. 2018) — exactly
//!   the likelihood of every replicate as its own row, at the cost of the
//!   distinct points; σ_ν is always one episode's standard deviation.
//! * Robustness: non-finite data is rejected naming the entry; too few
//!   points for the free parameters is an error; K + Σ that is not
//!   positive definite gets a bounded jitter escalation (relative 1e-10 →
//!   1e-4 of the mean diagonal, reported by [`Gp::jitter`]), then an error.
//!
//! ## For BO and acquisition maximisers
//!
//! * [`Gp`] is `Send + Sync` (it never holds a user feature map), so an
//!   acquisition maximiser may evaluate it from rayon threads.
//! * [`Gp::predict_with_grad`] gives μ, σ and ∇ₓμ, ∇ₓσ (SE/ARD/RQ), so
//!   ∇UCB = ∇μ + κ∇σ; [`Gp::predict_latent_batch`] scores many candidates
//!   (blocks of 128 points share one gemm-based triangular solve with the
//!   stored Cholesky factor and run on rayon threads).
//! * [`lbfgs::minimize`] is a bounded L-BFGS usable for acquisitions.
//! * Keeping θ fixed after a first fit (the paper):
//!   `Gp::fit(&data, &GpConfig::fixed(first.hyper().clone()))` costs one
//!   Cholesky; warm-starting a refit: set `cfg.init = Some(prev.hyper().clone())`
//!   (the warm start replaces the two-stage start; a coarser
//!   [`GpConfig::ftol`] suits a loop that refits at every step).
//! * Noise recovery (σ = 0.1 + x², 400 points, `tests/recovery.rs`): mean
//!   RMSE(σ_ν)/mean σ over seeds 0–5 is 6.2 % (degree-2 polynomial, ML),
//!   9.1 % (3 SE features, learnt centres, ML), 8.7 % (4 RQ features,
//!   learnt centres, MAP). Single seeds reach 12 % (polynomial) and 15 %
//!   (kernel features); an oracle fit of the same model to the true
//!   residuals spreads as much, so 400 points do not pin σ_ν down further
//!   (`examples/recovery_study.rs`). Fixed centres on a 5-point grid give
//!   ≈ 10 % (seeds 0–9): more free weights than these data support.
//! * Speed: one LML + gradient costs a blocked Cholesky and inverse
//!   (O(n³), through matrixmultiply's gemm) plus O(n²) kernel work; by
//!   default hyperparameters are learnt on a seeded subset of at most 200
//!   points ([`GpConfig::max_fit_points`]) and the posterior uses all points.
//!
//! ## Use
//!
//! ```
//! use hetbo_gp::{Data, Gp, GpConfig, KernelKind, NoiseSpec};
//! let x: Vec<Vec<f64>> = (0..20).map(|i| vec![i as f64 / 19.0]).collect();
//! let y: Vec<f64> = x.iter().map(|p| (6.0 * p[0]).sin()).collect();
//! let data = Data::new(x, y).unwrap();
//! let gp = Gp::fit(&data, &GpConfig::new(KernelKind::SeIso, NoiseSpec::Homoscedastic)).unwrap();
//! let p = gp.predict(&[0.5]).unwrap();
//! assert!((p.mean - 3.0f64.sin()).abs() < 0.05);
//! let g = gp.predict_with_grad(&[0.5]).unwrap(); // ∇μ, ∇σ for UCB
//! assert_eq!(g.d_mean.len(), 1);
//! ```

// Index loops over several parallel arrays read closer to the maths.
#![allow(clippy::needless_range_loop)]

mod chol;
pub mod data;
pub mod error;
pub mod features;
mod fit;
mod gp;
pub mod input_warp;
pub mod kernel;
pub mod lbfgs;
pub mod noise;

pub use data::Data;
pub use error::Error;
pub use features::{FeatureKernel, Features, InputBox, KernelFeatures, PolyBasis, PolyFeatures};
pub use gp::{
    hyper_from_params, hyper_to_params, log_marginal_likelihood, param_names, FitMethod, FitReport,
    Gp, GpConfig, Hyper, LatentGrad, ParamPrior, Prediction, Priors, Shrinkage, StartReport,
};
pub use input_warp::InputWarp;
pub use kernel::{Kernel, KernelKind};
pub use noise::{NoiseModel, NoiseSpec};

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
