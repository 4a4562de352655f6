//! # hetbo-report
//!
//! What a run wrote, read back and turned into results: the journal
//! format, the files derived from it, the statistics of a grid, and the
//! figures. It reads journals and summaries only — it runs no episode,
//! opens no Zenoh session and loads no Lua — so `hetbo plot`, `hetbo ls`
//! and the dashboard need nothing of the run's plants.
//!
//! It serves the paper's evaluation: the observations y_t = (1/n_r) Σ_j g_j
//! of Algorithm 2 per method and seed, the best-so-far curves and reward
//! figures (GP mean ± 2σ, homoscedastic beside heteroscedastic, §V), the
//! recommendations re-evaluated on fresh episodes, and Q1 (is the return's
//! noise heteroscedastic across a grid of λ × σ_ε).
//!
//! Modules, one job each:
//!
//! * [`journal`] — the format of `journal.jsonl` (its header [`RunSpec`],
//!   [`EpisodeRecord`] and every other line) and its reader. hetbo-runner
//!   appends these lines; this crate defines and reads them.
//! * [`results`] — `observations.csv`, `summary.json`, grid data.
//! * [`report`] — which figures a run gets, from its episodes.
//! * [`plots`] — SVG and PNG figures (text from an embedded font).
//! * [`stats`] — Q1: is the return's noise heteroscedastic across a grid.
//! * [`files`] — atomic file writes.
//! * [`error`] — what stops reading a journal or writing a report.
//!
//! Dependencies point one way: hetbo-runner (the run, which writes the
//! journal), the dashboard and the `hetbo` binary depend on this crate; it
//! depends on the numerics (hetbo-gp, hetbo-opt) and plotters only.

pub mod error;
pub mod files;
pub mod journal;
pub mod plots;
pub mod report;
pub mod results;
pub mod stats;

pub use error::{ReportError, Result};
pub use journal::{DimSpec, EpisodeRecord, JournalData, RunKind, RunSpec, Start};
