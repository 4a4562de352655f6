//! MPPI step time on the built-in models with their Rust task costs, on all
//! cores (`mppi_step`) and on one thread (`mppi_step_1thread`).
//!
//! `cargo bench -p hetbo-mppi --bench step`
//! (a filter picks cases, e.g. `-- 'pendulum/M1024'`).
// criterion_main! defines `main` without a doc comment.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use hetbo_mppi::builtin_costs;
use hetbo_mppi::*;
use std::time::Instant;

/// A model, its start state and the (M, T) to time.
type Case = (&'static str, Vec<f64>, Vec<(usize, usize)>);

fn cases() -> Vec<Case> {
    vec![
        (
            "pendulum",
            vec![3.0, 0.0],
            vec![(10, 10), (100, 10), (1024, 100)],
        ),
        (
            "cartpole",
            vec![0.0, 0.0, 0.1, 0.0],
            vec![(10, 10), (100, 10), (1024, 100)],
        ),
        ("acrobot", vec![0.1, 0.0, 0.0, 0.0], vec![(1024, 100)]),
        // The skid-steer robot's controller: M = 50, T = 400 (8 s at 50 Hz).
        ("unicycle", vec![1.0, 0.0, 1.5, 0.0, 0.0], vec![(50, 400)]),
    ]
}

fn run(c: &mut Criterion, group: &str, threads: Option<usize>) {
    let pool = threads.map(|n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("thread pool")
    });
    let mut g = c.benchmark_group(group);
    for (name, x0, sizes) in cases() {
        let model = Builtin::from_name(name).expect("model");
        let (lo, hi) = model.action_bounds();
        let nu = model.action_dim();
        let dynamics = ModelDynamics(model);
        let cost = builtin_costs::builtin(name).expect("cost");
        for (m, t) in sizes {
            let p = MppiParams::new(1.0, vec![1.0; nu], t, m).with_bounds(lo.clone(), hi.clone());
            let mut ctrl = Mppi::new(p.validate(nu).expect("params"), 0);
            let id = BenchmarkId::new(name, format!("M{m}_T{t}"));
            g.bench_with_input(id, &(), |b, _| {
                let mut step = || ctrl.step(&x0, &dynamics, cost.as_ref()).expect("step")[0];
                match &pool {
                    // The whole timed loop inside the pool: no hand-over per step.
                    Some(p) => b.iter_custom(|iters| {
                        p.install(|| {
                            let start = Instant::now();
                            for _ in 0..iters {
                                black_box(step());
                            }
                            start.elapsed()
                        })
                    }),
                    None => b.iter(&mut step),
                }
            });
        }
    }
    g.finish();
}

fn bench(c: &mut Criterion) {
    run(c, "mppi_step", None);
    run(c, "mppi_step_1thread", Some(1));
}

criterion_group!(benches, bench);
criterion_main!(benches);
