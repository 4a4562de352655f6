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
    /// Another run on the same episodes (e.g. methods added later by a
    /// `…-extra.lua` experiment): draw one comparison figure of every
    /// run's methods instead, as `<out>/comparison.{svg,png}`. Repeatable.
    #[arg(long = "with", value_name = "RUN_DIR")]
    pub with: Vec<PathBuf>,
    /// Directory of the comparison figure (default: the first run's).
    #[arg(long, requires = "with")]
    pub out: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    if !a.with.is_empty() {
        let out = a.out.clone().unwrap_or_else(|| a.dir.clone());
        let mut dirs = vec![a.dir];
        dirs.extend(a.with);
        for f in hetbo_runner::app::plot_comparison(&dirs, &out)? {
            println!("  plot: {}", f.display());
        }
        return Ok(());
    }
    let r = hetbo_runner::app::plot(&a.dir)?;
    super::run::print_report(&r, a.json);
    Ok(())
}
