//! What the cost-ratio examples share: loading a task whose cost must have
//! been traced, and the interleaved timing of MPPI steps.

use hetbo_mppi::{Cost, Dynamics, Mppi};
use std::path::PathBuf;
use std::time::Instant;

/// The repository's scripts/ directory.
pub fn scripts() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts")
}

/// Loads `scripts/<rel>` and insists that its cost was traced into a
/// program (else the ratio would measure the per-state path).
pub fn traced_task(rel: &str) -> hetbo_script::Task {
    let dir = scripts();
    let task = hetbo_script::Host::new(&dir)
        .expect("host")
        .load_task(&dir.join(rel))
        .unwrap_or_else(|e| panic!("{rel}: {e}"));
    assert!(
        matches!(task.cost_path(), hetbo_script::CostPath::Traced { .. }),
        "{}",
        task.describe_cost_path()
    );
    task
}

/// Best, median and mean µs per MPPI step of each cost (one controller each),
/// from `state`. Round by round every cost runs `steps` steps in turn, the
/// order rotated each round, so that a machine whose speed drifts from
/// minute to minute slows them all alike; the first round warms up and is
/// not counted.
pub fn interleaved(
    costs: &[(&str, &dyn Cost)],
    ctl: &mut [Mppi],
    state: &[f64],
    dynamics: &dyn Dynamics,
    rounds: usize,
    steps: usize,
) -> Vec<(f64, f64, f64)> {
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); costs.len()];
    for r in 0..rounds + 1 {
        for i in 0..costs.len() {
            let i = (i + r) % costs.len();
            let t0 = Instant::now();
            for _ in 0..steps {
                ctl[i].step(state, dynamics, costs[i].1).expect("step");
            }
            if r > 0 {
                times[i].push(t0.elapsed().as_secs_f64() / steps as f64 * 1e6);
            }
        }
    }
    times
        .iter_mut()
        .map(|t| {
            t.sort_by(f64::total_cmp);
            // The mean counts the rare slow steps too (a traced cost's
            // checked batches, one step in `check_period`).
            let mean = t.iter().sum::<f64>() / t.len() as f64;
            (t[0], t[t.len() / 2], mean)
        })
        .collect()
}

/// Prints each cost's best, median and mean against the first cost's.
pub fn report(costs: &[(&str, &dyn Cost)], stats: &[(f64, f64, f64)]) {
    for ((name, _), (best, med, mean)) in costs.iter().zip(stats) {
        println!(
            "  {name:34} best {best:7.0} µs  median {med:7.0} µs  mean {mean:7.0} µs  ratio to the first: best {:.2}, median {:.2}, mean {:.2}",
            best / stats[0].0,
            med / stats[0].1,
            mean / stats[0].2
        );
    }
}
