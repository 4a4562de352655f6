//! An experiment's `zenoh{ options = {…} }` reach the simulator, across
//! processes: `hetbo run` sends them in describe and reset, a simulator
//! takes the ones it knows and refuses the others by name (the FMU bridge
//! sets FMU variables as start values; `hetbo sim` takes none). And a
//! plant whose state is not the rollout model's is refused naming both.

use crate::support::*;

use std::process::Command;
use std::time::Duration;

/// The pendulum experiment on `plant` with MPPI's model `model`, tiny.
fn experiment(tag: &str, plant: &str, model: &str) -> TempFile {
    experiment_copy(
        "pendulum",
        tag,
        &[
            (
                "plant = builtin(\"pendulum\", { init = \"random\" })",
                plant,
            ),
            ("model = \"pendulum\"", model),
            ("iterations = 20", "iterations = 2"),
            ("steps = 200", "steps = 3"),
            ("episodes = 3", "episodes = 1"),
            ("init = 5", "init = 2"),
        ],
    )
}

fn run(exp: &TempFile, ep: &str, dir: &std::path::Path) -> Finished {
    let cfg = pubsub_copy(
        dir,
        &[(
            "listen = [\"tcp/127.0.0.1:7447\"]",
            &format!("listen = [\"{ep}\"]"),
        )],
    );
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

/// fmu_bridge.py on models/fmu/pendulum.fmu connected to `ep`, ready (the
/// test fails, naming scripts/build_fmu.sh, when the FMU is not built).
fn fmu_bridge(ep: &str) -> Proc {
    let fmu = fmu_required("pendulum");
    // The venv of scripts/setup_venv.sh, or HETBO_PYTHON.
    let (p, line) = spawn_ready(
        Command::new(python())
            .current_dir(repo())
            .arg("scripts/sim/fmu_bridge.py")
            .arg("--fmu")
            .arg(&fmu)
            .args(["--connect", ep, "--listen", "tcp/127.0.0.1:0"]),
        "fmu_bridge.py",
        Duration::from_secs(60),
    );
    assert!(line.contains("\"instance\""), "not a ready line: {line:?}");
    p
}

#[test]
fn options_reach_the_fmu_bridge_and_unknown_ones_are_refused_by_name() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let _b = fmu_bridge(&ep);
    let d = tempfile::tempdir().unwrap();
    let good = experiment(
        "opt_good",
        "plant = zenoh{ name = \"pendulum\", options = { theta_init = 3.0 } }",
        "model = \"plant\"",
    );
    let r = run(&good, &ep, d.path());
    assert!(r.status.success(), "stderr: {}", r.stderr);
    let d = tempfile::tempdir().unwrap();
    let bad = experiment(
        "opt_bad",
        "plant = zenoh{ name = \"pendulum\", options = { thetta_init = 3.0 } }",
        "model = \"plant\"",
    );
    let r = run(&bad, &ep, d.path());
    assert!(!r.status.success(), "an unknown option was accepted");
    assert!(
        r.stderr.contains("thetta_init") && r.stderr.contains("no such variable"),
        "{}",
        r.stderr
    );
}

#[test]
fn a_plant_state_that_is_not_the_models_is_refused_naming_both_sides() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let _b = fmu_bridge(&ep);
    let d = tempfile::tempdir().unwrap();
    let exp = experiment(
        "opt_state",
        "plant = zenoh{ name = \"pendulum\" }",
        "model = \"pendulum\"",
    );
    let r = run(&exp, &ep, d.path());
    assert!(
        !r.status.success(),
        "an FMU handle state was fed to the built-in model"
    );
    for needle in [
        "(kind fmu) has a state of 3 values",
        "model = \"pendulum\" (built-in) takes a state of 2 values",
    ] {
        assert!(r.stderr.contains(needle), "`{needle}` not in: {}", r.stderr);
    }
}

#[test]
fn hetbo_sim_refuses_options_by_name() {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let _sim = spawn_sim_ready(&["pendulum", "--name", "opt_sim", "--connect", &ep]);
    let d = tempfile::tempdir().unwrap();
    let exp = experiment(
        "opt_sim",
        "plant = zenoh{ name = \"pendulum\", options = { gain = 2 } }",
        "model = \"pendulum\"",
    );
    let r = run(&exp, &ep, d.path());
    assert!(!r.status.success(), "hetbo sim accepted an option");
    assert!(
        r.stderr.contains("takes no options") && r.stderr.contains("gain"),
        "{}",
        r.stderr
    );
}
