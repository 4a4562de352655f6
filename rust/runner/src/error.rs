//! Errors of the runner.

/// Everything that can stop a tuning run.
#[derive(Debug, thiserror::Error)]
pub enum RunnerError {
    /// A file could not be read or written.
    #[error("{what} `{path}`: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file or directory.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The journal is malformed (other than a torn last line).
    #[error("journal `{path}` line {line}: {reason}")]
    Journal {
        /// Journal path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Replaying the journal gave another point than the one recorded: the
    /// experiment or the tuner changed since the run started.
    #[error("resume: {0}")]
    Replay(String),
    /// The experiment or its settings are invalid.
    #[error("{0}")]
    Config(String),
    /// A worker could not be started (Lua error, unreachable plant, …).
    #[error("worker {worker} could not start: {reason}")]
    WorkerStart {
        /// Worker index.
        worker: usize,
        /// Why.
        reason: String,
    },
    /// An episode failed in a way rerunning elsewhere cannot fix (a Lua
    /// error in the cost, a bad action dimension, …).
    #[error("episode {job} failed: {reason}")]
    Episode {
        /// Which episode.
        job: String,
        /// Why.
        reason: String,
    },
    /// Every worker died.
    #[error("all {workers} workers were lost; last: {last}")]
    AllWorkersLost {
        /// How many there were.
        workers: usize,
        /// The last reason.
        last: String,
    },
    /// The tuner failed.
    #[error("tuner {method} (seed {seed}): {reason}")]
    Tuner {
        /// Method name.
        method: String,
        /// Seed index.
        seed: usize,
        /// Why.
        reason: String,
    },
    /// hetbo's stdout or stderr was closed (its reader went away, as with
    /// `hetbo run --json | head -1`): the run stopped before its next
    /// journal line, so the journal holds every episode that finished.
    #[error("{stream} was closed (broken pipe), so the run stopped: `{journal}` keeps every finished episode — continue it with `hetbo resume {}`", run_dir(journal))]
    OutputClosed {
        /// `stdout` or `stderr`.
        stream: &'static str,
        /// The run's journal.
        journal: String,
    },
    /// Drawing a plot failed.
    #[error("plot `{path}`: {reason}")]
    Plot {
        /// Output file.
        path: String,
        /// Why.
        reason: String,
    },
}

fn run_dir(journal: &str) -> String {
    std::path::Path::new(journal)
        .parent()
        .map(|d| d.display().to_string())
        .filter(|d| !d.is_empty())
        .unwrap_or_else(|| ".".into())
}

/// Result alias of this crate.
pub type Result<T, E = RunnerError> = std::result::Result<T, E>;

pub(crate) fn io_err<'a>(
    what: &'static str,
    path: &'a std::path::Path,
) -> impl FnOnce(std::io::Error) -> RunnerError + 'a {
    move |source| RunnerError::Io {
        what,
        path: path.display().to_string(),
        source,
    }
}
