//! `hetbo sim <model>`: serve a built-in model as plant and rollout model over Zenoh.

use anyhow::{Context, Result};
use hetbo_link::{open_session, LinkConfig, Overrides, Role, SimOptions, SimServer};
use hetbo_mppi::{Builtin, Model};
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

/// Link flags shared by the subcommands that open a Zenoh session.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LinkArgs {
    /// pubsub.toml to use (default: ./pubsub.toml if present, else the
    /// built-in one); `--config` is the same flag.
    #[arg(long = "pubsub", visible_alias = "config", value_name = "PATH")]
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
    /// Wall time every model step takes, in milliseconds (a sleep after the
    /// step): emulates a simulator or robot whose steps cost real time.
    /// Rollouts step the model M × T times and are slowed alike.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub step_delay_ms: f64,
    #[command(flatten)]
    pub link: LinkArgs,
}

/// Runs the subcommand: serves until the process is terminated.
pub fn run(a: Args) -> Result<()> {
    let model = Builtin::from_name(&a.model)?;
    if !(a.step_delay_ms.is_finite() && (0.0..=60_000.0).contains(&a.step_delay_ms)) {
        anyhow::bail!(
            "--step-delay-ms {}: must be a number of milliseconds between 0 and 60000",
            a.step_delay_ms
        );
    }
    let model = Paced {
        model,
        delay: Duration::from_secs_f64(a.step_delay_ms / 1000.0),
    };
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

/// A model whose every step takes at least `delay` of wall time.
#[derive(Debug, Clone)]
struct Paced {
    model: Builtin,
    delay: Duration,
}

impl Model for Paced {
    fn name(&self) -> &'static str {
        self.model.name()
    }
    fn state_dim(&self) -> usize {
        self.model.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.model.action_dim()
    }
    fn dt(&self) -> f64 {
        self.model.dt()
    }
    fn state_names(&self) -> &'static [&'static str] {
        self.model.state_names()
    }
    fn action_names(&self) -> &'static [&'static str] {
        self.model.action_names()
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.model.action_bounds()
    }
    fn initial_state(&self) -> Vec<f64> {
        self.model.initial_state()
    }
    fn init_spread(&self) -> Vec<f64> {
        self.model.init_spread()
    }
    fn step(&self, state: &[f64], action: &[f64], next: &mut [f64]) {
        self.model.step(state, action, next);
        // Sleeping (not spinning) so that paced simulators cost no CPU:
        // their parallel speed-up is not bounded by the cores.
        if !self.delay.is_zero() {
            std::thread::sleep(self.delay);
        }
    }
}
