//! Helpers of the `hetbo` binary's cross-process tests (the rest are
//! hetbo-testkit's).

use std::path::{Path, PathBuf};
use std::process::Command;

/// The venv's Python: a missing venv fails the test, naming
/// scripts/setup_venv.sh (or HETBO_PYTHON), rather than a spawn error.
pub use hetbo_testkit::python_required as python;
pub use hetbo_testkit::{
    fmu_required, free_port, read, repo, run_within, spawn_ready, Finished, Proc, TempFile,
};

/// The `hetbo` binary under test, run from the repository root.
pub fn hetbo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hetbo"));
    c.current_dir(repo());
    c
}

/// A copy of `scripts/experiments/<name>.lua` (inside scripts/ so that
/// `require` resolves) with each `(from, to)` replacement made; every `from`
/// must occur, so a changed experiment fails the test loudly.
pub fn experiment_copy(name: &str, tag: &str, edits: &[(&str, &str)]) -> TempFile {
    let mut s = read(&repo().join(format!("scripts/experiments/{name}.lua")));
    for (from, to) in edits {
        assert!(s.contains(from), "{name}.lua changed: no {from:?}");
        s = s.replace(from, to);
    }
    let p = repo().join(format!(
        "scripts/experiments/_{tag}_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, s).expect("write experiment copy");
    TempFile(p)
}

/// The pendulum experiment on `plant` (MPPI rolls out the built-in model),
/// shrunk to `iterations` points of `episodes` episodes of `steps` steps
/// and a design of 2.
pub fn small_pendulum(
    tag: &str,
    plant: &str,
    iterations: usize,
    episodes: usize,
    steps: usize,
) -> TempFile {
    experiment_copy(
        "pendulum",
        tag,
        &[
            (
                "plant = builtin(\"pendulum\", { init = \"random\" })",
                plant,
            ),
            ("iterations = 20", &format!("iterations = {iterations}")),
            ("steps = 200", &format!("steps = {steps}")),
            ("episodes = 3", &format!("episodes = {episodes}")),
            ("init = 5", "init = 2"),
        ],
    )
}

/// The committed pubsub.toml with each `(from, to)` replacement made (every
/// `from` must occur), written to `dir`.
pub fn pubsub_copy(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut s = read(&repo().join("pubsub.toml"));
    for (from, to) in edits {
        assert!(s.contains(from), "pubsub.toml changed: no {from:?}");
        s = s.replace(from, to);
    }
    let p = dir.join("pubsub.toml");
    std::fs::write(&p, s).expect("write pubsub.toml");
    p
}

/// Starts `hetbo sim <args>` and waits (at most 20 s) for its readiness line.
pub fn spawn_sim_ready(args: &[&str]) -> Proc {
    let (p, line) = hetbo_testkit::spawn_ready(
        hetbo().arg("sim").args(args),
        "hetbo sim",
        std::time::Duration::from_secs(20),
    );
    assert!(
        line.starts_with("serving "),
        "unexpected first line: {line:?}"
    );
    p
}
