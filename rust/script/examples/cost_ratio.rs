//! MPPI steps on the built-in pendulum at (M, T) = (1024, 100) with the
//! task's cost each way, interleaved: round by round every cost runs a few
//! steps in turn, so that a machine whose speed drifts from minute to
//! minute slows them all alike. Prints the best and the median time per
//! step of each and their ratios to the built-in Rust cost.
//!
//! `cargo run --release -p hetbo-script --example cost_ratio [ROUNDS]`

use hetbo_mppi::{Builtin, Cost, FnCost, ModelDynamics, Mppi, MppiParams};
use std::time::Instant;

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let scripts = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts");
    let host = hetbo_script::Host::new(&scripts).expect("host");
    let traced = host
        .load_task(&scripts.join("tasks/pendulum.lua"))
        .expect("pendulum task");
    assert!(
        matches!(traced.cost_path(), hetbo_script::CostPath::Traced { .. }),
        "{}",
        traced.describe_cost_path()
    );
    // The same file with `trace = false`, from a file so that its batches
    // run on every thread.
    let src = std::fs::read_to_string(scripts.join("tasks/pendulum.lua")).expect("source");
    let dir = std::env::temp_dir().join(format!("hetbo-cost-ratio-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("tasks")).expect("temporary directory");
    let file = dir.join("tasks/pendulum.lua");
    std::fs::write(
        &file,
        src.replace("action_dim = 1,", "action_dim = 1, trace = false,"),
    )
    .expect("per-state task");
    let per_state = hetbo_script::Host::new(&dir)
        .expect("host")
        .load_task(&file)
        .expect("per-state pendulum task");
    let fncost = FnCost(|s: &[f64], _a: &[f64], _t: usize| {
        let c = s[0].cos() - 1.0;
        50.0 * c * c + s[1] * s[1] - 4000.0
    });
    let task = hetbo_mppi::costs::TaskCost::Pendulum;
    let costs: [(&str, &dyn Cost); 4] = [
        ("rust TaskCost (built-in, fused)", &task),
        ("rust FnCost (per-state closure)", &fncost),
        ("lua traced", &traced),
        ("lua per state (trace = false)", &per_state),
    ];
    let params = MppiParams::new(0.7, vec![1.5], 100, 1024).with_bounds(vec![-2.0], vec![2.0]);
    let dynamics = ModelDynamics(Builtin::from_name("pendulum").expect("model"));
    let state = [std::f64::consts::PI, 0.0];
    let mut ctl: Vec<Mppi> = costs
        .iter()
        .map(|_| Mppi::new(params.validate(1).expect("params"), 7))
        .collect();
    let steps = 10;
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); costs.len()];
    for r in 0..rounds + 1 {
        for i in 0..costs.len() {
            let i = (i + r) % costs.len();
            let t0 = Instant::now();
            for _ in 0..steps {
                ctl[i].step(&state, &dynamics, costs[i].1).expect("step");
            }
            if r > 0 {
                times[i].push(t0.elapsed().as_secs_f64() / steps as f64 * 1e6);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let stats: Vec<(f64, f64)> = times
        .iter_mut()
        .map(|t| {
            t.sort_by(f64::total_cmp);
            (t[0], t[t.len() / 2])
        })
        .collect();
    println!(
        "pendulum (M, T) = (1024, 100), {} thread(s), {rounds} rounds × {steps} steps",
        rayon::current_num_threads()
    );
    for ((name, _), (best, med)) in costs.iter().zip(&stats) {
        println!(
            "  {name:34} best {best:7.0} µs  median {med:7.0} µs  ratio to built-in: best {:.2}, median {:.2}",
            best / stats[0].0,
            med / stats[0].1
        );
    }
}
