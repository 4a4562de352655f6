//! A task's Lua functions as Rust: the batched MPPI [`Cost`], per-transition
//! reward and `done` for the plant, and Lua noise feature maps.

use crate::error::{Result, ScriptError};
use crate::host::{runtime_error, Host};
use crate::spec::{Objective, TaskSpec};
use hetbo_mppi::expr::{Binary, Op, Program, Unary};
use hetbo_mppi::{BoxError, Cost, CostBatch};
use mlua::{Function, LightUserData, Value};
use std::cell::{OnceCell, RefCell};
use std::collections::HashMap;
use std::ffi::c_void;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// What a task was loaded from, so that worker threads can load their own
/// copy (Lua states cannot move between threads).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Source {
    TaskModule,
    Experiment,
}

/// How to load a replica of a task in another thread.
#[derive(Debug)]
pub(crate) struct Recipe {
    id: u64,
    root: PathBuf,
    path: PathBuf,
    source: Source,
    limits: crate::Limits,
}

static NEXT_RECIPE: AtomicU64 = AtomicU64::new(1);

impl Recipe {
    pub(crate) fn new(root: PathBuf, path: PathBuf, source: Source, limits: crate::Limits) -> Self {
        Self {
            id: NEXT_RECIPE.fetch_add(1, Ordering::Relaxed),
            root,
            path,
            source,
            limits,
        }
    }

    fn load(&self) -> Result<Task> {
        let host = Host::with_limits(self.root.clone(), self.limits)?;
        match self.source {
            Source::TaskModule => {
                let v = host.run_file(&self.path)?;
                host.task_from_value_pub(v, &self.path)
            }
            Source::Experiment => Ok(host
                .load_experiment_unreplicated(&self.path)?
                .task()
                .clone()),
        }
    }
}

thread_local! {
    /// Replicas of tasks loaded in this (worker) thread, by recipe id.
    static REPLICAS: RefCell<HashMap<u64, Task>> = RefCell::new(HashMap::new());
}

/// Batches smaller than this many states are evaluated on the calling thread.
const PARALLEL_MIN: usize = 8192;

/// A user function with its name and definition site, for messages.
#[derive(Clone)]
pub(crate) struct UserFn {
    /// What is called: the function as written, or for a task with
    /// parameters that function with `p` after its own arguments.
    pub(crate) f: Function,
    /// The function as written: what the trace runs.
    pub(crate) user: Function,
    pub(crate) name: &'static str,
    pub(crate) defined: String,
}

impl UserFn {
    pub(crate) fn new(host: &Host, f: Function, name: &'static str) -> Result<Self> {
        let defined: Function = host.prelude().get("defined").map_err(ScriptError::Lua)?;
        let (file, line): (String, i64) = defined.call(f.clone()).map_err(ScriptError::Lua)?;
        Ok(Self {
            user: f.clone(),
            f,
            name,
            defined: format!("{file}:{line}"),
        })
    }

    fn err(&self, e: mlua::Error) -> ScriptError {
        runtime_error(e, self.name, &self.defined)
    }
}

/// A function's bad return value, located where the function is defined.
fn bad_return_at(
    defined: &str,
    function: &str,
    v: &Value,
    expected: &str,
    at: String,
) -> ScriptError {
    ScriptError::Runtime {
        location: defined.to_string(),
        function: function.to_string(),
        message: format!("returned {}, expected {expected} ({at})", describe(v)),
    }
}

/// Where in a batch a bad value came from: the state, its action and step.
fn batch_at(k: usize, obs: &[f64], no: usize, act: Option<(&[f64], usize, usize)>) -> String {
    let s = &obs[k * no..(k + 1) * no];
    match act {
        Some((a, nu, horizon)) => format!(
            "at s = {}, a = {}, t = {}",
            fmt_vec(s),
            fmt_vec(&a[k * nu..(k + 1) * nu]),
            k % horizon
        ),
        None => format!("at s = {}", fmt_vec(s)),
    }
}

fn check_len_of(task: &str, what: &str, expected: usize, got: usize) -> Result<()> {
    if expected != got {
        return Err(ScriptError::Dim {
            what: format!("task `{task}`: {what}"),
            expected,
            got,
        });
    }
    Ok(())
}

/// Describes a returned value that is not a finite number.
fn describe(v: &Value) -> String {
    match v {
        Value::Nil => "nil".into(),
        Value::Number(x) => format!("{x}"),
        Value::Integer(x) => format!("{x}"),
        Value::String(s) => format!("a string \"{}\"", s.to_string_lossy()),
        Value::Boolean(b) => format!("a boolean {b}"),
        Value::Table(_) => "a table".into(),
        Value::Function(_) => "a function".into(),
        other => format!("a {}", other.type_name()),
    }
}

fn fmt_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
    format!("{{{}}}", parts.join(", "))
}

/// A loaded task: its spec and its Lua functions.
///
/// `Task` implements [`hetbo_mppi::Cost`]: the running cost is evaluated in
/// one call into LuaJIT per control step, where the prelude loops over FFI
/// views of the batch and calls the user's per-state `cost(s, a, t)` (or
/// `−reward(s, a, t)`). `s` and `a` are two tables reused for every state;
/// `t` is the 0-based step index within the horizon.
#[derive(Clone)]
pub struct Task {
    spec: TaskSpec,
    host: Host,
    objective: UserFn,
    /// `score(s, a, t)`: what the episode's return adds up, if given.
    score: Option<UserFn>,
    /// The Lua table of the parameters' values that `p` reads, with their
    /// names, for a task with parameters.
    params: Option<(mlua::Table, Vec<String>)>,
    /// The parameters' values in force ([`Task::set_params`]).
    param_values: RefCell<Vec<f64>>,
    running: Function,
    terminal: Option<(UserFn, Function)>,
    done: Option<UserFn>,
    call: Function,
    /// The running cost over a batch keeping non-finite values, and the
    /// terminal one: what the traced programs are checked against.
    running_raw: Function,
    terminal_raw: Option<Function>,
    recipe: Option<Arc<Recipe>>,
    /// Whether to trace the cost (`trace = false` in task{…} says no).
    trace: bool,
    /// The trace, made at first need: the first batch, or the first
    /// question of how the cost is evaluated.
    traced: OnceCell<(CostPath, Option<Arc<Traced>>)>,
    /// The checks of the traced programs against LuaJIT during a run.
    check: RefCell<Check>,
    /// The per-state path, once a check found the program differing.
    switched: OnceCell<CostPath>,
}

/// What the checks of a traced cost against LuaJIT found so far
/// ([`Task::cost_check`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CostCheck {
    /// Batches in which the traced program was compared with LuaJIT.
    pub checks: u64,
    /// States compared (running and terminal costs).
    pub states: u64,
    /// Why the cost left the traced path, if a check found the program
    /// giving another value than LuaJIT: from then on it is evaluated per
    /// state in LuaJIT.
    pub switched: Option<String>,
    /// Steps between two sampled checks ([`check_period`] of the first
    /// batch's shape); 0 before the first batch.
    pub every: usize,
}

/// The state of the checks: the first batch is checked whole, then a few
/// rollouts every [`check_period`] batches.
#[derive(Debug, Default, Clone)]
struct Check {
    report: CostCheck,
    running_checked: bool,
    terminal_checked: bool,
    since: usize,
    running_due: bool,
    terminal_due: bool,
}

/// Rollouts (each at every step of the horizon) compared in a sampled check.
pub const CHECK_ROWS: usize = 2;

/// The largest share of MPPI's work that the sampled checks may add.
pub const CHECK_SHARE: f64 = 0.02;

/// A traced cost is checked at least every this many steps, however small
/// its batches (where a check would cost more than [`CHECK_SHARE`]).
pub const CHECK_EVERY_MAX: usize = 256;

/// What a checked step costs beyond a fused one, per state of the batch,
/// in states of a step: the batch is costed again outside MPPI's fused pass
/// (the model's rollout no longer adds the program up as it goes, and the
/// program takes its own cosines), and scanned for values to compare. The
/// `cost_ratio` example measured 1.47 and 1.55 steps' worth in two release
/// runs on the pendulum at (1024, 100) (checked steps of 2.9 ms against a
/// median step of 1.1–1.2 ms, 2 cores: about a step with a per-state Rust
/// cost), 0.49 in a noisier one; counted as 2.
const CHECK_UNFUSED: f64 = 2.0;

/// One state through LuaJIT's per-state loop, in states of a traced step.
/// On the pendulum at (1024, 100) a traced step is 7.4 ns a state and the
/// per-state loop adds 11 ns a state (docs/scripting.md); a sampled row is
/// its own short call, so this counts 4 with the margin.
const CHECK_LUA_STATE: f64 = 4.0;

/// One call into LuaJIT for a row or the terminal states (about 2 µs), in
/// states of a traced step.
const CHECK_LUA_CALL: f64 = 300.0;

/// Steps between two sampled checks of a traced cost with batches of
/// `rollouts × horizon` states (and a terminal cost per rollout): the
/// fewest that keep the checks' share of the steps at or under
/// [`CHECK_SHARE`], at most [`CHECK_EVERY_MAX`].
///
/// A count, not a timing: a check's cost is counted in state evaluations
/// (the batch costed again outside the fused pass, [`CHECK_ROWS`] rows at
/// every step and every terminal state per state in LuaJIT, one call into
/// LuaJIT per row) against the states of a step, with the measured
/// relative costs above as weights. A check never changes what the cost
/// returns while the program agrees with LuaJIT, but when they differ the
/// step at which the difference is found decides from which step on MPPI
/// sees LuaJIT's values, and so the actions: with a period from the clock
/// two runs of the same seed could act differently. This rule depends on
/// the batch's shape alone, so the same run checks the same steps.
pub fn check_period(rollouts: usize, horizon: usize, terminal: bool) -> usize {
    let (m, h) = (rollouts.max(1) as f64, horizon.max(1) as f64);
    let rows = CHECK_ROWS.min(rollouts.max(1)) as f64;
    let (last, calls) = if terminal {
        (m, rows + 1.0)
    } else {
        (0.0, rows)
    };
    let step = m * h + last;
    let check = CHECK_UNFUSED * step + CHECK_LUA_STATE * (rows * h + last) + CHECK_LUA_CALL * calls;
    let every = (check / (CHECK_SHARE * step)).ceil();
    if every >= CHECK_EVERY_MAX as f64 {
        CHECK_EVERY_MAX
    } else {
        (every as usize).max(1)
    }
}

/// Every switch of a cost from its traced program to the per-state path
/// in this process, and how many of them [`take_cost_switches`] has
/// handed out: costs are evaluated on workers' own copies of the task, so
/// the run learns of them here.
static SWITCHES: std::sync::Mutex<(Vec<String>, usize)> = std::sync::Mutex::new((Vec::new(), 0));

fn switches() -> std::sync::MutexGuard<'static, (Vec<String>, usize)> {
    SWITCHES.lock().unwrap_or_else(|p| p.into_inner())
}

/// The switches from traced programs to the per-state path since the last
/// call ([`CostCheck::switched`] of every task in the process, whichever
/// thread evaluated it): for a journal, which records each once.
pub fn take_cost_switches() -> Vec<String> {
    let mut g = switches();
    let from = g.1;
    g.1 = g.0.len();
    g.0[from..].to_vec()
}

/// Every switch from a traced program to the per-state path in this
/// process so far: for a run's progress and summary.
pub fn cost_switches() -> Vec<String> {
    switches().0.clone()
}

impl std::fmt::Debug for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Task").field("spec", &self.spec).finish()
    }
}

impl Task {
    pub(crate) fn new(
        host: &Host,
        spec: TaskSpec,
        mut objective: UserFn,
        mut terminal: Option<UserFn>,
        done: Option<UserFn>,
        score: Option<UserFn>,
        trace: bool,
    ) -> Result<Self> {
        let p = host.prelude();
        let h = ScriptError::Lua;
        let values: Vec<f64> = spec.params.iter().map(|(_, v)| *v).collect();
        let params = if spec.params.is_empty() {
            None
        } else {
            // `p` for the functions that take it; its values change per point.
            let names: Vec<String> = spec.params.iter().map(|(n, _)| n.clone()).collect();
            let make: Function = p.get("new_params").map_err(h)?;
            let (proxy, vals): (mlua::Table, mlua::Table) =
                make.call((names.clone(), values.clone())).map_err(h)?;
            let with: Function = p.get("with_params").map_err(h)?;
            objective.f = with
                .call((objective.user.clone(), proxy.clone(), false))
                .map_err(h)?;
            if let Some(t) = terminal.as_mut() {
                t.f = with.call((t.user.clone(), proxy, true)).map_err(h)?;
            }
            Some((vals, names))
        };
        let sign = match spec.objective {
            Objective::Cost => 1.0,
            Objective::Reward => -1.0,
        };
        let make_running: Function = p.get("make_running").map_err(h)?;
        let running: Function = make_running
            .call((objective.f.clone(), sign, spec.obs_dim, spec.action_dim))
            .map_err(h)?;
        let terminal = match terminal {
            Some(t) => {
                let make: Function = p.get("make_terminal").map_err(h)?;
                let batch: Function = make.call((t.f.clone(), sign, spec.obs_dim)).map_err(h)?;
                Some((t, batch))
            }
            None => None,
        };
        let running_raw: Function = make_running
            .call((
                objective.f.clone(),
                sign,
                spec.obs_dim,
                spec.action_dim,
                true,
            ))
            .map_err(h)?;
        let terminal_raw = match &terminal {
            Some((t, _)) => {
                let make: Function = p.get("make_terminal").map_err(h)?;
                Some(
                    make.call::<Function>((t.f.clone(), sign, spec.obs_dim, true))
                        .map_err(h)?,
                )
            }
            None => None,
        };
        let call: Function = p.get("call_state").map_err(h)?;
        Ok(Self {
            spec,
            host: host.clone(),
            objective,
            score,
            params,
            param_values: RefCell::new(values),
            running,
            terminal,
            done,
            call,
            running_raw,
            terminal_raw,
            recipe: None,
            trace,
            traced: OnceCell::new(),
            check: RefCell::new(Check::default()),
            switched: OnceCell::new(),
        })
    }

    fn traced(&self) -> &(CostPath, Option<Arc<Traced>>) {
        self.traced.get_or_init(|| {
            if !self.trace {
                let reason = "`trace = false` in its task{…}".to_string();
                return (CostPath::PerState { reason }, None);
            }
            match self.trace() {
                Ok(t) => {
                    let instructions = t.running.ops().len();
                    (CostPath::Traced { instructions }, Some(Arc::new(t)))
                }
                Err(reason) => (CostPath::PerState { reason }, None),
            }
        })
    }

    /// How MPPI evaluates this task's cost: traced into a program that Rust
    /// evaluates, or per state in LuaJIT (and why).
    pub fn cost_path(&self) -> &CostPath {
        self.switched.get().unwrap_or(&self.traced().0)
    }

    /// What the checks of the traced program against LuaJIT found so far:
    /// how many, and whether the cost left the traced path (and why).
    pub fn cost_check(&self) -> CostCheck {
        self.check.borrow().report.clone()
    }

    /// The traced program of the running cost, if the cost was traced
    /// (whether or not a check has since sent it to the per-state path).
    pub fn traced_program(&self) -> Option<&Program> {
        self.traced().1.as_ref().map(|t| &t.running)
    }

    /// LuaJIT's running costs of `b`, per state as the per-state path
    /// computes them (times −1 for a reward), non-finite values included:
    /// what a traced program is checked against. An error only where the
    /// function raises one or returns something other than a number.
    pub fn lua_running_costs(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<()> {
        let n = b.rollouts * b.horizon;
        self.check_len("batch observation length", self.spec.obs_dim, b.obs_dim)?;
        self.check_len("batch action length", self.spec.action_dim, b.action_dim)?;
        self.check_len("batch observations", n * b.obs_dim, b.obs.len())?;
        self.check_len("batch actions", n * b.action_dim, b.actions.len())?;
        self.check_len("running cost output", n, out.len())?;
        if n == 0 {
            return Ok(());
        }
        self.lua_running(b, out)
    }

    /// The traced programs, while the cost is on the traced path.
    fn active(&self) -> Option<&Arc<Traced>> {
        if self.switched.get().is_some() {
            return None;
        }
        self.traced().1.as_ref()
    }

    /// One sentence on [`Task::cost_path`] for the user, naming the
    /// function and where it is defined.
    pub fn describe_cost_path(&self) -> String {
        let f = &self.objective;
        if let Some(said) = &self.check.borrow().report.switched {
            return said.clone();
        }
        match self.cost_path() {
            CostPath::Traced { instructions } => format!(
                "task `{}`: `{}` ({}) traced into {instructions} instructions, evaluated in Rust on every thread",
                self.spec.name, f.name, f.defined
            ),
            CostPath::PerState { reason } => format!(
                "task `{}`: `{}` ({}) is evaluated per state in LuaJIT, which is slower: it cannot be traced ({reason})",
                self.spec.name, f.name, f.defined
            ),
        }
    }

    /// Traces the running (and terminal) cost and checks the programs
    /// against the functions on probe states.
    fn trace(&self) -> std::result::Result<Traced, String> {
        let (no, nu) = (self.spec.obs_dim, self.spec.action_dim);
        let sign = match self.spec.objective {
            Objective::Cost => 1.0,
            Objective::Reward => -1.0,
        };
        let names = self.params.as_ref().map(|(_, n)| n.as_slice());
        let values = self.param_values.borrow().clone();
        let inputs = TraceInputs {
            host: &self.host,
            sign,
            obs_dim: no,
            action_dim: nu,
            names,
            values: &values,
        };
        let running = trace_fn(&inputs, &self.objective, false)?;
        let terminal = match &self.terminal {
            Some((f, _)) => Some(
                trace_fn(&inputs, f, true)
                    .map_err(|e| format!("terminal cost `{}`: {e}", f.name))?,
            ),
            None => None,
        };
        for k in 0..PROBES {
            let (obs, act, t) = self.probe(k);
            let traced = running.eval(&obs, &act, t).map_err(|e| e.to_string())?;
            let lua = self.raw(&self.objective, Some((&act, t)), &obs)?;
            if !agree(traced, sign * lua) {
                return Err(format!(
                    "the traced program gives {traced} where the function gives {} at s = {}, a = {}, t = {t}",
                    sign * lua,
                    fmt_vec(&obs),
                    fmt_vec(&act)
                ));
            }
            if let (Some(p), Some((f, _))) = (&terminal, &self.terminal) {
                let traced = p.eval(&obs, &[], 0).map_err(|e| e.to_string())?;
                let lua = self.raw(f, None, &obs)?;
                if !agree(traced, sign * lua) {
                    return Err(format!(
                        "terminal cost `{}`: the traced program gives {traced} where the function gives {} at s = {}",
                        f.name,
                        sign * lua,
                        fmt_vec(&obs)
                    ));
                }
            }
        }
        Ok(Traced {
            running,
            terminal,
            task: self.spec.name.clone(),
            obs_dim: no,
            action_dim: nu,
            sign,
            objective: Site::of(&self.objective),
            terminal_site: self.terminal.as_ref().map(|(f, _)| Site::of(f)),
        })
    }

    /// Probe k: a state, an action inside the bounds and a step, spread
    /// deterministically over the space.
    fn probe(&self, k: usize) -> (Vec<f64>, Vec<f64>, usize) {
        let kf = k as f64;
        let obs = (0..self.spec.obs_dim)
            .map(|i| 2.5 * (1.3 + 0.917 * kf + 2.113 * i as f64).sin())
            .collect();
        let act = (0..self.spec.action_dim)
            .map(|i| {
                let (lo, hi) = (self.spec.action_lo[i], self.spec.action_hi[i]);
                let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (-1.0, 1.0)
                };
                let u = 0.5 + 0.45 * (0.2 + 1.71 * kf + 0.53 * i as f64).sin();
                lo + (hi - lo) * u
            })
            .collect();
        (obs, act, k * k)
    }

    /// The user's function at one state as a number, whatever it is
    /// (non-finite included); an error or a non-number is the trace's reason.
    fn raw(
        &self,
        f: &UserFn,
        at: Option<(&[f64], usize)>,
        obs: &[f64],
    ) -> std::result::Result<f64, String> {
        let s = self.seq(obs).map_err(|e| e.to_string())?;
        let v: Value = match at {
            Some((a, t)) => {
                let a = self.seq(a).map_err(|e| e.to_string())?;
                self.call.call((f.f.clone(), s, a, t as f64))
            }
            None => self.call.call((f.f.clone(), s)),
        }
        .map_err(|e| {
            format!(
                "the function raised an error on a probe state: {}",
                f.err(e)
            )
        })?;
        match v {
            Value::Number(x) => Ok(x),
            Value::Integer(x) => Ok(x as f64),
            other => Err(format!(
                "the function returned {} on a probe state",
                describe(&other)
            )),
        }
    }

    /// Lets large batches run in parallel on replicas loaded from `recipe`.
    pub(crate) fn set_recipe(&mut self, recipe: Recipe) {
        self.recipe = Some(Arc::new(recipe));
    }

    /// Splits the batch by rollouts over rayon's threads; each thread
    /// evaluates its part on its own replica of the task (loaded once per
    /// thread). Costs must be pure functions of (s, a, t) for this to equal
    /// the serial result, as the docs require.
    fn running_parallel(
        &self,
        recipe: &Arc<Recipe>,
        b: &CostBatch<'_>,
        out: &mut [f64],
    ) -> Result<()> {
        use rayon::prelude::*;
        let threads = rayon::current_num_threads().max(1);
        let rows = b.rollouts.div_ceil(threads).max(1);
        let (h, no, nu) = (b.horizon, b.obs_dim, b.action_dim);
        // Each replica takes this task's parameters before its part.
        let params = self.params();
        let params = params.as_slice();
        out.par_chunks_mut(rows * h)
            .enumerate()
            .try_for_each(|(ci, o)| {
                let r0 = ci * rows;
                let m = o.len() / h;
                let sub = CostBatch {
                    obs: &b.obs[r0 * h * no..(r0 + m) * h * no],
                    actions: &b.actions[r0 * h * nu..(r0 + m) * h * nu],
                    rollouts: m,
                    horizon: h,
                    obs_dim: no,
                    action_dim: nu,
                };
                REPLICAS.with(|cell| {
                    let mut map = cell.borrow_mut();
                    let t = match map.entry(recipe.id) {
                        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::hash_map::Entry::Vacant(e) => e.insert(recipe.load()?),
                    };
                    t.set_params(params)?;
                    t.running_serial(&sub, o)
                })
            })
    }

    /// The task's validated description.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    fn check_len(&self, what: &str, expected: usize, got: usize) -> Result<()> {
        check_len_of(&self.spec.name, what, expected, got)
    }

    fn bad_return(&self, f: &UserFn, v: &Value, expected: &str, at: String) -> ScriptError {
        bad_return_at(&f.defined, f.name, v, expected, at)
    }

    fn call_number(
        &self,
        f: &UserFn,
        args: impl mlua::IntoLuaMulti,
        at: impl Fn() -> String,
    ) -> Result<f64> {
        let v: Value = self.call.call((f.f.clone(), args)).map_err(|e| f.err(e))?;
        match v {
            Value::Number(x) if x.is_finite() => Ok(x),
            Value::Integer(x) => Ok(x as f64),
            other => Err(self.bad_return(
                f,
                &other,
                "a finite number",
                format!("{}; per state in LuaJIT", at()),
            )),
        }
    }

    fn seq(&self, v: &[f64]) -> Result<mlua::Table> {
        self.host
            .lua()
            .create_sequence_from(v.iter().copied())
            .map_err(ScriptError::Lua)
    }

    /// The user's per-state function at one state: `cost(s, a, t)` or `reward(s, a, t)`, as written.
    fn objective_at(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64> {
        self.check_len("observation length", self.spec.obs_dim, obs.len())?;
        self.check_len("action length", self.spec.action_dim, action.len())?;
        let (s, a) = (self.seq(obs)?, self.seq(action)?);
        self.call_number(&self.objective, (s, a, t as f64), || {
            format!("at s = {}, a = {}, t = {t}", fmt_vec(obs), fmt_vec(action))
        })
    }

    /// Cost c(s, a, t) of one transition (−reward if the task gives a reward).
    pub fn cost(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64> {
        let v = self.objective_at(obs, action, t)?;
        Ok(match self.spec.objective {
            Objective::Cost => v,
            Objective::Reward => -v,
        })
    }

    /// Reward r(s, a, t) of one transition on the plant (−cost if the task gives a cost).
    /// `t` is the 0-based step index in the episode.
    pub fn reward(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64> {
        if let Some(f) = &self.score {
            // The fixed yardstick: the score, not the (tuned) cost.
            self.check_len("observation length", self.spec.obs_dim, obs.len())?;
            self.check_len("action length", self.spec.action_dim, action.len())?;
            let (s, a) = (self.seq(obs)?, self.seq(action)?);
            return self.call_number(f, (s, a, t as f64), || {
                format!("at s = {}, a = {}, t = {t}", fmt_vec(obs), fmt_vec(action))
            });
        }
        Ok(-self.cost(obs, action, t)?)
    }

    /// The task's parameters in force, in [`TaskSpec::params`]' order.
    pub fn params(&self) -> Vec<f64> {
        self.param_values.borrow().clone()
    }

    /// Sets the task's parameters (`p`) for the episodes that follow: one
    /// value per [`TaskSpec::params`] entry, each finite. The traced
    /// program reads them as inputs, so nothing is traced again.
    pub fn set_params(&self, values: &[f64]) -> Result<()> {
        self.check_len("task parameters", self.spec.params.len(), values.len())?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(ScriptError::BadParam {
                task: self.spec.name.clone(),
                name: self.spec.params[i].0.clone(),
                value: values[i],
            });
        }
        if *self.param_values.borrow() == values {
            return Ok(());
        }
        if let Some((vals, names)) = &self.params {
            let set: Function = self
                .host
                .prelude()
                .get("set_params")
                .map_err(ScriptError::Lua)?;
            set.call::<()>((vals.clone(), names.clone(), values.to_vec()))
                .map_err(ScriptError::Lua)?;
        }
        if let Some((_, Some(t))) = self.traced.get() {
            t.set_params(values)?;
        }
        *self.param_values.borrow_mut() = values.to_vec();
        Ok(())
    }

    /// Terminal cost φ(s) (−terminal reward for a reward task); 0 without `terminal`.
    pub fn terminal_cost(&self, obs: &[f64]) -> Result<f64> {
        let Some((f, _)) = &self.terminal else {
            return Ok(0.0);
        };
        self.check_len("observation length", self.spec.obs_dim, obs.len())?;
        let s = self.seq(obs)?;
        let v = self.call_number(f, s, || format!("at s = {}", fmt_vec(obs)))?;
        Ok(match self.spec.objective {
            Objective::Cost => v,
            Objective::Reward => -v,
        })
    }

    /// Whether the episode ends at `obs`; false without `done`.
    pub fn done(&self, obs: &[f64]) -> Result<bool> {
        let Some(f) = &self.done else {
            return Ok(false);
        };
        self.check_len("observation length", self.spec.obs_dim, obs.len())?;
        let s = self.seq(obs)?;
        let v: Value = self.call.call((f.f.clone(), s)).map_err(|e| f.err(e))?;
        match v {
            Value::Boolean(b) => Ok(b),
            other => Err(self.bad_return(
                f,
                &other,
                "true or false",
                format!("at s = {}", fmt_vec(obs)),
            )),
        }
    }

    fn batch_error(
        &self,
        f: &UserFn,
        v: &Value,
        k: usize,
        obs: &[f64],
        no: usize,
        act: Option<(&[f64], usize, usize)>,
    ) -> ScriptError {
        let at = format!("{}; per state in LuaJIT", batch_at(k, obs, no, act));
        self.bad_return(f, v, "a finite number", at)
    }

    fn running_batch(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<()> {
        let n = b.rollouts * b.horizon;
        if let Some(r) = &self.recipe {
            if n >= PARALLEL_MIN && b.rollouts > 1 && rayon::current_num_threads() > 1 {
                self.check_len("batch observation length", self.spec.obs_dim, b.obs_dim)?;
                self.check_len("batch action length", self.spec.action_dim, b.action_dim)?;
                self.check_len("batch observations", n * b.obs_dim, b.obs.len())?;
                self.check_len("batch actions", n * b.action_dim, b.actions.len())?;
                self.check_len("running cost output", n, out.len())?;
                return self.running_parallel(r, b, out);
            }
        }
        self.running_serial(b, out)
    }

    fn running_serial(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<()> {
        let n = b.rollouts * b.horizon;
        self.check_len("batch observation length", self.spec.obs_dim, b.obs_dim)?;
        self.check_len("batch action length", self.spec.action_dim, b.action_dim)?;
        self.check_len("batch observations", n * b.obs_dim, b.obs.len())?;
        self.check_len("batch actions", n * b.action_dim, b.actions.len())?;
        self.check_len("running cost output", n, out.len())?;
        if n == 0 {
            return Ok(());
        }
        // The prelude only reads through the first two pointers and writes
        // `n` doubles through the third; all three outlive the call.
        let (po, pa, pout) = (
            LightUserData(b.obs.as_ptr() as *mut c_void),
            LightUserData(b.actions.as_ptr() as *mut c_void),
            LightUserData(out.as_mut_ptr() as *mut c_void),
        );
        let (k, v): (Option<f64>, Value) = self
            .running
            .call((po, pa, pout, b.rollouts as f64, b.horizon as f64))
            .map_err(|e| self.objective.err(e))?;
        if let Some(k) = k {
            return Err(self.batch_error(
                &self.objective,
                &v,
                k as usize,
                b.obs,
                b.obs_dim,
                Some((b.actions, b.action_dim, b.horizon)),
            ));
        }
        Ok(())
    }

    fn terminal_batch(&self, last: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<()> {
        let Some((f, batch)) = &self.terminal else {
            out.iter_mut().for_each(|c| *c = 0.0);
            return Ok(());
        };
        self.check_len("terminal observation length", self.spec.obs_dim, obs_dim)?;
        self.check_len("terminal observations", out.len() * obs_dim, last.len())?;
        if out.is_empty() {
            return Ok(());
        }
        let (po, pout) = (
            LightUserData(last.as_ptr() as *mut c_void),
            LightUserData(out.as_mut_ptr() as *mut c_void),
        );
        let (k, v): (Option<f64>, Value) = batch
            .call((po, pout, out.len() as f64))
            .map_err(|e| f.err(e))?;
        if let Some(k) = k {
            return Err(self.batch_error(f, &v, k as usize, last, obs_dim, None));
        }
        Ok(())
    }
}

impl Task {
    /// LuaJIT's running costs of `b` (the per-state loop, non-finite values
    /// kept): what a traced program is checked against.
    fn lua_running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<()> {
        let (po, pa, pout) = (
            LightUserData(b.obs.as_ptr() as *mut c_void),
            LightUserData(b.actions.as_ptr() as *mut c_void),
            LightUserData(out.as_mut_ptr() as *mut c_void),
        );
        // Read and written as in running_serial; the caller checked the shapes.
        let (k, v): (Option<f64>, Value) = self
            .running_raw
            .call((po, pa, pout, b.rollouts as f64, b.horizon as f64))
            .map_err(|e| self.objective.err(e))?;
        if let Some(k) = k {
            return Err(self.batch_error(
                &self.objective,
                &v,
                k as usize,
                b.obs,
                b.obs_dim,
                Some((b.actions, b.action_dim, b.horizon)),
            ));
        }
        Ok(())
    }

    /// LuaJIT's terminal costs of `last` (non-finite values kept).
    fn lua_terminal(&self, last: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<()> {
        let (Some((f, _)), Some(raw)) = (&self.terminal, &self.terminal_raw) else {
            out.iter_mut().for_each(|c| *c = 0.0);
            return Ok(());
        };
        let (po, pout) = (
            LightUserData(last.as_ptr() as *mut c_void),
            LightUserData(out.as_mut_ptr() as *mut c_void),
        );
        let (k, v): (Option<f64>, Value) = raw
            .call((po, pout, out.len() as f64))
            .map_err(|e| f.err(e))?;
        if let Some(k) = k {
            return Err(self.batch_error(f, &v, k as usize, last, obs_dim, None));
        }
        Ok(())
    }

    /// Leaves the traced path for the rest of the run, saying why where
    /// the run looks (the check's report and [`take_cost_switches`]).
    fn switch(&self, why: String) {
        let f = &self.objective;
        let reason = format!(
            "{why}; from then on it is evaluated per state in LuaJIT (check {} of the run)",
            self.check.borrow().report.checks
        );
        let said = format!(
            "task `{}`: `{}` ({}) left its traced program for the per-state path in LuaJIT: {reason}",
            self.spec.name, f.name, f.defined
        );
        self.check.borrow_mut().report.switched = Some(said.clone());
        let _ = self.switched.set(CostPath::PerState { reason });
        switches().0.push(said);
    }

    /// The rollouts a sampled check compares: [`CHECK_ROWS`] of them,
    /// different ones each time.
    fn sample_rows(&self, m: usize) -> Vec<usize> {
        let c = self.check.borrow().report.checks as usize;
        let mut rows: Vec<usize> = (0..CHECK_ROWS.min(m))
            .map(|i| (c.wrapping_mul(40503) + i * m.div_ceil(CHECK_ROWS)) % m)
            .collect();
        rows.dedup();
        rows
    }

    /// The traced running cost of `b`, compared with LuaJIT on every
    /// rollout (`whole`) or a sample, and on every state where the program
    /// is not finite. On a difference the cost switches to the per-state
    /// path, which then gives the values.
    fn checked_running(
        &self,
        t: &Traced,
        b: &CostBatch<'_>,
        out: &mut [f64],
        whole: bool,
    ) -> Result<(), BoxError> {
        t.values(b, out)?;
        let (m, h) = (b.rollouts, b.horizon);
        if out.is_empty() || h == 0 {
            return Ok(());
        }
        let (no, nu) = (b.obs_dim, b.action_dim);
        let mut rows = if whole {
            (0..m).collect()
        } else {
            self.sample_rows(m)
        };
        let mut taken = vec![false; m];
        rows.iter().for_each(|&j| taken[j] = true);
        for (k, c) in out.iter().enumerate() {
            if !c.is_finite() && !taken[k / h] {
                taken[k / h] = true;
                rows.push(k / h);
            }
        }
        let mut lua = vec![0.0; if whole { m * h } else { h }];
        if whole {
            self.lua_running(b, &mut lua).map_err(box_err)?;
        }
        for &j in &rows {
            let sub = CostBatch {
                obs: &b.obs[j * h * no..(j + 1) * h * no],
                actions: &b.actions[j * h * nu..(j + 1) * h * nu],
                rollouts: 1,
                ..*b
            };
            let row = if whole {
                &lua[j * h..(j + 1) * h]
            } else {
                self.lua_running(&sub, &mut lua).map_err(box_err)?;
                &lua[..]
            };
            for (i, &lua_k) in row.iter().enumerate() {
                let k = j * h + i;
                if !agree(out[k], lua_k) {
                    let at = batch_at(k, b.obs, no, Some((b.actions, nu, h)));
                    self.switch(format!(
                        "its traced program gave {} where LuaJIT gives {} {at}",
                        t.sign * out[k],
                        t.sign * lua_k
                    ));
                    return self.running_batch(b, out).map_err(box_err);
                }
            }
        }
        {
            let mut c = self.check.borrow_mut();
            c.report.checks += 1;
            c.report.states += (rows.len() * h) as u64;
        }
        if let Some(k) = out.iter().position(|c| !c.is_finite()) {
            let at = batch_at(k, b.obs, no, Some((b.actions, nu, h)));
            return Err(t.bad(&t.objective, out[k], at, true));
        }
        Ok(())
    }

    /// The traced terminal cost compared with LuaJIT on every rollout.
    fn checked_terminal(
        &self,
        t: &Traced,
        last: &[f64],
        obs_dim: usize,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        let (Some(p), Some(site)) = (&t.terminal, &t.terminal_site) else {
            out.iter_mut().for_each(|c| *c = 0.0);
            return Ok(());
        };
        t.check_terminal_shape(last, obs_dim, out)?;
        p.terminal(last, out)?;
        let mut lua = vec![0.0; out.len()];
        self.lua_terminal(last, obs_dim, &mut lua)
            .map_err(box_err)?;
        for k in 0..out.len() {
            if !agree(out[k], lua[k]) {
                let at = batch_at(k, last, obs_dim, None);
                self.switch(format!(
                    "its traced terminal cost `{}` gave {} where LuaJIT gives {} {at}",
                    site.name,
                    t.sign * out[k],
                    t.sign * lua[k]
                ));
                return self.terminal_batch(last, obs_dim, out).map_err(box_err);
            }
        }
        self.check.borrow_mut().report.states += out.len() as u64;
        if let Some(k) = out.iter().position(|c| !c.is_finite()) {
            return Err(t.bad(site, out[k], batch_at(k, last, obs_dim, None), true));
        }
        Ok(())
    }
}

fn box_err(e: ScriptError) -> BoxError {
    Box::new(e)
}

impl Cost for Task {
    fn set_params(&self, values: &[f64]) -> Result<(), BoxError> {
        Task::set_params(self, values).map_err(box_err)
    }

    fn running(&self, batch: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        let Some(t) = self.active() else {
            return self.running_batch(batch, out).map_err(box_err);
        };
        let (first, due) = {
            let c = self.check.borrow();
            (!c.running_checked, c.running_due)
        };
        if !first && !due {
            return t.running(batch, out);
        }
        {
            let mut c = self.check.borrow_mut();
            c.running_checked = true;
            c.running_due = false;
            if first {
                let terminal = t.terminal.is_some();
                c.report.every = check_period(batch.rollouts, batch.horizon, terminal);
            }
        }
        self.checked_running(t, batch, out, first)
    }

    fn terminal(&self, last_obs: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<(), BoxError> {
        let Some(t) = self.active() else {
            return self.terminal_batch(last_obs, obs_dim, out).map_err(box_err);
        };
        let (first, due) = {
            let c = self.check.borrow();
            (!c.terminal_checked, c.terminal_due)
        };
        if !first && !due {
            return t.terminal(last_obs, obs_dim, out);
        }
        {
            let mut c = self.check.borrow_mut();
            c.terminal_checked = true;
            c.terminal_due = false;
        }
        self.checked_terminal(t, last_obs, obs_dim, out)
    }

    /// The traced program, except for the batches that are checked
    /// against LuaJIT (the first, then one in [`check_period`]): MPPI gives
    /// those whole to [`Cost::running`] on this thread, where LuaJIT is.
    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        let t = self.active()?;
        let mut c = self.check.borrow_mut();
        let terminal = t.terminal.is_some();
        if !c.running_checked
            || c.running_due
            || (terminal && (!c.terminal_checked || c.terminal_due))
        {
            return None;
        }
        c.since += 1;
        if c.since >= c.report.every.max(1) {
            c.since = 0;
            c.running_due = true;
            c.terminal_due = terminal;
            return None;
        }
        Some(t.as_ref() as &(dyn Cost + Sync))
    }
}

/// How MPPI evaluates a task's cost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CostPath {
    /// Traced into a program of this many instructions
    /// ([`hetbo_mppi::expr::Program`]), evaluated in Rust on every thread
    /// inside MPPI's fused block pass.
    Traced {
        /// Instructions of the running cost's program.
        instructions: usize,
    },
    /// Evaluated per state in LuaJIT, in one call per batch.
    PerState {
        /// Why the cost could not be traced, with the user's line where
        /// there is one.
        reason: String,
    },
}

/// Probe states on which a traced program must give the function's values.
const PROBES: usize = 24;

/// Traced and function values agree: to 10⁻⁹ of the value (the traced sine
/// and cosine are within a few units in the last place of LuaJIT's), or
/// both the same non-finite value.
fn agree(traced: f64, lua: f64) -> bool {
    if !traced.is_finite() || !lua.is_finite() {
        return traced == lua || (traced.is_nan() && lua.is_nan());
    }
    (traced - lua).abs() <= 1e-9 * lua.abs().max(1.0)
}

/// A user function's name and definition site, for messages from threads
/// that cannot hold its Lua value.
#[derive(Debug, Clone)]
struct Site {
    name: &'static str,
    defined: String,
}

impl Site {
    fn of(f: &UserFn) -> Self {
        Self {
            name: f.name,
            defined: f.defined.clone(),
        }
    }
}

/// A task's cost as traced programs: plain data, so every thread evaluates
/// it, and the errors are those of the per-state path.
#[derive(Debug)]
struct Traced {
    running: Program,
    terminal: Option<Program>,
    task: String,
    obs_dim: usize,
    action_dim: usize,
    /// 1 for a cost, −1 for a reward: the programs' values are costs.
    sign: f64,
    objective: Site,
    terminal_site: Option<Site>,
}

impl Traced {
    /// The task parameters' values for both programs.
    fn set_params(&self, values: &[f64]) -> Result<()> {
        let bad = |e: hetbo_mppi::MppiError| ScriptError::Cost(Arc::new(e));
        self.running.set_params(values).map_err(bad)?;
        if let Some(t) = &self.terminal {
            t.set_params(values).map_err(bad)?;
        }
        Ok(())
    }

    /// A non-finite value of a program, named as the per-state path names
    /// it, and saying it came from the traced program (and whether LuaJIT
    /// was asked and gives the same there).
    fn bad(&self, site: &Site, value: f64, at: String, confirmed: bool) -> BoxError {
        // The user's own value, as the per-state path reports it.
        let v = Value::Number(self.sign * value);
        let path = if confirmed {
            "its traced program, and LuaJIT gives the same"
        } else {
            "its traced program"
        };
        Box::new(bad_return_at(
            &site.defined,
            site.name,
            &v,
            "a finite number",
            format!("{at}; {path}"),
        ))
    }

    fn check_terminal_shape(
        &self,
        last: &[f64],
        obs_dim: usize,
        out: &[f64],
    ) -> Result<(), BoxError> {
        check_len_of(
            &self.task,
            "terminal observation length",
            self.obs_dim,
            obs_dim,
        )?;
        check_len_of(
            &self.task,
            "terminal observations",
            out.len() * obs_dim,
            last.len(),
        )?;
        Ok(())
    }

    /// The program's running costs of `b`, whatever they are.
    fn values(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        let n = b.rollouts * b.horizon;
        let task = &self.task;
        check_len_of(task, "batch observation length", self.obs_dim, b.obs_dim)?;
        check_len_of(task, "batch action length", self.action_dim, b.action_dim)?;
        check_len_of(task, "batch observations", n * b.obs_dim, b.obs.len())?;
        check_len_of(task, "batch actions", n * b.action_dim, b.actions.len())?;
        check_len_of(task, "running cost output", n, out.len())?;
        if n >= PARALLEL_MIN && b.rollouts > 1 && rayon::current_thread_index().is_none() {
            // A whole batch (a remote model's): split over rayon's threads.
            // Inside MPPI's block pass a block is already one thread's share.
            use rayon::prelude::*;
            let (h, no, nu) = (b.horizon, b.obs_dim, b.action_dim);
            let rows = b.rollouts.div_ceil(4 * rayon::current_num_threads()).max(1);
            out.par_chunks_mut(rows * h)
                .enumerate()
                .try_for_each(|(ci, o)| {
                    let (r0, m) = (ci * rows, o.len() / h);
                    let sub = CostBatch {
                        obs: &b.obs[r0 * h * no..(r0 + m) * h * no],
                        actions: &b.actions[r0 * h * nu..(r0 + m) * h * nu],
                        rollouts: m,
                        ..*b
                    };
                    self.running.running(&sub, o)
                })?;
        } else {
            self.running.running(b, out)?;
        }
        Ok(())
    }
}

impl Cost for Traced {
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        self.values(b, out)?;
        if let Some(k) = out.iter().position(|c| !c.is_finite()) {
            let at = batch_at(
                k,
                b.obs,
                b.obs_dim,
                Some((b.actions, b.action_dim, b.horizon)),
            );
            return Err(self.bad(&self.objective, out[k], at, false));
        }
        Ok(())
    }

    fn terminal(&self, last: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<(), BoxError> {
        let (Some(p), Some(site)) = (&self.terminal, &self.terminal_site) else {
            out.iter_mut().for_each(|c| *c = 0.0);
            return Ok(());
        };
        self.check_terminal_shape(last, obs_dim, out)?;
        p.terminal(last, out)?;
        if let Some(k) = out.iter().position(|c| !c.is_finite()) {
            return Err(self.bad(site, out[k], batch_at(k, last, obs_dim, None), false));
        }
        Ok(())
    }

    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        Some(self)
    }

    fn row_cost(&self) -> Option<hetbo_mppi::RowCost<'_>> {
        // Only where the values it reports on are not needed: a non-finite
        // sum sends MPPI back to `running`, which names the state.
        Some(hetbo_mppi::RowCost::Program(&self.running))
    }
}

/// What a task's functions are traced with: its shapes, the sign that
/// makes a reward a cost, and its parameters (names and values), the same
/// for the running and the terminal cost.
struct TraceInputs<'a> {
    host: &'a Host,
    sign: f64,
    obs_dim: usize,
    action_dim: usize,
    names: Option<&'a [String]>,
    values: &'a [f64],
}

/// Runs the prelude's tracer on `f` (the terminal cost when `terminal`:
/// no action, no t) and decodes its instructions.
fn trace_fn(
    inputs: &TraceInputs<'_>,
    f: &UserFn,
    terminal: bool,
) -> std::result::Result<Program, String> {
    let TraceInputs {
        host,
        sign,
        obs_dim: no,
        action_dim,
        names,
        values,
    } = *inputs;
    let nu = if terminal { 0 } else { action_dim };
    let trace: Function = host
        .prelude()
        .get("trace")
        .map_err(|e| format!("Lua host: {e}"))?;
    // The function as written, with the parameters as inputs (`p`).
    let names = names.map(|n| n.to_vec());
    let (prog, why): (Option<mlua::Table>, Option<String>) = trace
        .call((f.user.clone(), no, nu, sign, terminal, names))
        .map_err(|e| format!("Lua host: {e}"))?;
    let Some(prog) = prog else {
        return Err(why.unwrap_or_else(|| "the tracer gave no reason".into()));
    };
    let words: Vec<f64> = prog
        .sequence_values::<f64>()
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("Lua host: trace: {e}"))?;
    let ops = decode(&words)?;
    Program::with_params(ops, no, nu, values).map_err(|e| e.to_string())
}

/// The prelude's four-number instructions as [`Op`]s (codes in prelude.lua).
fn decode(words: &[f64]) -> std::result::Result<Vec<Op>, String> {
    if !words.len().is_multiple_of(4) {
        return Err(format!("Lua host: a trace of {} numbers", words.len()));
    }
    let index = |x: f64| -> std::result::Result<usize, String> {
        if x >= 0.0 && x.fract() == 0.0 && x < 1e9 {
            Ok(x as usize)
        } else {
            Err(format!("Lua host: trace operand {x}"))
        }
    };
    let code = |x: f64, n: usize| -> std::result::Result<usize, String> {
        let i = index(x)?;
        if (1..=n).contains(&i) {
            Ok(i - 1)
        } else {
            Err(format!("Lua host: trace code {x}"))
        }
    };
    words
        .chunks_exact(4)
        .map(|w| {
            Ok(match w[0] as i64 {
                1 => Op::Obs(index(w[1])?),
                2 => Op::Act(index(w[1])?),
                3 => Op::Time,
                4 => Op::Const(w[1]),
                5 => Op::Unary(Unary::ALL[code(w[1], Unary::ALL.len())?], index(w[2])?),
                6 => Op::Binary(
                    Binary::ALL[code(w[1], Binary::ALL.len())?],
                    index(w[2])?,
                    index(w[3])?,
                ),
                7 => Op::Param(index(w[1])?),
                k => return Err(format!("Lua host: trace instruction kind {k}")),
            })
        })
        .collect()
}

/// A noise feature map φ(x) written as a Lua function returning an array.
#[derive(Clone)]
pub struct LuaFeatureMap {
    host: Host,
    f: UserFn,
    call: Function,
    dim: usize,
    x_dim: usize,
}

impl std::fmt::Debug for LuaFeatureMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LuaFeatureMap")
            .field("defined", &self.f.defined)
            .field("dim", &self.dim)
            .finish()
    }
}

impl LuaFeatureMap {
    /// Wraps `f`, measuring its output length at `probe` (a point of the space).
    pub(crate) fn new(host: &Host, f: UserFn, probe: &[f64]) -> Result<Self> {
        let call: Function = host.prelude().get("call").map_err(ScriptError::Lua)?;
        let mut m = Self {
            host: host.clone(),
            f,
            call,
            dim: 0,
            x_dim: probe.len(),
        };
        let v = m.values(probe)?;
        if v.is_empty() {
            return Err(ScriptError::Runtime {
                location: m.f.defined.clone(),
                function: m.f.name.into(),
                message: "returned an empty array; a feature map needs at least one feature".into(),
            });
        }
        m.dim = v.len();
        Ok(m)
    }

    /// Where the function is defined.
    pub fn defined(&self) -> &str {
        &self.f.defined
    }

    fn values(&self, x: &[f64]) -> Result<Vec<f64>> {
        let bad = |msg: String| ScriptError::Runtime {
            location: self.f.defined.clone(),
            function: self.f.name.into(),
            message: format!("{msg} (at x = {})", fmt_vec(x)),
        };
        if x.len() != self.x_dim {
            return Err(ScriptError::Dim {
                what: "feature map input".into(),
                expected: self.x_dim,
                got: x.len(),
            });
        }
        let t = self
            .host
            .lua()
            .create_sequence_from(x.iter().copied())
            .map_err(ScriptError::Lua)?;
        let v: Value = self
            .call
            .call((self.f.f.clone(), t))
            .map_err(|e| self.f.err(e))?;
        let Value::Table(t) = v else {
            return Err(bad(format!(
                "returned {}, expected an array of numbers",
                describe(&v)
            )));
        };
        let mut out = Vec::new();
        for (i, e) in t.sequence_values::<Value>().enumerate() {
            let e = e.map_err(ScriptError::Lua)?;
            match e {
                Value::Number(x) if x.is_finite() => out.push(x),
                Value::Integer(x) => out.push(x as f64),
                other => {
                    return Err(bad(format!(
                        "element {} is {}, expected a finite number",
                        i + 1,
                        describe(&other)
                    )))
                }
            }
        }
        Ok(out)
    }
}

impl hetbo_gp::FeatureMap for LuaFeatureMap {
    fn dim(&self) -> usize {
        self.dim
    }

    fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<(), hetbo_gp::BoxError> {
        let v = self
            .values(x)
            .map_err(|e| Box::new(e) as hetbo_gp::BoxError)?;
        if v.len() != self.dim || out.len() != self.dim {
            let e = ScriptError::Runtime {
                location: self.f.defined.clone(),
                function: self.f.name.into(),
                message: format!(
                    "returned {} features, but it returned {} before (output has room for {})",
                    v.len(),
                    self.dim,
                    out.len()
                ),
            };
            return Err(Box::new(e));
        }
        out.copy_from_slice(&v);
        Ok(())
    }
}
