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
//! `cargo run -p hetbo-opt --release --example regret` (30 seeds, 30
//! single-episode evaluations each, every method starting at the same
//! low-reward point 0.05·𝟙). Objective on the unit cube: mean = 100 at a
//! peak near λ = 0.72 plus a lower local optimum (70) at λ = 0.25; the
//! episode noise sd is 2 + 30λ², so the best mean sits in the noisy half,
//! as for MPPI's temperature (paper Fig. 2). Simple regret = 100 − true
//! mean at the recommendation, mean ± std. err. over seeds. The "prior"
//! rows learn θ beforehand from a preliminary grid (10 points × 4
//! episodes in 1-D, 6 × 6 × 3 in 2-D; not counted in the 30) and keep it,
//! as the paper does; the "refit" rows learn online at every ask.
//!
//! Recommendation = each tuner's [`Tuner::best`] (BO: evaluated point with
//! the highest posterior mean; CMA-ES, random: best observed y):
//!
//! | method | 1-D | 2-D |
//! |---|---|---|
//! | BO-hetero (poly-2 noise, refit each step) | 6.17 ± 1.81 | 37.47 ± 5.61 |
//! | BO-homo (refit each step) | 6.34 ± 2.02 | 28.94 ± 5.18 |
//! | BO-hetero (noise = prior from grid data, fixed) | 9.75 ± 2.36 | 24.42 ± 3.39 |
//! | BO-homo (θ from grid data, fixed) | 8.58 ± 2.25 | 20.86 ± 2.42 |
//! | CMA-ES (σ0 = 0.3 of range, λ = 2) | 21.38 ± 2.54 | 33.61 ± 3.81 |
//! | random search | 7.55 ± 1.82 | 26.74 ± 3.29 |
//!
//! Recommendation = best observed y for every method:
//!
//! | method | 1-D | 2-D |
//! |---|---|---|
//! | BO-hetero (poly-2 noise, refit each step) | 6.98 ± 1.85 | 31.33 ± 4.54 |
//! | BO-homo (refit each step) | 6.92 ± 2.00 | 30.07 ± 5.08 |
//! | BO-hetero (noise = prior from grid data, fixed) | 9.74 ± 2.24 | 28.60 ± 4.06 |
//! | BO-homo (θ from grid data, fixed) | 9.38 ± 2.24 | 22.39 ± 2.44 |
//! | CMA-ES (σ0 = 0.3 of range, λ = 2) | 21.38 ± 2.54 | 33.61 ± 3.81 |
//! | random search | 7.55 ± 1.82 | 26.74 ± 3.29 |
//!
//! Reading, honestly: on this problem and budget no BO variant beats
//! random search clearly. In 1-D, online BO-hetero, BO-homo and random are
//! within one standard error; CMA-ES (λ = 2) is clearly worst. In 2-D the
//! BO variants with θ learnt from the preliminary grid are best (BO-homo
//! 20.9 ± 2.4, BO-hetero 24.4 ± 3.4, random 26.7 ± 3.3), while online
//! BO-hetero is worst of the BO variants: with κ = 1.2 it often settles on
//! the quiet local optimum (regret 30), since its noise model makes the
//! noisy peak look uninformative, and a degree-2 noise model learnt from
//! under ~10 points (the design is extended until the model is
//! identifiable) extrapolates poorly to the box edges. The gain of
//! BO-hetero over BO-homo the paper reports is not reproduced here.
//!
//! ## Speed
//!
//! `cargo bench -p hetbo-opt --bench bo_iteration`, one BO-hetero
//! iteration in 2-D (poly-2 noise, UCB, 512 screening points, 5 L-BFGS
//! starts), medians measured on the 2-core machine at load average ≈ 15
//! (other builds running), so absolute figures are pessimistic:
//!
//! | iteration | n = 100 | n = 500 |
//! |---|---|---|
//! | refit (warm start + 1 restart, θ learnt on ≤ 150 points) + maximiser | 160 ms | 555 ms |
//! | θ fixed after the first fit (the paper's loop): condition + maximiser | 8.0 ms | 228 ms |
//!
//! The refit rows miss the 35 ms / 250 ms targets; the time is in the GP
//! marginal-likelihood fit (hetbo-gp), at n = 500 also in the O(n²)
//! predictive gradients of the maximiser.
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
pub use bo::{fit_prior, BoOptions, BoTuner};
pub use cmaes::{CmaEs, CmaEsOptions};
pub use config::{
    BoConfig, CmaEsConfig, FitConfig, GridConfig, KernelChoice, NoiseConfig, RandomConfig,
    TunerConfig,
};
pub use error::{OptError, Result};
pub use maximize::{maximize, MaximizerOptions};
pub use simple::{GridSearch, RandomSearch};
pub use space::{DimSpec, Scale, Space};
pub use tuner::{Recommendation, Tuner};
