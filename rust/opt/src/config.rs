//! Tuner configurations as written in experiment scripts, validated into
//! tuners. Deserialisable (serde; unknown keys are errors), so a table such
//! as `{ kind = "bo", noise = { kind = "poly", degree = 10 } }` maps onto
//! [`TunerConfig`] directly; hetbo-script builds them from its `bo{…}`,
//! `cmaes{…}`, `random{}` and `grid{…}` constructors.
//!
//! The kinds are told apart in one place, [`TunerConfig`]'s private
//! `settings`; whatever else needs a per-kind fact asks a method of
//! [`TunerConfig`].

use crate::acq::Acquisition;
use crate::bo::{fit_prior, BoOptions, BoTuner, NoiseLearning};
use crate::cmaes::{CmaEs, CmaEsOptions};
use crate::error::{OptError, Result};
use crate::maximize::MaximizerOptions;
use crate::search::{GridSearch, RandomSearch};
use crate::space::Space;
use crate::tuner::Tuner;
use hetbo_gp::{
    FeatureKernel, FeatureMap, Features, FitMethod, GpConfig, InputBox, KernelFeatures, KernelKind,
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

/// What every kind's settings answer, so that [`TunerConfig`] tells the
/// kinds apart once.
trait Settings {
    /// The serde tag.
    fn kind(&self) -> &'static str;
    /// See [`TunerConfig::check`].
    fn check(&self) -> Result<()>;
    /// Validates and builds the tuner.
    fn build(&self, space: Space, custom: Option<Box<dyn FeatureMap>>) -> Result<Box<dyn Tuner>>;
    /// The same settings with `seed` and the common start point `start`.
    fn for_trial(&self, seed: u64, start: Option<Vec<f64>>) -> TunerConfig;
    /// The settings of BO.
    fn bo(&self) -> Option<&BoConfig> {
        None
    }
    /// The settings of a grid.
    fn grid(&self) -> Option<&GridConfig> {
        None
    }
}

/// The named configurations of [`TunerConfig::named`], with what each is.
pub const NAMED: [(&str, &str); 7] = [
    ("default", "BO with hetbo's defaults (BoConfig::default)"),
    (
        "hetero",
        "BO-hetero with hetbo's defaults, the same as default",
    ),
    ("homo", "BO-homo: hetbo's defaults with constant noise"),
    ("paper", "BO-hetero as the paper runs it (BoConfig::paper)"),
    ("cmaes", "CMA-ES at its default population"),
    ("random", "uniform random search"),
    ("grid", "a grid of 10 points per dimension"),
];

impl TunerConfig {
    /// The configuration as it runs in a `d`-dimensional space: BO's
    /// design size and kernel made concrete ([`BoConfig::resolved`]).
    pub fn resolved(&self, d: usize) -> TunerConfig {
        match self {
            TunerConfig::Bo(b) => TunerConfig::Bo(b.resolved(d)),
            other => other.clone(),
        }
    }

    /// A named configuration (see [`NAMED`]): what `hetbo run --method
    /// homo` runs when the experiment has no such method, and what a
    /// script's `preset = "paper"` starts from before its own keys.
    pub fn named(name: &str) -> Option<TunerConfig> {
        Some(match name {
            "default" | "hetero" => TunerConfig::Bo(BoConfig::default()),
            "homo" => TunerConfig::Bo(BoConfig {
                noise: NoiseConfig::Homo,
                ..BoConfig::default()
            }),
            "paper" => TunerConfig::Bo(BoConfig::paper()),
            "cmaes" => TunerConfig::Cmaes(CmaEsConfig::default()),
            "random" => TunerConfig::Random(RandomConfig::default()),
            "grid" => TunerConfig::Grid(GridConfig::default()),
            _ => return None,
        })
    }

    /// The kind's name, as `kind` is written in serde (`bo`, `cmaes`, …).
    pub fn kind(&self) -> &'static str {
        self.settings().kind()
    }

    /// Checks what can be checked without the search space (counts and
    /// scales), so that a script is told at load time; [`TunerConfig::build`]
    /// checks the rest.
    pub fn check(&self) -> Result<()> {
        self.settings().check()
    }

    /// The one place that tells the kinds apart.
    fn settings(&self) -> &dyn Settings {
        match self {
            TunerConfig::Bo(c) => c,
            TunerConfig::Cmaes(c) => c,
            TunerConfig::Random(c) => c,
            TunerConfig::Grid(c) => c,
        }
    }

    /// Validates and builds the tuner. `custom` is the user feature map of
    /// a [`NoiseConfig::Custom`] noise model (a Lua φ(x), which hetbo-opt
    /// cannot make itself); other configurations ignore it.
    pub fn build(
        &self,
        space: Space,
        custom: Option<Box<dyn FeatureMap>>,
    ) -> Result<Box<dyn Tuner>> {
        self.settings().build(space, custom)
    }

    /// This configuration for one trial of an experiment: the trial's
    /// `seed`, and `start`, the point every method starts from (paper
    /// §V-D) — except a grid, which keeps its own: it is the whole grid,
    /// and the common start would take the place of a cell.
    pub fn for_trial(&self, seed: u64, start: Option<Vec<f64>>) -> TunerConfig {
        self.settings().for_trial(seed, start)
    }

    /// The settings of BO, if this is BO.
    pub fn bo(&self) -> Option<&BoConfig> {
        self.settings().bo()
    }

    /// The settings of a grid, if this is one.
    pub fn grid(&self) -> Option<&GridConfig> {
        self.settings().grid()
    }

    /// The script's handle of this method's custom feature map, if its
    /// noise model is one ([`NoiseConfig::Custom`]).
    pub fn custom_map(&self) -> Option<usize> {
        match self.bo()?.noise {
            NoiseConfig::Custom { map, .. } => map,
            _ => None,
        }
    }

    /// Whether `other` is the same kind of tuner (settings aside).
    pub fn same_kind(&self, other: &TunerConfig) -> bool {
        std::mem::discriminant(self) == std::mem::discriminant(other)
    }

    /// With `n` points per dimension if this is a grid (`hetbo grid
    /// --points`); any other tuner as it is.
    pub fn with_grid_points(&self, n: usize) -> TunerConfig {
        match self.grid() {
            Some(g) => TunerConfig::Grid(GridConfig {
                points: vec![n],
                ..g.clone()
            }),
            None => self.clone(),
        }
    }
}

/// A field that must be at least `min`.
fn at_least(tuner: &'static str, field: &'static str, v: usize, min: usize) -> Result<()> {
    if v < min {
        return Err(OptError::InvalidConfig {
            tuner,
            field,
            reason: format!("must be at least {min}, got {v}"),
        });
    }
    Ok(())
}

impl Settings for BoConfig {
    fn kind(&self) -> &'static str {
        "bo"
    }
    fn check(&self) -> Result<()> {
        if let Some(n) = self.n_init {
            at_least("bo", "n_init", n, 1)?;
        }
        at_least("bo", "acq_restarts", self.acq_restarts, 1)
    }
    fn build(&self, space: Space, custom: Option<Box<dyn FeatureMap>>) -> Result<Box<dyn Tuner>> {
        let mut opts = self.options(&space)?;
        if let NoiseConfig::Prior { source, x, y, .. } = &self.noise {
            let mut g = GpConfig::new(opts.kernel, opts.noise.clone());
            g.method = opts.fit.clone();
            // The prior is learnt before any risk setting is known: the
            // mean objective's choice.
            g.input_warp = opts.input_warp.on(true, false);
            g.seed = self.seed;
            g.max_fit_points = 400;
            let (h, w) = fit_prior(&space, x, y, &g, opts.warp).map_err(|e| OptError::Prior {
                data: source.clone(),
                error: Box::new(e),
            })?;
            opts.prior = Some(h);
            opts.prior_warp = w;
        }
        let tuner = match self.noise.feature_map(space.dim(), custom)? {
            Some(map) => BoTuner::with_feature_map(space, opts, map)?,
            None => BoTuner::new(space, opts)?,
        };
        Ok(Box::new(tuner))
    }
    fn for_trial(&self, seed: u64, start: Option<Vec<f64>>) -> TunerConfig {
        TunerConfig::Bo(BoConfig {
            seed,
            start,
            ..self.clone()
        })
    }
    fn bo(&self) -> Option<&BoConfig> {
        Some(self)
    }
}

impl Settings for CmaEsConfig {
    fn kind(&self) -> &'static str {
        "cmaes"
    }
    fn check(&self) -> Result<()> {
        if !(self.sigma0.is_finite() && self.sigma0 > 0.0) {
            return Err(OptError::InvalidConfig {
                tuner: "cmaes",
                field: "sigma0",
                reason: format!("must be a finite number > 0, got {}", self.sigma0),
            });
        }
        match self.population {
            Some(p) => at_least("cmaes", "population", p, 2),
            None => Ok(()),
        }
    }
    fn build(&self, space: Space, _: Option<Box<dyn FeatureMap>>) -> Result<Box<dyn Tuner>> {
        let opts = self.options(space.dim());
        Ok(Box::new(CmaEs::new(space, opts)?))
    }
    fn for_trial(&self, seed: u64, start: Option<Vec<f64>>) -> TunerConfig {
        TunerConfig::Cmaes(CmaEsConfig {
            seed,
            start,
            ..self.clone()
        })
    }
}

impl Settings for RandomConfig {
    fn kind(&self) -> &'static str {
        "random"
    }
    fn check(&self) -> Result<()> {
        Ok(())
    }
    fn build(&self, space: Space, _: Option<Box<dyn FeatureMap>>) -> Result<Box<dyn Tuner>> {
        Ok(Box::new(RandomSearch::new(
            space,
            self.seed,
            self.start.clone(),
        )?))
    }
    fn for_trial(&self, seed: u64, start: Option<Vec<f64>>) -> TunerConfig {
        TunerConfig::Random(RandomConfig { seed, start })
    }
}

impl Settings for GridConfig {
    fn kind(&self) -> &'static str {
        "grid"
    }
    fn check(&self) -> Result<()> {
        if self.points.is_empty() {
            return Err(OptError::InvalidConfig {
                tuner: "grid",
                field: "points",
                reason: "needs one count, or one per dimension".into(),
            });
        }
        for &p in &self.points {
            at_least("grid", "points", p, 2)?;
        }
        Ok(())
    }
    fn build(&self, space: Space, _: Option<Box<dyn FeatureMap>>) -> Result<Box<dyn Tuner>> {
        Ok(Box::new(GridSearch::new(
            space,
            &self.points,
            self.start.clone(),
        )?))
    }
    fn for_trial(&self, _seed: u64, _start: Option<Vec<f64>>) -> TunerConfig {
        TunerConfig::Grid(self.clone())
    }
    fn grid(&self) -> Option<&GridConfig> {
        Some(self)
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
    /// Population size λ ≥ 2; absent: pycma's and Hansen's default for
    /// the space's dimension, [`default_population`] (6 for d = 2; the
    /// paper's population is 2, which its experiment files name);
    /// `popsize` in a script, as pycma calls it.
    #[serde(default, alias = "popsize")]
    pub population: Option<usize>,
}

fn default_sigma0() -> f64 {
    0.3
}

/// CMA-ES's default population for `d` dimensions, 4 + ⌊3 ln d⌋ (Hansen's
/// tutorial, arXiv:1604.00772, and pycma's `popsize`): 4 for d = 1, 6 for
/// d = 2, 8 for d = 4 and 5, 9 for d = 6 and 7.
pub fn default_population(d: usize) -> usize {
    4 + (3.0 * (d.max(1) as f64).ln()).floor() as usize
}

impl Default for CmaEsConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            start: None,
            sigma0: default_sigma0(),
            population: None,
        }
    }
}

impl CmaEsConfig {
    /// The options for a `d`-dimensional space (validated by [`CmaEs::new`]).
    pub fn options(&self, d: usize) -> CmaEsOptions {
        CmaEsOptions {
            sigma0: self.sigma0,
            population: self.population.unwrap_or_else(|| default_population(d)),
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
    /// Points per dimension: one entry for all dimensions or one each
    /// (a single number reads as one entry).
    #[serde(deserialize_with = "one_or_many")]
    pub points: Vec<usize>,
    /// First point (natural units), asked before the grid.
    #[serde(default)]
    pub start: Option<Vec<f64>>,
}

/// A number, or an array of them.
fn one_or_many<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Vec<usize>, D::Error> {
    #[derive(Deserialize)]
    #[serde(
        untagged,
        expecting = "a number of points or an array of them, one per dimension"
    )]
    enum OneOrMany {
        One(usize),
        Many(Vec<usize>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(n) => vec![n],
        OneOrMany::Many(v) => v,
    })
}

impl Default for GridConfig {
    /// 10 points per dimension, the grid of `hetbo run --method grid`.
    fn default() -> Self {
        GridConfig {
            points: vec![10],
            start: None,
        }
    }
}

/// GP kernel of BO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KernelChoice {
    /// The default: [`KernelChoice::Se`] up to two dimensions (the paper's
    /// λ and σ_ε, where one lengthscale on the unit cube does as well),
    /// [`KernelChoice::SeArd`] beyond, where a cost weight and λ rarely
    /// vary on the same scale ([`KernelChoice::resolve`]).
    #[default]
    Auto,
    /// Squared exponential, one lengthscale (the paper's).
    Se,
    /// Squared exponential, one lengthscale per dimension.
    SeArd,
    /// Rational quadratic.
    Rq,
}

impl KernelChoice {
    /// The kernel that runs in `d` dimensions: `Auto` made concrete.
    pub fn resolve(self, d: usize) -> KernelChoice {
        match self {
            KernelChoice::Auto if d > 2 => KernelChoice::SeArd,
            KernelChoice::Auto => KernelChoice::Se,
            k => k,
        }
    }
}

/// The default initial design in `d` dimensions, start point included:
/// max(5, 2d), so a model in more dimensions sees at least two points per
/// lengthscale before it proposes (5 for the paper's d = 2).
pub fn default_design_size(d: usize) -> usize {
    5.max(2 * d)
}

/// Noise model of BO. Feature maps act on the unit cube of the space.
/// The default is [`NoiseConfig::default_hetero`], in a script and in
/// serde alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum NoiseConfig {
    /// Constant σ_n: BO-homo.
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
    /// Kernel features at given centres, in the search space's own units:
    /// φ_i(x) = k(x, c_i), r² = Σ_d ((x_d − c_{i,d}) / ℓ_d)² (the robot
    /// experiment's features, paper §V-E); `alpha` given: rational
    /// quadratic, else SE.
    KernelAt {
        /// The centres c_i, each a point of the space.
        centres: Vec<Vec<f64>>,
        /// One lengthscale for every dimension, or one per dimension
        /// (natural units).
        lengthscale: Vec<f64>,
        /// RQ shape α; absent: SE features.
        #[serde(default)]
        alpha: Option<f64>,
    },
    /// A user feature map with `dim` features (a Lua function), handed to
    /// [`TunerConfig::build`].
    Custom {
        /// Number of features.
        dim: usize,
        /// Which map of its experiment this is, set by the script host that
        /// read the table (hetbo-script's `Experiment::feature_map`), so
        /// that the map travels with its method (an alias or a copy of the
        /// configuration included). Not part of the serde form: a map is
        /// code, not data.
        #[serde(skip)]
        map: Option<usize>,
    },
    /// A noise model learnt beforehand from earlier returns (a grid's,
    /// say) with the BO's own kernel and fit, then used from the first ask
    /// on ([`BoOptions::prior`]).
    Prior {
        /// Where the data came from, named in errors (`data/grid.csv`).
        source: String,
        /// Points in natural units, one row per episode or per point.
        x: Vec<Vec<f64>>,
        /// The return of each row.
        y: Vec<f64>,
        /// Features of the model (built-in ones: poly or kernel on a grid).
        features: Box<NoiseConfig>,
    },
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig::default_hetero()
    }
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
            NoiseConfig::KernelAt { centres, .. } => {
                NoiseSpec::Parametric(Features::Custom { dim: centres.len() })
            }
            NoiseConfig::Custom { dim, .. } => {
                if *dim == 0 {
                    return Err(bad("a custom feature map needs at least one feature".into()));
                }
                NoiseSpec::Parametric(Features::Custom { dim: *dim })
            }
            NoiseConfig::Prior { features, .. } => {
                match features.as_ref() {
                    NoiseConfig::Prior { .. } => {
                        return Err(bad("a prior noise model cannot be nested".into()))
                    }
                    NoiseConfig::KernelAt { .. } | NoiseConfig::Custom { .. } => return Err(bad(
                        "a prior noise model takes built-in features (poly, or kernel features \
                         on a grid), not explicit centres or a custom map"
                            .into(),
                    )),
                    f => f.spec(d)?,
                }
            }
        })
    }

    /// The heteroscedastic model BO-hetero gets when none is named:
    /// additive Legendre features of degree 3 (d·3 features, which a
    /// handful of points can fit).
    pub fn default_hetero() -> Self {
        NoiseConfig::Poly {
            degree: 3,
            total: false,
        }
    }

    /// Whether this is the constant noise of BO-homo.
    pub fn is_homo(&self) -> bool {
        *self == NoiseConfig::Homo
    }

    /// The feature map the tuner must be handed: kernel features at
    /// explicit centres, or the user's `custom` map; `None` for built-in
    /// features.
    fn feature_map(
        &self,
        d: usize,
        custom: Option<Box<dyn FeatureMap>>,
    ) -> Result<Option<Box<dyn FeatureMap>>> {
        Ok(match self {
            NoiseConfig::KernelAt {
                centres,
                lengthscale,
                alpha,
            } => Some(Box::new(centre_features(centres, lengthscale, *alpha, d)?)),
            NoiseConfig::Custom { .. } => Some(custom.ok_or_else(|| OptError::InvalidConfig {
                tuner: "bo",
                field: "noise",
                reason: "a custom feature map was not given to the tuner".into(),
            })?),
            _ => None,
        })
    }
}

/// Kernel features at explicit centres with lengthscales in natural units:
/// hetbo-gp's fixed-centre [`KernelFeatures`] on a box of width 2ℓ_d per
/// dimension, where its unit lengthscale is ℓ_d.
fn centre_features(
    centres: &[Vec<f64>],
    lengthscale: &[f64],
    alpha: Option<f64>,
    d: usize,
) -> Result<KernelFeatures> {
    let bad = |reason: String| OptError::InvalidConfig {
        tuner: "bo",
        field: "noise",
        reason,
    };
    let ls: Vec<f64> = match lengthscale.len() {
        1 => vec![lengthscale[0]; d],
        n if n == d => lengthscale.to_vec(),
        n => {
            return Err(bad(format!(
            "kernel features: {n} lengthscales; give one, or one per search-space dimension ({d})"
        )))
        }
    };
    if let Some(l) = ls.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
        return Err(bad(format!(
            "kernel features: lengthscale {l} must be a finite number > 0"
        )));
    }
    for (i, c) in centres.iter().enumerate() {
        if c.len() != d {
            return Err(bad(format!(
                "kernel features: centre {} has {} coordinates, the search space {d}",
                i + 1,
                c.len()
            )));
        }
    }
    let k = match alpha {
        Some(alpha) => FeatureKernel::Rq {
            lengthscale: 1.0,
            alpha,
        },
        None => FeatureKernel::Se { lengthscale: 1.0 },
    };
    let scaling = InputBox::new(vec![0.0; d], ls.iter().map(|l| 2.0 * l).collect())?;
    Ok(KernelFeatures::new(k, centres, false, scaling)?)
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

impl FitConfig {
    /// The two-stage fit with its default mean degree.
    pub fn two_stage() -> Self {
        FitConfig::TwoStage {
            mean_degree: default_mean_degree(),
        }
    }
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

/// A transform of the returns before the GP sees them (see [`crate::warp`]).
/// The default is the warp: chosen by measurement (docs/benchmark.md), it
/// keeps a cliff of failing controllers from swamping the GP, where the
/// unwarped model recommended the cliff on 1 seed in 20 on cart-pole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WarpConfig {
    /// The returns as they are (the paper's).
    None,
    /// Yeo–Johnson on robustly standardised returns, λ by maximum likelihood.
    #[default]
    YeoJohnson,
}

/// A warp of the search space's coordinates that the GP learns with its
/// hyperparameters (see [`hetbo_gp::InputWarp`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InputWarpConfig {
    /// The default: `kumaraswamy` when the objective is the mean and no
    /// safety bound is enforced, `none` otherwise. Chosen by measurement
    /// (docs/benchmark.md, stage 1c): the warp kept the reacher's
    /// recommendations off σ_ε ≈ 0 and was level elsewhere; with a quantile
    /// objective or a safety bound it made the model too sure of itself on
    /// few points (hetbo-opt's risk tests), so it is left out there.
    #[default]
    Auto,
    /// The unit cube as it is (the paper's).
    None,
    /// A Kumaraswamy CDF per coordinate, learnt by MAP/ML.
    Kumaraswamy,
}

impl InputWarpConfig {
    /// Whether the warp is on for a run whose objective is the mean
    /// (`mean`) and whose safety bound is enforced (`safety`).
    pub fn on(self, mean: bool, safety: bool) -> bool {
        match self {
            InputWarpConfig::Auto => mean && !safety,
            InputWarpConfig::None => false,
            InputWarpConfig::Kumaraswamy => true,
        }
    }

    /// [`InputWarpConfig::on`] for a run's risk setting: a safety bound
    /// that only counts failures (probability 1) is not enforced.
    pub fn on_for(self, risk: &crate::risk::Risk) -> bool {
        self.on(
            risk.objective.is_mean(),
            risk.safety.is_some_and(|s| s.enforced()),
        )
    }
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
    /// Initial design size, start point included (default
    /// [`default_design_size`]: max(5, 2d)); `init` in a script.
    #[serde(default, alias = "init")]
    pub n_init: Option<usize>,
    /// Acquisition (default UCB κ = 1.2).
    #[serde(default)]
    pub acquisition: Acquisition,
    /// Kernel (default [`KernelChoice::Auto`]: SE up to d = 2, SE-ARD beyond).
    #[serde(default)]
    pub kernel: KernelChoice,
    /// Noise model (default [`NoiseConfig::default_hetero`]).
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
    /// Output warp (default Yeo–Johnson, see [`WarpConfig`]).
    #[serde(default)]
    pub warp: WarpConfig,
    /// Input warp (default `auto`, see [`InputWarpConfig`]).
    #[serde(default)]
    pub input_warp: InputWarpConfig,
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
            n_init: None,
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
            warp: WarpConfig::default(),
            input_warp: InputWarpConfig::default(),
        }
    }
}

impl BoConfig {
    /// The paper's configuration as hetbo runs it (§III–IV): UCB κ = 1.2,
    /// the SE kernel, polynomial noise features ([`NoiseConfig::default_hetero`])
    /// and the returns as they are, no output warp. A script names it with
    /// `bo{ preset = "paper" }`; the reproduction runs it as the paper's
    /// method. hetbo's default ([`BoConfig::default`]) differs from it only
    /// where docs/benchmark.md measured a better choice.
    pub fn paper() -> Self {
        BoConfig {
            acquisition: Acquisition::Ucb { kappa: 1.2 },
            kernel: KernelChoice::Se,
            noise: NoiseConfig::default_hetero(),
            warp: WarpConfig::None,
            input_warp: InputWarpConfig::None,
            ..BoConfig::default()
        }
    }

    /// The initial design that runs in `d` dimensions (start included).
    pub fn design_size(&self, d: usize) -> usize {
        self.n_init.unwrap_or_else(|| default_design_size(d))
    }

    /// This configuration with every dimension-dependent default made
    /// concrete for a `d`-dimensional space: what runs, as a journal or a
    /// summary should name it.
    pub fn resolved(&self, d: usize) -> BoConfig {
        BoConfig {
            n_init: Some(self.design_size(d)),
            kernel: self.kernel.resolve(d),
            ..self.clone()
        }
    }

    /// Validated options for `space` (set [`BoOptions::prior`] afterwards
    /// for a noise model learnt beforehand).
    pub fn options(&self, space: &Space) -> Result<BoOptions> {
        let mut o = BoOptions::new(self.noise.spec(space.dim())?, self.seed);
        o.start = self.start.clone();
        o.n_init = self.design_size(space.dim());
        o.acquisition = self.acquisition;
        o.kernel = match self.kernel.resolve(space.dim()) {
            KernelChoice::Se | KernelChoice::Auto => KernelKind::SeIso,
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
        o.warp = self.warp == WarpConfig::YeoJohnson;
        o.input_warp = self.input_warp;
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
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RQ features with per-dimension lengthscales, written out directly:
    /// φ_i(x) = (1 + Σ_d ((x_d − c_id)/ℓ_d)² / (2α))^(−α).
    fn rq(x: &[f64], c: &[f64], ls: &[f64], alpha: f64) -> f64 {
        let r2: f64 = x
            .iter()
            .zip(c)
            .zip(ls)
            .map(|((x, c), l)| ((x - c) / l).powi(2))
            .sum();
        (1.0 + r2 / (2.0 * alpha)).powf(-alpha)
    }

    #[test]
    fn explicit_centres_are_rq_features_in_natural_units() {
        let centres = vec![
            vec![0.11, 0.40],
            vec![0.06, 0.35],
            vec![0.16, 0.35],
            vec![0.06, 0.45],
            vec![0.16, 0.45],
        ];
        let (ls, alpha) = ([0.05, 0.1], 1.5);
        let f = centre_features(&centres, &ls, Some(alpha), 2).expect("valid features");
        assert_eq!(FeatureMap::dim(&f), 5);
        for x in [[0.01, 0.3], [0.11, 0.4], [0.2, 0.47], [0.08, 0.33]] {
            let mut out = [0.0; 5];
            f.eval(&x, &mut out).expect("eval");
            for (c, o) in centres.iter().zip(out) {
                let want = rq(&x, c, &ls, alpha);
                assert!((o - want).abs() < 1e-12, "x {x:?} c {c:?}: {o} vs {want}");
            }
        }
        // At a centre its own feature is 1.
        let mut out = [0.0; 5];
        f.eval(&centres[0], &mut out).expect("eval");
        assert!((out[0] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn explicit_centres_are_a_custom_noise_model_with_its_map() {
        let n = NoiseConfig::KernelAt {
            centres: vec![vec![0.1, 0.4], vec![0.2, 0.3]],
            lengthscale: vec![0.1],
            alpha: None,
        };
        assert_eq!(
            n.spec(2).expect("spec"),
            NoiseSpec::Parametric(Features::Custom { dim: 2 })
        );
        let map = n.feature_map(2, None).expect("ok").expect("a map");
        let mut out = [0.0; 2];
        map.eval(&[0.1, 0.5], &mut out).expect("eval");
        // SE with ℓ = 0.1 in both dimensions: exp(−r²/2), r² = 1 and 5.
        assert!((out[0] - (-0.5f64).exp()).abs() < 1e-12);
        assert!((out[1] - (-2.5f64).exp()).abs() < 1e-12);
    }

    #[test]
    fn bad_explicit_centres_and_missing_maps_are_named() {
        let e = centre_features(&[vec![0.1]], &[0.1], Some(1.0), 2)
            .expect_err("wrong length")
            .to_string();
        assert!(e.contains("centre 1 has 1 coordinates"), "{e}");
        let e = centre_features(&[vec![0.1, 0.2]], &[0.1, 0.2, 0.3], Some(1.0), 2)
            .expect_err("lengthscales")
            .to_string();
        assert!(e.contains("3 lengthscales"), "{e}");
        let e = centre_features(&[vec![0.1, 0.2]], &[-1.0], Some(1.0), 2)
            .expect_err("negative")
            .to_string();
        assert!(e.contains("-1"), "{e}");
        assert!(NoiseConfig::Custom { dim: 3, map: None }
            .feature_map(2, None)
            .is_err());
        let nested = NoiseConfig::Prior {
            source: "grid.csv".into(),
            x: vec![vec![0.5, 0.5]],
            y: vec![1.0],
            features: Box::new(NoiseConfig::Custom { dim: 1, map: None }),
        };
        assert!(nested.spec(2).is_err());
    }
}
