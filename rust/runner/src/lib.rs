//! # hetbo-runner
//!
//! Algorithm 2 of the paper (Bayesian controller optimisation): for t = 1 …
//! n_BO, the tuner proposes controller hyper-parameters x_t; n_r episodes of
//! n_e steps run MPPI(x_t) on the plant, summing the rewards into g_j; the
//! observation y_t = (1/n_r) Σ_j g_j(x_t) is told back to the tuner.
//!
//! Modules, one job each:
//!
//! * [`app`] — the subcommands `run`, `resume`, `grid` and `plot`.
//! * [`engine`] — the loop, over a pool of workers (one plant each),
//!   deterministic whatever the scheduling, resumable from the journal; on
//!   deterministic plants an episode identical to one already run is
//!   replayed, not run.
//! * [`tuners`] — each method's tuner, built from the experiment's
//!   `TunerConfig`, and the search space as hetbo-opt sees it.
//! * [`worker`] — the run's plants by kind, each paired with MPPI; the
//!   lockstep episode loop.
//! * [`controller`] — the task on one thread, MPPI at a point, and the
//!   checks binding the rollout model to the plant.
//! * [`plants`] — the [`plants::Plant`] trait and one module per kind:
//!   [`plants::local`] (built-in, in-process), [`plants::lockstep`]
//!   (simulators over Zenoh, with their discovery), [`plants::robot`]
//!   (a streaming robot).
//! * [`evaluate`] — `hetbo evaluate`: episodes on request, one per line.
//! * [`journal`] — `journal.jsonl`, appended and fsynced per episode.
//! * [`results`] — `observations.csv`, `summary.json`, grid data.
//! * [`report`] — which figures a run gets, from its episodes.
//! * [`plots`] — SVG and PNG figures (text from an embedded font).
//! * [`progress`] — bar, plain lines or JSON lines.
//! * [`output`] — hetbo's stdout and stderr, and a reader that went away.
//! * [`stats`] — Q1: is the return's noise heteroscedastic across a grid.
//! * [`seeds`] — every seed of a run, from its place in the run.
//! * [`files`] — atomic file writes.
//! * [`error`] — what stops a run, and what stops an episode.

pub mod app;
pub mod controller;
pub mod engine;
pub mod error;
pub mod evaluate;
pub mod files;
pub mod journal;
pub mod output;
pub mod plants;
pub mod plots;
pub mod progress;
pub mod report;
pub mod results;
pub mod seeds;
pub mod stats;
pub mod tuners;
pub mod worker;

pub use engine::{
    execute, EngineOutput, EpisodeError, EpisodeFailure, EpisodeOutcome, EpisodeWorker, Event,
    Observer, Proposer, TunerFactory, WorkerFactory,
};
pub use error::{PlantError, Result, RunnerError};
pub use journal::{DimSpec, EpisodeRecord, Journal, JournalData, RunKind, RunSpec, Start};
