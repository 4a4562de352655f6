//! One BO-hetero iteration in 2-D, as inside a running loop: GP refit by
//! ML-II (SE kernel, polynomial noise features of degree 2) warm-started
//! from the previous iteration's hyperparameters plus `gp_restarts` random
//! restarts, then the acquisition maximiser (UCB κ = 1.2, screening
//! sample, L-BFGS starts). `cargo bench -p hetbo-opt --bench bo_iteration`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use hetbo_gp::Hyper;
use hetbo_opt::{BoConfig, BoTuner, DimSpec, NoiseConfig, Space, Tuner};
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

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("bo_hetero_iteration_2d");
    g.sample_size(20);
    for n in [100usize, 500] {
        let cfg = BoConfig {
            noise: NoiseConfig::Poly { degree: 2 },
            n_init: 1,
            refit: true,
            gp_restarts: 2,
            raw_samples: 512,
            acq_restarts: 6,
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
}

criterion_group!(benches, bench);
criterion_main!(benches);
