//! `hetbo check`: validate experiment and task scripts without starting anything.

use anyhow::Result;
use std::path::PathBuf;

/// Flags of `hetbo check`.
#[derive(clap::Args)]
pub struct Args {
    /// Scripts to check (experiments under scripts/experiments, or task modules).
    #[arg(required = true)]
    pub scripts: Vec<PathBuf>,
    /// Print only errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs the subcommand: loads each script (syntax, types, unknown keys),
/// evaluates its cost on a sample state and, for an experiment, builds each
/// method's tuner as a run would. Fails if any script fails.
pub fn run(a: Args) -> Result<()> {
    let mut failed = 0;
    for path in &a.scripts {
        let checked = hetbo_script::check_script(path)
            .map_err(anyhow::Error::from)
            .and_then(|report| {
                if report.kind == "experiment" {
                    let exp = hetbo_runner::app::load(path)?;
                    hetbo_runner::tuners::check_tuners(&exp)?;
                }
                Ok(report)
            });
        match checked {
            Ok(report) => {
                if !a.quiet {
                    out!(
                        "ok   {} ({} `{}`)",
                        path.display(),
                        report.kind,
                        report.name
                    );
                    for line in &report.summary {
                        out!("     {line}");
                    }
                }
            }
            Err(e) => {
                failed += 1;
                note!("FAIL {}: {e}", path.display());
            }
        }
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} script(s) failed the check", a.scripts.len());
    }
    Ok(())
}
