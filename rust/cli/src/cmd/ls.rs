//! `hetbo ls`: list the simulators reachable now.

use super::sim::LinkArgs;
use anyhow::Result;
use hetbo_link::{list, open_session, LinkConfig, Role};
use std::time::Duration;

/// Flags of `hetbo ls`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Only simulators of this plant name.
    pub name: Option<String>,
    /// The longest to wait for simulators to announce themselves (ms;
    /// default: timeouts.discovery_ms). `ls` returns sooner, once the
    /// simulators found have been joined by no other for
    /// connect_retry_max_ms.
    #[arg(long, value_name = "MS")]
    pub wait_ms: Option<u64>,
    #[command(flatten)]
    pub link: LinkArgs,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let cfg = a.link.config(Role::Runtime)?;
    let session = match open_session(&cfg, Role::Runtime) {
        Ok(s) => s,
        // The runtime port is taken (a `hetbo run` is listening): join it as a
        // peer instead; gossip introduces the simulators connected to it.
        Err(listen_err) if a.link.listen.is_empty() && !cfg.session.runtime.listen.is_empty() => {
            let eps = cfg.session.runtime.listen.clone();
            let c2: LinkConfig = cfg.clone().with_endpoints(Role::Runtime, &[], &eps)?;
            open_session(&c2, Role::Runtime)
                .map_err(|e| anyhow::anyhow!("{listen_err}; joining instead: {e}"))?
        }
        Err(e) => return Err(e.into()),
    };
    let wait = a
        .wait_ms
        .map(Duration::from_millis)
        .unwrap_or(cfg.timeouts.discovery());
    // Simulators connect with retry: wait until some have announced
    // themselves and no new one has come for connect_retry_max_ms (the
    // longest a connecting simulator takes to retry), or until `wait`.
    let start = std::time::Instant::now();
    let settle = Duration::from_millis(cfg.session.connect_retry_max_ms.max(300));
    let (mut seen, mut last_new) = (0usize, start);
    loop {
        let n = hetbo_link::discover(
            &session,
            &cfg,
            a.name.as_deref(),
            Duration::from_millis(300),
        )?
        .len();
        let now = std::time::Instant::now();
        if n > seen {
            (seen, last_new) = (n, now);
        }
        if (seen > 0 && now >= last_new + settle) || now >= start + wait {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let found = list(
        &session,
        &cfg,
        a.name.as_deref(),
        Duration::from_millis(500),
    )?;
    if found.is_empty() {
        out!(
            "no simulators found (start one with `hetbo sim pendulum` or a bridge in scripts/sim/)"
        );
        return Ok(());
    }
    out!(
        "{:<16} {:<12} {:<8} {:>5} {:>5} {:>5} {:>8} {:<7}",
        "NAME",
        "INSTANCE",
        "KIND",
        "NX",
        "NOBS",
        "NU",
        "DT",
        "ROLLOUT"
    );
    for l in found {
        match l.description {
            Ok(d) => out!(
                "{:<16} {:<12} {:<8} {:>5} {:>5} {:>5} {:>8} {:<7}",
                l.address.name,
                l.address.instance,
                d.kind.to_string(),
                d.state_dim,
                d.obs_dim,
                d.action_dim,
                d.dt,
                if d.rollout { "yes" } else { "no" }
            ),
            Err(e) => out!(
                "{:<16} {:<12} (no description: {e})",
                l.address.name,
                l.address.instance
            ),
        }
    }
    Ok(())
}
