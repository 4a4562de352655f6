//! MPPI steps on the built-in unicycle at the robot's (M, T) = (50, 400)
//! with the built-in Rust cost and with `tasks/robot_circle.lua`'s traced
//! Lua cost, interleaved as in `cost_ratio` (which does the same on the
//! pendulum): prints the best and the median time per step of each and
//! their ratio.
//!
//! `cargo run --release -p hetbo-script --example robot_cost_ratio [ROUNDS]`

mod common;

use hetbo_mppi::{Builtin, Cost, ModelDynamics, Mppi, MppiParams};

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let traced = common::traced_task("tasks/robot_circle.lua");
    let task = hetbo_mppi::builtin_costs::TaskCost::for_model("unicycle").expect("unicycle cost");
    let costs: [(&str, &dyn Cost); 2] = [("rust TaskCost", &task), ("lua traced", &traced)];
    let params =
        MppiParams::new(0.5, vec![0.5, 1.0], 400, 50).with_bounds(vec![-1.0, -2.0], vec![1.0, 2.0]);
    let dynamics = ModelDynamics(Builtin::from_name("unicycle").expect("model"));
    let mut ctl: Vec<Mppi> = costs
        .iter()
        .map(|_| Mppi::new(params.validate(2).expect("params"), 3))
        .collect();
    let steps = 20;
    let state = [1.2, 0.1, 0.3, 0.1, 0.0];
    let stats = common::interleaved(&costs, &mut ctl, &state, &dynamics, rounds, steps);
    println!(
        "unicycle (M, T) = (50, 400), {} thread(s), {rounds} rounds × {steps} steps",
        rayon::current_num_threads()
    );
    common::report(&costs, &stats);
}
