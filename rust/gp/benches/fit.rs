//! GP fit timings in 2-D (heteroscedastic toy problem, noise growing along
//! x0): one LML + gradient evaluation, and a full ML-II fit with restarts,
//! at n = 100 and n = 500.
//!
//! `CARGO_TARGET_DIR=/work/tgt/gp cargo bench -p hetbo-gp --bench fit`
// criterion_main! defines `main` without a doc comment.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use hetbo_gp::{
    log_marginal_likelihood, Data, Features, FitMethod, Gp, GpConfig, Hyper, InputBox, Kernel,
    KernelKind, NoiseModel, NoiseSpec, PolyFeatures,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn toy(n: usize, seed: u64) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for _ in 0..n {
        let x: Vec<f64> = vec![rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        let e: f64 = StandardNormal.sample(&mut rng);
        let f = 50.0 + 30.0 * (3.0 * x[0]).sin() * (2.0 * x[1]).cos();
        ys.push(f + (1.0 + 15.0 * x[0] * x[0]) * e);
        xs.push(x);
    }
    Data::new(xs, ys).unwrap()
}

fn features() -> Features {
    Features::Polynomial(
        PolyFeatures::new(2, InputBox::new(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap()).unwrap(),
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("gp");
    g.sample_size(10);
    for &n in &[100usize, 500] {
        let data = toy(n, 1);
        let hyper = Hyper {
            input_warp: None,
            kernel: Kernel::SeArd {
                variance: 300.0,
                lengthscales: vec![0.3, 0.4],
            },
            noise: NoiseModel::Parametric {
                z: 3.0,
                beta: vec![0.5, 0.1, 0.0, 0.2, 0.0],
                zeta: 0.5,
                features: features(),
            },
        };
        g.bench_with_input(BenchmarkId::new("lml_grad", n), &n, |b, _| {
            b.iter(|| log_marginal_likelihood(&data, &hyper, true).unwrap())
        });
        let mut cfg = GpConfig::new(KernelKind::SeArd, NoiseSpec::Parametric(features()));
        cfg.method = FitMethod::MaxLikelihood;
        g.bench_with_input(BenchmarkId::new("fit_ml_default", n), &n, |b, _| {
            b.iter(|| Gp::fit(&data, &cfg).unwrap())
        });
        let fixed = GpConfig::fixed(hyper.clone());
        g.bench_with_input(BenchmarkId::new("condition_fixed", n), &n, |b, _| {
            b.iter(|| Gp::fit(&data, &fixed).unwrap())
        });
        let gp = Gp::fit(&data, &fixed).unwrap();
        g.bench_with_input(BenchmarkId::new("predict_with_grad", n), &n, |b, _| {
            b.iter(|| gp.predict_with_grad(&[0.3, 0.7]).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
