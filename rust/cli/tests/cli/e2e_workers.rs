//! End to end across processes: `hetbo run` drives several external
//! `hetbo sim pendulum` processes found by liveliness (real Zenoh on
//! tcp/127.0.0.1, a fresh port per test). One simulator is SIGKILLed
//! mid-run: the run must finish, report the lost worker, rerun its episode
//! on another simulator and end with exactly the results of an
//! uninterrupted in-process run of the same seeds.

use crate::support::*;

use std::collections::BTreeMap;

use std::path::{Path, PathBuf};
use std::process::Child;

use std::time::{Duration, Instant};

/// The pendulum experiment, small, under a fixed name so that the summaries
/// of the in-process and the external variant are comparable byte for byte.
/// `plant` replaces the built-in plant line.
fn experiment(tag: &str, plant: Option<&str>) -> TempFile {
    let src = read(&repo().join("scripts/experiments/pendulum.lua"));
    let builtin = "plant = builtin(\"pendulum\", { init = \"random\" })";
    assert!(src.contains(builtin), "pendulum.lua changed: {builtin}");
    let mut s = src
        .replace("iterations = 20", "iterations = 3")
        .replace("steps = 200", "steps = 30")
        .replace("init = 5", "init = 2")
        .replace(
            "return experiment{",
            "return experiment{\n  name = \"workers\",",
        );
    if let Some(p) = plant {
        s = s.replace(builtin, p);
    }
    let p = repo().join(format!(
        "scripts/experiments/_e2e_workers_{tag}_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, s).expect("write experiment");
    TempFile(p)
}

/// pubsub.toml for the test: simulators retry their connection quickly and
/// discovery waits long enough for every one of them (`--workers N` returns
/// as soon as N are announced, so the long wait costs nothing).
fn pubsub(dir: &Path) -> PathBuf {
    let s = read(&repo().join("pubsub.toml"));
    for k in ["connect_retry_max_ms = 1000", "discovery_ms = 5000"] {
        assert!(s.contains(k), "pubsub.toml changed: {k}");
    }
    let s = s
        .replace("connect_retry_max_ms = 1000", "connect_retry_max_ms = 200")
        .replace("discovery_ms = 5000", "discovery_ms = 10000");
    let p = dir.join("pubsub.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// Starts `hetbo sim pendulum --name <name>` connecting to the runtime's
/// port and waits (bounded) for its readiness line.
fn spawn_sim(name: &str, port: u16, cfg: &Path, extra: &[&str]) -> Proc {
    let (p, line) = spawn_ready(
        hetbo()
            .args(["sim", "pendulum", "--name", name, "--seed", "1"])
            .args(extra)
            .arg("--config")
            .arg(cfg)
            .args(["--connect", &format!("tcp/127.0.0.1:{port}")]),
        "hetbo sim",
        Duration::from_secs(20),
    );
    assert!(
        line.starts_with("serving "),
        "unexpected first line: {line:?}"
    );
    p
}

/// Output of a finished `hetbo` process.
struct Out {
    ok: bool,
    stdout: String,
    stderr: String,
}

/// Waits for `child` at most `limit`, killing it (and failing) past that.
fn finish(child: Child, dir: &Path, tag: &str, limit: Duration) -> Out {
    let mut p = Proc(child);
    let status = p.wait_within(limit, || {
        format!(
            "hetbo {tag} did not finish within {limit:?}; stderr so far:\n{}",
            std::fs::read_to_string(dir.join(format!("{tag}.err"))).unwrap_or_default()
        )
    });
    Out {
        ok: status.success(),
        stdout: read(&dir.join(format!("{tag}.out"))),
        stderr: read(&dir.join(format!("{tag}.err"))),
    }
}

/// Spawns `hetbo <args>` with stdout and stderr going to files in `dir`.
fn spawn_logged(args: &[&str], dir: &Path, tag: &str) -> Child {
    let out = std::fs::File::create(dir.join(format!("{tag}.out"))).unwrap();
    let err = std::fs::File::create(dir.join(format!("{tag}.err"))).unwrap();
    hetbo()
        .args(args)
        .stdout(out)
        .stderr(err)
        .spawn()
        .expect("spawn hetbo")
}

/// The journal's lines of one kind.
fn entries(journal: &str, kind: &str) -> Vec<serde_json::Value> {
    journal
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("journal line is JSON"))
        .filter(|v| v["kind"] == kind)
        .collect()
}

type Key = (String, u64, u64, u64, u64);

fn key(e: &serde_json::Value) -> Key {
    (
        e["method"].as_str().unwrap().to_string(),
        e["seed"].as_u64().unwrap(),
        e["iter"].as_u64().unwrap(),
        e["point"].as_u64().unwrap(),
        e["rep"].as_u64().unwrap(),
    )
}

/// An episode as the journal's `worker_lost.episode` and `replay_of` name it.
fn episode_name(e: &serde_json::Value) -> String {
    let m = e["method"].as_str().unwrap();
    match e.get("reeval") {
        Some(c) => format!(
            "{m} seed {} re-evaluation after iteration {c} episode {}",
            e["seed"], e["rep"]
        ),
        None => format!(
            "{m} seed {} iteration {} point {} episode {}",
            e["seed"], e["iter"], e["point"], e["rep"]
        ),
    }
}

/// Finished episodes by key, failing on a key that appears twice.
fn by_key(eps: &[serde_json::Value]) -> BTreeMap<Key, serde_json::Value> {
    let mut m = BTreeMap::new();
    for e in eps {
        let k = key(e);
        assert!(
            m.insert(k.clone(), e.clone()).is_none(),
            "episode {k:?} finished twice"
        );
    }
    m
}

/// Seeds × iterations × episodes of the small experiment, one method.
const SEEDS: u64 = 2;
const TOTAL: usize = 2 * 3 * 3;

#[test]
fn killed_simulator_loses_no_episode_and_results_match() {
    let d = tempfile::tempdir().unwrap();
    let cfg = pubsub(d.path());

    // Reference: the same seeds on the in-process built-in pendulum, one worker.
    let local = experiment("local", None);
    let ref_dir = d.path().join("reference");
    let child = spawn_logged(
        &[
            "run",
            local.0.to_str().unwrap(),
            "--method",
            "hetero",
            "--seeds",
            &SEEDS.to_string(),
            "--workers",
            "1",
            "--plain",
            "--pubsub",
            cfg.to_str().unwrap(),
            "--out",
            ref_dir.to_str().unwrap(),
        ],
        d.path(),
        "reference",
    );
    let r = finish(child, d.path(), "reference", Duration::from_secs(120));
    assert!(r.ok, "reference run failed:\n{}", r.stderr);

    // Three external simulators, 8 ms per step so that episodes are in flight
    // when one of them is killed.
    let port = free_port();
    let sims: Vec<Proc> = ["w0", "w1", "w2"]
        .iter()
        .map(|n| spawn_sim(n, port, &cfg, &["--step-delay-ms", "8"]))
        .collect();
    let ext = experiment(
        "ext",
        Some("plant = zenoh{ name = \"pendulum\", timeout = 3 }"),
    );
    let run_dir = d.path().join("workers");
    let child = spawn_logged(
        &[
            "run",
            ext.0.to_str().unwrap(),
            "--method",
            "hetero",
            "--seeds",
            &SEEDS.to_string(),
            "--workers",
            "3",
            "--plain",
            "--pubsub",
            cfg.to_str().unwrap(),
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--out",
            run_dir.to_str().unwrap(),
        ],
        d.path(),
        "workers",
    );
    // Kill w1 once a few episodes are in the journal: the next ones are
    // running on all three simulators.
    let jpath = run_dir.join("journal.jsonl");
    let t0 = Instant::now();
    let mut sims = sims;
    loop {
        let n = std::fs::read_to_string(&jpath)
            .map(|s| s.matches("\"kind\":\"episode\"").count())
            .unwrap_or(0);
        if n >= 3 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no 3 episodes within 60 s; stderr:\n{}",
            std::fs::read_to_string(d.path().join("workers.err")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let before = read(&jpath).matches("\"kind\":\"episode\"").count();
    drop(sims.remove(1)); // SIGKILL + reap
    let r = finish(child, d.path(), "workers", Duration::from_secs(120));
    drop(sims);
    assert!(r.ok, "run with a killed simulator failed:\n{}", r.stderr);
    assert!(
        before < TOTAL - 3,
        "the run was nearly over before the kill ({before} of {TOTAL} episodes)"
    );

    // Reported: the warning line and the final count.
    assert!(
        r.stderr.contains("warning: worker 1 (pendulum/w1) lost: ")
            && r.stderr
                .contains("its episode is rerun on another worker (2 left)"),
        "no lost-worker warning:\n{}",
        r.stderr
    );
    assert!(r.stdout.contains("1 worker(s) lost"), "{}", r.stdout);

    // The journal: every episode exactly once, none on w1 after the loss,
    // and the lost episode finished on another simulator.
    let journal = read(&jpath);
    let eps = entries(&journal, "episode");
    assert_eq!(eps.len(), TOTAL, "no episode lost or repeated");
    let got = by_key(&eps);
    let lost = entries(&journal, "worker_lost");
    assert_eq!(lost.len(), 1, "{lost:?}");
    assert_eq!(lost[0]["worker"], 1);
    assert_eq!(lost[0]["plant"], "pendulum/w1");
    let lost_ep = lost[0]["episode"].as_str().unwrap().to_string();
    let rerun: Vec<&serde_json::Value> = got
        .values()
        .filter(|e| episode_name(e) == lost_ep)
        .collect();
    assert_eq!(rerun.len(), 1, "lost episode {lost_ep} finished once");
    assert_ne!(rerun[0]["plant"], "pendulum/w1", "rerun elsewhere");
    let pos_lost = journal
        .lines()
        .position(|l| l.contains("\"kind\":\"worker_lost\""))
        .unwrap();
    for (i, l) in journal.lines().enumerate().skip(pos_lost) {
        assert!(
            !l.contains("\"plant\":\"pendulum/w1\"") || i == pos_lost,
            "{l}"
        );
    }
    let plants: std::collections::BTreeSet<&str> =
        eps.iter().map(|e| e["plant"].as_str().unwrap()).collect();
    assert!(
        plants.contains("pendulum/w0") && plants.contains("pendulum/w2"),
        "{plants:?}"
    );

    // Deterministic per episode seed across workers and processes: every
    // episode's x, seed and return equal the in-process reference bit for bit.
    let reference = by_key(&entries(&read(&ref_dir.join("journal.jsonl")), "episode"));
    assert_eq!(reference.len(), TOTAL);
    for (k, e) in &got {
        let r = &reference[k];
        for f in ["x", "episode_seed", "return", "steps"] {
            assert_eq!(
                e[f], r[f],
                "{k:?}: {f} differs ({} vs {})",
                e["plant"], r["plant"]
            );
        }
    }
    assert_eq!(
        read(&ref_dir.join("observations.csv")),
        read(&run_dir.join("observations.csv"))
    );
    assert_eq!(
        read(&ref_dir.join("summary.json")),
        read(&run_dir.join("summary.json"))
    );
}

/// `pubsub.toml` of docs/cluster.md: every process a Zenoh client of the
/// router at `router`, nobody listening.
fn cluster_pubsub(dir: &Path, router: &str) -> PathBuf {
    let s = read(&pubsub(dir));
    let edits = [
        ("mode = \"peer\"", "mode = \"client\"".to_string()),
        (
            "listen = [\"tcp/127.0.0.1:7447\"]",
            "listen = []".to_string(),
        ),
        (
            "# The runtime connects to nobody by default.\nconnect = []",
            format!("connect = [\"{router}\"]"),
        ),
        ("listen = [\"tcp/127.0.0.1:0\"]", "listen = []".to_string()),
        (
            "connect = [\"tcp/127.0.0.1:7447\"]",
            format!("connect = [\"{router}\"]"),
        ),
    ];
    let mut s = s;
    for (from, to) in edits {
        assert!(s.contains(from), "pubsub.toml changed: {from}");
        s = s.replacen(from, &to, 1);
    }
    let p = dir.join("cluster.toml");
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn run_and_ls_through_a_router_in_client_mode() {
    let d = tempfile::tempdir().unwrap();
    // A Zenoh router (the routing zenohd runs, without its plugins) in this
    // process; the runtime, `hetbo ls` and the simulators reach each other
    // only through it: none of them listens.
    let port = free_port();
    let router = format!("tcp/127.0.0.1:{port}");
    let cfg = cluster_pubsub(d.path(), &router);
    // No router yet: a client fails after discovery_ms, it does not hang.
    let child = spawn_logged(
        &["ls", "--config", cfg.to_str().unwrap()],
        d.path(),
        "norouter",
    );
    let r = finish(child, d.path(), "norouter", Duration::from_secs(60));
    assert!(!r.ok, "hetbo ls without a router succeeded:\n{}", r.stdout);
    assert!(
        r.stderr.contains(&format!("connect [\"{router}\"]")) && r.stderr.contains("Timeout"),
        "{}",
        r.stderr
    );
    let mut rc = hetbo_link::LinkConfig::builtin()
        .with_endpoints(
            hetbo_link::Role::Runtime,
            std::slice::from_ref(&router),
            &[],
        )
        .unwrap();
    rc.session.mode = "router".into();
    let _router = hetbo_link::open_session(&rc, hetbo_link::Role::Runtime).expect("router");

    through_router(d.path(), &cfg);
}

/// Two `hetbo sim pendulum` in client mode, `hetbo ls` and a two-worker
/// `hetbo run`, all reaching each other only through the router of `cfg`.
fn through_router(d: &Path, cfg: &Path) {
    let sims: Vec<Proc> = ["c0", "c1"]
        .iter()
        .map(|n| {
            let (p, line) = spawn_ready(
                hetbo()
                    .args(["sim", "pendulum", "--name", n, "--seed", "1", "--config"])
                    .arg(cfg),
                "hetbo sim",
                Duration::from_secs(20),
            );
            assert!(line.contains("listen []"), "{line}");
            p
        })
        .collect();

    let child = spawn_logged(
        &["ls", "--config", cfg.to_str().unwrap(), "--wait-ms", "1000"],
        d,
        "ls",
    );
    let r = finish(child, d, "ls", Duration::from_secs(60));
    assert!(r.ok, "{}", r.stderr);
    for n in ["c0", "c1"] {
        assert!(
            r.stdout
                .lines()
                .any(|l| l.starts_with("pendulum ") && l.contains(&format!(" {n} "))),
            "hetbo ls does not list {n}:\n{}",
            r.stdout
        );
    }

    let ext = experiment(
        "router",
        Some("plant = zenoh{ name = \"pendulum\", timeout = 3 }"),
    );
    let run_dir = d.join("cluster");
    let child = spawn_logged(
        &[
            "run",
            ext.0.to_str().unwrap(),
            "--method",
            "hetero",
            "--seeds",
            "1",
            "--iterations",
            "2",
            "--workers",
            "2",
            "--plain",
            "--pubsub",
            cfg.to_str().unwrap(),
            "--out",
            run_dir.to_str().unwrap(),
        ],
        d,
        "cluster",
    );
    let r = finish(child, d, "cluster", Duration::from_secs(120));
    drop(sims);
    assert!(r.ok, "run through the router failed:\n{}", r.stderr);
    let eps = entries(&read(&run_dir.join("journal.jsonl")), "episode");
    assert_eq!(eps.len(), 2 * 3);
    let plants: std::collections::BTreeSet<&str> =
        eps.iter().map(|e| e["plant"].as_str().unwrap()).collect();
    assert_eq!(
        plants,
        ["pendulum/c0", "pendulum/c1"].into_iter().collect(),
        "both simulators ran episodes"
    );
}

/// The router a separate process: eclipse-zenoh's router mode in Python
/// (`scripts/zenoh_router.py`), the runtime and two simulators in client
/// mode (docs/cluster.md).
#[test]
fn run_and_ls_through_a_router_process() {
    let python = python();
    let d = tempfile::tempdir().unwrap();
    let router = format!("tcp/127.0.0.1:{}", free_port());
    let cfg = cluster_pubsub(d.path(), &router);
    // The venv of scripts/setup_venv.sh, or HETBO_PYTHON.
    let (_router, line) = spawn_ready(
        std::process::Command::new(python)
            .arg(repo().join("scripts/zenoh_router.py"))
            .args(["--listen", &router]),
        "scripts/zenoh_router.py",
        Duration::from_secs(60),
    );
    assert!(line.contains("\"mode\": \"router\""), "{line}");
    through_router(d.path(), &cfg);
}

/// `hetbo sim` declares itself deterministic over the wire, so a run on it
/// replays every episode whose x and seed it has already run (here BO-homo's
/// start point is BO-hetero's, on the same seeds) and ends with exactly the
/// results of `--no-replay`, which runs every episode.
#[test]
fn replays_across_processes_give_the_results_of_running_every_episode() {
    let d = tempfile::tempdir().unwrap();
    let cfg = pubsub(d.path());
    let port = free_port();
    let sims = [spawn_sim("r0", port, &cfg, &[])];
    let ext = experiment(
        "replay",
        Some("plant = zenoh{ name = \"pendulum\", timeout = 3 }"),
    );
    let listen = format!("tcp/127.0.0.1:{port}");
    let mut outs = Vec::new();
    for (tag, extra) in [("replay", None), ("noreplay", Some("--no-replay"))] {
        let dir = d.path().join(tag);
        let mut args = vec![
            "run",
            ext.0.to_str().unwrap(),
            "--method",
            "hetero,homo",
            "--seeds",
            "1",
            "--reevaluate",
            "2",
            "--workers",
            "1",
            "--plain",
            "--pubsub",
            cfg.to_str().unwrap(),
            "--listen",
            &listen,
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend(extra);
        let child = spawn_logged(&args, d.path(), tag);
        let r = finish(child, d.path(), tag, Duration::from_secs(120));
        assert!(r.ok, "run {tag} failed:\n{}", r.stderr);
        outs.push((dir, r));
    }
    drop(sims);
    let ((on, r_on), (off, r_off)) = (&outs[0], &outs[1]);
    for f in ["observations.csv", "reevaluations.csv"] {
        assert_eq!(read(&on.join(f)), read(&off.join(f)), "{f} differs");
    }
    let eps_on = entries(&read(&on.join("journal.jsonl")), "episode");
    let eps_off = entries(&read(&off.join("journal.jsonl")), "episode");
    assert_eq!(eps_on.len(), eps_off.len());
    assert!(eps_off.iter().all(|e| e.get("replay_of").is_none()));
    let named: BTreeMap<String, &serde_json::Value> =
        eps_on.iter().map(|e| (episode_name(e), e)).collect();
    let replays: Vec<&serde_json::Value> = eps_on
        .iter()
        .filter(|e| e.get("replay_of").is_some())
        .collect();
    // At least BO-homo's start point: the 3 episodes BO-hetero ran at it.
    assert!(replays.len() >= 3, "{} replays", replays.len());
    for e in &replays {
        let o = named[e["replay_of"].as_str().unwrap()];
        assert!(o.get("replay_of").is_none());
        assert_ne!(o["plant"], "replay");
        for f in ["x", "episode_seed", "return", "steps"] {
            assert_eq!(e[f], o[f], "{f}");
        }
        assert_eq!(
            (e["plant"].as_str(), e["wall_s"].as_f64()),
            (Some("replay"), Some(0.0))
        );
    }
    assert!(
        r_on.stderr.contains("every plant is reproducible"),
        "{}",
        r_on.stderr
    );
    assert!(
        r_on.stdout.contains(&format!(
            "{} replayed from identical episodes",
            replays.len()
        )),
        "{}",
        r_on.stdout
    );
    assert!(!r_off.stdout.contains("replayed"), "{}", r_off.stdout);
    let mut s_on: serde_json::Value =
        serde_json::from_str(&read(&on.join("summary.json"))).unwrap();
    let mut s_off: serde_json::Value =
        serde_json::from_str(&read(&off.join("summary.json"))).unwrap();
    assert_eq!(s_on["replayed"], replays.len());
    assert_eq!(s_off["replayed"], 0);
    s_on["replayed"] = 0.into();
    s_off["replayed"] = 0.into();
    assert_eq!(s_on, s_off);
}
