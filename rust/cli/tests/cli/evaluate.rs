//! `hetbo evaluate` serves the very episodes `hetbo run` runs: same plant,
//! same controller, same episode seeds, so an outside optimiser driving it
//! is compared with hetbo's methods on common random numbers.

use crate::support::*;

use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::process::{ChildStdin, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A small copy of the pendulum experiment inside scripts/ (so `require` works).
fn small_experiment(tag: &str) -> TempFile {
    let src = std::fs::read_to_string(repo().join("scripts/experiments/pendulum.lua"))
        .expect("pendulum.lua");
    let s = src
        .replace("iterations = 20", "iterations = 3")
        .replace("steps = 200", "steps = 30")
        .replace("episodes = 3", "episodes = 2")
        .replace("init = 5", "init = 2");
    let p = repo().join(format!(
        "scripts/experiments/_eval_{tag}_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, s).expect("write experiment");
    TempFile(p)
}

/// A running `hetbo evaluate`: requests in, reply lines out, each wait bounded.
struct Server {
    proc: Proc,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
}

impl Server {
    fn start(exp: &std::path::Path) -> Self {
        let mut child = hetbo()
            .arg("evaluate")
            .arg(exp)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn hetbo evaluate");
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().expect("stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(stdout).lines() {
                let Ok(l) = l else { break };
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Self {
            proc: Proc(child),
            stdin,
            lines,
        }
    }

    fn ask_raw(&mut self, line: &str) -> Value {
        let w = self.stdin.as_mut().expect("stdin open");
        writeln!(w, "{line}").expect("write request");
        w.flush().expect("flush request");
        let reply = self
            .lines
            .recv_timeout(Duration::from_secs(120))
            .unwrap_or_else(|e| panic!("no reply to {line}: {e}"));
        serde_json::from_str(&reply).unwrap_or_else(|e| panic!("reply {reply}: {e}"))
    }

    fn ask(&mut self, req: &Value) -> Value {
        self.ask_raw(&req.to_string())
    }

    /// Closes stdin and waits (bounded) for the exit status.
    fn finish(mut self) -> std::process::ExitStatus {
        drop(self.stdin.take());
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.proc.0.try_wait().expect("try_wait") {
                return st;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "hetbo evaluate did not exit at the end of its input"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|e| e.as_f64().unwrap())
        .collect()
}

#[test]
fn evaluate_serves_the_episodes_of_a_run() {
    let exp = small_experiment("run");
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = hetbo()
        .args(["run"])
        .arg(&exp.0)
        .args(["--method", "random", "--seeds", "2", "--reevaluate", "2"])
        .args(["--plain", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The run's episodes, by (seed, iteration or re-evaluation checkpoint):
    // x and (rep, return, steps).
    type Eps = (Vec<f64>, Vec<(u64, f64, u64)>);
    let mut runs: BTreeMap<(u64, u64, Option<u64>), Eps> = BTreeMap::new();
    for l in read(&out.join("journal.jsonl")).lines() {
        let v: Value = serde_json::from_str(l).unwrap();
        if v["kind"] != "episode" {
            continue;
        }
        assert_eq!(v["point"], 0);
        let key = (
            v["seed"].as_u64().unwrap(),
            v["iter"].as_u64().unwrap(),
            v["reeval"].as_u64(),
        );
        let e = runs
            .entry(key)
            .or_insert_with(|| (floats(&v["x"]), Vec::new()));
        assert_eq!(e.0, floats(&v["x"]));
        e.1.push((
            v["rep"].as_u64().unwrap(),
            v["return"].as_f64().unwrap(),
            v["steps"].as_u64().unwrap(),
        ));
    }
    assert_eq!(
        runs.len(),
        2 * 3 + 2,
        "2 seeds × (3 iterations + a re-evaluation after the last)"
    );

    let mut srv = Server::start(&exp.0);
    let desc = srv.ask(&json!({"describe": true}));
    assert_eq!(desc["seed"], 1, "{desc}");
    assert_eq!(desc["iterations"], 3, "{desc}");
    assert_eq!(desc["episodes"], 2, "{desc}");
    assert_eq!(desc["dims"][0]["name"], "lambda", "{desc}");
    assert_eq!(desc["dims"][1]["hi"], 3.0, "{desc}");

    // Bit-identical returns for the run's (x, seed index, iteration) and
    // for its re-evaluations (x, seed index, checkpoint).
    for ((s, i, c), (x, mut eps)) in runs {
        eps.sort_by_key(|e| e.0);
        let r = match c {
            None => srv.ask(&json!({"x": x, "seed_index": s, "iter": i, "episodes": eps.len()})),
            Some(c) => {
                srv.ask(&json!({"x": x, "seed_index": s, "reeval": c, "episodes": eps.len()}))
            }
        };
        let want: Vec<f64> = eps.iter().map(|e| e.1).collect();
        let steps: Vec<u64> = eps.iter().map(|e| e.2).collect();
        assert_eq!(
            floats(&r["returns"]),
            want,
            "seed {s} iteration {i} {c:?}: {r}"
        );
        let got_steps: Vec<u64> = r["steps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(got_steps, steps, "seed {s} iteration {i} {c:?}");
    }

    // A bad request gets an error line naming the problem; serving goes on.
    let bad = srv.ask(&json!({"x": [0.5, 9.0], "seed_index": 0, "iter": 0, "episodes": 1}));
    let msg = bad["error"].as_str().unwrap_or_else(|| panic!("{bad}"));
    assert!(
        msg.contains("sigma = 9") && msg.contains("outside"),
        "{msg}"
    );
    let bad = srv.ask(&json!({"x": [0.5], "seed_index": 0, "iter": 0, "episodes": 1}));
    assert!(
        bad["error"].as_str().unwrap().contains("1 value(s)"),
        "{bad}"
    );
    let bad = srv.ask_raw("{\"x\": [0.5, 1.0], \"seed_index\": 0");
    assert!(bad["error"].as_str().unwrap().contains("JSON"), "{bad}");
    let bad = srv.ask(&json!({"x": [0.5, 1.0], "seed_index": 0, "episodes": 1}));
    assert!(bad["error"].as_str().unwrap().contains("iter"), "{bad}");

    // Re-evaluation episodes: repeatable, and not the run's episodes.
    let q = json!({"x": [0.5, 1.0], "seed_index": 0, "reeval": 3, "episodes": 2});
    let a = srv.ask(&q);
    assert_eq!(floats(&a["returns"]).len(), 2, "{a}");
    assert_eq!(srv.ask(&q)["returns"], a["returns"]);
    // The same episodes at every checkpoint: only the recommendation moves
    // a seed's re-evaluated curve.
    let later = srv.ask(&json!({"x": [0.5, 1.0], "seed_index": 0, "reeval": 9, "episodes": 2}));
    assert_eq!(later["returns"], a["returns"]);
    let other = srv.ask(&json!({"x": [0.5, 1.0], "seed_index": 1, "reeval": 3, "episodes": 2}));
    assert_ne!(other["returns"], a["returns"]);
    let run = srv.ask(&json!({"x": [0.5, 1.0], "seed_index": 0, "iter": 3, "episodes": 2}));
    assert_ne!(run["returns"], a["returns"]);

    let st = srv.finish();
    assert!(st.success(), "exit status {st}");
}

#[test]
fn evaluate_fails_cleanly_on_a_broken_experiment() {
    let p = repo().join(format!(
        "scripts/experiments/_eval_broken_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, "local x = nil + 1\n").unwrap();
    let _cleanup = TempFile(p.clone());
    let o = hetbo()
        .arg("evaluate")
        .arg(&p)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(o.stdout.is_empty(), "no reply lines");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("_eval_broken"), "names the file: {err}");
}

/// Tuned task parameters reach MPPI's cost and leave the return alone:
/// `cartpole_weights.lua` at its default weights runs `cartpole.lua`'s
/// episodes bit for bit, and at w_angle = 100 those of a task whose reward
/// weighs the angle by 100 and whose score is the paper's reward.
#[test]
fn tuned_task_parameters_reach_the_cost_and_the_score_is_the_return() {
    let ask = |exp: &std::path::Path, x: Value| {
        let mut s = Server::start(exp);
        let r = s.ask(&json!({"x": x, "seed_index": 3, "iter": 7, "episodes": 3}));
        assert!(s.finish().success(), "{}", exp.display());
        assert!(r.get("error").is_none(), "{}: {r}", exp.display());
        r["returns"].clone()
    };
    let exps = repo().join("scripts/experiments");
    let plain = ask(&exps.join("cartpole.lua"), json!([0.3, 1.5]));
    let weights = exps.join("cartpole_weights.lua");
    assert_eq!(ask(&weights, json!([0.3, 1.5, 500.0, 1.0])), plain);

    // The same task written with the weight 100 in the reward.
    let id = std::process::id();
    let task = std::fs::read_to_string(repo().join("scripts/tasks/cartpole_weights.lua"))
        .expect("task")
        .replace("params = { w_pos = 1, w_angle = 500, w_vel = 1, w_omega = 1 },\n", "")
        .replace(
            "-(p.w_pos * s[1] * s[1] + p.w_angle * st * st + p.w_vel * s[2] * s[2] + p.w_omega * s[4] * s[4])",
            "-(s[1] * s[1] + 100 * st * st + s[2] * s[2] + s[4] * s[4])",
        )
        .replace("reward = function(s, a, t, p)", "reward = function(s, a, t)");
    let task_file = TempFile(repo().join(format!("scripts/tasks/_w100_{id}.lua")));
    std::fs::write(&task_file.0, task).expect("write task");
    let exp = std::fs::read_to_string(exps.join("cartpole.lua"))
        .expect("experiment")
        .replace(
            "require(\"tasks.cartpole\")",
            &format!("require(\"tasks._w100_{id}\")"),
        );
    let exp_file = TempFile(exps.join(format!("_w100_{id}.lua")));
    std::fs::write(&exp_file.0, exp).expect("write experiment");
    let fixed = ask(&exp_file.0, json!([0.3, 1.5]));
    let tuned = ask(&weights, json!([0.3, 1.5, 100.0, 1.0]));
    assert_eq!(tuned, fixed);
    // and the weight changed the episodes.
    assert_ne!(tuned, plain);
}
