//! MPPI step time on the built-in pendulum and cartpole with Rust costs.
//!
//! `cargo bench -p hetbo-mppi --bench step`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use hetbo_mppi::costs;
use hetbo_mppi::*;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("mppi_step");
    for name in ["pendulum", "cartpole"] {
        let model = Builtin::from_name(name).unwrap();
        let (lo, hi) = model.action_bounds();
        let dynamics = ModelDynamics(model);
        let cost = costs::builtin(name).unwrap();
        let x0 = match name {
            "pendulum" => vec![3.0, 0.0],
            _ => vec![0.0, 0.0, 0.1, 0.0],
        };
        for (m, t) in [(10, 10), (100, 10), (1024, 100)] {
            let p = MppiParams::new(1.0, vec![1.0], t, m).with_bounds(lo.clone(), hi.clone());
            let mut ctrl = Mppi::new(p.validate(1).unwrap(), 0);
            g.bench_with_input(BenchmarkId::new(name, format!("M{m}_T{t}")), &(), |b, _| {
                b.iter(|| ctrl.step(&x0, &dynamics, cost.as_ref()).unwrap()[0])
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
