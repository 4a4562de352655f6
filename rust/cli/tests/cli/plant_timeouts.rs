//! The query timeouts of a `zenoh{…}` plant, across processes: the
//! experiment's `zenoh{ timeout }` when it gives one, else the `--pubsub`
//! file's `[timeouts]`; a step past it is reported as the timeout it is.

use crate::support::*;

use std::time::Duration;

/// The pendulum experiment on an external plant (MPPI rolls out the
/// built-in model), a few short episodes.
fn experiment(tag: &str, plant: &str) -> TempFile {
    small_pendulum(tag, plant, 2, 1, 3)
}

/// Runs the experiment against a `hetbo sim pendulum` whose every step takes
/// 1.5 s, with `step_ms` in the pubsub file; returns what `hetbo run` said.
fn run_against_slow_sim(tag: &str, plant: &str, step_ms: u64) -> Finished {
    let d = tempfile::tempdir().unwrap();
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cfg = pubsub_copy(
        d.path(),
        &[
            ("step_ms = 2000", &format!("step_ms = {step_ms}")),
            ("connect_retry_max_ms = 1000", "connect_retry_max_ms = 200"),
            (
                "listen = [\"tcp/127.0.0.1:7447\"]",
                &format!("listen = [\"{ep}\"]"),
            ),
        ],
    );
    let exp = experiment(tag, plant);
    let _sim = spawn_sim_ready(&[
        "pendulum",
        "--name",
        tag,
        "--step-delay-ms",
        "1500",
        "--config",
        cfg.to_str().unwrap(),
        "--connect",
        &ep,
    ]);
    run_within(
        hetbo()
            .args(["run", exp.0.to_str().unwrap(), "--plain", "--seeds", "1"])
            .arg("--pubsub")
            .arg(&cfg)
            .arg("--out")
            .arg(d.path().join("run")),
        Duration::from_secs(60),
    )
}

#[test]
fn pubsub_step_timeout_holds_for_a_zenoh_plant_without_its_own() {
    let r = run_against_slow_sim("pt_file", "plant = zenoh{ name = \"pendulum\" }", 600);
    assert!(!r.status.success(), "a 1.5 s step passed a 600 ms step_ms");
    assert!(
        r.stderr
            .contains("no simulator answered on hetbo/sim/pendulum/pt_file/step within 600 ms"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("malformed reply"), "{}", r.stderr);
}

#[test]
fn the_experiments_zenoh_timeout_wins_over_the_pubsub_file() {
    let r = run_against_slow_sim(
        "pt_script",
        "plant = zenoh{ name = \"pendulum\", timeout = 0.7 }",
        5000,
    );
    assert!(!r.status.success(), "a 1.5 s step passed a 0.7 s timeout");
    assert!(
        r.stderr
            .contains("no simulator answered on hetbo/sim/pendulum/pt_script/step within 700 ms"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("malformed reply"), "{}", r.stderr);
}
