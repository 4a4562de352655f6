//! `hetbo run --first-seed K --seeds N` runs seeds K … K+N−1 exactly as a
//! run of seeds from 0 runs them: the same proposals, episodes and
//! re-evaluations, so a long comparison can be run in parts.

use crate::support::*;

use serde_json::Value;
use std::path::Path;
use std::time::Duration;

/// pendulum-paper.lua, small: 6 iterations of 2 episodes of 100 steps.
fn experiment() -> TempFile {
    experiment_copy(
        "pendulum-paper",
        "seed_ranges",
        &[
            ("iterations = 20", "iterations = 6"),
            ("episodes = 3", "episodes = 2"),
            ("steps = 200", "steps = 100"),
        ],
    )
}

fn run(exp: &TempFile, seeds: &[&str], out: &Path) -> Value {
    let mut args = vec![
        "run",
        exp.0.to_str().unwrap(),
        "--method",
        "bo_hetero,random",
        "--reevaluate",
        "2",
        "--plain",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(seeds);
    let f = run_within(hetbo().args(&args), Duration::from_secs(180));
    assert!(f.status.success(), "hetbo run {seeds:?}: {}", f.stderr);
    serde_json::from_str(&read(&out.join("summary.json"))).expect("summary.json")
}

#[test]
fn a_range_of_seeds_runs_them_as_the_whole_run_does() {
    let dir = tempfile::tempdir().expect("temp dir");
    let exp = experiment();
    let whole = run(&exp, &["--seeds", "3"], &dir.path().join("whole"));
    let part = run(
        &exp,
        &["--first-seed", "1", "--seeds", "2"],
        &dir.path().join("part"),
    );
    for (w, p) in whole["methods"]
        .as_array()
        .unwrap()
        .iter()
        .zip(part["methods"].as_array().unwrap())
    {
        assert_eq!(w["method"], p["method"]);
        // Seeds 1 and 2: the same best point and return, bit for bit.
        let seeds = |m: &Value| m["seeds"].as_array().unwrap().clone();
        assert_eq!(seeds(w)[1..], seeds(p)[..], "{}", w["method"]);
        assert_eq!(p["seeds"][0]["seed"], 1);
        // The re-evaluations of those seeds, checkpoint by checkpoint.
        let (wr, pr) = (
            w["reevaluated"].as_array().unwrap(),
            p["reevaluated"].as_array().unwrap(),
        );
        assert_eq!(wr.len(), pr.len());
        for (a, b) in wr.iter().zip(pr) {
            assert_eq!(a["checkpoint"], b["checkpoint"]);
            assert_eq!(b["seeds"], 2);
            assert_eq!(
                a["per_seed"].as_array().unwrap()[1..],
                b["per_seed"].as_array().unwrap()[..]
            );
        }
    }
    // The journal says which seeds a part holds.
    let journal = read(&dir.path().join("part").join("journal.jsonl"));
    assert!(
        journal.contains("\"first_seed\":1"),
        "first_seed not journalled"
    );
}
