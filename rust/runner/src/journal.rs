//! The run journal `journal.jsonl`: one JSON object per line, appended and
//! fsynced per episode. It is the single source of truth of a run: the
//! results files and plots are derived from it, and `hetbo resume` rebuilds
//! the tuners by replaying it.

use crate::error::{io_err, Result, RunnerError};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Journal format version.
/// 2: episode seeds no longer depend on the method (common random
/// numbers), proposals carry their source, re-evaluation episodes.
pub const JOURNAL_VERSION: u32 = 2;

/// One dimension of the search space, as recorded in the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DimSpec {
    /// Name (`lambda`, `sigma`, …).
    pub name: String,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Log scale.
    pub log: bool,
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
        /// The run.
        spec: RunSpec,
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
    },
    /// The run completed.
    Done {
        /// Unix time.
        unix_time: f64,
    },
}

/// An open journal, appending.
pub struct Journal {
    file: File,
    path: PathBuf,
}

impl Journal {
    /// Creates a new journal with its header; fails if one exists.
    pub fn create(path: &Path, spec: &RunSpec) -> Result<Self> {
        let file = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(path)
            .map_err(io_err("cannot create journal", path))?;
        let mut j = Self {
            file,
            path: path.to_path_buf(),
        };
        j.append(&Entry::Header {
            version: JOURNAL_VERSION,
            spec: spec.clone(),
        })?;
        Ok(j)
    }

    /// Opens an existing journal for appending, first cutting a torn last
    /// line (a write the kill interrupted) so that appends start on a fresh line.
    pub fn open_append(path: &Path, valid_len: u64) -> Result<Self> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io_err("cannot open journal", path))?;
        file.set_len(valid_len)
            .map_err(io_err("cannot truncate torn line of journal", path))?;
        let mut file = file;
        file.seek(SeekFrom::End(0))
            .map_err(io_err("cannot seek journal", path))?;
        file.sync_all()
            .map_err(io_err("cannot sync journal", path))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Appends one entry and fsyncs it.
    ///
    /// Refused once hetbo's stdout or stderr was found closed
    /// ([`crate::output::closed_output`]): that is how a run whose reader
    /// went away stops, between two whole lines, resumable.
    pub fn append(&mut self, e: &Entry) -> Result<()> {
        if let Some(stream) = crate::output::closed_output() {
            return Err(RunnerError::OutputClosed {
                stream: stream.name(),
                journal: self.path.display().to_string(),
            });
        }
        let mut line = serde_json::to_string(e).map_err(|source| RunnerError::Json {
            what: "cannot encode journal entry".into(),
            source,
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(io_err("cannot append to journal", &self.path))?;
        self.file
            .sync_data()
            .map_err(io_err("cannot sync journal", &self.path))?;
        Ok(())
    }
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
    /// Why a traced cost was switched to the per-state path, in journal order.
    pub cost_switches: Vec<String>,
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
    let mut cost_switches = Vec::new();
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
        let bad = |reason: String| RunnerError::Journal {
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
                spec = Some(s);
            }
            _ if spec.is_none() => return Err(bad("the first line must be the header".into())),
            Entry::Episode(rec) => episodes.push(rec),
            l @ Entry::WorkerLost { .. } => lost.push(l),
            f @ Entry::FitFailed { .. } => fit_failures.push(f),
            Entry::CostSwitched { reason } => cost_switches.push(reason),
            Entry::Session { .. } => {}
            Entry::Done { .. } => done = true,
        }
        valid_len += n as u64;
    }
    let spec = spec.ok_or_else(|| RunnerError::Journal {
        path: path.display().to_string(),
        line: 1,
        reason: "no header (empty or torn journal)".into(),
    })?;
    Ok(JournalData {
        spec,
        episodes,
        lost,
        fit_failures,
        cost_switches,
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

    pub(crate) fn spec() -> RunSpec {
        RunSpec {
            experiment: "e.lua".into(),
            experiment_hash: "0".into(),
            name: "e".into(),
            task: String::new(),
            model: String::new(),
            methods: vec!["random".into()],
            seeds: 1,
            first_seed: 0,
            iterations: 2,
            episodes: 2,
            steps: 10,
            batch: 1,
            seed: 1,
            dims: vec![DimSpec {
                name: "lambda".into(),
                lo: 0.1,
                hi: 1.0,
                log: false,
            }],
            start: None,
            plant: "pendulum".into(),
            kind: RunKind::Run,
            noise_degree: 4,
            grid_points: None,
            reevaluate: 0,
            checkpoints: Vec::new(),
        }
    }

    fn rec(rep: usize) -> EpisodeRecord {
        EpisodeRecord {
            method: "random".into(),
            seed: 0,
            iter: 0,
            point: 0,
            rep,
            x: vec![0.5],
            episode_seed: 7,
            ret: -1.25,
            steps: 10,
            wall_s: 0.1,
            plant: "pendulum/a".into(),
            worker: 0,
            source: "design".into(),
            reeval: None,
            replay_of: None,
        }
    }

    #[test]
    fn torn_last_line_is_dropped_and_truncated() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        let mut j = Journal::create(&p, &spec()).unwrap();
        j.append(&Entry::Episode(rec(0))).unwrap();
        drop(j);
        // Simulate a kill in the middle of the second append.
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(br#"{"kind":"episode","method":"ran"#).unwrap();
        drop(f);
        let data = read(&p).unwrap();
        assert!(data.torn);
        assert_eq!(data.torn_bytes, 31);
        assert_eq!(data.episodes, vec![rec(0)]);
        let mut j = Journal::open_append(&p, data.valid_len).unwrap();
        j.append(&Entry::Episode(rec(1))).unwrap();
        let data = read(&p).unwrap();
        assert!(!data.torn);
        assert_eq!(data.episodes, vec![rec(0), rec(1)]);
        assert_eq!(data.spec, spec());
    }

    #[test]
    fn malformed_middle_line_names_the_line() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        drop(Journal::create(&p, &spec()).unwrap());
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{not json}\n").unwrap();
        let err = read(&p).unwrap_err().to_string();
        assert!(err.contains("line 2"), "{err}");
    }

    #[test]
    fn create_refuses_to_overwrite() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("journal.jsonl");
        drop(Journal::create(&p, &spec()).unwrap());
        assert!(Journal::create(&p, &spec()).is_err());
    }
}
