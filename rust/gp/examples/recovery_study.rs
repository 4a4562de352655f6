//! Noise-recovery study over many seeds (what `tests/recovery.rs` guards):
//! 400 points on [0, 1], y = sin 6x + 2x + σ(x)ε, for two noise shapes.
//! For each feature map it prints RMSE(σ_ν)/mean σ of
//!
//! * `approx`: the best the noise model can do (fitted to the true σ curve),
//! * `oracle`: ML fit of the noise model to the *true* residuals (known mean),
//! * `ml`, `two_stage`: hetbo-gp's fits to the data.
//!
//! `cargo run -p hetbo-gp --release --example recovery_study [-- SEEDS]`

use hetbo_gp::lbfgs::{minimize, LbfgsOptions};
use hetbo_gp::{
    Data, FeatureKernel, FeatureMap, Features, FitMethod, Gp, GpConfig, InputBox, KernelFeatures,
    KernelKind, NoiseSpec, PolyFeatures, Priors,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

type Shape = (&'static str, fn(f64) -> f64);

fn quad(x: f64) -> f64 {
    0.1 + x * x
}
fn sin2(x: f64) -> f64 {
    0.2 + 0.5 * (3.0 * x).sin().powi(2)
}
fn mean_fn(x: f64) -> f64 {
    (6.0 * x).sin() + 2.0 * x
}

fn grid() -> Vec<f64> {
    (0..=200).map(|i| i as f64 / 200.0).collect()
}

fn ratio(fitted: impl Fn(f64) -> f64, sigma: fn(f64) -> f64) -> f64 {
    let g = grid();
    let mse = g
        .iter()
        .map(|&x| (fitted(x) - sigma(x)).powi(2))
        .sum::<f64>()
        / g.len() as f64;
    let mt = g.iter().map(|&x| sigma(x)).sum::<f64>() / g.len() as f64;
    mse.sqrt() / mt
}

/// σ(θ; φ) = exp(θ0 + βᵀφ) + exp(θ_last).
fn model(theta: &[f64], phi: &[f64]) -> (f64, f64) {
    let m = phi.len();
    let s: f64 = theta[1..1 + m].iter().zip(phi).map(|(b, p)| b * p).sum();
    let a = (theta[0] + s).exp();
    (a + theta[1 + m].exp(), a)
}

/// Minimises Σ loss_i(σ_i) over θ; `dl(i, σ)` returns (loss, dloss/dσ).
fn fit_theta(phis: &[Vec<f64>], dl: impl Fn(usize, f64) -> (f64, f64)) -> Vec<f64> {
    let m = phis[0].len();
    let mut best: Option<(Vec<f64>, f64)> = None;
    for start in [(-1.0, -2.5), (-2.0, -1.5), (0.0, -5.0)] {
        let mut t0 = vec![0.0; m + 2];
        t0[0] = start.0;
        t0[1 + m] = start.1;
        let mut lo = vec![-30.0; m + 2];
        let hi = vec![30.0; m + 2];
        lo[1 + m] = 1e-6f64.ln();
        let r = minimize(
            |t, g| {
                g.iter_mut().for_each(|v| *v = 0.0);
                let mut f = 0.0;
                for (i, phi) in phis.iter().enumerate() {
                    let (s, a) = model(t, phi);
                    let (l, d) = dl(i, s);
                    f += l;
                    g[0] += d * a;
                    for k in 0..m {
                        g[1 + k] += d * a * phi[k];
                    }
                    g[1 + m] += d * t[1 + m].exp();
                }
                f
            },
            &t0,
            &lo,
            &hi,
            &LbfgsOptions {
                max_iters: 2000,
                max_evals: 5000,
                ..LbfgsOptions::default()
            },
        );
        if best.as_ref().is_none_or(|b| r.f < b.1) {
            best = Some((r.x, r.f));
        }
    }
    best.map(|b| b.0).unwrap_or_default()
}

fn eval_phi(f: &Features, x: f64) -> Vec<f64> {
    let mut out = vec![0.0; f.dim()];
    f.eval(&[x], &mut out).unwrap();
    out
}

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let unit = InputBox::new(vec![0.0], vec![1.0]).unwrap();
    let kf = |k: FeatureKernel, m: usize, learn: bool| {
        Features::Kernel(KernelFeatures::grid(k, m, learn, unit.clone()).unwrap())
    };
    let rq = FeatureKernel::Rq {
        lengthscale: 0.5,
        alpha: 1.0,
    };
    let only: Option<String> = std::env::args().nth(2);
    let mut maps: Vec<(&str, Features)> = vec![
        ("rq3", kf(rq, 3, false)),
        ("rq4L", kf(rq, 4, true)),
        ("se3L", kf(FeatureKernel::Se { lengthscale: 0.6 }, 3, true)),
        (
            "poly2",
            Features::Polynomial(PolyFeatures::new(2, unit.clone()).unwrap()),
        ),
        (
            "rq5",
            Features::Kernel(
                KernelFeatures::grid(
                    FeatureKernel::Rq {
                        lengthscale: 0.5,
                        alpha: 1.0,
                    },
                    5,
                    false,
                    unit.clone(),
                )
                .unwrap(),
            ),
        ),
    ];
    if let Some(o) = &only {
        maps.retain(|(n, _)| o.split(',').any(|w| w == *n));
    }
    let shapes: [Shape; 2] = [("0.1+x^2", quad), ("0.2+0.5sin^2(3x)", sin2)];
    let which = std::env::var("SHAPE").unwrap_or_default();
    for (k, (sname, sigma)) in shapes.into_iter().enumerate() {
        if !which.is_empty() && which != k.to_string() {
            continue;
        }
        for (mname, feats) in &maps {
            let g = grid();
            let gphi: Vec<Vec<f64>> = g.iter().map(|&x| eval_phi(feats, x)).collect();
            let th = fit_theta(&gphi, |i, s| {
                let e = s - sigma(g[i]);
                (e * e, 2.0 * e)
            });
            let approx = ratio(|x| model(&th, &eval_phi(feats, x)).0, sigma);
            let mut acc = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
            for seed in 0..seeds {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut xs = Vec::new();
                let mut ys = Vec::new();
                let mut rs = Vec::new();
                for _ in 0..400 {
                    let x: f64 = rng.random_range(0.0..1.0);
                    let e: f64 = StandardNormal.sample(&mut rng);
                    xs.push(x);
                    rs.push(sigma(x) * e);
                    ys.push(mean_fn(x) + sigma(x) * e);
                }
                let phis: Vec<Vec<f64>> = xs.iter().map(|&x| eval_phi(feats, x)).collect();
                let th = fit_theta(&phis, |i, s| {
                    let r2 = rs[i] * rs[i];
                    (s.ln() + 0.5 * r2 / (s * s), 1.0 / s - r2 / (s * s * s))
                });
                acc[0].push(ratio(|x| model(&th, &eval_phi(feats, x)).0, sigma));
                let data = Data::new(xs.iter().map(|&x| vec![x]).collect(), ys.clone()).unwrap();
                for (k, method) in [
                    FitMethod::MaxLikelihood,
                    FitMethod::TwoStage { mean_degree: 6 },
                    FitMethod::Map(Priors::default()),
                ]
                .into_iter()
                .enumerate()
                {
                    let mut cfg =
                        GpConfig::new(KernelKind::SeIso, NoiseSpec::Parametric(feats.clone()));
                    cfg.method = method;
                    cfg.restarts = 3;
                    cfg.seed = 11;
                    cfg.max_fit_points = 0;
                    let gp = Gp::fit(&data, &cfg).unwrap();
                    if seed == 0 {
                        eprintln!(
                            "{mname} {k}: {:?}",
                            gp.report()
                                .starts
                                .iter()
                                .map(|s| (s.iters, s.stop, (s.objective * 100.0).round() / 100.0))
                                .collect::<Vec<_>>()
                        );
                    }
                    acc[1 + k].push(ratio(|x| gp.noise_std(&[x]).unwrap(), sigma));
                }
            }
            let stat = |v: &[f64]| {
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let mx = v.iter().cloned().fold(0.0, f64::max);
                let over = v.iter().filter(|&&r| r > 0.10).count();
                format!("mean {m:.4} max {mx:.4} >10%: {over}/{}", v.len())
            };
            println!("{sname:>18} {mname:>6} approx {approx:.4}");
            for (name, v) in ["oracle", "ml", "two_stage", "map"].iter().zip(&acc) {
                println!("{:>18} {:>6} {name:>9}: {}", "", "", stat(v));
                println!(
                    "{:>26} {:?}",
                    "",
                    v.iter()
                        .map(|r| (r * 1000.0).round() / 1000.0)
                        .collect::<Vec<_>>()
                );
            }
        }
    }
    let _ = FeatureMap::dim(&PolyFeatures::new(1, unit).unwrap());
}
