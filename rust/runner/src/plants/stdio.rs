//! `plant = plant("stdio", { command = "python3 sim.py --fast", timeout = 10 })`:
//! a simulator as a child process that answers one JSON line per request
//! on its standard input and output. It brings a simulator written in any
//! language into a run without Zenoh: hetbo starts one process per worker
//! (`--workers N`, else one), in the directory hetbo runs in, and kills it
//! when the run ends. This file is the whole kind (see [`super`]).
//!
//! Each request is a line hetbo writes; each reply a line the process
//! writes back (docs/protocol.md, "Plants over standard input and output"):
//!
//! | hetbo writes | the process answers |
//! |---|---|
//! | `{"op":"describe"}` | `{"obs_dim":2,"action_dim":1,"state_dim":2,"state_names":["theta","theta_dot"],"deterministic":true}` (names and `deterministic` optional) |
//! | `{"op":"reset","seed":N}` | `{"state":[…]}`, the episode's first state |
//! | `{"op":"step","action":[…]}` | `{"state":[…]}`, with `"obs"` (needed when `obs_dim` ≠ `state_dim`), `"reward"` (else the task's) and `"terminated"` optional |
//!
//! Any reply may instead be `{"error":"…"}`, which refuses the episode
//! with the process's words. A reply that does not come within `timeout`
//! seconds (default 10), or a process that exits, loses the plant (the
//! episode can be rerun on another worker), and the error quotes the last
//! lines the process wrote to its standard error.

use super::{KindOptions, Observed, Plant, PlantKind, PlantPool, PlantShape};
use crate::error::{PlantError, RunnerError};
use serde_json::{json, Value};
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The kind: `plant("stdio", { command = "…", timeout = s })`.
pub const KIND: PlantKind = PlantKind {
    name: "stdio",
    options: OPTIONS,
    open,
};

const OPTIONS: &[&str] = &["command", "timeout"];

/// The default wait for each reply, in seconds.
const DEFAULT_TIMEOUT_S: f64 = 10.0;

/// How many of the process's last standard-error lines an error quotes.
const STDERR_TAIL: usize = 12;

fn open(o: &KindOptions<'_>, workers: Option<usize>) -> Result<Box<dyn PlantPool>, RunnerError> {
    o.finish(OPTIONS)?;
    let command = o.string("command")?;
    // Split on whitespace, no quoting: a path with spaces goes in a wrapper script.
    let argv: Vec<String> = command.split_whitespace().map(str::to_string).collect();
    if argv.is_empty() {
        return Err(o.error("command", "is empty"));
    }
    let timeout = o.positive("timeout")?.unwrap_or(DEFAULT_TIMEOUT_S);
    if which(&argv[0]).is_none() {
        let here = std::env::current_dir()
            .map(|d| d.display().to_string())
            .unwrap_or_else(|_| "?".into());
        return Err(o.error(
            "command",
            format!(
                "`{}` is not a file here ({here}, where hetbo runs and starts it) nor a program on PATH",
                argv[0]
            ),
        ));
    }
    Ok(Box::new(Pool {
        argv,
        timeout: Duration::from_secs_f64(timeout),
        workers: workers.unwrap_or(1),
    }))
}

/// `program` as a path (with a `/`) or found on PATH, as the process start would.
fn which(program: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(program);
    if program.contains('/') {
        return p.is_file().then(|| p.to_path_buf());
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(program))
            .find(|c| c.is_file())
    })
}

/// One process per worker, each started when its worker starts.
struct Pool {
    argv: Vec<String>,
    timeout: Duration,
    workers: usize,
}

impl PlantPool for Pool {
    fn plant(
        &self,
        index: usize,
        _sim_seed: u64,
    ) -> Result<(Box<dyn Plant>, PlantShape), RunnerError> {
        let (plant, shape) = StdioPlant::start(&self.argv, self.timeout, index)?;
        Ok((Box::new(plant), shape))
    }

    fn workers(&self) -> usize {
        self.workers
    }

    fn label(&self) -> String {
        format!("stdio: {}", self.argv.join(" "))
    }
}

/// A simulator process as one worker's plant.
pub struct StdioPlant {
    child: Child,
    stdin: ChildStdin,
    replies: Receiver<std::io::Result<String>>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    /// Says when the process's standard error has closed.
    stderr_closed: Receiver<()>,
    timeout: Duration,
    label: String,
    obs_dim: usize,
    action_dim: usize,
    state_dim: usize,
}

impl StdioPlant {
    /// Starts `argv` as worker `index`'s plant and asks it to describe
    /// itself; the error says which command did not start or answer.
    pub fn start(
        argv: &[String],
        timeout: Duration,
        index: usize,
    ) -> Result<(Self, PlantShape), RunnerError> {
        let program = argv.first().map(String::as_str).unwrap_or_default();
        // The whole command: what ran is what the journal records.
        let label = format!("stdio:{}/{index}", argv.join(" "));
        let mut child = Command::new(program)
            .args(&argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| RunnerError::Io {
                what: "starting the stdio plant",
                path: argv.join(" "),
                source,
            })?;
        let (Some(stdin), Some(stdout), Some(err)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            return Err(RunnerError::Config(format!(
                "stdio plant `{}`: its pipes were not opened",
                argv.join(" ")
            )));
        };
        let (tx, replies) = mpsc::channel();
        // Readers on their own threads, so every wait has a timeout.
        std::thread::Builder::new()
            .name(format!("hetbo-stdio-out{index}"))
            .spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            })
            .map_err(|source| RunnerError::Io {
                what: "starting a reader thread for",
                path: argv.join(" "),
                source,
            })?;
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        let tail = stderr.clone();
        let (closed, stderr_closed) = mpsc::channel();
        std::thread::Builder::new()
            .name(format!("hetbo-stdio-err{index}"))
            .spawn(move || {
                for line in BufReader::new(err).lines().map_while(Result::ok) {
                    let mut t = tail.lock().unwrap_or_else(|p| p.into_inner());
                    if t.len() == STDERR_TAIL {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
                let _ = closed.send(());
            })
            .map_err(|source| RunnerError::Io {
                what: "starting a reader thread for",
                path: argv.join(" "),
                source,
            })?;
        let mut p = Self {
            child,
            stdin,
            replies,
            stderr,
            stderr_closed,
            timeout,
            label: label.clone(),
            obs_dim: 0,
            action_dim: 0,
            state_dim: 0,
        };
        let d = p.request(&json!({"op": "describe"}), "describe")?;
        let dim = |key: &str| -> Result<usize, RunnerError> {
            d.get(key)
                .and_then(Value::as_u64)
                .filter(|n| *n > 0)
                .map(|n| n as usize)
                .ok_or_else(|| {
                    RunnerError::Config(format!(
                        "stdio plant `{}`: its describe reply needs `{key}`, a whole number > 0: {d}",
                        argv.join(" ")
                    ))
                })
        };
        let (obs_dim, action_dim, state_dim) = (dim("obs_dim")?, dim("action_dim")?, dim("state_dim")?);
        let state_names: Vec<String> = match d.get("state_names") {
            None | Some(Value::Null) => Vec::new(),
            Some(Value::Array(a)) if a.len() == state_dim && a.iter().all(Value::is_string) => a
                .iter()
                .filter_map(|n| n.as_str().map(str::to_string))
                .collect(),
            Some(other) => {
                return Err(RunnerError::Config(format!(
                    "stdio plant `{}`: `state_names` must be {state_dim} strings, got {other}",
                    argv.join(" ")
                )))
            }
        };
        let deterministic = d.get("deterministic").and_then(Value::as_bool).unwrap_or(false);
        (p.obs_dim, p.action_dim, p.state_dim) = (obs_dim, action_dim, state_dim);
        let shape = PlantShape {
            label,
            kind: "stdio".into(),
            obs_dim,
            action_dim,
            state_dim,
            state_names,
            deterministic,
        };
        Ok((p, shape))
    }

    /// The plant lost: the process is gone or silent.
    fn lost(&mut self, what: String) -> PlantError {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => {
                // Its last words may still be in the pipe; a grandchild
                // holding the pipe open must not make this wait forever.
                let _ = self.stderr_closed.recv_timeout(Duration::from_secs(1));
                format!("; the process exited ({s})")
            }
            _ => String::new(),
        };
        let tail = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        let tail = if tail.is_empty() {
            String::new()
        } else {
            format!(
                "; its last lines on standard error:\n  {}",
                tail.iter().cloned().collect::<Vec<_>>().join("\n  ")
            )
        };
        PlantError::Kind {
            plant: self.label.clone(),
            lost: true,
            source: format!("{what}{status}{tail}").into(),
        }
    }

    /// The episode refused: the reply is not what the exchange says.
    fn refused(&self, what: String) -> PlantError {
        PlantError::Kind {
            plant: self.label.clone(),
            lost: false,
            source: what.into(),
        }
    }

    /// Writes `msg` and waits for its reply.
    fn request(&mut self, msg: &Value, op: &str) -> Result<Value, PlantError> {
        let line = format!("{msg}\n");
        if let Err(e) = self
            .stdin
            .write_all(line.as_bytes())
            .and_then(|()| self.stdin.flush())
        {
            return Err(self.lost(format!("{op}: writing the request: {e}")));
        }
        let reply = match self.replies.recv_timeout(self.timeout) {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => return Err(self.lost(format!("{op}: reading the reply: {e}"))),
            Err(RecvTimeoutError::Timeout) => {
                return Err(self.lost(format!(
                    "{op}: no reply within {} s (the plant's `timeout`)",
                    self.timeout.as_secs_f64()
                )))
            }
            Err(RecvTimeoutError::Disconnected) => {
                // The process closed its output: give it a moment to exit,
                // so the error has its status.
                let _ = self.child.wait();
                return Err(self.lost(format!("{op}: the process closed its standard output")));
            }
        };
        let v: Value = serde_json::from_str(&reply)
            .map_err(|e| self.refused(format!("{op}: the reply is not JSON ({e}): {reply:?}")))?;
        if !v.is_object() {
            return Err(self.refused(format!("{op}: the reply is not a JSON object: {reply}")));
        }
        if let Some(e) = v.get("error") {
            let e = e.as_str().map(str::to_string).unwrap_or_else(|| e.to_string());
            return Err(self.refused(format!("{op}: the plant answered with an error: {e}")));
        }
        Ok(v)
    }

    /// `key` of `reply`: `len` finite numbers.
    fn vector(&self, reply: &Value, key: &str, len: usize, op: &str) -> Result<Vec<f64>, PlantError> {
        let v = reply
            .get(key)
            .and_then(Value::as_array)
            .ok_or_else(|| self.refused(format!("{op}: the reply has no array `{key}`: {reply}")))?;
        let x: Vec<f64> = v.iter().filter_map(Value::as_f64).collect();
        if x.len() != v.len() || x.len() != len || x.iter().any(|e| !e.is_finite()) {
            return Err(self.refused(format!(
                "{op}: `{key}` must be {len} finite numbers, got {}",
                Value::Array(v.clone())
            )));
        }
        Ok(x)
    }
}

impl Plant for StdioPlant {
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>, PlantError> {
        let r = self.request(&json!({"op": "reset", "seed": seed}), "reset")?;
        self.vector(&r, "state", self.state_dim, "reset")
    }

    fn step(&mut self, action: &[f64]) -> Result<Observed, PlantError> {
        if action.len() != self.action_dim {
            return Err(self.refused(format!(
                "step: {} action values for a plant of {}",
                action.len(),
                self.action_dim
            )));
        }
        let r = self.request(&json!({"op": "step", "action": action}), "step")?;
        let state = self.vector(&r, "state", self.state_dim, "step")?;
        let obs = match r.get("obs") {
            None | Some(Value::Null) if self.obs_dim == self.state_dim => state.clone(),
            _ => self.vector(&r, "obs", self.obs_dim, "step")?,
        };
        let reward = match r.get("reward") {
            None | Some(Value::Null) => None,
            Some(v) => match v.as_f64().filter(|x| x.is_finite()) {
                Some(x) => Some(x),
                None => return Err(self.refused(format!("step: `reward` must be a finite number, got {v}"))),
            },
        };
        let terminated = match r.get("terminated") {
            None | Some(Value::Null) => false,
            Some(Value::Bool(b)) => *b,
            Some(v) => return Err(self.refused(format!("step: `terminated` must be true or false, got {v}"))),
        };
        Ok(Observed {
            obs,
            state,
            reward,
            terminated,
        })
    }
}

impl Drop for StdioPlant {
    fn drop(&mut self) {
        // The process is the run's: it ends with its worker.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
