//! End to end, across processes: the `hetbo` binary tunes MPPI on
//! `scripts/sim/robot_sim.py` (MuJoCo skid-steer, ROS 2 CDR over Zenoh) on
//! the accelerated lockstep clock, with a small copy of
//! `scripts/experiments/robot_circle.lua` (BO-hetero with explicit RQ
//! feature centres against BO-homo). A robot that dies mid-run stops the run
//! with a clear error, keeps the journal, and `hetbo resume` finishes it.
//!
//! Python: `HETBO_PYTHON`, else the repository's `.venv/bin/python`
//! (`scripts/setup_venv.sh`). Loopback only, a free port per test, a timeout
//! on every wait.

mod support;
use support::*;

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

fn python() -> PathBuf {
    if let Ok(p) = std::env::var("HETBO_PYTHON") {
        return PathBuf::from(p);
    }
    let p = repo().join(".venv/bin/python");
    assert!(
        p.exists(),
        "robot tests need the Python venv with eclipse-zenoh and mujoco: run scripts/setup_venv.sh (or set HETBO_PYTHON); {} is missing",
        p.display()
    );
    p
}

/// robot_sim.py as a child process, with its JSON event lines.
struct Sim {
    child: Child,
    events: Receiver<Value>,
    log: Vec<Value>,
}

impl Sim {
    fn start(port: u16, extra: &[&str]) -> Sim {
        let mut child = Command::new(python())
            .arg(repo().join("scripts/sim/robot_sim.py"))
            .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
            .args([
                "--clock",
                "lockstep",
                "--period",
                "0.02",
                "--max-wall",
                "300",
            ])
            // The lockstep clock waits for commands; a loaded machine must
            // not trip the robot's own watchdog between two of them.
            .args(["--cmd-timeout", "5"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn robot_sim.py");
        let out = child.stdout.take().expect("stdout");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(|l| l.ok()) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    if tx.send(v).is_err() {
                        break;
                    }
                }
            }
        });
        let mut sim = Sim {
            child,
            events: rx,
            log: Vec::new(),
        };
        assert!(
            sim.wait_for(Duration::from_secs(60), |v| v["event"] == "ready"),
            "robot_sim.py did not become ready within 60 s"
        );
        sim
    }

    fn wait_for(&mut self, timeout: Duration, pred: impl Fn(&Value) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => {
                    let hit = pred(&v);
                    self.log.push(v);
                    if hit {
                        return true;
                    }
                }
                Err(_) => return false,
            }
        }
    }

    fn count(&self, name: &str) -> usize {
        self.log.iter().filter(|v| v["event"] == name).count()
    }

    fn last_cmd(&self) -> Option<(f64, f64)> {
        self.log
            .iter()
            .rev()
            .find(|v| v["event"] == "cmd")
            .and_then(|v| Some((v["v"].as_f64()?, v["w"].as_f64()?)))
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A run directory with a small robot experiment under `scripts/` (so
/// `require("tasks.robot_circle")` resolves) and a pubsub.toml that connects
/// to the simulator on `port` and listens nowhere.
struct Setup {
    _dir: tempfile::TempDir,
    experiment: PathBuf,
    pubsub: PathBuf,
    out: PathBuf,
}

/// [`setup_with`] with a one-second state timeout: a loaded machine must
/// not trip it between two lockstep commands.
fn setup(port: u16, iterations: usize, steps: usize) -> Setup {
    setup_with(port, iterations, steps, "state_timeout = 1.0\n")
}

/// A run directory whose pubsub.toml's `[robot]` table has `robot_extra`.
fn setup_with(port: u16, iterations: usize, steps: usize, robot_extra: &str) -> Setup {
    let dir = tempfile::tempdir().expect("temp dir");
    let scripts = dir.path().join("scripts");
    std::fs::create_dir_all(scripts.join("tasks")).expect("mkdir");
    std::fs::create_dir_all(scripts.join("experiments")).expect("mkdir");
    std::fs::copy(
        repo().join("scripts/tasks/robot_circle.lua"),
        scripts.join("tasks/robot_circle.lua"),
    )
    .expect("copy task");
    let src = std::fs::read_to_string(repo().join("scripts/experiments/robot_circle.lua"))
        .expect("robot_circle.lua");
    let small = src
        .replace("iterations = 20", &format!("iterations = {iterations}"))
        .replace("steps = 1000", &format!("steps = {steps}"))
        .replace("trials = 3", "trials = 1")
        // A shorter horizon keeps the debug build's MPPI quick.
        .replace("horizon = 400", "horizon = 60");
    assert_ne!(small, src, "robot_circle.lua changed shape");
    let experiment = scripts.join("experiments/robot_small.lua");
    std::fs::write(&experiment, small).expect("write experiment");
    let base = std::fs::read_to_string(repo().join("pubsub.toml")).expect("pubsub.toml");
    // The runtime listens nowhere and connects to the simulator.
    let listen = "listen = [\"tcp/127.0.0.1:7447\"]";
    let connect = "# The runtime connects to nobody by default.\nconnect = []";
    assert!(
        base.matches(listen).count() == 1 && base.matches(connect).count() == 1,
        "pubsub.toml's [session.runtime] changed shape"
    );
    let conf = base
        .replace(listen, "listen = []")
        .replace(connect, &format!("connect = [\"tcp/127.0.0.1:{port}\"]"))
        + "\n[robot]\nclock = \"lockstep\"\nstart = \"query\"\nstart_timeout = 10.0\n"
        + robot_extra;
    let pubsub = dir.path().join("pubsub.toml");
    std::fs::write(&pubsub, conf).expect("write pubsub.toml");
    let out = dir.path().join("run");
    Setup {
        _dir: dir,
        experiment,
        pubsub,
        out,
    }
}

fn hetbo(args: &[&str], s: &Setup) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hetbo"));
    c.current_dir(repo())
        .args(args)
        .arg("--pubsub")
        .arg(&s.pubsub)
        .arg("--plain")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// `hetbo run <experiment> <extra> --out <out>`, started.
fn hetbo_run(s: &Setup, extra: &[&str]) -> Child {
    let (exp, out) = (s.experiment.to_str().unwrap(), s.out.to_str().unwrap());
    let mut args = vec!["run", exp];
    args.extend_from_slice(extra);
    args.extend(["--out", out]);
    hetbo(&args, s).spawn().expect("spawn hetbo")
}

/// Waits for a child with a deadline; kills it at the deadline.
fn wait_output(mut child: Child, timeout: Duration) -> (bool, String, String) {
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait().expect("try_wait") {
            Some(_) => break,
            None if Instant::now() >= deadline => {
                let _ = child.kill();
                let o = child.wait_with_output().expect("output");
                panic!(
                    "hetbo did not finish within {timeout:?}; stdout: {} stderr: {}",
                    String::from_utf8_lossy(&o.stdout),
                    String::from_utf8_lossy(&o.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(50)),
        }
    }
    let o = child.wait_with_output().expect("output");
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn journal_episodes(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["kind"] == "episode")
        .collect()
}

fn ret_of(e: &Value) -> f64 {
    e["return"].as_f64().unwrap_or(f64::NAN)
}

#[test]
fn robot_run_completes_against_robot_sim() {
    let port = free_port();
    let mut sim = Sim::start(port, &[]);
    let s = setup(port, 3, 100);
    let child = hetbo_run(&s, &[]);
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(240));
    assert!(ok, "hetbo run failed; stdout: {stdout}\nstderr: {stderr}");
    for f in [
        "journal.jsonl",
        "observations.csv",
        "summary.json",
        "best_so_far.svg",
        "best_so_far.png",
    ] {
        assert!(s.out.join(f).is_file(), "{f} missing; stdout: {stdout}");
    }
    // 2 methods × 1 trial × 3 iterations × 1 episode of 100 steps.
    let eps = journal_episodes(&s.out);
    assert_eq!(eps.len(), 6, "{eps:?}");
    for e in &eps {
        let ret = ret_of(e);
        // Per step the cost √(d² + (v_r − v)²) is > 0 and, with the robot
        // within 2 m of the circle and |v| ≤ 1, below 3: −300 < g < 0.
        assert!(ret < 0.0 && ret > -300.0, "return {ret} of {e}");
    }
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(s.out.join("summary.json")).unwrap())
            .expect("summary.json");
    assert_eq!(summary["methods"].as_array().map(|m| m.len()), Some(2));
    // The robot was reset for every episode and left stopped.
    sim.wait_for(Duration::from_millis(500), |_| false);
    assert_eq!(sim.count("reset"), 6, "resets: {:?}", sim.count("reset"));
    assert_eq!(sim.last_cmd(), Some((0.0, 0.0)));
    assert_eq!(sim.count("error"), 0, "robot_sim errors: {:?}", sim.log);
}

#[test]
fn killed_robot_stops_the_run_with_a_clear_error_and_resume_finishes_it() {
    let port = free_port();
    let mut sim = Sim::start(port, &[]);
    let s = setup(port, 4, 100);
    let child = hetbo_run(&s, &[]);
    // Let two episodes finish, then kill the robot in the third.
    assert!(
        sim.wait_for(Duration::from_secs(120), {
            let n = std::cell::Cell::new(0);
            move |v| {
                if v["event"] == "reset" {
                    n.set(n.get() + 1);
                }
                n.get() >= 3
            }
        }),
        "robot_sim saw no third reset"
    );
    sim.wait_for(Duration::from_millis(200), |_| false);
    sim.kill();
    let killed = Instant::now();
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(60));
    let took = killed.elapsed();
    assert!(
        !ok,
        "hetbo run succeeded without its robot; stdout: {stdout}"
    );
    // state_timeout is pubsub.toml's [robot] state_timeout = 1.0.
    assert!(
        took < Duration::from_secs(20),
        "hetbo took {took:?} to notice"
    );
    for needle in ["no odometry", "zero cmd_vel", "hetbo resume", "skid_steer"] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
    let kept = journal_episodes(&s.out);
    assert!(
        kept.len() >= 2 && kept.len() < 8,
        "journal after the kill: {kept:?}"
    );

    // A fresh robot on the same port: resume finishes the run.
    let mut sim2 = Sim::start(port, &[]);
    let child = hetbo(&["resume", s.out.to_str().unwrap()], &s)
        .spawn()
        .expect("spawn hetbo resume");
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(240));
    assert!(
        ok,
        "hetbo resume failed; stdout: {stdout}\nstderr: {stderr}"
    );
    let eps = journal_episodes(&s.out);
    assert_eq!(eps.len(), 8, "2 methods × 4 iterations: {eps:?}");
    sim2.wait_for(Duration::from_millis(500), |_| false);
    assert_eq!(sim2.count("reset"), 8 - kept.len());
    assert_eq!(sim2.last_cmd(), Some((0.0, 0.0)));
    assert!(s.out.join("summary.json").is_file());
}

#[test]
fn stopped_odometry_mid_run_stops_the_robot_and_the_run() {
    let port = free_port();
    // Odometry stops 1 s (robot time) into every episode: the first fails.
    let mut sim = Sim::start(port, &["--stop-odom-after", "1.0"]);
    let s = setup(port, 2, 100);
    let child = hetbo_run(&s, &[]);
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(120));
    assert!(
        !ok,
        "hetbo run succeeded without odometry; stdout: {stdout}"
    );
    assert!(stderr.contains("no odometry"), "{stderr}");
    assert!(journal_episodes(&s.out).is_empty());
    // The last command the robot received is the zero command.
    sim.wait_for(Duration::from_millis(500), |_| false);
    assert!(sim.count("odom_stopped") >= 1, "{:?}", sim.log);
    assert!(sim.count("cmd") > 1);
    assert_eq!(sim.last_cmd(), Some((0.0, 0.0)), "{:?}", sim.log.last());
}

#[test]
fn robot_run_with_a_lua_noise_feature_map() {
    let port = free_port();
    let mut sim = Sim::start(port, &[]);
    // 7 iterations: past BO's 5 initial points, so the GP is fitted with
    // the Lua φ(x) evaluated on the tuner's thread.
    let s = setup(port, 7, 50);
    let src = std::fs::read_to_string(&s.experiment).expect("experiment");
    let line = src
        .lines()
        .find(|l| l.contains("noise = kernel_features"))
        .expect("robot_circle.lua's hetero noise line")
        .to_string();
    let lua = "      noise = function(x) return { x[1], x[2], x[1] * x[2] } end,";
    std::fs::write(&s.experiment, src.replace(&line, lua)).expect("write experiment");
    let child = hetbo_run(&s, &["--method", "bo_hetero"]);
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(240));
    assert!(ok, "hetbo run failed; stdout: {stdout}\nstderr: {stderr}");
    let eps = journal_episodes(&s.out);
    assert_eq!(eps.len(), 7, "{eps:?}");
    assert!(eps.iter().all(|e| e["method"] == "bo_hetero"));
    sim.wait_for(Duration::from_millis(500), |_| false);
    assert_eq!(sim.count("reset"), 7);
}

fn cmd_of(v: &Value) -> Option<(f64, f64, f64)> {
    (v["event"] == "cmd").then(|| {
        (
            v["t"].as_f64().unwrap_or(f64::NAN),
            v["v"].as_f64().unwrap_or(f64::NAN),
            v["w"].as_f64().unwrap_or(f64::NAN),
        )
    })
}

/// pubsub.toml's `[robot] state_timeout` is the state timeout (the
/// experiment gives none). Robot time on the lockstep clock: odometry stops
/// at t_stop; the first command the robot receives at or after t_stop is
/// the zero command, within state_timeout of robot time, before the robot's
/// own watchdog (0.5 robot s) would have stopped it, and no non-zero
/// command follows.
#[test]
fn pubsub_state_timeout_stops_the_robot_first_in_robot_time() {
    let state_timeout = 0.1;
    let port = free_port();
    let mut sim = Sim::start(port, &["--stop-odom-after", "1.0", "--cmd-timeout", "0.5"]);
    let s = setup_with(port, 1, 200, &format!("state_timeout = {state_timeout}\n"));
    let child = hetbo_run(&s, &["--method", "bo_homo"]);
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(120));
    assert!(
        !ok,
        "hetbo run succeeded without odometry; stdout: {stdout}"
    );
    assert!(stderr.contains("no odometry"), "{stderr}");
    assert!(
        stderr.contains(&format!("state_timeout {state_timeout:.3} s")),
        "{stderr}"
    );
    sim.wait_for(Duration::from_millis(500), |_| false);
    let stop = sim
        .log
        .iter()
        .position(|v| v["event"] == "odom_stopped")
        .unwrap_or_else(|| panic!("robot_sim never stopped odometry: {:?}", sim.log));
    let t_stop = sim.log[stop]["t"].as_f64().expect("odom_stopped t");
    let after = &sim.log[stop + 1..];
    let first_zero = after
        .iter()
        .position(|v| matches!(cmd_of(v), Some((_, a, b)) if a == 0.0 && b == 0.0))
        .unwrap_or_else(|| panic!("no zero command after odometry stopped: {after:?}"));
    let nonzero_before: Vec<_> = after[..first_zero]
        .iter()
        .filter_map(cmd_of)
        .filter(|c| c.0 >= t_stop)
        .collect();
    assert!(
        nonzero_before.is_empty(),
        "non-zero commands at or after t_stop = {t_stop} before the zero: {nonzero_before:?}"
    );
    let (t_zero, _, _) = cmd_of(&after[first_zero]).expect("a command");
    assert!(
        t_zero <= t_stop + state_timeout,
        "zero command at robot time {t_zero}, odometry stopped at {t_stop}: {after:?}"
    );
    assert!(
        !after[..first_zero].iter().any(|v| v["event"] == "watchdog"),
        "the robot's own watchdog stopped it before hetbo did: {after:?}"
    );
    let later: Vec<_> = after[first_zero + 1..]
        .iter()
        .filter_map(cmd_of)
        .filter(|c| c.1 != 0.0 || c.2 != 0.0)
        .collect();
    assert!(
        later.is_empty(),
        "non-zero commands after the zero: {later:?}"
    );
}

/// The experiment's robot{ timeout } and pubsub.toml's state_timeout both
/// given and different: an error naming both, before any robot is driven.
#[test]
fn conflicting_state_timeouts_are_an_error() {
    let port = free_port();
    let s = setup_with(port, 1, 10, "state_timeout = 0.1\n");
    let src = std::fs::read_to_string(&s.experiment).expect("experiment");
    let edited = src.replace("period = 0.02 }", "period = 0.02, timeout = 1 }");
    assert_ne!(edited, src, "robot_circle.lua's plant line changed shape");
    std::fs::write(&s.experiment, edited).expect("write experiment");
    let child = hetbo_run(&s, &[]);
    let (ok, stdout, stderr) = wait_output(child, Duration::from_secs(60));
    assert!(
        !ok,
        "a conflicting state timeout was accepted; stdout: {stdout}"
    );
    for needle in ["state_timeout = 0.1", "robot{ timeout = 1 }", "one source"] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
}
