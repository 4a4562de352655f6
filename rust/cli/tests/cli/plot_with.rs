//! `hetbo plot <run> --with <run>`: one comparison figure of the methods of
//! runs made on the same episodes (methods added later), refused, naming
//! the field, for runs that are not.

use crate::support::*;

use std::path::Path;
use std::time::Duration;

/// pendulum-paper.lua, small: 6 iterations of 2 episodes of 100 steps.
fn experiment(tag: &str, extra: &[(&str, &str)]) -> TempFile {
    let mut edits = vec![
        ("iterations = 20", "iterations = 6"),
        ("episodes = 3", "episodes = 2"),
        ("steps = 200", "steps = 100"),
    ];
    edits.extend_from_slice(extra);
    experiment_copy("pendulum-paper", tag, &edits)
}

/// `hetbo run <exp> --method <m> --seeds <n> --reevaluate 2 --out <out>`.
fn run(exp: &TempFile, method: &str, seeds: &str, out: &Path) {
    let f = run_within(
        hetbo().args([
            "run",
            exp.0.to_str().unwrap(),
            "--method",
            method,
            "--seeds",
            seeds,
            "--reevaluate",
            "2",
            "--plain",
            "--out",
            out.to_str().unwrap(),
        ]),
        Duration::from_secs(120),
    );
    assert!(f.status.success(), "hetbo run {method}: {}", f.stderr);
}

/// `hetbo plot <a> --with <b> --out <out>`: (success, stdout, stderr).
fn plot_with(a: &Path, b: &Path, out: &Path) -> (bool, String, String) {
    let f = run_within(
        hetbo().args([
            "plot",
            a.to_str().unwrap(),
            "--with",
            b.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        Duration::from_secs(60),
    );
    (f.status.success(), f.stdout, f.stderr)
}

#[test]
fn runs_on_the_same_episodes_share_one_comparison_figure() {
    let dir = tempfile::tempdir().expect("temp dir");
    let exp = experiment("plot_with", &[]);
    let (homo, random) = (dir.path().join("homo"), dir.path().join("random"));
    run(&exp, "bo_homo", "2", &homo);
    run(&exp, "random", "2", &random);
    let out = dir.path().join("both");
    let (ok, stdout, stderr) = plot_with(&homo, &random, &out);
    assert!(ok, "plot --with failed: {stderr}");
    for f in ["comparison.svg", "comparison.png"] {
        assert!(out.join(f).is_file(), "{f} missing; stdout: {stdout}");
    }
    // Both runs' methods are in the figure, with the re-evaluated panel.
    let svg = read(&out.join("comparison.svg"));
    for needle in ["bo_homo", "random", "re-evaluated recommendation"] {
        assert!(svg.contains(needle), "`{needle}` not in comparison.svg");
    }

    // Other seeds: another protocol.
    let three = dir.path().join("three");
    run(&exp, "cmaes", "3", &three);
    let (ok, _, stderr) = plot_with(&homo, &three, &dir.path().join("x"));
    assert!(!ok, "runs with other seeds were merged");
    assert!(stderr.contains("seeds: 2 against 3"), "{stderr}");

    // A method in both runs.
    let again = dir.path().join("again");
    run(&exp, "bo_homo", "2", &again);
    let (ok, _, stderr) = plot_with(&homo, &again, &dir.path().join("y"));
    assert!(!ok, "a method in two runs was merged");
    assert!(
        stderr.contains("`bo_homo` is in two of the runs"),
        "{stderr}"
    );

    // The same protocol on other episodes (a noisier plant): the start
    // point's returns differ.
    let noisy = experiment(
        "plot_with_noisy",
        &[(
            "builtin(\"pendulum\", { init = \"random\" })",
            "builtin(\"pendulum\", { init = \"random\", noise = 0.05 })",
        )],
    );
    let other = dir.path().join("other");
    run(&noisy, "random", "2", &other);
    let (ok, _, stderr) = plot_with(&homo, &other, &dir.path().join("z"));
    assert!(!ok, "runs on other episodes were merged");
    assert!(
        stderr.contains("the start point's mean return differs"),
        "{stderr}"
    );
}
