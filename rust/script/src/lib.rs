//! # hetbo-script
//!
//! LuaJIT host for hetbo's experiment scripts: tasks (the per-state cost or
//! reward c(s_t, a_t, t) and terminal cost φ(s_T) of paper eq. (1), Table I),
//! search spaces and MPPI settings (Table II), noise feature maps φ(x) of the
//! noise model σ_ν(x) = z·exp(βᵀφ(x)) + ζ (§IV-B), plants and tuners.
//!
//! * [`Host`]: a sandboxed Lua state (no `io`, `os.execute`, `ffi`, `debug`,
//!   `package.loadlib`, bytecode); `require` resolves only under `scripts/`;
//!   memory and loop-iteration limits.
//! * [`load_experiment`] → [`Experiment`]: the validated [`spec::ExperimentSpec`]
//!   plus the [`Task`] and any Lua [`LuaFeatureMap`] (each found by the
//!   handle its method's configuration carries). Tuner tables are read by
//!   serde into [`hetbo_opt::TunerConfig`], whose fields, aliases, defaults
//!   and named configurations are the only ones; this crate adds what serde
//!   cannot know: the `file:line` of each table and key, and "did you mean"
//!   from the configuration's own field names. A task is the
//!   [`hetbo_mppi::Cost`] of eq. (1): its per-state function is traced once
//!   on symbolic values into a [`hetbo_mppi::expr::Program`] that Rust
//!   evaluates on every thread ([`CostPath::Traced`]); a function the trace
//!   cannot follow (a branch on the state, say) is evaluated per state in
//!   one LuaJIT loop per batch instead, and [`Task::describe_cost_path`]
//!   says why.
//! * [`check_script`]: what `hetbo check` runs.
//!
//! See `docs/scripting.md` for the script side.

mod convert;
pub mod error;
mod host;
pub mod spec;
mod task;

pub use error::{Result, ScriptError};
pub use host::{Host, Limits};
pub use task::{
    check_period, cost_switches, take_cost_switches, CostCheck, CostPath, LuaFeatureMap, Task,
    CHECK_EVERY_MAX, CHECK_ROWS, CHECK_SHARE,
};

use mlua::Value;
use spec::{ExperimentSpec, Origin};
use std::path::{Path, PathBuf};

/// A loaded experiment: validated spec, task functions and feature maps.
///
/// Not `Send` (it holds its Lua state): each worker thread loads its own,
/// which takes a few milliseconds.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The validated configuration.
    pub spec: ExperimentSpec,
    task: Task,
    feature_maps: Vec<LuaFeatureMap>,
    host: Host,
}

impl Experiment {
    /// The task: MPPI cost (via [`hetbo_mppi::Cost`]), reward and done.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The Lua feature map of a method whose noise is a Lua function, by
    /// the handle its configuration carries
    /// ([`hetbo_opt::TunerConfig::custom_map`]).
    pub fn feature_map(&self, handle: usize) -> Option<&LuaFeatureMap> {
        self.feature_maps.get(handle)
    }

    /// The host this experiment runs in.
    pub fn host(&self) -> &Host {
        &self.host
    }
}

/// The name of `known` nearest to `name`, if a typo away (at most two
/// edits): the "did you mean" of every unknown-key error, for crates that
/// check options the scripts cannot (a plant kind's).
pub fn nearest_name<'a>(known: &[&'a str], name: &str) -> Option<&'a str> {
    convert::nearest(known, name)
}

/// The `scripts/` directory a script belongs to: the nearest ancestor
/// directory called `scripts`, else the script's own directory.
pub fn scripts_root(path: &Path) -> PathBuf {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    };
    let mut p = abs.parent();
    while let Some(d) = p {
        if d.file_name().is_some_and(|n| n == "scripts") {
            return d.to_path_buf();
        }
        p = d.parent();
    }
    abs.parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

impl Host {
    /// Loads an experiment script (which must `return experiment{…}`).
    pub fn load_experiment(&self, path: &Path) -> Result<Experiment> {
        let v = self.run_file(path)?;
        let fallback = Origin {
            file: path.to_path_buf(),
            line: 0,
        };
        let r = convert::Reader::new(self, fallback.clone())?;
        let mut exp = r.experiment(v, path)?;
        exp.task
            .set_recipe(self.recipe(path, task::Source::Experiment));
        Ok(exp)
    }

    /// Loads a task module file (which must `return task{…}`).
    pub fn load_task(&self, path: &Path) -> Result<Task> {
        let v = self.run_file(path)?;
        let mut t = self.task_from_value(v, path)?;
        t.set_recipe(self.recipe(path, task::Source::TaskModule));
        Ok(t)
    }

    fn recipe(&self, path: &Path, source: task::Source) -> task::Recipe {
        task::Recipe::new(
            self.root().to_path_buf(),
            path.to_path_buf(),
            source,
            self.inner.limits,
        )
    }

    /// Runs task-module source text as if it were the file `name`.
    pub fn load_task_source(&self, src: &str, name: &str) -> Result<Task> {
        let v = self.run_source(src, name)?;
        self.task_from_value(v, Path::new(name))
    }

    /// Runs experiment source text as if it were the file `name`.
    pub fn load_experiment_source(&self, src: &str, name: &str) -> Result<Experiment> {
        let v = self.run_source(src, name)?;
        let fallback = Origin {
            file: PathBuf::from(name),
            line: 0,
        };
        let r = convert::Reader::new(self, fallback)?;
        r.experiment(v, Path::new(name))
    }

    pub(crate) fn task_from_value_pub(&self, v: Value, path: &Path) -> Result<Task> {
        self.task_from_value(v, path)
    }

    pub(crate) fn load_experiment_unreplicated(&self, path: &Path) -> Result<Experiment> {
        let v = self.run_file(path)?;
        let fallback = Origin {
            file: path.to_path_buf(),
            line: 0,
        };
        convert::Reader::new(self, fallback)?.experiment(v, path)
    }

    fn task_from_value(&self, v: Value, path: &Path) -> Result<Task> {
        let fallback = Origin {
            file: path.to_path_buf(),
            line: 0,
        };
        let r = convert::Reader::new(self, fallback.clone())?;
        r.task(v, &fallback).map_err(|e| match e {
            ScriptError::Config {
                location,
                context,
                message,
            } if context == "task" => ScriptError::Config {
                location,
                context: "the script's return value".into(),
                message: format!("{message}; a task module must end with `return task{{…}}`"),
            },
            e => e,
        })
    }
}

/// Loads an experiment with a fresh host rooted at its [`scripts_root`].
pub fn load_experiment(path: &Path) -> Result<Experiment> {
    Host::new(scripts_root(path))?.load_experiment(path)
}

/// What [`check_script`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// `experiment` or `task`.
    pub kind: &'static str,
    /// Experiment or task name.
    pub name: String,
    /// Cost of the sample transition.
    pub sample_cost: f64,
    /// One line per fact worth printing.
    pub summary: Vec<String>,
}

/// A sample state of length `n` for checks: the built-in model's nominal
/// initial state when the plant is one, else small distinct values.
fn sample_state(spec: &ExperimentSpec) -> Vec<f64> {
    use hetbo_mppi::Model;
    if let spec::PlantSpec::Builtin { model, .. } = &spec.plant {
        if let Ok(m) = hetbo_mppi::Builtin::from_name(model) {
            return m.initial_state();
        }
    }
    (0..spec.task.obs_dim)
        .map(|i| 0.1 * (i as f64 + 1.0))
        .collect()
}

/// Validates a script without starting anything: loads it (syntax, types,
/// keys), then evaluates the task's cost, terminal and done on a sample
/// state, a batch cost on two copies of it, and every Lua feature map at the
/// centre of the space. A file under `tasks/` (one returning `task{…}`) is
/// checked as a task.
pub fn check_script(path: &Path) -> Result<CheckReport> {
    let host = Host::new(scripts_root(path))?;
    let v = host.run_file(path)?;
    let fallback = Origin {
        file: path.to_path_buf(),
        line: 0,
    };
    let kind = match &v {
        Value::Table(t) => {
            let meta: mlua::Function = host.prelude().get("meta").map_err(ScriptError::Lua)?;
            let (k, _, _): (Option<String>, Option<String>, Option<u32>) =
                meta.call(t.clone()).map_err(ScriptError::Lua)?;
            k
        }
        _ => None,
    };
    if kind.as_deref() == Some("task") {
        let task = host.task_from_value(v, path)?;
        let s: Vec<f64> = (0..task.spec().obs_dim)
            .map(|i| 0.1 * (i as f64 + 1.0))
            .collect();
        let cost = exercise(&task, &s)?;
        return Ok(CheckReport {
            kind: "task",
            name: task.spec().name.clone(),
            sample_cost: cost,
            summary: vec![
                format!(
                    "task `{}`: obs_dim {}, action_dim {}, cost at s = {:?}: {cost}",
                    task.spec().name,
                    task.spec().obs_dim,
                    task.spec().action_dim,
                    s
                ),
                format!("cost for MPPI: {}", task.describe_cost_path()),
            ],
        });
    }
    let r = convert::Reader::new(&host, fallback)?;
    let exp = r.experiment(v, path)?;
    let s = sample_state(&exp.spec);
    let cost = exercise(exp.task(), &s)?;
    for m in &exp.spec.methods {
        if let Some(f) = m.tuner.custom_map().and_then(|h| exp.feature_map(h)) {
            let mut out = vec![0.0; hetbo_gp::FeatureMap::dim(f)];
            let c: Vec<f64> = exp
                .spec
                .search_space
                .dims
                .iter()
                .map(|d| 0.5 * (d.lo + d.hi))
                .collect();
            hetbo_gp::FeatureMap::eval(f, &c, &mut out).map_err(|e| ScriptError::FeatureMap {
                method: m.name.clone(),
                source: e.into(),
            })?;
        }
    }
    let sp = &exp.spec;
    let dims: Vec<String> = sp
        .search_space
        .dims
        .iter()
        .map(|d| format!("{} ∈ [{}, {}]", d.name, d.lo, d.hi))
        .collect();
    let methods: Vec<&str> = sp.methods.iter().map(|m| m.name.as_str()).collect();
    // Defaults that grow with the dimension, as they will run.
    let d = sp.search_space.dims.len();
    let bo: Vec<String> = sp
        .methods
        .iter()
        .filter_map(|m| {
            let r = m.tuner.bo()?.resolved(d);
            let kernel = serde_json::to_value(r.kernel).ok()?;
            let warp = if r.input_warp.on_for(&sp.risk) {
                "kumaraswamy"
            } else {
                "none"
            };
            Some(format!(
                "{} (design {} points, kernel {}, input warp {warp})",
                m.name,
                r.design_size(d),
                kernel.as_str().unwrap_or("?")
            ))
        })
        .collect();
    let mut summary = Vec::new();
    if !bo.is_empty() {
        summary.push(format!("BO at d = {d}: {}", bo.join(", ")));
    }
    Ok(CheckReport {
        kind: "experiment",
        name: sp.name.clone(),
        sample_cost: cost,
        summary: vec![
            format!(
                "experiment `{}`: task `{}`, T = {}, M = {}",
                sp.name, sp.task.name, sp.mppi.horizon, sp.mppi.rollouts
            ),
            format!("search space: {}", dims.join(", ")),
            format!(
                "methods: {}; {} iterations × {} episodes × {} steps, {} trial(s)",
                methods.join(", "),
                sp.iterations,
                sp.episodes,
                sp.steps,
                sp.trials
            ),
            format!("cost at s = {s:?}, a = 0: {cost}"),
            format!("cost for MPPI: {}", exp.task().describe_cost_path()),
        ]
        .into_iter()
        .chain(summary)
        .collect(),
    })
}

/// Evaluates every task function once on `s` (and a zero action).
fn exercise(task: &Task, s: &[f64]) -> Result<f64> {
    use hetbo_mppi::Cost;
    let sp = task.spec();
    let a = vec![0.0; sp.action_dim];
    let cost = task.cost(s, &a, 0)?;
    task.terminal_cost(s)?;
    task.done(s)?;
    let obs: Vec<f64> = s.iter().chain(s).copied().collect();
    let acts: Vec<f64> = a.iter().chain(&a).copied().collect();
    let batch = hetbo_mppi::CostBatch {
        obs: &obs,
        actions: &acts,
        rollouts: 1,
        horizon: 2,
        obs_dim: sp.obs_dim,
        action_dim: sp.action_dim,
    };
    let mut out = [0.0; 2];
    task.running(&batch, &mut out)
        .map_err(|e| match e.downcast::<ScriptError>() {
            Ok(e) => *e,
            Err(e) => ScriptError::Cost(e.into()),
        })?;
    let mut term = [0.0; 1];
    task.terminal(s, sp.obs_dim, &mut term)
        .map_err(|e| match e.downcast::<ScriptError>() {
            Ok(e) => *e,
            Err(e) => ScriptError::Cost(e.into()),
        })?;
    if (out[0] - cost).abs() > 1e-9 * (1.0 + cost.abs()) {
        return Err(ScriptError::CostMismatch {
            batch: out[0],
            single: cost,
        });
    }
    Ok(cost)
}
