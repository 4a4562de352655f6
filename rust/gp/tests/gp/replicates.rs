//! Replicates kept as (mean, count, within-point sum of squares), HetGP
//! style (`Data::from_replicates`).
//!
//! * Exactness: the likelihood and its gradient equal those of the same
//!   returns given one row per replicate (`Data::new` with repeated x), an
//!   independent Σc_i × Σc_i computation (itself checked against a dense
//!   nalgebra Cholesky); the posterior agrees as well.
//! * The gradient against central finite differences.
//! * Recovery: with 3 replicates per point the fitted σ_ν is closer to the
//!   truth than a fit to the means alone (`Data::means_only`).
//! * Shrinkage of β (`Priors::beta_shrinkage`): more noise features than
//!   points still fit, stay near constant on homoscedastic data, and
//!   follow a real trend given enough data.
//!
//! Run with `--nocapture` to see the figures.

use hetbo_gp::{
    hyper_from_params, hyper_to_params, log_marginal_likelihood, param_names, Data, Error,
    FeatureKernel, Features, FitMethod, Gp, GpConfig, Hyper, InputBox, Kernel, KernelFeatures,
    KernelKind, NoiseModel, NoiseSpec, PolyFeatures, Priors, Shrinkage,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn unit_box(d: usize) -> InputBox {
    InputBox::new(vec![0.0; d], vec![1.0; d]).unwrap()
}

/// `n` random points in [0, 1]^d with between `c_lo` and `c_hi`
/// replicates each: y_ij = f(x_i) + σ(x_i)·ε_ij.
fn replicated(
    seed: u64,
    n: usize,
    d: usize,
    c_lo: usize,
    c_hi: usize,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut xs = Vec::new();
    let mut reps = Vec::new();
    for _ in 0..n {
        let x: Vec<f64> = (0..d).map(|_| rng.random_range(0.0..1.0)).collect();
        let f = (4.0 * x[0]).sin() + x.iter().sum::<f64>();
        let s = 0.1 + 0.4 * x[0] * x[0];
        let c = rng.random_range(c_lo..=c_hi);
        reps.push((0..c).map(|_| f + s * normal(&mut rng)).collect());
        xs.push(x);
    }
    (xs, reps)
}

/// The same returns as one row per replicate.
fn as_rows(xs: &[Vec<f64>], reps: &[Vec<f64>]) -> Data {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for (p, r) in xs.iter().zip(reps) {
        for v in r {
            x.push(p.clone());
            y.push(*v);
        }
    }
    Data::new(x, y).unwrap()
}

/// Hyperparameters of three noise kinds: homoscedastic, polynomial
/// features of total degree 2, RQ kernel features with learnt centres.
fn hypers(d: usize, rng: &mut ChaCha8Rng) -> Vec<(&'static str, Hyper)> {
    let kernel = Kernel::SeArd {
        variance: rng.random_range(0.3..2.0),
        lengthscales: (0..d).map(|_| rng.random_range(0.2..0.8)).collect(),
    };
    let poly = Features::Polynomial(PolyFeatures::new(2, unit_box(d)).unwrap());
    let m = poly.dim();
    let rq = Features::Kernel(
        KernelFeatures::grid(
            FeatureKernel::Rq {
                lengthscale: 0.6,
                alpha: 1.5,
            },
            2,
            true,
            unit_box(d),
        )
        .unwrap(),
    );
    let mr = rq.dim();
    vec![
        (
            "homoscedastic",
            Hyper {
                input_warp: None,
                kernel: Kernel::RationalQuadratic {
                    variance: rng.random_range(0.3..2.0),
                    lengthscale: rng.random_range(0.2..0.8),
                    alpha: rng.random_range(0.5..3.0),
                },
                noise: NoiseModel::Homoscedastic {
                    sigma: rng.random_range(0.05..0.5),
                },
            },
        ),
        (
            "polynomial",
            Hyper {
                input_warp: None,
                kernel: kernel.clone(),
                noise: NoiseModel::Parametric {
                    z: rng.random_range(0.05..0.4),
                    beta: (0..m).map(|_| 0.5 * normal(rng)).collect(),
                    zeta: rng.random_range(0.01..0.1),
                    features: poly,
                },
            },
        ),
        (
            "rq learnt centres",
            Hyper {
                input_warp: None,
                kernel,
                noise: NoiseModel::Parametric {
                    z: rng.random_range(0.05..0.4),
                    beta: (0..mr).map(|_| 0.5 * normal(rng)).collect(),
                    zeta: rng.random_range(0.01..0.1),
                    features: rq,
                },
            },
        ),
    ]
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1.0)
}

/// The Gaussian log density of all replicates as rows, computed densely
/// (nalgebra's Cholesky), as a reference independent of the crate's
/// likelihood code: y ~ N(0, K + diag σ_ν(x)²).
fn dense_lml(rows: &Data, h: &Hyper) -> f64 {
    let n = rows.len();
    let mut k = nalgebra::DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            k[(i, j)] = h.kernel.eval(rows.x(i), rows.x(j));
        }
        k[(i, i)] += h.noise.std(rows.x(i)).unwrap().powi(2);
    }
    let chol = k.cholesky().unwrap();
    let y = nalgebra::DVector::from_column_slice(rows.y());
    let alpha = chol.solve(&y);
    let logdet: f64 = (0..n).map(|i| chol.l()[(i, i)].ln()).sum();
    -0.5 * y.dot(&alpha) - logdet - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
}

/// Seeds 0..8 of replicated data (seeds 6 and 7 mix in single-replicate
/// points, c_i = 1: no S_i term), in 1-D and 2-D, with the three noise
/// kinds of [`hypers`]: (seed, name, compact data, rows, hyper).
fn exactness_cases() -> Vec<(u64, &'static str, Data, Data, Hyper)> {
    let mut out = Vec::new();
    for seed in 0..8u64 {
        let c_lo = if seed < 6 { 2 } else { 1 };
        let d = 1 + (seed as usize % 2);
        let (xs, reps) = replicated(seed, 12, d, c_lo, 4);
        let compact = Data::from_replicates(xs.clone(), &reps).unwrap();
        let rows = as_rows(&xs, &reps);
        assert_eq!(compact.len(), 12);
        assert!(rows.len() >= 12 * c_lo);
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        for (name, h) in hypers(d, &mut rng) {
            out.push((seed, name, compact.clone(), rows.clone(), h));
        }
    }
    out
}

/// One row per distinct point with (mean, c_i, S_i) has exactly the
/// likelihood of all replicates as separate rows: S_i ~ σ_i²·χ²(c_i − 1)
/// and ȳ_i ~ N(g_i, σ_i²/c_i) factorise the rows' density, including the
/// Jacobian −½ ln c_i of the change of variables to (ȳ_i, deviations).
#[test]
fn replicate_likelihood_value_equals_one_row_per_replicate() {
    let mut worst: f64 = 0.0;
    for (seed, name, compact, rows, h) in exactness_cases() {
        let (va, _) = log_marginal_likelihood(&compact, &h, false).unwrap();
        let (vb, _) = log_marginal_likelihood(&rows, &h, false).unwrap();
        let dense = dense_lml(&rows, &h);
        assert!(
            rel(vb, dense) < 1e-9,
            "seed {seed}, {name}: rows {vb} vs dense {dense}"
        );
        let e = rel(va, vb);
        worst = worst.max(e);
        let half_ln_c: f64 = compact.counts().iter().map(|c| 0.5 * c.ln()).sum();
        assert!(
            e < 1e-8,
            "seed {seed}, {name}: LML from replicates {va} vs one row per replicate {vb} \
             (difference {}, ½Σ ln c_i = {half_ln_c})",
            va - vb
        );
        // Dropping the spread must change the likelihood (so the
        // comparison above does see the within-point term).
        let (vm, _) = log_marginal_likelihood(&compact.clone().means_only(), &h, false).unwrap();
        assert!((vm - va).abs() > 1e-3, "seed {seed}, {name}: {vm} vs {va}");
    }
    eprintln!("replicates vs rows, LML: worst relative difference {worst:e}");
}

#[test]
fn replicate_likelihood_gradient_equals_one_row_per_replicate() {
    let mut worst: f64 = 0.0;
    for (seed, name, compact, rows, h) in exactness_cases() {
        let (_, ga) = log_marginal_likelihood(&compact, &h, false).unwrap();
        let (_, gb) = log_marginal_likelihood(&rows, &h, false).unwrap();
        let (_, gm) = log_marginal_likelihood(&compact.clone().means_only(), &h, false).unwrap();
        let names = param_names(&h);
        assert_eq!(ga.len(), gb.len());
        for q in 0..ga.len() {
            let e = rel(ga[q], gb[q]);
            worst = worst.max(e);
            assert!(
                e < 1e-8,
                "seed {seed}, {name}: d/d {} {} vs {} (rel {e:e})",
                names[q],
                ga[q],
                gb[q]
            );
        }
        // The within-point term moves the noise gradient.
        let nk = h.kernel.n_params();
        let moved = (nk..ga.len()).any(|q| (ga[q] - gm[q]).abs() > 1e-3);
        assert!(moved, "seed {seed}, {name}: {ga:?} vs means only {gm:?}");
    }
    eprintln!("replicates vs rows, gradient: worst relative difference {worst:e}");
}

/// With equal counts the means have the same average as all replicates,
/// so standardised fits with fixed θ agree: the posterior (the GP of the
/// means with noise σ²/c is exact) …
#[test]
fn fixed_fit_with_equal_counts_has_the_posterior_of_rows() {
    let (xs, reps) = replicated(42, 15, 2, 3, 3);
    let compact = Data::from_replicates(xs.clone(), &reps).unwrap();
    let rows = as_rows(&xs, &reps);
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    for (name, h) in hypers(2, &mut rng) {
        let a = Gp::fit(&compact, &GpConfig::fixed(h.clone())).unwrap();
        let b = Gp::fit(&rows, &GpConfig::fixed(h.clone())).unwrap();
        // Different output scales internally (std of the means vs of all rows).
        assert!((a.y_scale() - b.y_scale()).abs() > 1e-3);
        assert!((a.y_mean() - b.y_mean()).abs() < 1e-12);
        for x in [[0.1, 0.2], [0.5, 0.9], [0.95, 0.05]] {
            let (ma, va) = a.predict_latent(&x).unwrap();
            let (mb, vb) = b.predict_latent(&x).unwrap();
            assert!((ma - mb).abs() < 1e-8, "{name} {x:?}: mean {ma} vs {mb}");
            assert!((va - vb).abs() < 1e-8, "{name} {x:?}: var {va} vs {vb}");
            assert!(
                rel(a.noise_std(&x).unwrap(), b.noise_std(&x).unwrap()) < 1e-12,
                "{name} {x:?}"
            );
        }
    }
}

/// … and the reported LML (data units: every replicate counts against the
/// output scale).
#[test]
fn fixed_fit_with_equal_counts_reports_the_lml_of_rows() {
    let (xs, reps) = replicated(42, 15, 2, 3, 3);
    let compact = Data::from_replicates(xs.clone(), &reps).unwrap();
    let rows = as_rows(&xs, &reps);
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    for (name, h) in hypers(2, &mut rng) {
        let a = Gp::fit(&compact, &GpConfig::fixed(h.clone())).unwrap();
        let b = Gp::fit(&rows, &GpConfig::fixed(h.clone())).unwrap();
        let (lml, _) = log_marginal_likelihood(&rows, &h, true).unwrap();
        assert!(rel(b.lml(), lml) < 1e-8, "{name}: {} vs {lml}", b.lml());
        assert!(
            rel(a.lml(), b.lml()) < 1e-8,
            "{name}: from replicates {} vs rows {}",
            a.lml(),
            b.lml()
        );
    }
}

/// Analytic gradient of the replicate likelihood against central
/// differences, at random parameters.
#[test]
fn replicate_gradient_matches_finite_differences() {
    let h = 1e-5;
    let mut worst: f64 = 0.0;
    for seed in 0..6u64 {
        let d = 1 + (seed as usize % 2);
        let (xs, reps) = replicated(200 + seed, 10, d, 1, 4);
        let data = Data::from_replicates(xs, &reps).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(300 + seed);
        for (name, hyper) in hypers(d, &mut rng).into_iter().skip(1) {
            for standardize in [false, true] {
                let (_, g) = log_marginal_likelihood(&data, &hyper, standardize).unwrap();
                let theta = hyper_to_params(&hyper);
                let names = param_names(&hyper);
                for q in 0..theta.len() {
                    let at = |t: f64| {
                        let mut p = theta.clone();
                        p[q] += t;
                        let hp = hyper_from_params(&hyper, &p).unwrap();
                        log_marginal_likelihood(&data, &hp, standardize).unwrap().0
                    };
                    let fd = (at(h) - at(-h)) / (2.0 * h);
                    let e = (g[q] - fd).abs() / g[q].abs().max(1.0);
                    worst = worst.max(e);
                    assert!(
                        e < 1e-6,
                        "seed {seed}, {name}, {}: analytic {} vs fd {fd}",
                        names[q],
                        g[q]
                    );
                }
            }
        }
    }
    eprintln!("replicate gradient vs finite differences: worst {worst:e}");
}

// ---------------------------------------------------------------------------
// Recovery: replicates against means only.

fn sigma_true(x: f64) -> f64 {
    0.1 + 0.9 * x * x
}

/// 30 points × 3 replicates on [0, 1], f(x) = sin 6x + 2x.
fn recovery_data(seed: u64) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut xs = Vec::new();
    let mut reps = Vec::new();
    for _ in 0..30 {
        let x: f64 = rng.random_range(0.0..1.0);
        let f = (6.0 * x).sin() + 2.0 * x;
        reps.push(
            (0..3)
                .map(|_| f + sigma_true(x) * normal(&mut rng))
                .collect::<Vec<_>>(),
        );
        xs.push(vec![x]);
    }
    Data::from_replicates(xs, &reps).unwrap()
}

fn sigma_rmse(gp: &Gp, sigma: impl Fn(&[f64]) -> f64, grid: &[Vec<f64>]) -> f64 {
    let mse = grid
        .iter()
        .map(|x| (gp.noise_std(x).unwrap() - sigma(x)).powi(2))
        .sum::<f64>()
        / grid.len() as f64;
    mse.sqrt()
}

fn grid_1d() -> Vec<Vec<f64>> {
    (0..=200).map(|i| vec![i as f64 / 200.0]).collect()
}

fn recovery_cfg(method: FitMethod) -> GpConfig {
    let features = Features::Polynomial(PolyFeatures::new(2, unit_box(1)).unwrap());
    let mut cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Parametric(features));
    cfg.method = method;
    cfg.restarts = 3;
    cfg.seed = 7;
    cfg.max_fit_points = 0;
    cfg
}

/// σ(x) = 0.1 + 0.9x² (mean 0.4 over [0, 1]), degree-2 polynomial noise
/// features, data seeds 1000–1011 (the first twelve, not chosen). Measured
/// mean RMSE(σ_ν): ML 0.123 with replicates vs 0.175 on the means (ratio
/// 0.70, replicates better on 10 of 12 seeds); MAP 0.112 vs 0.182 (0.62,
/// 9 of 12). Asserted: mean ratio < 1 and a majority of seeds.
fn recovery(name: &str, method: FitMethod, seeds: u64) {
    let grid = grid_1d();
    let cfg = recovery_cfg(method);
    let mut with = Vec::new();
    let mut without = Vec::new();
    for seed in 0..seeds {
        let data = recovery_data(1000 + seed);
        let a = Gp::fit(&data, &cfg).unwrap();
        let b = Gp::fit(&data.clone().means_only(), &cfg).unwrap();
        with.push(sigma_rmse(&a, |x| sigma_true(x[0]), &grid));
        without.push(sigma_rmse(&b, |x| sigma_true(x[0]), &grid));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mw, mo) = (mean(&with), mean(&without));
    let wins = with.iter().zip(&without).filter(|(a, b)| a < b).count();
    eprintln!(
        "recovery {name}: RMSE(σ_ν) with replicates {with:.4?} (mean {mw:.4}), \
         means only {without:.4?} (mean {mo:.4}); ratio {:.3}, replicates better on {wins}/{seeds}",
        mw / mo
    );
    assert!(
        mw / mo < 1.0,
        "{name}: mean RMSE with replicates {mw} is not below means only {mo}"
    );
    assert!(
        2 * wins > seeds as usize,
        "{name}: replicates better on only {wins} of {seeds} seeds"
    );
}

#[test]
fn replicates_recover_the_noise_better_than_means_ml() {
    recovery("poly2 ML", FitMethod::MaxLikelihood, 12);
}

#[test]
fn replicates_recover_the_noise_better_than_means_map() {
    recovery("poly2 MAP", FitMethod::Map(Priors::default()), 12);
}

// ---------------------------------------------------------------------------
// Shrinkage of β.

fn additive5() -> Features {
    Features::Polynomial(PolyFeatures::additive(5, unit_box(2)).unwrap())
}

fn shrinkage_cfg(method: FitMethod) -> GpConfig {
    let mut cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Parametric(additive5()));
    cfg.method = method;
    cfg.restarts = 2;
    cfg.seed = 3;
    cfg.max_fit_points = 0;
    cfg
}

fn shrink() -> FitMethod {
    FitMethod::Map(Priors {
        beta_shrinkage: Some(Shrinkage::default()),
        ..Priors::default()
    })
}

/// `n` points in [0, 1]² × `c` replicates, noise σ(x).
fn data_2d(seed: u64, n: usize, c: usize, sigma: impl Fn(&[f64]) -> f64) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut xs = Vec::new();
    let mut reps = Vec::new();
    for _ in 0..n {
        let x: Vec<f64> = vec![rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        let f = (3.0 * x[0]).sin() + (2.0 * x[1]).cos();
        let s = sigma(&x);
        reps.push((0..c).map(|_| f + s * normal(&mut rng)).collect::<Vec<_>>());
        xs.push(x);
    }
    Data::from_replicates(xs, &reps).unwrap()
}

fn beta_of(gp: &Gp) -> Vec<f64> {
    match &gp.hyper().noise {
        NoiseModel::Parametric { beta, .. } => beta.clone(),
        other => panic!("{other:?}"),
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|b| b * b).sum::<f64>().sqrt()
}

fn grid_2d() -> Vec<Vec<f64>> {
    let mut g = Vec::new();
    for i in 0..=20 {
        for j in 0..=20 {
            g.push(vec![i as f64 / 20.0, j as f64 / 20.0]);
        }
    }
    g
}

/// 6 points, 10 additive noise features: ML has more parameters than
/// points (2 kernel + z + 10 β + ζ = 14), MAP with the shared scale fits.
#[test]
fn more_features_than_points_needs_shrinkage() {
    let data = data_2d(5, 6, 3, |_| 0.3);
    match Gp::fit(&data, &shrinkage_cfg(FitMethod::MaxLikelihood)) {
        Err(Error::TooFewPoints {
            n, needed_points, ..
        }) => {
            assert_eq!(n, 6);
            assert_eq!(needed_points, 15);
        }
        other => panic!("expected TooFewPoints, got {other:?}"),
    }
    let gp = Gp::fit(&data, &shrinkage_cfg(shrink())).unwrap();
    assert_eq!(beta_of(&gp).len(), 10);
    assert!(gp.lml().is_finite());
    assert!(gp.report().log_prior.unwrap().is_finite());
}

/// Homoscedastic data (σ = 0.3, 6 points × 3 replicates): the β's stay small.
///
/// The bound |β|₂ < 0.5. The features are Legendre polynomials of
/// independent inputs, orthogonal under the uniform distribution on the
/// box with E[P_e(u)²] = 1/(2e + 1) ≤ 1/3, so the standard deviation of
/// βᵀφ(x) over the box is √(Σ β_k²/(2e_k + 1)) ≤ |β|₂/√3 < 0.29: ln σ_ν
/// then varies across the box by less than half the sampling spread of a
/// single point's own estimate (the log of a standard deviation from 3
/// replicates, 2 degrees of freedom, has sd √ψ′(1)/2 = 0.64). That sd is
/// also checked on a grid. Two comparisons show the prior is what keeps β
/// small: independent N(0, 2²) priors on each β (the default MAP) give a
/// norm at least twice as large on every seed, and the shrunk σ_ν varies
/// over the whole box by a smaller factor than the raw per-point sample
/// standard deviations do over the six points.
#[test]
fn shrinkage_keeps_beta_small_on_homoscedastic_data() {
    let grid = grid_2d();
    let mut norms = Vec::new();
    for seed in 0..8u64 {
        let data = data_2d(10 + seed, 6, 3, |_| 0.3);
        let gp = Gp::fit(&data, &shrinkage_cfg(shrink())).unwrap();
        let b = beta_of(&gp);
        let ln_s: Vec<f64> = grid.iter().map(|x| gp.noise_std(x).unwrap().ln()).collect();
        let m = ln_s.iter().sum::<f64>() / ln_s.len() as f64;
        let sd_ln = (ln_s.iter().map(|v| (v - m).powi(2)).sum::<f64>() / ln_s.len() as f64).sqrt();
        let (lo, hi) = ln_s
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            });
        let spread = (hi - lo).exp();
        // Sample standard deviations of the six points (c − 1 = 2).
        let sds: Vec<f64> = data
            .sum_squares()
            .unwrap()
            .iter()
            .map(|ss| (ss / 2.0).sqrt())
            .collect();
        let data_spread = sds.iter().fold(0.0f64, |a, v| a.max(*v))
            / sds.iter().fold(f64::INFINITY, |a, v| a.min(*v));
        let free = Gp::fit(&data, &shrinkage_cfg(FitMethod::Map(Priors::default()))).unwrap();
        let bf = beta_of(&free);
        eprintln!(
            "homoscedastic seed {seed}: |β| shrinkage {:.3}, independent priors {:.3}; \
             sd of ln σ_ν over the box {sd_ln:.3}, max/min σ_ν {spread:.2} \
             (per-point sample sds: {data_spread:.2})",
            norm(&b),
            norm(&bf)
        );
        assert!(norm(&b) < 0.5, "seed {seed}: |β| = {} ({b:?})", norm(&b));
        assert!(sd_ln < 0.32, "seed {seed}: sd of ln σ_ν {sd_ln}");
        assert!(2.0 * norm(&b) < norm(&bf), "seed {seed}: {b:?} vs {bf:?}");
        assert!(
            spread < data_spread,
            "seed {seed}: {spread} vs {data_spread}"
        );
        norms.push(norm(&b));
    }
    eprintln!(
        "homoscedastic: mean |β| with shrinkage {:.3}",
        norms.iter().sum::<f64>() / norms.len() as f64
    );
}

/// Strongly heteroscedastic data with many points (80 × 3 replicates): the
/// shrinkage does not flatten a real trend. The truth is in the model:
/// σ(x) = 0.1·exp(2·P_1(u₀)) + 0.05, i.e. β = (2, 0, …, 0), a 12-fold range
/// over the box. The fitted σ_ν (10 additive features, MAP with shrinkage)
/// must correlate with the truth over a grid (r > 0.9), have RMSE below
/// 35 % of the mean true σ where the best constant has 85 %, keep most of
/// the trend's weight (β₀ > 1), and be at most 25 % worse than ML on the
/// same data (measured: it is better than ML on every seed).
#[test]
fn shrinkage_follows_a_real_trend() {
    let sigma = |x: &[f64]| 0.05 + 0.1 * (2.0 * (2.0 * x[0] - 1.0)).exp();
    let grid = grid_2d();
    let truth: Vec<f64> = grid.iter().map(|x| sigma(x)).collect();
    let mean_true = truth.iter().sum::<f64>() / truth.len() as f64;
    let sd_true =
        (truth.iter().map(|v| (v - mean_true).powi(2)).sum::<f64>() / truth.len() as f64).sqrt();
    assert!(sd_true / mean_true > 0.7);
    for seed in 0..4u64 {
        let data = data_2d(20 + seed, 80, 3, sigma);
        let gp = Gp::fit(&data, &shrinkage_cfg(shrink())).unwrap();
        let ml = Gp::fit(&data, &shrinkage_cfg(FitMethod::MaxLikelihood)).unwrap();
        let r = sigma_rmse(&gp, sigma, &grid) / mean_true;
        let r_ml = sigma_rmse(&ml, sigma, &grid) / mean_true;
        let fit: Vec<f64> = grid.iter().map(|x| gp.noise_std(x).unwrap()).collect();
        let mf = fit.iter().sum::<f64>() / fit.len() as f64;
        let cov: f64 = fit
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - mf) * (b - mean_true))
            .sum();
        let vf: f64 = fit.iter().map(|a| (a - mf).powi(2)).sum();
        let vt: f64 = truth.iter().map(|b| (b - mean_true).powi(2)).sum();
        let corr = cov / (vf * vt).sqrt();
        let b = beta_of(&gp);
        eprintln!(
            "heteroscedastic seed {seed}: RMSE(σ_ν)/mean σ {r:.3} (ML {r_ml:.3}, constant \
             {:.3}), correlation {corr:.3}, β₀ {:.2} (true 2), |β| {:.2}",
            sd_true / mean_true,
            b[0],
            norm(&b)
        );
        assert!(corr > 0.9, "seed {seed}: correlation {corr}");
        assert!(r < 0.35, "seed {seed}: ratio {r}");
        assert!(r < 1.25 * r_ml, "seed {seed}: {r} vs ML {r_ml}");
        assert!(b[0] > 1.0, "seed {seed}: {b:?}");
    }
}
