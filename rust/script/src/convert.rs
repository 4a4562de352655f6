//! Lua tables → validated spec types. Every key is accounted for: an unknown
//! key is an error naming it and the `file:line` of its constructor.
//!
//! Tuner tables are read by serde into hetbo-opt's configuration: their
//! keys are its fields (and aliases), their defaults its defaults. What is
//! done here is only what serde cannot do: find the line of a table and of
//! a key, suggest a field for a misspelt key, and put the values a script
//! writes with constructors (`ucb(1.2)`, `poly(3)`, a Lua φ(x), a prior's
//! data file) into serde's shape.

mod risk;

use crate::error::{Result, ScriptError};
use crate::host::Host;
use crate::spec::*;
use crate::task::{LuaFeatureMap, Task, UserFn};
use hetbo_mppi::Model;
use hetbo_opt::{
    field_names, Acquisition, BoConfig, CmaEsConfig, FitConfig, GridConfig, NoiseConfig,
    RandomConfig, TunerConfig, NAMED,
};
use mlua::{Function, Table, Value};
use serde_json::Value as Json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// Hyper-parameter names accepted in `bo{ priors = {…} }`.
const PRIOR_KEYS: [&str; 6] = ["signal", "lengthscale", "noise", "z", "beta", "zeta"];

/// A constructor table being read: tracks which keys were used.
struct Obj {
    t: Table,
    kind: String,
    origin: Origin,
    /// Source of the file the constructor was called in, to find key lines.
    src: Option<Rc<str>>,
}

fn lev(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

fn type_of(v: &Value) -> String {
    match v {
        Value::Number(_) | Value::Integer(_) => "a number".into(),
        Value::String(s) => format!("the string \"{}\"", s.to_string_lossy()),
        Value::Boolean(b) => format!("{b}"),
        Value::Nil => "nil".into(),
        Value::Table(_) => "a table".into(),
        Value::Function(_) => "a function".into(),
        other => format!("a {}", other.type_name()),
    }
}

impl Obj {
    fn ctx(&self, key: &str) -> String {
        if key.is_empty() {
            format!("{}{{…}}", self.kind)
        } else {
            format!("{}{{…}}.{}", self.kind, key)
        }
    }

    /// `file:line` of `key` (its first segment: `options.env` → `options`)
    /// as written in this constructor call; the call's own line when the
    /// key is not found there (a key set from a variable, a plain table).
    fn location(&self, key: &str) -> String {
        let head = key.split(['.', '[']).next().unwrap_or_default();
        let line = match &self.src {
            Some(src) if !head.is_empty() => {
                crate::host::key_line(src, self.origin.line, &self.kind, head)
            }
            _ => None,
        };
        Origin {
            file: self.origin.file.clone(),
            line: line.unwrap_or(self.origin.line),
        }
        .to_string()
    }

    fn err(&self, key: &str, message: impl Into<String>) -> ScriptError {
        ScriptError::Config {
            location: self.location(key),
            context: self.ctx(key),
            message: message.into(),
        }
    }

    fn raw(&mut self, key: &str) -> Result<Value> {
        self.t.raw_get(key).map_err(ScriptError::Lua)
    }

    fn opt(&mut self, key: &str) -> Result<Option<Value>> {
        let v = self.raw(key)?;
        Ok(if v.is_nil() { None } else { Some(v) })
    }

    fn req(&mut self, key: &str) -> Result<Value> {
        match self.opt(key)? {
            Some(v) => Ok(v),
            None => Err(self.err(key, "is required")),
        }
    }

    /// Every key of the table must be one of `known`: checked as soon as a
    /// table is opened, so that a typo is reported before anything it
    /// causes (a missing key).
    fn check_keys(&self, known: &[&str]) -> Result<()> {
        for pair in self.t.pairs::<Value, Value>() {
            let (k, _) = pair?;
            let name = match &k {
                Value::String(s) => s.to_string_lossy(),
                Value::Number(_) | Value::Integer(_) => {
                    return Err(self.err("", format!("positional value at index {} is not allowed; write `key = value` (known keys: {})", num(&k).unwrap_or(0.0), known.join(", "))))
                }
                other => return Err(self.err("", format!("key of type {} is not allowed", other.type_name()))),
            };
            if name == "__args" || known.contains(&name.as_str()) {
                continue;
            }
            let hint = nearest(known, &name)
                .map(|k| format!("; did you mean `{k}`?"))
                .unwrap_or_default();
            return Err(ScriptError::Config {
                location: self.location(&name),
                context: self.ctx(""),
                message: format!("unknown key `{name}` (known: {}){hint}", known.join(", ")),
            });
        }
        Ok(())
    }

    /// A plain Lua value in serde's data model: a table with keys 1..n is
    /// an array, any other a map of names.
    fn json(&self, key: &str, v: &Value) -> Result<Json> {
        Ok(match v {
            Value::Nil => Json::Null,
            Value::Boolean(b) => Json::Bool(*b),
            Value::Integer(i) => Json::from(*i),
            Value::Number(x) => serde_json::Number::from_f64(*x)
                .map(Json::Number)
                .ok_or_else(|| self.err(key, format!("must be a finite number, got {x}")))?,
            Value::String(s) => Json::String(s.to_string_lossy()),
            Value::Table(t) => {
                let n = t.raw_len();
                if n > 0 && count_keys(t)? == n {
                    let mut a = Vec::with_capacity(n);
                    for i in 1..=n {
                        a.push(self.json(key, &t.raw_get(i)?)?);
                    }
                    Json::Array(a)
                } else {
                    let mut m = serde_json::Map::new();
                    for pair in t.pairs::<Value, Value>() {
                        let (k, v) = pair?;
                        let Value::String(k) = k else {
                            return Err(self.err(
                                key,
                                "a table of settings takes `name = value` or a plain array",
                            ));
                        };
                        m.insert(k.to_string_lossy(), self.json(key, &v)?);
                    }
                    Json::Object(m)
                }
            }
            other => {
                return Err(self.err(
                    key,
                    format!(
                        "expected a number, string, boolean or table, got {}",
                        type_of(other)
                    ),
                ))
            }
        })
    }

    fn f64(&mut self, key: &str) -> Result<f64> {
        let v = self.req(key)?;
        num(&v).ok_or_else(|| self.err(key, format!("expected a number, got {}", type_of(&v))))
    }

    fn opt_f64(&mut self, key: &str) -> Result<Option<f64>> {
        match self.opt(key)? {
            None => Ok(None),
            Some(v) => num(&v)
                .map(Some)
                .ok_or_else(|| self.err(key, format!("expected a number, got {}", type_of(&v)))),
        }
    }

    fn check_pos(&self, key: &str, x: f64) -> Result<f64> {
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.err(key, format!("must be a finite number > 0, got {x}")))
        }
    }

    fn check_nonneg(&self, key: &str, x: f64) -> Result<f64> {
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.err(key, format!("must be a finite number ≥ 0, got {x}")))
        }
    }

    fn to_uint(&self, key: &str, x: f64, min: u64) -> Result<u64> {
        if x.is_finite() && x.fract() == 0.0 && x >= min as f64 && x <= 9.0e15 {
            Ok(x as u64)
        } else {
            Err(self.err(key, format!("must be an integer ≥ {min}, got {x}")))
        }
    }

    fn uint(&mut self, key: &str, min: u64) -> Result<u64> {
        let x = self.f64(key)?;
        self.to_uint(key, x, min)
    }

    fn opt_uint(&mut self, key: &str, min: u64) -> Result<Option<u64>> {
        match self.opt_f64(key)? {
            None => Ok(None),
            Some(x) => self.to_uint(key, x, min).map(Some),
        }
    }

    fn string(&mut self, key: &str) -> Result<String> {
        let v = self.req(key)?;
        match v {
            Value::String(s) => Ok(s.to_string_lossy()),
            other => Err(self.err(key, format!("expected a string, got {}", type_of(&other)))),
        }
    }

    fn opt_string(&mut self, key: &str) -> Result<Option<String>> {
        match self.opt(key)? {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.to_string_lossy())),
            Some(other) => {
                Err(self.err(key, format!("expected a string, got {}", type_of(&other))))
            }
        }
    }

    fn opt_bool(&mut self, key: &str) -> Result<Option<bool>> {
        match self.opt(key)? {
            None => Ok(None),
            Some(Value::Boolean(b)) => Ok(Some(b)),
            Some(other) => Err(self.err(
                key,
                format!("expected true or false, got {}", type_of(&other)),
            )),
        }
    }

    fn opt_fn(&mut self, key: &str) -> Result<Option<Function>> {
        match self.opt(key)? {
            None => Ok(None),
            Some(Value::Function(f)) => Ok(Some(f)),
            Some(other) => {
                Err(self.err(key, format!("expected a function, got {}", type_of(&other))))
            }
        }
    }

    /// A scalar (broadcast to `n`) or an array of exactly `n` numbers.
    fn vec_n(&self, key: &str, v: &Value, n: usize) -> Result<Vec<f64>> {
        if let Some(x) = num(v) {
            return Ok(vec![x; n]);
        }
        let a = self.array(key, v)?;
        if a.len() != n {
            return Err(self.err(
                key,
                format!(
                    "expected a number or an array of {n} numbers, got an array of {}",
                    a.len()
                ),
            ));
        }
        Ok(a)
    }

    fn array(&self, key: &str, v: &Value) -> Result<Vec<f64>> {
        let Value::Table(t) = v else {
            return Err(self.err(
                key,
                format!("expected an array of numbers, got {}", type_of(v)),
            ));
        };
        let len = t.raw_len();
        let mut out = Vec::with_capacity(len);
        for i in 1..=len {
            let e: Value = t.raw_get(i).map_err(ScriptError::Lua)?;
            out.push(num(&e).ok_or_else(|| {
                self.err(
                    key,
                    format!("element {i} is {}, expected a number", type_of(&e)),
                )
            })?);
        }
        if count_keys(t)? != len {
            return Err(self.err(key, "expected a plain array (keys 1..n only)"));
        }
        Ok(out)
    }

    fn string_map(&mut self, key: &str) -> Result<BTreeMap<String, OptionValue>> {
        let mut m = BTreeMap::new();
        let Some(v) = self.opt(key)? else {
            return Ok(m);
        };
        let Value::Table(t) = v else {
            return Err(self.err(
                key,
                format!("expected a table of `name = value`, got {}", type_of(&v)),
            ));
        };
        for pair in t.pairs::<Value, Value>() {
            let (k, v) = pair.map_err(ScriptError::Lua)?;
            let Value::String(k) = k else {
                return Err(self.err(key, "keys must be strings"));
            };
            let k = k.to_string_lossy();
            let v = match v {
                Value::Boolean(b) => OptionValue::Bool(b),
                Value::String(s) => OptionValue::Str(s.to_string_lossy()),
                ref x if num(x).is_some() => OptionValue::Number(num(x).unwrap_or(0.0)),
                other => {
                    return Err(self.err(
                        key,
                        format!(
                            "option `{k}` is {}, expected a number, string or boolean",
                            type_of(&other)
                        ),
                    ))
                }
            };
            m.insert(k, v);
        }
        Ok(m)
    }

    fn endpoints(&mut self) -> Result<Vec<String>> {
        let Some(v) = self.opt("endpoints")? else {
            return Ok(Vec::new());
        };
        let v = match v {
            Value::String(s) => return Ok(vec![s.to_string_lossy()]),
            Value::Table(t) => t,
            other => {
                return Err(self.err(
                    "endpoints",
                    format!(
                        "expected a string or an array of strings, got {}",
                        type_of(&other)
                    ),
                ))
            }
        };
        let mut out = Vec::new();
        for e in v.sequence_values::<Value>() {
            match e.map_err(ScriptError::Lua)? {
                Value::String(s) => out.push(s.to_string_lossy()),
                other => {
                    return Err(self.err(
                        "endpoints",
                        format!("expected strings, got {}", type_of(&other)),
                    ))
                }
            }
        }
        Ok(out)
    }
}

fn count_keys(t: &Table) -> Result<usize> {
    let mut n = 0;
    for p in t.pairs::<Value, Value>() {
        p.map_err(ScriptError::Lua)?;
        n += 1;
    }
    Ok(n)
}

/// `fit = "map"` names the kind of fit, with its defaults: serde's
/// `{ kind = "map" }`.
fn fit_json(v: Json) -> Json {
    match v {
        Json::String(s) => serde_json::json!({ "kind": s }),
        v => v,
    }
}

/// A configuration value in serde's shape.
fn to_json<T: serde::Serialize>(o: &Obj, key: &str, v: &T) -> Result<Json> {
    serde_json::to_value(v).map_err(|e| o.err(key, e.to_string()))
}

fn num(v: &Value) -> Option<f64> {
    match v {
        Value::Number(x) => Some(*x),
        Value::Integer(x) => Some(*x as f64),
        _ => None,
    }
}

/// The tuner constructors, each read into hetbo-opt's configuration of the
/// same kind.
const TUNER_KINDS: [&str; 4] = ["bo", "cmaes", "random", "grid"];

/// Keys of a tuner table that are not its configuration's: the method's
/// name and the named configuration it starts from.
const METHOD_KEYS: [&str; 2] = ["name", "preset"];

/// Settings of a tuner that the experiment sets for each trial
/// (`experiment{ seed = …, start = … }`), not the tuner table.
const PER_TRIAL: [&str; 2] = ["seed", "start"];

/// Keys each constructor accepts, checked as soon as a table is opened so
/// that a typo is reported before anything it causes (a missing key). A
/// tuner's are its hetbo-opt configuration's own (serde's names and
/// aliases).
fn known_keys(kind: &str) -> Vec<&'static str> {
    let schema: &[&str] = match kind {
        "bo" => field_names::<BoConfig>(),
        "cmaes" => field_names::<CmaEsConfig>(),
        "random" => field_names::<RandomConfig>(),
        "grid" => field_names::<GridConfig>(),
        _ => return other_keys(kind).to_vec(),
    };
    let extra: &[&str] = if kind == "bo" { &["priors"] } else { &[] };
    METHOD_KEYS
        .iter()
        .chain(schema.iter().filter(|f| !PER_TRIAL.contains(f)))
        .chain(extra)
        .copied()
        .collect()
}

/// Keys of the constructors that are not tuners.
fn other_keys(kind: &str) -> &'static [&'static str] {
    match kind {
        "task" => &[
            "name",
            "obs_dim",
            "action_dim",
            "action_bounds",
            "cost",
            "reward",
            "terminal",
            "done",
            "obs_names",
            "params",
            "score",
            "description",
            "trace",
        ],
        "search_space" => &["lambda", "sigma", "horizon", "rollouts", "params"],
        "mppi" => &["lambda", "sigma", "horizon", "rollouts", "tail"],
        "experiment" => &[
            "name",
            "task",
            "search_space",
            "mppi",
            "plant",
            "model",
            "tuner",
            "methods",
            "iterations",
            "episodes",
            "steps",
            "seed",
            "trials",
            "start",
            "objective",
            "safety",
        ],
        "kernel_features" => &["kernel", "centres", "lengthscale", "alpha"],
        "zenoh" => &["name", "endpoints", "timeout", "options"],
        "robot" => &["name", "period", "endpoints", "timeout", "options"],
        _ => crate::host::positional_args(kind).unwrap_or_default(),
    }
}

/// The reader that turns constructor tables into specs.
pub(crate) struct Reader<'h> {
    pub(crate) host: &'h Host,
    meta: Function,
    /// Location used for plain tables that carry no constructor metadata.
    fallback: Origin,
}

impl<'h> Reader<'h> {
    pub(crate) fn new(host: &'h Host, fallback: Origin) -> Result<Self> {
        let meta = host.prelude().get("meta").map_err(ScriptError::Lua)?;
        Ok(Self {
            host,
            meta,
            fallback,
        })
    }

    fn meta_of(&self, t: &Table) -> Result<Option<(String, Origin)>> {
        let (kind, file, line): (Option<String>, Option<String>, Option<u32>) =
            self.meta.call(t.clone()).map_err(ScriptError::Lua)?;
        Ok(kind.map(|k| {
            (
                k,
                Origin {
                    file: PathBuf::from(file.unwrap_or_default()),
                    line: line.unwrap_or(0),
                },
            )
        }))
    }

    /// Opens `v` as one of the constructor kinds in `kinds`; a plain table is
    /// accepted as the first kind when `plain_ok`.
    fn open(
        &self,
        v: Value,
        kinds: &[&str],
        what: &str,
        parent: &Origin,
        plain_ok: bool,
    ) -> Result<Obj> {
        let o = self.open_raw(v, kinds, what, parent, plain_ok)?;
        o.check_keys(&known_keys(&o.kind))?;
        Ok(o)
    }

    fn open_raw(
        &self,
        v: Value,
        kinds: &[&str],
        what: &str,
        parent: &Origin,
        plain_ok: bool,
    ) -> Result<Obj> {
        let expected = kinds
            .iter()
            .map(|k| format!("{k}{{…}}"))
            .collect::<Vec<_>>()
            .join(" or ");
        let Value::Table(t) = v else {
            return Err(ScriptError::Config {
                location: parent.to_string(),
                context: what.into(),
                message: format!("expected {expected}, got {}", type_of(&v)),
            });
        };
        match self.meta_of(&t)? {
            Some((kind, origin)) if kinds.contains(&kind.as_str()) => Ok(Obj {
                src: self.host.source_of(&origin.file.display().to_string()),
                t,
                kind,
                origin,
            }),
            Some((kind, origin)) => Err(ScriptError::Config {
                location: origin.to_string(),
                context: what.into(),
                message: format!("expected {expected}, got {kind}{{…}}"),
            }),
            // A plain table has no constructor call to find keys in.
            None if plain_ok => Ok(Obj {
                t,
                kind: kinds[0].to_string(),
                origin: parent.clone(),
                src: None,
            }),
            None => Err(ScriptError::Config {
                location: parent.to_string(),
                context: what.into(),
                message: format!("expected {expected}, got a plain table"),
            }),
        }
    }

    /// `task{…}`.
    pub(crate) fn task(&self, v: Value, parent: &Origin) -> Result<Task> {
        let mut o = self.open(v, &["task"], "task", parent, false)?;
        let name = o.string("name")?;
        let obs_dim = o.uint("obs_dim", 1)? as usize;
        let action_dim = o.uint("action_dim", 1)? as usize;
        let bounds = o.req("action_bounds")?;
        let (action_lo, action_hi) = {
            let Value::Table(b) = &bounds else {
                return Err(o.err(
                    "action_bounds",
                    format!("expected {{lo, hi}}, got {}", type_of(&bounds)),
                ));
            };
            let (lo, hi): (Value, Value) = (
                b.raw_get(1).map_err(ScriptError::Lua)?,
                b.raw_get(2).map_err(ScriptError::Lua)?,
            );
            if count_keys(b)? != 2 {
                return Err(o.err("action_bounds", "expected exactly {lo, hi}"));
            }
            (
                o.vec_n("action_bounds", &lo, action_dim)?,
                o.vec_n("action_bounds", &hi, action_dim)?,
            )
        };
        for d in 0..action_dim {
            if !(action_lo[d].is_finite()
                && action_hi[d].is_finite()
                && action_lo[d] < action_hi[d])
            {
                return Err(o.err(
                    "action_bounds",
                    format!(
                        "dimension {}: need finite lo < hi, got [{}, {}]",
                        d + 1,
                        action_lo[d],
                        action_hi[d]
                    ),
                ));
            }
        }
        let cost = o.opt_fn("cost")?;
        let reward = o.opt_fn("reward")?;
        let (objective, f, fname) = match (cost, reward) {
            (Some(c), None) => (Objective::Cost, c, "cost"),
            (None, Some(r)) => (Objective::Reward, r, "reward"),
            (Some(_), Some(_)) => return Err(o.err("", "give either `cost` or `reward`, not both")),
            (None, None) => {
                return Err(o.err(
                    "",
                    "a task needs `cost = function(s, a, t) … end` or `reward = …`",
                ))
            }
        };
        let terminal = o.opt_fn("terminal")?;
        let done = o.opt_fn("done")?;
        // `trace = false` keeps the cost in LuaJIT's per-state loop.
        let trace = o.opt_bool("trace")?.unwrap_or(true);
        let mut obs_names = Vec::new();
        if let Some(v) = o.opt("obs_names")? {
            let Value::Table(t) = &v else {
                return Err(o.err("obs_names", "expected an array of strings"));
            };
            for e in t.sequence_values::<Value>() {
                match e.map_err(ScriptError::Lua)? {
                    Value::String(s) => obs_names.push(s.to_string_lossy()),
                    other => {
                        return Err(o.err(
                            "obs_names",
                            format!("expected strings, got {}", type_of(&other)),
                        ))
                    }
                }
            }
            if obs_names.len() != obs_dim {
                return Err(o.err(
                    "obs_names",
                    format!("{} names for obs_dim = {obs_dim}", obs_names.len()),
                ));
            }
        }
        // The task's parameters: `p` of its functions, and what a search
        // space may tune (`search_space{ params = { name = {lo, hi} } }`).
        let mut params = Vec::new();
        if let Some(v) = o.opt("params")? {
            let Value::Table(t) = &v else {
                return Err(o.err(
                    "params",
                    format!(
                        "expected {{ name = default, … }} (numbers), got {}",
                        type_of(&v)
                    ),
                ));
            };
            for pair in t.pairs::<Value, Value>() {
                let (k, val) = pair.map_err(ScriptError::Lua)?;
                let name = match &k {
                    Value::String(s) => s.to_string_lossy(),
                    other => {
                        return Err(o.err(
                            "params",
                            format!(
                            "keys are parameter names (params = {{ w_angle = 1.0 }}), got a {} key",
                            type_of(other)
                        ),
                        ))
                    }
                };
                if !is_identifier(&name) {
                    return Err(o.err(
                        "params",
                        format!("`{name}` is not a name a cost can read as p.{name}"),
                    ));
                }
                match num(&val) {
                    Some(x) if x.is_finite() => params.push((name, x)),
                    _ => {
                        return Err(o.err(
                            "params",
                            format!(
                                "params.{name}: the default must be a finite number, got {}",
                                type_of(&val)
                            ),
                        ))
                    }
                }
            }
            params.sort_by(|a, b| a.0.cmp(&b.0));
        }
        let score = o.opt_fn("score")?;
        let _ = o.opt("description")?;
        let spec = TaskSpec {
            name,
            obs_dim,
            action_dim,
            action_lo,
            action_hi,
            objective,
            has_terminal: terminal.is_some(),
            has_done: done.is_some(),
            obs_names,
            params,
            has_score: score.is_some(),
            origin: o.origin.clone(),
        };
        let objective_fn = UserFn::new(self.host, f, fname)?;
        let score = score
            .map(|f| UserFn::new(self.host, f, "score"))
            .transpose()?;
        let terminal = terminal
            .map(|f| UserFn::new(self.host, f, "terminal"))
            .transpose()?;
        let done = done
            .map(|f| UserFn::new(self.host, f, "done"))
            .transpose()?;
        Task::new(self.host, spec, objective_fn, terminal, done, score, trace)
    }

    fn dim_bounds(
        &self,
        o: &Obj,
        key: &str,
        name: &str,
        v: &Value,
        param: MppiParam,
        integer: bool,
    ) -> Result<Dimension> {
        let Value::Table(t) = v else {
            return Err(o.err(
                key,
                format!("expected {{lo, hi, scale = \"log\"}}, got {}", type_of(v)),
            ));
        };
        let g = |k: mlua::Value| -> Result<Value> { t.raw_get(k).map_err(ScriptError::Lua) };
        let lo = num(&g(Value::Integer(1))?)
            .ok_or_else(|| o.err(key, "expected {lo, hi}: lo is missing or not a number"))?;
        let hi = num(&g(Value::Integer(2))?)
            .ok_or_else(|| o.err(key, "expected {lo, hi}: hi is missing or not a number"))?;
        let mut scale = Scale::Linear;
        let mut int = integer;
        for pair in t.pairs::<Value, Value>() {
            let (k, val) = pair.map_err(ScriptError::Lua)?;
            match &k {
                Value::Integer(1 | 2) => {}
                Value::Number(x) if *x == 1.0 || *x == 2.0 => {}
                Value::String(s) if s.to_string_lossy() == "scale" => {
                    scale = match &val {
                        Value::String(s) if s.to_string_lossy() == "log" => Scale::Log,
                        Value::String(s) if s.to_string_lossy() == "linear" => Scale::Linear,
                        other => {
                            return Err(o.err(
                                key,
                                format!(
                                    "scale must be \"linear\" or \"log\", got {}",
                                    type_of(other)
                                ),
                            ))
                        }
                    }
                }
                Value::String(s) if s.to_string_lossy() == "integer" => match val {
                    Value::Boolean(b) => int = b || integer,
                    other => {
                        return Err(o.err(
                            key,
                            format!("integer must be true or false, got {}", type_of(&other)),
                        ))
                    }
                },
                other => {
                    return Err(o.err(
                        key,
                        format!(
                            "unknown entry {} (expected {{lo, hi, scale = …, integer = …}})",
                            match other {
                                Value::String(s) => format!("`{}`", s.to_string_lossy()),
                                x => type_of(x),
                            }
                        ),
                    ))
                }
            }
        }
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(o.err(key, format!("need finite lo < hi, got [{lo}, {hi}]")));
        }
        if scale == Scale::Log && lo <= 0.0 {
            return Err(o.err(key, format!("a log scale needs lo > 0, got {lo}")));
        }
        match param {
            MppiParam::Lambda | MppiParam::Sigma | MppiParam::SigmaDim(_) if lo <= 0.0 => {
                return Err(o.err(
                    key,
                    format!(
                        "{name} must stay > 0: lo = {lo} (use a tiny positive bound such as 1e-10)"
                    ),
                ));
            }
            MppiParam::Horizon | MppiParam::Rollouts
                if lo < 1.0 || lo.fract() != 0.0 || hi.fract() != 0.0 =>
            {
                return Err(o.err(
                    key,
                    format!("{name} bounds must be integers ≥ 1, got [{lo}, {hi}]"),
                ));
            }
            _ => {}
        }
        if int && (lo.fract() != 0.0 || hi.fract() != 0.0) {
            return Err(o.err(
                key,
                format!("an integer dimension needs integer bounds, got [{lo}, {hi}]"),
            ));
        }
        Ok(Dimension {
            dim: DimSpec {
                name: name.to_string(),
                lo,
                hi,
                scale,
                integer: int,
            },
            param,
        })
    }

    /// `search_space{…}`.
    fn search_space(&self, v: Value, parent: &Origin, task: &TaskSpec) -> Result<SearchSpaceSpec> {
        let action_dim = task.action_dim;
        let mut o = self.open(v, &["search_space"], "search_space", parent, true)?;
        let mut dims = Vec::new();
        if let Some(v) = o.opt("lambda")? {
            dims.push(self.dim_bounds(&o, "lambda", "lambda", &v, MppiParam::Lambda, false)?);
        }
        if let Some(v) = o.opt("sigma")? {
            // {lo, hi} for one shared σ, or {{lo, hi}, {lo, hi}, …} per action dimension.
            let per_dim = matches!(&v, Value::Table(t) if matches!(t.raw_get::<Value>(1), Ok(Value::Table(_))));
            if per_dim {
                let Value::Table(t) = &v else {
                    unreachable!("checked above")
                };
                let n = t.raw_len();
                if n != action_dim || count_keys(t)? != n {
                    return Err(o.err("sigma", format!("per-dimension σ needs exactly {action_dim} {{lo, hi}} entries (one per action dimension), got {n}")));
                }
                for i in 0..n {
                    let e: Value = t.raw_get(i + 1).map_err(ScriptError::Lua)?;
                    dims.push(self.dim_bounds(
                        &o,
                        "sigma",
                        &format!("sigma{}", i + 1),
                        &e,
                        MppiParam::SigmaDim(i),
                        false,
                    )?);
                }
            } else {
                dims.push(self.dim_bounds(&o, "sigma", "sigma", &v, MppiParam::Sigma, false)?);
            }
        }
        if let Some(v) = o.opt("horizon")? {
            dims.push(self.dim_bounds(&o, "horizon", "horizon", &v, MppiParam::Horizon, true)?);
        }
        if let Some(v) = o.opt("rollouts")? {
            dims.push(self.dim_bounds(
                &o,
                "rollouts",
                "rollouts",
                &v,
                MppiParam::Rollouts,
                true,
            )?);
        }
        if let Some(v) = o.opt("params")? {
            let Value::Table(t) = &v else {
                return Err(o.err(
                    "params",
                    format!("expected {{ name = {{lo, hi}}, … }}, got {}", type_of(&v)),
                ));
            };
            let mut tuned = Vec::new();
            for pair in t.pairs::<Value, Value>() {
                let (k, b) = pair.map_err(ScriptError::Lua)?;
                let Value::String(k) = &k else {
                    return Err(o.err(
                        "params",
                        format!(
                            "keys are the task's parameter names, got a {} key",
                            type_of(&k)
                        ),
                    ));
                };
                tuned.push((k.to_string_lossy(), b));
            }
            tuned.sort_by(|a, b| a.0.cmp(&b.0));
            let declared: Vec<&str> = task.params.iter().map(|(n, _)| n.as_str()).collect();
            for (name, b) in tuned {
                let Some(i) = task.param_index(&name) else {
                    let hint = nearest(&declared, &name)
                        .map(|n| format!(" (did you mean `{n}`?)"))
                        .unwrap_or_default();
                    return Err(o.err(
                        "params",
                        format!(
                            "task `{}` has no parameter `{name}`{hint}; its params are {}",
                            task.name,
                            if declared.is_empty() {
                                "none: declare them in task{ params = { name = default } }"
                                    .to_string()
                            } else {
                                declared.join(", ")
                            }
                        ),
                    ));
                };
                if !task.has_score {
                    return Err(o.err(
                        "params",
                        format!(
                            "tuning `{name}` changes task `{}`'s {}, which is also the episode's return \
                             without a `score`: every point would be measured by its own yardstick. \
                             Give the task score = function(s, a, t) … end, what the return adds up",
                            task.name,
                            match task.objective {
                                crate::spec::Objective::Cost => "cost",
                                crate::spec::Objective::Reward => "reward",
                            }
                        ),
                    ));
                }
                let d = self
                    .dim_bounds(&o, "params", &name, &b, MppiParam::Task(i), false)
                    .map_err(|e| match e {
                        // Which of the parameters the bounds are wrong for.
                        ScriptError::Config {
                            location,
                            context,
                            message,
                        } => ScriptError::Config {
                            location,
                            context,
                            message: format!("params.{name}: {message}"),
                        },
                        other => other,
                    })?;
                dims.push(d);
            }
        }
        if dims.is_empty() {
            return Err(o.err(
                "",
                "the search space needs at least one of lambda, sigma, horizon, rollouts, params",
            ));
        }
        Ok(SearchSpaceSpec {
            dims,
            origin: o.origin.clone(),
        })
    }

    /// `mppi{…}`; λ and σ may be left out when the search space tunes them.
    fn mppi(
        &self,
        v: Value,
        parent: &Origin,
        action_dim: usize,
        space: &SearchSpaceSpec,
    ) -> Result<MppiSpec> {
        let mut o = self.open(v, &["mppi"], "mppi", parent, true)?;
        let mid = |p: MppiParam| {
            space
                .dims
                .iter()
                .find(|d| d.param == p)
                .map(|d| match d.scale {
                    Scale::Log => (d.lo * d.hi).sqrt(),
                    Scale::Linear => 0.5 * (d.lo + d.hi),
                })
        };
        let lambda = match o.opt_f64("lambda")? {
            Some(x) => o.check_pos("lambda", x)?,
            None => mid(MppiParam::Lambda).ok_or_else(|| {
                o.err("lambda", "is required unless the search space tunes lambda")
            })?,
        };
        let sigma = match o.opt("sigma")? {
            Some(v) => {
                let s = o.vec_n("sigma", &v, action_dim)?;
                for &x in &s {
                    o.check_pos("sigma", x)?;
                }
                s
            }
            None => match mid(MppiParam::Sigma) {
                Some(s) => vec![s; action_dim],
                None => {
                    let per: Option<Vec<f64>> = (0..action_dim)
                        .map(|i| mid(MppiParam::SigmaDim(i)))
                        .collect();
                    per.ok_or_else(|| {
                        o.err("sigma", "is required unless the search space tunes sigma")
                    })?
                }
            },
        };
        let horizon = o.uint("horizon", 1)? as usize;
        let rollouts = o.uint("rollouts", 1)? as usize;
        let tail = match o.opt_string("tail")?.as_deref() {
            None | Some("zero") => Tail::Zero,
            Some("repeat_last") => Tail::RepeatLast,
            Some(other) => {
                return Err(o.err(
                    "tail",
                    format!("must be \"zero\" or \"repeat_last\", got \"{other}\""),
                ))
            }
        };
        Ok(MppiSpec {
            lambda,
            sigma,
            horizon,
            rollouts,
            tail,
        })
    }

    fn check_builtin(
        &self,
        o: &Obj,
        key: &str,
        name: &str,
        task: &TaskSpec,
    ) -> Result<hetbo_mppi::Builtin> {
        let m = hetbo_mppi::Builtin::from_name(name).map_err(|e| o.err(key, e.to_string()))?;
        if m.state_dim() != task.obs_dim || m.action_dim() != task.action_dim {
            return Err(o.err(
                key,
                format!(
                    "built-in model `{name}` has state length {} and {} action(s), but task `{}` has obs_dim = {} and action_dim = {}",
                    m.state_dim(),
                    m.action_dim(),
                    task.name,
                    task.obs_dim,
                    task.action_dim
                ),
            ));
        }
        Ok(m)
    }

    /// `builtin(…)`, `zenoh{…}`, `robot{…}` or `plant("kind", {…})`.
    fn plant(&self, v: Value, parent: &Origin, task: &TaskSpec) -> Result<PlantSpec> {
        let mut o = self.open(
            v,
            &["builtin", "zenoh", "robot", "plant"],
            "plant",
            parent,
            false,
        )?;
        match o.kind.as_str() {
            "plant" => {
                // The runner's kinds check their own options when they open.
                let kind = o.string("kind")?;
                let options = o.string_map("options")?;
                Ok(PlantSpec::Kind {
                    kind,
                    options,
                    origin: o.origin.to_string(),
                })
            }
            "builtin" => {
                let model = o.string("model")?;
                let m = self.check_builtin(&o, "model", &model, task)?;
                let mut noise = 0.0;
                let mut init = InitSpec::Random;
                if let Some(opts) = o.opt("options")? {
                    let Value::Table(t) = opts else {
                        return Err(o.err(
                            "options",
                            format!(
                                "expected a table {{noise = …, init = …}}, got {}",
                                type_of(&opts)
                            ),
                        ));
                    };
                    let mut p = Obj {
                        t,
                        kind: "builtin".into(),
                        origin: o.origin.clone(),
                        // Options of a positional constructor: keys are not located.
                        src: None,
                    };
                    p.check_keys(&["noise", "init"])?;
                    if let Some(x) = p.opt_f64("noise")? {
                        noise = p.check_nonneg("noise", x)?;
                    }
                    if let Some(v) = p.opt("init")? {
                        init = match &v {
                            Value::String(s) if s.to_string_lossy() == "random" => InitSpec::Random,
                            Value::String(s) if s.to_string_lossy() == "nominal" => {
                                InitSpec::Nominal
                            }
                            Value::Table(_) => {
                                let s = p.array("init", &v)?;
                                if s.len() != m.state_dim() || s.iter().any(|x| !x.is_finite()) {
                                    return Err(p.err("init", format!("expected {} finite numbers (the state of `{model}`), got {}", m.state_dim(), s.len())));
                                }
                                InitSpec::State(s)
                            }
                            other => {
                                return Err(p.err(
                                    "init",
                                    format!(
                                        "expected \"random\", \"nominal\" or a state array, got {}",
                                        type_of(other)
                                    ),
                                ))
                            }
                        };
                    }
                }
                Ok(PlantSpec::Builtin { model, noise, init })
            }
            "zenoh" => {
                let name = o.string("name")?;
                let endpoints = o.endpoints()?;
                let timeout = match o.opt_f64("timeout")? {
                    Some(x) => Some(o.check_pos("timeout", x)?),
                    None => None,
                };
                let options = o.string_map("options")?;
                Ok(PlantSpec::Zenoh {
                    name,
                    endpoints,
                    timeout_s: timeout.unwrap_or(ZENOH_TIMEOUT_UNSET_S),
                    timeout_given: timeout.is_some(),
                    options,
                })
            }
            _ => {
                let name = o.string("name")?;
                let period_s = match o.opt_f64("period")? {
                    Some(x) => Some(o.check_pos("period", x)?),
                    None => None,
                };
                let endpoints = o.endpoints()?;
                let timeout_s = match o.opt_f64("timeout")? {
                    Some(x) => Some(o.check_pos("timeout", x)?),
                    None => None,
                };
                let options = o.string_map("options")?;
                Ok(PlantSpec::Robot {
                    name,
                    period_s,
                    endpoints,
                    timeout_s,
                    options,
                })
            }
        }
    }

    fn model(
        &self,
        v: Option<Value>,
        parent: &Origin,
        plant: &PlantSpec,
        task: &TaskSpec,
    ) -> Result<ModelSpec> {
        let err = |message: String| ScriptError::Config {
            location: parent.to_string(),
            context: "experiment{…}.model".into(),
            message,
        };
        match v {
            None => match plant {
                PlantSpec::Builtin { model, .. } => Ok(ModelSpec::Builtin(model.clone())),
                PlantSpec::Zenoh { .. } | PlantSpec::Kind { .. } => Ok(ModelSpec::Plant),
                PlantSpec::Robot { .. } => Err(err("a robot plant has no rollout service: give model = \"unicycle\" (a built-in) or zenoh{…}".into())),
            },
            Some(Value::String(s)) => {
                let s = s.to_string_lossy();
                if s == "plant" {
                    if matches!(plant, PlantSpec::Robot { .. }) {
                        return Err(err("model = \"plant\" needs a plant with a rollout service; a robot has none".into()));
                    }
                    return Ok(ModelSpec::Plant);
                }
                let m = hetbo_mppi::Builtin::from_name(&s).map_err(|e| err(format!("{e}, or \"plant\"")))?;
                if m.state_dim() != task.obs_dim || m.action_dim() != task.action_dim {
                    return Err(err(format!(
                        "built-in model `{s}` has state length {} and {} action(s), but task `{}` has obs_dim = {} and action_dim = {}",
                        m.state_dim(), m.action_dim(), task.name, task.obs_dim, task.action_dim
                    )));
                }
                Ok(ModelSpec::Builtin(s))
            }
            Some(v) => {
                let mut o = self.open(v, &["zenoh"], "experiment{…}.model", parent, false)?;
                // A rollout service takes no options.
                o.check_keys(&["name", "endpoints", "timeout"])?;
                let name = o.string("name")?;
                let endpoints = o.endpoints()?;
                let timeout_s = match o.opt_f64("timeout")? {
                    Some(x) => o.check_pos("timeout", x)?,
                    None => 10.0,
                };
                Ok(ModelSpec::Remote { name, endpoints, timeout_s })
            }
        }
    }

    /// A `priors = { key = lognormal(…) | normal(…) }` entry: whether it is
    /// log-normal, μ and σ.
    fn prior_dist(&self, v: Value, parent: &Origin, key: &str) -> Result<(bool, f64, f64)> {
        let mut o = self.open(
            v,
            &["lognormal", "normal"],
            &format!("bo{{…}}.priors.{key}"),
            parent,
            false,
        )?;
        let mu = o.f64("mu")?;
        if !mu.is_finite() {
            return Err(o.err("mu", format!("must be finite, got {mu}")));
        }
        let sigma = o.f64("sigma")?;
        let sigma = o.check_pos("sigma", sigma)?;
        Ok((o.kind == "lognormal", mu, sigma))
    }

    /// A noise model, and the Lua feature map if it is a function.
    fn noise(
        &self,
        v: Value,
        parent: &Origin,
        space: &SearchSpaceSpec,
        base_dir: &Path,
    ) -> Result<(NoiseConfig, Option<LuaFeatureMap>)> {
        if let Value::Function(f) = v {
            let uf = UserFn::new(self.host, f, "noise")?;
            let centre: Vec<f64> = space
                .dims
                .iter()
                .map(|d| match d.scale {
                    Scale::Log => (d.lo * d.hi).sqrt(),
                    Scale::Linear => 0.5 * (d.lo + d.hi),
                })
                .collect();
            let map = LuaFeatureMap::new(self.host, uf, &centre)?;
            let dim = hetbo_gp::FeatureMap::dim(&map);
            return Ok((NoiseConfig::Custom { dim, map: None }, Some(map)));
        }
        let mut o = self.open(
            v,
            &["homo", "poly", "kernel_features", "prior"],
            "bo{…}.noise",
            parent,
            false,
        )?;
        let n = space.dims.len();
        let spec = match o.kind.as_str() {
            "homo" => NoiseConfig::Homo,
            "poly" => {
                let degree = o.uint("degree", 1)? as usize;
                if degree > 20 {
                    return Err(o.err("degree", format!("must be in 1..=20, got {degree}")));
                }
                let total = match o.opt_string("basis")?.as_deref() {
                    None | Some("additive") => false,
                    Some("total") => true,
                    Some(other) => {
                        return Err(o.err(
                            "basis",
                            format!("must be \"additive\" or \"total\", got \"{other}\""),
                        ))
                    }
                };
                NoiseConfig::Poly { degree, total }
            }
            "kernel_features" => {
                let rq = match o.opt_string("kernel")?.as_deref() {
                    None | Some("rq") => true,
                    Some("se") => false,
                    Some(other) => {
                        return Err(o.err(
                            "kernel",
                            format!("must be \"rq\" or \"se\", got \"{other}\""),
                        ))
                    }
                };
                let c = o.req("centres")?;
                // A count per dimension (a grid over the box), or the points.
                let (per_dim, centres) = if let Some(k) = num(&c) {
                    (Some(o.to_uint("centres", k, 1)? as usize), Vec::new())
                } else {
                    let Value::Table(t) = &c else {
                        return Err(o.err(
                            "centres",
                            format!(
                                "expected a count or an array of points, got {}",
                                type_of(&c)
                            ),
                        ));
                    };
                    let mut pts = Vec::new();
                    for (i, p) in t.sequence_values::<Value>().enumerate() {
                        let p = p.map_err(ScriptError::Lua)?;
                        let p = o.array("centres", &p)?;
                        if p.len() != n {
                            return Err(o.err("centres", format!("centre {} has {} coordinates; the search space has {n} dimensions", i + 1, p.len())));
                        }
                        pts.push(p);
                    }
                    if pts.is_empty() {
                        return Err(o.err("centres", "needs at least one centre"));
                    }
                    (None, pts)
                };
                let lengthscale = match o.opt("lengthscale")? {
                    None => vec![0.5],
                    Some(v) => {
                        let l = if let Some(x) = num(&v) {
                            vec![x]
                        } else {
                            o.array("lengthscale", &v)?
                        };
                        if l.len() != 1 && l.len() != n {
                            return Err(o.err(
                                "lengthscale",
                                format!(
                                    "give one lengthscale or {n} (one per dimension), got {}",
                                    l.len()
                                ),
                            ));
                        }
                        for &x in &l {
                            o.check_pos("lengthscale", x)?;
                        }
                        l
                    }
                };
                let alpha = match o.opt_f64("alpha")? {
                    Some(a) => o.check_pos("alpha", a)?,
                    None => 1.0,
                };
                // Counted centres lie on a grid over the unit cube, where one
                // lengthscale serves every dimension; a per-dimension list
                // would be half ignored, so it is refused.
                if per_dim.is_some() && lengthscale.len() > 1 {
                    return Err(o.err(
                        "lengthscale",
                        "with `centres = n` (a grid over the unit cube) give one lengthscale; \
                         per-dimension lengthscales need explicit centres",
                    ));
                }
                let alpha = rq.then_some(alpha);
                match per_dim {
                    // A grid over the unit cube, with the lengthscale in
                    // its units.
                    Some(per_dim) => NoiseConfig::Kernel {
                        per_dim,
                        lengthscale: lengthscale[0],
                        alpha,
                        learn_centres: false,
                    },
                    None => NoiseConfig::KernelAt {
                        centres,
                        lengthscale,
                        alpha,
                    },
                }
            }
            _ => {
                let rel = PathBuf::from(o.string("path")?);
                let path = if rel.is_absolute() {
                    rel
                } else {
                    base_dir.join(rel)
                };
                if !path.is_file() {
                    return Err(o.err("path", format!("no prior data file {}", path.display())));
                }
                let features = match o.opt("options")? {
                    None => {
                        return Err(o.err(
                            "options",
                            "prior(path, { features = …, fit = … }) needs its features",
                        ))
                    }
                    Some(Value::Table(t)) => {
                        let mut p = Obj {
                            t,
                            kind: "prior".into(),
                            origin: o.origin.clone(),
                            // Options of a positional constructor: keys are not located.
                            src: None,
                        };
                        p.check_keys(&["features", "fit"])?;
                        let fv = p.req("features")?;
                        let (features, lua) = self.noise(fv, &p.origin, space, base_dir)?;
                        if lua.is_some()
                            || matches!(
                                features,
                                NoiseConfig::Prior { .. }
                                    | NoiseConfig::Homo
                                    | NoiseConfig::KernelAt { .. }
                            )
                        {
                            return Err(p.err(
                                "features",
                                "must be poly(…) or kernel_features{ centres = n }",
                            ));
                        }
                        // Checked as written; the offline fit is the
                        // method's own `fit` (see `NoiseConfig::Prior`).
                        if let Some(f) = p.opt("fit")? {
                            let f = fit_json(p.json("fit", &f)?);
                            serde_json::from_value::<FitConfig>(f)
                                .map_err(|e| p.err("fit", e.to_string()))?;
                        }
                        features
                    }
                    Some(other) => {
                        return Err(o.err(
                            "options",
                            format!("expected a table, got {}", type_of(&other)),
                        ))
                    }
                };
                // Columns: the dimensions' names and `y` (or `return`).
                let names: Vec<&str> = space.dims.iter().map(|d| d.name.as_str()).collect();
                let read = |path: &Path| -> std::result::Result<_, hetbo_gp::data::CsvError> {
                    let csv = hetbo_gp::data::Csv::read(path)?;
                    let y = csv.first_column(&["y", "return"])?;
                    let x = csv.numbers(&names)?;
                    let y = csv.numbers(&[y])?.into_iter().map(|r| r[0]).collect();
                    Ok((x, y))
                };
                let (x, y) = read(&path).map_err(|e| {
                    // With its cause: a CSV error says where, its source why.
                    let chain: Vec<String> =
                        std::iter::successors(Some(&e as &dyn std::error::Error), |e| e.source())
                            .map(ToString::to_string)
                            .collect();
                    o.err("path", chain.join(": "))
                })?;
                NoiseConfig::Prior {
                    source: path.display().to_string(),
                    x,
                    y,
                    features: Box::new(features),
                }
            }
        };
        Ok((spec, None))
    }

    /// `acquisition = ucb(κ) | ei(ξ) | aei()`.
    fn acquisition(&self, v: Value, parent: &Origin) -> Result<Acquisition> {
        let mut a = self.open(v, &["ucb", "ei", "aei"], "bo{…}.acquisition", parent, false)?;
        Ok(match a.kind.as_str() {
            "aei" => Acquisition::AugmentedEi,
            "ucb" => {
                let kappa = a.f64("kappa")?;
                Acquisition::Ucb {
                    kappa: a.check_nonneg("kappa", kappa)?,
                }
            }
            _ => {
                let xi = a.opt_f64("xi")?.unwrap_or(0.0);
                Acquisition::LogEi {
                    xi: a.check_nonneg("xi", xi)?,
                }
            }
        })
    }

    /// `priors = { name = lognormal(…) | normal(…) }` of `bo{…}`, into
    /// the MAP fit's per-parameter priors; checked against the noise model.
    fn priors(&self, o: &Obj, v: Value, cfg: &mut BoConfig) -> Result<()> {
        let Value::Table(t) = v else {
            return Err(o.err(
                "priors",
                format!(
                    "expected {{ name = lognormal(…) | normal(…) }}, got {}",
                    type_of(&v)
                ),
            ));
        };
        // By the script's key, so hetbo-opt gets them in one order.
        let mut priors = BTreeMap::new();
        for pair in t.pairs::<Value, Value>() {
            let (k, v) = pair?;
            let Value::String(k) = k else {
                return Err(o.err("priors", "keys must be hyper-parameter names"));
            };
            let k = k.to_string_lossy();
            if !PRIOR_KEYS.contains(&k.as_str()) {
                return Err(o.err(
                    "priors",
                    format!(
                        "unknown hyper-parameter `{k}` (known: {})",
                        PRIOR_KEYS.join(", ")
                    ),
                ));
            }
            let (lognormal, mu, sd) = self.prior_dist(v, &o.origin, &k)?;
            // hetbo-gp's name; log-normal for the positive parameters,
            // normal for β (paper §V-E), both in the GP's standardised units.
            let (name, positive) = match k.as_str() {
                "signal" => ("variance", true),
                "noise" => ("sigma_n", true),
                "beta" => ("beta", false),
                other => (other, true),
            };
            if lognormal != positive {
                return Err(o.err(
                    "priors",
                    if positive {
                        format!("`{k}` is a positive parameter: give lognormal(mu, sigma)")
                    } else {
                        "`beta` can be negative: give normal(mu, sigma)".to_string()
                    },
                ));
            }
            priors.insert(k.clone(), (name.to_string(), mu, sd));
        }
        if priors.is_empty() {
            return Ok(());
        }
        let FitConfig::Map { by_name, .. } = &mut cfg.fit else {
            return Err(o.err("priors", "priors are used only with fit = \"map\""));
        };
        *by_name = priors.values().cloned().collect();
        // A prior on a parameter the noise model lacks is a mistake, caught
        // here rather than at the first fit.
        let homo = cfg.noise.is_homo();
        for k in priors.keys() {
            let msg = match (k.as_str(), homo) {
                ("z" | "zeta" | "beta", true) => format!(
                    "`{k}` belongs to a heteroscedastic noise model; noise = homo() has \
                     one constant σ_n, whose prior is `noise`"
                ),
                ("noise", false) => "`noise` is the constant σ_n of homo(); this noise \
                     model has z, zeta and beta"
                    .to_string(),
                _ => continue,
            };
            return Err(o.err("priors", msg));
        }
        Ok(())
    }

    /// Reads a tuner table into its hetbo-opt configuration by serde: the
    /// keys `user` (in serde's shape) over `base` when a preset is named,
    /// else over serde's own defaults. An error names the key it is about.
    fn read<T: serde::de::DeserializeOwned + serde::Serialize>(
        &self,
        o: &Obj,
        user: &[(String, Json)],
        base: Option<&T>,
    ) -> Result<T> {
        let table = |keys: &[(String, Json)]| -> Result<serde_json::Map<String, Json>> {
            let mut t = match base.map(serde_json::to_value).transpose() {
                Ok(Some(Json::Object(t))) => t,
                Ok(_) => serde_json::Map::new(),
                Err(e) => return Err(o.err("preset", e.to_string())),
            };
            for (k, v) in keys {
                t.insert(k.clone(), v.clone());
            }
            Ok(t)
        };
        let de = |t: &serde_json::Map<String, Json>| {
            serde_json::from_value::<T>(Json::Object(t.clone())).map_err(|e| e.to_string())
        };
        let mut t = table(user)?;
        let full = loop {
            let m = match de(&t) {
                Ok(c) => return Ok(c),
                Err(m) => m,
            };
            // A key the user sets under its alias (`init`) meets the
            // preset's value under the field's name (`n_init`): the
            // user's wins.
            let dup = m
                .strip_prefix("duplicate field `")
                .and_then(|r| r.strip_suffix('`'));
            match dup {
                Some(f) if base.is_some() && !user.iter().any(|(k, _)| k == f) => {
                    t.remove(f);
                }
                _ => break m,
            }
        };
        if let Some(f) = full
            .strip_prefix("missing field `")
            .and_then(|r| r.strip_suffix('`'))
        {
            return Err(o.err(f, "is required"));
        }
        // The first key whose value serde refuses: the shortest prefix of
        // the keys that fails the same way.
        for i in 0..user.len() {
            if de(&table(&user[..=i])?).err().as_ref() == Some(&full) {
                return Err(o.err(&user[i].0, full));
            }
        }
        Err(o.err("", full))
    }

    /// A tuner constructor → method: the table read into hetbo-opt's
    /// [`TunerConfig`] by serde, after the values serde cannot read itself
    /// (constructors, a Lua feature map, a prior's data file) are put into
    /// serde's shape. A Lua feature map is added to `maps`, and its index
    /// kept in the configuration, so that it goes wherever the method goes.
    fn method(
        &self,
        v: Value,
        parent: &Origin,
        space: &SearchSpaceSpec,
        base_dir: &Path,
        maps: &mut Vec<LuaFeatureMap>,
    ) -> Result<Method> {
        let mut o = self.open(v, &TUNER_KINDS, "tuner", parent, false)?;
        let name = o.opt_string("name")?;
        let preset = match o.opt_string("preset")? {
            None => None,
            Some(p) => {
                let same: Vec<&str> = NAMED
                    .iter()
                    .map(|(n, _)| *n)
                    .filter(|n| TunerConfig::named(n).is_some_and(|t| t.kind() == o.kind))
                    .collect();
                match TunerConfig::named(&p) {
                    Some(t) if t.kind() == o.kind => Some(t),
                    _ => {
                        return Err(o.err(
                            "preset",
                            format!(
                                "`{p}` is not a named {}{{…}} configuration (named: {})",
                                o.kind,
                                same.join(", ")
                            ),
                        ))
                    }
                }
            }
        };
        let mut keys: Vec<(String, Json)> = Vec::new();
        let mut priors = None;
        let mut noise = None;
        for pair in o.t.pairs::<Value, Value>() {
            let (k, v) = pair?;
            // `check_keys` has let only names through.
            let Value::String(k) = k else { continue };
            let k = k.to_string_lossy();
            let v = match k.as_str() {
                "name" | "preset" | "__args" => continue,
                "priors" => {
                    priors = Some(v);
                    continue;
                }
                "acquisition" => to_json(&o, &k, &self.acquisition(v, &o.origin)?)?,
                "noise" => {
                    let (mut n, f) = self.noise(v, &o.origin, space, base_dir)?;
                    if let (Some(f), NoiseConfig::Custom { map, .. }) = (f, &mut n) {
                        *map = Some(maps.len());
                        maps.push(f);
                    }
                    // serde skips the map's index: it is put back below.
                    keys.push((k.clone(), to_json(&o, &k, &n)?));
                    noise = Some(n);
                    continue;
                }
                "fit" => fit_json(o.json(&k, &v)?),
                _ => o.json(&k, &v)?,
            };
            keys.push((k, v));
        }
        keys.sort_by(|a, b| a.0.cmp(&b.0));
        let tuner = match o.kind.as_str() {
            "bo" => {
                let mut c = self.read(&o, &keys, preset.as_ref().and_then(TunerConfig::bo))?;
                if let Some(n) = noise {
                    c.noise = n;
                }
                if let Some(p) = priors {
                    self.priors(&o, p, &mut c)?;
                }
                TunerConfig::Bo(c)
            }
            "cmaes" => TunerConfig::Cmaes(self.read(
                &o,
                &keys,
                match &preset {
                    Some(TunerConfig::Cmaes(c)) => Some(c),
                    _ => None,
                },
            )?),
            "random" => TunerConfig::Random(self.read(
                &o,
                &keys,
                match &preset {
                    Some(TunerConfig::Random(c)) => Some(c),
                    _ => None,
                },
            )?),
            _ => TunerConfig::Grid(self.read(
                &o,
                &keys,
                preset.as_ref().and_then(TunerConfig::grid),
            )?),
        };
        tuner.check().map_err(|e| match e {
            hetbo_opt::OptError::InvalidConfig { field, reason, .. } => o.err(field, reason),
            e => o.err("", e.to_string()),
        })?;
        let default_name = match tuner.bo() {
            Some(b) if b.noise.is_homo() => "bo_homo",
            Some(_) => "bo_hetero",
            None => tuner.kind(),
        };
        Ok(Method {
            name: name.unwrap_or_else(|| default_name.to_string()),
            tuner,
            origin: o.origin.clone(),
        })
    }

    /// `experiment{…}`.
    pub(crate) fn experiment(&self, v: Value, file: &Path) -> Result<crate::Experiment> {
        // Only a return value that is not experiment{…} gets the hint; an
        // unknown key inside it is reported as such (below).
        let mut o = self
            .open_raw(v, &["experiment"], "experiment", &self.fallback, false)
            .map_err(|e| match e {
                ScriptError::Config {
                    location, message, ..
                } => ScriptError::Config {
                    location,
                    context: "the script's return value".into(),
                    message: format!(
                        "{message}; an experiment script must end with `return experiment{{…}}`"
                    ),
                },
                e => e,
            })?;
        o.check_keys(&known_keys("experiment"))?;
        let origin = o.origin.clone();
        let base_dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        let name = match o.opt_string("name")? {
            Some(n) => n,
            None => file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "experiment".into()),
        };
        let tv = o.req("task")?;
        let task = self.task(tv, &origin)?;
        let ts = task.spec().clone();
        let sv = o.req("search_space")?;
        let space = self.search_space(sv, &origin, &ts)?;
        let mv = o.req("mppi")?;
        let mppi = self.mppi(mv, &origin, ts.action_dim, &space)?;
        let pv = o.req("plant")?;
        let plant = self.plant(pv, &origin, &ts)?;
        let mv = o.opt("model")?;
        let model = self.model(mv, &origin, &plant, &ts)?;
        let mut methods = Vec::new();
        let mut maps = Vec::new();
        let tuner = o.opt("tuner")?;
        let list = o.opt("methods")?;
        match (tuner, list) {
            (Some(_), Some(_)) => {
                return Err(o.err("", "give `tuner = …` or `methods = {…}`, not both"))
            }
            (None, None) => {
                return Err(o.err(
                    "tuner",
                    "is required (or `methods = { bo{…}, cmaes{…}, … }`)",
                ))
            }
            (Some(t), None) => {
                methods.push(self.method(t, &origin, &space, &base_dir, &mut maps)?);
            }
            (None, Some(Value::Table(t))) => {
                for v in t.sequence_values::<Value>() {
                    let v = v.map_err(ScriptError::Lua)?;
                    let m = self.method(v, &origin, &space, &base_dir, &mut maps)?;
                    if methods.iter().any(|x: &Method| x.name == m.name) {
                        return Err(ScriptError::Config {
                            location: m.origin.to_string(),
                            context: "experiment{…}.methods".into(),
                            message: format!(
                                "two methods are called `{}`; give each a distinct `name = …`",
                                m.name
                            ),
                        });
                    }
                    methods.push(m);
                }
                if methods.is_empty() {
                    return Err(o.err("methods", "needs at least one tuner"));
                }
            }
            (None, Some(other)) => {
                return Err(o.err(
                    "methods",
                    format!("expected a list of tuners, got {}", type_of(&other)),
                ))
            }
        }
        let iterations = o.uint("iterations", 1)? as usize;
        let episodes = o.uint("episodes", 1)? as usize;
        let steps = o.uint("steps", 1)? as usize;
        let seed = o.opt_uint("seed", 0)?.unwrap_or(0);
        let trials = o.opt_uint("trials", 1)?.unwrap_or(1) as usize;
        let risk = self.risk(&mut o, episodes)?;
        let start = match o.opt("start")? {
            None => None,
            Some(Value::Table(t)) => {
                let mut x = vec![f64::NAN; space.dims.len()];
                for pair in t.pairs::<Value, Value>() {
                    let (k, v) = pair.map_err(ScriptError::Lua)?;
                    let names: Vec<&str> = space.dims.iter().map(|d| d.name.as_str()).collect();
                    let k = match k {
                        Value::String(s) => s.to_string_lossy(),
                        _ => {
                            return Err(o.err(
                                "start",
                                format!("keys must be dimension names ({})", names.join(", ")),
                            ))
                        }
                    };
                    let Some(i) = space.index_of(&k) else {
                        return Err(o.err(
                            "start",
                            format!(
                                "unknown dimension `{k}` (the search space has: {})",
                                names.join(", ")
                            ),
                        ));
                    };
                    let val = num(&v).ok_or_else(|| {
                        o.err(
                            "start",
                            format!("`{k}` is {}, expected a number", type_of(&v)),
                        )
                    })?;
                    let d = &space.dims[i];
                    if !(val >= d.lo && val <= d.hi) {
                        return Err(o.err(
                            "start",
                            format!("`{k}` = {val} is outside [{}, {}]", d.lo, d.hi),
                        ));
                    }
                    x[i] = val;
                }
                if let Some(i) = x.iter().position(|v| v.is_nan()) {
                    return Err(o.err(
                        "start",
                        format!(
                            "gives no value for `{}`; name every dimension",
                            space.dims[i].name
                        ),
                    ));
                }
                Some(x)
            }
            Some(other) => {
                return Err(o.err(
                    "start",
                    format!("expected {{ lambda = …, … }}, got {}", type_of(&other)),
                ))
            }
        };
        let spec = ExperimentSpec {
            name,
            task: ts,
            plant,
            model,
            mppi,
            search_space: space,
            methods,
            iterations,
            episodes,
            steps,
            seed,
            trials,
            start,
            risk,
            origin,
        };
        Ok(crate::Experiment {
            spec,
            task,
            feature_maps: maps,
            host: self.host.clone(),
        })
    }
}

/// The name of `known` nearest to `name`, if a typo away (at most two edits).
pub(crate) fn nearest<'a>(known: &[&'a str], name: &str) -> Option<&'a str> {
    known
        .iter()
        .map(|k| (lev(k, name), *k))
        .filter(|(d, _)| *d <= 2)
        .min()
        .map(|(_, k)| k)
}

/// A Lua name: what `p.name` can read.
fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}
