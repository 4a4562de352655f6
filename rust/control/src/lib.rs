//! # hetbo-control
//!
//! The MPPI controller of paper §III-B at a point x of an experiment's
//! search space: the one place hetbo builds it. A [`Controller`] is MPPI
//! with validated parameters (λ, σ_ε per action dimension, T, M, tail,
//! bounds, seed), a rollout model ([`RolloutModel`]: a built-in model, a
//! simulator's rollout service over Zenoh, a robot's kinematic model) and
//! the task's cost (the Rust built-in cost of a model,
//! [`hetbo_mppi::builtin_costs::builtin`], or the task's Lua script, run by
//! `hetbo-script` in its sandbox and batched LuaJIT path).
//!
//! [`Controller::at`] builds it from an experiment and a point x (what every
//! episode of `hetbo run` and `hetbo evaluate` steps); [`Controller::new`]
//! builds it from a [`ControllerSpec`], plain data (JSON in an FMU's
//! resources), on a built-in model: what `hetbo episode` and the controller
//! FMU (`hetbo export-fmu`, rust/fmu) step, so for one spec and seed their
//! actions are the same bits. [`ControllerState`] is what determines every
//! later action (seed, step count, nominal sequence), so a co-simulation
//! master can roll the controller back. λ, σ_ε and a script cost's task
//! parameters ([`Controller::set_task_params`], through the cost's
//! [`Cost::set_params`] hook, so the traced program is not traced again)
//! may change between steps: the FMU's tunable parameters.

use hetbo_mppi::{
    builtin_costs as costs, Builtin, Cost, Dynamics, Model, ModelDynamics, Mppi, MppiError,
    MppiParams, Tail,
};
use hetbo_script::spec::ExperimentSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything that can go wrong building or stepping a controller.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// MPPI refused a parameter or a step.
    #[error("{0}")]
    Mppi(#[from] MppiError),
    /// The task script failed (syntax, runtime error with its file:line, limits).
    #[error("{0}")]
    Script(#[from] hetbo_script::ScriptError),
    /// The experiment cannot be run as a controller of this kind.
    #[error("{0}")]
    Unsupported(String),
    /// A file the controller needs is missing or unreadable.
    #[error("{}: {reason}", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
        /// Why it could not be used.
        reason: String,
    },
    /// A saved controller state that does not fit this controller.
    #[error("controller state rejected: {0}")]
    BadState(#[source] MppiError),
    /// MPPI refused the parameters of a search-space point.
    #[error("MPPI at x = {x:?}: {source}")]
    At {
        /// The point.
        x: Vec<f64>,
        /// What MPPI refused.
        #[source]
        source: MppiError,
    },
    /// A rollout failed because the rollout model's simulator stopped
    /// answering or its link broke ([`RolloutModel::link_lost`]): another
    /// simulator can run the same episode.
    #[error("{0}")]
    ModelLost(#[source] MppiError),
}

/// Result alias of this crate.
pub type Result<T, E = ControlError> = std::result::Result<T, E>;

/// Where the cost comes from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostSource {
    /// The Rust built-in cost of the rollout model (`hetbo_mppi::builtin_costs`).
    Builtin,
    /// The task of a Lua experiment script, at this path relative to the
    /// scripts root (`experiments/pendulum.lua`).
    Script {
        /// The experiment, `/`-separated, relative to the scripts root.
        experiment: String,
    },
}

/// Which cost to use when building a spec from an experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CostChoice {
    /// The Rust built-in cost when the model has one that equals the task's
    /// cost up to a constant (checked on sample states), else the script.
    #[default]
    Auto,
    /// The Rust built-in cost (an error if the model has none).
    Builtin,
    /// The task's Lua script.
    Script,
}

/// A controller as plain data: what an FMU carries in `resources/`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Name for messages (the experiment's, or the model's).
    pub name: String,
    /// The built-in rollout model.
    pub model: String,
    /// Observation names (the controller's inputs), one per state entry.
    pub obs_names: Vec<String>,
    /// Action names (the controller's outputs).
    pub action_names: Vec<String>,
    /// Temperature λ.
    pub lambda: f64,
    /// σ_ε per action dimension.
    pub sigma: Vec<f64>,
    /// Horizon T.
    pub horizon: usize,
    /// Rollouts M.
    pub rollouts: usize,
    /// What is appended after the shift.
    pub tail: Tail,
    /// Lower action bounds.
    pub action_lo: Vec<f64>,
    /// Upper action bounds.
    pub action_hi: Vec<f64>,
    /// Seed of the controller's noise.
    pub seed: u64,
    /// The cost.
    pub cost: CostSource,
    /// The task's parameters (`p` of a script cost), by name: every one
    /// the task declares, at the point exported. Empty for a task without
    /// parameters (and in specs written before they existed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_params: Vec<(String, f64)>,
}

/// MPPI's parameters at search-space point `x` of an experiment (`None`:
/// its fixed `mppi{…}` settings), unvalidated: the experiment's MPPI
/// settings with the search dimensions that are MPPI's (λ, σ_ε, …) set from
/// `x`, and the task's action bounds.
pub fn params_at(sp: &ExperimentSpec, x: Option<&[f64]>) -> MppiParams {
    match x {
        Some(x) => sp.mppi.params_at(&sp.search_space, x, &sp.task),
        None => {
            let mut p = MppiParams::new(
                sp.mppi.lambda,
                sp.mppi.sigma.clone(),
                sp.mppi.horizon,
                sp.mppi.rollouts,
            )
            .with_bounds(sp.task.action_lo.clone(), sp.task.action_hi.clone());
            p.tail = sp.mppi.tail;
            p
        }
    }
}

fn model_of(name: &str) -> Result<Builtin> {
    Ok(Builtin::from_name(name)?)
}

impl ControllerSpec {
    /// A controller of a built-in model with its Rust cost (`hetbo episode`).
    pub fn builtin(
        model: &str,
        lambda: f64,
        sigma: Vec<f64>,
        horizon: usize,
        rollouts: usize,
        seed: u64,
    ) -> Result<Self> {
        let m = model_of(model)?;
        if costs::builtin(m.name()).is_none() {
            return Err(ControlError::Unsupported(format!(
                "model `{model}` has no built-in cost"
            )));
        }
        let (lo, hi) = m.action_bounds();
        let nu = m.action_dim();
        let sigma = if sigma.len() == 1 {
            vec![sigma[0]; nu]
        } else {
            sigma
        };
        Ok(Self {
            name: m.name().to_string(),
            model: m.name().to_string(),
            obs_names: m.state_names().iter().map(|s| s.to_string()).collect(),
            action_names: m.action_names().iter().map(|s| s.to_string()).collect(),
            lambda,
            sigma,
            horizon,
            rollouts,
            tail: Tail::Zero,
            action_lo: lo,
            action_hi: hi,
            seed,
            cost: CostSource::Builtin,
            task_params: Vec::new(),
        })
    }

    /// The controller of a loaded experiment at its search-space point `x`
    /// (`None`: the experiment's fixed `mppi{…}` settings), with the task
    /// parameters `x` tunes, then those `params` names set (`hetbo episode
    /// --param`). `experiment` is the script's path relative to the scripts
    /// root. The experiment's task takes those parameters too, so that the
    /// return summed with it is the one at that point. Returns the spec and
    /// a sentence saying which cost was chosen and why.
    pub fn from_experiment(
        exp: &hetbo_script::Experiment,
        experiment: &str,
        x: Option<&[f64]>,
        params: &[(String, f64)],
        seed: u64,
        choice: CostChoice,
    ) -> Result<(Self, String)> {
        let sp = &exp.spec;
        let hetbo_script::spec::ModelSpec::Builtin(model) = &sp.model else {
            return Err(ControlError::Unsupported(format!(
                "experiment `{}`: the controller needs a built-in rollout model (model = \"pendulum\", …), this one rolls out on a simulator",
                sp.name
            )));
        };
        let m = model_of(model)?;
        if sp.task.obs_dim != m.state_dim() || sp.task.action_dim != m.action_dim() {
            return Err(ControlError::Unsupported(format!(
                "task `{}` has obs_dim {} and action_dim {}, the built-in model `{model}` has {} and {}",
                sp.task.name,
                sp.task.obs_dim,
                sp.task.action_dim,
                m.state_dim(),
                m.action_dim()
            )));
        }
        // The task's parameters at x, then as named; the task takes them
        // before the costs are compared, so `auto` compares them at these.
        let at = match x {
            Some(x) => hetbo_script::spec::task_params_at(&sp.task, &sp.search_space, x),
            None => sp.task.params.iter().map(|(_, v)| *v).collect(),
        };
        let values = sp.task.with_named(at, params).map_err(|name| {
            let names: Vec<&str> = sp.task.params.iter().map(|(n, _)| n.as_str()).collect();
            ControlError::Unsupported(format!(
                "task `{}` has no parameter `{name}`; its params are {}",
                sp.task.name,
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ))
        })?;
        if !values.is_empty() {
            exp.task().set_params(&values)?;
        }
        let task_params: Vec<(String, f64)> = sp
            .task
            .params
            .iter()
            .zip(&values)
            .map(|((n, _), v)| (n.clone(), *v))
            .collect();
        let p = params_at(sp, x);
        let v = p.validate(sp.task.action_dim)?;
        let (cost, why) = choose_cost(exp.task(), &m, choice)?;
        let moved: Vec<String> = sp
            .task
            .params
            .iter()
            .zip(&values)
            .filter(|((_, d), v)| d.to_bits() != v.to_bits())
            .map(|((n, _), v)| format!("{n} = {v}"))
            .collect();
        if cost == CostSource::Builtin && choice == CostChoice::Builtin && !moved.is_empty() {
            return Err(ControlError::Unsupported(format!(
                "--cost builtin: the Rust cost of `{model}` has no task parameters, and this point sets {}",
                moved.join(", ")
            )));
        }
        let (cost, why) = match cost {
            CostSource::Builtin => (CostSource::Builtin, why),
            CostSource::Script { .. } => (
                CostSource::Script {
                    experiment: experiment.to_string(),
                },
                format!("{why}; {}", exp.task().describe_cost_path()),
            ),
        };
        let obs_names = if sp.task.obs_names.len() == sp.task.obs_dim {
            sp.task.obs_names.clone()
        } else {
            m.state_names().iter().map(|s| s.to_string()).collect()
        };
        Ok((
            Self {
                name: sp.name.clone(),
                model: m.name().to_string(),
                obs_names,
                action_names: m.action_names().iter().map(|s| s.to_string()).collect(),
                lambda: v.lambda(),
                sigma: v.sigma().to_vec(),
                horizon: v.horizon(),
                rollouts: v.rollouts(),
                tail: sp.mppi.tail,
                action_lo: p.action_lo.clone().unwrap_or_default(),
                action_hi: p.action_hi.clone().unwrap_or_default(),
                seed,
                cost,
                task_params,
            },
            why,
        ))
    }

    /// The MPPI parameters of this spec, unvalidated.
    pub fn params(&self) -> MppiParams {
        let mut p = MppiParams::new(self.lambda, self.sigma.clone(), self.horizon, self.rollouts)
            .with_bounds(self.action_lo.clone(), self.action_hi.clone());
        p.tail = self.tail;
        p
    }

    /// Bytes a controller of this spec needs: MPPI's buffers
    /// ([`hetbo_mppi::memory_needed`]) plus, for a script cost, the Lua
    /// host's memory limit.
    pub fn memory_needed(&self) -> u64 {
        let mppi = hetbo_mppi::memory_needed(
            self.horizon,
            self.rollouts,
            self.action_names.len(),
            self.obs_names.len(),
        );
        mppi.saturating_add(self.host_bytes())
    }

    fn host_bytes(&self) -> u64 {
        match self.cost {
            CostSource::Builtin => 0,
            CostSource::Script { .. } => hetbo_script::Limits::default().memory_bytes as u64,
        }
    }

    /// Refuses a spec whose [`ControllerSpec::memory_needed`] passes
    /// [`hetbo_mppi::MEMORY_CAP`] (the message names T, M and the bytes);
    /// [`Controller::new`] asks this before it allocates anything.
    pub fn check_memory(&self) -> Result<u64> {
        Ok(hetbo_mppi::check_memory(
            self.horizon,
            self.rollouts,
            self.action_names.len(),
            self.obs_names.len(),
            self.host_bytes(),
        )?)
    }

    /// The spec as JSON (floats round-trip exactly).
    pub fn to_json(&self) -> String {
        // A struct of plain fields always serialises.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses [`ControllerSpec::to_json`]'s output.
    pub fn from_json(text: &str) -> Result<Self> {
        serde_json::from_str(text)
            .map_err(|e| ControlError::Unsupported(format!("controller spec: {e}")))
    }
}

/// Decides between the model's Rust cost and the task's script. The Rust
/// cost stands in for the script only if it equals the script's cost up to
/// one constant (which does not change MPPI's weights) on sample states.
pub fn choose_cost(
    task: &hetbo_script::Task,
    model: &Builtin,
    choice: CostChoice,
) -> Result<(CostSource, String)> {
    let script = CostSource::Script {
        experiment: String::new(),
    };
    if choice == CostChoice::Script {
        return Ok((script, "the task's Lua cost (asked for)".into()));
    }
    let Some(rust) = costs::for_model(model.name()) else {
        return match choice {
            CostChoice::Builtin => Err(ControlError::Unsupported(format!(
                "model `{}` has no built-in Rust cost",
                model.name()
            ))),
            _ => Ok((
                script,
                format!(
                    "the task's Lua cost (model `{}` has no Rust cost)",
                    model.name()
                ),
            )),
        };
    };
    if choice == CostChoice::Builtin {
        return Ok((
            CostSource::Builtin,
            format!("the Rust cost of `{}` (asked for)", model.name()),
        ));
    }
    match agreement(task, model, rust)? {
        None => Ok((
            CostSource::Builtin,
            format!(
                "the Rust cost of `{}`: it equals task `{}`'s cost up to a constant on 256 sample states",
                model.name(),
                task.spec().name
            ),
        )),
        Some(at) => Ok((
            script,
            format!(
                "the task's Lua cost: the Rust cost of `{}` differs from it by more than a constant ({at})",
                model.name()
            ),
        )),
    }
}

/// `None` if script cost − Rust cost is one constant on sample states,
/// else where it is not. Terminal costs count: the Rust costs have none.
fn agreement(
    task: &hetbo_script::Task,
    model: &Builtin,
    rust: costs::StateCost,
) -> Result<Option<String>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let (lo, hi) = model.action_bounds();
    let nx = model.state_dim();
    let mut offset = None;
    for k in 0..256 {
        let s: Vec<f64> = (0..nx).map(|_| rng.random_range(-4.0..4.0)).collect();
        let a: Vec<f64> = lo
            .iter()
            .zip(&hi)
            .map(|(&l, &h)| rng.random_range(l.max(-10.0)..h.min(10.0)))
            .collect();
        let d = task.cost(&s, &a, k % 7)? - rust(&s, &a);
        let t = task.terminal_cost(&s)?;
        if t != 0.0 {
            return Ok(Some(format!(
                "the task has a terminal cost, {t} at s = {s:?}"
            )));
        }
        let o = *offset.get_or_insert(d);
        if (d - o).abs() > 1e-9 * (1.0 + o.abs()) {
            return Ok(Some(format!(
                "at s = {s:?}, a = {a:?} they differ by {d}, elsewhere by {o}"
            )));
        }
    }
    Ok(None)
}

/// Seed, step count and nominal sequence: with the spec, everything that
/// decides the controller's next actions.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerState {
    /// Episode seed.
    pub seed: u64,
    /// Steps taken.
    pub step_count: u64,
    /// λ in force.
    pub lambda: f64,
    /// σ_ε in force.
    pub sigma: Vec<f64>,
    /// Nominal sequence a*, `horizon × action_dim`.
    pub nominal: Vec<f64>,
}

/// MPPI's rollout model, and whether its last failure was its link dying
/// (then another worker can rerun the episode) rather than the model.
pub trait RolloutModel {
    /// The model MPPI rolls out on.
    fn dynamics(&self) -> &dyn Dynamics;
    /// Whether a rollout failed because the simulator behind it stopped
    /// answering or its link broke.
    fn link_lost(&self) -> bool {
        false
    }
}

impl<M: Model + 'static> RolloutModel for ModelDynamics<M> {
    fn dynamics(&self) -> &dyn Dynamics {
        self
    }
}

impl<R: RolloutModel + ?Sized> RolloutModel for &R {
    fn dynamics(&self) -> &dyn Dynamics {
        (**self).dynamics()
    }
    fn link_lost(&self) -> bool {
        (**self).link_lost()
    }
}

impl<R: RolloutModel + ?Sized> RolloutModel for Box<R> {
    fn dynamics(&self) -> &dyn Dynamics {
        (**self).dynamics()
    }
    fn link_lost(&self) -> bool {
        (**self).link_lost()
    }
}

/// The cost a [`Controller`] holds: owned (`Box<dyn Cost>`) or borrowed
/// from the task of the thread it runs on (`&dyn Cost`).
pub trait CostRef {
    /// The cost.
    fn cost(&self) -> &dyn Cost;
}

impl CostRef for Box<dyn Cost> {
    fn cost(&self) -> &dyn Cost {
        &**self
    }
}

impl<'a> CostRef for &'a (dyn Cost + 'a) {
    fn cost(&self) -> &dyn Cost {
        *self
    }
}

/// An MPPI controller ready to step: [`Mppi`] with its rollout model `R`
/// and its cost `C` (owned, `Box<dyn Cost>`, or borrowed, `&dyn Cost`).
/// The default parameters are the built-in controller of a
/// [`ControllerSpec`] ([`Controller::new`]).
pub struct Controller<R = ModelDynamics<Builtin>, C = Box<dyn Cost>> {
    model: R,
    cost: C,
    mppi: Mppi,
    /// The names of the task parameters the cost reads, in the task's
    /// order (a script cost of [`Controller::new`]; else empty).
    task_params: Vec<String>,
}

impl<R, C> std::fmt::Debug for Controller<R, C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Controller")
            .field("params", self.mppi.params())
            .field("seed", &self.mppi.seed())
            .finish_non_exhaustive()
    }
}

impl<R: RolloutModel, C: CostRef> Controller<R, C> {
    /// MPPI with the parameters of search-space point `x` of experiment
    /// `spec`, seeded for one episode, on rollout model `model` with cost
    /// `cost`. Parameters MPPI refuses are [`ControlError::At`].
    pub fn at(spec: &ExperimentSpec, x: &[f64], seed: u64, model: R, cost: C) -> Result<Self> {
        let valid = params_at(spec, Some(x))
            .validate(spec.task.action_dim)
            .map_err(|source| ControlError::At {
                x: x.to_vec(),
                source,
            })?;
        Ok(Self {
            model,
            cost,
            mppi: Mppi::new(valid, seed),
            task_params: Vec::new(),
        })
    }

    /// MPPI with validated parameters `params` and `seed` on `model`
    /// with `cost` (a controller not built from an experiment).
    pub fn from_parts(params: hetbo_mppi::ValidParams, seed: u64, model: R, cost: C) -> Self {
        Self {
            model,
            cost,
            mppi: Mppi::new(params, seed),
            task_params: Vec::new(),
        }
    }

    /// The rollout model.
    pub fn rollout_model(&self) -> &R {
        &self.model
    }

    /// The MPPI controller inside.
    pub fn mppi(&self) -> &Mppi {
        &self.mppi
    }

    /// One control step on observation `obs`: the action to apply. A
    /// rollout that failed because its model's link died is
    /// [`ControlError::ModelLost`].
    pub fn step(&mut self, obs: &[f64]) -> Result<&[f64]> {
        let (model, cost) = (&self.model, self.cost.cost());
        match self.mppi.step(obs, model.dynamics(), cost) {
            Ok(a) => Ok(a),
            Err(e @ MppiError::Dynamics(_)) if model.link_lost() => Err(ControlError::ModelLost(e)),
            Err(e) => Err(ControlError::Mppi(e)),
        }
    }

    /// Changes λ and σ_ε (one σ for all action dimensions, or one each).
    pub fn set_lambda_sigma(&mut self, lambda: f64, sigma: &[f64]) -> Result<()> {
        Ok(self.mppi.set_lambda_sigma(lambda, sigma)?)
    }

    /// The names of the task parameters [`Controller::set_task_params`]
    /// takes, in the task's order: those a script cost's task declares
    /// (built by [`Controller::new`]); empty for a built-in cost.
    pub fn task_param_names(&self) -> &[String] {
        &self.task_params
    }

    /// Sets the cost's task parameters (`p`), one value per
    /// [`Controller::task_param_names`] entry, each finite: the next
    /// [`Controller::step`] optimises the cost at these values. A value the
    /// task refuses is an error naming the parameter; nothing is changed.
    pub fn set_task_params(&mut self, values: &[f64]) -> Result<()> {
        self.cost.cost().set_params(values).map_err(|e| {
            match e.downcast::<hetbo_script::ScriptError>() {
                Ok(s) => ControlError::Script(*s),
                Err(e) => ControlError::Mppi(MppiError::Cost(e)),
            }
        })
    }

    /// A new episode with this seed: zero nominal sequence.
    pub fn reset(&mut self, seed: u64) {
        self.mppi.reset(seed);
    }

    /// What decides the next actions.
    pub fn state(&self) -> ControllerState {
        let p = self.mppi.params();
        ControllerState {
            seed: self.mppi.seed(),
            step_count: self.mppi.step_count(),
            lambda: p.lambda(),
            sigma: p.sigma().to_vec(),
            nominal: self.mppi.nominal().to_vec(),
        }
    }

    /// Returns to a state [`Controller::state`] gave.
    pub fn restore(&mut self, s: &ControllerState) -> Result<()> {
        self.mppi
            .set_lambda_sigma(s.lambda, &s.sigma)
            .map_err(ControlError::BadState)?;
        self.mppi
            .resume_at(s.seed, s.step_count, &s.nominal)
            .map_err(ControlError::BadState)
    }
}

impl Controller {
    /// Builds the controller of `spec` on its built-in model. A script
    /// cost loads `spec.cost`'s experiment under `scripts_root` in a fresh
    /// sandboxed host (its `require`s resolve there too).
    pub fn new(spec: &ControllerSpec, scripts_root: Option<&Path>) -> Result<Self> {
        let model = model_of(&spec.model)?;
        let valid = spec.params().validate(model.action_dim())?;
        spec.check_memory()?;
        let mut task_params = Vec::new();
        let cost: Box<dyn Cost> = match &spec.cost {
            CostSource::Builtin => match costs::builtin(model.name()) {
                Some(c) => c,
                None => {
                    return Err(ControlError::Unsupported(format!(
                        "model `{}` has no built-in cost",
                        model.name()
                    )))
                }
            },
            CostSource::Script { experiment } => {
                let root = scripts_root.ok_or_else(|| {
                    ControlError::Unsupported(
                        "a script cost needs the scripts directory it was exported with".into(),
                    )
                })?;
                let path = root.join(experiment);
                if !path.is_file() {
                    return Err(ControlError::Missing {
                        path,
                        reason: "the task script is not there".into(),
                    });
                }
                let exp = hetbo_script::Host::new(root.to_path_buf())?.load_experiment(&path)?;
                let t = &exp.spec.task;
                if t.obs_dim != model.state_dim() || t.action_dim != model.action_dim() {
                    return Err(ControlError::Unsupported(format!(
                        "{}: task `{}` does not fit model `{}`",
                        path.display(),
                        t.name,
                        model.name()
                    )));
                }
                if !spec.task_params.is_empty() {
                    // By name, so a spec and its script must declare the same.
                    let defaults = t.params.iter().map(|(_, v)| *v).collect();
                    let values = t.with_named(defaults, &spec.task_params).map_err(|name| {
                        ControlError::Unsupported(format!(
                            "{}: task `{}` has no parameter `{name}`, which the controller spec sets",
                            path.display(),
                            t.name
                        ))
                    })?;
                    exp.task().set_params(&values)?;
                }
                task_params = t.params.iter().map(|(n, _)| n.clone()).collect();
                Box::new(exp.task().clone())
            }
        };
        Ok(Self {
            model: ModelDynamics(model),
            cost,
            mppi: Mppi::new(valid, spec.seed),
            task_params,
        })
    }

    /// The built-in rollout model.
    pub fn model(&self) -> &Builtin {
        &self.model.0
    }
}

/// The task a built-in model's Rust cost is the cost of, as shipped in
/// `scripts/tasks/`, and that task's reward per step: r = −cost + the
/// constant Table I adds (4000 for the pendulum, 0 for the others), so
/// that `hetbo episode pendulum` sums the return `hetbo run` sums.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinTask {
    /// The task's name (`scripts/tasks/<name>.lua`).
    pub task: &'static str,
    /// The constant added to −cost in every step's reward.
    pub constant: f64,
    cost: costs::StateCost,
}

impl BuiltinTask {
    /// The shipped task of built-in model `model`, if it has one.
    pub fn of(model: &str) -> Option<Self> {
        let (task, constant) = match model {
            "pendulum" => ("pendulum", 4000.0),
            "cartpole" => ("cartpole", 0.0),
            "acrobot" => ("acrobot", 0.0),
            "unicycle" => ("robot_circle", 0.0),
            _ => return None,
        };
        Some(Self {
            task,
            constant,
            cost: costs::for_model(model)?,
        })
    }

    /// The reward of the step that took action `a` to state `s`.
    pub fn reward(&self, s: &[f64], a: &[f64]) -> f64 {
        self.constant - (self.cost)(s, a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The actions of `steps` control steps of `c` on its own model from
    /// `init`, and the states they led to.
    fn actions(c: &mut Controller, init: &[f64], steps: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let m = *c.model();
        let (mut x, mut next) = (init.to_vec(), vec![0.0; init.len()]);
        let (mut acts, mut states) = (Vec::new(), Vec::new());
        for _ in 0..steps {
            let a = c.step(&x).unwrap().to_vec();
            m.step(&x, &a, &mut next);
            x.clone_from(&next);
            acts.push(a);
            states.push(x.clone());
        }
        (acts, states)
    }

    fn scripts() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts")
    }

    #[test]
    fn a_controller_past_the_memory_cap_is_refused_before_allocating() {
        let mut spec = ControllerSpec::builtin("pendulum", 0.5, vec![1.0], 10, 16, 3).unwrap();
        assert_eq!(
            spec.memory_needed(),
            hetbo_mppi::memory_needed(10, 16, 1, 2)
        );
        spec.horizon = 10_000_000;
        spec.rollouts = 512;
        let e = Controller::new(&spec, None).unwrap_err().to_string();
        assert!(e.contains("needs 204880024584 bytes"), "{e}");
        let script = CostSource::Script {
            experiment: "x.lua".into(),
        };
        let s2 = ControllerSpec {
            cost: script,
            horizon: 10,
            ..spec
        };
        assert_eq!(
            s2.memory_needed(),
            hetbo_mppi::memory_needed(10, 512, 1, 2) + (512 << 20)
        );
    }

    #[test]
    fn restored_state_continues_with_the_same_actions() {
        let spec = ControllerSpec::builtin("pendulum", 0.5, vec![1.0], 10, 16, 3).unwrap();
        let mut c = Controller::new(&spec, None).unwrap();
        let init = c.model().initial_state();
        let (a, _) = actions(&mut c, &init, 30);
        let mut c2 = Controller::new(&spec, None).unwrap();
        let (first, states) = actions(&mut c2, &init, 12);
        let saved = c2.state();
        let mid = states[11].clone();
        let _ = actions(&mut c2, &[0.3, 0.1], 5);
        c2.restore(&saved).unwrap();
        let (rest, _) = actions(&mut c2, &mid, 18);
        assert_eq!(&a[..12], &first[..]);
        assert_eq!(&a[12..], &rest[..]);
    }

    #[test]
    fn shipped_pendulum_uses_the_rust_cost_and_the_script_on_request() {
        let path = scripts().join("experiments/pendulum.lua");
        let exp = hetbo_script::load_experiment(&path).unwrap();
        let (s, why) = ControllerSpec::from_experiment(
            &exp,
            "experiments/pendulum.lua",
            None,
            &[],
            1,
            CostChoice::Auto,
        )
        .unwrap();
        assert_eq!(s.cost, CostSource::Builtin, "{why}");
        assert_eq!(s.obs_names, ["theta", "theta_dot"]);
        let (s, _) = ControllerSpec::from_experiment(
            &exp,
            "experiments/pendulum.lua",
            Some(&[0.4, 1.5]),
            &[],
            1,
            CostChoice::Script,
        )
        .unwrap();
        assert_eq!((s.lambda, s.sigma.clone()), (0.4, vec![1.5]));
        assert_eq!(ControllerSpec::from_json(&s.to_json()).unwrap(), s);
        // The script cost gives the actions the runner's Lua task gives.
        let mut c = Controller::new(&s, Some(&scripts())).unwrap();
        let m = *c.model();
        let (a, _) = actions(&mut c, &m.initial_state(), 5);
        let mut mppi = Mppi::new(s.params().validate(1).unwrap(), 1);
        let (dynamics, mut x) = (ModelDynamics(m), m.initial_state());
        let mut next = vec![0.0; 2];
        for want in &a {
            let got = mppi.step(&x, &dynamics, exp.task()).unwrap().to_vec();
            assert_eq!(&got, want);
            m.step(&x, &got, &mut next);
            x.clone_from(&next);
        }
    }

    #[test]
    fn mppi_at_x_is_the_controller_of_the_spec_at_x() {
        let path = scripts().join("experiments/pendulum.lua");
        let exp = hetbo_script::load_experiment(&path).unwrap();
        let x = [0.4, 1.5];
        let rel = "experiments/pendulum.lua";
        let (s, _) =
            ControllerSpec::from_experiment(&exp, rel, Some(&x), &[], 9, CostChoice::Script)
                .unwrap();
        let mut by_spec = Controller::new(&s, Some(&scripts())).unwrap();
        let m = *by_spec.model();
        let (want, states) = actions(&mut by_spec, &m.initial_state(), 6);
        let cost: &dyn Cost = exp.task();
        let mut at = Controller::at(&exp.spec, &x, 9, ModelDynamics(m), cost).unwrap();
        let mut x0 = m.initial_state();
        for (a, next) in want.iter().zip(&states) {
            assert_eq!(at.step(&x0).unwrap(), &a[..]);
            x0.clone_from(next);
        }
        // A point MPPI refuses is named.
        let e = Controller::at(&exp.spec, &[-1.0, 1.5], 9, ModelDynamics(m), cost).unwrap_err();
        assert!(matches!(e, ControlError::At { .. }), "{e}");
        assert!(
            e.to_string().starts_with("MPPI at x = [-1.0, 1.5]: "),
            "{e}"
        );
    }

    #[test]
    fn builtin_rewards_are_the_shipped_tasks_rewards() {
        use rand::{Rng, SeedableRng};
        let host = hetbo_script::Host::new(scripts()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for model in hetbo_mppi::BUILTIN_NAMES {
            let b = BuiltinTask::of(model).unwrap_or_else(|| panic!("{model}: no task"));
            let path = scripts().join(format!("tasks/{}.lua", b.task));
            let task = host.load_task(&path).unwrap();
            let m = Builtin::from_name(model).unwrap();
            for _ in 0..50 {
                let s: Vec<f64> = (0..m.state_dim())
                    .map(|_| rng.random_range(-3.0..3.0))
                    .collect();
                let a: Vec<f64> = (0..m.action_dim())
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                let want = task.reward(&s, &a, 0).unwrap();
                let got = b.reward(&s, &a);
                assert!(
                    (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "{model}: {got} against the script's {want} at {s:?}"
                );
            }
        }
    }

    fn weights_spec(w_angle: f64) -> ControllerSpec {
        let mut s = ControllerSpec::builtin("cartpole", 1.0, vec![2.0], 10, 64, 5).unwrap();
        s.cost = CostSource::Script {
            experiment: "experiments/cartpole_weights.lua".into(),
        };
        s.task_params = [
            ("w_angle", w_angle),
            ("w_omega", 1.0),
            ("w_pos", 1.0),
            ("w_vel", 1.0),
        ]
        .map(|(n, v)| (n.to_string(), v))
        .to_vec();
        s
    }

    /// set_task_params on a controller built at w_angle = 500 gives the
    /// actions of one built at 50; bad values are refused by name and
    /// leave the cost as it was.
    #[test]
    fn set_task_params_is_the_controller_built_at_those_values() {
        let mut want = Controller::new(&weights_spec(50.0), Some(&scripts())).unwrap();
        let mut c = Controller::new(&weights_spec(500.0), Some(&scripts())).unwrap();
        assert_eq!(
            c.task_param_names(),
            ["w_angle", "w_omega", "w_pos", "w_vel"]
        );
        let init = c.model().initial_state();
        let (at500, _) = actions(
            &mut Controller::new(&weights_spec(500.0), Some(&scripts())).unwrap(),
            &init,
            10,
        );
        c.set_task_params(&[50.0, 1.0, 1.0, 1.0]).unwrap();
        let (a, _) = actions(&mut c, &init, 10);
        assert_eq!(a, actions(&mut want, &init, 10).0);
        assert_ne!(a, at500);
        let e = c
            .set_task_params(&[f64::NAN, 1.0, 1.0, 1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("w_angle"), "{e}");
        let e = c.set_task_params(&[1.0, 1.0, 1.0]).unwrap_err().to_string();
        assert!(e.contains("task parameters"), "{e}");
        // Unchanged by the refusals: still the w_angle = 50 cost.
        c.reset(5);
        want.reset(5);
        assert_eq!(actions(&mut c, &init, 5).0, actions(&mut want, &init, 5).0);
        // A built-in cost takes no parameters.
        let mut b = Controller::new(
            &ControllerSpec::builtin("cartpole", 1.0, vec![2.0], 10, 64, 5).unwrap(),
            None,
        )
        .unwrap();
        assert!(b.task_param_names().is_empty());
        b.set_task_params(&[]).unwrap();
        let e = b.set_task_params(&[1.0]).unwrap_err().to_string();
        assert!(e.contains("no task parameters"), "{e}");
    }

    #[test]
    fn missing_script_and_bad_state_are_errors() {
        let mut s = ControllerSpec::builtin("pendulum", 0.5, vec![1.0], 4, 4, 0).unwrap();
        s.cost = CostSource::Script {
            experiment: "experiments/nope.lua".into(),
        };
        let e = Controller::new(&s, Some(&scripts())).unwrap_err();
        assert!(matches!(e, ControlError::Missing { .. }), "{e}");
        s.cost = CostSource::Builtin;
        let mut c = Controller::new(&s, None).unwrap();
        let mut st = c.state();
        st.nominal.push(0.0);
        assert!(c.restore(&st).is_err());
        assert!(c.step(&[f64::NAN, 0.0]).is_err());
    }
}
