//! Recovery of a known noise model: 400 seeded points on [0, 1],
//! y = sin 6x + 2x + σ(x)ε with σ(x) = 0.1 + x² (the target) and a
//! second shape σ(x) = 0.2 + 0.5 sin²(3x). The fitted σ_ν must have RMSE
//! ≤ 10 % of the mean true σ (on a 201-point grid), for the polynomial map
//! and for kernel features.
//!
//! **What is asserted, and why over seeds.** The 10 % target holds for the
//! *mean* RMSE ratio over the data seeds 0, 1, 2, … (the first few, not
//! chosen), and every single seed must stay below [`PER_SEED`]. A single
//! data set cannot carry a 10 % assertion: an oracle fit of the same noise
//! model to the *true* residuals (mean known) has a mean ratio of 8 % over
//! seeds 0–9 for the quadratic shape with degree-2 features, and 3 of those
//! 10 seeds are above 10 % (up to 12.8 %, on seed 7) — 400 points give
//! ln σ̂ a standard error of about √(p / 2n) ≈ 7 %, largest at x = 1 where σ
//! is largest. The model itself is not the limit: fitted to the true σ
//! curve, degree-2 features reach 0.9 %. See
//! `cargo run -p hetbo-gp --release --example recovery_study` for the
//! figures behind this (oracle, ML, two-stage and MAP over many seeds).
//! A homoscedastic or wrong model is far above (≈ 60 %).
//!
//! Run with `--nocapture` to see the figures.

use hetbo_gp::{
    Data, FeatureKernel, Features, FitMethod, Gp, GpConfig, InputBox, KernelFeatures, KernelKind,
    NoiseSpec, PolyFeatures, Priors,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The target for the mean ratio over seeds.
const TARGET: f64 = 0.10;
/// Bound for every single seed (the oracle's spread, see the module docs).
const PER_SEED: f64 = 0.16;

fn quad(x: f64) -> f64 {
    0.1 + x * x
}

fn sin2(x: f64) -> f64 {
    0.2 + 0.5 * (3.0 * x).sin().powi(2)
}

fn synthetic(seed: u64, sigma: fn(f64) -> f64) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for _ in 0..400 {
        let x: f64 = rng.random_range(0.0..1.0);
        let e: f64 = StandardNormal.sample(&mut rng);
        xs.push(vec![x]);
        ys.push((6.0 * x).sin() + 2.0 * x + sigma(x) * e);
    }
    Data::new(xs, ys).unwrap()
}

fn rmse_ratio(gp: &Gp, sigma: fn(f64) -> f64) -> f64 {
    let grid: Vec<f64> = (0..=200).map(|i| i as f64 / 200.0).collect();
    let mse = grid
        .iter()
        .map(|&x| (gp.noise_std(&[x]).unwrap() - sigma(x)).powi(2))
        .sum::<f64>()
        / grid.len() as f64;
    let mean_true = grid.iter().map(|&x| sigma(x)).sum::<f64>() / grid.len() as f64;
    mse.sqrt() / mean_true
}

fn unit_box() -> InputBox {
    InputBox::new(vec![0.0], vec![1.0]).unwrap()
}

fn poly2() -> Features {
    Features::Polynomial(PolyFeatures::new(2, unit_box()).unwrap())
}

fn se3_learnt() -> Features {
    Features::Kernel(
        KernelFeatures::grid(FeatureKernel::Se { lengthscale: 0.6 }, 3, true, unit_box()).unwrap(),
    )
}

fn rq4_learnt() -> Features {
    Features::Kernel(
        KernelFeatures::grid(
            FeatureKernel::Rq {
                lengthscale: 0.5,
                alpha: 1.0,
            },
            4,
            true,
            unit_box(),
        )
        .unwrap(),
    )
}

/// Fits seeds 0..seeds and checks the mean and every seed. (Each fit is a
/// full ML/MAP fit on 400 points with restarts; seed counts are kept small
/// for the unoptimised test build.)
fn check(name: &str, features: Features, method: FitMethod, sigma: fn(f64) -> f64, seeds: u64) {
    let ratios: Vec<f64> = (0..seeds)
        .map(|seed| {
            let data = synthetic(seed, sigma);
            let mut cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Parametric(features.clone()));
            cfg.method = method.clone();
            cfg.restarts = 3;
            cfg.seed = 11;
            cfg.max_fit_points = 0;
            let gp = Gp::fit(&data, &cfg).unwrap();
            rmse_ratio(&gp, sigma)
        })
        .collect();
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    eprintln!("recovery {name}: RMSE(σ_ν) / mean σ per seed {ratios:.4?}, mean {mean:.4}");
    assert!(mean <= TARGET, "{name}: mean ratio {mean:.4} > {TARGET}");
    for (seed, r) in ratios.iter().enumerate() {
        assert!(
            *r <= PER_SEED,
            "{name}: seed {seed} ratio {r:.4} > {PER_SEED}"
        );
    }
}

#[test]
fn polynomial_ml() {
    check("poly2 ML", poly2(), FitMethod::MaxLikelihood, quad, 4);
}

#[test]
fn polynomial_two_stage() {
    check(
        "poly2 two-stage",
        poly2(),
        FitMethod::TwoStage { mean_degree: 6 },
        quad,
        2,
    );
}

#[test]
fn se_kernel_features_learnt_centres_ml() {
    check(
        "se:3 learnt ML",
        se3_learnt(),
        FitMethod::MaxLikelihood,
        quad,
        4,
    );
}

/// The paper's robot set-up: RQ kernel features, learnt centres, MAP.
#[test]
fn rq_kernel_features_learnt_centres_map() {
    check(
        "rq:4 learnt MAP",
        rq4_learnt(),
        FitMethod::Map(Priors::default()),
        quad,
        3,
    );
}

/// A second noise shape, so the checks above are not tuned to one curve.
#[test]
fn second_shape_polynomial_and_kernel_features() {
    check("sin² poly2 ML", poly2(), FitMethod::MaxLikelihood, sin2, 2);
    check(
        "sin² se:3 learnt ML",
        se3_learnt(),
        FitMethod::MaxLikelihood,
        sin2,
        2,
    );
}
