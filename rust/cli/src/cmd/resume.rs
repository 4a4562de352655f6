//! `hetbo resume`: continue a killed run from its journal.

use anyhow::Result;
use hetbo_runner::app::{self, RunOptions};
use std::path::PathBuf;

/// Flags of `hetbo resume`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory (holding journal.jsonl).
    pub dir: PathBuf,
    /// Parallel workers (default as for `hetbo run`: 1 for a built-in
    /// plant, every announced simulator for a zenoh plant); results do not
    /// depend on it.
    #[arg(long)]
    pub workers: Option<usize>,
    /// JSON progress and result.
    #[arg(long)]
    pub json: bool,
    /// Plain progress lines even on a terminal.
    #[arg(long)]
    pub plain: bool,
    /// pubsub.toml to use (default: ./pubsub.toml if present, else the
    /// built-in one); `--config` is the same flag.
    #[arg(long, visible_alias = "config", value_name = "PATH")]
    pub pubsub: Option<PathBuf>,
    /// Runtime listen endpoints.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Run every episode (see `hetbo run --no-replay`).
    #[arg(long)]
    pub no_replay: bool,
    /// Finish the run with this hetbo's tuner configuration where the
    /// journal cannot say what the run started with (a setting added
    /// since, or one this hetbo cannot read); the journal records it.
    #[arg(long)]
    pub accept_tuner_change: bool,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let o = RunOptions {
        workers: a.workers,
        progress: Some(super::run::mode(a.json, a.plain)),
        pubsub: a.pubsub.clone(),
        listen: a.listen.clone(),
        batch: 1,
        no_replay: a.no_replay,
        accept_tuner_change: a.accept_tuner_change,
        ..Default::default()
    };
    let r = app::resume(&a.dir, &o)?;
    super::run::print_report(&r, a.json);
    Ok(())
}
