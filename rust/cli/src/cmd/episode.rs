//! `hetbo episode`: one MPPI episode in-process, with the built-in model as
//! plant and rollout model. Either a built-in model with its Rust Table I
//! cost (a quick way to try λ and σ_ε by hand), or an experiment script's
//! controller (its task's cost: Rust where the model's equals it, else the
//! Lua script). The controller is `hetbo-control`'s, the one the controller
//! FMU runs, so `--actions` gives what the FMU must reproduce.

use anyhow::{bail, Context, Result};
use hetbo_control::{episode, Controller, ControllerSpec};
use hetbo_mppi::{costs, Model};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

/// Flags of `hetbo episode`.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in model (pendulum, cartpole, acrobot, unicycle), or an
    /// experiment script (`*.lua`) with a built-in rollout model.
    pub model: String,
    /// Temperature λ [default: 1.0, or the experiment's].
    #[arg(long)]
    pub lambda: Option<f64>,
    /// Control noise σ_ε (one value for every action dimension, or one per
    /// dimension separated by commas) [default: 1.0, or the experiment's].
    #[arg(long, value_delimiter = ',')]
    pub sigma: Option<Vec<f64>>,
    /// Horizon T [default: 40, or the experiment's].
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Rollouts M [default: 256, or the experiment's].
    #[arg(long)]
    pub rollouts: Option<usize>,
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
    /// With an experiment: `auto` (the model's Rust cost if it equals the
    /// task's up to a constant, else the Lua script), `builtin` or `script`.
    #[arg(long, default_value = "auto")]
    pub cost: String,
    /// Write the actions, states and step times as JSON to this file.
    #[arg(long)]
    pub actions: Option<PathBuf>,
}

/// Parses `--cost`.
pub fn cost_choice(s: &str) -> Result<hetbo_control::CostChoice> {
    Ok(match s {
        "auto" => hetbo_control::CostChoice::Auto,
        "builtin" => hetbo_control::CostChoice::Builtin,
        "script" => hetbo_control::CostChoice::Script,
        other => bail!("--cost {other}: expected auto, builtin or script"),
    })
}

/// The experiment's path relative to its scripts root, `/`-separated.
pub fn relative_to_root(path: &Path) -> Result<(PathBuf, String)> {
    let root = hetbo_script::scripts_root(path);
    let abs = std::fs::canonicalize(path).with_context(|| format!("{}", path.display()))?;
    let root = std::fs::canonicalize(&root).with_context(|| format!("{}", root.display()))?;
    let rel = abs
        .strip_prefix(&root)
        .with_context(|| format!("{} is not under {}", abs.display(), root.display()))?;
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    Ok((root, parts.join("/")))
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let (spec, root, why) = if a.model.ends_with(".lua") {
        let path = Path::new(&a.model);
        let exp = hetbo_script::load_experiment(path)?;
        let (root, rel) = relative_to_root(path)?;
        let (mut spec, why) =
            ControllerSpec::from_experiment(&exp, &rel, None, a.seed, cost_choice(&a.cost)?)?;
        if let Some(l) = a.lambda {
            spec.lambda = l;
        }
        if let Some(s) = &a.sigma {
            spec.sigma = if s.len() == 1 {
                vec![s[0]; spec.sigma.len()]
            } else {
                s.clone()
            };
        }
        spec.horizon = a.horizon.unwrap_or(spec.horizon);
        spec.rollouts = a.rollouts.unwrap_or(spec.rollouts);
        (spec, Some(root), why)
    } else {
        let spec = ControllerSpec::builtin(
            &a.model,
            a.lambda.unwrap_or(1.0),
            a.sigma.clone().unwrap_or_else(|| vec![1.0]),
            a.horizon.unwrap_or(40),
            a.rollouts.unwrap_or(256),
            a.seed,
        )?;
        (spec, None, "the model's Rust cost".to_string())
    };
    let mut ctrl = Controller::new(&spec, root.as_deref()).context("bad controller")?;
    let model = *ctrl.model();
    // The return is summed with the model's Rust cost, whatever MPPI's cost.
    let step_cost = costs::for_model(model.name()).context("model has no built-in cost")?;
    let mut init = model.initial_state();
    if a.random_init {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ 0x5eed);
        for (x, w) in init.iter_mut().zip(model.init_spread()) {
            if w > 0.0 {
                *x += rng.random_range(-w..=w);
            }
        }
    }
    let tr = episode(&mut ctrl, &model, &init, a.steps)?;
    let ret: f64 = tr
        .states
        .iter()
        .zip(&tr.actions)
        .map(|(s, u)| -step_cost(s, u))
        .sum();
    if let Some(p) = &a.actions {
        let doc = serde_json::json!({
            "controller": serde_json::from_str::<serde_json::Value>(&spec.to_json())?,
            "init": init,
            "actions": tr.actions,
            "states": tr.states,
            "step_time_s": tr.step_s,
        });
        let tmp = p.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string(&doc)?)
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, p).with_context(|| format!("cannot write {}", p.display()))?;
    }
    let mut times = tr.step_s.clone();
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    out!("model        {}", model.name());
    out!("cost         {why}");
    out!(
        "return       {ret:.4}   (sum over {} steps of −cost, Table I reward without its constant)",
        a.steps
    );
    out!(
        "step time    mean {:.1} µs, median {:.1} µs (M = {}, T = {})",
        mean * 1e6,
        median * 1e6,
        spec.rollouts,
        spec.horizon
    );
    let names = model.state_names();
    let last = tr.states.last().unwrap_or(&init);
    let fin: Vec<String> = names
        .iter()
        .zip(last)
        .map(|(n, x)| format!("{n}={x:.4}"))
        .collect();
    out!("final state  {}", fin.join(" "));
    Ok(())
}
