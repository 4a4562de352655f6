//! A simulator written from docs/protocol.md alone
//! (`scripts/examples/minimal_sim.py`: eclipse-zenoh and the standard
//! library, Zenoh's default reconnect delays), driven by `hetbo run` across
//! processes; and what a run says when a simulator is missing.

use crate::support::*;

use std::process::Command;
use std::time::Duration;

fn experiment(tag: &str, plant: &str) -> TempFile {
    small_pendulum(tag, plant, 2, 1, 20)
}

fn run(exp: &TempFile, dir: &std::path::Path, edits: &[(&str, &str)]) -> Finished {
    let cfg = pubsub_copy(dir, edits);
    run_within(
        hetbo()
            .args(["run", exp.0.to_str().unwrap(), "--plain", "--seeds", "1"])
            .arg("--pubsub")
            .arg(&cfg)
            .arg("--out")
            .arg(dir.join("run")),
        Duration::from_secs(120),
    )
}

/// The example simulator, started before any runtime listens on `ep`: its
/// Zenoh session retries the connection with Zenoh's default delays (1 s,
/// then 2 s, then 4 s). The runtime starts 3.2 s after it, so the
/// simulator's next attempt comes ~3.8 s later: more than the old 1.5 s
/// discovery window, within discovery_ms.
#[test]
fn the_minimal_simulator_on_zenohs_default_reconnect_delays_is_found_and_driven() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    // The venv of scripts/setup_venv.sh, or HETBO_PYTHON.
    let (_sim, line) = spawn_ready(
        Command::new(python())
            .current_dir(repo())
            .arg("scripts/examples/minimal_sim.py")
            .args(["--connect", &ep]),
        "minimal_sim.py",
        Duration::from_secs(60),
    );
    assert!(line.contains("\"ready\": true"), "{line:?}");
    std::thread::sleep(Duration::from_millis(3200));
    let d = tempfile::tempdir().unwrap();
    let exp = experiment("foreign", "plant = zenoh{ name = \"minimal_pendulum\" }");
    let listen = format!("listen = [\"{ep}\"]");
    let r = run(
        &exp,
        d.path(),
        &[("listen = [\"tcp/127.0.0.1:7447\"]", &listen)],
    );
    assert!(
        r.status.success(),
        "hetbo run against minimal_sim.py failed:\n{}",
        r.stderr
    );
    let journal = read(&d.path().join("run/journal.jsonl"));
    let episodes = journal
        .lines()
        .filter(|l| l.contains("\"episode\""))
        .count();
    assert!(episodes >= 2, "{journal}");
}

#[test]
fn a_missing_simulator_is_named_with_what_to_start() {
    let port = free_port();
    let listen = format!("listen = [\"tcp/127.0.0.1:{port}\"]");
    let edits = [
        ("listen = [\"tcp/127.0.0.1:7447\"]", listen.as_str()),
        ("discovery_ms = 5000", "discovery_ms = 800"),
    ];
    let d = tempfile::tempdir().unwrap();
    let exp = experiment("missing_ext", "plant = zenoh{ name = \"gazebo_cart\" }");
    let r = run(&exp, d.path(), &edits);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("no simulator `gazebo_cart`")
            && r.stderr.contains("Writing a simulator")
            && !r.stderr.contains("hetbo sim gazebo_cart"),
        "{}",
        r.stderr
    );
    let d = tempfile::tempdir().unwrap();
    let exp = experiment("missing_builtin", "plant = zenoh{ name = \"pendulum\" }");
    let r = run(&exp, d.path(), &edits);
    assert!(!r.status.success());
    assert!(r.stderr.contains("hetbo sim pendulum"), "{}", r.stderr);
}
