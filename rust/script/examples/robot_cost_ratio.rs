//! MPPI steps on the built-in unicycle at the robot's (M, T) = (50, 400)
//! with the built-in Rust cost and with `tasks/robot_circle.lua`'s traced
//! Lua cost, alternating: prints the best time per step of each and their
//! ratio. (`cost_ratio` does the same on the pendulum.)
//!
//! `cargo run --release -p hetbo-script --example robot_cost_ratio`

use hetbo_mppi::{Builtin, Cost, ModelDynamics, Mppi, MppiParams};
use std::time::Instant;

fn main() {
    let scripts = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts");
    let host = hetbo_script::Host::new(&scripts).expect("host");
    let traced = host
        .load_task(&scripts.join("tasks/robot_circle.lua"))
        .expect("robot_circle task");
    assert!(
        matches!(traced.cost_path(), hetbo_script::CostPath::Traced { .. }),
        "{}",
        traced.describe_cost_path()
    );
    let task = hetbo_mppi::costs::TaskCost::for_model("unicycle").expect("unicycle cost");
    let costs: [(&str, &dyn Cost); 2] = [("rust TaskCost", &task), ("lua traced", &traced)];
    let params =
        MppiParams::new(0.5, vec![0.5, 1.0], 400, 50).with_bounds(vec![-1.0, -2.0], vec![1.0, 2.0]);
    let dynamics = ModelDynamics(Builtin::from_name("unicycle").expect("model"));
    let state = [1.2, 0.1, 0.3, 0.1, 0.0];
    let mut ctl: Vec<Mppi> = costs
        .iter()
        .map(|_| Mppi::new(params.validate(2).expect("params"), 3))
        .collect();
    let (rounds, steps) = (40, 20);
    let mut best = [f64::MAX; 2];
    for _ in 0..rounds {
        for (i, (_, cost)) in costs.iter().enumerate() {
            let t0 = Instant::now();
            for _ in 0..steps {
                ctl[i].step(&state, &dynamics, *cost).expect("step");
            }
            best[i] = best[i].min(t0.elapsed().as_secs_f64() / steps as f64 * 1e6);
        }
    }
    println!(
        "unicycle (M, T) = (50, 400), {} thread(s), best of {rounds} rounds × {steps} steps",
        rayon::current_num_threads()
    );
    for ((name, _), b) in costs.iter().zip(best) {
        println!("  {name:14} {b:7.1} µs  ratio {:.2}", b / best[0]);
    }
}
