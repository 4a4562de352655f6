//! # hetbo-runner
//!
//! Algorithm 2 of the paper (Bayesian controller optimisation): for t = 1 …
//! n_BO, the tuner proposes controller hyper-parameters x_t; n_r episodes of
//! n_e steps run MPPI(x_t) on the plant, summing the rewards into g_j; the
//! observation y_t = (1/n_r) Σ_j g_j(x_t) is told back to the tuner.
//!
//! * [`engine`] — the loop, over a pool of workers (one plant each),
//!   deterministic whatever the scheduling, resumable from the journal.
//! * [`journal`] — `journal.jsonl`, appended and fsynced per episode.
//! * [`results`] — `observations.csv`, `summary.json`, grid data.
//! * [`plots`] — SVG and PNG figures (text from an embedded font).
//! * [`progress`] — bar, plain lines or JSON lines.
//! * [`stats`] — Q1: is the return's noise heteroscedastic across a grid.
//! * [`tuners`] — each method's tuner, built from the experiment.

#![warn(missing_docs)]

pub mod app;
pub mod engine;
pub mod error;
pub mod evaluate;
pub mod files;
pub mod journal;
pub mod live;
pub mod plots;
pub mod progress;
pub mod report;
pub mod results;
pub mod robot;
pub mod seeds;
pub mod stats;
pub mod tuners;

pub use engine::{
    execute, EngineOutput, EpisodeError, EpisodeOutcome, EpisodeWorker, Event, Observer, Proposer,
    TunerFactory, WorkerFactory,
};
pub use error::{Result, RunnerError};
pub use journal::{DimSpec, EpisodeRecord, Journal, JournalData, RunSpec};
