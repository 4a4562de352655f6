//! `hetbo evaluate`: episodes of an experiment's controller on the
//! experiment's own plant, served to an outside driver (another optimiser,
//! a benchmark) as JSON lines, with the same worker and the same episode
//! seeds as `hetbo run`.
//!
//! Requests, one JSON object per line; one reply line per request:
//!
//! * `{"x": [λ, σ], "seed_index": s, "iter": i, "episodes": n}` runs n
//!   episodes with seeds [`episode_seed`]`(exp_seed, s, i, 0, rep)` —
//!   the episodes `hetbo run` gives seed `s`, iteration `i`;
//! * `{"x": [λ, σ], "seed_index": s, "reeval": c, "episodes": n}` runs n
//!   episodes with seeds [`reeval_seed`]`(exp_seed, s, rep)`, the fresh
//!   episodes that re-evaluate seed `s`'s recommendation at checkpoint `c`
//!   (the same episodes at every checkpoint);
//! * `{"describe": true}` returns the experiment: name, seed, dimensions
//!   (name, lo, hi, log, integer), start, iterations, episodes, steps, the
//!   objective (`mean`, `quantile(0.1)`, …) and `failure_below`.
//!
//! Episode replies are `{"returns": [g_0, …], "steps": [n_0, …]}`; anything
//! wrong gives `{"error": "…"}` and the server keeps serving.

use crate::app::{self, ScriptHost};
use crate::engine::{EpisodeFailure, EpisodeOutcome, EpisodeWorker, WorkerFactory};
pub use crate::error::RequestError;
use crate::error::{Result, RunnerError};
use crate::seeds::{episode_seed, reeval_seed};
use crate::task::{HostLoader, TaskHost};
use crate::worker::{MppiWorkers, Plants};
use hetbo_script::spec::{ExperimentSpec, Scale};
use serde::Deserialize;
use serde_json::{json, Value};
use std::io::{BufRead, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

/// Options of `hetbo evaluate`.
#[derive(Debug, Clone, Default)]
pub struct EvaluateOptions {
    /// The experiment script.
    pub experiment: PathBuf,
    /// `pubsub.toml` to use instead of the default.
    pub pubsub: Option<PathBuf>,
    /// Runtime listen endpoints override (external simulators).
    pub listen: Vec<String>,
}

/// Which episodes a request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Episodes {
    /// The run's episodes of iteration `iter` (batch point 0).
    Iter(usize),
    /// The re-evaluation episodes of checkpoint `c`.
    Reeval(usize),
}

/// One parsed episode request.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The point, in the search space's order and units.
    pub x: Vec<f64>,
    /// Seed index s.
    pub seed_index: usize,
    /// Which episodes.
    pub which: Episodes,
    /// How many (n ≥ 1).
    pub episodes: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Wire {
    x: Vec<f64>,
    seed_index: usize,
    #[serde(default)]
    iter: Option<usize>,
    #[serde(default)]
    reeval: Option<usize>,
    episodes: usize,
}

/// What a request line is.
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    /// Run episodes.
    Run(Request),
    /// Describe the experiment.
    Describe,
}

/// Parses one request line (without checking x against the space).
pub fn parse_line(line: &str) -> std::result::Result<Line, RequestError> {
    let v: Value = serde_json::from_str(line).map_err(RequestError::Json)?;
    let Value::Object(map) = &v else {
        return Err(RequestError::Invalid("request must be a JSON object"));
    };
    if let Some(d) = map.get("describe") {
        if map.len() != 1 || d != &Value::Bool(true) {
            return Err(RequestError::Invalid(
                "a describe request is exactly {\"describe\": true}",
            ));
        }
        return Ok(Line::Describe);
    }
    let w: Wire = serde_json::from_value(v).map_err(RequestError::Fields)?;
    let which =
        match (w.iter, w.reeval) {
            (Some(i), None) => Episodes::Iter(i),
            (None, Some(c)) => Episodes::Reeval(c),
            (Some(_), Some(_)) => {
                return Err(RequestError::Invalid(
                    "bad request: give either `iter` or `reeval`, not both",
                ))
            }
            (None, None) => return Err(RequestError::Invalid(
                "bad request: missing `iter` (run episodes) or `reeval` (re-evaluation episodes)",
            )),
        };
    if w.episodes == 0 {
        return Err(RequestError::Invalid("bad request: `episodes` must be ≥ 1"));
    }
    Ok(Line::Run(Request {
        x: w.x,
        seed_index: w.seed_index,
        which,
        episodes: w.episodes,
    }))
}

/// Checks that `x` is a point of the experiment's search space.
pub fn check_point(spec: &ExperimentSpec, x: &[f64]) -> std::result::Result<(), RequestError> {
    let dims = &spec.search_space.dims;
    if x.len() != dims.len() {
        let names: Vec<&str> = dims.iter().map(|d| d.name.as_str()).collect();
        return Err(RequestError::Length {
            got: x.len(),
            want: dims.len(),
            names: names.join(", "),
        });
    }
    for (d, &v) in dims.iter().zip(x) {
        if !v.is_finite() || v < d.lo || v > d.hi {
            return Err(RequestError::Outside {
                name: d.name.clone(),
                value: v,
                lo: d.lo,
                hi: d.hi,
            });
        }
    }
    Ok(())
}

/// The episode seeds of a request.
pub fn seeds_of(exp_seed: u64, r: &Request) -> Vec<u64> {
    (0..r.episodes)
        .map(|rep| match r.which {
            Episodes::Iter(i) => episode_seed(exp_seed, r.seed_index, i, 0, rep),
            Episodes::Reeval(_) => reeval_seed(exp_seed, r.seed_index, rep),
        })
        .collect()
}

/// One MPPI worker on the experiment's plant (worker 0 of `hetbo run`).
pub struct Evaluator {
    // Dropped before the plants it talks to.
    worker: Box<dyn EpisodeWorker>,
    plants: Plants,
    spec: ExperimentSpec,
}

impl Evaluator {
    /// Loads the experiment, opens its plant and builds the worker.
    pub fn open(o: &EvaluateOptions) -> Result<Self> {
        let exp = app::load(&o.experiment)?;
        let ro = app::RunOptions {
            experiment: o.experiment.clone(),
            pubsub: o.pubsub.clone(),
            listen: o.listen.clone(),
            workers: Some(1),
            ..Default::default()
        };
        let plants = Plants::open(&exp.spec, app::link_config(&ro)?, Some(1))?;
        let path = o.experiment.clone();
        let loader: &HostLoader =
            &move || app::load(&path).map(|e| Box::new(ScriptHost(e)) as Box<dyn TaskHost>);
        let worker = MppiWorkers {
            plants: &plants,
            loader,
            sim_seed: exp.spec.seed,
        }
        .make(0)
        .map_err(|source| RunnerError::WorkerStart {
            worker: 0,
            source: Box::new(source),
        })?;
        Ok(Self {
            worker,
            plants,
            spec: exp.spec,
        })
    }

    /// The experiment.
    pub fn spec(&self) -> &ExperimentSpec {
        &self.spec
    }

    /// The plant instance the worker drives.
    pub fn plant(&self) -> String {
        self.worker.plant()
    }

    /// The experiment as the describe request returns it.
    pub fn describe(&self) -> Value {
        let s = &self.spec;
        let dims: Vec<Value> = s
            .search_space
            .dims
            .iter()
            .map(|d| {
                json!({
                    "name": d.name,
                    "lo": d.lo,
                    "hi": d.hi,
                    "log": d.scale == Scale::Log,
                    "integer": d.integer,
                })
            })
            .collect();
        json!({
            "name": s.name,
            "seed": s.seed,
            "dims": dims,
            "start": s.start,
            "iterations": s.iterations,
            "episodes": s.episodes,
            "steps": s.steps,
            "plant": self.plants.label(),
            // What an outside tuner should maximise of each point's
            // episodes, and the failure bound they are counted against.
            "objective": s.risk.objective.label(),
            "failure_below": s.risk.safety.map(|f| f.min_return),
        })
    }

    /// Runs one episode per seed of MPPI(x); the first failure ends the
    /// request.
    pub fn episodes(&mut self, x: &[f64], seeds: &[u64]) -> Result<Vec<EpisodeOutcome>> {
        check_point(&self.spec, x)?;
        let mut out = Vec::with_capacity(seeds.len());
        for (rep, &seed) in seeds.iter().enumerate() {
            let r = catch_unwind(AssertUnwindSafe(|| self.worker.episode(x, seed))).unwrap_or_else(
                |p| {
                    let msg = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_else(|| "panic".into());
                    Err(EpisodeFailure::Panicked(format!("the worker panicked: {msg}")).into())
                },
            );
            match r {
                Ok(o) => out.push(o),
                Err(source) => {
                    return Err(RunnerError::Episode {
                        job: format!("{rep} (seed {seed}) at x = {x:?}"),
                        source,
                    })
                }
            }
        }
        Ok(out)
    }

    /// Answers one request line.
    pub fn handle(&mut self, line: &str) -> Value {
        let req = match parse_line(line) {
            Ok(Line::Describe) => return self.describe(),
            Ok(Line::Run(r)) => r,
            Err(e) => return json!({ "error": e.to_string() }),
        };
        let seeds = seeds_of(self.spec.seed, &req);
        match self.episodes(&req.x, &seeds) {
            Ok(o) => json!({
                "returns": o.iter().map(|e| e.ret).collect::<Vec<_>>(),
                "steps": o.iter().map(|e| e.steps).collect::<Vec<_>>(),
            }),
            Err(e) => json!({ "error": e.to_string() }),
        }
    }

    /// Serves request lines from `input` until its end, one reply line per
    /// non-blank request, flushed. Only I/O errors end it early.
    pub fn serve<R: BufRead, W: Write>(&mut self, input: R, mut output: W) -> Result<()> {
        let stdio = |what: &'static str| {
            move |source| RunnerError::Io {
                what,
                path: "-".into(),
                source,
            }
        };
        for line in input.lines() {
            let line = line.map_err(stdio("cannot read a request"))?;
            if line.trim().is_empty() {
                continue;
            }
            let reply = self.handle(&line);
            writeln!(output, "{reply}").map_err(stdio("cannot write a reply"))?;
            output.flush().map_err(stdio("cannot write a reply"))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_run_and_reeval_requests() {
        let l = parse_line(r#"{"x": [0.5, 1.0], "seed_index": 2, "iter": 3, "episodes": 4}"#);
        assert_eq!(
            l.ok(),
            Some(Line::Run(Request {
                x: vec![0.5, 1.0],
                seed_index: 2,
                which: Episodes::Iter(3),
                episodes: 4
            }))
        );
        let l = parse_line(r#"{"x": [0.5], "seed_index": 0, "reeval": 10, "episodes": 30}"#);
        assert!(matches!(
            l,
            Ok(Line::Run(Request {
                which: Episodes::Reeval(10),
                ..
            }))
        ));
        assert_eq!(
            parse_line(r#"{"describe": true}"#).ok(),
            Some(Line::Describe)
        );
    }

    #[test]
    fn bad_requests_say_what_is_wrong() {
        let err = |s: &str| parse_line(s).unwrap_err().to_string();
        assert!(err("not json").contains("not valid JSON"));
        assert!(err("[1, 2]").contains("JSON object"));
        assert!(err(r#"{"x": [1], "seed_index": 0, "episodes": 1}"#).contains("missing `iter`"));
        assert!(
            err(r#"{"x": [1], "seed_index": 0, "iter": 0, "reeval": 5, "episodes": 1}"#)
                .contains("not both")
        );
        assert!(err(r#"{"x": [1], "seed_index": 0, "iter": 0, "episodes": 0}"#).contains("≥ 1"));
        assert!(err(r#"{"x": [1], "iter": 0, "episodes": 1}"#).contains("seed_index"));
        assert!(
            err(r#"{"x": [1], "seed_index": 0, "iter": 0, "episodes": 1, "rep": 2}"#)
                .contains("rep")
        );
        assert!(
            err(r#"{"x": [1], "seed_index": -1, "iter": 0, "episodes": 1}"#)
                .contains("bad request")
        );
        assert!(err(r#"{"describe": 1}"#).contains("describe"));
    }

    #[test]
    fn points_outside_the_space_are_refused() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scripts/experiments/pendulum.lua");
        let spec = app::load(&path).unwrap().spec;
        assert!(check_point(&spec, &[0.5, 1.0]).is_ok());
        assert!(check_point(&spec, &[1.2, 3.0]).is_ok());
        let e = check_point(&spec, &[0.5]).unwrap_err().to_string();
        assert!(
            e.contains("1 value(s)") && e.contains("lambda, sigma"),
            "{e}"
        );
        let e = check_point(&spec, &[0.5, 3.5]).unwrap_err().to_string();
        assert!(e.contains("sigma = 3.5 is outside"), "{e}");
        assert!(check_point(&spec, &[f64::NAN, 1.0]).is_err());
        assert!(check_point(&spec, &[0.0, 1.0]).is_err(), "lo is 1e-10");
    }

    #[test]
    fn seeds_are_the_runs_and_the_reevaluations() {
        let r = Request {
            x: vec![0.1],
            seed_index: 3,
            which: Episodes::Iter(7),
            episodes: 2,
        };
        assert_eq!(
            seeds_of(5, &r),
            vec![episode_seed(5, 3, 7, 0, 0), episode_seed(5, 3, 7, 0, 1)]
        );
        let r = Request {
            which: Episodes::Reeval(10),
            ..r
        };
        assert_eq!(
            seeds_of(5, &r),
            vec![reeval_seed(5, 3, 0), reeval_seed(5, 3, 1)]
        );
    }
}
