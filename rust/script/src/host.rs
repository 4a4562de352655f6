//! The Lua state: trusted prelude, sandboxed environments, `require` under
//! `scripts/`, memory and loop limits, and error translation.

use crate::error::{Result, ScriptError};
use mlua::{Function, Lua, LuaOptions, StdLib, Table, Value};
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

const PRELUDE: &str = include_str!("prelude.lua");

/// Resource limits of a host. Both stop a runaway script with a clear error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Bytes of memory the Lua state may allocate in total (default 512 MiB).
    pub memory_bytes: usize,
    /// Loop iterations (and function entries) one call of a script function
    /// may take (default 10⁷). For a batch cost the budget applies to each
    /// state separately. LuaJIT does not run instruction-count hooks inside
    /// compiled code, so the host counts loop iterations instead: it inserts
    /// a counter at the top of every loop body and function of user code.
    pub loop_iterations: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            memory_bytes: 512 << 20,
            loop_iterations: 10_000_000,
        }
    }
}

pub(crate) struct Inner {
    pub(crate) lua: Lua,
    pub(crate) prelude: Table,
    root: PathBuf,
    pub(crate) limits: Limits,
    loaded: RefCell<HashMap<String, Value>>,
    loading: RefCell<Vec<String>>,
    /// Source text of every script file run (by chunk name), for locating
    /// keys in error messages. Chunks of the sandbox's `load` are not kept.
    sources: RefCell<HashMap<String, Rc<str>>>,
}

/// A Lua state for hetbo scripts. Cheap to create (≈ a millisecond); not
/// `Send`: create one per thread.
#[derive(Clone)]
pub struct Host {
    pub(crate) inner: Rc<Inner>,
}

impl std::fmt::Debug for Host {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Host")
            .field("root", &self.inner.root)
            .finish()
    }
}

fn host_err(e: mlua::Error) -> ScriptError {
    ScriptError::Lua(e)
}

/// Splits `"file:12: message"` into (`"file:12"`, `"message"`).
pub(crate) fn split_location(msg: &str) -> Option<(String, String)> {
    let bytes = msg.as_bytes();
    let mut i = 0;
    while let Some(off) = msg[i..].find(':') {
        let c = i + off;
        let mut j = c + 1;
        while j < bytes.len() && bytes[j].is_ascii_digit() {
            j += 1;
        }
        if j > c + 1 && j < bytes.len() && bytes[j] == b':' {
            let rest = msg[j + 1..].trim_start();
            return Some((msg[..j].to_string(), rest.to_string()));
        }
        i = c + 1;
    }
    None
}

/// The message of a Lua error without mlua's traceback decoration.
pub(crate) fn lua_message(e: &mlua::Error) -> String {
    match e {
        mlua::Error::RuntimeError(m) | mlua::Error::MemoryError(m) => strip_traceback(m),
        mlua::Error::SyntaxError { message, .. } => strip_traceback(message),
        mlua::Error::CallbackError { cause, .. } => lua_message(cause),
        mlua::Error::WithContext { cause, .. } => lua_message(cause),
        mlua::Error::ExternalError(inner) => {
            if let Some(s) = inner.downcast_ref::<ScriptError>() {
                s.to_string()
            } else {
                inner.to_string()
            }
        }
        other => strip_traceback(&other.to_string()),
    }
}

fn strip_traceback(m: &str) -> String {
    match m.find("\nstack traceback:") {
        Some(i) => m[..i].to_string(),
        None => m.to_string(),
    }
}

/// A `ScriptError` carried through Lua unchanged (from a Rust callback).
fn inner_script_error(e: &mlua::Error) -> Option<&ScriptError> {
    match e {
        mlua::Error::CallbackError { cause, .. } | mlua::Error::WithContext { cause, .. } => {
            inner_script_error(cause)
        }
        mlua::Error::ExternalError(inner) => inner.downcast_ref::<ScriptError>(),
        _ => None,
    }
}

/// Translates an error raised while running user code.
pub(crate) fn runtime_error(e: mlua::Error, function: &str, fallback: &str) -> ScriptError {
    if let Some(s) = inner_script_error(&e) {
        return clone_error(s);
    }
    if let mlua::Error::MemoryError(m) = &e {
        // Lua calls no error handler for a failed allocation, so no line is
        // known; a script that grows gradually is stopped earlier, at its
        // line, by the prelude's memory check.
        let (location, at) = match fallback.strip_suffix(":?") {
            Some(file) => (file.to_string(), "the script".to_string()),
            None => (
                fallback.to_string(),
                format!("where `{function}` is defined"),
            ),
        };
        return ScriptError::Runtime {
            location,
            function: function.to_string(),
            message: format!(
                "memory limit exceeded ({m}): one allocation would have passed the host's memory limit; Lua reports no line for an allocation that fails, so this names {at} — look there for a large string.rep, string or table"
            ),
        };
    }
    let msg = lua_message(&e);
    match split_location(&msg) {
        Some((location, message)) => ScriptError::Runtime {
            location,
            function: function.to_string(),
            message,
        },
        None => ScriptError::Runtime {
            location: fallback.to_string(),
            function: function.to_string(),
            message: msg,
        },
    }
}

fn clone_error(e: &ScriptError) -> ScriptError {
    match e {
        ScriptError::Io { path, source } => ScriptError::Io {
            path: path.clone(),
            source: std::io::Error::new(source.kind(), source.to_string()),
        },
        ScriptError::Syntax { location, message } => ScriptError::Syntax {
            location: location.clone(),
            message: message.clone(),
        },
        ScriptError::Config {
            location,
            context,
            message,
        } => ScriptError::Config {
            location: location.clone(),
            context: context.clone(),
            message: message.clone(),
        },
        ScriptError::Runtime {
            location,
            function,
            message,
        } => ScriptError::Runtime {
            location: location.clone(),
            function: function.clone(),
            message: message.clone(),
        },
        ScriptError::BadParam { task, name, value } => ScriptError::BadParam {
            task: task.clone(),
            name: name.clone(),
            value: *value,
        },
        ScriptError::Require {
            location,
            module,
            message,
        } => ScriptError::Require {
            location: location.clone(),
            module: module.clone(),
            message: message.clone(),
        },
        ScriptError::Dim {
            what,
            expected,
            got,
        } => ScriptError::Dim {
            what: what.clone(),
            expected: *expected,
            got: *got,
        },
        ScriptError::Lua(e) => ScriptError::Lua(e.clone()),
        ScriptError::FeatureMap { method, source } => ScriptError::FeatureMap {
            method: method.clone(),
            source: source.clone(),
        },
        ScriptError::Cost(e) => ScriptError::Cost(e.clone()),
        ScriptError::CostMismatch { batch, single } => ScriptError::CostMismatch {
            batch: *batch,
            single: *single,
        },
    }
}

/// The prelude's table constructors, `name{ key = value, … }`. With
/// [`POSITIONAL_CTORS`] the one list of constructors: `prelude.lua` makes
/// them from it, and key lines are looked for inside them.
pub(crate) const TABLE_CTORS: [&str; 11] = [
    "task",
    "search_space",
    "mppi",
    "experiment",
    "bo",
    "cmaes",
    "random",
    "grid",
    "kernel_features",
    "zenoh",
    "robot",
];

/// The prelude's positional constructors, `name(a, b)`, with the keys
/// their arguments become (and the only keys they take).
pub(crate) const POSITIONAL_CTORS: [(&str, &[&str]); 14] = [
    ("ucb", &["kappa"]),
    ("ei", &["xi"]),
    ("aei", &[]),
    ("homo", &[]),
    ("poly", &["degree", "basis"]),
    ("builtin", &["model", "options"]),
    ("plant", &["kind", "options"]),
    ("prior", &["path", "options"]),
    ("lognormal", &["mu", "sigma"]),
    ("normal", &["mu", "sigma"]),
    ("mean", &[]),
    ("quantile", &["q"]),
    ("mean_minus_std", &["k"]),
    ("cvar", &["alpha"]),
];

/// The argument names of a positional constructor.
pub(crate) fn positional_args(kind: &str) -> Option<&'static [&'static str]> {
    POSITIONAL_CTORS
        .iter()
        .find(|(k, _)| *k == kind)
        .map(|(_, a)| *a)
}

fn is_ctor(name: &str) -> bool {
    TABLE_CTORS.contains(&name) || positional_args(name).is_some()
}

/// Lexical scanner over Lua source that skips comments and strings.
struct Lex<'a> {
    b: &'a [u8],
}

impl Lex<'_> {
    /// `[` `=`* `[` at `i` → (level, index after the opening).
    fn long_open(&self, i: usize) -> Option<(usize, usize)> {
        if self.b.get(i) != Some(&b'[') {
            return None;
        }
        let mut j = i + 1;
        while self.b.get(j) == Some(&b'=') {
            j += 1;
        }
        (self.b.get(j) == Some(&b'[')).then_some((j - i - 1, j + 1))
    }

    fn skip_long(&self, mut j: usize, level: usize) -> usize {
        let b = self.b;
        while j < b.len() {
            if b[j] == b']' {
                let mut k = j + 1;
                while b.get(k) == Some(&b'=') {
                    k += 1;
                }
                if k - j - 1 == level && b.get(k) == Some(&b']') {
                    return k + 1;
                }
            }
            j += 1;
        }
        b.len()
    }

    /// If a comment or string starts at `i`, the index after it.
    fn skip_opaque(&self, i: usize) -> Option<usize> {
        let b = self.b;
        let c = b[i];
        if c == b'-' && b.get(i + 1) == Some(&b'-') {
            let mut i = i + 2;
            if let Some((level, after)) = self.long_open(i) {
                return Some(self.skip_long(after, level));
            }
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
            return Some(i);
        }
        if c == b'[' {
            return self
                .long_open(i)
                .map(|(level, after)| self.skip_long(after, level));
        }
        if c == b'"' || c == b'\'' {
            let mut i = i + 1;
            while i < b.len() && b[i] != c && b[i] != b'\n' {
                if b[i] == b'\\' {
                    i += 1;
                }
                i += 1;
            }
            return Some((i + 1).min(b.len()));
        }
        None
    }

    fn skip_space(&self, mut i: usize) -> usize {
        while i < self.b.len() && self.b[i].is_ascii_whitespace() {
            i += 1;
        }
        i
    }

    fn ident_end(&self, mut i: usize) -> usize {
        while i < self.b.len() && (self.b[i].is_ascii_alphanumeric() || self.b[i] == b'_') {
            i += 1;
        }
        i
    }

    /// Index after the bracket matching the opener at `i` (`{` or `(`).
    fn matching(&self, i: usize) -> Option<usize> {
        let (open, close) = (self.b[i], if self.b[i] == b'{' { b'}' } else { b')' });
        let mut depth = 0usize;
        let mut j = i;
        while j < self.b.len() {
            if let Some(k) = self.skip_opaque(j) {
                j = k;
                continue;
            }
            if self.b[j] == open {
                depth += 1;
            } else if self.b[j] == close {
                depth -= 1;
                if depth == 0 {
                    return Some(j + 1);
                }
            }
            j += 1;
        }
        None
    }
}

/// Prepares user source, keeping every line where it was:
///
/// * inserts the loop-budget counter after each `do` and `repeat`, before
///   each `goto`, and at the start of each function body;
/// * wraps `return ctor{…}` / `return ctor(…)` in parentheses, so that the
///   constructor call is not a tail call and can see the line it was
///   called from.
///
/// Strings and comments are skipped.
pub(crate) fn instrument(src: &str) -> String {
    const TICK: &str = " __hb_tick();";
    let b = src.as_bytes();
    let lex = Lex { b };
    // A shebang line is not Lua; keep the line, drop its text.
    let start = if src.starts_with('#') {
        src.find('\n').unwrap_or(src.len())
    } else {
        0
    };
    let mut inserts: Vec<(usize, &str)> = Vec::new();
    let mut i = start;
    while i < b.len() {
        if let Some(j) = lex.skip_opaque(i) {
            i = j;
            continue;
        }
        let c = b[i];
        if c.is_ascii_alphabetic() || c == b'_' {
            let s = i;
            i = lex.ident_end(i);
            match &src[s..i] {
                "do" | "repeat" => inserts.push((i, TICK)),
                "goto" => inserts.push((s, "__hb_tick(); ")),
                "function" => {
                    // Parameter lists hold only names, commas and `...`; give up
                    // on anything else (a comment, a string) rather than guess.
                    let mut j = i;
                    while j < b.len()
                        && b[j] != b')'
                        && (b[j].is_ascii_alphanumeric() || b"_ \t\r\n(,.:".contains(&b[j]))
                    {
                        j += 1;
                    }
                    if b.get(j) == Some(&b')') {
                        i = j + 1;
                        inserts.push((i, TICK));
                    }
                }
                "return" => {
                    let k = lex.skip_space(i);
                    let e = lex.ident_end(k);
                    if e > k && is_ctor(&src[k..e]) {
                        let o = lex.skip_space(e);
                        if matches!(b.get(o), Some(b'{') | Some(b'(')) {
                            if let Some(end) = lex.matching(o) {
                                inserts.push((k, "("));
                                inserts.push((end, ")"));
                            }
                        }
                    }
                }
                _ => {}
            }
        } else if c.is_ascii_digit() {
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'.' || b[i] == b'_') {
                i += 1;
            }
        } else {
            i += 1;
        }
    }
    inserts.sort_by_key(|&(p, _)| p);
    let mut out = String::with_capacity(src.len() + 16 * inserts.len() + 64);
    out.push_str("local __hb_tick = __hb_tick;");
    if start > 0 {
        out.push_str(" --");
    }
    let mut last = start;
    for (p, text) in inserts {
        out.push_str(&src[last..p]);
        out.push_str(text);
        last = p;
    }
    out.push_str(&src[last..]);
    out
}

/// Block keywords of Lua: each opener is closed by `end` (`until` for `repeat`).
fn block_depth_change(word: &str) -> isize {
    match word {
        "function" | "if" | "do" | "repeat" => 1,
        "end" | "until" => -1,
        _ => 0,
    }
}

/// The 1-based line of `key = …` written directly inside the constructor
/// call `ctor{…}` that starts on line `line` of `src`: where a key error
/// belongs, rather than the line of the call. `None` if there is no such
/// call on that line or no such key in it (then the call's line is used).
pub(crate) fn key_line(src: &str, line: u32, ctor: &str, key: &str) -> Option<u32> {
    let b = src.as_bytes();
    let lex = Lex { b };
    let line_no = |pos: usize| 1 + b[..pos].iter().filter(|&&c| c == b'\n').count() as u32;
    let start = match line {
        0 => return None,
        1 => 0,
        n => {
            b.iter()
                .enumerate()
                .filter(|(_, &c)| c == b'\n')
                .nth(n as usize - 2)?
                .0
                + 1
        }
    };
    let end = src[start..].find('\n').map_or(b.len(), |k| start + k);
    let mut i = start;
    while i < end {
        if let Some(j) = lex.skip_opaque(i) {
            i = j;
            continue;
        }
        let c = b[i];
        if c.is_ascii_alphabetic() || c == b'_' {
            let s = i;
            i = lex.ident_end(i);
            let field = s > 0 && matches!(b[s - 1], b'.' | b':');
            let open = lex.skip_space(i);
            if !field && &src[s..i] == ctor && b.get(open) == Some(&b'{') {
                if let Some(pos) = key_in_table(&lex, src, open, key) {
                    return Some(line_no(pos));
                }
            }
        } else if c.is_ascii_digit() {
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'.' || b[i] == b'_') {
                i += 1;
            }
        } else {
            i += 1;
        }
    }
    None
}

/// Byte offset of the key `key` among the direct `key = value` fields of
/// the table constructor whose `{` is at `open`.
fn key_in_table(lex: &Lex<'_>, src: &str, open: usize, key: &str) -> Option<usize> {
    let b = lex.b;
    // `=` that assigns (not `==`) at `i`, after spaces.
    let assigns = |i: usize| {
        let e = lex.skip_space(i);
        b.get(e) == Some(&b'=') && b.get(e + 1) != Some(&b'=')
    };
    let mut depth: isize = 0;
    let mut i = open + 1;
    while i < b.len() {
        if let Some(j) = lex.skip_opaque(i) {
            i = j;
            continue;
        }
        let c = b[i];
        if c.is_ascii_alphabetic() || c == b'_' {
            let s = i;
            i = lex.ident_end(i);
            let word = &src[s..i];
            let change = block_depth_change(word);
            if change != 0 {
                depth += change;
            } else if depth == 0
                && word == key
                && !(s > 0 && matches!(b[s - 1], b'.' | b':'))
                && assigns(i)
            {
                return Some(s);
            }
            continue;
        }
        match c {
            b'[' if depth == 0 => {
                // `["key"] = …`
                let q = lex.skip_space(i + 1);
                if matches!(b.get(q), Some(b'"') | Some(b'\'')) {
                    let after = lex.skip_opaque(q)?;
                    let close = lex.skip_space(after);
                    if b.get(close) == Some(&b']')
                        && after >= q + 2
                        && &src[q + 1..after - 1] == key
                        && assigns(close + 1)
                    {
                        return Some(q);
                    }
                }
                depth += 1;
            }
            b'{' | b'(' | b'[' => depth += 1,
            b'}' | b')' | b']' => {
                if depth == 0 {
                    return None;
                }
                depth -= 1;
            }
            b'0'..=b'9' => {
                while i + 1 < b.len()
                    && (b[i + 1].is_ascii_alphanumeric() || b[i + 1] == b'.' || b[i + 1] == b'_')
                {
                    i += 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// True if `name` is a valid module name: dot-separated identifiers.
fn valid_module(name: &str) -> bool {
    !name.is_empty()
        && name.split('.').all(|p| {
            !p.is_empty()
                && p.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_')
                && !p.as_bytes()[0].is_ascii_digit()
        })
}

impl Host {
    /// A host whose `require` resolves modules under `root` (normally the
    /// project's `scripts/` directory), with default limits.
    pub fn new(root: impl Into<PathBuf>) -> Result<Self> {
        Self::with_limits(root, Limits::default())
    }

    /// A host with explicit limits.
    pub fn with_limits(root: impl Into<PathBuf>, limits: Limits) -> Result<Self> {
        // SAFETY-relevant: the full library (ffi, debug) is loaded for the
        // trusted prelude only; user chunks run in sandbox environments that
        // never contain these libraries.
        let lua = unsafe { Lua::unsafe_new_with(StdLib::ALL, LuaOptions::default()) };
        lua.set_memory_limit(limits.memory_bytes)
            .map_err(host_err)?;
        let positional = lua.create_table().map_err(host_err)?;
        for (k, args) in POSITIONAL_CTORS {
            positional
                .raw_set(k, lua.create_sequence_from(args.iter().copied())?)
                .map_err(host_err)?;
        }
        let prelude: Table = lua
            .load(PRELUDE)
            .set_name("=hetbo prelude")
            .call((lua.create_sequence_from(TABLE_CTORS)?, positional))
            .map_err(host_err)?;
        let set_limit: Function = prelude.get("set_loop_limit").map_err(host_err)?;
        set_limit
            .call::<()>(limits.loop_iterations as f64)
            .map_err(host_err)?;
        let set_memory: Function = prelude.get("set_memory_limit").map_err(host_err)?;
        set_memory
            .call::<()>(limits.memory_bytes as f64)
            .map_err(host_err)?;
        let inner = Rc::new(Inner {
            lua: lua.clone(),
            prelude,
            root: root.into(),
            limits,
            loaded: RefCell::new(HashMap::new()),
            loading: RefCell::new(Vec::new()),
            sources: RefCell::new(HashMap::new()),
        });
        let host = Host { inner };
        host.install_require()?;
        host.install_load()?;
        Ok(host)
    }

    /// The directory `require` resolves under.
    pub fn root(&self) -> &Path {
        &self.inner.root
    }

    /// Every script file this host has run — an experiment and the modules
    /// it required — sorted, so that an experiment can be carried elsewhere
    /// (an FMU's resources) with everything it needs.
    pub fn files_run(&self) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = self
            .inner
            .sources
            .borrow()
            .keys()
            .map(PathBuf::from)
            .filter(|p| p.is_file())
            .collect();
        v.sort();
        v
    }

    pub(crate) fn lua(&self) -> &Lua {
        &self.inner.lua
    }

    pub(crate) fn prelude(&self) -> &Table {
        &self.inner.prelude
    }

    fn install_require(&self) -> Result<()> {
        let weak = Rc::downgrade(&self.inner);
        let f = self
            .inner
            .lua
            .create_function(move |lua, name: Value| {
                let inner = weak
                    .upgrade()
                    .ok_or_else(|| mlua::Error::runtime("host is gone"))?;
                let host = Host { inner };
                let location = caller_location(lua);
                let name = match name {
                    Value::String(s) => s.to_str()?.to_string(),
                    other => {
                        return Err(mlua::Error::external(ScriptError::Require {
                            location,
                            module: format!("{other:?}"),
                            message: "the module name must be a string".into(),
                        }))
                    }
                };
                host.require(&name, &location)
                    .map_err(mlua::Error::external)
            })
            .map_err(host_err)?;
        let base: Table = self.inner.prelude.get("base").map_err(host_err)?;
        base.raw_set("require", f).map_err(host_err)?;
        Ok(())
    }

    fn install_load(&self) -> Result<()> {
        let weak = Rc::downgrade(&self.inner);
        let f = self
            .inner
            .lua
            .create_function(
                move |_lua, (src, name, env): (String, String, Option<Table>)| {
                    let inner = weak
                        .upgrade()
                        .ok_or_else(|| mlua::Error::runtime("host is gone"))?;
                    let host = Host { inner };
                    match host.compile(&src, &name, env) {
                        Ok(f) => Ok((Value::Function(f), Value::Nil)),
                        Err(e) => Ok((
                            Value::Nil,
                            Value::String(host.lua().create_string(e.to_string())?),
                        )),
                    }
                },
            )
            .map_err(host_err)?;
        self.inner.prelude.set("host_load", f).map_err(host_err)?;
        Ok(())
    }

    /// Resolves and runs a module once; later calls return the cached value.
    fn require(&self, name: &str, location: &str) -> Result<Value> {
        let err = |message: String| ScriptError::Require {
            location: location.to_string(),
            module: name.to_string(),
            message,
        };
        if !valid_module(name) {
            return Err(err(
                "module names are dot-separated identifiers resolved under scripts/ (e.g. \"tasks.pendulum\")".into(),
            ));
        }
        if let Some(v) = self.inner.loaded.borrow().get(name) {
            return Ok(v.clone());
        }
        if self.inner.loading.borrow().iter().any(|n| n == name) {
            return Err(err("circular require".into()));
        }
        let rel: PathBuf = name.split('.').collect::<PathBuf>().with_extension("lua");
        let path = self.inner.root.join(&rel);
        if !path.is_file() {
            return Err(err(format!(
                "no file {} (modules resolve under {} only)",
                path.display(),
                self.inner.root.display()
            )));
        }
        self.inner.loading.borrow_mut().push(name.to_string());
        let result = self.run_file(&path);
        self.inner.loading.borrow_mut().retain(|n| n != name);
        let v = result?;
        // A module that returns nothing is cached as `true`, as Lua does.
        let v = if v.is_nil() { Value::Boolean(true) } else { v };
        self.inner
            .loaded
            .borrow_mut()
            .insert(name.to_string(), v.clone());
        Ok(v)
    }

    /// Compiles user source in a fresh sandbox environment (or `env`).
    pub(crate) fn compile(&self, src: &str, name: &str, env: Option<Table>) -> Result<Function> {
        if src.as_bytes().first() == Some(&0x1b) {
            return Err(ScriptError::Syntax {
                location: format!("{name}:1"),
                message: "binary (bytecode) chunks are not allowed".into(),
            });
        }
        let env = match env {
            Some(e) => e,
            None => self.new_env()?,
        };
        let chunk_name = format!("@{name}");
        self.inner
            .lua
            .load(instrument(src))
            .set_name(chunk_name)
            .set_mode(mlua::ChunkMode::Text)
            .set_environment(env)
            .into_function()
            .map_err(|e| {
                let msg = lua_message(&e);
                match split_location(&msg) {
                    Some((location, message)) => ScriptError::Syntax { location, message },
                    None => ScriptError::Syntax {
                        location: format!("{name}:?"),
                        message: msg,
                    },
                }
            })
    }

    pub(crate) fn new_env(&self) -> Result<Table> {
        let f: Function = self.inner.prelude.get("new_env").map_err(host_err)?;
        f.call(()).map_err(host_err)
    }

    /// Loads and runs a script file in a fresh sandbox, returning what it returns.
    pub fn run_file(&self, path: &Path) -> Result<Value> {
        let src = std::fs::read_to_string(path).map_err(|source| ScriptError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let name = path.display().to_string();
        self.run_source(&src, &name)
    }

    /// The source text of the script file `name` this host ran, if any.
    pub(crate) fn source_of(&self, name: &str) -> Option<Rc<str>> {
        self.inner.sources.borrow().get(name).cloned()
    }

    /// Runs source text as if it were a file called `name`.
    pub fn run_source(&self, src: &str, name: &str) -> Result<Value> {
        self.inner
            .sources
            .borrow_mut()
            .insert(name.to_string(), Rc::from(src));
        let f = self.compile(src, name, None)?;
        let run: Function = self.inner.prelude.get("run").map_err(host_err)?;
        run.call::<Value>(f)
            .map_err(|e| runtime_error(e, "main chunk", &format!("{name}:?")))
    }
}

/// `file:line` of the Lua code calling the current Rust callback.
pub(crate) fn caller_location(lua: &Lua) -> String {
    // The nearest frame of a script file (chunk names start with `@`).
    for level in 1..8 {
        let found = lua.inspect_stack(level, |d| {
            let src = d.source();
            let file = src.source.as_deref().unwrap_or("");
            file.strip_prefix('@')
                .map(|f| format!("{}:{}", f, d.current_line().unwrap_or(0)))
        });
        match found {
            Some(Some(loc)) => return loc,
            Some(None) => continue,
            None => break,
        }
    }
    "?:?".into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_location_finds_file_and_line() {
        assert_eq!(
            split_location("scripts/a.lua:12: attempt to call nil"),
            Some(("scripts/a.lua:12".into(), "attempt to call nil".into()))
        );
        assert_eq!(split_location("no location here"), None);
    }

    #[test]
    fn instrument_keeps_lines_and_skips_strings() {
        let src = "local s = \"do\" -- repeat\nfor i=1,3 do\n x = [[while true do]]\nend\nrepeat until true\n";
        let out = instrument(src);
        assert_eq!(out.lines().count(), src.lines().count());
        assert!(out.contains("for i=1,3 do __hb_tick();"));
        assert!(out.contains("repeat __hb_tick(); until"));
        assert!(out.contains("[[while true do]]"));
        assert!(out.contains("\"do\" -- repeat"));
    }

    #[test]
    fn returned_constructors_are_not_tail_calls() {
        let src = "return task{ a = \"}\", b = { 1 } -- }\n}\nreturn x{}\n";
        let out = instrument(src);
        assert!(
            out.contains("return (task{ a = \"}\", b = { 1 } -- }\n})"),
            "{out}"
        );
        assert!(out.contains("return x{}"), "{out}");
        assert_eq!(out.lines().count(), src.lines().count());
    }

    #[test]
    fn key_lines_are_found_inside_their_constructor() {
        let src = "local t = x{ a = 1 }\nreturn experiment{\n  task = t, -- note = 1\n  plant = builtin(\"p\", { noise = 1 }),\n  cost = function(s) local tuner = 1 if s then tuner = 2 end return tuner end,\n  [\"quoted\"] = 3,\n  nested = { tuner = 1 },\n  tunr = random{},\n}\n";
        let at = |key| key_line(src, 2, "experiment", key);
        assert_eq!(at("task"), Some(3));
        assert_eq!(at("plant"), Some(4));
        assert_eq!(at("quoted"), Some(6));
        assert_eq!(at("tunr"), Some(8));
        // Not direct fields: inside a function body, a nested table, a comment.
        assert_eq!(at("tuner"), None);
        assert_eq!(at("noise"), None);
        assert_eq!(at("note"), None);
        // Not a constructor on that line, or another constructor.
        assert_eq!(key_line(src, 3, "experiment", "task"), None);
        assert_eq!(key_line(src, 1, "x", "a"), Some(1));
        assert_eq!(key_line(src, 1, "experiment", "a"), None);
        assert_eq!(key_line(src, 99, "experiment", "a"), None);
    }

    #[test]
    fn module_names_are_checked() {
        assert!(valid_module("tasks.pendulum"));
        assert!(!valid_module("../etc/passwd"));
        assert!(!valid_module("tasks/pendulum"));
        assert!(!valid_module(""));
        assert!(!valid_module("a..b"));
    }
}
