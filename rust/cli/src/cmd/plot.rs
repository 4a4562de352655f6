//! `hetbo plot`: redraw a run's results and figures from its journal.

use anyhow::Result;
use std::path::PathBuf;

/// Flags of `hetbo plot`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory (holding journal.jsonl).
    #[arg(required_unless_present = "summary")]
    pub dir: Option<PathBuf>,
    /// Draw the comparison figure of a run summary file instead (a run's
    /// summary.json, or the merged one `scripts/results_doc.py --merged
    /// TASK` gives) into `<out>/comparison.{svg,png}`.
    #[arg(long, value_name = "SUMMARY_JSON", conflicts_with_all = ["dir", "with"], requires = "out")]
    pub summary: Option<PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Another run on the same episodes (e.g. methods added later by a
    /// `…-extra.lua` experiment): draw one comparison figure of every
    /// run's methods instead, as `<out>/comparison.{svg,png}`. Repeatable.
    #[arg(long = "with", value_name = "RUN_DIR")]
    pub with: Vec<PathBuf>,
    /// Directory of the comparison figure (default: the first run's).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    if let (Some(file), Some(out)) = (&a.summary, &a.out) {
        for f in hetbo_runner::app::plot_summary(file, out)? {
            println!("  plot: {}", f.display());
        }
        return Ok(());
    }
    let Some(dir) = a.dir else {
        anyhow::bail!("hetbo plot: give a run directory, or --summary FILE --out DIR");
    };
    if a.out.is_some() && a.with.is_empty() {
        anyhow::bail!(
            "hetbo plot: --out is the directory of a comparison figure (with --with or --summary)"
        );
    }
    if !a.with.is_empty() {
        let out = a.out.clone().unwrap_or_else(|| dir.clone());
        let mut dirs = vec![dir];
        dirs.extend(a.with);
        for f in hetbo_runner::app::plot_comparison(&dirs, &out)? {
            println!("  plot: {}", f.display());
        }
        return Ok(());
    }
    let r = hetbo_runner::app::plot(&dir)?;
    super::run::print_report(&r, a.json);
    Ok(())
}
