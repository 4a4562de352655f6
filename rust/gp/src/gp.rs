//! The GP: configuration, learning (ML-II, two-stage, MAP), posterior
//! (paper eq. (posteriors)).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::borrow::Cow;

use crate::chol;
use crate::data::Data;
use crate::error::{Error, Result};
use crate::features::{Features, InputBox, PolyFeatures};
use crate::fit::{self, NoiseKind, PriorVec, Problem, Workspace};
use crate::input_warp::{self, InputWarp};
use crate::kernel::{Kernel, KernelKind};
use crate::lbfgs::{self, LbfgsOptions, Stop};
use crate::noise::{NoiseModel, NoiseSpec};
use crate::FeatureMap;

/// Hyperparameters: kernel and noise model, in the data's own units.
#[derive(Clone, Debug, PartialEq)]
pub struct Hyper {
    /// Kernel of the latent reward.
    pub kernel: Kernel,
    /// Observation-noise model.
    pub noise: NoiseModel,
    /// Warp of the kernel's inputs ([`GpConfig::input_warp`]); the noise
    /// features see the inputs unwarped.
    pub input_warp: Option<InputWarp>,
}

/// Priors of [`FitMethod::Map`]: ln θ ~ N(ln θ₀, log_sd²) for positive
/// parameters (log-normal priors, as in the paper's robot experiment),
/// β ~ N(0, beta_sd²), learnt centres ~ N(c₀, centre_sd²) in scaled units.
/// The MAP is taken over the log-space parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Priors {
    /// Standard deviation of ln θ for positive parameters.
    pub log_sd: f64,
    /// Standard deviation of each β_k.
    pub beta_sd: f64,
    /// Standard deviation of each learnt centre coordinate (scaled units, box = [−1, 1]).
    pub centre_sd: f64,
    /// Prior medians θ₀ in data units; `None`: the default start point
    /// (σ_f² = var y, ℓ = 0.3 × data range, σ_n = z = 0.3 std y, ζ = 0.05 std y).
    pub median: Option<Hyper>,
    /// Per-parameter priors that replace the ones above, by name.
    pub by_name: Vec<ParamPrior>,
    /// Shrinkage of β: instead of independent N(0, beta_sd²), the β's share
    /// one scale τ² ~ InvGamma(shape, scale), integrated out (a
    /// multivariate Student-t). With few points this keeps σ_ν near
    /// constant unless the data say otherwise. A `beta` entry of
    /// `by_name` replaces it.
    pub beta_shrinkage: Option<Shrinkage>,
}

/// Hyper-prior of [`Priors::beta_shrinkage`]: τ² ~ InvGamma(shape, scale).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shrinkage {
    /// a > 0 (the marginal of each β_k is a Student-t with 2a degrees of freedom).
    pub shape: f64,
    /// b > 0 (the t's scale is √(b/a)).
    pub scale: f64,
}

impl Default for Shrinkage {
    /// a = 1, b = 0.5: a Student-t with 2 degrees of freedom and scale 0.7
    /// per β_k — heavy tails, so a real noise trend survives, while the
    /// shared scale stops many weak β's from fitting noise.
    fn default() -> Self {
        Shrinkage {
            shape: 1.0,
            scale: 0.5,
        }
    }
}

/// A prior on every parameter called `name`, in the GP's standardised
/// units (y divided by its standard deviation, x as the GP sees it — for
/// hetbo-opt's BO, the unit cube of the search space): for a
/// positive parameter ln θ ~ N(mean, sd²), for β_k β_k ~ N(mean, sd²).
///
/// Names: `variance` (signal variance σ_f²), `lengthscale` (every ℓ of
/// the kernel), `alpha` (RQ), `sigma_n` (homoscedastic noise), `z`, `beta`
/// (every β_k), `zeta`, `warp_a`, `warp_b` (the input warp's
/// concentrations, default ln a, ln b ~ N(0, 0.75)).
#[derive(Clone, Debug, PartialEq)]
pub struct ParamPrior {
    /// Parameter name, as above.
    pub name: String,
    /// Mean (of ln θ for positive parameters).
    pub mean: f64,
    /// Standard deviation, > 0.
    pub sd: f64,
}

/// The [`ParamPrior`] name of a [`param_names`] entry: `ln lengthscale[1]` → `lengthscale`.
fn prior_name(param: &str) -> &str {
    let p = param.strip_prefix("ln ").unwrap_or(param);
    p.split('[').next().unwrap_or(p)
}

impl Default for Priors {
    fn default() -> Self {
        Priors {
            log_sd: 1.5,
            beta_sd: 2.0,
            centre_sd: 0.5,
            median: None,
            by_name: Vec::new(),
            beta_shrinkage: None,
        }
    }
}

/// How to learn the hyperparameters.
// A configuration value made once per fit: its size does not matter, and a
// boxed `Priors` would only make it clumsier to build.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum FitMethod {
    /// No learning: use [`GpConfig::init`] as is (the paper keeps θ fixed
    /// after a first fit).
    Fixed,
    /// ML-II: maximise the log marginal likelihood jointly over kernel and
    /// noise parameters.
    MaxLikelihood,
    /// The paper's two-stage regression (§IV-B): least squares
    /// ĝ = αᵀψ(x) with polynomial features ψ of total degree `mean_degree`
    /// (plus a constant), residuals q = |y − ĝ|, noise model fitted to q by
    /// maximum likelihood of q ~ |N(0, σ_ν²)| (least squares on q would
    /// underestimate σ_ν by √(2/π)), then the kernel by ML with the noise fixed.
    TwoStage {
        /// Total degree of the mean regression.
        mean_degree: usize,
    },
    /// Maximum a posteriori with [`Priors`].
    Map(Priors),
}

/// Configuration of [`Gp::fit`].
#[derive(Clone, Debug)]
pub struct GpConfig {
    /// Kernel kind.
    pub kernel: KernelKind,
    /// Noise model kind and feature map.
    pub noise: NoiseSpec,
    /// Learning method.
    pub method: FitMethod,
    /// Start point of the optimiser (data units); required by
    /// [`FitMethod::Fixed`]. `None`: data-driven defaults (and, for
    /// parametric noise under ML/MAP, a two-stage start as well; a given
    /// `init` is taken as a warm start and replaces that extra start).
    pub init: Option<Hyper>,
    /// Random restarts in addition to the start point.
    pub restarts: usize,
    /// L-BFGS iterations of the best start (every start gets 15 before
    /// they are compared).
    pub max_iters: usize,
    /// L-BFGS stops when an iteration improves the objective by less than
    /// `ftol` relative to its magnitude (default 1e-8). A BO loop that
    /// refits at every step from the previous fit may use a coarser value:
    /// the next refit continues from where this one stopped.
    pub ftol: f64,
    /// Seed of the restarts and of the subset (deterministic for a seed).
    pub seed: u64,
    /// Standardise y (prior mean = mean y, hyperparameters searched in units
    /// of std y); otherwise prior mean 0 and unit scale (scikit-learn's
    /// `normalize_y=False`). Reported values are in data units either way.
    pub standardize: bool,
    /// Learn hyperparameters on at most this many points (a seeded random
    /// subset), then condition on all; 0 = all points.
    pub max_fit_points: usize,
    /// Run restarts in parallel (rayon).
    pub parallel: bool,
    /// Learn a Kumaraswamy warp of each input ([`InputWarp`]) with the
    /// other hyperparameters; the inputs must lie in the unit cube.
    pub input_warp: bool,
}

impl GpConfig {
    /// ML-II with 2 random restarts (plus the default start and, for
    /// parametric noise, a two-stage start), 15 L-BFGS iterations each
    /// before the best start continues to 60,
    /// standardised y, hyperparameters learnt on at most 200 points.
    pub fn new(kernel: KernelKind, noise: NoiseSpec) -> GpConfig {
        GpConfig {
            kernel,
            noise,
            method: FitMethod::MaxLikelihood,
            init: None,
            restarts: 2,
            max_iters: 60,
            ftol: 1e-8,
            seed: 0,
            standardize: true,
            max_fit_points: 200,
            parallel: true,
            input_warp: false,
        }
    }

    /// Conditions on data with fixed hyperparameters `hyper`.
    pub fn fixed(hyper: Hyper) -> GpConfig {
        let mut c = GpConfig::new(hyper.kernel.kind(), hyper.noise.spec());
        c.input_warp = hyper.input_warp.is_some();
        c.method = FitMethod::Fixed;
        c.init = Some(hyper);
        c
    }
}

/// One optimiser start of a fit.
#[derive(Clone, Debug)]
pub struct StartReport {
    /// Objective reached (LML or log posterior, standardised units), −∞ if failed.
    pub objective: f64,
    /// L-BFGS iterations.
    pub iters: usize,
    /// Objective evaluations.
    pub evals: usize,
    /// Why it stopped (`None` if the start point was unusable).
    pub stop: Option<Stop>,
}

/// What [`Gp::fit`] did.
#[derive(Clone, Debug)]
pub struct FitReport {
    /// The optimiser starts (empty for [`FitMethod::Fixed`]).
    pub starts: Vec<StartReport>,
    /// Points used for hyperparameter learning.
    pub fit_points: usize,
    /// Log prior density of the chosen parameters (MAP only).
    pub log_prior: Option<f64>,
}

/// Posterior prediction at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// Latent mean μ(x).
    pub mean: f64,
    /// Latent variance σ²(x) (without observation noise).
    pub latent_var: f64,
    /// Noise variance σ_ν(x)² of one observation.
    pub noise_var: f64,
}

/// Latent mean and standard deviation with gradients with respect to x.
#[derive(Clone, Debug, PartialEq)]
pub struct LatentGrad {
    /// μ(x).
    pub mean: f64,
    /// σ(x) (latent standard deviation).
    pub std: f64,
    /// ∇ₓμ.
    pub d_mean: Vec<f64>,
    /// ∇ₓσ (0 where σ vanishes).
    pub d_std: Vec<f64>,
}

/// A GP conditioned on data.
///
/// `Send + Sync`: it never holds a user feature map.
#[derive(Clone, Debug)]
pub struct Gp {
    n: usize,
    d: usize,
    /// The kernel's view of the training inputs: w(x) with an input warp.
    x: Vec<f64>,
    y_mean: f64,
    y_scale: f64,
    /// Hyperparameters in standardised units.
    hyper_std: Hyper,
    hyper: Hyper,
    l: Vec<f64>,
    alpha: Vec<f64>,
    lml: f64,
    jitter: f64,
    report: FitReport,
}

struct Layout {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

fn defaults_std(kind: KernelKind, spec: &NoiseSpec, ranges: &[f64], warp: bool) -> Hyper {
    let mean_range = ranges.iter().sum::<f64>() / ranges.len() as f64;
    let kernel = match kind {
        KernelKind::SeIso => Kernel::SeIso {
            variance: 1.0,
            lengthscale: 0.3 * mean_range,
        },
        KernelKind::SeArd => Kernel::SeArd {
            variance: 1.0,
            lengthscales: ranges.iter().map(|r| 0.3 * r).collect(),
        },
        KernelKind::RationalQuadratic => Kernel::RationalQuadratic {
            variance: 1.0,
            lengthscale: 0.3 * mean_range,
            alpha: 1.0,
        },
    };
    let noise = match spec {
        NoiseSpec::Homoscedastic => NoiseModel::Homoscedastic { sigma: 0.3 },
        NoiseSpec::Parametric(f) => NoiseModel::Parametric {
            z: 0.3,
            beta: vec![0.0; f.dim()],
            zeta: 0.05,
            features: f.clone(),
        },
    };
    Hyper {
        kernel,
        noise,
        input_warp: warp.then(|| InputWarp::identity(ranges.len())),
    }
}

fn check_hyper_matches(
    h: &Hyper,
    kind: KernelKind,
    spec: &NoiseSpec,
    warp: bool,
    d: usize,
) -> Result<()> {
    h.kernel.validate(d)?;
    h.noise.validate()?;
    let mismatch = match (&h.input_warp, warp) {
        (Some(w), true) => {
            w.validate(d)?;
            None
        }
        (None, false) => None,
        (None, true) => {
            Some("the configuration learns an input warp and the given hyperparameters have none")
        }
        (Some(_), false) => {
            Some("the given hyperparameters have an input warp and the configuration has none")
        }
    };
    if let Some(why) = mismatch {
        return Err(Error::InvalidParameter {
            name: "init input_warp".into(),
            value: f64::NAN,
            why: why.into(),
        });
    }
    if h.kernel.kind() != kind {
        return Err(Error::InvalidParameter {
            name: "init kernel".into(),
            value: f64::NAN,
            why: format!(
                "kind {:?} differs from the configured {:?}",
                h.kernel.kind(),
                kind
            ),
        });
    }
    let same = match (&h.noise, spec) {
        (NoiseModel::Homoscedastic { .. }, NoiseSpec::Homoscedastic) => true,
        (NoiseModel::Parametric { features, .. }, NoiseSpec::Parametric(f)) => {
            std::mem::discriminant(features) == std::mem::discriminant(f)
                && features.dim() == f.dim()
        }
        _ => false,
    };
    if !same {
        return Err(Error::InvalidParameter {
            name: "init noise".into(),
            value: f64::NAN,
            why: "noise model differs from the configured one".into(),
        });
    }
    Ok(())
}

fn to_std(h: &Hyper, s: f64) -> Hyper {
    Hyper {
        kernel: h.kernel.with_variance_scaled(1.0 / (s * s)),
        noise: h.noise.scaled(1.0 / s),
        input_warp: h.input_warp.clone(),
    }
}

fn from_std(h: &Hyper, s: f64) -> Hyper {
    Hyper {
        kernel: h.kernel.with_variance_scaled(s * s),
        noise: h.noise.scaled(s),
        input_warp: h.input_warp.clone(),
    }
}

/// `[kernel…, noise…, (ln a…, ln b…)]`.
fn theta_of(h: &Hyper) -> Vec<f64> {
    let mut t = h.kernel.log_params();
    t.extend(fit::noise_params(&h.noise));
    if let Some(w) = &h.input_warp {
        t.extend(w.log_params());
    }
    t
}

fn hyper_of(template: &Hyper, theta: &[f64]) -> Result<Hyper> {
    let mut kernel = template.kernel.clone();
    let nk = kernel.n_params();
    kernel.set_log_params(&theta[..nk])?;
    let nn = fit::noise_params(&template.noise).len();
    let noise = fit::noise_from_params(&template.noise, &theta[nk..nk + nn])?;
    let input_warp = template
        .input_warp
        .as_ref()
        .map(|_| InputWarp::from_log_params(&theta[nk + nn..]));
    Ok(Hyper {
        kernel,
        noise,
        input_warp,
    })
}

/// Bounds of θ in standardised units.
fn bounds(h: &Hyper, ranges: &[f64]) -> Layout {
    let mut lo = Vec::new();
    let mut hi = Vec::new();
    let mean_range = ranges.iter().sum::<f64>() / ranges.len() as f64;
    lo.push(1e-3f64.ln());
    hi.push(1e2f64.ln());
    match &h.kernel {
        Kernel::SeIso { .. } => {
            lo.push((1e-2 * mean_range).ln());
            hi.push((1e2 * mean_range).ln());
        }
        Kernel::SeArd { .. } => {
            for r in ranges {
                lo.push((1e-2 * r).ln());
                hi.push((1e2 * r).ln());
            }
        }
        Kernel::RationalQuadratic { .. } => {
            lo.push((1e-2 * mean_range).ln());
            hi.push((1e2 * mean_range).ln());
            lo.push(1e-2f64.ln());
            hi.push(1e3f64.ln());
        }
    }
    match &h.noise {
        NoiseModel::Homoscedastic { .. } => {
            lo.push(1e-4f64.ln());
            hi.push(10f64.ln());
        }
        NoiseModel::Parametric { beta, features, .. } => {
            lo.push(1e-5f64.ln());
            hi.push(10f64.ln());
            for _ in beta {
                lo.push(-30.0);
                hi.push(30.0);
            }
            lo.push(1e-6f64.ln());
            hi.push(10f64.ln());
            for _ in 0..features.n_learnt() {
                lo.push(-2.0);
                hi.push(2.0);
            }
        }
    }
    if let Some(w) = &h.input_warp {
        let (a, c) = input_warp::CONCENTRATION_BOUNDS;
        for _ in 0..2 * w.dim() {
            lo.push(a.ln());
            hi.push(c.ln());
        }
    }
    Layout { lo, hi }
}

fn random_start(base: &[f64], b: &Layout, nk: usize, h: &Hyper, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut t = base.to_vec();
    // Kernel: uniform in log space over a sensible sub-range of the bounds.
    for q in 0..nk {
        let (lo, hi) = (b.lo[q], b.hi[q]);
        let (a, c) = if q == 0 {
            ((0.1f64).ln(), (10f64).ln())
        } else {
            // lengthscales: 5 % .. 200 % of range ; alpha: 0.1 .. 10
            let mid = 0.5 * (lo + hi);
            (mid - 3.0, mid + 0.7)
        };
        t[q] = rng.random_range(a.max(lo)..c.min(hi));
    }
    if matches!(h.kernel, Kernel::RationalQuadratic { .. }) {
        t[nk - 1] = rng.random_range((0.1f64).ln()..(10f64).ln());
    }
    match &h.noise {
        NoiseModel::Homoscedastic { .. } => {
            t[nk] = rng.random_range((0.01f64).ln()..(1f64).ln());
        }
        NoiseModel::Parametric { beta, features, .. } => {
            let m = beta.len();
            t[nk] = rng.random_range((0.01f64).ln()..(1f64).ln());
            for k in 0..m {
                let e: f64 = StandardNormal.sample(rng);
                t[nk + 1 + k] = 0.5 * e;
            }
            t[nk + 1 + m] = rng.random_range((1e-3f64).ln()..(0.3f64).ln());
            for q in 0..features.n_learnt() {
                let e: f64 = StandardNormal.sample(rng);
                t[nk + 2 + m + q] = (base[nk + 2 + m + q] + 0.1 * e).clamp(-2.0, 2.0);
            }
        }
    }
    if let Some(w) = &h.input_warp {
        // Near the identity: ln a, ln b ~ N(0, 0.5²), within the bounds.
        let start = t.len() - 2 * w.dim();
        for q in start..t.len() {
            let e: f64 = StandardNormal.sample(rng);
            t[q] = (0.5 * e).clamp(b.lo[q], b.hi[q]);
        }
    }
    t
}

/// Fraction of the y range below which standardisation uses scale 1.
const MIN_SCALE: f64 = 1e-12;

impl Gp {
    /// Fits hyperparameters per `cfg` and conditions on `data`.
    ///
    /// Errors: too few points for the free parameters, a custom feature map
    /// without features in `data`, K + Σ not positive definite even with
    /// the largest jitter, or every optimiser start failing.
    pub fn fit(data: &Data, cfg: &GpConfig) -> Result<Gp> {
        let n = data.len();
        let d = data.dim();
        if !(cfg.ftol.is_finite() && cfg.ftol >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "GpConfig::ftol".into(),
                value: cfg.ftol,
                why: "must be finite and >= 0".into(),
            });
        }
        // Output standardisation.
        let (y_mean, y_scale) = if cfg.standardize {
            let m = data.y.iter().sum::<f64>() / n as f64;
            let v = data.y.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / n as f64;
            let s = v.sqrt();
            (
                m,
                if s > MIN_SCALE * m.abs().max(1.0) {
                    s
                } else {
                    1.0
                },
            )
        } else {
            (0.0, 1.0)
        };
        let ranges: Vec<f64> = {
            let b = InputBox::from_points(&data.points())?;
            (0..d).map(|k| b.hi()[k] - b.lo()[k]).collect()
        };
        let init_std = match &cfg.init {
            Some(h) => {
                check_hyper_matches(h, cfg.kernel, &cfg.noise, cfg.input_warp, d)?;
                to_std(h, y_scale)
            }
            None => {
                if cfg.method == FitMethod::Fixed {
                    return Err(Error::InvalidParameter {
                        name: "init".into(),
                        value: f64::NAN,
                        why: "FitMethod::Fixed needs GpConfig::init".into(),
                    });
                }
                let h = defaults_std(cfg.kernel, &cfg.noise, &ranges, cfg.input_warp);
                h.kernel.validate(d)?;
                h
            }
        };
        if let NoiseSpec::Parametric(f) = &cfg.noise {
            check_features(f, data, d)?;
        }
        let mut report = FitReport {
            starts: Vec::new(),
            fit_points: n,
            log_prior: None,
        };
        let hyper_std = match &cfg.method {
            FitMethod::Fixed => init_std,
            method => {
                // Hyperparameter learning, possibly on a subset.
                let idx: Vec<usize> = if cfg.max_fit_points > 0 && n > cfg.max_fit_points {
                    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_5eed);
                    let mut all: Vec<usize> = (0..n).collect();
                    for i in 0..cfg.max_fit_points {
                        let j = rng.random_range(i..n);
                        all.swap(i, j);
                    }
                    let mut s = all[..cfg.max_fit_points].to_vec();
                    s.sort_unstable();
                    s
                } else {
                    (0..n).collect()
                };
                report.fit_points = idx.len();
                let sub = subset(data, &idx);
                learn(
                    &sub,
                    cfg,
                    method,
                    init_std,
                    y_mean,
                    y_scale,
                    &ranges,
                    &mut report,
                )?
            }
        };
        Gp::condition(data, hyper_std, y_mean, y_scale, report)
    }

    fn condition(
        data: &Data,
        hyper_std: Hyper,
        y_mean: f64,
        y_scale: f64,
        report: FitReport,
    ) -> Result<Gp> {
        let n = data.len();
        let d = data.dim();
        let prob = problem(data, &hyper_std, y_mean, y_scale, None)?;
        let mut ws = Workspace::default();
        let theta = theta_of(&hyper_std);
        let lml_std = prob.eval(&theta, None, &mut ws)?;
        let jitter = ws.jitter;
        let l = std::mem::take(&mut ws.l);
        // Each replicate is one observation in the data's units.
        let n_obs = n as f64
            + prob
                .within
                .as_ref()
                .map_or(0.0, |w| w.iter().map(|p| p.0).sum());
        let lml = lml_std - n_obs * y_scale.ln();
        let hyper = from_std(&hyper_std, y_scale);
        let x = match &hyper_std.input_warp {
            Some(w) => {
                let mut x = data.x.clone();
                for i in 0..n {
                    w.apply(data.x(i), &mut x[i * d..(i + 1) * d], None);
                }
                x
            }
            None => data.x.clone(),
        };
        Ok(Gp {
            n,
            d,
            x,
            y_mean,
            y_scale,
            hyper_std,
            hyper,
            l,
            alpha: ws.alpha,
            lml,
            jitter,
            report,
        })
    }

    /// Fitted hyperparameters (data units).
    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }
    /// Log marginal likelihood log p(y | X, θ) in data units.
    pub fn lml(&self) -> f64 {
        self.lml
    }
    /// Relative diagonal jitter that was needed (0 normally; at most 1e-4).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }
    /// What the fit did.
    pub fn report(&self) -> &FitReport {
        &self.report
    }
    /// Number of training points.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.d
    }
    /// Prior mean of y (mean of y when standardised, else 0).
    pub fn y_mean(&self) -> f64 {
        self.y_mean
    }
    /// Output scale (std of y when standardised, else 1).
    pub fn y_scale(&self) -> f64 {
        self.y_scale
    }

    fn check_x(&self, x: &[f64]) -> Result<()> {
        if x.len() != self.d {
            return Err(Error::Dimension {
                what: "prediction point".into(),
                expected: self.d,
                got: x.len(),
            });
        }
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidData(format!(
                "prediction point x[{k}] = {} is not finite",
                x[k]
            )));
        }
        if self.hyper_std.input_warp.is_some() {
            input_warp::check_unit(x, self.d, "prediction point")?;
        }
        Ok(())
    }

    /// The kernel's view of a checked point `x` (w(x) with an input warp,
    /// `x` itself without one), and w'(x) when `dx`.
    fn kernel_input<'x>(&self, x: &'x [f64], dx: Option<&mut [f64]>) -> Cow<'x, [f64]> {
        match &self.hyper_std.input_warp {
            Some(w) => {
                let mut out = vec![0.0; x.len()];
                w.apply(x, &mut out, dx);
                Cow::Owned(out)
            }
            None => {
                if let Some(g) = dx {
                    g.iter_mut().for_each(|v| *v = 1.0);
                }
                Cow::Borrowed(x)
            }
        }
    }

    /// Latent mean μ(x) and variance σ²(x) (eq. (posteriors)).
    pub fn predict_latent(&self, x: &[f64]) -> Result<(f64, f64)> {
        self.check_x(x)?;
        let (n, d) = (self.n, self.d);
        let k = &self.hyper_std.kernel;
        let x = &self.kernel_input(x, None)[..];
        let mut v: Vec<f64> = (0..n)
            .map(|j| k.eval(x, &self.x[j * d..(j + 1) * d]))
            .collect();
        let mean: f64 = v.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        chol::solve_l(&self.l, n, &mut v);
        let var = (k.variance() - v.iter().map(|a| a * a).sum::<f64>()).max(0.0);
        Ok((
            self.y_mean + self.y_scale * mean,
            self.y_scale * self.y_scale * var,
        ))
    }

    /// Latent mean and variance at many points: blocks of points share one
    /// multi-right-hand-side triangular solve (gemm-based, far faster than
    /// repeated [`Gp::predict_latent`]); blocks run on rayon threads, the
    /// result is in input order and does not depend on the thread count.
    pub fn predict_latent_batch(&self, xs: &[Vec<f64>]) -> Result<Vec<(f64, f64)>> {
        for x in xs {
            self.check_x(x)?;
        }
        const BLOCK: usize = 128;
        let blocks: Vec<Vec<(f64, f64)>> = if xs.len() > BLOCK {
            xs.par_chunks(BLOCK).map(|c| self.latent_block(c)).collect()
        } else {
            vec![self.latent_block(xs)]
        };
        Ok(blocks.into_iter().flatten().collect())
    }

    /// [`Gp::predict_latent_batch`] on one block of checked points.
    fn latent_block(&self, xs: &[Vec<f64>]) -> Vec<(f64, f64)> {
        let (n, d, m) = (self.n, self.d, xs.len());
        let k = &self.hyper_std.kernel;
        // K* (n × m, column-major): column p holds k(x_j, xs[p]).
        let mut ks = vec![0.0; n * m];
        for (p, x) in xs.iter().enumerate() {
            let col = &mut ks[p * n..(p + 1) * n];
            let x = &self.kernel_input(x, None)[..];
            for j in 0..n {
                col[j] = k.eval(x, &self.x[j * d..(j + 1) * d]);
            }
        }
        let means: Vec<f64> = ks
            .chunks(n.max(1))
            .take(m)
            .map(|col| col.iter().zip(&self.alpha).map(|(a, b)| a * b).sum())
            .collect();
        chol::solve_l_multi(&self.l, n, &mut ks, m);
        let s2 = self.y_scale * self.y_scale;
        (0..m)
            .map(|p| {
                let v = &ks[p * n..(p + 1) * n];
                let var = (k.variance() - v.iter().map(|a| a * a).sum::<f64>()).max(0.0);
                (self.y_mean + self.y_scale * means[p], s2 * var)
            })
            .collect()
    }

    /// Latent mean and standard deviation with their gradients in x (for
    /// gradient-based acquisition maximisation, e.g. ∇UCB = ∇μ + κ∇σ).
    pub fn predict_with_grad(&self, x: &[f64]) -> Result<LatentGrad> {
        self.check_x(x)?;
        let (n, d) = (self.n, self.d);
        let k = &self.hyper_std.kernel;
        // Chain rule through the warp: ∇ₓ = w'(x) ⊙ ∇_w.
        let mut wd = vec![1.0; d];
        let x = &self.kernel_input(x, Some(&mut wd))[..];
        let mut kv = vec![0.0; n];
        let mut dk = vec![0.0; n * d];
        for j in 0..n {
            kv[j] = k.eval_grad_x(x, &self.x[j * d..(j + 1) * d], &mut dk[j * d..(j + 1) * d]);
        }
        let mean: f64 = kv.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        let mut d_mean = vec![0.0; d];
        for j in 0..n {
            for q in 0..d {
                d_mean[q] += self.alpha[j] * dk[j * d + q];
            }
        }
        // w = (K+Σ)⁻¹ k*
        let mut w = kv.clone();
        chol::solve_l(&self.l, n, &mut w);
        let quad: f64 = w.iter().map(|a| a * a).sum();
        chol::solve_lt(&self.l, n, &mut w);
        let var = (k.variance() - quad).max(0.0);
        let std = var.sqrt();
        let mut d_std = vec![0.0; d];
        if std > 1e-12 * k.variance().sqrt() {
            for j in 0..n {
                for q in 0..d {
                    // ∂σ² = −2 wᵀ ∂k*, ∂σ = ∂σ² / (2σ)
                    d_std[q] -= w[j] * dk[j * d + q] / std;
                }
            }
        }
        let s = self.y_scale;
        Ok(LatentGrad {
            mean: self.y_mean + s * mean,
            std: s * std,
            d_mean: d_mean.iter().zip(&wd).map(|(v, w)| s * v * w).collect(),
            d_std: d_std.iter().zip(&wd).map(|(v, w)| s * v * w).collect(),
        })
    }

    /// Noise standard deviation σ_ν(x) (built-in feature maps).
    pub fn noise_std(&self, x: &[f64]) -> Result<f64> {
        self.check_x(x)?;
        self.hyper.noise.std(x)
    }

    /// σ_ν(x) with the user's map for custom features.
    pub fn noise_std_with(&self, x: &[f64], map: &dyn FeatureMap) -> Result<f64> {
        self.check_x(x)?;
        self.hyper.noise.std_with(x, map)
    }

    /// Latent mean, latent variance and noise variance (built-in feature maps).
    pub fn predict(&self, x: &[f64]) -> Result<Prediction> {
        let (mean, latent_var) = self.predict_latent(x)?;
        let s = self.noise_std(x)?;
        Ok(Prediction {
            mean,
            latent_var,
            noise_var: s * s,
        })
    }

    /// [`Gp::predict`] for custom feature maps.
    pub fn predict_with(&self, x: &[f64], map: &dyn FeatureMap) -> Result<Prediction> {
        let (mean, latent_var) = self.predict_latent(x)?;
        let s = self.noise_std_with(x, map)?;
        Ok(Prediction {
            mean,
            latent_var,
            noise_var: s * s,
        })
    }
}

fn check_features(f: &Features, data: &Data, d: usize) -> Result<()> {
    match f {
        Features::Polynomial(p) => {
            if p.input_dim() != d {
                return Err(Error::Dimension {
                    what: "polynomial feature box".into(),
                    expected: d,
                    got: p.input_dim(),
                });
            }
        }
        Features::Kernel(k) => {
            if k.scaling().dim() != d {
                return Err(Error::Dimension {
                    what: "kernel feature box".into(),
                    expected: d,
                    got: k.scaling().dim(),
                });
            }
        }
        Features::Custom { dim } => match &data.phi {
            None => {
                return Err(Error::FeatureMapRequired(
                    "call Data::with_features(map) before fitting".into(),
                ))
            }
            Some((m, _)) if m != dim => {
                return Err(Error::Dimension {
                    what: "custom features in the data".into(),
                    expected: *dim,
                    got: *m,
                })
            }
            _ => {}
        },
    }
    Ok(())
}

fn subset(data: &Data, idx: &[usize]) -> Data {
    if idx.len() == data.len() {
        return data.clone();
    }
    let d = data.dim;
    let mut x = Vec::with_capacity(idx.len() * d);
    let mut y = Vec::with_capacity(idx.len());
    let mut counts = Vec::with_capacity(idx.len());
    for &i in idx {
        x.extend_from_slice(data.x(i));
        y.push(data.y[i]);
        counts.push(data.counts[i]);
    }
    let ss = data
        .ss
        .as_ref()
        .map(|s| idx.iter().map(|&i| s[i]).collect());
    let phi = data.phi.as_ref().map(|(m, p)| {
        let mut q = Vec::with_capacity(idx.len() * m);
        for &i in idx {
            q.extend_from_slice(&p[i * m..(i + 1) * m]);
        }
        (*m, q)
    });
    Data {
        x,
        dim: d,
        y,
        counts,
        ss,
        phi,
    }
}

fn problem<'a>(
    data: &'a Data,
    h: &Hyper,
    y_mean: f64,
    y_scale: f64,
    prior: Option<PriorVec>,
) -> Result<Problem<'a>> {
    let n = data.len();
    let d = data.dim();
    let noise = match &h.noise {
        NoiseModel::Homoscedastic { .. } => NoiseKind::Homo,
        NoiseModel::Parametric { features, .. } => match features {
            Features::Kernel(k) if k.learns_centres() => NoiseKind::Learnt { feats: k.clone() },
            Features::Custom { dim } => match &data.phi {
                Some((m, phi)) if m == dim => NoiseKind::Fixed {
                    m: *m,
                    phi: phi.clone(),
                },
                _ => {
                    return Err(Error::FeatureMapRequired(
                        "call Data::with_features(map) before fitting".into(),
                    ))
                }
            },
            f => {
                let m = f.dim();
                let mut phi = vec![0.0; n * m];
                for i in 0..n {
                    f.eval(data.x(i), &mut phi[i * m..(i + 1) * m])
                        .map_err(|e| match e {
                            Error::FeatureMap { source, .. } => {
                                Error::FeatureMap { index: i, source }
                            }
                            e => e,
                        })?;
                }
                NoiseKind::Fixed { m, phi }
            }
        },
    };
    let nn = fit::n_noise_params(&noise);
    let nw = match &h.input_warp {
        Some(w) => {
            w.validate(d)?;
            input_warp::check_unit(&data.x, d, "training input")?;
            2 * d
        }
        None => 0,
    };
    Ok(Problem {
        n,
        d,
        x: &data.x,
        y: data.y.iter().map(|y| (y - y_mean) / y_scale).collect(),
        inv_counts: data.counts.iter().map(|c| 1.0 / c).collect(),
        within: data.ss.as_ref().map(|ss| {
            ss.iter()
                .zip(&data.counts)
                .map(|(s, c)| (c - 1.0, s / (y_scale * y_scale)))
                .collect()
        }),
        nk: h.kernel.n_params(),
        kernel: h.kernel.clone(),
        noise,
        nn,
        nw,
        prior,
    })
}

fn too_few(n: usize, what: String, needed: usize) -> Result<()> {
    if n < needed {
        return Err(Error::TooFewPoints {
            n,
            needed: what,
            needed_points: needed,
        });
    }
    Ok(())
}

/// L-BFGS iterations every start gets before the starts are compared.
const SCREEN_ITERS: usize = 15;

/// Maximises `prob.eval` over the free entries of θ (mask) from several
/// starts, in two phases: every start runs [`SCREEN_ITERS`] iterations
/// (in parallel when `cfg.parallel`), then only the best one, if not yet
/// converged, continues to `cfg.max_iters`. Starts heading for a poor local
/// optimum are dropped early instead of being run to convergence, so extra
/// restarts cost little; the order of starts and results is fixed, so the
/// outcome is the same for any thread count.
fn optimise(
    prob: &Problem<'_>,
    starts: Vec<Vec<f64>>,
    free: &[bool],
    b: &Layout,
    cfg: &GpConfig,
    report: &mut FitReport,
) -> Result<(Vec<f64>, f64)> {
    let free_idx: Vec<usize> = (0..free.len()).filter(|&i| free[i]).collect();
    let lo: Vec<f64> = free_idx.iter().map(|&i| b.lo[i]).collect();
    let hi: Vec<f64> = free_idx.iter().map(|&i| b.hi[i]).collect();
    let opts = |iters: usize| LbfgsOptions {
        max_iters: iters,
        max_evals: iters * 3 + 20,
        gtol: 1e-5,
        ftol: cfg.ftol,
        ..LbfgsOptions::default()
    };
    type Run = (Vec<f64>, f64, StartReport, lbfgs::Memory);
    let run = |start: &Vec<f64>, iters: usize, mut memory: lbfgs::Memory| -> Run {
        let mut ws = Workspace::default();
        let mut full = start.clone();
        let mut gfull = vec![0.0; full.len()];
        let x0: Vec<f64> = free_idx.iter().map(|&i| start[i]).collect();
        let r = lbfgs::minimize_with_memory(
            |x, g| {
                for (k, &i) in free_idx.iter().enumerate() {
                    full[i] = x[k];
                }
                match prob.eval(&full, Some(&mut gfull), &mut ws) {
                    Ok(v) if v.is_finite() => {
                        for (k, &i) in free_idx.iter().enumerate() {
                            g[k] = -gfull[i];
                        }
                        -v
                    }
                    _ => f64::INFINITY,
                }
            },
            &x0,
            &lo,
            &hi,
            &opts(iters),
            &mut memory,
        );
        let mut th = start.clone();
        for (k, &i) in free_idx.iter().enumerate() {
            th[i] = r.x[k];
        }
        let ok = r.stop != Stop::BadStart && r.f.is_finite();
        let obj = if ok { -r.f } else { f64::NEG_INFINITY };
        (
            th,
            obj,
            StartReport {
                objective: obj,
                iters: r.iters,
                evals: r.evals,
                stop: if ok { Some(r.stop) } else { None },
            },
            memory,
        )
    };
    let screen = if starts.len() > 1 {
        SCREEN_ITERS.min(cfg.max_iters)
    } else {
        cfg.max_iters
    };
    let fresh = lbfgs::Memory::default;
    let mut results: Vec<Run> = if cfg.parallel && starts.len() > 1 {
        starts.par_iter().map(|s| run(s, screen, fresh())).collect()
    } else {
        starts.iter().map(|s| run(s, screen, fresh())).collect()
    };
    let mut best: Option<usize> = None;
    for (i, (_, obj, _, _)) in results.iter().enumerate() {
        if obj.is_finite() && best.is_none_or(|b| *obj > results[b].1) {
            best = Some(i);
        }
    }
    // Phase 2: the best start continues if it ran out of iterations.
    if let Some(bi) = best {
        let (th, obj, rep, memory) = &results[bi];
        if rep.stop == Some(Stop::Budget) && cfg.max_iters > screen {
            let (th2, obj2, rep2, _) = run(th, cfg.max_iters - screen, memory.clone());
            let merged = StartReport {
                objective: obj2.max(*obj),
                iters: rep.iters + rep2.iters,
                evals: rep.evals + rep2.evals,
                stop: rep2.stop.or(rep.stop),
            };
            if obj2 >= *obj {
                results[bi] = (th2, obj2, merged, lbfgs::Memory::default());
            } else {
                results[bi].2 = merged;
            }
        }
    }
    let out = best.map(|bi| (results[bi].0.clone(), results[bi].1));
    report.starts.extend(results.into_iter().map(|r| r.2));
    out.ok_or_else(|| {
        Error::Optimisation(format!(
            "all {} starts failed (K + Σ not positive definite at every start)",
            report.starts.len()
        ))
    })
}

#[allow(clippy::too_many_arguments)]
fn learn(
    data: &Data,
    cfg: &GpConfig,
    method: &FitMethod,
    init: Hyper,
    y_mean: f64,
    y_scale: f64,
    ranges: &[f64],
    report: &mut FitReport,
) -> Result<Hyper> {
    let n = data.len();
    let b = bounds(&init, ranges);
    let nk = init.kernel.n_params();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    match method {
        FitMethod::Fixed => Ok(init),
        FitMethod::MaxLikelihood | FitMethod::Map(_) => {
            let prior = if let FitMethod::Map(p) = method {
                let med = match &p.median {
                    Some(h) => {
                        check_hyper_matches(h, cfg.kernel, &cfg.noise, cfg.input_warp, data.dim())?;
                        to_std(h, y_scale)
                    }
                    None => defaults_std(cfg.kernel, &cfg.noise, ranges, cfg.input_warp),
                };
                let mean = theta_of(&med);
                let mut sd = vec![p.log_sd; mean.len()];
                let nn = fit::noise_params(&med.noise).len();
                if let NoiseModel::Parametric { beta, .. } = &med.noise {
                    let m = beta.len();
                    for s in &mut sd[nk + 1..nk + 1 + m] {
                        *s = p.beta_sd;
                    }
                    for s in &mut sd[nk + 2 + m..nk + nn] {
                        *s = p.centre_sd;
                    }
                }
                for s in &mut sd[nk + nn..] {
                    *s = input_warp::PRIOR_LOG_SD;
                }
                for (name, v) in [
                    ("log_sd", p.log_sd),
                    ("beta_sd", p.beta_sd),
                    ("centre_sd", p.centre_sd),
                ] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(Error::InvalidParameter {
                            name: format!("prior {name}"),
                            value: v,
                            why: "must be finite and > 0".into(),
                        });
                    }
                }
                let names = param_names(&med);
                let mut group = match (&med.noise, p.beta_shrinkage) {
                    (NoiseModel::Parametric { beta, .. }, Some(sh)) if !beta.is_empty() => {
                        for (name, v) in
                            [("shrinkage shape", sh.shape), ("shrinkage scale", sh.scale)]
                        {
                            if !(v.is_finite() && v > 0.0) {
                                return Err(Error::InvalidParameter {
                                    name: format!("prior {name}"),
                                    value: v,
                                    why: "must be finite and > 0".into(),
                                });
                            }
                        }
                        Some(fit::SharedScale {
                            start: nk + 1,
                            len: beta.len(),
                            shape: sh.shape,
                            scale: sh.scale,
                        })
                    }
                    _ => None,
                };
                let mut mean = mean;
                for q in &p.by_name {
                    if !(q.mean.is_finite() && q.sd.is_finite() && q.sd > 0.0) {
                        return Err(Error::InvalidParameter {
                            name: format!("prior on {}", q.name),
                            value: if q.mean.is_finite() { q.sd } else { q.mean },
                            why: "needs a finite mean and a finite sd > 0".into(),
                        });
                    }
                    let hits: Vec<usize> = (0..names.len())
                        .filter(|&i| prior_name(&names[i]) == q.name)
                        .collect();
                    if hits.is_empty() {
                        return Err(Error::InvalidParameter {
                            name: format!("prior on {}", q.name),
                            value: q.mean,
                            why: format!(
                                "this model has no such parameter (its parameters: {})",
                                names.join(", ")
                            ),
                        });
                    }
                    if q.name == "beta" {
                        group = None;
                    }
                    for i in hits {
                        mean[i] = q.mean;
                        sd[i] = q.sd;
                    }
                }
                Some(PriorVec { mean, sd, group })
            } else {
                None
            };
            let is_map = prior.is_some();
            let prob = problem(data, &init, y_mean, y_scale, prior)?;
            let p = prob.n_params();
            if is_map {
                too_few(n, "MAP fit".into(), 2)?;
            } else {
                too_few(n, format!("ML fit of {p} parameters"), p + 1)?;
            }
            let base = theta_of(&init);
            let mut starts = vec![base.clone()];
            // A two-stage estimate of the noise is a good ML start when there
            // is data for it; a warm start (cfg.init, e.g. the previous BO
            // fit) is already near the optimum, so refits skip it.
            if let (NoiseModel::Parametric { .. }, None) = (&init.noise, &cfg.init) {
                if let Ok(h2) = two_stage_noise(data, &init, y_mean, y_scale, 2, &b) {
                    starts.push(theta_of(&h2));
                }
            }
            for _ in 0..cfg.restarts {
                starts.push(random_start(&base, &b, nk, &init, &mut rng));
            }
            let free = vec![true; p];
            let (theta, _) = optimise(&prob, starts, &free, &b, cfg, report)?;
            if let Some(pr) = &prob.prior {
                report.log_prior = Some(pr.log_density(&theta, None));
            }
            hyper_of(&init, &theta)
        }
        FitMethod::TwoStage { mean_degree } => {
            let h = two_stage_noise(data, &init, y_mean, y_scale, *mean_degree, &b)?;
            // Stage 3: kernel by ML with the noise fixed.
            let prob = problem(data, &h, y_mean, y_scale, None)?;
            let base = theta_of(&h);
            let p = prob.n_params();
            let nn = prob.nn;
            too_few(n, format!("kernel ML fit of {nk} parameters"), nk + 1)?;
            let mut starts = vec![base.clone()];
            for _ in 0..cfg.restarts {
                let mut t = random_start(&base, &b, nk, &h, &mut rng);
                t[nk..nk + nn].copy_from_slice(&base[nk..nk + nn]);
                starts.push(t);
            }
            // The kernel and the input warp; the noise stays as stage 2 left it.
            let free: Vec<bool> = (0..p).map(|i| i < nk || i >= nk + nn).collect();
            let (theta, _) = optimise(&prob, starts, &free, &b, cfg, report)?;
            hyper_of(&h, &theta)
        }
    }
}

/// Stages 1–2 of the two-stage regression: returns `init` with the noise
/// parameters replaced by the residual fit.
fn two_stage_noise(
    data: &Data,
    init: &Hyper,
    y_mean: f64,
    y_scale: f64,
    mean_degree: usize,
    b: &Layout,
) -> Result<Hyper> {
    let n = data.len();
    let d = data.dim();
    let bx = InputBox::from_points(&data.points())?;
    let poly = PolyFeatures::new(mean_degree.max(1), bx)?;
    let p = poly.dim() + 1;
    let prob = problem(data, init, y_mean, y_scale, None)?;
    let nn = prob.nn;
    too_few(
        n,
        format!("two-stage fit ({p} mean terms + {nn} noise parameters)"),
        p + nn + 1,
    )?;
    // Stage 1: least squares ĝ = αᵀψ(x), by SVD (rank-revealing).
    let mut a = nalgebra::DMatrix::<f64>::zeros(n, p);
    let mut row = vec![0.0; p - 1];
    for i in 0..n {
        poly.eval(data.x(i), &mut row)
            .map_err(|source| Error::FeatureMap { index: i, source })?;
        a[(i, 0)] = 1.0;
        for k in 0..p - 1 {
            a[(i, k + 1)] = row[k];
        }
    }
    let yv = nalgebra::DVector::from_vec(prob.y.clone());
    let svd = a.clone().svd(true, true);
    let coef = svd
        .solve(&yv, 1e-12)
        .map_err(|e| Error::Optimisation(format!("two-stage least squares: {e}")))?;
    let resid: Vec<f64> = (yv - &a * coef).iter().copied().collect();
    let _ = d;
    // Stage 2: noise parameters by ML of the residuals.
    let nk = init.kernel.n_params();
    let base = theta_of(init);
    let noise_hyper = match &init.noise {
        NoiseModel::Homoscedastic { .. } => {
            let v = resid
                .iter()
                .zip(&prob.inv_counts)
                .map(|(r, ic)| r * r / ic)
                .sum::<f64>()
                / n as f64;
            NoiseModel::Homoscedastic {
                sigma: v.sqrt().max(1e-4),
            }
        }
        NoiseModel::Parametric { .. } => {
            let lo = &b.lo[nk..nk + nn];
            let hi = &b.hi[nk..nk + nn];
            let mut ws = Workspace::default();
            let mut best: Option<(Vec<f64>, f64)> = None;
            // Start from the constant fit: z + ζ ≈ rms residual.
            let rms = (resid.iter().map(|r| r * r).sum::<f64>() / n as f64)
                .sqrt()
                .max(1e-3);
            let mut s0 = base[nk..nk + nn].to_vec();
            s0[0] = (0.8 * rms).ln();
            let m = match &init.noise {
                NoiseModel::Parametric { beta, .. } => beta.len(),
                _ => 0,
            };
            for v in &mut s0[1..1 + m] {
                *v = 0.0;
            }
            s0[1 + m] = (0.2 * rms).ln();
            for s in [s0, base[nk..nk + nn].to_vec()] {
                let r = lbfgs::minimize(
                    |x, g| {
                        let v = prob.residual_loglik(&resid, x, Some(g), &mut ws);
                        g.iter_mut().for_each(|q| *q = -*q);
                        if v.is_finite() {
                            -v
                        } else {
                            f64::INFINITY
                        }
                    },
                    &s,
                    lo,
                    hi,
                    &LbfgsOptions {
                        max_iters: 300,
                        max_evals: 1000,
                        ..LbfgsOptions::default()
                    },
                );
                if r.f.is_finite() && best.as_ref().is_none_or(|(_, f)| r.f < *f) {
                    best = Some((r.x, r.f));
                }
            }
            let (x, _) =
                best.ok_or_else(|| Error::Optimisation("two-stage noise fit failed".into()))?;
            fit::noise_from_params(&init.noise, &x)?
        }
    };
    Ok(Hyper {
        kernel: init.kernel.clone(),
        noise: noise_hyper,
        input_warp: init.input_warp.clone(),
    })
}

/// The hyperparameter vector θ used by the optimiser, in data units:
/// `[ln σ_f², ln ℓ…, (ln α), noise…, (ln a…, ln b…)]` with noise `[ln σ_n]` or
/// `[ln z, β_1…β_m, ln ζ, (centres, scaled units, row-major m × d)]`, and
/// the input warp's concentrations last when there is one.
pub fn hyper_to_params(h: &Hyper) -> Vec<f64> {
    theta_of(h)
}

/// Inverse of [`hyper_to_params`]; `template` gives kinds and feature maps.
pub fn hyper_from_params(template: &Hyper, p: &[f64]) -> Result<Hyper> {
    let want = theta_of(template).len();
    if p.len() != want {
        return Err(Error::Dimension {
            what: "hyperparameter vector".into(),
            expected: want,
            got: p.len(),
        });
    }
    hyper_of(template, p)
}

/// Names of the entries of [`hyper_to_params`].
pub fn param_names(h: &Hyper) -> Vec<String> {
    let mut v: Vec<String> = h
        .kernel
        .param_names()
        .into_iter()
        .map(|s| format!("ln {s}"))
        .collect();
    match &h.noise {
        NoiseModel::Homoscedastic { .. } => v.push("ln sigma_n".into()),
        NoiseModel::Parametric { beta, features, .. } => {
            v.push("ln z".into());
            v.extend((0..beta.len()).map(|k| format!("beta[{k}]")));
            v.push("ln zeta".into());
            if let Features::Kernel(k) = features {
                if k.learns_centres() {
                    let d = k.scaling().dim();
                    for j in 0..k.n_centres() {
                        for q in 0..d {
                            v.push(format!("centre[{j}][{q}]"));
                        }
                    }
                }
            }
        }
    }
    if let Some(w) = &h.input_warp {
        v.extend((0..w.dim()).map(|q| format!("ln warp_a[{q}]")));
        v.extend((0..w.dim()).map(|q| format!("ln warp_b[{q}]")));
    }
    v
}

/// Log marginal likelihood log p(y | X, θ) in data units and its gradient
/// with respect to [`hyper_to_params`]. With `standardize` the prior mean is
/// mean(y), else 0 (the gradient does not depend on the choice of scale).
pub fn log_marginal_likelihood(
    data: &Data,
    hyper: &Hyper,
    standardize: bool,
) -> Result<(f64, Vec<f64>)> {
    hyper.kernel.validate(data.dim())?;
    hyper.noise.validate()?;
    if let Some(w) = &hyper.input_warp {
        w.validate(data.dim())?;
    }
    if let NoiseModel::Parametric { features, .. } = &hyper.noise {
        check_features(features, data, data.dim())?;
    }
    let n = data.len();
    let y_mean = if standardize {
        data.y.iter().sum::<f64>() / n as f64
    } else {
        0.0
    };
    let prob = problem(data, hyper, y_mean, 1.0, None)?;
    let theta = theta_of(hyper);
    let mut g = vec![0.0; theta.len()];
    let mut ws = Workspace::default();
    let v = prob.eval(&theta, Some(&mut g), &mut ws)?;
    Ok((v, g))
}
