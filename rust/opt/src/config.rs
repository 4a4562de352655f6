//! Tuner configurations as written in experiment scripts, validated into
//! tuners. Deserialisable (serde; unknown keys are errors), so a Lua table
//! such as `{ kind = "bo", noise = { kind = "poly", degree = 10 } }` maps
//! onto [`TunerConfig`] directly.

use crate::acq::Acquisition;
use crate::bo::{BoOptions, BoTuner, NoiseLearning};
use crate::cmaes::{CmaEs, CmaEsOptions};
use crate::error::{OptError, Result};
use crate::maximize::MaximizerOptions;
use crate::simple::{GridSearch, RandomSearch};
use crate::space::Space;
use crate::tuner::Tuner;
use hetbo_gp::{
    FeatureKernel, FeatureMap, Features, FitMethod, InputBox, KernelFeatures, KernelKind,
    NoiseSpec, PolyBasis, PolyFeatures, Priors, Shrinkage,
};
use serde::{Deserialize, Serialize};

/// Which tuner, with its settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TunerConfig {
    /// Bayesian optimisation (BO-hetero or BO-homo by its noise model).
    Bo(BoConfig),
    /// CMA-ES.
    Cmaes(CmaEsConfig),
    /// Uniform random search.
    Random(RandomConfig),
    /// Full-factorial grid search.
    Grid(GridConfig),
}

impl TunerConfig {
    /// Validates and builds the tuner (built-in noise feature maps only).
    pub fn build(&self, space: Space) -> Result<Box<dyn Tuner>> {
        Ok(match self {
            TunerConfig::Bo(c) => {
                let opts = c.options(&space)?;
                Box::new(BoTuner::new(space, opts)?)
            }
            TunerConfig::Cmaes(c) => Box::new(CmaEs::new(space, c.options())?),
            TunerConfig::Random(c) => Box::new(RandomSearch::new(space, c.seed, c.start.clone())?),
            TunerConfig::Grid(c) => Box::new(GridSearch::new(space, &c.points, c.start.clone())?),
        })
    }
}

/// Settings of CMA-ES.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CmaEsConfig {
    /// Seed.
    #[serde(default)]
    pub seed: u64,
    /// First point (natural units), also the initial mean.
    #[serde(default)]
    pub start: Option<Vec<f64>>,
    /// Initial step size as a fraction of each dimension's range (default 0.3).
    #[serde(default = "default_sigma0")]
    pub sigma0: f64,
    /// Population size λ ≥ 2 (default 2, as in the paper).
    #[serde(default = "default_population")]
    pub population: usize,
}

fn default_sigma0() -> f64 {
    0.3
}
fn default_population() -> usize {
    2
}

impl CmaEsConfig {
    /// The options (validated by [`CmaEs::new`]).
    pub fn options(&self) -> CmaEsOptions {
        CmaEsOptions {
            sigma0: self.sigma0,
            population: self.population,
            seed: self.seed,
            start: self.start.clone(),
        }
    }
}

/// Settings of random search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RandomConfig {
    /// Seed.
    #[serde(default)]
    pub seed: u64,
    /// First point (natural units).
    #[serde(default)]
    pub start: Option<Vec<f64>>,
}

/// Settings of grid search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// Points per dimension: one entry for all dimensions or one each.
    pub points: Vec<usize>,
    /// First point (natural units), asked before the grid.
    #[serde(default)]
    pub start: Option<Vec<f64>>,
}

/// GP kernel of BO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KernelChoice {
    /// Squared exponential, one lengthscale (the paper's).
    #[default]
    Se,
    /// Squared exponential, one lengthscale per dimension.
    SeArd,
    /// Rational quadratic.
    Rq,
}

/// Noise model of BO. Feature maps act on the unit cube of the space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum NoiseConfig {
    /// Constant σ_n: BO-homo.
    #[default]
    Homo,
    /// σ_ν = z·exp(βᵀφ) + ζ with Legendre polynomial features of the unit
    /// cube: additive (degree 1..=`degree` of each input alone, d·degree
    /// features; the paper's 1-D degree-10 map in d dimensions) or, with
    /// `total`, every product of total degree ≤ `degree`.
    Poly {
        /// Degree, 1..=20.
        degree: usize,
        /// The total-degree basis (C(d + degree, d) − 1 features).
        #[serde(default)]
        total: bool,
    },
    /// Kernel features on a regular grid of centres (`per_dim` per
    /// dimension); `alpha` given: rational quadratic, else SE.
    Kernel {
        /// Centres per dimension.
        per_dim: usize,
        /// Lengthscale in units where the box is [−1, 1] (default 0.5).
        #[serde(default = "default_feature_ls")]
        lengthscale: f64,
        /// RQ shape α; absent: SE features.
        #[serde(default)]
        alpha: Option<f64>,
        /// Learn the centres with the other hyperparameters.
        #[serde(default)]
        learn_centres: bool,
    },
    /// A user feature map with `dim` features (a Lua function), given to
    /// [`BoTuner::with_feature_map`].
    Custom {
        /// Number of features.
        dim: usize,
    },
}

fn default_feature_ls() -> f64 {
    0.5
}

impl NoiseConfig {
    /// The GP noise spec on the unit cube of a `d`-dimensional space.
    pub fn spec(&self, d: usize) -> Result<NoiseSpec> {
        let bad = |reason: String| OptError::InvalidConfig {
            tuner: "bo",
            field: "noise",
            reason,
        };
        let unit = InputBox::new(vec![0.0; d], vec![1.0; d])?;
        Ok(match self {
            NoiseConfig::Homo => NoiseSpec::Homoscedastic,
            NoiseConfig::Poly { degree, total } => {
                if !(1..=20).contains(degree) {
                    return Err(bad(format!(
                        "polynomial degree must be in 1..=20, got {degree}"
                    )));
                }
                let basis = if *total {
                    PolyBasis::TotalDegree
                } else {
                    PolyBasis::Additive
                };
                NoiseSpec::Parametric(Features::Polynomial(PolyFeatures::with_basis(
                    *degree, basis, unit,
                )?))
            }
            NoiseConfig::Kernel {
                per_dim,
                lengthscale,
                alpha,
                learn_centres,
            } => {
                if !(lengthscale.is_finite() && *lengthscale > 0.0) {
                    return Err(bad(format!(
                        "lengthscale must be positive, got {lengthscale}"
                    )));
                }
                let k = match alpha {
                    Some(a) if a.is_finite() && *a > 0.0 => FeatureKernel::Rq {
                        lengthscale: *lengthscale,
                        alpha: *a,
                    },
                    Some(a) => return Err(bad(format!("alpha must be positive, got {a}"))),
                    None => FeatureKernel::Se {
                        lengthscale: *lengthscale,
                    },
                };
                NoiseSpec::Parametric(Features::Kernel(KernelFeatures::grid(
                    k,
                    *per_dim,
                    *learn_centres,
                    unit,
                )?))
            }
            NoiseConfig::Custom { dim } => {
                if *dim == 0 {
                    return Err(bad("a custom feature map needs at least one feature".into()));
                }
                NoiseSpec::Parametric(Features::Custom { dim: *dim })
            }
        })
    }
}

/// How BO learns GP hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FitConfig {
    /// Maximum marginal likelihood (the paper's).
    Ml,
    /// The paper's two-stage regression (§IV-B).
    TwoStage {
        /// Total degree of the mean regression (default 2).
        #[serde(default = "default_mean_degree")]
        mean_degree: usize,
    },
    /// MAP with log-normal priors on positive parameters.
    Map {
        /// Standard deviation of ln θ (default 1.5).
        #[serde(default = "default_log_sd")]
        log_sd: f64,
        /// Standard deviation of each β (default 2).
        #[serde(default = "default_beta_sd")]
        beta_sd: f64,
        /// Per-parameter priors replacing those two, as
        /// (name, mean, sd) — see [`hetbo_gp::ParamPrior`]. Without a
        /// `lengthscale` entry the lengthscales get
        /// [`default_lengthscale_prior`].
        #[serde(default)]
        by_name: Vec<(String, f64, f64)>,
        /// The β's share one scale (a shrinkage prior, see
        /// [`hetbo_gp::Priors::beta_shrinkage`]); default true.
        #[serde(default = "yes")]
        shrinkage: bool,
    },
}

impl Default for FitConfig {
    /// MAP with the default priors: the same kernel priors for BO-homo and
    /// BO-hetero, and shrinkage on β, so a fit works from 2 points on.
    fn default() -> Self {
        FitConfig::Map {
            log_sd: default_log_sd(),
            beta_sd: default_beta_sd(),
            by_name: Vec::new(),
            shrinkage: true,
        }
    }
}

fn yes() -> bool {
    true
}

/// hetbo's default MAP priors for a GP on the `d`-dimensional unit cube:
/// the lengthscale prior [`default_lengthscale_prior`] and β shrinkage,
/// other parameters as [`Priors::default`]. BO, `hetbo fit --fit map` and
/// the figures' surrogates all fit with these.
pub fn default_map_priors(d: usize) -> Priors {
    let (mean, sd) = default_lengthscale_prior(d);
    Priors {
        by_name: vec![hetbo_gp::ParamPrior {
            name: "lengthscale".into(),
            mean,
            sd,
        }],
        beta_shrinkage: Some(Shrinkage::default()),
        ..Priors::default()
    }
}

/// The lengthscale prior of BO on the unit cube, (mean, sd) of ln ℓ:
/// BoTorch's long-standing Gamma(3, 6) prior (mean 0.5, mode 1/3), matched
/// in log space (E ln ℓ = ψ(3) − ln 6, Var ln ℓ = ψ′(3)), the same for
/// BO-homo and BO-hetero. For the low-dimensional boxes of controller
/// tuning it keeps ℓ near the scale of the box: BoTorch's newer
/// dimension-scaled prior (median ≈ 4–6 for d ≤ 2) lets a 5-point fit
/// explain every bump as noise. `d` is taken for a future scaling with
/// dimension and is unused below d = 6.
pub fn default_lengthscale_prior(d: usize) -> (f64, f64) {
    const MEAN_LN: f64 = 0.922_784_335_098_467_1 - 1.791_759_469_228_055; // ψ(3) − ln 6
    const SD_LN: f64 = 0.628_437_798_710_601_5; // √ψ′(3) = √(π²/6 − 5/4)
    let shift = if d > 5 {
        0.5 * (d as f64 / 5.0).ln()
    } else {
        0.0
    };
    (MEAN_LN + shift, SD_LN)
}

fn default_mean_degree() -> usize {
    2
}
fn default_log_sd() -> f64 {
    1.5
}
fn default_beta_sd() -> f64 {
    2.0
}

/// What BO's noise model learns from (see [`NoiseLearning`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NoiseLearningConfig {
    /// Means and the within-point spread of the replicates.
    #[default]
    Replicates,
    /// Means only.
    Means,
}

/// Settings of BO as written in a script.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoConfig {
    /// Seed.
    #[serde(default)]
    pub seed: u64,
    /// First point (natural units).
    #[serde(default)]
    pub start: Option<Vec<f64>>,
    /// Initial design size, start point included (default 5).
    #[serde(default = "default_n_init")]
    pub n_init: usize,
    /// Acquisition (default UCB κ = 1.2).
    #[serde(default)]
    pub acquisition: Acquisition,
    /// Kernel (default SE).
    #[serde(default)]
    pub kernel: KernelChoice,
    /// Noise model (default homoscedastic).
    #[serde(default)]
    pub noise: NoiseConfig,
    /// Hyperparameter learning (default MAP with the default priors, see [`FitConfig::default`]).
    #[serde(default)]
    pub fit: FitConfig,
    /// Whether the noise model learns from the replicates' spread
    /// (default) or from the means only.
    #[serde(default)]
    pub noise_learning: NoiseLearningConfig,
    /// Refit at every ask, warm-started from the last fit (default true);
    /// false keeps the first fit, as the paper does.
    #[serde(default = "yes")]
    pub refit: bool,
    /// GP optimiser restarts (default 4).
    #[serde(default = "default_gp_restarts")]
    pub gp_restarts: usize,
    /// Learn hyperparameters on at most this many points (default 0: all).
    #[serde(default)]
    pub max_fit_points: usize,
    /// Screening sample of the acquisition maximiser (default 1024).
    #[serde(default = "default_raw_samples")]
    pub raw_samples: usize,
    /// L-BFGS starts of the acquisition maximiser (default 8: the best 6 of
    /// the sample and 2 random).
    #[serde(default = "default_acq_restarts")]
    pub acq_restarts: usize,
}

fn default_n_init() -> usize {
    5
}
fn default_gp_restarts() -> usize {
    4
}
fn default_raw_samples() -> usize {
    1024
}
fn default_acq_restarts() -> usize {
    8
}

impl Default for BoConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            start: None,
            n_init: default_n_init(),
            acquisition: Acquisition::default(),
            kernel: KernelChoice::default(),
            noise: NoiseConfig::default(),
            fit: FitConfig::default(),
            noise_learning: NoiseLearningConfig::default(),
            refit: true,
            gp_restarts: default_gp_restarts(),
            max_fit_points: 0,
            raw_samples: default_raw_samples(),
            acq_restarts: default_acq_restarts(),
        }
    }
}

impl BoConfig {
    /// Validated options for `space` (set [`BoOptions::prior`] afterwards
    /// for a noise model learnt beforehand).
    pub fn options(&self, space: &Space) -> Result<BoOptions> {
        let mut o = BoOptions::new(self.noise.spec(space.dim())?, self.seed);
        o.start = self.start.clone();
        o.n_init = self.n_init;
        o.acquisition = self.acquisition;
        o.kernel = match self.kernel {
            KernelChoice::Se => KernelKind::SeIso,
            KernelChoice::SeArd => KernelKind::SeArd,
            KernelChoice::Rq => KernelKind::RationalQuadratic,
        };
        o.fit = match &self.fit {
            FitConfig::Ml => FitMethod::MaxLikelihood,
            FitConfig::TwoStage { mean_degree } => FitMethod::TwoStage {
                mean_degree: *mean_degree,
            },
            FitConfig::Map {
                log_sd,
                beta_sd,
                by_name,
                shrinkage,
            } => {
                for (field, v) in [("log_sd", log_sd), ("beta_sd", beta_sd)] {
                    if !(v.is_finite() && *v > 0.0) {
                        return Err(OptError::InvalidConfig {
                            tuner: "bo",
                            field,
                            reason: format!("must be positive, got {v}"),
                        });
                    }
                }
                let mut priors = default_map_priors(space.dim());
                priors.log_sd = *log_sd;
                priors.beta_sd = *beta_sd;
                if !shrinkage {
                    priors.beta_shrinkage = None;
                }
                // Given priors replace the defaults of the same name.
                priors
                    .by_name
                    .retain(|p| !by_name.iter().any(|(n, _, _)| *n == p.name));
                priors
                    .by_name
                    .extend(by_name.iter().map(|(name, mean, sd)| hetbo_gp::ParamPrior {
                        name: name.clone(),
                        mean: *mean,
                        sd: *sd,
                    }));
                FitMethod::Map(priors)
            }
        };
        o.refit = self.refit;
        o.noise_learning = match self.noise_learning {
            NoiseLearningConfig::Replicates => NoiseLearning::Replicates,
            NoiseLearningConfig::Means => NoiseLearning::Means,
        };
        o.gp_restarts = self.gp_restarts;
        o.max_fit_points = self.max_fit_points;
        if self.acq_restarts == 0 {
            return Err(OptError::InvalidConfig {
                tuner: "bo",
                field: "acq_restarts",
                reason: "must be at least 1".into(),
            });
        }
        let top = (self.acq_restarts * 3).div_ceil(4);
        o.maximizer = MaximizerOptions {
            raw_samples: self.raw_samples,
            top_starts: top,
            random_starts: self.acq_restarts - top,
            ..MaximizerOptions::default()
        };
        Ok(o)
    }

    /// Builds a BO tuner with a user feature map (for `noise = { kind =
    /// "custom" }`).
    pub fn build_with_feature_map(
        &self,
        space: Space,
        map: Box<dyn FeatureMap>,
    ) -> Result<BoTuner> {
        let opts = self.options(&space)?;
        BoTuner::with_feature_map(space, opts, map)
    }
}
