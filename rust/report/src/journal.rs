//! The run journal `journal.jsonl`: one JSON object per line, appended and
//! fsynced per episode. It is the single source of truth of a run: the
//! results files and plots are derived from it, and `hetbo resume` rebuilds
//! the tuners by replaying it.
//!
//! This module is the format (every line is an [`Entry`]) and its reader
//! ([`read`]); hetbo-runner's `Journal` appends the lines.

use crate::error::{io_err, ReportError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

/// Journal format version.
/// 2: episode seeds no longer depend on the method (common random
/// numbers), proposals carry their source, re-evaluation episodes.
pub const JOURNAL_VERSION: u32 = 2;

/// One dimension of the search space: hetbo-opt's [`DimSpec`], the type
/// the script, the tuners and the journal share. The header writes it as
/// `{name, lo, hi, log}` (plus `integer: true` where it is), the format
/// journals have always had, so older journals still read and resume.
pub use hetbo_opt::DimSpec;

/// The header's form of the search space ([`DimSpec`] as `{name, lo, hi,
/// log, integer?}`).
mod dims_format {
    use hetbo_opt::{DimSpec, Scale};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Dim {
        name: String,
        lo: f64,
        hi: f64,
        log: bool,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        integer: bool,
    }

    pub fn serialize<S: Serializer>(dims: &[DimSpec], s: S) -> Result<S::Ok, S::Error> {
        let v: Vec<Dim> = dims
            .iter()
            .map(|d| Dim {
                name: d.name.clone(),
                lo: d.lo,
                hi: d.hi,
                log: d.is_log(),
                integer: d.integer,
            })
            .collect();
        v.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<DimSpec>, D::Error> {
        let v = Vec::<Dim>::deserialize(d)?;
        Ok(v.into_iter()
            .map(|d| DimSpec {
                name: d.name,
                lo: d.lo,
                hi: d.hi,
                scale: if d.log { Scale::Log } else { Scale::Linear },
                integer: d.integer,
            })
            .collect())
    }
}

/// Everything that determines a run's results; written as the journal's
/// first line and checked on resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Path of the experiment script as given.
    pub experiment: String,
    /// FNV-1a 64 of the experiment file's bytes, hex.
    pub experiment_hash: String,
    /// Experiment name.
    pub name: String,
    /// The task's name (`task{ name = … }`); empty in journals written
    /// before it was recorded.
    #[serde(default)]
    pub task: String,
    /// Whether the task has a `score(s, a, t)`: the return adds it up, not
    /// the reward. Absent (false) in journals written before it existed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub task_score: bool,
    /// MPPI's rollout model: a built-in model's name, `plant` or
    /// `zenoh:<name>`; empty in journals written before it was recorded.
    #[serde(default)]
    pub model: String,
    /// Methods in order.
    pub methods: Vec<String>,
    /// Seeds per method.
    pub seeds: usize,
    /// Index of the first seed (`--first-seed`): the run's seeds are
    /// `first_seed .. first_seed + seeds`, each the same as in a run of
    /// seeds from 0, so runs of disjoint seed ranges add up to one.
    #[serde(default)]
    pub first_seed: usize,
    /// n_BO: iterations per (method, seed), the start point included.
    pub iterations: usize,
    /// n_r: episodes per evaluated point.
    pub episodes: usize,
    /// n_e: steps per episode.
    pub steps: usize,
    /// Points proposed per iteration (`--batch q`).
    pub batch: usize,
    /// The experiment's seed.
    pub seed: u64,
    /// The search space.
    #[serde(with = "dims_format")]
    pub dims: Vec<DimSpec>,
    /// The start point every method evaluates first, if any.
    pub start: Option<Vec<f64>>,
    /// Plant name.
    pub plant: String,
    /// Kind of run.
    pub kind: RunKind,
    /// Polynomial degree of the noise features of the figures' hetero GP.
    #[serde(default = "default_degree")]
    pub noise_degree: usize,
    /// Grid points per dimension (`hetbo grid --points`).
    #[serde(default)]
    pub grid_points: Option<usize>,
    /// Fresh episodes each recommendation is re-evaluated on at every
    /// checkpoint (`--reevaluate N`; 0: none).
    #[serde(default)]
    pub reevaluate: usize,
    /// Iterations (completed, 1-based) after which the recommendation is
    /// re-evaluated.
    #[serde(default)]
    pub checkpoints: Vec<usize>,
    /// The experiment's objective and safety bound; absent (the mean, no
    /// safety) in journals of runs without one.
    #[serde(default, skip_serializing_if = "hetbo_opt::Risk::is_neutral")]
    pub risk: hetbo_opt::Risk,
    /// How each method takes `risk` (modelled, told the empirical
    /// statistic, safety not applied); empty without a risk setting.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub risk_handling: BTreeMap<String, hetbo_opt::RiskHandling>,
    /// Each method's tuner as the run resolved it: the experiment's table
    /// or `--method` preset with every default filled in, as hetbo-opt's
    /// serde form. `hetbo resume` goes on with these, not with the resuming
    /// hetbo's defaults, which may have changed since; empty in journals
    /// written before it was recorded.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub tuners: BTreeMap<String, serde_json::Value>,
}

/// The checkpoints of a run of `iterations`: 5, 10, 20 and the last.
pub fn checkpoints_for(iterations: usize) -> Vec<usize> {
    let mut c: Vec<usize> = [5, 10, 20, iterations]
        .into_iter()
        .filter(|&k| k >= 1 && k <= iterations)
        .collect();
    c.sort_unstable();
    c.dedup();
    c
}

/// Points evaluated at iteration `iter`: the start point alone at
/// iteration 0 when there is one, else a batch.
pub fn points_at(spec: &RunSpec, iter: usize) -> usize {
    if iter == 0 && spec.start.is_some() {
        1
    } else {
        spec.batch
    }
}

/// Episodes in the whole run, re-evaluations included.
pub fn total_episodes(spec: &RunSpec) -> usize {
    let per_run: usize = (0..spec.iterations).map(|i| points_at(spec, i)).sum();
    let reeval = spec.checkpoints.len() * spec.reevaluate;
    spec.methods.len() * spec.seeds * (per_run * spec.episodes + reeval)
}

fn default_degree() -> usize {
    4
}

/// One finished episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Method name.
    pub method: String,
    /// Seed index (0-based).
    pub seed: usize,
    /// Iteration (0-based; 0 is the start point when there is one).
    pub iter: usize,
    /// Index of the point within the iteration's batch.
    pub point: usize,
    /// Repetition j (0-based) of n_r.
    pub rep: usize,
    /// Hyper-parameters x.
    pub x: Vec<f64>,
    /// The episode's seed.
    pub episode_seed: u64,
    /// Cumulative reward g_j.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Steps taken (n_e unless the task ended the episode).
    pub steps: usize,
    /// Wall time of the episode in seconds.
    pub wall_s: f64,
    /// Which plant instance ran it.
    pub plant: String,
    /// Worker index.
    pub worker: usize,
    /// Where x came from: `start`, `design`, `model` or `fallback` (the
    /// tuner's [`hetbo_opt::Source`]); for a re-evaluation, how the
    /// recommendation was chosen: `posterior-mean` or `best-observed`.
    #[serde(default)]
    pub source: String,
    /// For a re-evaluation episode: the checkpoint (iterations done) whose
    /// recommendation it evaluates; `iter` is then the checkpoint too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reeval: Option<usize>,
    /// A replay: the episode (its key, as progress names it) whose return
    /// this one copies, the same x and seed on a deterministic plant; its
    /// `plant` is then `replay` and its wall time 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay_of: Option<String>,
}

/// What a run does: `hetbo run` tunes, `hetbo grid` evaluates a grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunKind {
    /// Tuning with the experiment's methods (`hetbo run`).
    Run,
    /// Every point of a grid (`hetbo grid`).
    Grid,
}

/// How a session of a run started: the journal's `session.how`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// A new run, with a new journal.
    Run,
    /// `hetbo resume`: the journal's run, continued.
    Resume,
}

/// A line of the journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Entry {
    /// First line.
    Header {
        /// Format version.
        version: u32,
        /// The run (boxed: entries are kept in lists, and the header is
        /// by far the largest).
        spec: Box<RunSpec>,
    },
    /// A finished episode.
    Episode(EpisodeRecord),
    /// A worker died; its episode was rerun elsewhere.
    WorkerLost {
        /// Worker index.
        worker: usize,
        /// Plant instance.
        plant: String,
        /// Why.
        reason: String,
        /// The episode it was running, if any.
        episode: Option<String>,
    },
    /// A tuner's model could not be fitted; the ask was a fallback point.
    FitFailed {
        /// Method.
        method: String,
        /// Seed index.
        seed: usize,
        /// Iteration whose ask it was.
        iter: usize,
        /// The fit's error.
        reason: String,
    },
    /// With safety, the tuner's model predicted no candidate safe, so the
    /// ask (source `safe`) stayed near a point seen safe.
    NoSafePoint {
        /// Method.
        method: String,
        /// Seed index.
        seed: usize,
        /// Iteration whose ask it was.
        iter: usize,
        /// The asked point's predicted failure probability; absent where
        /// no model could be fitted yet.
        probability: Option<f64>,
    },
    /// A traced task cost gave another value than LuaJIT in a check and is
    /// evaluated per state from then on.
    CostSwitched {
        /// What the check found, naming the function and the state.
        reason: String,
    },
    /// A session (the first run or a resume) started.
    Session {
        /// How it started.
        how: Start,
        /// Workers in this session.
        workers: usize,
        /// Unix time.
        unix_time: f64,
        /// How this session evaluates the task cost; absent in journals
        /// written before it was recorded.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cost_path: Option<CostPathNote>,
        /// What a resume found about the tuners' configurations against
        /// the header's [`RunSpec::tuners`] (kept, or replaced with
        /// `--accept-tuner-change`); empty when nothing differed.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        tuner_notes: Vec<String>,
    },
    /// The run completed.
    Done {
        /// Unix time.
        unix_time: f64,
    },
}

/// How a session evaluates the task cost, as `hetbo check` and the run's
/// first progress line say it: traced (the Lua cost compiled into a
/// program evaluated in Rust) or per state in LuaJIT, and why. Kept per
/// session because a resume may run another hetbo whose tracer differs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CostPathNote {
    /// The cost was traced (else it is evaluated per state in LuaJIT).
    pub traced: bool,
    /// The sentence naming the task, the function and the reason.
    pub text: String,
}

/// A journal as read back.
#[derive(Debug, Clone)]
pub struct JournalData {
    /// The run.
    pub spec: RunSpec,
    /// Finished episodes, in journal order.
    pub episodes: Vec<EpisodeRecord>,
    /// Worker losses.
    pub lost: Vec<Entry>,
    /// Fit failures.
    pub fit_failures: Vec<Entry>,
    /// Asks the safety rule kept near a point seen safe.
    pub no_safe_points: Vec<Entry>,
    /// Why a traced cost was switched to the per-state path, in journal order.
    pub cost_switches: Vec<String>,
    /// The cost path of the latest session that recorded one.
    pub cost_path: Option<CostPathNote>,
    /// What each resume found about the tuners' configurations, in
    /// journal order ([`Entry::Session`]'s `tuner_notes`).
    pub tuner_notes: Vec<String>,
    /// Whether the run completed.
    pub done: bool,
    /// Byte length of the well-formed prefix (a torn last line excluded).
    pub valid_len: u64,
    /// Whether a torn last line was found.
    pub torn: bool,
    /// Bytes of the torn last line (after `valid_len`), 0 if none.
    pub torn_bytes: u64,
}

/// Reads a journal. A last line without its newline (killed mid-write) is
/// ignored; any other malformed line is an error naming it.
pub fn read(path: &Path) -> Result<JournalData> {
    let f = File::open(path).map_err(io_err("cannot open journal", path))?;
    let mut r = BufReader::new(f);
    let mut spec = None;
    let (mut episodes, mut lost, mut done) = (Vec::new(), Vec::new(), false);
    let mut fit_failures = Vec::new();
    let mut no_safe_points = Vec::new();
    let mut cost_switches = Vec::new();
    let mut cost_path = None;
    let mut tuner_notes = Vec::new();
    let (mut valid_len, mut torn, mut torn_bytes) = (0u64, false, 0u64);
    let mut buf = String::new();
    let mut line_no = 0;
    loop {
        buf.clear();
        let n = r
            .read_line(&mut buf)
            .map_err(io_err("cannot read journal", path))?;
        if n == 0 {
            break;
        }
        line_no += 1;
        if !buf.ends_with('\n') {
            torn = true;
            torn_bytes = n as u64;
            break;
        }
        let bad = |reason: String| ReportError::Journal {
            path: path.display().to_string(),
            line: line_no,
            reason,
        };
        let e: Entry = serde_json::from_str(buf.trim_end()).map_err(|e| bad(e.to_string()))?;
        match e {
            Entry::Header { version, spec: s } => {
                if line_no != 1 {
                    return Err(bad("a second header".into()));
                }
                if version != JOURNAL_VERSION {
                    return Err(bad(format!(
                        "journal version {version}, this hetbo reads {JOURNAL_VERSION}"
                    )));
                }
                spec = Some(*s);
            }
            _ if spec.is_none() => return Err(bad("the first line must be the header".into())),
            Entry::Episode(rec) => episodes.push(rec),
            l @ Entry::WorkerLost { .. } => lost.push(l),
            f @ Entry::FitFailed { .. } => fit_failures.push(f),
            n @ Entry::NoSafePoint { .. } => no_safe_points.push(n),
            Entry::CostSwitched { reason } => cost_switches.push(reason),
            Entry::Session {
                cost_path: c,
                tuner_notes: t,
                ..
            } => {
                cost_path = c.or(cost_path);
                tuner_notes.extend(t);
            }
            Entry::Done { .. } => done = true,
        }
        valid_len += n as u64;
    }
    let spec = spec.ok_or_else(|| ReportError::Journal {
        path: path.display().to_string(),
        line: 1,
        reason: "no header (empty or torn journal)".into(),
    })?;
    Ok(JournalData {
        spec,
        episodes,
        lost,
        fit_failures,
        no_safe_points,
        cost_switches,
        cost_path,
        tuner_notes,
        done,
        valid_len,
        torn,
        torn_bytes,
    })
}

/// Seconds since the Unix epoch.
pub fn unix_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Dims(#[serde(with = "dims_format")] Vec<DimSpec>);

    #[test]
    fn dims_keep_the_headers_format_and_read_older_headers() {
        let dims = Dims(vec![
            DimSpec::log("lambda", 1e-3, 10.0),
            DimSpec::linear("sigma", 0.1, 3.0),
            DimSpec::linear("horizon", 5.0, 40.0).integer(),
        ]);
        // The bytes a header has always had, `integer` only where it holds.
        assert_eq!(
            serde_json::to_value(&dims).unwrap(),
            json!([
                {"name": "lambda", "lo": 1e-3, "hi": 10.0, "log": true},
                {"name": "sigma", "lo": 0.1, "hi": 3.0, "log": false},
                {"name": "horizon", "lo": 5.0, "hi": 40.0, "log": false, "integer": true},
            ])
        );
        let back: Dims = serde_json::from_value(serde_json::to_value(&dims).unwrap()).unwrap();
        assert_eq!(back, dims);
        // A header written before dimensions knew `integer`.
        let old: Dims =
            serde_json::from_str(r#"[{"name":"lambda","lo":0.5,"hi":2.0,"log":false}]"#).unwrap();
        assert_eq!(old, Dims(vec![DimSpec::linear("lambda", 0.5, 2.0)]));
        let bad = serde_json::from_str::<Dims>(r#"[{"name":"l","lo":0,"hi":1,"scale":"log"}]"#);
        assert!(bad.is_err(), "{bad:?}");
    }
}
