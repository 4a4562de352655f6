//! `hetbo episode`: one MPPI episode on a built-in model with a Rust cost.

use anyhow::Result;

/// Flags of `hetbo episode`.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in model: pendulum, cartpole, acrobot or unicycle.
    pub model: String,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    anyhow::bail!("episode {} not implemented yet", a.model)
}
