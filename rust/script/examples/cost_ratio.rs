//! MPPI steps on the built-in pendulum at (M, T) = (1024, 100) with the
//! task's cost each way, interleaved: round by round every cost runs a few
//! steps in turn, so that a machine whose speed drifts from minute to
//! minute slows them all alike. Prints the best and the median time per
//! step of each and their ratios to the built-in Rust cost.
//!
//! `cargo run --release -p hetbo-script --example cost_ratio [ROUNDS]`

mod common;

use hetbo_mppi::{Builtin, Cost, Dynamics, FnCost, ModelDynamics, Mppi, MppiParams};

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let scripts = common::scripts();
    let traced = common::traced_task("tasks/pendulum.lua");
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
    // The same cost with its weights as task parameters (`p`), traced with
    // them as inputs and set to other values than the defaults: what a
    // run tuning them evaluates.
    let weighted = dir.join("tasks/pendulum_weighted.lua");
    let wsrc = src
        .replace(
            "reward = function(s, a, t)",
            "params = { w_angle = 50, w_vel = 1 },\n  reward = function(s, a, t, p)",
        )
        .replace(
            "-(50 * c * c + s[2] * s[2])",
            "-(p.w_angle * c * c + p.w_vel * s[2] * s[2])",
        );
    assert!(wsrc.contains("p.w_angle"), "tasks/pendulum.lua changed");
    std::fs::write(&weighted, wsrc).expect("weighted task");
    let with_params = hetbo_script::Host::new(&dir)
        .expect("host")
        .load_task(&weighted)
        .expect("weighted pendulum task");
    with_params.set_params(&[60.0, 1.5]).expect("params");
    assert!(
        matches!(
            with_params.cost_path(),
            hetbo_script::CostPath::Traced { .. }
        ),
        "{}",
        with_params.describe_cost_path()
    );
    let fncost = FnCost(|s: &[f64], _a: &[f64], _t: usize| {
        let c = s[0].cos() - 1.0;
        50.0 * c * c + s[1] * s[1] - 4000.0
    });
    let task = hetbo_mppi::builtin_costs::TaskCost::Pendulum;
    let costs: [(&str, &dyn Cost); 5] = [
        ("rust TaskCost (built-in, fused)", &task),
        ("rust FnCost (per-state closure)", &fncost),
        ("lua traced", &traced),
        ("lua traced, weights as params", &with_params),
        ("lua per state (trace = false)", &per_state),
    ];
    let params = MppiParams::new(0.7, vec![1.5], 100, 1024).with_bounds(vec![-2.0], vec![2.0]);
    let dynamics = ModelDynamics(Builtin::from_name("pendulum").expect("model"));
    let mut ctl: Vec<Mppi> = costs
        .iter()
        .map(|_| Mppi::new(params.validate(1).expect("params"), 7))
        .collect();
    let steps = 10;
    let state = [std::f64::consts::PI, 0.0];
    let stats = common::interleaved(&costs, &mut ctl, &state, &dynamics, rounds, steps);
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "pendulum (M, T) = (1024, 100), {} thread(s), {rounds} rounds × {steps} steps",
        rayon::current_num_threads()
    );
    common::report(&costs, &stats);
    check_share(&traced, &params, &dynamics, &state);
}

/// The run-time check's share of the traced steps, measured: every step
/// timed alone for a few check periods, the checked ones (the check count
/// moves) against the median of the others.
fn check_share(
    traced: &hetbo_script::Task,
    params: &MppiParams,
    dynamics: &dyn Dynamics,
    state: &[f64],
) {
    let every = traced.cost_check().every;
    let mut ctl = Mppi::new(params.validate(1).expect("params"), 9);
    let (mut plain, mut checked) = (Vec::new(), Vec::new());
    for _ in 0..6 * every {
        let before = traced.cost_check().checks;
        let t0 = std::time::Instant::now();
        ctl.step(state, dynamics, traced).expect("step");
        let us = t0.elapsed().as_secs_f64() * 1e6;
        if traced.cost_check().checks > before {
            checked.push(us);
        } else {
            plain.push(us);
        }
    }
    plain.sort_by(f64::total_cmp);
    let median = plain[plain.len() / 2];
    let mean = checked.iter().sum::<f64>() / checked.len().max(1) as f64;
    let share = (mean - median) / (every as f64 * median);
    println!(
        "  run-time check: one step in {every} (check_period), {} checked steps of {mean:.0} µs against a median step of {median:.0} µs: {:.2} % of the traced steps",
        checked.len(),
        100.0 * share
    );
}
