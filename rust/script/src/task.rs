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
    pub(crate) f: Function,
    pub(crate) name: &'static str,
    pub(crate) defined: String,
}

impl UserFn {
    pub(crate) fn new(host: &Host, f: Function, name: &'static str) -> Result<Self> {
        let defined: Function = host
            .prelude()
            .get("defined")
            .map_err(|e| ScriptError::Host(e.to_string()))?;
        let (file, line): (String, i64) = defined
            .call(f.clone())
            .map_err(|e| ScriptError::Host(e.to_string()))?;
        Ok(Self {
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
    running: Function,
    terminal: Option<(UserFn, Function)>,
    done: Option<UserFn>,
    call: Function,
    recipe: Option<Arc<Recipe>>,
    /// Whether to trace the cost (`trace = false` in task{…} says no).
    trace: bool,
    /// The trace, made at first need: the first batch, or the first
    /// question of how the cost is evaluated.
    traced: OnceCell<(CostPath, Option<Arc<Traced>>)>,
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
        objective: UserFn,
        terminal: Option<UserFn>,
        done: Option<UserFn>,
        trace: bool,
    ) -> Result<Self> {
        let p = host.prelude();
        let h = |e: mlua::Error| ScriptError::Host(e.to_string());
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
        let call: Function = p.get("call").map_err(h)?;
        Ok(Self {
            spec,
            host: host.clone(),
            objective,
            running,
            terminal,
            done,
            call,
            recipe: None,
            trace,
            traced: OnceCell::new(),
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
        &self.traced().0
    }

    /// One sentence on [`Task::cost_path`] for the user, naming the
    /// function and where it is defined.
    pub fn describe_cost_path(&self) -> String {
        let f = &self.objective;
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
        let running = trace_fn(&self.host, &self.objective, sign, no, nu, false)?;
        let terminal = match &self.terminal {
            Some((f, _)) => Some(
                trace_fn(&self.host, f, sign, no, 0, true)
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
            other => Err(self.bad_return(f, &other, "a finite number", at())),
        }
    }

    fn seq(&self, v: &[f64]) -> Result<mlua::Table> {
        self.host
            .lua()
            .create_sequence_from(v.iter().copied())
            .map_err(|e| ScriptError::Host(e.to_string()))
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
        Ok(-self.cost(obs, action, t)?)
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
        self.bad_return(f, v, "a finite number", batch_at(k, obs, no, act))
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

impl Cost for Task {
    fn running(&self, batch: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        if let Some(t) = &self.traced().1 {
            return t.running(batch, out);
        }
        self.running_batch(batch, out)
            .map_err(|e| Box::new(e) as BoxError)
    }

    fn terminal(&self, last_obs: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<(), BoxError> {
        if let Some(t) = &self.traced().1 {
            return t.terminal(last_obs, obs_dim, out);
        }
        self.terminal_batch(last_obs, obs_dim, out)
            .map_err(|e| Box::new(e) as BoxError)
    }

    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        self.traced().1.as_deref().map(|t| t as &(dyn Cost + Sync))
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
    fn bad(&self, site: &Site, value: f64, at: String) -> BoxError {
        // The user's own value, as the per-state path reports it.
        let v = Value::Number(self.sign * value);
        Box::new(bad_return_at(
            &site.defined,
            site.name,
            &v,
            "a finite number",
            at,
        ))
    }
}

impl Cost for Traced {
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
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
        if let Some(k) = out.iter().position(|c| !c.is_finite()) {
            let at = batch_at(
                k,
                b.obs,
                b.obs_dim,
                Some((b.actions, b.action_dim, b.horizon)),
            );
            return Err(self.bad(&self.objective, out[k], at));
        }
        Ok(())
    }

    fn terminal(&self, last: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<(), BoxError> {
        let (Some(p), Some(site)) = (&self.terminal, &self.terminal_site) else {
            out.iter_mut().for_each(|c| *c = 0.0);
            return Ok(());
        };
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
        p.terminal(last, out)?;
        if let Some(k) = out.iter().position(|c| !c.is_finite()) {
            return Err(self.bad(site, out[k], batch_at(k, last, obs_dim, None)));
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

/// Runs the prelude's tracer on `f` and decodes its instructions.
fn trace_fn(
    host: &Host,
    f: &UserFn,
    sign: f64,
    no: usize,
    nu: usize,
    terminal: bool,
) -> std::result::Result<Program, String> {
    let trace: Function = host
        .prelude()
        .get("trace")
        .map_err(|e| format!("Lua host: {e}"))?;
    let (prog, why): (Option<mlua::Table>, Option<String>) = trace
        .call((f.f.clone(), no, nu, sign, terminal))
        .map_err(|e| format!("Lua host: {e}"))?;
    let Some(prog) = prog else {
        return Err(why.unwrap_or_else(|| "the tracer gave no reason".into()));
    };
    let words: Vec<f64> = prog
        .sequence_values::<f64>()
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("Lua host: trace: {e}"))?;
    let ops = decode(&words)?;
    Program::new(ops, no, nu).map_err(|e| e.to_string())
}

/// The prelude's four-number instructions as [`Op`]s (codes in prelude.lua).
fn decode(words: &[f64]) -> std::result::Result<Vec<Op>, String> {
    if words.len() % 4 != 0 {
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
        let call: Function = host
            .prelude()
            .get("call")
            .map_err(|e| ScriptError::Host(e.to_string()))?;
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
            .map_err(|e| ScriptError::Host(e.to_string()))?;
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
            let e = e.map_err(|e| ScriptError::Host(e.to_string()))?;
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
