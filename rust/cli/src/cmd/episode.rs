//! `hetbo episode`: one MPPI episode in-process, with the built-in model as
//! plant and rollout model. Either a built-in model with its Rust Table I
//! cost (a quick way to try λ and σ_ε by hand), or an experiment script's
//! controller (its task's cost: Rust where the model's equals it, else the
//! Lua script). The controller is `hetbo-control`'s, the one the controller
//! FMU runs, so `--actions` gives what the FMU must reproduce; the plant and
//! the episode loop are those of `hetbo run` on a built-in plant.

use anyhow::{anyhow, bail, Context, Result};
use hetbo_control::{BuiltinTask, Controller, ControllerSpec};
use hetbo_mppi::Model;
use hetbo_runner::episode::{EpisodeTask, Trace};
use hetbo_runner::output::{num, nums};
use hetbo_runner::plants::local::LocalPlant;
use hetbo_runner::EpisodeError;
use hetbo_script::spec::{InitSpec, PlantSpec};
use std::path::{Path, PathBuf};

/// Flags of `hetbo episode`.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in model (pendulum, cartpole, acrobot, unicycle), or an
    /// experiment script (`*.lua`) with a built-in rollout model.
    pub model: String,
    /// Temperature λ [default: the experiment's, or 1.0].
    #[arg(long)]
    pub lambda: Option<f64>,
    /// Control noise σ_ε (one value for every action dimension, or one per
    /// dimension separated by commas) [default: the experiment's, or 1.0].
    #[arg(long, value_delimiter = ',')]
    pub sigma: Option<Vec<f64>>,
    /// Horizon T [default: the experiment's, or 40].
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Rollouts M [default: the experiment's, or 256].
    #[arg(long)]
    pub rollouts: Option<usize>,
    /// Control steps n_e [default: the experiment's `steps`, or 200].
    #[arg(long)]
    pub steps: Option<usize>,
    /// The episode's seed: of the controller's noise, the initial state and
    /// the process noise [default: the experiment's `seed`, or 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// The initial state: `random` (the nominal state plus the Gymnasium
    /// environment's uniform spread, drawn from the seed) or `nominal`
    /// [default: the experiment's plant `init`, or nominal].
    #[arg(long, value_parser = ["random", "nominal"])]
    pub init: Option<String>,
    /// Same as `--init random`.
    #[arg(long, conflicts_with = "init")]
    pub random_init: bool,
    /// With an experiment: `auto` (the model's Rust cost if it equals the
    /// task's up to a constant, else the Lua script), `builtin` or `script`.
    #[arg(long, default_value = "auto")]
    pub cost: String,
    /// Write the actions, states and step times as JSON to this file.
    #[arg(long)]
    pub actions: Option<PathBuf>,
    /// With an experiment: a task parameter, `NAME=VALUE` (the task's `p.NAME`;
    /// repeat for several) [default: the task's defaults]
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
    pub params: Vec<(String, f64)>,
}

/// Parses `--param NAME=VALUE`.
pub fn parse_param(s: &str) -> std::result::Result<(String, f64), String> {
    let (name, v) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected NAME=VALUE, e.g. w_angle=3"))?;
    let x: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: {v:?} is not a number"))?;
    if !x.is_finite() {
        return Err(format!("`{s}`: the value must be finite"));
    }
    Ok((name.trim().to_string(), x))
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
    let exp = if a.model.ends_with(".lua") {
        Some(hetbo_script::load_experiment(Path::new(&a.model))?)
    } else {
        None
    };
    let seed = a
        .seed
        .unwrap_or_else(|| exp.as_ref().map_or(0, |e| e.spec.seed));
    let steps = a
        .steps
        .unwrap_or_else(|| exp.as_ref().map_or(200, |e| e.spec.steps));
    let (spec, root, why) = match &exp {
        Some(exp) => {
            let (root, rel) = relative_to_root(Path::new(&a.model))?;
            let (mut spec, why) = ControllerSpec::from_experiment(
                exp,
                &rel,
                None,
                &a.params,
                seed,
                cost_choice(&a.cost)?,
            )?;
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
        }
        None => {
            if !a.params.is_empty() {
                bail!("--param needs an experiment script whose task declares parameters; `{}` is a built-in model", a.model);
            }
            let spec = ControllerSpec::builtin(
                &a.model,
                a.lambda.unwrap_or(1.0),
                a.sigma.clone().unwrap_or_else(|| vec![1.0]),
                a.horizon.unwrap_or(40),
                a.rollouts.unwrap_or(256),
                seed,
            )?;
            (spec, None, "the model's Rust cost".to_string())
        }
    };
    let mut ctrl = Controller::new(&spec, root.as_deref()).context("bad controller")?;
    let model = *ctrl.model();
    let random = match (a.init.as_deref(), a.random_init) {
        (Some("random"), _) | (None, true) => Some(true),
        (Some(_), _) => Some(false),
        (None, false) => None,
    };
    // The plant: the run's built-in plant (its noise, its initial state,
    // the experiment's simulator seed), else the rollout model itself.
    let (noise, randomise, sim_seed, plant_note) = match exp.as_ref().map(|e| &e.spec.plant) {
        Some(PlantSpec::Builtin { noise, init, .. }) => {
            if let InitSpec::State(_) = init {
                bail!("plant = builtin(…, {{ init = {{…}} }}): a fixed initial state is not served by the built-in simulator; use init = \"random\" or \"nominal\"");
            }
            let e = exp.as_ref().map_or(0, |e| e.spec.seed);
            (*noise, random.unwrap_or(*init == InitSpec::Random), e, String::new())
        }
        Some(_) => (
            0.0,
            random.unwrap_or(false),
            0,
            format!(" (the experiment's plant is not built in: the rollout model `{}` is the plant here; `hetbo evaluate` runs episodes on the experiment's own plant)", model.name()),
        ),
        None => (0.0, random.unwrap_or(false), 0, String::new()),
    };
    let (mut plant, _) = LocalPlant::new(model.name(), noise, randomise, sim_seed, 0)?;
    // The reward: the task's (the experiment's script), or the shipped
    // task's of a built-in model (its Rust cost and Table I's constant).
    let builtin;
    let (label, task): (String, &dyn EpisodeTask) = match &exp {
        Some(e) => (
            crate::cmd::run::return_label(&e.spec.task.name, steps, e.spec.task.has_score),
            e,
        ),
        None => {
            let b = BuiltinTask::of(model.name())
                .with_context(|| format!("model `{}` has no shipped task", model.name()))?;
            builtin = b;
            (
                format!(
                    "{} — scripts/tasks/{}.lua's reward, here the Rust cost of `{}` negated{}",
                    crate::cmd::run::return_label(b.task, steps, false),
                    b.task,
                    model.name(),
                    if b.constant != 0.0 {
                        format!(" plus {} per step", b.constant)
                    } else {
                        String::new()
                    }
                ),
                &builtin,
            )
        }
    };
    let mut tr = Trace::default();
    let ep = hetbo_runner::episode::run(&mut ctrl, &mut plant, task, seed, steps, Some(&mut tr))
        .map_err(|e| match e {
            EpisodeError::Lost(m) | EpisodeError::Fatal(m) => anyhow!(m),
        })?;
    let init = tr.init.clone();
    let ret = ep.ret;
    if let Some(p) = &a.actions {
        let doc = serde_json::json!({
            "controller": serde_json::from_str::<serde_json::Value>(&spec.to_json())?,
            "init": init,
            "actions": tr.actions,
            "states": tr.states,
            "rewards": tr.rewards,
            "return": ret,
            "step_time_s": tr.step_s,
        });
        hetbo_report::files::write_atomic(p, serde_json::to_string(&doc)?.as_bytes())?;
    }
    let mut times = tr.step_s.clone();
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    out!("model        {}{plant_note}", model.name());
    out!("cost         {why}");
    out!(
        "controller   λ = {}, σ_ε = {}, T = {}, M = {}, seed {seed}",
        num(spec.lambda),
        nums(&spec.sigma),
        spec.horizon,
        spec.rollouts
    );
    out!("return       {}   over {} steps", num(ret), ep.steps);
    out!("             ({label})");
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
        .map(|(n, x)| format!("{n}={}", num(*x)))
        .collect();
    out!("final state  {}", fin.join(" "));
    Ok(())
}
