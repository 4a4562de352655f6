//! `hetbo`: tune MPPI controllers with heteroscedastic Bayesian optimisation.
//!
//! The binary is thin: each subcommand parses its flags and calls into the
//! library crates.

#![warn(missing_docs)]

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Tune MPPI controllers with heteroscedastic Bayesian optimisation.
#[derive(Parser)]
#[command(name = "hetbo", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate experiment and task scripts without running anything.
    Check(cmd::check::Args),
    /// Run one MPPI episode on a built-in model, in-process.
    Episode(cmd::episode::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check(a) => cmd::check::run(a),
        Command::Episode(a) => cmd::episode::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
