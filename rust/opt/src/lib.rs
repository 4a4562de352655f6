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
//! ## Regret benchmark (a noisy trap)
//!
//! `cargo run -p hetbo-opt --release --example regret -- 30` (30 seeds;
//! a second argument sets n_r, default 3; 15 s wall time on 2 cores).
//! It tests the claim "modelling the noise keeps BO out of a noisy trap".
//! Objective on the unit cube, maximised: Gaussian bumps on a baseline of
//! 10 — a quiet, narrow global optimum (mean 100, episode noise sd 2;
//! centre 0.8, width 0.05 in 1-D; (0.75, 0.25), width 0.08 in 2-D) and a
//! wider, easier to find trap (mean 90; centre 0.3, width 0.12 in 1-D;
//! (0.3, 0.6), width 0.15 in 2-D) whose episode noise sd is
//! 2 + 28·bump_trap(x), 30 at its centre. A trap point's n_r = 3 episode
//! mean has sd 17, so its lucky evaluations beat the global optimum's
//! ≈ 100. Each evaluation is n_r episodes told with
//! [`Tuner::tell_replicates`]; budget 30 evaluations in 1-D (checkpoint
//! 15) and 40 in 2-D (checkpoint 20); every method starts at the poor
//! point 0.05·𝟙; common random numbers (the noise of evaluation i,
//! episode j of a seed is the same for every method). Regret = f* − true
//! mean at [`Tuner::best`] (BO: evaluated point with the highest posterior
//! mean; the others: best observed mean return). BO-hetero uses additive
//! Legendre noise features of degree 3 (the true log-noise bump is in
//! that class); MAP fits use the default priors; every BO variant refits
//! at each ask; the two-stage fit needs a larger initial design (9 / 15
//! points). Columns: Δ and p compare each method with BO-hetero
//! (replicates) on the same seeds (paired; two-sided Wilcoxon
//! signed-rank test, normal approximation); "trap" / "global": share of
//! seeds recommending a point within two bump widths of the trap / the
//! global optimum; "evals in trap": share of evaluations there; "best
//! evaluated": the regret a perfect recommendation would have had;
//! "found": seeds that evaluated a point whose mean beats the trap's 90;
//! "kept": those whose final recommendation beats it too; "model /
//! fallback": asks after the initial design (the run panics if a BO ask
//! there was not the model's).
//!
//! 1-D:
//!
//! | method | n_init | regret @15 | regret @30 | Δ @30 | p @15 | p @30 | trap @15 | trap @30 | global @30 | evals in trap | best evaluated @30 | found | kept | model / fallback | s/run |
//! |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|
//! | BO-hetero, replicates (MAP, UCB) | 5 | 9.47 ± 0.95 | 8.67 ± 1.01 | — | — | — | 0.80 | 0.73 | 0.27 | 0.73 | 7.60 ± 0.85 | 8 | 8 | 750 / 0 | 0.06 |
//! | BO-hetero, means only (MAP, UCB) | 5 | 10.29 ± 0.93 | 9.97 ± 0.88 | +1.31 ± 0.87 | 0.349 | 0.629 | 0.83 | 0.83 | 0.17 | 0.76 | 8.45 ± 0.73 | 6 | 5 | 750 / 0 | 0.06 |
//! | BO-hetero, two-stage (paper, UCB) | 9 | 8.85 ± 1.04 | 7.37 ± 1.05 | -1.30 ± 1.15 | 0.750 | 0.178 | 0.73 | 0.63 | 0.37 | 0.65 | 6.43 ± 0.89 | 13 | 11 | 630 / 0 | 0.05 |
//! | BO-hetero, replicates (MAP, aug. EI) | 5 | 8.20 ± 1.05 | 7.35 ± 0.97 | -1.31 ± 0.73 | 0.230 | 0.017 | 0.70 | 0.67 | 0.33 | 0.73 | 6.54 ± 0.87 | 11 | 10 | 750 / 0 | 0.08 |
//! | BO-homo (MAP, UCB) | 5 | 10.03 ± 0.90 | 9.47 ± 0.86 | +0.81 ± 0.66 | 0.254 | 0.658 | 0.80 | 0.80 | 0.20 | 0.73 | 8.00 ± 0.74 | 7 | 6 | 750 / 0 | 0.05 |
//! | BO-homo (MAP, aug. EI) | 5 | 10.45 ± 0.89 | 8.61 ± 0.86 | -0.05 ± 0.77 | 0.028 | 0.750 | 0.83 | 0.77 | 0.23 | 0.71 | 7.20 ± 0.82 | 9 | 7 | 750 / 0 | 0.06 |
//! | CMA-ES (σ0 = 0.3, λ = 2) | — | 16.73 ± 1.40 | 12.58 ± 0.98 | +3.91 ± 1.14 | 4.9e-5 | 0.001 | 0.97 | 0.93 | 0.07 | 0.82 | 9.78 ± 0.57 | 4 | 2 | 870 / 0 | 0.00 |
//! | random search | — | 11.93 ± 1.36 | 10.24 ± 1.26 | +1.57 ± 1.65 | 0.360 | 0.644 | 0.70 | 0.67 | 0.33 | 0.46 | 5.25 ± 0.89 | 20 | 9 | 0 / 0 | 0.00 |
//! | Halton design only | — | 9.29 ± 1.28 | 10.99 ± 1.10 | +2.32 ± 1.53 | 0.704 | 0.102 | 0.50 | 0.77 | 0.23 | 0.47 | 1.96 ± 0.40 | 29 | 7 | 0 / 0 | 0.00 |
//!
//! 2-D:
//!
//! | method | n_init | regret @20 | regret @40 | Δ @40 | p @20 | p @40 | trap @20 | trap @40 | global @40 | evals in trap | best evaluated @40 | found | kept | model / fallback | s/run |
//! |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|
//! | BO-hetero, replicates (MAP, UCB) | 5 | 13.73 ± 2.88 | 11.78 ± 2.21 | — | — | — | 0.77 | 0.80 | 0.20 | 0.68 | 9.80 ± 1.38 | 6 | 6 | 1050 / 0 | 0.10 |
//! | BO-hetero, means only (MAP, UCB) | 5 | 17.27 ± 3.74 | 16.18 ± 3.76 | +4.40 ± 4.14 | 0.271 | 0.206 | 0.80 | 0.80 | 0.13 | 0.67 | 10.56 ± 1.21 | 4 | 4 | 1050 / 0 | 0.13 |
//! | BO-hetero, two-stage (paper, UCB) | 15 | 16.44 ± 2.01 | 11.19 ± 0.74 | -0.59 ± 2.38 | 0.054 | 0.688 | 0.87 | 0.87 | 0.13 | 0.64 | 9.39 ± 0.62 | 4 | 4 | 750 / 0 | 0.08 |
//! | BO-hetero, replicates (MAP, aug. EI) | 5 | 18.31 ± 4.33 | 14.92 ± 3.63 | +3.14 ± 2.50 | 0.465 | 0.382 | 0.73 | 0.70 | 0.23 | 0.58 | 11.13 ± 2.00 | 7 | 7 | 1050 / 0 | 0.15 |
//! | BO-homo (MAP, UCB) | 5 | 10.87 ± 0.99 | 10.37 ± 0.86 | -1.41 ± 2.04 | 0.360 | 0.504 | 0.83 | 0.83 | 0.17 | 0.72 | 8.95 ± 0.75 | 5 | 5 | 1050 / 0 | 0.07 |
//! | BO-homo (MAP, aug. EI) | 5 | 11.66 ± 1.03 | 10.17 ± 0.87 | -1.62 ± 1.98 | 0.688 | 0.959 | 0.87 | 0.83 | 0.17 | 0.62 | 8.69 ± 0.80 | 6 | 5 | 1050 / 0 | 0.12 |
//! | CMA-ES (σ0 = 0.3, λ = 2) | — | 27.68 ± 3.11 | 20.51 ± 2.12 | +8.73 ± 1.96 | 0.002 | 3.9e-4 | 0.90 | 0.90 | 0.10 | 0.57 | 16.41 ± 1.90 | 2 | 2 | 1170 / 0 | 0.00 |
//! | random search | — | 30.82 ± 2.14 | 20.55 ± 1.31 | +8.77 ± 2.71 | 4.9e-5 | 8.9e-5 | 0.73 | 0.80 | 0.20 | 0.27 | 18.11 ± 1.17 | 1 | 0 | 0 / 0 | 0.00 |
//! | Halton design only | — | 26.62 ± 2.59 | 17.82 ± 1.71 | +6.04 ± 2.99 | 6.6e-4 | 0.005 | 0.77 | 0.67 | 0.33 | 0.28 | 14.65 ± 1.27 | 7 | 5 | 0 / 0 | 0.00 |
//!
//! Reading, honestly:
//!
//! * The trap does fool the best-observed recommendation: Halton-only
//!   evaluates a point better than the trap on 29 of 30 seeds in 1-D
//!   (best evaluated 1.96) but recommends one on 7 (regret 10.99, worse
//!   than its 9.29 at 15 evaluations: more lucky trap draws); random
//!   search 20 → 9. Summed over the model-free methods, 53 seeds found
//!   such a point in 1-D and 18 kept it (2-D: 10 → 7). GP recommendations
//!   mostly resist: summed over the six BO variants 54 → 47 (1-D) and
//!   32 → 31 (2-D); BO-hetero (replicates) 8/8 and 6/6, BO-homo 6/7 and
//!   5/5. So the posterior mean avoids lucky noise, but modelling the
//!   noise is not what makes the difference here: the homoscedastic GP,
//!   whose pooled noise is large, smooths the trap's lucky draws away
//!   too. These counts are small.
//! * The bottleneck is the search, not the recommendation: every BO
//!   variant spends 58–76 % of its evaluations in the trap basin and
//!   evaluates a point better than the trap on only 4–13 of 30 seeds, so
//!   most seeds of every method end in the trap (regret ≈ 10). BO-homo
//!   and BO-hetero do this alike (73 % of evaluations in 1-D), so it is
//!   not the noise model's doing; a likely cause is that UCB with κ = 1.2
//!   exploits the wide bump once found, while the narrow global bump
//!   (two widths around it are 16 % of the interval, 6 % of the square)
//!   is rarely hit by the 5-point initial design.
//! * Between BO variants no difference is significant except augmented EI
//!   with the heteroscedastic noise in 1-D (−1.31 ± 0.73 vs UCB,
//!   p = 0.017; the only variant whose acquisition uses σ_ν) and BO-homo
//!   with augmented EI at the 1-D checkpoint (worse, p = 0.028) — out of
//!   20 such tests, one or two below 0.05 are expected by chance. In 2-D
//!   BO-homo is nominally better than BO-hetero (10.37 ± 0.86 vs
//!   11.78 ± 2.21, p = 0.50); BO-hetero's larger spread comes from single
//!   seeds whose search never climbed either bump (regret 69 with UCB;
//!   three seeds of 45–82 with augmented EI). Learning σ_ν from the
//!   replicates' spread is nominally better than from the means only
//!   (1-D +1.31, 2-D +4.40 for means only; p = 0.63, 0.21).
//! * BO against model-free search: in 2-D BO-hetero (replicates) beats
//!   CMA-ES, random search and Halton clearly (Δ = +6 to +9, p ≤ 0.005),
//!   and the other BO variants' means (10.2–16.2) are below theirs
//!   (17.8–20.6) too; in 1-D only CMA-ES (λ = 2, local, drawn into the
//!   trap next to the start) is clearly worse (+3.91, p = 0.001); random
//!   search and Halton are within about 2 (p = 0.64, 0.10).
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
pub mod warp;

pub use acq::Acquisition;
pub use bo::{fit_prior, BoOptions, BoTuner, NoiseLearning};
pub use cmaes::{CmaEs, CmaEsOptions};
pub use config::{
    default_lengthscale_prior, default_map_priors, default_population, BoConfig, CmaEsConfig,
    FitConfig, GridConfig, KernelChoice, NoiseConfig, NoiseLearningConfig, RandomConfig,
    TunerConfig, WarpConfig,
};
pub use error::{OptError, Result};
pub use maximize::{maximize, MaximizerOptions};
pub use simple::{GridSearch, RandomSearch};
pub use space::{DimSpec, Scale, Space};
pub use tuner::{Recommendation, Source, Tuner, TunerEvent};
pub use warp::Warp;
