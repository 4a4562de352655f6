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
    /// Open the page in the user's browser: the command(s) in $BROWSER
    /// (colon-separated, tried in turn; `%s` stands for the URL, else it is
    /// the last argument), or xdg-open (`open` on macOS).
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
        open_browser(&url, std::env::var("BROWSER").ok().as_deref());
    }
    server.run().context("hetbo dashboard")
}

/// The commands `--open` tries, each as program and arguments with the URL
/// in place: $BROWSER's entries, else the desktop's opener.
fn browser_commands(url: &str, browser: Option<&str>) -> Vec<Vec<String>> {
    let entries: Vec<&str> = match browser.map(str::trim) {
        Some(b) if !b.is_empty() => b.split(':').filter(|e| !e.trim().is_empty()).collect(),
        _ if cfg!(target_os = "macos") => vec!["open"],
        _ => vec!["xdg-open"],
    };
    entries
        .into_iter()
        .map(|e| {
            let mut words: Vec<String> = e.split_whitespace().map(str::to_string).collect();
            if e.contains("%s") {
                for w in &mut words {
                    *w = w.replace("%s", url);
                }
            } else {
                words.push(url.to_string());
            }
            words
        })
        .collect()
}

/// Starts the first browser command that starts, and says so where the
/// user looks if none does or the one started fails: the page is served
/// either way, and the URL was printed.
fn open_browser(url: &str, browser: Option<&str>) {
    let mut tried = Vec::new();
    for cmd in browser_commands(url, browser) {
        let Some((prog, args)) = cmd.split_first() else {
            continue;
        };
        match std::process::Command::new(prog)
            .args(args)
            .stdin(std::process::Stdio::null())
            .spawn()
        {
            Ok(mut child) => {
                let (prog, url) = (prog.clone(), url.to_string());
                // Reaped off the server's path; a failure is said, not dropped.
                std::thread::spawn(move || match child.wait() {
                    Ok(s) if s.success() => {}
                    Ok(s) => note!("warning: --open: `{prog}` exited with {s}; open {url} by hand"),
                    Err(e) => {
                        note!("warning: --open: waiting for `{prog}`: {e}; open {url} by hand")
                    }
                });
                return;
            }
            Err(e) => tried.push(format!("`{prog}`: {e}")),
        }
    }
    let from = if browser.is_some_and(|b| !b.trim().is_empty()) {
        "$BROWSER"
    } else {
        "the desktop's opener"
    };
    note!(
        "warning: --open: cannot start {from} ({}); open {url} by hand",
        tried.join("; ")
    );
}

#[cfg(test)]
mod tests {
    use super::browser_commands;

    #[test]
    fn browser_commands_follow_the_browser_convention() {
        let u = "http://127.0.0.1:8737/";
        let v = |c: &[&str]| c.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            browser_commands(u, Some("firefox --new-window:chromium %s --incognito")),
            vec![
                v(&["firefox", "--new-window", u]),
                v(&["chromium", u, "--incognito"])
            ]
        );
        let opener = if cfg!(target_os = "macos") {
            "open"
        } else {
            "xdg-open"
        };
        assert_eq!(browser_commands(u, None), vec![v(&[opener, u])]);
        assert_eq!(browser_commands(u, Some(" ")), vec![v(&[opener, u])]);
    }
}
