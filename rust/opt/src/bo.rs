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
        Ok(Self {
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

    /// The told returns as the GP sees them: warped when a warp is in use.
    fn gp_reps(&self) -> Vec<Vec<f64>> {
        match &self.warp {
            Some(w) => self
                .hist
                .reps
                .iter()
                .map(|r| r.iter().map(|&y| w.apply(y)).collect())
                .collect(),
            None => self.hist.reps.clone(),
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

    fn gp_config(&self, fixed: Option<&Hyper>, seed: u64) -> GpConfig {
        let mut cfg = match fixed {
            Some(h) => GpConfig::fixed(h.clone()),
            None => {
                let mut c = GpConfig::new(self.opts.kernel, self.opts.noise.clone());
                c.method = self.opts.fit.clone();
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
        if self.opts.warp && !self.frozen {
            let all: Vec<f64> = self.hist.reps.iter().flatten().copied().collect();
            self.warp = Some(Warp::fit(&all)?);
        }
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
        let acq = self.opts.acquisition;
        // UCB ignores the incumbent: skip n predictions at large n.
        let incumbent = match acq {
            Acquisition::Ucb { .. } => f64::NAN,
            Acquisition::LogEi { .. } => gp
                .predict_latent_batch(&self.hist.u)?
                .iter()
                .map(|p| p.0)
                .fold(f64::NEG_INFINITY, f64::max),
            // The effective best: the evaluated point maximising μ − σ.
            Acquisition::AugmentedEi => {
                gp.predict_latent_batch(&self.hist.u)?
                    .iter()
                    .fold((f64::NEG_INFINITY, f64::NAN), |best, &(m, v)| {
                        let score = m - v.max(0.0).sqrt();
                        if score > best.0 {
                            (score, m)
                        } else {
                            best
                        }
                    })
                    .1
            }
        };
        if let Acquisition::AugmentedEi = acq {
            return self.aei_point(&gp, incumbent, n_r);
        }
        self.maximise(
            |pts| {
                Ok(gp
                    .predict_latent_batch(pts)?
                    .iter()
                    .map(|&(m, v)| acq.eval(m, v.max(0.0).sqrt(), incumbent).0)
                    .collect())
            },
            |u, g| {
                let p = gp.predict_with_grad(u)?;
                let (v, dm, ds) = acq.eval(p.mean, p.std, incumbent);
                for (gk, (a, b)) in g.iter_mut().zip(p.d_mean.iter().zip(&p.d_std)) {
                    *gk = dm * a + ds * b;
                }
                Ok(v)
            },
        )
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
    fn aei_point(&self, gp: &Gp, incumbent: f64, n_r: usize) -> Result<Vec<f64>> {
        let root = (n_r as f64).sqrt();
        let acq = Acquisition::AugmentedEi;
        self.maximise(
            |pts| {
                let lat = gp.predict_latent_batch(pts)?;
                pts.iter()
                    .zip(lat)
                    .map(|(p, (m, v))| {
                        let s = v.max(0.0).sqrt();
                        let n = self.noise_at(gp, p)? / root;
                        Ok(acq.eval(m, s, incumbent).0 + crate::acq::log_noise_factor(s, n).0)
                    })
                    .collect()
            },
            |u, g| {
                let p = gp.predict_with_grad(u)?;
                let n = self.noise_at(gp, u)? / root;
                let (v, dm, ds) = acq.eval(p.mean, p.std, incumbent);
                let (w, dws, dwn) = crate::acq::log_noise_factor(p.std, n);
                let h = 1e-6;
                let mut q = u.to_vec();
                for (k, gk) in g.iter_mut().enumerate() {
                    let (lo, hi) = ((u[k] - h).max(0.0), (u[k] + h).min(1.0));
                    q[k] = hi;
                    let up = self.noise_at(gp, &q)?;
                    q[k] = lo;
                    let dn = (up - self.noise_at(gp, &q)?) / (hi - lo) / root;
                    q[k] = u[k];
                    *gk = dm * p.d_mean[k] + (ds + dws) * p.d_std[k] + dwn * dn;
                }
                Ok(v + w)
            },
        )
    }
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
        let (u, source) =
            if self.handed_out.max(self.hist.len()) < self.opts.n_init || self.hist.len() == 0 {
                (self.design_point(), Source::Design)
            } else {
                match self.bo_point() {
                    Ok(u) => (u, Source::Model),
                    Err(e) if is_fit_failure(&e) => {
                        self.events.push(TunerEvent::FitFailed {
                            n_told: self.hist.len(),
                            reason: e.to_string(),
                        });
                        (self.design_point(), Source::Fallback)
                    }
                    Err(e) => return Err(e),
                }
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
        let gp = self.data(&self.hist.u, &self.gp_reps()).and_then(|data| {
            let cfg = self.gp_config(
                self.hyper.as_ref(),
                mix(self.opts.seed, self.hist.len() as u64, 1),
            );
            Ok(Gp::fit(&data, &cfg)?)
        });
        let means = gp.and_then(|gp| Ok(gp.predict_latent_batch(&self.hist.u)?));
        match means {
            Ok(m) => {
                let mut bi = 0;
                for (i, p) in m.iter().enumerate() {
                    if p.0 > m[bi].0 {
                        bi = i;
                    }
                }
                Some(Recommendation {
                    x: self.hist.x[bi].clone(),
                    value: m[bi].0,
                    by_model: true,
                })
            }
            // Said in the recommendation (`by_model = false`), which the
            // runner reports.
            Err(_) => self.hist.best_observed(),
        }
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
