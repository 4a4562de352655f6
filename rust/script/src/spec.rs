//! Plain, validated experiment configuration.
//!
//! These types are what an experiment script *means*, without any Lua in
//! them: the runner converts them to plant and model types; tuners are
//! hetbo-opt's [`TunerConfig`] already. Every
//! value here has been checked once when the script was loaded (bounds
//! ordered, positive where it must be, dimensions agreeing), so consumers
//! may trust them. Lua functions (the task's cost, reward, terminal and
//! done, a φ(x) given as a function) are not here; they live in
//! [`crate::Task`] and [`crate::LuaFeatureMap`] (see
//! [`crate::Experiment::feature_map`]).
//!
//! The Lua constructors that produce each type are named in its docs; see
//! `docs/scripting.md` for the script side.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

/// What a tuner constructor (`bo{…}`, `cmaes{…}`, `random{}`, `grid{…}`)
/// means: hetbo-opt's own configuration, with any prior data read in.
pub use hetbo_opt::TunerConfig;

/// Where a value was written: the script file and the line of the
/// constructor call (`task{…}`, `bo{…}`, …).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Origin {
    /// Script file, as the host loaded it.
    pub file: PathBuf,
    /// 1-based line.
    pub line: u32,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// Whether the task's per-state function is a cost (minimised by MPPI) or a
/// reward (cost = −reward).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// `cost = function(s, a, t) … end` was given.
    Cost,
    /// `reward = function(s, a, t) … end` was given; the MPPI cost is −reward.
    Reward,
}

/// `task{ name, obs_dim, action_dim, action_bounds, cost|reward, terminal, done }`.
///
/// The functions themselves are in [`crate::Task`]; this is their shape.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// Task name (`pendulum`, `half_cheetah`, …).
    pub name: String,
    /// Length of the observation the functions receive.
    pub obs_dim: usize,
    /// Number of action dimensions.
    pub action_dim: usize,
    /// Lower action bound per dimension (`action_bounds = {lo, hi}` with
    /// scalars is broadcast to every dimension).
    pub action_lo: Vec<f64>,
    /// Upper action bound per dimension, each > the lower one.
    pub action_hi: Vec<f64>,
    /// Which function the user wrote.
    pub objective: Objective,
    /// A `terminal(s)` cost φ(s_T) was given (else φ = 0).
    pub has_terminal: bool,
    /// A `done(s)` predicate was given (else episodes never end early).
    pub has_done: bool,
    /// Optional names of the observation entries (`obs_names = {…}`).
    pub obs_names: Vec<String>,
    /// The task's parameters (`params = { w_angle = 1.0, … }`) with their
    /// defaults, sorted by name: the 4th argument `p` of `cost`/`reward`
    /// (the 2nd of `terminal`), and what a search space may tune.
    pub params: Vec<(String, f64)>,
    /// A `score(s, a, t)` was given: the episode's return adds it up
    /// instead of the reward (−cost), so tuning a parameter of the cost
    /// leaves the yardstick fixed.
    pub has_score: bool,
    /// Where `task{…}` was called.
    pub origin: Origin,
}

impl TaskSpec {
    /// Index of the parameter `name` in [`TaskSpec::params`].
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|(n, _)| n == name)
    }

    /// `values` (one per parameter, in [`TaskSpec::params`]' order) with
    /// each of `named` set by name; the first name the task does not
    /// declare is the error.
    pub fn with_named(
        &self,
        mut values: Vec<f64>,
        named: &[(String, f64)],
    ) -> std::result::Result<Vec<f64>, String> {
        for (name, v) in named {
            let i = self.param_index(name).ok_or_else(|| name.clone())?;
            values[i] = *v;
        }
        Ok(values)
    }
}

/// How a search-space dimension is explored: hetbo-opt's, so the script
/// and the tuner cannot disagree.
pub use hetbo_opt::{DimSpec, Scale};

/// The MPPI parameter a search-space dimension sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MppiParam {
    /// Temperature λ.
    Lambda,
    /// σ_ε shared by all action dimensions.
    Sigma,
    /// σ_ε of one action dimension (0-based).
    SigmaDim(usize),
    /// Horizon T (integer).
    Horizon,
    /// Rollouts M (integer).
    Rollouts,
    /// The task's parameter of this index in [`TaskSpec::params`]: not
    /// MPPI's, the cost's (`p.name`).
    Task(usize),
}

/// One dimension of the search space: hetbo-opt's [`DimSpec`] (its name,
/// bounds, scale, integer values), the one search-space type from the
/// script to the tuner and the journal, and the MPPI setting it sets. Its
/// fields read through to the [`DimSpec`] (`d.name`, `d.lo`, …).
#[derive(Debug, Clone, PartialEq)]
pub struct Dimension {
    /// Name as written and as used by `start = {…}` and reports:
    /// `lambda`, `sigma`, `sigma1`, `sigma2`, … (1-based), `horizon`,
    /// `rollouts`; bounds, scale and integer values (always integer for
    /// horizon and rollouts).
    pub dim: DimSpec,
    /// What the value sets.
    pub param: MppiParam,
}

impl std::ops::Deref for Dimension {
    type Target = DimSpec;
    fn deref(&self) -> &DimSpec {
        &self.dim
    }
}

/// `search_space{ lambda = {lo, hi, scale = "log"}, sigma = {…}, horizon = {…}, rollouts = {…} }`.
///
/// Dimensions are in a fixed order whatever the order in the script:
/// lambda, sigma (or sigma1, sigma2, …), horizon, rollouts. A point of the
/// space is a `Vec<f64>` in this order.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSpaceSpec {
    /// The dimensions, in the fixed order above; at least one.
    pub dims: Vec<Dimension>,
    /// Where `search_space{…}` was called.
    pub origin: Origin,
}

impl SearchSpaceSpec {
    /// Index of the dimension called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.dims.iter().position(|d| d.name == name)
    }

    /// The dimensions as hetbo-opt and the journal take them, in order.
    pub fn dim_specs(&self) -> Vec<DimSpec> {
        self.dims.iter().map(|d| d.dim.clone()).collect()
    }
}

/// What is appended to the nominal sequence after the shift (`tail = "zero" | "repeat_last"`).
pub use hetbo_mppi::Tail;

/// `mppi{ lambda, sigma, horizon, rollouts, tail }`: the controller settings
/// in force for every parameter the search space does not set.
#[derive(Debug, Clone, PartialEq)]
pub struct MppiSpec {
    /// Temperature λ > 0.
    pub lambda: f64,
    /// σ_ε per action dimension (a scalar in the script is broadcast), each > 0.
    pub sigma: Vec<f64>,
    /// Horizon T ≥ 1.
    pub horizon: usize,
    /// Rollouts M ≥ 1.
    pub rollouts: usize,
    /// Tail policy.
    pub tail: Tail,
}

impl MppiSpec {
    /// The MPPI parameters at a point `x` of `space` (values in the space's
    /// order), with the task's action bounds. Dimensions override the fixed
    /// settings; integers are rounded.
    pub fn params_at(
        &self,
        space: &SearchSpaceSpec,
        x: &[f64],
        task: &TaskSpec,
    ) -> hetbo_mppi::MppiParams {
        let mut p = hetbo_mppi::MppiParams::new(
            self.lambda,
            self.sigma.clone(),
            self.horizon,
            self.rollouts,
        )
        .with_bounds(task.action_lo.clone(), task.action_hi.clone());
        p.tail = self.tail;
        for (d, &v) in space.dims.iter().zip(x) {
            match d.param {
                MppiParam::Lambda => p.lambda = v,
                MppiParam::Sigma => p.sigma.iter_mut().for_each(|s| *s = v),
                MppiParam::SigmaDim(i) => {
                    if let Some(s) = p.sigma.get_mut(i) {
                        *s = v
                    }
                }
                MppiParam::Horizon => p.horizon = v.round().max(1.0) as usize,
                MppiParam::Rollouts => p.rollouts = v.round().max(1.0) as usize,
                // The cost's, set on the task ([`task_params_at`]).
                MppiParam::Task(_) => {}
            }
        }
        p
    }
}

/// The task's parameters at a point `x` of `space`: the defaults, with
/// the tuned ones set from `x`.
pub fn task_params_at(task: &TaskSpec, space: &SearchSpaceSpec, x: &[f64]) -> Vec<f64> {
    let mut p: Vec<f64> = task.params.iter().map(|(_, v)| *v).collect();
    for (d, &v) in space.dims.iter().zip(x) {
        if let MppiParam::Task(i) = d.param {
            if let Some(slot) = p.get_mut(i) {
                *slot = v;
            }
        }
    }
    p
}

/// How a built-in plant's episodes start (`init = "random" | "nominal" | {…}`).
#[derive(Debug, Clone, PartialEq)]
pub enum InitSpec {
    /// The model's nominal initial state plus the Gymnasium-style uniform
    /// spread (`Model::init_spread`), drawn from the episode seed.
    Random,
    /// The model's nominal initial state, exactly.
    Nominal,
    /// This state, exactly (length = the model's state length).
    State(Vec<f64>),
}

/// Where the controlled system lives.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantSpec {
    /// `builtin("pendulum", { noise = 0.01, init = "random" })`: a built-in
    /// `hetbo_mppi::Builtin` model in-process (served over the embedded
    /// Zenoh sim where the runner does so).
    Builtin {
        /// One of `hetbo_mppi::BUILTIN_NAMES` (checked).
        model: String,
        /// Standard deviation of Gaussian noise added to every state entry
        /// after each plant step (process noise), ≥ 0; 0 = deterministic.
        noise: f64,
        /// Start of each episode.
        init: InitSpec,
    },
    /// `zenoh{ name = "half_cheetah", endpoints = {"tcp/127.0.0.1:7447"}, timeout = 10, options = {…} }`:
    /// a lockstep simulator or bridge found by its liveliness token
    /// `hetbo/alive/{name}/*` (docs/protocol.md).
    Zenoh {
        /// Plant name in the key expressions.
        name: String,
        /// Zenoh endpoints to connect to; empty = the runner's default.
        endpoints: Vec<String>,
        /// The script's `timeout` of each query in seconds, > 0. Only in
        /// force when `timeout_given`; read it through
        /// [`PlantSpec::query_timeout_s`].
        timeout_s: f64,
        /// Whether the script gave `timeout`; if not, the query timeouts
        /// are `pubsub.toml`'s `[timeouts]` (or their defaults).
        timeout_given: bool,
        /// Free-form options passed on to the simulator at reset
        /// (string → number/string/bool), e.g. `{ env = "HalfCheetah-v5" }`.
        options: BTreeMap<String, OptionValue>,
    },
    /// `robot{ name = "wombot", period = 0.02, endpoints = {…}, timeout = 0.1 }`:
    /// a streaming plant (pub/sub of state and action).
    Robot {
        /// Robot name in the key expressions.
        name: String,
        /// Control period in seconds, > 0, when the script gives it. The
        /// period has one source: this or `pubsub.toml`'s `[robot] period`
        /// (both given and different is an error), else its default.
        period_s: Option<f64>,
        /// Zenoh endpoints; empty = the runner's default.
        endpoints: Vec<String>,
        /// The state timeout in seconds, > 0, when the script gives it: one
        /// source with `pubsub.toml`'s `[robot] state_timeout`, as `period_s`.
        timeout_s: Option<f64>,
        /// Free-form options.
        options: BTreeMap<String, OptionValue>,
    },
    /// `plant("stdio", { command = "…", timeout = 10 })`: a plant of a kind
    /// the runner registers (one file under `rust/runner/src/plants/`),
    /// whose options that kind checks when it opens the plant.
    Kind {
        /// The kind's name, as the runner registers it.
        kind: String,
        /// Its options (string → number/string/bool), unchecked here.
        options: BTreeMap<String, OptionValue>,
        /// Where the script wrote `plant(…)` (file:line), for the kind's
        /// errors about its options.
        origin: String,
    },
}

/// What `zenoh{…}` holds when the script gives no `timeout` (unused then).
pub const ZENOH_TIMEOUT_UNSET_S: f64 = 10.0;

impl PlantSpec {
    /// The query timeout the script sets, in seconds: `zenoh{ timeout = s }`
    /// when given. `None` (not given, or not a `zenoh{…}` plant) leaves the
    /// query timeouts to `pubsub.toml`'s `[timeouts]`.
    pub fn query_timeout_s(&self) -> Option<f64> {
        match self {
            Self::Zenoh {
                timeout_s,
                timeout_given: true,
                ..
            } => Some(*timeout_s),
            _ => None,
        }
    }
}

/// A scalar option value passed through to a simulator.
#[derive(Debug, Clone, PartialEq)]
pub enum OptionValue {
    /// A number.
    Number(f64),
    /// A string.
    Str(String),
    /// A boolean.
    Bool(bool),
}

/// MPPI's rollout model (`model = …`).
#[derive(Debug, Clone, PartialEq)]
pub enum ModelSpec {
    /// `model = "pendulum"`: a built-in model by name (checked).
    Builtin(String),
    /// `model = "plant"`: the plant's own rollout service.
    Plant,
    /// `model = zenoh{ name = …, endpoints = …, timeout = … }`: a named remote rollout service.
    Remote {
        /// Simulator name.
        name: String,
        /// Endpoints; empty = the runner's default.
        endpoints: Vec<String>,
        /// Query timeout in seconds.
        timeout_s: f64,
    },
}

/// One method of a comparison: a name (for reports) and its tuner.
#[derive(Debug, Clone, PartialEq)]
pub struct Method {
    /// `name = …` in the constructor, else `bo_hetero` / `bo_homo` / `cmaes` /
    /// `random` / `grid`; unique within an experiment.
    pub name: String,
    /// The tuner (seed and start point set per trial by the runner, see
    /// [`hetbo_opt::TunerConfig::for_trial`]).
    pub tuner: TunerConfig,
    /// Where the constructor was called.
    pub origin: Origin,
}

/// `experiment{ … }`: everything a tuning run needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentSpec {
    /// `name = …`, default the file stem.
    pub name: String,
    /// The task.
    pub task: TaskSpec,
    /// The plant.
    pub plant: PlantSpec,
    /// MPPI's rollout model.
    pub model: ModelSpec,
    /// Fixed controller settings.
    pub mppi: MppiSpec,
    /// What is tuned.
    pub search_space: SearchSpaceSpec,
    /// Methods to run: `tuner = …` gives one, `methods = {…}` several (in
    /// order); never empty. The first is the default.
    pub methods: Vec<Method>,
    /// BO/optimiser iterations per trial, ≥ 1.
    pub iterations: usize,
    /// Episodes per evaluation n_r, ≥ 1.
    pub episodes: usize,
    /// Steps per episode n_e, ≥ 1.
    pub steps: usize,
    /// Base seed.
    pub seed: u64,
    /// Independent repetitions of every method (seeds seed, seed+1, …), ≥ 1.
    pub trials: usize,
    /// Start point in the space's order, if `start = { lambda = …, … }`
    /// was given (every dimension named, within bounds).
    pub start: Option<Vec<f64>>,
    /// `objective = …` (the mean by default) and `safety = {…}`.
    pub risk: hetbo_opt::Risk,
    /// Where `experiment{…}` was called.
    pub origin: Origin,
}

impl ExperimentSpec {
    /// The default (first) method's tuner.
    pub fn tuner(&self) -> &TunerConfig {
        &self.methods[0].tuner
    }
}
