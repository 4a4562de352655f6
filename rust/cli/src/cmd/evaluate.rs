//! `hetbo evaluate`: serve episodes of an experiment's controller on its
//! own plant to an outside driver, as JSON lines on stdin and stdout, with
//! the episode seeds `hetbo run` uses (see `hetbo_runner::evaluate`).

use anyhow::Result;
use hetbo_runner::evaluate::{EvaluateOptions, Evaluator};
use std::path::PathBuf;

/// Flags of `hetbo evaluate`.
#[derive(clap::Args)]
#[command(after_help = "\
Requests on stdin, one JSON object per line; one reply line each on stdout:
  {\"x\": [λ, σ], \"seed_index\": s, \"iter\": i, \"episodes\": n}
      the n episodes `hetbo run` gives seed s at iteration i
  {\"x\": [λ, σ], \"seed_index\": s, \"reeval\": c, \"episodes\": n}
      n fresh episodes re-evaluating seed s's recommendation at checkpoint c
  {\"describe\": true}
      the experiment: name, seed, dims, start, iterations, episodes, steps
Replies: {\"returns\": [...], \"steps\": [...]} or {\"error\": \"...\"}.
The end of stdin ends the process.")]
pub struct Args {
    /// Experiment script (scripts/experiments/*.lua).
    pub experiment: PathBuf,
    /// pubsub.toml to use (default: ./pubsub.toml if present, else the
    /// built-in one); `--config` is the same flag.
    #[arg(long, visible_alias = "config", value_name = "PATH")]
    pub pubsub: Option<PathBuf>,
    /// Endpoints the runtime listens on for external simulators (replaces pubsub.toml's).
    #[arg(long)]
    pub listen: Vec<String>,
}

/// Runs the subcommand: serves until the end of stdin.
pub fn run(a: Args) -> Result<()> {
    let mut ev = Evaluator::open(&EvaluateOptions {
        experiment: a.experiment,
        pubsub: a.pubsub,
        listen: a.listen,
    })?;
    let stdin = std::io::stdin().lock();
    let stdout = std::io::stdout().lock();
    ev.serve(stdin, stdout)?;
    Ok(())
}
