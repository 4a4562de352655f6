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
//! * [`Warp`]: optional output warping of BO's returns (Yeo–Johnson on
//!   robustly standardised returns, λ by maximum likelihood), for returns
//!   with a cliff that a stationary GP would otherwise give to its noise.
//! * [`Objective`] and [`Safety`] ([`risk`]): a quantile or mean − k·std
//!   of one episode's return in place of the mean, which BO-hetero reads
//!   from σ_ν(x) and the other tuners from their episodes ([`aim`]); and
//!   safe exploration, no proposal with a predicted failure probability
//!   above a bound.
//! * [`TunerConfig`]: what an experiment script writes (serde, unknown keys
//!   rejected, every default here), validated into a tuner by
//!   [`TunerConfig::build`]. A script's tables are read into it by serde
//!   too, under the aliases the fields declare (`init`, `popsize`);
//!   [`TunerConfig::named`] holds the named configurations that the CLI's
//!   `--method` and a script's `preset` share, and [`field_names`] the
//!   keys a configuration accepts.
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
//! let mut tuner = cfg.build(space, None).unwrap();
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
//! Benchmarks of the tuners — the noisy-trap regret example and the time
//! of a BO iteration — and their readings are in docs/bench.md.

pub mod acq;
pub mod bo;
pub mod cmaes;
pub mod config;
pub mod error;
pub mod maximize;
pub mod qmc;
pub mod risk;
pub mod schema;
pub mod search;
pub mod space;
pub mod tuner;
pub mod warp;

pub use acq::Acquisition;
pub use bo::{fit_prior, BoOptions, BoTuner, NoiseLearning};
pub use cmaes::{CmaEs, CmaEsOptions};
pub use config::{
    default_design_size, default_lengthscale_prior, default_map_priors, default_population,
    BoConfig, CmaEsConfig, FitConfig, GridConfig, InputWarpConfig, KernelChoice, NoiseConfig,
    NoiseLearningConfig, RandomConfig, TunerConfig, WarpConfig, NAMED,
};
pub use error::{OptError, Result};
pub use maximize::{maximize, MaximizerOptions};
pub use risk::{aim, Handling, Objective, Risk, RiskHandling, Safety, Taken};
pub use schema::field_names;
pub use search::{GridSearch, RandomSearch};
pub use space::{DimSpec, Scale, Space};
pub use tuner::{Recommendation, Source, Tuner, TunerEvent};
pub use warp::Warp;
