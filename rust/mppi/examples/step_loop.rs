//! Runs MPPI steps of a built-in model in a loop, without a benchmark
//! harness, for profilers (`perf record`) and quick timings:
//!
//! `cargo run --release -p hetbo-mppi --example step_loop -- pendulum 1024 100 2000 [threads]`

use hetbo_mppi::*;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: step_loop MODEL M T STEPS [THREADS]";
    let name = args.first().map(String::as_str).unwrap_or("pendulum");
    let num = |i: usize, d: usize| -> usize {
        args.get(i).map_or(d, |s| {
            s.parse().unwrap_or_else(|e| panic!("{usage}: {s:?}: {e}"))
        })
    };
    let (m, t, steps, threads) = (num(1, 1024), num(2, 100), num(3, 1000), num(4, 1));
    let model = Builtin::from_name(name).unwrap_or_else(|e| panic!("{usage}: {e}"));
    let (lo, hi) = model.action_bounds();
    let nu = model.action_dim();
    let x0: Vec<f64> = (0..model.state_dim())
        .map(|d| 0.5 - 0.1 * d as f64)
        .collect();
    let cost = builtin_costs::builtin(name).expect("every built-in model has a cost");
    let dynamics = ModelDynamics(model);
    let p = MppiParams::new(1.0, vec![1.0; nu], t, m).with_bounds(lo, hi);
    let mut ctrl = Mppi::new(p.validate(nu).expect("params"), 0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let start = Instant::now();
    let mut sum = 0.0;
    pool.install(|| {
        for _ in 0..steps {
            sum += ctrl.step(&x0, &dynamics, cost.as_ref()).expect("step")[0];
        }
    });
    let per = start.elapsed().as_secs_f64() / steps as f64;
    println!(
        "{name} M={m} T={t} threads={threads}: {:.1} µs per step (checksum {sum:.6})",
        per * 1e6
    );
}
