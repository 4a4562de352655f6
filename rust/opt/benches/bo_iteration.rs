//! One BO-hetero iteration in 2-D, as inside a running loop: GP refit by
//! ML-II (SE kernel, polynomial noise features of degree 2) warm-started
//! from the previous iteration's hyperparameters plus `gp_restarts` random
//! restarts (15 screening iterations each; the best continues), then the
//! acquisition maximiser (UCB κ = 1.2, screening
//! sample, L-BFGS starts). Hyperparameters are learnt on at most 150
//! points (a seeded subset) and the GP then conditions on all n. A second
//! group times the paper's loop, where θ stays fixed after the first fit.
//! The `bo_hetero_replicates` group is what a shipped experiment runs: 100
//! points × 3 episodes told as replicates, additive degree-3 noise
//! features (6), MAP with the default priors, σ_ν learnt from the
//! replicates' spread, the default restarts and maximiser and the default
//! input warp (and, to compare, without it); each timed ask
//! is checked to come from the model. `bo_hetero_risk` is the same aiming
//! at the 0.1-quantile, alone and with a safety bound. `bo_hetero_d6` is
//! the default `bo{}` in six dimensions (λ, two σ and three cost weights,
//! as a tuned cost has them): ARD, additive noise features (18), 100 × 3.
//! `cargo bench -p hetbo-opt --bench bo_iteration`.
// criterion_main! defines `main` without a doc comment.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use hetbo_gp::Hyper;
use hetbo_opt::{
    Acquisition, BoConfig, BoTuner, DimSpec, InputWarpConfig, NoiseConfig, Objective, Risk, Safety,
    Source, Space, Tuner,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn space() -> Space {
    Space::new(vec![
        DimSpec::linear("lambda", 0.0, 1.0),
        DimSpec::linear("sigma", 0.0, 1.0),
    ])
    .unwrap()
}

/// Heteroscedastic toy: smooth mean, noise sd growing along lambda.
fn toy(x: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let m = 50.0 * (-((x[0] - 0.7).powi(2) + (x[1] - 0.4).powi(2)) / 0.08).exp();
    let s = 1.0 + 15.0 * x[0] * x[0];
    let z: f64 = StandardNormal.sample(rng);
    m + s * z
}

/// A tuner with n observations whose next fit warm-starts from `init`.
fn tuner(n: usize, cfg: &BoConfig, init: Option<Hyper>) -> BoTuner {
    let space = space();
    let mut opts = cfg.options(&space).unwrap();
    opts.init = init;
    let mut t = BoTuner::new(space, opts).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    for _ in 0..n {
        let x = vec![rng.random::<f64>(), rng.random::<f64>()];
        let y = toy(&x, &mut rng);
        t.tell(&x, y).unwrap();
    }
    t
}

/// A tuner with n points of 3 replicates each, warm-started from `init`.
fn tuner_reps(n: usize, cfg: &BoConfig, init: Option<Hyper>) -> BoTuner {
    tuner_reps_risk(n, cfg, init, None)
}

/// [`tuner_reps`] aiming at `risk` (set after the tells: the points seen
/// safe are the anchors of safe exploration, there is no start point).
fn tuner_reps_risk(n: usize, cfg: &BoConfig, init: Option<Hyper>, risk: Option<Risk>) -> BoTuner {
    let space = space();
    let mut opts = cfg.options(&space).unwrap();
    opts.init = init;
    let mut t = BoTuner::new(space, opts).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    for _ in 0..n {
        let x = vec![rng.random::<f64>(), rng.random::<f64>()];
        let ys: Vec<f64> = (0..3).map(|_| toy(&x, &mut rng)).collect();
        t.tell_replicates(&x, &ys).unwrap();
    }
    if let Some(r) = &risk {
        t.set_risk(r).unwrap();
    }
    t
}

/// The 2-D toy extended to `d` dimensions: the mean peaks off-centre, the
/// noise grows along the first input, and the last inputs matter less
/// (a lengthscale per dimension has something to learn).
fn toy_d(x: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let r2: f64 = x
        .iter()
        .enumerate()
        .map(|(i, v)| (v - 0.3 - 0.1 * i as f64).powi(2) / (0.08 * (1 + i) as f64))
        .sum();
    let z: f64 = StandardNormal.sample(rng);
    50.0 * (-r2).exp() + (1.0 + 15.0 * x[0] * x[0]) * z
}

/// A `d`-dimensional tuner with n points of 3 replicates each.
fn tuner_reps_d(n: usize, d: usize, cfg: &BoConfig, init: Option<Hyper>) -> BoTuner {
    let space = Space::new(
        (0..d)
            .map(|i| DimSpec::linear(format!("x{i}"), 0.0, 1.0))
            .collect(),
    )
    .unwrap();
    let mut opts = cfg.options(&space).unwrap();
    opts.init = init;
    let mut t = BoTuner::new(space, opts).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    for _ in 0..n {
        let x: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
        let ys: Vec<f64> = (0..3).map(|_| toy_d(&x, &mut rng)).collect();
        t.tell_replicates(&x, &ys).unwrap();
    }
    t
}

/// The default `bo{}` at d = 6 (target: ≤ 60 ms an iteration at n = 100 × 3).
fn bench_d6(c: &mut Criterion) {
    let mut g = c.benchmark_group("bo_hetero_d6");
    g.sample_size(20);
    let (n, d) = (100, 6);
    let cfg = BoConfig::default();
    let mut prev = tuner_reps_d(n - 1, d, &cfg, None);
    prev.ask().unwrap();
    assert_eq!(prev.last_source(), Source::Model);
    let init = prev.hyper().cloned();
    g.bench_function(format!("default n={n}x3"), |b| {
        b.iter_batched(
            || tuner_reps_d(n, d, &cfg, init.clone()),
            |mut t| {
                let x = t.ask().unwrap();
                assert_eq!(t.last_source(), Source::Model);
                x
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

fn bench_replicates(c: &mut Criterion) {
    let mut g = c.benchmark_group("bo_hetero_replicates");
    g.sample_size(20);
    // `ucb` is the default (its input warp on); `ucb_no_input_warp` the
    // same without it, to show what the warp costs.
    for (name, acq, input_warp) in [
        (
            "ucb",
            Acquisition::Ucb { kappa: 1.2 },
            InputWarpConfig::Auto,
        ),
        ("aei", Acquisition::AugmentedEi, InputWarpConfig::Auto),
        (
            "ucb_no_input_warp",
            Acquisition::Ucb { kappa: 1.2 },
            InputWarpConfig::None,
        ),
    ] {
        let cfg = BoConfig {
            noise: NoiseConfig::Poly {
                degree: 3,
                total: false,
            },
            acquisition: acq,
            n_init: Some(2),
            input_warp,
            ..BoConfig::default()
        };
        let n = 100;
        let mut prev = tuner_reps(n - 1, &cfg, None);
        prev.ask().unwrap();
        assert_eq!(prev.last_source(), Source::Model);
        let init = prev.hyper().cloned();
        g.bench_function(format!("{name} n={n}x3"), |b| {
            b.iter_batched(
                || tuner_reps(n, &cfg, init.clone()),
                |mut t| {
                    let x = t.ask().unwrap();
                    // The timed ask must be the model's, not a fallback.
                    assert_eq!(t.last_source(), Source::Model);
                    x
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

/// The shipped configuration aiming at the 0.1-quantile, with and without
/// a safety bound (the toy's returns below −10 fail; p = 0.1).
fn bench_risk(c: &mut Criterion) {
    let mut g = c.benchmark_group("bo_hetero_risk");
    g.sample_size(20);
    let cfg = BoConfig {
        noise: NoiseConfig::Poly {
            degree: 3,
            total: false,
        },
        n_init: Some(2),
        ..BoConfig::default()
    };
    let quantile = Objective::Quantile { q: 0.1 };
    let safety = Safety {
        min_return: -10.0,
        probability: 0.1,
    };
    for (name, risk) in [
        (
            "quantile",
            Risk {
                objective: quantile,
                safety: None,
            },
        ),
        (
            "quantile+safety",
            Risk {
                objective: quantile,
                safety: Some(safety),
            },
        ),
    ] {
        let n = 100;
        let mut prev = tuner_reps_risk(n - 1, &cfg, None, Some(risk));
        prev.ask().unwrap();
        let init = prev.hyper().cloned();
        g.bench_function(format!("{name} n={n}x3"), |b| {
            b.iter_batched(
                || tuner_reps_risk(n, &cfg, init.clone(), Some(risk)),
                |mut t| {
                    let x = t.ask().unwrap();
                    assert_eq!(t.last_source(), Source::Model);
                    x
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("bo_hetero_iteration_2d");
    g.sample_size(20);
    for n in [100usize, 500] {
        let cfg = BoConfig {
            noise: NoiseConfig::Poly {
                degree: 2,
                total: false,
            },
            n_init: Some(2),
            refit: true,
            gp_restarts: 1,
            max_fit_points: 150,
            raw_samples: 512,
            acq_restarts: 5,
            ..BoConfig::default()
        };
        // The previous iteration's fit (on n − 1 points) is the warm start.
        let mut prev = tuner(n - 1, &cfg, None);
        prev.ask().unwrap();
        let init = prev.hyper().cloned();
        g.bench_function(format!("n={n}"), |b| {
            b.iter_batched(
                || tuner(n, &cfg, init.clone()),
                |mut t| t.ask().unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
    // The paper's loop: θ kept after the first fit, so an iteration is one
    // conditioning on n points plus the acquisition maximiser.
    let mut g = c.benchmark_group("bo_hetero_iteration_2d_theta_fixed");
    g.sample_size(20);
    for n in [100usize, 500] {
        let cfg = BoConfig {
            noise: NoiseConfig::Poly {
                degree: 2,
                total: false,
            },
            n_init: Some(2),
            refit: false,
            raw_samples: 512,
            acq_restarts: 5,
            ..BoConfig::default()
        };
        let mut prev = tuner(n - 1, &cfg, None);
        prev.ask().unwrap();
        let space = space();
        let mut opts = cfg.options(&space).unwrap();
        opts.prior = prev.hyper().cloned();
        g.bench_function(format!("n={n}"), |b| {
            b.iter_batched(
                || {
                    let mut t = BoTuner::new(space.clone(), opts.clone()).unwrap();
                    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
                    for _ in 0..n {
                        let x = vec![rng.random::<f64>(), rng.random::<f64>()];
                        let y = toy(&x, &mut rng);
                        t.tell(&x, y).unwrap();
                    }
                    t
                },
                |mut t| t.ask().unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench_replicates, bench_risk, bench_d6, bench);
criterion_main!(benches);
