//! # hetbo-dashboard
//!
//! `hetbo dashboard`: a local web page of one or more runs, live while a
//! run is written and for comparing runs after.
//!
//! The dashboard keeps no state of its own: everything it shows is read
//! from the run directories (`journal.jsonl` above all, the run's single
//! source of truth), with hetbo-report's reader and derivations, so the
//! page says what `summary.json`, `observations.csv` and `hetbo plot` say.
//! A run being written is followed by looking at its journal every
//! [`server::POLL`] and reading only the appended lines; each change is
//! pushed to the page as a server-sent event.
//!
//! The page follows a run without reloading it: the events carry the new
//! journal lines, [`views::points_since`] gives only the points with new
//! episodes (numbered in journal order, so they append), and a surrogate is
//! fitted once per (run, method, observations) and at most every
//! [`server::REFIT_EVERY`]. The page spaces its own redraws by their
//! measured cost (docs/dashboard.md).
//!
//! * [`run`] — a run directory, read and kept up to date.
//! * [`views`] — the JSON under `/api/…`.
//! * [`surrogate`] — the GP mean and σ_ν over the search space, refitted.
//! * [`server`] — the routes, the embedded page and the event stream.
//!
//! The server is axum on tokio: tokio is the runtime zenoh already brings
//! into hetbo, so the HTTP stack adds hyper and axum's thin routing on
//! top (HTTP/1 only, no TLS, no tracing), and a single-threaded runtime is
//! enough for a page or two. The charts are uPlot, vendored under
//! `assets/uplot/` with its licence and embedded in the binary: the page
//! loads nothing from the network.

pub mod error;
pub mod run;
pub mod server;
pub mod surrogate;
pub mod views;

pub use error::{DashboardError, Result};
pub use server::Server;
