//! `hetbo plot`: redraw a run's results and figures from its journal.

use anyhow::Result;
use std::path::PathBuf;

/// Flags of `hetbo plot`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory (holding journal.jsonl).
    pub dir: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let r = hetbo_runner::app::plot(&a.dir)?;
    super::run::print_report(&r, a.json);
    Ok(())
}
