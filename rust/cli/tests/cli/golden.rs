//! Episodes bit for bit against recorded ones: the journal of a short
//! seeded `hetbo run` on each plant kind (built-in in process, a `hetbo sim`
//! over Zenoh, and — in robot_run.rs — a robot), and the actions of
//! `hetbo episode`, compared with fixtures recorded by an earlier build of
//! hetbo. A change that moves a stream of random numbers (the controller's
//! noise, a plant's process noise, an initial state, an episode seed) or the
//! order of the episode loop changes some bit here.
//!
//! `HETBO_RECORD_GOLDEN=1` writes the fixtures instead of comparing.

use crate::support::*;

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn fixture(name: &str) -> PathBuf {
    repo().join(format!("rust/cli/tests/fixtures/golden/{name}.json"))
}

/// Compares `got` with the fixture `name`, or records it. Floats are kept
/// as their bit patterns so that the comparison is exact.
pub fn check_golden(name: &str, got: &Value) {
    let path = fixture(name);
    if std::env::var_os("HETBO_RECORD_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().expect("fixture dir")).expect("mkdir");
        let text = serde_json::to_string_pretty(got).expect("json") + "\n";
        std::fs::write(&path, text).expect("write fixture");
        return;
    }
    let want: Value =
        serde_json::from_str(&read(&path)).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if &want != got {
        let (w, g) = (want.as_array(), got.as_array());
        if let (Some(w), Some(g)) = (w, g) {
            for (i, (a, b)) in w.iter().zip(g).enumerate() {
                assert_eq!(a, b, "{name}: entry {i} differs from {}", path.display());
            }
            assert_eq!(w.len(), g.len(), "{name}: number of entries");
        }
        assert_eq!(&want, got, "{name}: differs from {}", path.display());
    }
}

/// The bits of a float, as hex.
pub fn bits(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

fn bits_of(v: &Value) -> Value {
    match v {
        Value::Array(a) => Value::Array(a.iter().map(bits_of).collect()),
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => json!(bits(f)),
            _ => v.clone(),
        },
        _ => v.clone(),
    }
}

/// The episodes of a run's journal that decide its results, in a fixed
/// order: who ran what (method, seed, iteration, re-evaluation, point,
/// replicate, episode seed), at which x, and what came back.
pub fn journal_golden(dir: &Path) -> Value {
    let mut eps: Vec<Value> = read(&dir.join("journal.jsonl"))
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["kind"] == "episode")
        .map(|v| {
            json!({
                "method": v["method"],
                "seed": v["seed"],
                "iter": v["iter"],
                "reeval": v["reeval"],
                "point": v["point"],
                "rep": v["rep"],
                "episode_seed": v["episode_seed"],
                "x": bits_of(&v["x"]),
                "return": bits_of(&v["return"]),
                "steps": v["steps"],
            })
        })
        .collect();
    eps.sort_by_key(|e| e.to_string());
    Value::Array(eps)
}

/// The pendulum experiment, small, with process noise so that the plant's
/// random numbers count; `plant` replaces the built-in plant.
fn experiment(tag: &str, plant: &str) -> TempFile {
    experiment_copy(
        "pendulum",
        tag,
        &[
            ("iterations = 20", "iterations = 3"),
            ("steps = 200", "steps = 30"),
            ("init = 5", "init = 2"),
            (
                "plant = builtin(\"pendulum\", { init = \"random\" })",
                plant,
            ),
        ],
    )
}

fn run(exp: &Path, out: &Path, extra: &[&str]) {
    let child = hetbo()
        .arg("run")
        .arg(exp)
        .args([
            "--method",
            "random,hetero",
            "--seeds",
            "2",
            "--reevaluate",
            "2",
        ])
        .args(["--workers", "2", "--plain", "--out"])
        .arg(out)
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn hetbo run");
    let f = hetbo_testkit::wait_output(child, Duration::from_secs(300));
    assert!(f.status.success(), "hetbo run failed: {}", f.stderr);
}

#[test]
fn builtin_plant_episodes_are_the_recorded_ones() {
    let exp = experiment(
        "golden_local",
        "plant = builtin(\"pendulum\", { init = \"random\", noise = 0.01 })",
    );
    let d = tempfile::tempdir().expect("tempdir");
    let out = d.path().join("run");
    run(&exp.0, &out, &[]);
    check_golden("run_builtin", &journal_golden(&out));
}

#[test]
fn lockstep_plant_episodes_are_the_recorded_ones() {
    let exp = experiment(
        "golden_lockstep",
        "plant = zenoh{ name = \"pendulum\", timeout = 5 }",
    );
    let d = tempfile::tempdir().expect("tempdir");
    let cfg = pubsub_copy(d.path(), &[("discovery_ms = 5000", "discovery_ms = 10000")]);
    let port = free_port();
    let listen = format!("tcp/127.0.0.1:{port}");
    let sims: Vec<Proc> = ["g0", "g1"]
        .iter()
        .map(|n| {
            spawn_sim_ready(&[
                "pendulum",
                "--name",
                n,
                "--seed",
                "1",
                "--noise",
                "0.01",
                "--config",
                cfg.to_str().expect("utf-8 path"),
                "--connect",
                &listen,
            ])
        })
        .collect();
    let out = d.path().join("run");
    run(
        &exp.0,
        &out,
        &[
            "--pubsub",
            cfg.to_str().expect("utf-8"),
            "--listen",
            &listen,
        ],
    );
    drop(sims);
    check_golden("run_lockstep", &journal_golden(&out));
}

fn episode(args: &[&str]) -> Value {
    let d = tempfile::tempdir().expect("tempdir");
    let file = d.path().join("actions.json");
    let child = hetbo()
        .arg("episode")
        .args(args)
        .arg("--actions")
        .arg(&file)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn hetbo episode");
    let f = hetbo_testkit::wait_output(child, Duration::from_secs(120));
    assert!(f.status.success(), "hetbo episode failed: {}", f.stderr);
    let v: Value = serde_json::from_str(&read(&file)).expect("actions json");
    json!({
        "init": bits_of(&v["init"]),
        "actions": bits_of(&v["actions"]),
        "states": bits_of(&v["states"]),
        "rewards": bits_of(&v["rewards"]),
        "return": bits_of(&v["return"]),
    })
}

#[test]
fn hetbo_episode_gives_the_recorded_actions() {
    let builtin = episode(&[
        "cartpole",
        "--steps",
        "25",
        "--rollouts",
        "64",
        "--horizon",
        "20",
        "--seed",
        "3",
        "--random-init",
    ]);
    let exp = experiment(
        "golden_episode",
        "plant = builtin(\"pendulum\", { init = \"random\", noise = 0.01 })",
    );
    let script = episode(&[
        exp.0.to_str().expect("utf-8"),
        "--cost",
        "script",
        "--steps",
        "20",
        "--seed",
        "5",
    ]);
    check_golden("episode", &json!([builtin, script]));
}
