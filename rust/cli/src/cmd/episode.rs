//! `hetbo episode`: one MPPI episode on a built-in model, in-process, with
//! the model's Rust-native Table I cost. A quick way to try λ and σ_ε by hand.

use anyhow::{Context, Result};
use hetbo_mppi::{costs, Builtin, Model, ModelDynamics, Mppi, MppiParams};
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Flags of `hetbo episode`.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in model: pendulum, cartpole, acrobot or unicycle.
    pub model: String,
    /// Temperature λ.
    #[arg(long, default_value_t = 1.0)]
    pub lambda: f64,
    /// Control noise σ_ε (one value for every action dimension, or one per
    /// dimension separated by commas).
    #[arg(long, default_value = "1.0", value_delimiter = ',')]
    pub sigma: Vec<f64>,
    /// Horizon T.
    #[arg(long, default_value_t = 40)]
    pub horizon: usize,
    /// Rollouts M.
    #[arg(long, default_value_t = 256)]
    pub rollouts: usize,
    /// Control steps n_e.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Seed of the controller's noise and of the initial state.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Draw the initial state at random (as the Gymnasium environment does)
    /// instead of starting from the nominal state.
    #[arg(long)]
    pub random_init: bool,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let model = Builtin::from_name(&a.model)?;
    // MPPI gets the inlined batch cost; the return is summed with the same function.
    let cost = costs::builtin(model.name()).context("model has no built-in cost")?;
    let step_cost = costs::for_model(model.name()).context("model has no built-in cost")?;
    let (lo, hi) = model.action_bounds();
    let params =
        MppiParams::new(a.lambda, a.sigma.clone(), a.horizon, a.rollouts).with_bounds(lo, hi);
    let params = params
        .validate(model.action_dim())
        .context("bad MPPI parameters")?;
    let mut ctrl = Mppi::new(params, a.seed);
    let mut state = model.initial_state();
    if a.random_init {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ 0x5eed);
        for (x, w) in state.iter_mut().zip(model.init_spread()) {
            if w > 0.0 {
                *x += rng.random_range(-w..=w);
            }
        }
    }
    let dynamics = ModelDynamics(model);
    let mut next = vec![0.0; state.len()];
    let mut ret = 0.0;
    let mut times = Vec::with_capacity(a.steps);
    for _ in 0..a.steps {
        let t0 = Instant::now();
        let act = ctrl.step(&state, &dynamics, cost.as_ref())?.to_vec();
        times.push(t0.elapsed().as_secs_f64());
        model.step(&state, &act, &mut next);
        state.clone_from(&next);
        ret -= step_cost(&state, &act);
    }
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    out!("model        {}", model.name());
    out!(
        "return       {ret:.4}   (sum over {} steps of −cost, Table I reward without its constant)",
        a.steps
    );
    out!(
        "step time    mean {:.1} µs, median {:.1} µs (M = {}, T = {})",
        mean * 1e6,
        median * 1e6,
        a.rollouts,
        a.horizon
    );
    let names = model.state_names();
    let fin: Vec<String> = names
        .iter()
        .zip(&state)
        .map(|(n, x)| format!("{n}={x:.4}"))
        .collect();
    out!("final state  {}", fin.join(" "));
    Ok(())
}
