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

use crate::support::*;

use hetbo_testkit::robot::{Cmd, RobotSim};
use hetbo_testkit::wait_output;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// robot_sim's `--period`: robot seconds per lockstep command.
const PERIOD: f64 = 0.02;
/// Robot time equality: MuJoCo sums its time steps.
const EPS: f64 = 1e-6;
/// pubsub.toml's `[robot] state_timeout` of most tests (wall seconds): far
/// beyond any stall of a loaded machine between two lockstep commands, so
/// only a robot that stopped publishing trips it.
const STATE_TIMEOUT: f64 = 5.0;

/// robot_sim.py on the lockstep clock listening on `port`. Its watchdog
/// (wall time on the lockstep clock) is far longer than hetbo's state
/// timeout: a zero command can only come from hetbo.
fn robot(port: u16, extra: &[&str]) -> RobotSim {
    let mut args = vec![
        "--clock",
        "lockstep",
        "--period",
        "0.02",
        "--cmd-timeout",
        "120",
    ];
    args.extend_from_slice(extra);
    RobotSim::start_on(port, &args)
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

/// [`setup_with`] with [`STATE_TIMEOUT`].
fn setup(port: u16, iterations: usize, steps: usize) -> Setup {
    setup_with(
        port,
        iterations,
        steps,
        &format!("state_timeout = {STATE_TIMEOUT:.1}\n"),
    )
}

/// A run directory whose pubsub.toml's `[robot]` table has `robot_extra`.
fn setup_with(port: u16, iterations: usize, steps: usize, robot_extra: &str) -> Setup {
    setup_on(&[port], iterations, steps, robot_extra)
}

/// [`setup_with`], connecting to a simulator on each of `ports`.
fn setup_on(ports: &[u16], iterations: usize, steps: usize, robot_extra: &str) -> Setup {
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
    let conf = base.replace(listen, "listen = []").replace(
        connect,
        &format!(
            "connect = [{}]",
            ports
                .iter()
                .map(|p| format!("\"tcp/127.0.0.1:{p}\""))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    ) + "\n[robot]\nclock = \"lockstep\"\nstart = \"query\"\nstart_timeout = 10.0\n"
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

fn hetbo_cmd(args: &[&str], s: &Setup) -> Command {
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
    hetbo_cmd(&args, s).spawn().expect("spawn hetbo")
}

/// Waits (at most `limit`) for `hetbo`: (success, stdout, stderr).
fn finish(child: Child, limit: Duration) -> (bool, String, String) {
    let f = wait_output(child, limit);
    (f.status.success(), f.stdout, f.stderr)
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

/// The robot's log holds `n` resets, the last episode drove, and the last
/// command is the zero. (A zero logged right after a reset is the previous
/// episode's: it does not count as the last episode's stop.)
fn reset_and_stopped(n: usize) -> impl Fn(&[Value]) -> bool {
    move |log| {
        let Some(last_reset) = log.iter().rposition(|v| v["event"] == "reset") else {
            return false;
        };
        let after: Vec<Cmd> = hetbo_testkit::robot::cmds(&log[last_reset..]);
        hetbo_testkit::robot::count(log, "reset") >= n
            && after.iter().any(|c| !c.is_zero())
            && after.last().is_some_and(|c| c.is_zero())
    }
}

#[test]
fn robot_run_completes_against_robot_sim() {
    let port = free_port();
    let mut sim = robot(port, &[]);
    let s = setup(port, 3, 100);
    let child = hetbo_run(&s, &[]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(240));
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
    // The robot was reset for every episode, drove each, and was left
    // stopped. hetbo has exited, but robot_sim may still be logging: wait
    // for every drive command, not only the last zero (a zero that ends an
    // episode can be logged after the next reset, before that episode's
    // drive commands).
    let logged = sim.wait_until(Duration::from_secs(30), |log| {
        reset_and_stopped(6)(log)
            && hetbo_testkit::robot::cmds(log)
                .iter()
                .filter(|c| !c.is_zero())
                .count()
                >= 6 * 100
    });
    assert!(
        logged,
        "robot_sim did not log 6 driven episodes: {:?}",
        sim.log
    );
    sim.drain(Duration::from_millis(200));
    assert_eq!(sim.count("reset"), 6, "resets: {:?}", sim.count("reset"));
    assert_eq!(sim.last_cmd(), Some((0.0, 0.0)));
    assert_eq!(sim.count("error"), 0, "robot_sim errors: {:?}", sim.log);
    assert_eq!(sim.count("watchdog"), 0, "{:?}", sim.log);
    // Each reset was told its episode's seed, the one the journal records.
    let mut told: Vec<u64> = sim
        .log
        .iter()
        .filter(|v| v["event"] == "reset")
        .filter_map(|v| v["seed"].as_u64())
        .collect();
    let mut journaled: Vec<u64> = eps
        .iter()
        .filter_map(|e| e["episode_seed"].as_u64())
        .collect();
    told.sort_unstable();
    journaled.sort_unstable();
    assert_eq!(told.len(), 6, "resets without a seed: {:?}", sim.log);
    assert_eq!(told, journaled);
    // Every episode drives the robot with 100 commands, one period apart in
    // robot time from its reset, and ends with the zero command. (The zero
    // that ends an episode and the next reset take different paths through
    // Zenoh and robot_sim, so either may be logged first.)
    let resets: Vec<usize> = (0..sim.log.len())
        .filter(|&i| sim.log[i]["event"] == "reset")
        .collect();
    for (k, &r) in resets.iter().enumerate() {
        let end = resets.get(k + 1).copied().unwrap_or(sim.log.len());
        let cmds: Vec<Cmd> = sim.log[r..end].iter().filter_map(Cmd::of).collect();
        let drive: Vec<Cmd> = cmds.iter().copied().filter(|c| !c.is_zero()).collect();
        assert_eq!(drive.len(), 100, "episode {k}: {cmds:?}");
        // The previous episode's zero reached the robot before this reset
        // (hetbo waits for the reading it produces): none comes after it,
        // so the episode's first command is its first drive, at t = 0.
        assert_eq!(
            cmds.iter().take_while(|c| c.is_zero()).count(),
            0,
            "episode {k} starts with a stray zero: {cmds:?}"
        );
        for (i, c) in drive.iter().enumerate() {
            let t = i as f64 * PERIOD;
            assert!((c.t - t).abs() < EPS, "episode {k}: {c:?}: {cmds:?}");
        }
        let stop = sim.log[r..]
            .iter()
            .filter_map(Cmd::of)
            .skip_while(|c| c.is_zero())
            .nth(100);
        assert!(
            stop.is_some_and(|c| c.is_zero()),
            "episode {k} does not end with the zero command: {stop:?}"
        );
    }
}

#[test]
fn killed_robot_stops_the_run_with_a_clear_error_and_resume_finishes_it() {
    let port = free_port();
    let mut sim = robot(port, &[]);
    let s = setup(port, 4, 100);
    let child = hetbo_run(&s, &[]);
    // Let two episodes finish, then kill the robot in the third, once it
    // has driven 10 periods of it (robot time): mid-episode, not mid-reset.
    assert!(
        sim.wait_until(Duration::from_secs(180), |log| {
            let third = log
                .iter()
                .enumerate()
                .filter(|(_, v)| v["event"] == "reset")
                .nth(2)
                .map(|(i, _)| i);
            third.is_some_and(|i| {
                log[i..]
                    .iter()
                    .filter_map(Cmd::of)
                    .any(|c| c.t >= 10.0 * PERIOD - EPS)
            })
        }),
        "robot_sim saw no third episode: {:?}",
        sim.log
    );
    sim.kill();
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(120));
    assert!(
        !ok,
        "hetbo run succeeded without its robot; stdout: {stdout}"
    );
    for needle in [
        "no odometry",
        "zero cmd_vel",
        "hetbo resume",
        "skid_steer",
        &format!("state_timeout {STATE_TIMEOUT:.3} s"),
    ] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
    let kept = journal_episodes(&s.out);
    assert!(
        kept.len() >= 2 && kept.len() < 8,
        "journal after the kill: {kept:?}"
    );

    // A fresh robot on the same port: resume finishes the run.
    let mut sim2 = robot(port, &[]);
    let child = hetbo_cmd(&["resume", s.out.to_str().unwrap()], &s)
        .spawn()
        .expect("spawn hetbo resume");
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(240));
    assert!(
        ok,
        "hetbo resume failed; stdout: {stdout}\nstderr: {stderr}"
    );
    let eps = journal_episodes(&s.out);
    assert_eq!(eps.len(), 8, "2 methods × 4 iterations: {eps:?}");
    sim2.wait_until(Duration::from_secs(30), reset_and_stopped(8 - kept.len()));
    sim2.drain(Duration::from_millis(200));
    assert_eq!(sim2.count("reset"), 8 - kept.len());
    assert_eq!(sim2.last_cmd(), Some((0.0, 0.0)));
    assert!(s.out.join("summary.json").is_file());
}

#[test]
fn stopped_odometry_mid_run_stops_the_robot_and_the_run() {
    let port = free_port();
    // Odometry stops 1 s (robot time) into every episode: the first fails.
    let mut sim = robot(port, &["--stop-odom-after", "1.0"]);
    let s = setup(port, 2, 100);
    let child = hetbo_run(&s, &[]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(120));
    assert!(
        !ok,
        "hetbo run succeeded without odometry; stdout: {stdout}"
    );
    assert!(stderr.contains("no odometry"), "{stderr}");
    assert!(journal_episodes(&s.out).is_empty());
    // The last command the robot received is the zero command.
    sim.wait_until(Duration::from_secs(30), reset_and_stopped(1));
    sim.drain(Duration::from_millis(200));
    assert!(sim.count("odom_stopped") >= 1, "{:?}", sim.log);
    assert!(sim.count("cmd") > 1);
    assert_eq!(sim.last_cmd(), Some((0.0, 0.0)), "{:?}", sim.log.last());
}

#[test]
fn robot_run_with_a_lua_noise_feature_map() {
    let port = free_port();
    let mut sim = robot(port, &[]);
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
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(240));
    assert!(ok, "hetbo run failed; stdout: {stdout}\nstderr: {stderr}");
    let eps = journal_episodes(&s.out);
    assert_eq!(eps.len(), 7, "{eps:?}");
    assert!(eps.iter().all(|e| e["method"] == "bo_hetero"));
    sim.wait_until(Duration::from_secs(30), reset_and_stopped(7));
    sim.drain(Duration::from_millis(200));
    assert_eq!(sim.count("reset"), 7);
}

/// pubsub.toml's `[robot] state_timeout` is the state timeout (the
/// experiment gives none). In robot time on the lockstep clock: odometry
/// stops at t_stop; the first command the robot receives at or after t_stop
/// is the zero command, at t_stop itself (the robot drives no further
/// period), before the robot's own watchdog fired, and no drive command
/// follows.
#[test]
fn pubsub_state_timeout_stops_the_robot_first_in_robot_time() {
    // Not the default (0.1 s): the message names the value pubsub.toml gave.
    let state_timeout = 2.0;
    let port = free_port();
    let mut sim = robot(port, &["--stop-odom-after", "1.0"]);
    let s = setup_with(port, 1, 200, &format!("state_timeout = {state_timeout}\n"));
    let child = hetbo_run(&s, &["--method", "bo_homo"]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(120));
    assert!(
        !ok,
        "hetbo run succeeded without odometry; stdout: {stdout}"
    );
    assert!(stderr.contains("no odometry"), "{stderr}");
    assert!(
        stderr.contains(&format!("state_timeout {state_timeout:.3} s")),
        "{stderr}"
    );
    sim.wait_until(Duration::from_secs(30), |log| {
        let stop = log.iter().position(|v| v["event"] == "odom_stopped");
        stop.is_some_and(|i| log[i..].iter().filter_map(Cmd::of).any(|c| c.is_zero()))
    });
    sim.drain(Duration::from_millis(200));
    let stop = sim
        .log
        .iter()
        .position(|v| v["event"] == "odom_stopped")
        .unwrap_or_else(|| panic!("robot_sim never stopped odometry: {:?}", sim.log));
    let t_stop = sim.log[stop]["t"].as_f64().expect("odom_stopped t");
    let after = &sim.log[stop + 1..];
    let cmds: Vec<Cmd> = after.iter().filter_map(Cmd::of).collect();
    let first = cmds
        .first()
        .unwrap_or_else(|| panic!("no command after odometry stopped: {after:?}"));
    assert!(
        first.is_zero(),
        "the first command after odometry stopped at {t_stop} drives the robot: {cmds:?}"
    );
    assert!(
        (first.t - t_stop).abs() < EPS,
        "zero command at robot time {}, odometry stopped at {t_stop}: {after:?}",
        first.t
    );
    assert!(
        cmds.iter().all(Cmd::is_zero),
        "drive commands after the zero: {cmds:?}"
    );
    assert_eq!(
        sim.count("watchdog"),
        0,
        "the robot's own watchdog stopped it, not hetbo: {:?}",
        sim.log
    );
    // Up to t_stop: one drive command per period since the reset.
    let reset = sim
        .log
        .iter()
        .rposition(|v| v["event"] == "reset")
        .expect("a reset");
    let before: Vec<Cmd> = sim.log[reset..stop].iter().filter_map(Cmd::of).collect();
    assert_eq!(
        before.len(),
        (t_stop / PERIOD).round() as usize,
        "{before:?}"
    );
    // (A zero from hetbo's stop may be logged after the reset: it too
    // advanced the robot one period.)
    assert!(
        before
            .iter()
            .skip_while(|c| c.is_zero())
            .all(|c| !c.is_zero()),
        "{before:?}"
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
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(60));
    assert!(
        !ok,
        "a conflicting state timeout was accepted; stdout: {stdout}"
    );
    for needle in ["state_timeout = 0.1", "robot{ timeout = 1 }", "one source"] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
}

/// The returns of a run, by (method, episode seed).
fn returns_by_seed(dir: &Path) -> Vec<(String, u64, f64)> {
    let mut v: Vec<(String, u64, f64)> = journal_episodes(dir)
        .iter()
        .map(|e| {
            (
                e["method"].as_str().unwrap_or_default().to_string(),
                e["episode_seed"].as_u64().unwrap_or(u64::MAX),
                ret_of(e),
            )
        })
        .collect();
    v.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    v
}

/// A fleet of two robot_sim processes (`[robot] fleet`), one per worker,
/// gives the returns one robot gives, bit for bit: on the lockstep clock
/// with seeded odometry noise an episode is a function of its seed, not of
/// the robot that drove it or of what that robot drove before.
#[test]
fn a_fleet_of_two_robots_gives_one_robots_returns() {
    // Odometry lag and noise: a stray step or a stale reading would shift
    // the noise stream and change the return.
    let args = |ns: &'static str| {
        [
            "--odom-delay",
            "5",
            "--odom-noise",
            "0.02",
            "0.03",
            "--namespace",
            ns,
        ]
    };
    let (p1, p2) = (free_port(), free_port());
    let mut r1 = robot(p1, &args("r1"));
    let mut r2 = robot(p2, &args("r2"));
    let fleet = setup_on(
        &[p1, p2],
        3,
        100,
        &format!("state_timeout = {STATE_TIMEOUT:.1}\nfleet = [\"r1\", \"r2\"]\n"),
    );
    let child = hetbo_run(&fleet, &["--workers", "2"]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(240));
    assert!(ok, "fleet run failed; stdout: {stdout}\nstderr: {stderr}");
    assert!(
        stderr.contains("2 workers on"),
        "the run did not use both robots; stderr: {stderr}"
    );
    // Then r2 alone, after what it drove in the fleet run.
    let one = setup_on(
        &[p2],
        3,
        100,
        &format!("state_timeout = {STATE_TIMEOUT:.1}\nnamespace = \"r2\"\n"),
    );
    let child = hetbo_run(&one, &[]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(240));
    assert!(
        ok,
        "one-robot run failed; stdout: {stdout}\nstderr: {stderr}"
    );
    let (a, b) = (returns_by_seed(&fleet.out), returns_by_seed(&one.out));
    assert_eq!(a.len(), 6, "{a:?}");
    assert_eq!(a, b, "the fleet's returns differ from one robot's");
    // Both robots drove in the fleet run (6 episodes between them), r2 all
    // 6 of the second run.
    r1.wait_until(Duration::from_secs(30), reset_and_stopped(1));
    r2.wait_until(Duration::from_secs(30), |log| {
        hetbo_testkit::robot::count(log, "reset") >= 7 && reset_and_stopped(7)(log)
    });
    r1.drain(Duration::from_millis(300));
    r2.drain(Duration::from_millis(300));
    let (n1, n2) = (r1.count("reset"), r2.count("reset"));
    assert!(
        n1 >= 1 && n2 >= 7 && n1 + n2 == 12,
        "resets: r1 {n1}, r2 {n2}"
    );
}

/// More workers than robots, or a fleet that names one robot twice: an
/// error naming the setting, before any robot is driven.
#[test]
fn more_workers_than_robots_is_an_error() {
    let port = free_port();
    let s = setup(port, 1, 10);
    let child = hetbo_run(&s, &["--workers", "2"]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(60));
    assert!(
        !ok,
        "two workers on one robot were accepted; stdout: {stdout}"
    );
    for needle in ["--workers 2", "one robot (namespace `robot`)", "fleet"] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
    let s = setup_with(port, 1, 10, "fleet = [\"a\", \"b\"]\n");
    let child = hetbo_run(&s, &["--workers", "3"]);
    let (ok, _, stderr) = finish(child, Duration::from_secs(60));
    assert!(!ok);
    assert!(
        stderr.contains("--workers 3") && stderr.contains("2 robots (fleet = [\"a\", \"b\"])"),
        "{stderr}"
    );
    let s = setup_with(port, 1, 10, "fleet = [\"a\", \"a\"]\n");
    let child = hetbo_run(&s, &[]);
    let (ok, _, stderr) = finish(child, Duration::from_secs(60));
    assert!(!ok);
    assert!(stderr.contains("`a` is listed twice"), "{stderr}");
}

/// A short seeded robot run (lockstep clock, odometry lag and noise) gives
/// the episodes recorded by an earlier build of hetbo, bit for bit.
#[test]
fn robot_episodes_are_the_recorded_ones() {
    let port = free_port();
    let mut r = robot(port, &["--odom-delay", "5", "--odom-noise", "0.02", "0.03"]);
    let s = setup(port, 2, 60);
    let child = hetbo_run(&s, &["--method", "random,hetero", "--seeds", "2"]);
    let (ok, stdout, stderr) = finish(child, Duration::from_secs(240));
    assert!(ok, "robot run failed; stdout: {stdout}\nstderr: {stderr}");
    r.drain(Duration::from_millis(100));
    crate::golden::check_golden("run_robot", &crate::golden::journal_golden(&s.out));
}
