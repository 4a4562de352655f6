//! `hetbo dashboard`: a live web page of run directories.

use anyhow::{Context, Result};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;

/// Flags of `hetbo dashboard`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run directories (each with a journal.jsonl), or directories of runs
    /// such as results/ (default: results/). A run still being written is
    /// followed live; a directory that does not exist yet is watched.
    pub dirs: Vec<PathBuf>,
    /// TCP port (0: any free one; the address is printed).
    #[arg(long, default_value_t = 8737)]
    pub port: u16,
    /// Open the page in the default browser (xdg-open).
    #[arg(long)]
    pub open: bool,
    /// Address to listen on instead of 127.0.0.1, e.g. 0.0.0.0: the page
    /// has no authentication, so read docs/cluster.md first (an SSH tunnel
    /// to the loopback address is the safe way to reach it).
    #[arg(long, value_name = "ADDR")]
    pub listen: Option<String>,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let ip: IpAddr = match &a.listen {
        None => IpAddr::V4(Ipv4Addr::LOCALHOST),
        Some(s) => s
            .parse()
            .map_err(|_| hetbo_dashboard::DashboardError::Address(s.clone()))?,
    };
    let dirs = if a.dirs.is_empty() {
        vec![PathBuf::from("results")]
    } else {
        a.dirs
    };
    let server = hetbo_dashboard::Server::bind(&dirs, SocketAddr::new(ip, a.port))?;
    let addr = server.addr()?;
    let url = format!("http://{addr}/");
    for r in server.runs() {
        out!(
            "  {}: {} ({} episodes) {}",
            r["name"].as_str().unwrap_or("?"),
            r["state"].as_str().unwrap_or("?"),
            r["episodes"],
            r["message"].as_str().unwrap_or("")
        );
    }
    if !ip.is_loopback() {
        note!("warning: the dashboard listens on {addr}, beyond this machine, without authentication (docs/cluster.md)");
    }
    out!("hetbo dashboard: {url}  (Ctrl-C stops it)");
    if a.open {
        match std::process::Command::new("xdg-open").arg(&url).spawn() {
            Ok(_) => {}
            Err(e) => note!("warning: --open: cannot start xdg-open ({e}); open {url} by hand"),
        }
    }
    server.run().context("hetbo dashboard")
}
