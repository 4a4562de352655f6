//! Errors of the runner: [`RunnerError`] for what stops a run, with the
//! library error that caused it as its source, and [`PlantError`] for what
//! stops an episode, which says whether another worker could rerun it.

use hetbo_link::LinkError;
use hetbo_mppi::{MppiError, SimOptionError, SimStepError};
use hetbo_opt::OptError;
use hetbo_robot::StreamError;
use hetbo_script::spec::Origin;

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
    /// Replaying the journal gave another point than the one recorded: the
    /// experiment or the tuner changed since the run started.
    #[error("resume: {0}")]
    Replay(String),
    /// The experiment or its settings are invalid.
    #[error("{0}")]
    Config(String),
    /// JSON could not be encoded, or a file's JSON could not be read.
    #[error("{what}: {source}")]
    Json {
        /// What was being encoded or read, and where.
        what: String,
        /// serde_json's error.
        #[source]
        source: serde_json::Error,
    },
    /// The experiment script did not load, or one of its functions failed.
    #[error(transparent)]
    Script(#[from] hetbo_script::ScriptError),
    /// The Zenoh link (configuration, session, discovery, a simulator).
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The Zenoh link, while doing what `what` says.
    #[error("{what}: {source}")]
    LinkAt {
        /// What was being done, and for which plant.
        what: String,
        /// The underlying error.
        #[source]
        source: LinkError,
    },
    /// A built-in plant's option (its process noise) cannot be used.
    #[error("{what}: {source}")]
    SimOption {
        /// Which plant.
        what: String,
        /// What is wrong.
        #[source]
        source: SimOptionError,
    },
    /// The robot's configuration, session or stream.
    #[error("{what}: {source}")]
    Robot {
        /// Which robot, and what was being done.
        what: String,
        /// The underlying error.
        #[source]
        source: StreamError,
    },
    /// A `hetbo evaluate` request was refused.
    #[error(transparent)]
    Request(#[from] RequestError),
    /// A built-in model or MPPI refused its parameters.
    #[error(transparent)]
    Mppi(#[from] MppiError),
    /// A worker could not be started (Lua error, unreachable plant, …).
    #[error("worker {worker} could not start: {source}")]
    WorkerStart {
        /// Worker index.
        worker: usize,
        /// Why.
        #[source]
        source: Box<RunnerError>,
    },
    /// A worker panicked while starting (a bug in hetbo).
    #[error("worker panicked while starting")]
    WorkerPanicked,
    /// An episode failed in a way rerunning elsewhere cannot fix (a Lua
    /// error in the cost, a bad action dimension, …).
    #[error("episode {job} failed: {source}")]
    Episode {
        /// Which episode.
        job: String,
        /// Why, with the error behind it.
        #[source]
        source: EpisodeError,
    },
    /// Every worker died.
    #[error("all {workers} workers were lost; last: {last}")]
    AllWorkersLost {
        /// How many there were.
        workers: usize,
        /// The last reason.
        last: String,
    },
    /// A method's tuner failed to be built, to ask or to be told.
    #[error("tuner {method} (seed {seed}): {source}")]
    Tuner {
        /// Method name.
        method: String,
        /// Seed index.
        seed: usize,
        /// Why (boxed: it can carry a whole hetbo-opt error).
        #[source]
        source: Box<TunerError>,
    },
    /// A tuner of the experiment cannot be built (checked before a run).
    #[error(transparent)]
    TunerBuild(Box<TunerBuildError>),
    /// hetbo-opt refused a search space or a grid.
    #[error(transparent)]
    Opt(#[from] OptError),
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
    /// A run stopped before its end, after its journal was written: the
    /// cause, and the command that continues it.
    #[error("{source}\nthe run stopped before its end; its journal keeps every finished episode — continue it with `hetbo resume {dir}`")]
    Stopped {
        /// The run directory.
        dir: String,
        /// Why it stopped.
        #[source]
        source: Box<RunnerError>,
    },
    /// Reading the journal, or writing the results and figures derived
    /// from it.
    #[error(transparent)]
    Report(#[from] hetbo_report::ReportError),
    /// A plant failed while it was being started (before any episode).
    #[error(transparent)]
    Plant(#[from] PlantError),
}

/// Why a plant could not reset or step.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// A simulator over Zenoh failed or stopped answering.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The in-process built-in plant refused the step.
    #[error("plant {plant}: {source}")]
    Local {
        /// The plant instance.
        plant: String,
        /// Why.
        #[source]
        source: SimStepError,
    },
    /// The robot's stream (it has been stopped with a zero command).
    #[error(transparent)]
    Robot(#[from] StreamError),
    /// A plant that stopped the run: what it reported then (a robot
    /// is not driven again after an error).
    #[error("{0}")]
    Stopped(String),
    /// A plant of a registered kind (`plant("KIND", …)`) failed.
    #[error("plant {plant}: {source}")]
    Kind {
        /// The plant instance.
        plant: String,
        /// The plant died (its process exited, it stopped answering), so
        /// the episode can be rerun on another worker; otherwise the
        /// episode itself was refused.
        lost: bool,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl PlantError {
    /// Whether the plant or its link died, so that the episode can be rerun
    /// on another worker, rather than the episode itself being wrong.
    pub fn is_lost(&self) -> bool {
        matches!(
            self,
            Self::Link(
                LinkError::NoAnswer { .. } | LinkError::Zenoh { .. } | LinkError::NotFound { .. }
            ) | Self::Kind { lost: true, .. }
        )
    }
}

impl From<PlantError> for EpisodeError {
    fn from(e: PlantError) -> Self {
        if e.is_lost() {
            Self::lost(e)
        } else {
            Self::fatal(e)
        }
    }
}

/// The error behind an [`EpisodeError`], shared: an episode's error goes
/// from its worker's thread to the engine, into the journal and the
/// progress line, so it is cloned, and most library errors are not `Clone`.
pub type EpisodeCause = std::sync::Arc<dyn std::error::Error + Send + Sync>;

/// Why an episode did not finish. Its message is its cause's, and
/// [`std::error::Error::source`] is the cause's source, so the chain from
/// the plant, MPPI or the script is kept whole.
#[derive(Debug, Clone, thiserror::Error)]
pub enum EpisodeError {
    /// The plant or its link died: rerun the episode on another worker.
    #[error(transparent)]
    Lost(EpisodeCause),
    /// An error rerunning cannot fix (script error, bad dimensions): stop.
    #[error(transparent)]
    Fatal(EpisodeCause),
}

impl EpisodeError {
    /// Lost: the plant or its link died, because of `e`.
    pub fn lost(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Lost(std::sync::Arc::new(e))
    }

    /// Fatal: rerunning cannot fix `e`.
    pub fn fatal(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Fatal(std::sync::Arc::new(e))
    }
}

/// What ends an episode that no library error says.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeFailure {
    /// The controller or the worker panicked (a bug in hetbo).
    #[error("{0}")]
    Panicked(String),
    /// MPPI refused the parameters of a search-space point.
    #[error("MPPI at x = {x:?}: {source}")]
    MppiAt {
        /// The point.
        x: Vec<f64>,
        /// What MPPI refused.
        #[source]
        source: MppiError,
    },
    /// The task's reward at a step is not a finite number.
    #[error("reward {reward} at step {step} is not a finite number{state}")]
    Reward {
        /// The reward.
        reward: f64,
        /// The step index.
        step: usize,
        /// ` (state …)`, where the plant's state says why, or empty.
        state: String,
    },
    /// The robot's stream failed earlier and the robot was stopped; every
    /// later episode on it fails with the same reason.
    #[error("{0}")]
    RobotStopped(String),
}

impl From<EpisodeFailure> for EpisodeError {
    fn from(e: EpisodeFailure) -> Self {
        Self::fatal(e)
    }
}

/// Why a request line was refused; the reply's `error`.
#[derive(Debug, thiserror::Error)]
pub enum RequestError {
    /// The line is not JSON.
    #[error("request is not valid JSON: {0}")]
    Json(#[source] serde_json::Error),
    /// The JSON is not a request (a field missing, unknown or mistyped).
    #[error("bad request: {0}")]
    Fields(#[source] serde_json::Error),
    /// The request's fields do not make a request.
    #[error("{0}")]
    Invalid(&'static str),
    /// `x` has another length than the search space.
    #[error("x has {got} value(s) but the search space has {want} ({names})")]
    Length {
        /// Values given.
        got: usize,
        /// Dimensions of the space.
        want: usize,
        /// Their names.
        names: String,
    },
    /// A value of `x` is outside its dimension.
    #[error("{name} = {value} is outside the search space [{lo}, {hi}]")]
    Outside {
        /// The dimension.
        name: String,
        /// The value given.
        value: f64,
        /// Its lower bound.
        lo: f64,
        /// Its upper bound.
        hi: f64,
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

/// Why a method's tuner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TunerBuildError {
    /// The search space is not one hetbo-opt accepts.
    #[error(transparent)]
    Space(OptError),
    /// No method of that name in the experiment.
    #[error("the experiment has no method `{0}`")]
    NoMethod(String),
    /// The method's configuration does not make a tuner.
    #[error("method `{method}` ({origin}): {source}")]
    Method {
        /// The method's name.
        method: String,
        /// Where its constructor was called.
        origin: Origin,
        /// What hetbo-opt refused.
        #[source]
        source: OptError,
    },
}

impl From<TunerBuildError> for RunnerError {
    fn from(e: TunerBuildError) -> Self {
        RunnerError::TunerBuild(Box::new(e))
    }
}

/// Why a tuner did not give the engine what it asked for.
#[derive(Debug, thiserror::Error)]
pub enum TunerError {
    /// The method's tuner could not be built.
    #[error(transparent)]
    Build(#[from] TunerBuildError),
    /// hetbo-opt refused an ask or a tell.
    #[error(transparent)]
    Opt(#[from] OptError),
    /// The tuner answered with the wrong number or size of points.
    #[error("asked for {asked} points of dimension {dim}, got {got}")]
    BadAnswer {
        /// Points asked for.
        asked: usize,
        /// The search space's dimension.
        dim: usize,
        /// What came back.
        got: String,
    },
    /// No recommendation to re-evaluate at a checkpoint.
    #[error("no recommendation after {0} iterations")]
    NoRecommendation(usize),
}
