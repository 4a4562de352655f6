//! `hetbo sim <model>`: serve a built-in model as plant and rollout model over Zenoh.

use anyhow::{Context, Result};
use hetbo_link::{open_session, LinkConfig, Overrides, Role, SimOptions, SimServer};
use hetbo_mppi::Builtin;
use std::io::Write;
use std::path::PathBuf;

/// Link flags shared by the subcommands that open a Zenoh session.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LinkArgs {
    /// pubsub.toml to use (default: ./pubsub.toml if present, else the built-in one).
    #[arg(long, value_name = "PATH")]
    pub config: Option<PathBuf>,
    /// Listen on this endpoint instead of the file's (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Connect to this endpoint instead of the file's (repeatable), e.g. tcp/127.0.0.1:7448.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Replace every query timeout (milliseconds).
    #[arg(long, value_name = "MS")]
    pub timeout_ms: Option<u64>,
}

impl LinkArgs {
    /// The validated link config for `role` with these overrides.
    pub fn config(&self, role: Role) -> Result<LinkConfig> {
        let o = Overrides {
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            timeout_ms: self.timeout_ms,
        };
        Ok(LinkConfig::load(self.config.as_deref())?.with_overrides(role, &o)?)
    }
}

/// Flags of `hetbo sim`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Built-in model: pendulum, cartpole, acrobot or unicycle.
    pub model: String,
    /// Instance id in the key expressions (default: 8 random hex digits).
    #[arg(long)]
    pub name: Option<String>,
    /// Process-noise standard deviation added to the state after each step:
    /// one value for every entry, or one per state entry, comma-separated.
    #[arg(long, value_delimiter = ',', value_name = "SIGMA")]
    pub noise: Vec<f64>,
    /// Seed of the simulator (mixed with each reset's seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Keep the nominal initial state even on a seeded reset.
    #[arg(long)]
    pub no_init_randomisation: bool,
    #[command(flatten)]
    pub link: LinkArgs,
}

/// Runs the subcommand: serves until the process is terminated.
pub fn run(a: Args) -> Result<()> {
    let model = Builtin::from_name(&a.model)?;
    let cfg = a.link.config(Role::Simulator)?;
    let session = open_session(&cfg, Role::Simulator)?;
    let opts = SimOptions {
        instance: a.name,
        noise: a.noise,
        seed: a.seed,
        no_init_randomisation: a.no_init_randomisation,
    };
    let h = SimServer::spawn(&session, &cfg, model, opts).context("starting the simulator")?;
    let keys = cfg.instance_keys(&h.address().name, &h.address().instance)?;
    let mut out = std::io::stdout().lock();
    // The first line is the readiness signal scripts and tests wait for.
    writeln!(
        out,
        "serving {} on {} (connect {:?}, listen {:?})",
        h.address(),
        keys.describe.as_str().trim_end_matches("/describe"),
        cfg.session.simulator.connect,
        cfg.session.simulator.listen
    )?;
    out.flush()?;
    drop(out);
    // Serve until SIGTERM/SIGINT ends the process; the queryables run on
    // Zenoh's threads.
    loop {
        std::thread::park();
    }
}
