//! Bayesian optimisation (paper Algorithm 2 / §V-C): a GP on the unit cube
//! of the search space — heteroscedastic noise σ_ν(x) = z·exp(βᵀφ(x)) + ζ
//! for BO-hetero, constant σ_n for BO-homo — and an acquisition on the
//! latent function maximised by [`crate::maximize()`].
//!
//! Sequence of asks: the start point (if any), then a shifted Halton
//! initial design until `n_init` points are out, then one acquisition
//! maximiser per ask. Every ask says where it came from
//! ([`Tuner::last_source`]); the design never grows past `n_init`: an ask
//! after it whose GP fit fails is a [`Source::Fallback`] design point and a
//! [`TunerEvent::FitFailed`] with the reason. A noise model that no fit
//! could learn from `n_init` points is refused when the tuner is built.
//!
//! Replicates: told with [`Tuner::tell_replicates`], each point keeps its
//! n_r returns and (with [`NoiseLearning::Replicates`]) the GP learns σ_ν
//! from their spread as well as from the means (hetbo-gp's
//! `Data::from_replicates`), σ_ν being one episode's standard deviation. Points asked and not yet told are "pending": the next
//! ask conditions the GP on them at their posterior mean (kriging
//! believer), so `ask_batch(q)` gives q distinct points. Every random
//! choice is seeded from (seed, number told, number pending), so the same
//! seed and the same tells give the same asks.

use crate::acq::Acquisition;
use crate::error::{OptError, Result};
use crate::maximize::{maximize, MaximizerOptions};
use crate::qmc::Halton;
use crate::risk::{Risk, Safety, Taken, SAFE_RADIUS};
use crate::space::Space;
use crate::tuner::{check_start, History, Recommendation, Source, Tuner, TunerEvent};
use crate::warp::Warp;
use hetbo_gp::{
    Data, FeatureMap, FitMethod, Gp, GpConfig, Hyper, KernelKind, NoiseModel, NoiseSpec,
};

/// What the noise model learns from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoiseLearning {
    /// The means with variance σ_ν²/n_r and the within-point spread,
    /// S_i ~ σ_ν²·χ²(n_r − 1) (HetGP-style; the default).
    #[default]
    Replicates,
    /// The means alone, with variance σ_ν²/n_r (ML on means).
    Means,
}
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Validated settings of [`BoTuner`] (build them from a
/// [`crate::BoConfig`], or fill them in and let [`BoTuner::new`] check).
#[derive(Debug, Clone)]
pub struct BoOptions {
    /// Seed of the design, the GP restarts and the maximiser.
    pub seed: u64,
    /// Point returned by the first ask (natural units); counts as one of
    /// the initial design.
    pub start: Option<Vec<f64>>,
    /// Initial design size (start point included), ≥ 1.
    pub n_init: usize,
    /// Acquisition on the latent function.
    pub acquisition: Acquisition,
    /// GP kernel (paper: squared exponential).
    pub kernel: KernelKind,
    /// Noise model; its feature maps act on the unit cube.
    pub noise: NoiseSpec,
    /// How hyperparameters are learnt.
    pub fit: FitMethod,
    /// Whether the replicates' spread is learnt from.
    pub noise_learning: NoiseLearning,
    /// Refit the hyperparameters at every ask (warm-started from the last
    /// fit); `false` keeps those of the first fit, as the paper does.
    pub refit: bool,
    /// Hyperparameters learnt beforehand (for instance from a grid-search
    /// data set by [`fit_prior`]) and kept fixed: the `noise = prior(...)`
    /// setting. Overrides `kernel`, `noise`, `fit` and `refit`.
    pub prior: Option<Hyper>,
    /// Start point of the first hyperparameter fit (for instance the last
    /// fit of an earlier run); learnt from there, unlike `prior`.
    pub init: Option<Hyper>,
    /// GP optimiser restarts besides the start point.
    pub gp_restarts: usize,
    /// Learn hyperparameters on at most this many points (0: all).
    pub max_fit_points: usize,
    /// Run GP restarts in parallel.
    pub parallel: bool,
    /// Acquisition maximiser settings.
    pub maximizer: MaximizerOptions,
    /// Warp the returns (Yeo–Johnson, see [`crate::warp`]) before the GP
    /// sees them: refitted with the hyperparameters, kept when they are.
    pub warp: bool,
    /// The warp of the data `prior` was learnt on: with a prior, the GP
    /// sees returns warped by it (its noise model is on that scale).
    pub prior_warp: Option<Warp>,
    /// Whether the GP learns a Kumaraswamy warp of each unit-cube
    /// coordinate with the hyperparameters ([`hetbo_gp::InputWarp`]): the
    /// kernel is then stationary in w(u), not in u, and can hold a narrow
    /// ridge beside a bound. The noise features see u unwarped. `Auto`
    /// decides by the risk setting ([`crate::InputWarpConfig::on`]).
    pub input_warp: crate::config::InputWarpConfig,
}

impl BoOptions {
    /// Paper defaults: UCB κ = 1.2, SE kernel, ML-II, θ fixed after the
    /// first fit, 5 initial points, with the given noise model.
    pub fn new(noise: NoiseSpec, seed: u64) -> Self {
        Self {
            seed,
            start: None,
            n_init: 5,
            acquisition: Acquisition::Ucb { kappa: 1.2 },
            kernel: KernelKind::SeIso,
            noise,
            fit: FitMethod::MaxLikelihood,
            noise_learning: NoiseLearning::Replicates,
            refit: false,
            prior: None,
            init: None,
            gp_restarts: 4,
            max_fit_points: 0,
            parallel: true,
            maximizer: MaximizerOptions::default(),
            warp: false,
            prior_warp: None,
            input_warp: crate::config::InputWarpConfig::None,
        }
    }

    fn validate(&self, space: &Space) -> Result<()> {
        let bad = |field: &'static str, reason: String| OptError::InvalidConfig {
            tuner: "bo",
            field,
            reason,
        };
        check_start(space, &self.start)?;
        if self.n_init == 0 {
            return Err(bad("n_init", "must be at least 1".into()));
        }
        match self.acquisition {
            Acquisition::Ucb { kappa } if !(kappa.is_finite() && kappa >= 0.0) => {
                return Err(bad(
                    "kappa",
                    format!("must be finite and >= 0, got {kappa}"),
                ))
            }
            Acquisition::LogEi { xi } if !(xi.is_finite() && xi >= 0.0) => {
                return Err(bad("xi", format!("must be finite and >= 0, got {xi}")))
            }
            _ => {}
        }
        let m = &self.maximizer;
        if m.raw_samples == 0 {
            return Err(bad("raw_samples", "must be at least 1".into()));
        }
        if m.top_starts + m.random_starts == 0 {
            return Err(bad("acq_restarts", "need at least one L-BFGS start".into()));
        }
        for h in self.prior.iter().chain(&self.init) {
            h.noise.validate()?;
        }
        // A prior's noise model is on the scale of the data it was learnt
        // on: a warped tuner needs that data's warp, an unwarped one none.
        match (self.warp, self.prior.is_some(), self.prior_warp.is_some()) {
            (true, true, false) => return Err(bad(
                "warp",
                "the prior was learnt on unwarped returns; learn it with fit_prior(…, warp = true)"
                    .into(),
            )),
            (false, _, true) | (true, false, true) => {
                return Err(bad(
                    "warp",
                    "a prior_warp is given without a warped prior to go with it".into(),
                ))
            }
            _ => {}
        }
        if self.prior.is_none() {
            let (need, what) = self.points_needed(space.dim());
            if self.n_init < need {
                let other = match self.fit {
                    FitMethod::Map(_) | FitMethod::Fixed => String::new(),
                    _ => ", or use fit = \"map\" (needs 2 points), or fewer noise features \
                          (the additive poly(deg) has d·deg)"
                        .into(),
                };
                return Err(bad(
                    "init",
                    format!(
                        "{what}, but init = {}: the model could not be fitted after the \
                         initial design. Raise init to {need}{other}",
                        self.n_init
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Points the first fit needs, with a sentence saying why.
    fn points_needed(&self, d: usize) -> (usize, String) {
        let nk = match self.kernel {
            KernelKind::SeIso => 2,
            KernelKind::SeArd => d + 1,
            KernelKind::RationalQuadratic => 3,
        };
        let (nn, m) = match &self.noise {
            NoiseSpec::Homoscedastic => (1, 0),
            NoiseSpec::Parametric(f) => (f.dim() + 2 + f.n_learnt(), f.dim()),
        };
        let features = if m > 0 {
            format!(" ({m} noise features)")
        } else {
            String::new()
        };
        match &self.fit {
            FitMethod::Map(_) | FitMethod::Fixed => (2, "a MAP fit needs 2 points".into()),
            FitMethod::MaxLikelihood => (
                nk + nn + 1,
                format!(
                    "an ML fit of {} parameters{features} needs {} points",
                    nk + nn,
                    nk + nn + 1
                ),
            ),
            FitMethod::TwoStage { mean_degree } => {
                let p = hetbo_gp::PolyFeatures::count(
                    hetbo_gp::PolyBasis::TotalDegree,
                    d,
                    (*mean_degree).max(1),
                ) + 1;
                let need = (p + nn + 1).max(nk + 1);
                (
                    need,
                    format!(
                        "a two-stage fit of {p} mean terms and {nn} noise parameters{features} needs {need} points"
                    ),
                )
            }
        }
    }
}

/// Presents a user feature map (natural units) to the GP (unit cube).
struct UnitMap<'a> {
    space: &'a Space,
    map: &'a dyn FeatureMap,
}

impl FeatureMap for UnitMap<'_> {
    fn dim(&self) -> usize {
        self.map.dim()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> std::result::Result<(), hetbo_gp::BoxError> {
        self.map.eval(&self.space.from_unit(x), out)
    }
}

/// With safety, the model vouches for a point only where its latent
/// standard deviation is at most this fraction of the prior's: about half
/// a lengthscale from what it has seen, so the safe set grows step by step
/// from observed points rather than jumping to where it merely reverts to
/// its prior mean.
const CERTAIN: f64 = 0.5;

/// Relative L-BFGS tolerance of warm-started refits (a fit from scratch
/// uses hetbo-gp's default 1e-8).
const REFIT_FTOL: f64 = 1e-6;

/// Mixes a seed with counters (SplitMix64 finaliser) so every step has its
/// own reproducible stream.
fn mix(seed: u64, a: u64, b: u64) -> u64 {
    hetbo_seed::finalize(
        seed ^ a.wrapping_mul(hetbo_seed::GAMMA) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
    )
}

/// BO-hetero / BO-homo tuner (which one is decided by the noise model).
pub struct BoTuner {
    space: Space,
    opts: BoOptions,
    map: Option<Box<dyn FeatureMap>>,
    hist: History,
    pending: Vec<Vec<f64>>,
    start: Option<Vec<f64>>,
    design: Halton,
    handed_out: usize,
    /// Hyperparameters of the last fit (warm start of the next one).
    hyper: Option<Hyper>,
    /// Hyperparameters no longer learnt (prior, or first fit kept).
    frozen: bool,
    /// The output warp in use (with `opts.warp`), fitted with the
    /// hyperparameters and frozen with them.
    warp: Option<Warp>,
    name: String,
    source: Source,
    events: Vec<TunerEvent>,
    /// The objective and safety bound (neutral unless [`Tuner::set_risk`]).
    risk: Risk,
    /// c of the modelled objective f + c·σ_ν (0: the mean, or an objective
    /// this tuner is told empirically).
    objective_c: f64,
    /// The start point in the unit cube: a safe anchor until told.
    start_u: Option<Vec<f64>>,
}

/// What the acquisition needs of the risk setting for one fitted GP.
#[derive(Debug, Clone, Copy)]
struct RiskView {
    /// c of f + c·σ_ν.
    c: f64,
    /// With safety: the failure bound on the GP's scale, the largest
    /// failure probability allowed, and the largest latent standard
    /// deviation at which the model may vouch for a point.
    safety: Option<(f64, f64, f64)>,
}

impl RiskView {
    /// Whether σ_ν is needed at all (else the paper's acquisition, as is).
    fn needs_noise(&self) -> bool {
        self.c != 0.0 || self.safety.is_some()
    }
}

impl std::fmt::Debug for BoTuner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoTuner")
            .field("name", &self.name)
            .field("n_told", &self.hist.len())
            .field("pending", &self.pending.len())
            .field("hyper", &self.hyper)
            .finish()
    }
}

impl BoTuner {
    /// Builds a BO tuner with a built-in noise feature map.
    pub fn new(space: Space, opts: BoOptions) -> Result<Self> {
        Self::build(space, opts, None)
    }

    /// Builds a BO tuner whose noise model uses a user feature map
    /// (`NoiseSpec::Parametric(Features::Custom { dim })`), evaluated at
    /// points in natural units.
    pub fn with_feature_map(
        space: Space,
        opts: BoOptions,
        map: Box<dyn FeatureMap>,
    ) -> Result<Self> {
        Self::build(space, opts, Some(map))
    }

    fn build(space: Space, opts: BoOptions, map: Option<Box<dyn FeatureMap>>) -> Result<Self> {
        opts.validate(&space)?;
        let noise = match &opts.prior {
            Some(h) => h.noise.spec(),
            None => opts.noise.clone(),
        };
        if let NoiseSpec::Parametric(hetbo_gp::Features::Custom { dim }) = &noise {
            match &map {
                None => {
                    return Err(OptError::InvalidConfig {
                        tuner: "bo",
                        field: "noise",
                        reason: "a custom feature map was declared but none was given".into(),
                    })
                }
                Some(m) if m.dim() != *dim => {
                    return Err(OptError::InvalidConfig {
                        tuner: "bo",
                        field: "noise",
                        reason: format!(
                            "the feature map has {} features, the noise model {dim}",
                            m.dim()
                        ),
                    })
                }
                _ => {}
            }
        }
        let name = match noise {
            NoiseSpec::Homoscedastic => "bo-homo",
            NoiseSpec::Parametric(_) => "bo-hetero",
        }
        .to_string();
        let mut rng = ChaCha8Rng::seed_from_u64(mix(opts.seed, u64::MAX, 0));
        let shift: Vec<f64> = (0..space.dim()).map(|_| rng.random::<f64>()).collect();
        let start_u = match &opts.start {
            Some(x) => Some(space.to_unit(x)?),
            None => None,
        };
        Ok(Self {
            risk: Risk::default(),
            objective_c: 0.0,
            start_u,
            start: opts.start.clone(),
            hyper: opts.prior.clone().or(opts.init.clone()),
            frozen: opts.prior.is_some(),
            warp: if opts.prior.is_some() {
                opts.prior_warp
            } else {
                None
            },
            design: Halton::shifted(shift),
            space,
            opts,
            map,
            hist: History::default(),
            pending: Vec::new(),
            handed_out: 0,
            name,
            source: Source::Design,
            events: Vec::new(),
        })
    }

    /// Hyperparameters in use (after the first fit, or the prior).
    pub fn hyper(&self) -> Option<&Hyper> {
        self.hyper.as_ref()
    }

    /// The output warp in use (with [`BoOptions::warp`], after the first
    /// fit; from the start with a prior).
    pub fn warp(&self) -> Option<&Warp> {
        self.warp.as_ref()
    }

    /// The search space.
    pub fn space(&self) -> &Space {
        &self.space
    }

    /// The model's estimate of the objective at `x` (natural units): the
    /// posterior mean of f(x) + c·σ_ν(x) on the GP's scale, unwarped —
    /// for the quantile objective, the predicted quantile of one episode's
    /// return (crate::risk); for the mean, the latent mean. Errors while
    /// no GP can be fitted.
    pub fn predict_objective(&self, x: &[f64]) -> Result<f64> {
        let gp = self.fit_current()?;
        let u = self.space.to_unit(x)?;
        let (m, _) = gp.predict_latent(&u)?;
        let view = self.risk_view(&gp, self.warp.as_ref());
        let v = m + self.objective_c * self.noise_if(&gp, &view, &u)?;
        Ok(match &self.warp {
            Some(w) => w.invert(v),
            None => v,
        })
    }

    /// The GP on the told data with the hyperparameters in use (learnt if
    /// none are yet), as the recommendation sees it.
    fn fit_current(&self) -> Result<Gp> {
        let data = self.data(&self.hist.u, &self.gp_reps())?;
        let cfg = self.gp_config(
            self.hyper.as_ref(),
            mix(self.opts.seed, self.hist.len() as u64, 1),
        );
        Ok(Gp::fit(&data, &cfg)?)
    }

    /// The told returns as the GP sees them: warped when a warp is in use.
    fn gp_reps(&self) -> Vec<Vec<f64>> {
        self.reps_on(self.warp.as_ref())
    }

    /// The told returns warped by `warp` (as they are without one).
    fn reps_on(&self, warp: Option<&Warp>) -> Vec<Vec<f64>> {
        match warp {
            Some(w) => self
                .hist
                .reps
                .iter()
                .map(|r| r.iter().map(|&y| w.apply(y)).collect())
                .collect(),
            None => self.hist.reps.clone(),
        }
    }

    /// The warp a fit now uses: refitted on every told return while the
    /// hyperparameters are learnt, else the one in use.
    fn fitted_warp(&self) -> Result<Option<Warp>> {
        if self.opts.warp && !self.frozen {
            let all: Vec<f64> = self.hist.reps.iter().flatten().copied().collect();
            Ok(Some(Warp::fit(&all)?))
        } else {
            Ok(self.warp)
        }
    }

    /// The GP's data: one row per point, its returns (on the GP's scale,
    /// see [`Self::gp_reps`]) as replicates (or only their mean and count
    /// with [`NoiseLearning::Means`]).
    fn data(&self, u: &[Vec<f64>], reps: &[Vec<f64>]) -> Result<Data> {
        let data = Data::from_replicates(u.to_vec(), reps)?;
        let data = match self.opts.noise_learning {
            NoiseLearning::Replicates => data,
            NoiseLearning::Means => data.means_only(),
        };
        Ok(match &self.map {
            Some(m) => data.with_features(&UnitMap {
                space: &self.space,
                map: m.as_ref(),
            })?,
            None => data,
        })
    }

    /// Whether fits learn an input warp, for this run's risk setting.
    pub fn input_warp_on(&self) -> bool {
        self.opts.input_warp.on_for(&self.risk)
    }

    fn gp_config(&self, fixed: Option<&Hyper>, seed: u64) -> GpConfig {
        let mut cfg = match fixed {
            Some(h) => GpConfig::fixed(h.clone()),
            None => {
                let mut c = GpConfig::new(self.opts.kernel, self.opts.noise.clone());
                c.method = self.opts.fit.clone();
                c.input_warp = self.input_warp_on();
                // Warm start a refit from the previous hyperparameters. The
                // next refit continues from this one, so a coarser stopping
                // tolerance loses nothing over the run.
                c.init = self.hyper.clone();
                if c.init.is_some() {
                    c.ftol = REFIT_FTOL;
                }
                c
            }
        };
        cfg.restarts = self.opts.gp_restarts;
        cfg.seed = seed;
        cfg.max_fit_points = self.opts.max_fit_points;
        cfg.parallel = self.opts.parallel;
        cfg
    }

    /// Fits the GP to the told data, learning hyperparameters unless they
    /// are fixed (prior, or kept after the first fit).
    fn fit_told(&mut self) -> Result<Gp> {
        self.warp = self.fitted_warp()?;
        let data = self.data(&self.hist.u, &self.gp_reps())?;
        let fixed = if self.frozen {
            self.hyper.clone()
        } else {
            None
        };
        let cfg = self.gp_config(
            fixed.as_ref(),
            mix(self.opts.seed, self.hist.len() as u64, 1),
        );
        let gp = Gp::fit(&data, &cfg)?;
        // Frozen values stay bit-identical (the GP's unit round trip
        // through its output scale would perturb them).
        if !self.frozen {
            self.hyper = Some(gp.hyper().clone());
        }
        self.frozen |= !self.opts.refit;
        Ok(gp)
    }

    /// The next design point, kept out of predicted failures with safety.
    fn next_design(&mut self) -> Result<Vec<f64>> {
        if self.risk.safety.is_some() {
            self.safe_design_point()
        } else {
            Ok(self.design_point())
        }
    }

    fn design_point(&mut self) -> Vec<f64> {
        self.handed_out += 1;
        let u = self.design.next_point();
        self.space.snap_unit(&u)
    }

    fn bo_point(&mut self) -> Result<Vec<f64>> {
        let gp = self.fit_told()?;
        // Kriging believer: pending points observed at their posterior mean.
        // The replicates a new evaluation will have (the told points' typical count).
        let n_r = self.typical_count();
        let gp = if self.pending.is_empty() {
            gp
        } else {
            let mut u = self.hist.u.clone();
            let mut reps = self.gp_reps();
            for p in &self.pending {
                u.push(p.clone());
                reps.push(vec![gp.predict_latent(p)?.0; n_r]);
            }
            let data = self.data(&u, &reps)?;
            Gp::fit(&data, &self.gp_config(Some(gp.hyper()), 0))?
        };
        let view = self.risk_view(&gp, self.warp.as_ref());
        let acq = self.opts.acquisition;
        // UCB ignores the incumbent: skip n predictions at large n.
        let incumbent = match acq {
            Acquisition::Ucb { .. } => f64::NAN,
            Acquisition::LogEi { .. } => {
                let lat = gp.predict_latent_batch(&self.hist.u)?;
                let mut best = f64::NEG_INFINITY;
                for (u, (m, _)) in self.hist.u.iter().zip(lat) {
                    best = best.max(m + view.c * self.noise_if(&gp, &view, u)?);
                }
                best
            }
            // The effective best: the evaluated point maximising μ − σ.
            Acquisition::AugmentedEi => {
                let lat = gp.predict_latent_batch(&self.hist.u)?;
                let mut best = (f64::NEG_INFINITY, f64::NAN);
                for (u, (m, v)) in self.hist.u.iter().zip(lat) {
                    let m = m + view.c * self.noise_if(&gp, &view, u)?;
                    let score = m - v.max(0.0).sqrt();
                    if score > best.0 {
                        best = (score, m);
                    }
                }
                best.1
            }
        };
        let picked = if let Acquisition::AugmentedEi = acq {
            self.aei_point(&gp, incumbent, n_r, &view)
        } else {
            self.maximise(
                |pts| {
                    let lat = gp.predict_latent_batch(pts)?;
                    if !view.needs_noise() {
                        return Ok(lat
                            .iter()
                            .map(|&(m, v)| acq.eval(m, v.max(0.0).sqrt(), incumbent).0)
                            .collect());
                    }
                    pts.iter()
                        .zip(lat)
                        .map(|(p, (m, v))| {
                            let sn = self.noise_at(&gp, p)?;
                            if !view.allows(m, v, sn) {
                                return Ok(f64::NEG_INFINITY);
                            }
                            Ok(acq.eval(m + view.c * sn, v.max(0.0).sqrt(), incumbent).0)
                        })
                        .collect()
                },
                |u, g| {
                    let p = gp.predict_with_grad(u)?;
                    if !view.needs_noise() {
                        let (v, dm, ds) = acq.eval(p.mean, p.std, incumbent);
                        for (gk, (a, b)) in g.iter_mut().zip(p.d_mean.iter().zip(&p.d_std)) {
                            *gk = dm * a + ds * b;
                        }
                        return Ok(v);
                    }
                    let (sn, dsn) = self.noise_with_grad(&gp, u)?;
                    if !view.allows(p.mean, p.std * p.std, sn) {
                        return Ok(f64::NEG_INFINITY);
                    }
                    let (v, dm, ds) = acq.eval(p.mean + view.c * sn, p.std, incumbent);
                    for (k, gk) in g.iter_mut().enumerate() {
                        *gk = dm * (p.d_mean[k] + view.c * dsn[k]) + ds * p.d_std[k];
                    }
                    Ok(v)
                },
            )
        };
        match view.safety {
            None => picked,
            Some(_) => match picked {
                Ok(u) if self.allowed_at(&gp, &view, &u)? => Ok(u),
                // Nothing in the screening sample was predicted safe (or
                // the maximiser left the safe set): stay near what was seen.
                Ok(_) | Err(OptError::Numerical(_)) => self.near_safe(Some(&gp), &view, true),
                Err(e) => Err(e),
            },
        }
    }

    /// The best observed point by the objective's empirical statistic
    /// (the mean when a point has too few episodes for it), for when no GP
    /// can be fitted.
    fn best_observed_objective(&self) -> Option<Recommendation> {
        if self.objective_c == 0.0 {
            return self.hist.best_observed();
        }
        // Only points with the episodes the statistic needs are ranked: a
        // point told one return has no quantile, and its mean is another
        // yardstick. None has them: no recommendation yet.
        let obj = self.risk.objective;
        let (bi, value) = (0..self.hist.len())
            .filter_map(|i| obj.empirical(&self.hist.reps[i]).ok().map(|v| (i, v)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        Some(Recommendation {
            x: self.hist.x[bi].clone(),
            value,
            by_model: false,
        })
    }

    /// The risk setting as the acquisition sees it for `gp`, on the GP's
    /// scale with the warp `warp`.
    fn risk_view(&self, gp: &Gp, warp: Option<&Warp>) -> RiskView {
        RiskView {
            c: self.objective_c,
            safety: self.risk.safety.map(|s| {
                let t = match warp {
                    Some(w) => w.apply(s.min_return),
                    None => s.min_return,
                };
                (
                    t,
                    s.probability,
                    CERTAIN * gp.hyper().kernel.variance().sqrt(),
                )
            }),
        }
    }

    /// σ_ν at `u` when the view needs it, else 0.
    fn noise_if(&self, gp: &Gp, view: &RiskView, u: &[f64]) -> Result<f64> {
        if view.c != 0.0 {
            self.noise_at(gp, u)
        } else {
            Ok(0.0)
        }
    }

    /// σ_ν and its gradient (central differences, as σ_ν is cheap and d small).
    fn noise_with_grad(&self, gp: &Gp, u: &[f64]) -> Result<(f64, Vec<f64>)> {
        let sn = self.noise_at(gp, u)?;
        let h = 1e-6;
        let mut q = u.to_vec();
        let mut g = vec![0.0; u.len()];
        for (k, gk) in g.iter_mut().enumerate() {
            let (lo, hi) = ((u[k] - h).max(0.0), (u[k] + h).min(1.0));
            q[k] = hi;
            let up = self.noise_at(gp, &q)?;
            q[k] = lo;
            *gk = (up - self.noise_at(gp, &q)?) / (hi - lo);
            q[k] = u[k];
        }
        Ok((sn, g))
    }

    /// Whether the model vouches for `u`: certain enough, and a failure
    /// probability within the bound.
    fn allowed_at(&self, gp: &Gp, view: &RiskView, u: &[f64]) -> Result<bool> {
        let (m, v) = gp.predict_latent(u)?;
        Ok(view.allows(m, v, self.noise_at(gp, u)?))
    }

    /// Predicted probability of an episode below the safety bound at `u`.
    fn failure_probability(&self, gp: &Gp, view: &RiskView, u: &[f64]) -> Result<f64> {
        let Some((t, _, _)) = view.safety else {
            return Ok(0.0);
        };
        let (m, v) = gp.predict_latent(u)?;
        let sn = self.noise_at(gp, u)?;
        Ok(Safety::failure_probability(t, m, v + sn * sn))
    }

    /// Points a proposal may stay near while the model cannot vouch for
    /// one: the told points seen safe, and the start until it is told.
    fn safe_anchors(&self) -> Vec<usize> {
        let Some(s) = self.risk.safety else {
            return Vec::new();
        };
        (0..self.hist.len())
            .filter(|&i| s.seen_safe(&self.hist.reps[i]))
            .collect()
    }

    /// A point within [`SAFE_RADIUS`] of the best point seen safe, towards
    /// the next design point (or the start itself, before it is told).
    /// Raises [`TunerEvent::NoSafePoint`] with `warn` (a model could not
    /// vouch for any point; without a model staying near is the rule).
    fn near_safe(&mut self, gp: Option<&Gp>, view: &RiskView, warn: bool) -> Result<Vec<f64>> {
        let toward = self.design.next_point();
        let anchors = self.safe_anchors();
        let anchor = if anchors.is_empty() {
            // The start is an anchor only until it is told: then it was
            // seen, safe or not.
            self.start_u.clone().filter(|_| self.hist.len() == 0)
        } else {
            // The anchor with the best objective by the model (by the
            // observed mean without one).
            let score = |i: usize| -> Result<f64> {
                Ok(match gp {
                    Some(gp) => {
                        gp.predict_latent(&self.hist.u[i])?.0
                            + view.c * self.noise_if(gp, view, &self.hist.u[i])?
                    }
                    None => self.hist.y[i],
                })
            };
            let mut best = (anchors[0], score(anchors[0])?);
            for &i in &anchors[1..] {
                let v = score(i)?;
                if v > best.1 {
                    best = (i, v);
                }
            }
            Some(self.hist.u[best.0].clone())
        };
        let u = match anchor {
            Some(a) => {
                let d: f64 = a
                    .iter()
                    .zip(&toward)
                    .map(|(x, y)| (y - x).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let t = if d > SAFE_RADIUS {
                    SAFE_RADIUS / d
                } else {
                    1.0
                };
                a.iter()
                    .zip(&toward)
                    .map(|(x, y)| x + t * (y - x))
                    .collect()
            }
            // Nothing seen safe and no start: the design point as it is.
            None => toward,
        };
        let u = self.space.snap_unit(&u);
        let probability = match gp {
            Some(gp) => self.failure_probability(gp, view, &u)?,
            None => f64::NAN,
        };
        if warn {
            self.events.push(TunerEvent::NoSafePoint {
                n_told: self.hist.len(),
                probability,
            });
        }
        Ok(u)
    }

    /// The GP fitted to the told data without changing the tuner (its
    /// hyperparameters and warp stay as they are): what a design ask with
    /// safety screens against.
    fn fit_view(&self) -> Result<(Gp, Option<Warp>)> {
        let warp = self.fitted_warp()?;
        let data = self.data(&self.hist.u, &self.reps_on(warp.as_ref()))?;
        let fixed = if self.frozen {
            self.hyper.clone()
        } else {
            None
        };
        let cfg = self.gp_config(
            fixed.as_ref(),
            mix(self.opts.seed, self.hist.len() as u64, u64::MAX - 1),
        );
        Ok((Gp::fit(&data, &cfg)?, warp))
    }

    /// A design point kept out of predicted failures: as it is when the
    /// model predicts it safe, else pulled towards the nearest safe anchor
    /// as far as the model allows; near a point seen safe while no model
    /// can be fitted.
    fn safe_design_point(&mut self) -> Result<Vec<f64>> {
        let fitted = if self.hist.len() >= 2 {
            self.fit_view().ok()
        } else {
            None
        };
        let Some((gp, warp)) = fitted else {
            let view = RiskView {
                c: self.objective_c,
                safety: None,
            };
            self.handed_out += 1;
            return self.near_safe(None, &view, false);
        };
        let view = self.risk_view(&gp, warp.as_ref());
        let u = self.design_point();
        if self.allowed_at(&gp, &view, &u)? {
            return Ok(u);
        }
        let anchors = self.safe_anchors();
        let nearest = anchors
            .iter()
            .map(|&i| &self.hist.u[i])
            .chain(
                self.start_u
                    .iter()
                    .filter(|_| anchors.is_empty() && self.hist.len() == 0),
            )
            .min_by(|a, b| dist(a, &u).total_cmp(&dist(b, &u)))
            .cloned();
        let Some(a) = nearest else {
            return self.near_safe(Some(&gp), &view, true);
        };
        // Bisect along the segment for the farthest point predicted safe.
        let at = |t: f64| -> Vec<f64> { a.iter().zip(&u).map(|(x, y)| x + t * (y - x)).collect() };
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..12 {
            let mid = 0.5 * (lo + hi);
            if self.allowed_at(&gp, &view, &at(mid))? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let d = dist(&a, &u);
        if lo * d < 1e-3 {
            return self.near_safe(Some(&gp), &view, true);
        }
        Ok(self.space.snap_unit(&at(lo)))
    }

    /// Maximises an acquisition (values of a batch, value and gradient at
    /// a point) over the unit cube, seeded by (seed, told, pending), and
    /// snaps the maximiser to the space's grid.
    fn maximise<V, G>(&self, values: V, value_grad: G) -> Result<Vec<f64>>
    where
        V: FnMut(&[Vec<f64>]) -> Result<Vec<f64>>,
        G: FnMut(&[f64], &mut [f64]) -> Result<f64>,
    {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(
            self.opts.seed,
            self.hist.len() as u64,
            2 + self.pending.len() as u64,
        ));
        let (u, _) = maximize(
            self.space.dim(),
            &mut rng,
            &self.opts.maximizer,
            &self.hist.u,
            values,
            value_grad,
        )?;
        Ok(self.space.snap_unit(&u))
    }

    /// Replicates per told point (the median count; 1 before any tell).
    fn typical_count(&self) -> usize {
        let mut c: Vec<usize> = self.hist.reps.iter().map(Vec::len).collect();
        c.sort_unstable();
        c.get(c.len() / 2).copied().unwrap_or(1).max(1)
    }

    /// σ_ν at a unit-cube point, through the user's map when it is custom.
    fn noise_at(&self, gp: &Gp, u: &[f64]) -> Result<f64> {
        Ok(match &self.map {
            Some(m) => gp.noise_std_with(
                u,
                &UnitMap {
                    space: &self.space,
                    map: m.as_ref(),
                },
            )?,
            None => gp.noise_std(u)?,
        })
    }

    /// Maximises log augmented EI: log EI against the effective best plus
    /// the log noise factor with σ_n = σ_ν(u)/√n_r. ∇σ_ν by central
    /// differences (σ_ν is cheap; d is small).
    fn aei_point(&self, gp: &Gp, incumbent: f64, n_r: usize, view: &RiskView) -> Result<Vec<f64>> {
        let root = (n_r as f64).sqrt();
        let acq = Acquisition::AugmentedEi;
        self.maximise(
            |pts| {
                let lat = gp.predict_latent_batch(pts)?;
                pts.iter()
                    .zip(lat)
                    .map(|(p, (m, v))| {
                        let s = v.max(0.0).sqrt();
                        let sn = self.noise_at(gp, p)?;
                        if !view.allows(m, v, sn) {
                            return Ok(f64::NEG_INFINITY);
                        }
                        let n = sn / root;
                        Ok(acq.eval(m + view.c * sn, s, incumbent).0
                            + crate::acq::log_noise_factor(s, n).0)
                    })
                    .collect()
            },
            |u, g| {
                let p = gp.predict_with_grad(u)?;
                let (sn, dsn) = self.noise_with_grad(gp, u)?;
                if !view.allows(p.mean, p.std * p.std, sn) {
                    return Ok(f64::NEG_INFINITY);
                }
                let n = sn / root;
                let (v, dm, ds) = acq.eval(p.mean + view.c * sn, p.std, incumbent);
                let (w, dws, dwn) = crate::acq::log_noise_factor(p.std, n);
                for (k, gk) in g.iter_mut().enumerate() {
                    *gk = dm * (p.d_mean[k] + view.c * dsn[k])
                        + (ds + dws) * p.d_std[k]
                        + dwn * (dsn[k] / root);
                }
                Ok(v + w)
            },
        )
    }
}

impl RiskView {
    /// Whether a point with latent posterior (m, v) and noise σ_ν = `sn`
    /// may be proposed.
    fn allows(&self, m: f64, v: f64, sn: f64) -> bool {
        match self.safety {
            None => true,
            Some((t, p_max, s_max)) => {
                v.max(0.0).sqrt() <= s_max
                    && Safety::failure_probability(t, m, v + sn * sn) <= p_max
            }
        }
    }
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Whether a GP error means "this data cannot be fitted now" (reported,
/// and a fallback point handed out) rather than a broken configuration or
/// feature map (an error of the run).
fn is_fit_failure(e: &OptError) -> bool {
    matches!(
        e,
        OptError::Gp(
            hetbo_gp::Error::TooFewPoints { .. }
                | hetbo_gp::Error::NotPositiveDefinite { .. }
                | hetbo_gp::Error::Optimisation(_)
        )
    )
}

impl Tuner for BoTuner {
    fn ask(&mut self) -> Result<Vec<f64>> {
        if let Some(x) = self.start.take() {
            self.handed_out += 1;
            self.pending.push(self.space.to_unit(&x)?);
            self.source = Source::Start;
            return Ok(x);
        }
        // Told data that was never asked (prior data) counts towards the design.
        let warned = self.events.len();
        let (u, source) =
            if self.handed_out.max(self.hist.len()) < self.opts.n_init || self.hist.len() == 0 {
                (self.next_design()?, Source::Design)
            } else {
                match self.bo_point() {
                    Ok(u) => (u, Source::Model),
                    Err(e) if is_fit_failure(&e) => {
                        self.events.push(TunerEvent::FitFailed {
                            n_told: self.hist.len(),
                            reason: e.to_string(),
                        });
                        (self.next_design()?, Source::Fallback)
                    }
                    Err(e) => return Err(e),
                }
            };
        // A design or model ask the safety rule kept near a point seen safe
        // says so; a fallback stays one (it counts the failed fits).
        let kept = self.events[warned..]
            .iter()
            .any(|e| matches!(e, TunerEvent::NoSafePoint { .. }));
        let source = if kept && source != Source::Fallback {
            Source::Safe
        } else {
            source
        };
        self.source = source;
        self.pending.push(u.clone());
        Ok(self.space.from_unit(&u))
    }

    fn tell(&mut self, x: &[f64], y: f64) -> Result<()> {
        self.tell_replicates(x, &[y])
    }

    fn tell_replicates(&mut self, x: &[f64], ys: &[f64]) -> Result<()> {
        let u = self.hist.push_replicates(&self.space, x, ys)?;
        if let Some(i) = self
            .pending
            .iter()
            .position(|p| p.iter().zip(&u).all(|(a, b)| (a - b).abs() <= 1e-12))
        {
            self.pending.remove(i);
        }
        Ok(())
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn last_source(&self) -> Source {
        self.source
    }

    fn take_events(&mut self) -> Vec<TunerEvent> {
        std::mem::take(&mut self.events)
    }

    /// The observed point with the highest posterior latent mean (falls
    /// back to the best observed y while no GP can be fitted). With an
    /// output warp, `value` is on the warped scale.
    fn best(&self) -> Option<Recommendation> {
        if self.hist.len() == 0 {
            return None;
        }
        let gp = self.fit_current();
        let scored = gp.and_then(|gp| {
            let view = self.risk_view(&gp, self.warp.as_ref());
            let lat = gp.predict_latent_batch(&self.hist.u)?;
            let mut out = Vec::with_capacity(lat.len());
            for (u, (m, v)) in self.hist.u.iter().zip(lat) {
                if !view.needs_noise() {
                    out.push((m, true));
                    continue;
                }
                let sn = self.noise_at(&gp, u)?;
                out.push((m + view.c * sn, view.allows(m, v, sn)));
            }
            Ok(out)
        });
        match scored {
            Ok(m) => {
                // With safety, the best of the points predicted safe (of
                // all, if none is).
                let any_safe = m.iter().any(|p| p.1);
                let mut bi: Option<usize> = None;
                for (i, p) in m.iter().enumerate() {
                    if (p.1 || !any_safe) && bi.is_none_or(|b| p.0 > m[b].0) {
                        bi = Some(i);
                    }
                }
                let bi = bi.unwrap_or(0);
                Some(Recommendation {
                    x: self.hist.x[bi].clone(),
                    value: m[bi].0,
                    by_model: true,
                })
            }
            // Said in the recommendation (`by_model = false`), which the
            // runner reports.
            Err(_) => self.best_observed_objective(),
        }
    }

    fn set_risk(&mut self, risk: &Risk) -> Result<Taken> {
        risk.validate()?;
        // Safety that only counts failures changes nothing here.
        let safety = risk.safety.filter(|s| s.enforced());
        if safety.is_some() && self.start_u.is_none() && self.hist.len() == 0 {
            return Err(OptError::InvalidRisk {
                what: "safety",
                reason: "BO with safety needs a start point known to be safe (the \
                         experiment's `start`): it explores outward from what it has seen safe"
                    .into(),
            });
        }
        // Only a heteroscedastic model knows σ_ν(x); BO-homo is told the
        // empirical statistic instead (crate::risk).
        let models = self.name == "bo-hetero" && !risk.objective.is_mean();
        self.objective_c = if models {
            risk.objective.noise_coefficient()
        } else {
            0.0
        };
        self.risk = Risk {
            objective: risk.objective,
            safety,
        };
        Ok(Taken {
            objective: models,
            safety: safety.is_some(),
        })
    }

    fn n_told(&self) -> usize {
        self.hist.len()
    }
}

/// Learns hyperparameters beforehand from preliminary data (for instance a
/// grid search's episode returns, one row per episode) on the unit cube of
/// `space`, for [`BoOptions::prior`]. `xs` are in natural units. With
/// `warp`, the returns are warped first by a [`Warp`] fitted on them,
/// which is returned for [`BoOptions::prior_warp`].
pub fn fit_prior(
    space: &Space,
    xs: &[Vec<f64>],
    ys: &[f64],
    cfg: &GpConfig,
    warp: bool,
) -> Result<(Hyper, Option<Warp>)> {
    if let NoiseSpec::Parametric(hetbo_gp::Features::Custom { .. }) = cfg.noise {
        return Err(OptError::InvalidConfig {
            tuner: "bo",
            field: "noise",
            reason: "fit_prior supports built-in feature maps only".into(),
        });
    }
    if xs.len() != ys.len() {
        return Err(OptError::DimMismatch {
            expected: xs.len(),
            got: ys.len(),
        });
    }
    // Rows at the same point are that point's replicates.
    let u = xs
        .iter()
        .map(|x| space.to_unit(x))
        .collect::<Result<Vec<_>>>()?;
    let w = if warp { Some(Warp::fit(ys)?) } else { None };
    let ys = match &w {
        Some(w) => ys.iter().map(|&y| w.apply(y)).collect(),
        None => ys.to_vec(),
    };
    let data = Data::grouped(u, ys)?;
    Ok((Gp::fit(&data, cfg)?.hyper().clone(), w))
}

/// True if the noise model of `h` is heteroscedastic.
pub fn is_hetero(h: &Hyper) -> bool {
    matches!(h.noise, NoiseModel::Parametric { .. })
}
