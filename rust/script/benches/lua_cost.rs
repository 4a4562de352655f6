//! One MPPI step on the built-in pendulum at M = 1024, T = 100 with the
//! task's cost in Lua (scripts/tasks/pendulum.lua) against the same cost in
//! Rust: the built-in `TaskCost` (fused with the rollout, in SIMD lanes) and
//! a per-state `FnCost`. The Lua cost runs traced (a program evaluated in
//! Rust, what hetbo does) and, with `trace = false`, per state in LuaJIT
//! (what it falls back to). Also the bare batch-cost evaluation of 102 400
//! states, each way.
//!
//! `cargo bench -p hetbo-script --bench lua_cost`
// criterion_main! defines `main` without a doc comment.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use hetbo_mppi::{Builtin, Cost, CostBatch, FnCost, ModelDynamics, Mppi, MppiParams};
use std::path::PathBuf;

fn rust_cost(s: &[f64], _a: &[f64], _t: usize) -> f64 {
    let c = s[0].cos() - 1.0;
    50.0 * c * c + s[1] * s[1] - 4000.0
}

fn bench(c: &mut Criterion) {
    let scripts = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts");
    let host = hetbo_script::Host::new(&scripts).expect("host");
    let lua = host
        .load_task(&scripts.join("tasks/pendulum.lua"))
        .expect("pendulum task");
    // The same file with `trace = false`, loaded from a file so that its
    // batches run on every thread, as a task of an experiment does.
    let src = std::fs::read_to_string(scripts.join("tasks/pendulum.lua")).expect("pendulum source");
    let dir = tempfile::tempdir().expect("temporary directory");
    std::fs::create_dir_all(dir.path().join("tasks")).expect("tasks directory");
    let file = dir.path().join("tasks/pendulum.lua");
    std::fs::write(
        &file,
        src.replace("action_dim = 1,", "action_dim = 1, trace = false,"),
    )
    .expect("per-state pendulum task");
    let per_state = hetbo_script::Host::new(dir.path())
        .expect("host")
        .load_task(&file)
        .expect("pendulum task, per state");
    assert!(matches!(
        lua.cost_path(),
        hetbo_script::CostPath::Traced { .. }
    ));
    assert!(matches!(
        per_state.cost_path(),
        hetbo_script::CostPath::PerState { .. }
    ));
    let rust = FnCost(rust_cost);
    let (m, t) = (1024, 100);
    let params = MppiParams::new(0.7, vec![1.5], t, m).with_bounds(vec![-2.0], vec![2.0]);
    let dynamics = ModelDynamics(Builtin::from_name("pendulum").expect("model"));
    let state = [std::f64::consts::PI, 0.0];

    let mut g = c.benchmark_group("mppi_step_pendulum_m1024_t100");
    g.sample_size(30);
    // The built-in task cost: the fused, four-lane path `hetbo episode` uses.
    let task = hetbo_mppi::builtin_costs::TaskCost::Pendulum;
    let costs: [(&str, &dyn Cost); 4] = [
        ("rust_taskcost", &task),
        ("rust_fncost", &rust),
        ("lua_traced", &lua),
        ("lua_per_state", &per_state),
    ];
    for (name, cost) in costs {
        let mut ctl = Mppi::new(params.validate(1).expect("params"), 7);
        g.bench_function(name, |b| {
            b.iter(|| black_box(ctl.step(&state, &dynamics, cost).expect("step")[0]))
        });
    }
    g.finish();

    // The cost evaluation alone, on a fixed batch.
    let n = m * t;
    let obs: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin() * 3.0).collect();
    let act: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos()).collect();
    let batch = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: t,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; n];
    let mut g = c.benchmark_group("batch_cost_102400_states");
    g.sample_size(30);
    for (name, cost) in costs {
        g.bench_function(name, |b| {
            b.iter(|| cost.running(&batch, black_box(&mut out)).expect("cost"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
