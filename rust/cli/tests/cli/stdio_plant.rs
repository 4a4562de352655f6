//! `plant("stdio", { command = … })`, the registered plant kind of one file
//! (rust/runner/src/plants/stdio.rs), across real processes: MuJoCo's
//! pendulum over standard input and output (scripts/sim/stdio_mujoco.py)
//! runs the built-in pendulum's episodes, and a process that exits, says
//! nonsense or stays silent stops the run with an error naming it.

use crate::support::*;

use std::path::{Path, PathBuf};
use std::time::Duration;

/// The pendulum experiment on `plant`: 3 points of 2 episodes of 40 steps.
fn experiment(tag: &str, plant: &str) -> TempFile {
    small_pendulum(tag, plant, 3, 2, 40)
}

fn run(exp: &TempFile, out: &Path) -> Finished {
    run_within(
        hetbo()
            .args(["run", exp.0.to_str().unwrap(), "--plain", "--seeds", "1"])
            .arg("--out")
            .arg(out),
        Duration::from_secs(120),
    )
}

/// The returns of a run's journal, in journal order.
fn returns(run: &Path) -> Vec<f64> {
    read(&run.join("journal.jsonl"))
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|e| e["kind"] == "episode")
        .map(|e| e["return"].as_f64().expect("a return"))
        .collect()
}

/// The stdio command of MuJoCo's pendulum from hanging still.
fn mujoco_command() -> String {
    format!(
        "{} {} {} --nominal",
        python().display(),
        repo().join("scripts/sim/stdio_mujoco.py").display(),
        repo().join("models/pendulum.xml").display()
    )
}

#[test]
fn mujocos_pendulum_over_stdio_runs_the_builtin_pendulums_episodes() {
    let d = tempfile::tempdir().unwrap();
    let builtin = experiment(
        "stdio_ref",
        "plant = builtin(\"pendulum\", { init = \"nominal\" })",
    );
    let r = run(&builtin, &d.path().join("builtin"));
    assert!(r.status.success(), "stderr: {}", r.stderr);
    let stdio = experiment(
        "stdio_mj",
        &format!(
            "plant = plant(\"stdio\", {{ command = \"{}\" }})",
            mujoco_command()
        ),
    );
    let r = run(&stdio, &d.path().join("stdio"));
    assert!(r.status.success(), "stderr: {}", r.stderr);
    let (a, b) = (
        returns(&d.path().join("builtin")),
        returns(&d.path().join("stdio")),
    );
    assert_eq!(a.len(), 6, "3 points × 2 episodes");
    assert_eq!(a.len(), b.len());
    // Two implementations of the same physics (models/pendulum.xml: MuJoCo's
    // semi-implicit Euler is the built-in scheme), the same MPPI seeds: the
    // same returns up to rounding, while |θ̇| stays under the built-in clip.
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x - y).abs() <= 1e-6 * x.abs().max(1.0),
            "built-in {a:?}\nstdio    {b:?}"
        );
    }
    let journal = read(&d.path().join("stdio/journal.jsonl"));
    assert!(
        journal.contains("stdio:"),
        "the plant is named in the journal"
    );
}

/// An executable shell script `body` in `dir`.
fn script(dir: &Path, name: &str, body: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

const DESCRIBE: &str = "read l; echo '{\"obs_dim\":2,\"action_dim\":1,\"state_dim\":2}'";

#[test]
fn a_process_that_exits_says_nonsense_or_stays_silent_stops_the_run_naming_it() {
    let d = tempfile::tempdir().unwrap();
    let cases = [
        (
            "exits",
            script(
                d.path(),
                "exits.sh",
                "echo 'no licence for this simulator' >&2; exit 3",
            ),
            "",
            vec!["describe", "exited", "no licence for this simulator"],
        ),
        (
            "nonsense",
            script(
                d.path(),
                "nonsense.sh",
                &format!("{DESCRIBE}; read l; echo 'state: 1 2'; sleep 30"),
            ),
            "",
            vec!["reset: the reply is not JSON", "state: 1 2"],
        ),
        (
            "short",
            script(
                d.path(),
                "short.sh",
                &format!("{DESCRIBE}; read l; echo '{{\"state\":[1]}}'; sleep 30"),
            ),
            "",
            vec!["reset: `state` must be 2 finite numbers, got [1]"],
        ),
        (
            "refuses",
            script(
                d.path(),
                "refuses.sh",
                &format!(
                    "{DESCRIBE}; read l; echo '{{\"error\":\"seed out of range\"}}'; sleep 30"
                ),
            ),
            "",
            vec!["reset: the plant answered with an error: seed out of range"],
        ),
        (
            "silent",
            script(d.path(), "silent.sh", "sleep 30"),
            ", timeout = 0.5",
            vec!["describe: no reply within 0.5 s"],
        ),
    ];
    for (tag, cmd, extra, want) in cases {
        let exp = experiment(
            &format!("stdio_{tag}"),
            &format!(
                "plant = plant(\"stdio\", {{ command = \"{}\"{extra} }})",
                cmd.display()
            ),
        );
        let r = run(&exp, &d.path().join(tag));
        assert!(!r.status.success(), "{tag}: the run succeeded");
        // A refused episode stops the run at once: no worker waits out the
        // 10 s timeout on a next reset the process never answers.
        assert!(r.took < Duration::from_secs(8), "{tag}: took {:?}", r.took);
        for w in want {
            assert!(r.stderr.contains(w), "{tag}: no {w:?} in:\n{}", r.stderr);
        }
        assert!(
            r.stderr.contains(&format!("stdio:{}", cmd.display())),
            "{tag}: the plant is not named:\n{}",
            r.stderr
        );
    }
}

#[test]
fn check_names_an_unknown_kind_and_option_at_the_scripts_line() {
    let cases = [
        (
            "plant = plant(\"stdoi\", { command = \"sh\" })",
            "no plant kind `stdoi`; did you mean `stdio`?",
        ),
        (
            "plant = plant(\"stdio\", { comand = \"sh\" })",
            "plant(\"stdio\", { comand = … }): unknown option; did you mean `command`?",
        ),
        (
            "plant = plant(\"stdio\", { command = \"./no/such/simulator\" })",
            "`./no/such/simulator` is not a file here (",
        ),
        (
            "plant = plant(\"stdio\", { command = \"sh\", timeout = -1 })",
            "timeout = … }): expected a number > 0",
        ),
    ];
    for (plant, want) in cases {
        let exp = experiment("stdio_check", plant);
        let r = run_within(
            hetbo().args(["check", exp.0.to_str().unwrap()]),
            Duration::from_secs(60),
        );
        assert!(!r.status.success(), "{plant}: check passed");
        let all = format!("{}{}", r.stdout, r.stderr);
        assert!(all.contains(want), "{plant}: no {want:?} in:\n{all}");
        // The line of `plant = …` in the experiment copy.
        let line = read(&exp.0)
            .lines()
            .position(|l| l.contains("plant = plant("))
            .expect("the plant line")
            + 1;
        let file = exp.0.file_name().unwrap().to_string_lossy().to_string();
        assert!(
            all.contains(&format!("{file}:{line}")),
            "{plant}: no {file}:{line} in:\n{all}"
        );
    }
    // A good one passes the check without starting the process.
    let exp = experiment(
        "stdio_check_ok",
        &format!(
            "plant = plant(\"stdio\", {{ command = \"{}\" }})",
            mujoco_command()
        ),
    );
    let r = run_within(
        hetbo().args(["check", exp.0.to_str().unwrap()]),
        Duration::from_secs(60),
    );
    assert!(r.status.success(), "{}{}", r.stdout, r.stderr);
}
