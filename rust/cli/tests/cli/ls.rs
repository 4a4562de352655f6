//! Cross-process: `hetbo ls` lists the `hetbo sim` processes that are
//! running, by name and instance — listening on the runtime port itself, and
//! by joining the process that already holds that port (its fallback).

use crate::support::*;

use std::path::{Path, PathBuf};
use std::process::Command;

use std::time::Duration;

/// pubsub.toml whose runtime listens on `port`, simulators retrying fast.
fn pubsub(dir: &Path, port: u16) -> PathBuf {
    let s = std::fs::read_to_string(repo().join("pubsub.toml")).unwrap();
    let edits = [
        (
            "listen = [\"tcp/127.0.0.1:7447\"]".to_string(),
            format!("listen = [\"tcp/127.0.0.1:{port}\"]"),
        ),
        (
            "connect = [\"tcp/127.0.0.1:7447\"]".to_string(),
            format!("connect = [\"tcp/127.0.0.1:{port}\"]"),
        ),
        (
            "connect_retry_max_ms = 1000".to_string(),
            "connect_retry_max_ms = 200".to_string(),
        ),
    ];
    let mut s = s;
    for (from, to) in edits {
        assert!(s.contains(&from), "pubsub.toml changed: {from}");
        s = s.replacen(&from, &to, 1);
    }
    let p = dir.join("pubsub.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// `hetbo sim <model> --name <name>` with `cfg`, ready (bounded wait).
fn spawn_sim(model: &str, name: &str, cfg: &Path) -> Proc {
    let (p, line) = spawn_ready(
        Command::new(env!("CARGO_BIN_EXE_hetbo"))
            .args(["sim", model, "--name", name, "--config"])
            .arg(cfg),
        "hetbo sim",
        Duration::from_secs(20),
    );
    assert!(
        line.starts_with(&format!("serving {model}/{name} ")),
        "{line:?}"
    );
    p
}

/// Runs `hetbo ls <args>` with a deadline; returns (success, stdout, stderr).
fn ls(args: &[&str], dir: &Path) -> (bool, String, String) {
    let (o, e) = (dir.join("ls.out"), dir.join("ls.err"));
    let child = Command::new(env!("CARGO_BIN_EXE_hetbo"))
        .arg("ls")
        .args(args)
        .stdout(std::fs::File::create(&o).unwrap())
        .stderr(std::fs::File::create(&e).unwrap())
        .spawn()
        .expect("spawn hetbo ls");
    let mut p = Proc(child);
    let status = p.wait_within(Duration::from_secs(60), || {
        "hetbo ls did not finish within 60 s".into()
    });
    (
        status.success(),
        std::fs::read_to_string(o).unwrap(),
        std::fs::read_to_string(e).unwrap(),
    )
}

/// The table rows of `hetbo ls` as (name, instance, kind, nx, nobs, nu, dt, rollout).
fn rows(stdout: &str) -> Vec<Vec<String>> {
    let mut lines = stdout.lines();
    let head = lines.next().unwrap_or_default();
    assert!(
        head.split_whitespace()
            .eq(["NAME", "INSTANCE", "KIND", "NX", "NOBS", "NU", "DT", "ROLLOUT"]),
        "{stdout}"
    );
    lines
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect()
}

fn expected() -> Vec<Vec<String>> {
    // Dimensions and dt of the built-in models (hetbo-mppi), sorted by name
    // then instance as `hetbo ls` prints them.
    [
        ["cartpole", "cp1", "builtin", "4", "4", "1", "0.02", "yes"],
        ["pendulum", "pa", "builtin", "2", "2", "1", "0.05", "yes"],
        ["pendulum", "pb", "builtin", "2", "2", "1", "0.05", "yes"],
    ]
    .iter()
    .map(|r| r.iter().map(|s| s.to_string()).collect())
    .collect()
}

#[test]
fn ls_lists_running_simulators_by_name() {
    let d = tempfile::tempdir().unwrap();
    let cfg = pubsub(d.path(), free_port());
    let _sims = [
        spawn_sim("pendulum", "pa", &cfg),
        spawn_sim("pendulum", "pb", &cfg),
        spawn_sim("cartpole", "cp1", &cfg),
    ];
    let c = cfg.to_str().unwrap();
    let (ok, out, err) = ls(&["--config", c, "--wait-ms", "1500"], d.path());
    assert!(ok, "{err}");
    assert_eq!(rows(&out), expected(), "{out}");
    // Filtered by plant name.
    let (ok, out, err) = ls(&["pendulum", "--config", c, "--wait-ms", "1500"], d.path());
    assert!(ok, "{err}");
    assert_eq!(rows(&out), expected()[1..].to_vec(), "{out}");
}

#[test]
fn ls_joins_the_process_holding_the_runtime_port() {
    let d = tempfile::tempdir().unwrap();
    let port = free_port();
    let cfg = pubsub(d.path(), port);
    // Something runtime-side (as `hetbo run` would) holds the port; the
    // simulators connect to it.
    let lc = hetbo_link::LinkConfig::from_file(&cfg).unwrap();
    let _holder = hetbo_link::open_session(&lc, hetbo_link::Role::Runtime).expect("runtime");
    let _sims = [
        spawn_sim("pendulum", "pa", &cfg),
        spawn_sim("pendulum", "pb", &cfg),
        spawn_sim("cartpole", "cp1", &cfg),
    ];
    // `hetbo ls` cannot listen on the port, joins the holder as a peer and
    // reaches the simulators through it (gossip).
    let (ok, out, err) = ls(
        &["--config", cfg.to_str().unwrap(), "--wait-ms", "1500"],
        d.path(),
    );
    assert!(ok, "{err}");
    assert_eq!(rows(&out), expected(), "{out}");
}

#[test]
fn ls_with_nothing_running_says_so() {
    let d = tempfile::tempdir().unwrap();
    let cfg = pubsub(d.path(), free_port());
    let (ok, out, err) = ls(
        &["--config", cfg.to_str().unwrap(), "--wait-ms", "300"],
        d.path(),
    );
    assert!(ok, "{err}");
    assert!(out.starts_with("no simulators found"), "{out}");
}
