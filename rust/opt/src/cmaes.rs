//! CMA-ES (Hansen's (μ/μ_w, λ) covariance matrix adaptation evolution
//! strategy with cumulative step-size adaptation, as in his tutorial
//! arXiv:1604.00772), the paper's non-BO baseline (§V-D: σ0 = 1,
//! population 2), as an ask/tell tuner.
//!
//! It runs in the unit cube of the search space, so **σ0 is a fraction of
//! each dimension's range** (on the log scale for log dimensions). The paper
//! gives σ0 = 1 in natural units on ranges of width 1.2 to 10 (Table II),
//! i.e. roughly 0.1–0.8 of the range; σ0 = 1 here would be a step as wide
//! as the whole box. Samples outside the box are reflected back into it
//! (x ↦ mirror of x modulo 2), and the reflected point is the one evaluated
//! and used in the update, so the distribution learns from what it sees.

use crate::error::{OptError, Result};
use crate::space::Space;
use crate::tuner::{check_start, History, Recommendation, Source, Tuner};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Settings of [`CmaEs`].
#[derive(Debug, Clone, PartialEq)]
pub struct CmaEsOptions {
    /// Initial step size as a fraction of each dimension's range (> 0).
    pub sigma0: f64,
    /// Population size λ ≥ 2 (paper: 2).
    pub population: usize,
    /// Seed of the sampler.
    pub seed: u64,
    /// Point returned by the first ask; also the initial mean (default: the
    /// centre of the box).
    pub start: Option<Vec<f64>>,
}

#[derive(Debug, Clone)]
struct Candidate {
    x: Vec<f64>,
    u: DVector<f64>,
    y: Option<f64>,
}

/// CMA-ES tuner. Recommends the best observed y.
#[derive(Debug, Clone)]
pub struct CmaEs {
    space: Space,
    rng: ChaCha8Rng,
    start: Option<Vec<f64>>,
    hist: History,
    lambda: usize,
    weights: Vec<f64>,
    mueff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
    mean: DVector<f64>,
    sigma: f64,
    c: DMatrix<f64>,
    b: DMatrix<f64>,
    dvec: DVector<f64>,
    pc: DVector<f64>,
    ps: DVector<f64>,
    generation: usize,
    pending: Vec<Candidate>,
    told_in_gen: Vec<usize>,
    source: Source,
}

/// Mirror into [0, 1]: periodic reflection, so any real maps inside.
fn reflect(v: f64) -> f64 {
    if !v.is_finite() {
        return 0.5;
    }
    let t = v.rem_euclid(2.0);
    if t > 1.0 {
        2.0 - t
    } else {
        t
    }
}

/// Equal up to 1e-12 of each range, so that a journal's decimal
/// round-trip still matches the asked point.
fn same_point(space: &Space, a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && space
            .dims()
            .iter()
            .zip(a.iter().zip(b))
            .all(|(d, (p, q))| (p - q).abs() <= 1e-12 * (d.hi - d.lo))
}

impl CmaEs {
    /// Validates the options and builds the tuner.
    pub fn new(space: Space, opts: CmaEsOptions) -> Result<Self> {
        if !(opts.sigma0.is_finite() && opts.sigma0 > 0.0) {
            return Err(OptError::InvalidConfig {
                tuner: "cmaes",
                field: "sigma0",
                reason: format!("must be positive and finite, got {}", opts.sigma0),
            });
        }
        if opts.population < 2 {
            return Err(OptError::InvalidConfig {
                tuner: "cmaes",
                field: "population",
                reason: format!("must be at least 2, got {}", opts.population),
            });
        }
        check_start(&space, &opts.start)?;
        let n = space.dim();
        let nf = n as f64;
        let lambda = opts.population;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| (mu as f64 + 0.5).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1)
            .min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff))
            .max(0.0);
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let mean = match &opts.start {
            Some(x) => DVector::from_vec(space.to_unit(x)?),
            None => DVector::from_element(n, 0.5),
        };
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(opts.seed),
            start: opts.start,
            hist: History::default(),
            lambda,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
            mean,
            sigma: opts.sigma0,
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            dvec: DVector::from_element(n, 1.0),
            pc: DVector::zeros(n),
            ps: DVector::zeros(n),
            generation: 0,
            pending: Vec::new(),
            told_in_gen: Vec::new(),
            source: Source::Model,
            space,
        })
    }

    /// Current distribution mean, in natural units.
    pub fn mean(&self) -> Vec<f64> {
        self.space.from_unit(self.mean.as_slice())
    }

    /// Current step size σ (fraction of the range).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Completed generations.
    pub fn generation(&self) -> usize {
        self.generation
    }

    fn update(&mut self) -> Result<()> {
        let n = self.space.dim();
        let mut idx = self.told_in_gen.clone();
        // Maximisation: best y first; ties keep tell order (stable sort).
        idx.sort_by(|&a, &b| {
            let (ya, yb) = (
                self.pending[a].y.unwrap_or(f64::NEG_INFINITY),
                self.pending[b].y.unwrap_or(f64::NEG_INFINITY),
            );
            yb.total_cmp(&ya)
        });
        let old = self.mean.clone();
        let mut new_mean = DVector::zeros(n);
        let mut ys = Vec::with_capacity(self.weights.len());
        for (w, &i) in self.weights.iter().zip(&idx) {
            new_mean += &self.pending[i].u * *w;
            ys.push((&self.pending[i].u - &old) / self.sigma);
        }
        let yw = (&new_mean - &old) / self.sigma;
        // C^{-1/2} = B D^{-1} B^T
        let dinv = DMatrix::from_diagonal(&self.dvec.map(|d| 1.0 / d));
        let c_inv_sqrt = &self.b * dinv * self.b.transpose();
        self.ps = &self.ps * (1.0 - self.cs)
            + (&c_inv_sqrt * &yw) * (self.cs * (2.0 - self.cs) * self.mueff).sqrt();
        let gen = (self.generation + 1) as f64;
        let ps_norm = self.ps.norm();
        let hsig = ps_norm / (1.0 - (1.0 - self.cs).powf(2.0 * gen)).sqrt() / self.chi_n
            < 1.4 + 2.0 / (n as f64 + 1.0);
        let hs = if hsig { 1.0 } else { 0.0 };
        self.pc = &self.pc * (1.0 - self.cc)
            + &yw * (hs * (self.cc * (2.0 - self.cc) * self.mueff).sqrt());
        let mut rank_mu = DMatrix::zeros(n, n);
        for (w, y) in self.weights.iter().zip(&ys) {
            rank_mu += y * y.transpose() * *w;
        }
        let keep = 1.0 - self.c1 - self.cmu + (1.0 - hs) * self.c1 * self.cc * (2.0 - self.cc);
        self.c = &self.c * keep + &self.pc * self.pc.transpose() * self.c1 + rank_mu * self.cmu;
        self.sigma *= ((self.cs / self.damps) * (ps_norm / self.chi_n - 1.0)).exp();
        // Keep σ in a range where sampling stays meaningful and finite.
        self.sigma = self.sigma.clamp(1e-12, 1e6);
        self.mean = new_mean;
        // Re-symmetrise and decompose C = B D² Bᵀ.
        let sym = (&self.c + self.c.transpose()) * 0.5;
        let eig = sym.clone().symmetric_eigen();
        if eig.eigenvalues.iter().any(|v| !v.is_finite()) {
            return Err(OptError::Numerical(
                "CMA-ES: covariance matrix became non-finite".into(),
            ));
        }
        self.c = sym;
        self.b = eig.eigenvectors;
        self.dvec = eig.eigenvalues.map(|v| v.max(1e-20).sqrt());
        self.generation += 1;
        self.pending.clear();
        self.told_in_gen.clear();
        Ok(())
    }
}

impl Tuner for CmaEs {
    fn ask(&mut self) -> Result<Vec<f64>> {
        if let Some(x) = self.start.take() {
            self.source = Source::Start;
            return Ok(x);
        }
        self.source = Source::Model;
        let n = self.space.dim();
        let z = DVector::from_fn(n, |_, _| StandardNormal.sample(&mut self.rng));
        let step = &self.b * z.component_mul(&self.dvec);
        let raw = &self.mean + step * self.sigma;
        let reflected: Vec<f64> = raw.iter().map(|&v| reflect(v)).collect();
        let u = self.space.snap_unit(&reflected);
        let x = self.space.from_unit(&u);
        self.pending.push(Candidate {
            x: x.clone(),
            u: DVector::from_vec(u),
            y: None,
        });
        Ok(x)
    }

    fn tell(&mut self, x: &[f64], y: f64) -> Result<()> {
        self.hist.push(&self.space, x, y)?;
        let hit = self
            .pending
            .iter()
            .position(|c| c.y.is_none() && same_point(&self.space, &c.x, x));
        if let Some(i) = hit {
            self.pending[i].y = Some(y);
            self.told_in_gen.push(i);
            if self.told_in_gen.len() == self.lambda {
                self.update()?;
            }
        }
        Ok(())
    }

    fn name(&self) -> &str {
        "cmaes"
    }

    fn last_source(&self) -> Source {
        self.source
    }

    fn best(&self) -> Option<Recommendation> {
        self.hist.best_observed()
    }

    fn n_told(&self) -> usize {
        self.hist.len()
    }
}
