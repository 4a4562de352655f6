//! # hetbo-opt
//!
//! Search spaces, acquisitions, the acquisition maximiser and the ask/tell
//! tuners of hetbo (paper §III-D, §IV-C, §V-C, §V-D).
//!
//! * [`Space`]: named dimensions with box bounds, linear or log scale,
//!   integer dimensions (horizon T, rollouts M). Every tuner works in the
//!   unit cube `[0, 1]^d`; [`Space::from_unit`] always yields a valid point
//!   (clamped, integers rounded).
//! * [`Acquisition`]: UCB h(x) = μ(x) + κσ(x) (paper eq. (ucb), κ = 1.2 in
//!   §V-C) and log-EI, both on the *latent* posterior of the reward, with
//!   gradients through hetbo-gp's predictive gradients.
//! * [`maximize()`]: best of a Halton + uniform screening sample, refined by
//!   bounded L-BFGS (hetbo-gp's projected L-BFGS-B, the paper's L-BFGS-B)
//!   from the best few and from random starts.
//! * [`Tuner`]: one ask/tell trait. [`BoTuner`] is BO-hetero (noise model
//!   σ_ν(x) = z·exp(βᵀφ(x)) + ζ, paper eq. (noise-model)) or BO-homo
//!   (constant σ_n), following Algorithm 2 (alg:boGlob): fit the GP on
//!   D_{1:t}, maximise h, evaluate. [`CmaEs`] is the paper's baseline
//!   (σ0, population settable; σ0 is a fraction of each range, see
//!   [`cmaes`]). [`RandomSearch`] and [`GridSearch`] complete the set.
//! * [`TunerConfig`]: what an experiment script writes (serde, unknown keys
//!   rejected), validated into a tuner by [`TunerConfig::build`].
//!
//! All tuners **maximise** y, take points in natural units, accept a
//! predefined start point returned by the first ask (§V-D: every method
//! starts from the same point), and are deterministic for a seed: a killed
//! run resumes by replaying its journal as (ask, tell) pairs.
//!
//! ```
//! use hetbo_opt::{DimSpec, Space, Tuner, TunerConfig};
//! let space = Space::new(vec![
//!     DimSpec::linear("lambda", 1e-10, 1.2),
//!     DimSpec::linear("sigma", 1e-10, 3.0),
//! ]).unwrap();
//! let cfg: TunerConfig = serde_json::from_str(
//!     r#"{"kind": "bo", "seed": 1, "noise": {"kind": "poly", "degree": 2},
//!         "start": [0.1, 0.1], "raw_samples": 256}"#).unwrap();
//! let mut tuner = cfg.build(space).unwrap();
//! for _ in 0..12 {
//!     let x = tuner.ask().unwrap();
//!     let y = -(x[0] - 0.7).powi(2) - (x[1] - 1.6).powi(2); // an episode's return
//!     tuner.tell(&x, y).unwrap();
//! }
//! assert_eq!(tuner.name(), "bo-hetero");
//! let rec = tuner.best().unwrap(); // highest posterior mean among evaluated points
//! assert_eq!(rec.x.len(), 2);
//! ```
//!
//! ## Regret benchmark (synthetic, heteroscedastic)
//!
//! `cargo run -p hetbo-opt --release --example regret -- 30` (30 seeds, 30
//! single-episode evaluations each, every method starting at the same
//! low-reward point 0.05·𝟙; about 30 s). Objective on the unit cube:
//! mean = 100 at a peak near λ = 0.72 plus a lower local optimum (70) at
//! λ = 0.25; the episode noise sd is 2 + 30λ², so the best mean sits in
//! the noisy half, as for MPPI's temperature (paper Fig. 2). Simple regret
//! = 100 − true mean at the recommendation, mean ± std. err. over seeds.
//! The "prior" rows learn θ beforehand from a preliminary grid (10 points
//! × 4 episodes in 1-D, 6 × 6 × 3 in 2-D; not counted in the 30) and keep
//! it, as the paper does; the "refit" rows learn online at every ask (ML,
//! or MAP with the default log-normal priors and β ~ N(0, 0.5²)).
//!
//! Recommendation = each tuner's [`Tuner::best`] (BO: evaluated point with
//! the highest posterior mean; CMA-ES, random: best observed y):
//!
//! | method | 1-D | 2-D |
//! |---|---|---|
//! | BO-hetero (poly-2 noise, ML refit each step) | 6.36 ± 1.83 | 39.21 ± 5.45 |
//! | BO-hetero (poly-2 noise, MAP refit each step, β sd 0.5) | 10.51 ± 2.44 | 23.21 ± 4.51 |
//! | BO-homo (refit each step) | 7.31 ± 2.16 | 31.21 ± 5.29 |
//! | BO-hetero (noise = prior from grid data, fixed) | 9.75 ± 2.36 | 24.33 ± 3.40 |
//! | BO-homo (θ from grid data, fixed) | 8.58 ± 2.25 | 20.86 ± 2.43 |
//! | CMA-ES (σ0 = 0.3 of range, λ = 2) | 21.38 ± 2.54 | 33.61 ± 3.81 |
//! | random search | 7.55 ± 1.82 | 26.74 ± 3.29 |
//!
//! Recommendation = best observed y for every method:
//!
//! | method | 1-D | 2-D |
//! |---|---|---|
//! | BO-hetero (poly-2 noise, ML refit each step) | 6.40 ± 1.83 | 30.19 ± 3.96 |
//! | BO-hetero (poly-2 noise, MAP refit each step, β sd 0.5) | 10.83 ± 2.39 | 24.20 ± 4.31 |
//! | BO-homo (refit each step) | 7.79 ± 2.15 | 31.72 ± 5.22 |
//! | BO-hetero (noise = prior from grid data, fixed) | 9.74 ± 2.24 | 28.76 ± 4.03 |
//! | BO-homo (θ from grid data, fixed) | 9.38 ± 2.24 | 22.39 ± 2.43 |
//! | CMA-ES (σ0 = 0.3 of range, λ = 2) | 21.38 ± 2.54 | 33.61 ± 3.81 |
//! | random search | 7.55 ± 1.82 | 26.74 ± 3.29 |
//!
//! Reading, honestly: on this problem and budget no BO variant beats
//! random search clearly, and the gain of BO-hetero over BO-homo the paper
//! reports is not reproduced. In 1-D, online BO-hetero (ML) is nominally
//! best (6.4) but within one standard error of BO-homo and random search;
//! CMA-ES (λ = 2) is clearly worst. In 2-D the variants whose θ is learnt
//! from the preliminary grid are best (BO-homo 20.9 ± 2.4), and online
//! BO-hetero by ML is worst (39.2 ± 5.5): a degree-2 noise model in 2-D has
//! 7 noise parameters, learnt online from 10–30 points it overfits —
//! it explains the high returns of the noisy peak as noise, and with
//! κ = 1.2 the search then settles on the quiet local optimum (regret 30).
//! Regularising the same model (MAP, β ~ N(0, 0.5²)) removes most of that
//! loss in 2-D (23.2 ± 4.5) but costs in 1-D (10.5 ± 2.4).
//!
//! ## Speed
//!
//! `cargo bench -p hetbo-opt --bench bo_iteration`, one BO-hetero
//! iteration in 2-D (poly-2 noise, UCB, 512 screening points, 5 L-BFGS
//! starts), medians (`-- --warm-up-time 1 --measurement-time 3`) measured
//! on the 2-core machine while other builds and tests were running, so
//! absolute figures are pessimistic:
//!
//! | iteration | n = 100 | n = 500 |
//! |---|---|---|
//! | refit (warm start + 1 restart, θ learnt on ≤ 150 points) + maximiser, load ≈ 6 | 20.7 ms | 65 ms |
//! | same, load ≈ 12 | 31.5 ms | 125 ms |
//! | θ fixed after the first fit (the paper's loop): condition + maximiser, load ≈ 6 | 2.5 ms | 46 ms |
//!
//! Targets: 35 ms at n = 100, 250 ms at n = 500 (met on these figures;
//! under heavier load single runs spread widely). Before the changes below
//! the same bench gave 100 ms / 319 ms (refit) and 4.9 ms / 128 ms (θ
//! fixed) at similar load. What made the refit fast:
//! every GP restart gets 15 L-BFGS iterations and only the best continues
//! (with its quasi-Newton memory); the warm start replaces the two-stage
//! start and stops at a relative LML decrease of 1e-6 (the next refit
//! continues from it); the covariance gradient reuses the covariance
//! matrix; the screening sample is scored in blocks through one gemm-based
//! triangular solve per block on rayon threads; the UCB incumbent is not
//! computed.
#![warn(missing_docs)]

pub mod acq;
pub mod bo;
pub mod cmaes;
pub mod config;
pub mod error;
pub mod maximize;
pub mod qmc;
pub mod simple;
pub mod space;
pub mod tuner;

pub use acq::Acquisition;
pub use bo::{fit_prior, BoOptions, BoTuner, NoiseLearning};
pub use cmaes::{CmaEs, CmaEsOptions};
pub use config::{
    default_lengthscale_prior, BoConfig, CmaEsConfig, FitConfig, GridConfig, KernelChoice,
    NoiseConfig, NoiseLearningConfig, RandomConfig, TunerConfig,
};
pub use error::{OptError, Result};
pub use maximize::{maximize, MaximizerOptions};
pub use simple::{GridSearch, RandomSearch};
pub use space::{DimSpec, Scale, Space};
pub use tuner::{Recommendation, Source, Tuner, TunerEvent};
