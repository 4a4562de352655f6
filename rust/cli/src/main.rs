//! `hetbo`: tune MPPI controllers with heteroscedastic Bayesian optimisation.
//!
//! The binary is thin: each subcommand parses its flags and calls into the
//! library crates.

/// `println!` that never panics on a closed stdout: the line goes through
/// [`hetbo_runner::progress::say`], which records a reader that went away.
macro_rules! out {
    ($($arg:tt)*) => {
        hetbo_runner::progress::say(hetbo_runner::progress::Stream::Stdout, &format!($($arg)*))
    };
}

/// `eprintln!` that never panics on a closed stderr (see [`out!`]).
macro_rules! note {
    ($($arg:tt)*) => {
        hetbo_runner::progress::say(hetbo_runner::progress::Stream::Stderr, &format!($($arg)*))
    };
}

mod cmd;

/// Exit status when stdout or stderr was closed under hetbo (128 + SIGPIPE,
/// what a shell reports for a program a closed pipe stopped).
const CLOSED_OUTPUT: u8 = 141;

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
    /// Serve a built-in model as a simulator over Zenoh.
    Sim(cmd::sim::Args),
    /// List the simulators reachable now.
    Ls(cmd::ls::Args),
    /// Tune an experiment's MPPI controller (Algorithm 2) and write results/RUN/.
    Run(cmd::run::Args),
    /// Grid search with repeated episodes: best setting and per-point spread.
    Grid(cmd::grid::Args),
    /// Continue a killed run from its journal.
    Resume(cmd::resume::Args),
    /// Redraw a run's results and figures from its journal.
    Plot(cmd::plot::Args),
    /// Fit a heteroscedastic GP to data (for instance a grid search's returns).
    Fit(cmd::fit::Args),
    /// Serve an experiment's episodes to an outside optimiser (JSON lines on stdin/stdout).
    Evaluate(cmd::evaluate::Args),
    /// Export an experiment's MPPI controller as an FMI 3.0 / 2.0 co-simulation FMU.
    ExportFmu(cmd::export_fmu::Args),
    /// Serve a live web page of run directories on 127.0.0.1 (charts, progress, the GP).
    Dashboard(cmd::dashboard::Args),
}

/// The error and its causes, each said once: hetbo's own errors already
/// name their cause in their message, a library's or a context's may not.
fn said_once(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

/// SIGINT/SIGTERM during a run: say how to continue it, then exit as the
/// signal would have (128 + its number). Only async-signal-safe calls:
/// atomic loads, access(2), write(2), _exit(2).
extern "C" fn on_signal(sig: libc::c_int) {
    if let Some((line, journal)) = hetbo_runner::output::resume_hint() {
        // SAFETY: `journal` is a NUL-terminated string that is never freed;
        // `line` is a live byte slice.
        unsafe {
            if libc::access(journal.cast(), libc::F_OK) == 0 {
                let _ = libc::write(2, line.as_ptr().cast(), line.len());
            }
        }
    }
    // SAFETY: _exit is async-signal-safe and ends the process at once.
    unsafe { libc::_exit(128 + sig) }
}

fn install_signal_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a plain handler is valid, and the
        // handler only makes async-signal-safe calls.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

fn main() -> ExitCode {
    // Before any thread: Zenoh reads its runtime layout once.
    hetbo_link::latency::default_zenoh_runtime();
    let cli = Cli::parse();
    if matches!(
        cli.command,
        Command::Run(_) | Command::Grid(_) | Command::Resume(_)
    ) {
        install_signal_handlers();
    }
    let result = match cli.command {
        Command::Check(a) => cmd::check::run(a),
        Command::Episode(a) => cmd::episode::run(a),
        Command::Sim(a) => cmd::sim::run(a),
        Command::Ls(a) => cmd::ls::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Grid(a) => cmd::grid::run(a),
        Command::Resume(a) => cmd::resume::run(a),
        Command::Plot(a) => cmd::plot::run(a),
        Command::Fit(a) => cmd::fit::run(a),
        Command::Evaluate(a) => cmd::evaluate::run(a),
        Command::ExportFmu(a) => cmd::export_fmu::run(a),
        Command::Dashboard(a) => cmd::dashboard::run(a),
    };
    if let Err(e) = &result {
        note!("error: {}", said_once(e));
    }
    match (result, hetbo_runner::progress::closed_output()) {
        (_, Some(_)) => ExitCode::from(CLOSED_OUTPUT),
        (Ok(()), None) => ExitCode::SUCCESS,
        (Err(_), None) => ExitCode::FAILURE,
    }
}
