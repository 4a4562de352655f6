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
//! * [`worker`] — the run's plants by kind, each paired with MPPI at x
//!   (`hetbo_control::Controller`, the one place it is built).
//! * [`episode`] — the one episode loop, for every plant kind and every
//!   command that runs episodes.
//! * [`task`] — the experiment's task as one worker thread sees it.
//! * [`plants`] — the [`plants::Plant`] trait, the checks binding the
//!   rollout model to the plant, and one module per kind:
//!   [`plants::local`] (built-in, in-process), [`plants::lockstep`]
//!   (simulators over Zenoh, with their discovery), [`plants::robot`]
//!   (a streaming robot).
//! * [`evaluate`] — `hetbo evaluate`: episodes on request, one per line.
//! * [`journal`] — `journal.jsonl`, appended and fsynced per episode (the
//!   format and its reader are hetbo-report's).
//! * [`progress`] — bar, plain lines or JSON lines.
//! * [`output`] — hetbo's stdout and stderr, and a reader that went away.
//! * [`seeds`] — every seed of a run, from its place in the run.
//! * [`error`] — what stops a run, and what stops an episode.
//!
//! What a run leaves behind — results, statistics, reports, plots — is
//! derived from the journal by hetbo-report, which this crate depends on
//! (never the other way round): `hetbo plot` and the dashboard read runs
//! without the engine, the plants or Zenoh.

pub mod app;
pub mod engine;
pub mod episode;
pub mod error;
pub mod evaluate;
#[path = "journal_writer.rs"]
pub mod journal;
pub mod output;
pub mod plants;
pub mod progress;
pub mod seeds;
pub mod task;
pub mod tuner_record;
pub mod tuners;
pub mod worker;

pub use engine::{
    execute, EngineOutput, EpisodeError, EpisodeFailure, EpisodeOutcome, EpisodeWorker, Event,
    Notice, Observer, Proposer, TunerFactory, WorkerFactory,
};
pub use error::{PlantError, Result, RunnerError};
pub use journal::{DimSpec, EpisodeRecord, Journal, JournalData, RunKind, RunSpec, Start};
