//! The dashboard's API over real HTTP on loopback: a server bound to
//! 127.0.0.1:0 in this process, journals written with hetbo-runner's
//! `Journal` as a run writes them, and every wait bounded.

use hetbo_dashboard::Server;
use hetbo_report::journal::Entry;
use hetbo_report::{DimSpec, EpisodeRecord, RunKind, RunSpec};
use hetbo_runner::journal::Journal;
use serde_json::Value;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant, SystemTime};

const WAIT: Duration = Duration::from_secs(10);

fn spec(name: &str, methods: &[&str], seeds: usize, iterations: usize, episodes: usize) -> RunSpec {
    RunSpec {
        experiment: format!("{name}.lua"),
        experiment_hash: "0".into(),
        name: name.into(),
        task: "pendulum".into(),
        task_score: false,
        model: "pendulum".into(),
        methods: methods.iter().map(|m| m.to_string()).collect(),
        seeds,
        first_seed: 0,
        iterations,
        episodes,
        steps: 10,
        batch: 1,
        seed: 1,
        dims: vec![DimSpec::linear("lambda", 0.0, 1.0)],
        start: None,
        plant: "pendulum".into(),
        kind: RunKind::Run,
        noise_degree: 2,
        grid_points: None,
        reevaluate: 0,
        checkpoints: Vec::new(),
        risk: Default::default(),
        risk_handling: Default::default(),
        tuners: Default::default(),
    }
}

#[allow(clippy::too_many_arguments)]
fn ep(method: &str, seed: usize, iter: usize, rep: usize, x: f64, ret: f64, source: &str) -> Entry {
    Entry::Episode(EpisodeRecord {
        method: method.into(),
        seed,
        iter,
        point: 0,
        rep,
        x: vec![x],
        episode_seed: (seed * 1000 + iter * 10 + rep) as u64,
        ret,
        steps: 10,
        wall_s: 0.5,
        plant: "pendulum/0".into(),
        worker: rep % 2,
        source: source.into(),
        reeval: None,
        replay_of: None,
    })
}

/// A journal of `iters` complete iterations of one seed of method `m`:
/// x = iteration / 10, returns (−iter, −iter − 2): y = −iter − 1, std √2.
fn write_run(dir: &Path, s: &RunSpec, iters: usize, done: bool) -> Journal {
    std::fs::create_dir_all(dir).unwrap();
    let mut j = Journal::create(&dir.join("journal.jsonl"), s).unwrap();
    for m in &s.methods {
        for it in 0..iters {
            let src = if it < 2 { "design" } else { "model" };
            let x = it as f64 / 10.0;
            j.append(&ep(m, 0, it, 0, x, -(it as f64), src)).unwrap();
            j.append(&ep(m, 0, it, 1, x, -(it as f64) - 2.0, src))
                .unwrap();
        }
    }
    if done {
        j.append(&Entry::Done { unix_time: 1.0 }).unwrap();
    }
    j
}

fn age(path: &Path, secs: u64) {
    let f = std::fs::File::options().write(true).open(path).unwrap();
    f.set_modified(SystemTime::now() - Duration::from_secs(secs))
        .unwrap();
}

fn start(dirs: &[&Path]) -> SocketAddr {
    let dirs: Vec<_> = dirs.iter().map(|d| d.to_path_buf()).collect();
    let server = Server::bind(&dirs, "127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = server.addr().unwrap();
    // Serves until the test process ends.
    std::thread::spawn(move || server.run());
    addr
}

fn request(addr: SocketAddr, path: &str) -> TcpStream {
    let mut s = TcpStream::connect_timeout(&addr, WAIT).unwrap();
    s.set_read_timeout(Some(WAIT)).unwrap();
    s.set_write_timeout(Some(WAIT)).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    s
}

/// Status and body of a GET.
fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    let (status, _, body) = get_with_head(addr, path);
    (status, body)
}

/// Status, head (lower-cased) and body of a GET.
fn get_with_head(addr: SocketAddr, path: &str) -> (u16, String, String) {
    let mut s = request(addr, path);
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let text = String::from_utf8(raw).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").expect("an HTTP response");
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    (status, head.to_ascii_lowercase(), body.to_string())
}

fn get_json(addr: SocketAddr, path: &str) -> Value {
    let (status, body) = get(addr, path);
    assert_eq!(status, 200, "{path}: {body}");
    serde_json::from_str(&body).unwrap()
}

/// Polls `f` until it gives a value, at most [`WAIT`].
fn until<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t0.elapsed() < WAIT, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn runs_list_names_states_and_episodes() {
    let t = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        t.path().join("a"),
        t.path().join("b"),
        t.path().join("notes"),
    );
    drop(write_run(&a, &spec("pa", &["hetero"], 1, 3, 2), 3, true));
    let _writing = write_run(&b, &spec("pb", &["hetero", "homo"], 1, 5, 2), 2, false);
    std::fs::create_dir_all(&c).unwrap();
    std::fs::write(c.join("readme.txt"), "not a run").unwrap();
    let addr = start(&[&a, &b, &c]);
    let runs = get_json(addr, "/api/runs");
    let got: Vec<(String, String, u64)> = runs
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["name"].as_str().unwrap().to_string(),
                r["state"].as_str().unwrap().to_string(),
                r["episodes"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            ("a".into(), "done".into(), 6),
            ("b".into(), "running".into(), 8),
            ("notes".into(), "not_a_run".into(), 0),
        ]
    );
    let msg = runs[2]["message"].as_str().unwrap();
    assert!(
        msg.contains("is not a hetbo run") && msg.contains("no journal.jsonl"),
        "{msg}"
    );
    // The planned episodes: methods × seeds × iterations × n_r.
    assert_eq!(runs[1]["total"], 2 * 5 * 2);
}

#[test]
fn overview_and_points_by_hand() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("r");
    let mut j = write_run(&a, &spec("p", &["hetero"], 1, 4, 2), 3, false);
    j.append(&Entry::FitFailed {
        method: "hetero".into(),
        seed: 0,
        iter: 3,
        reason: "Cholesky failed".into(),
    })
    .unwrap();
    let addr = start(&[&a]);
    let o = get_json(addr, "/api/runs/r");
    assert_eq!(o["episodes"], 6);
    assert_eq!(o["total"], 8);
    assert!((o["progress"].as_f64().unwrap() - 0.75).abs() < 1e-12);
    // 2 episodes left at 0.5 s over 2 workers: 0.5 s.
    assert!(
        (o["eta_s"].as_f64().unwrap() - 0.5).abs() < 1e-9,
        "{}",
        o["eta_s"]
    );
    let m = &o["summary"]["methods"][0];
    // y per iteration −1, −2, −3: the best is the first.
    assert_eq!(m["mean_best_y"], -1.0);
    assert_eq!(m["curve_mean"], serde_json::json!([-1.0, -1.0, -1.0]));
    assert_eq!(m["sources"]["design"], 2);
    assert_eq!(m["sources"]["model"], 1);
    assert_eq!(o["fit_failures"][0]["reason"], "Cholesky failed");
    assert_eq!(o["recent"].as_array().unwrap().len(), 6);
    assert_eq!(o["recent"][5]["n"], 6);
    assert_eq!(o["recent"][5]["return"], -4.0);
    let p = get_json(addr, "/api/runs/r/points");
    let pts = p["points"].as_array().unwrap();
    assert_eq!(pts.len(), 3);
    let q = &pts[2];
    assert_eq!((q["y"].as_f64(), q["n"].as_u64()), (Some(-3.0), Some(2)));
    assert_eq!(
        (q["min"].as_f64(), q["max"].as_f64()),
        (Some(-4.0), Some(-2.0))
    );
    assert!((q["std"].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-12);
    assert_eq!(q["source"], "model");
    // The mean without safety: no risk block, each score its mean, no bound.
    assert_eq!(o["risk"], Value::Null);
    assert_eq!(q["score"], -3.0);
    assert_eq!(
        (p["objective"].as_str(), p["min_return"].as_f64()),
        (Some("mean"), None)
    );
    // A journal without the cost path says where to find it.
    assert_eq!(o["cost_path_traced"], Value::Null);
    let cp = o["cost_path"].as_str().unwrap();
    assert!(
        cp.contains("not in this journal") && cp.contains("hetbo check"),
        "{cp}"
    );
}

fn session(cost_path: Option<(bool, &str)>) -> Entry {
    Entry::Session {
        how: hetbo_report::Start::Run,
        workers: 1,
        unix_time: 1.0,
        cost_path: cost_path.map(|(traced, text)| hetbo_report::journal::CostPathNote {
            traced,
            text: text.into(),
        }),
        tuner_notes: Vec::new(),
    }
}

#[test]
fn risk_objective_failures_and_cost_path() {
    use hetbo_opt::{Objective, Risk, Safety};
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("risky");
    let mut s = spec("risky", &["hetero", "cmaes"], 1, 4, 2);
    s.risk = Risk {
        objective: Objective::Quantile { q: 0.1 },
        safety: Some(Safety {
            min_return: -2.5,
            probability: 0.2,
        }),
    };
    // Returns (−it, −it − 2) at iterations 0..4, both methods.
    let mut j = write_run(&a, &s, 4, false);
    j.append(&session(Some((
        true,
        "task `pendulum`: `cost` traced into 9 instructions",
    ))))
    .unwrap();
    let addr = start(&[&a]);
    let o = get_json(addr, "/api/runs/risky");
    let r = &o["risk"];
    assert_eq!(r["objective"], "quantile(0.1)");
    assert_eq!(r["objective_text"], "10 % quantile of one episode's return");
    assert_eq!(r["safety"]["min_return"], -2.5);
    assert_eq!(r["safety"]["enforced"], true);
    // Below −2.5: none at it 0, −3 at it 1, −4 at it 2, −3 and −5 at it 3.
    for m in ["hetero", "cmaes"] {
        let f = r["failures"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["method"] == m)
            .unwrap();
        assert_eq!(
            (f["total"].as_u64(), &f["per_seed"]),
            (Some(4), &serde_json::json!([4])),
            "{m}"
        );
    }
    // Each point's score is its episodes' 10 % quantile, NumPy's linear
    // one: numpy.quantile([-it, -it - 2], 0.1) = -it - 1.8; best so far is of it.
    let p = get_json(addr, "/api/runs/risky/points");
    assert_eq!(
        (p["objective"].as_str(), p["min_return"].as_f64()),
        (Some("quantile(0.1)"), Some(-2.5))
    );
    let pts = p["points"].as_array().unwrap();
    assert_eq!(pts.len(), 8);
    for q in pts {
        let it = q["iter"].as_f64().unwrap();
        assert!(
            (q["score"].as_f64().unwrap() - (-it - 1.8)).abs() < 1e-12,
            "{q}"
        );
        assert_eq!(q["y"].as_f64().unwrap(), -it - 1.0);
    }
    let m = &o["summary"]["methods"][0];
    assert!(
        (m["mean_best_y"].as_f64().unwrap() + 1.8).abs() < 1e-12,
        "{m}"
    );
    // The journalled cost path, and a later session's (a resume) once appended.
    assert_eq!(o["cost_path_traced"], true);
    assert_eq!(
        o["cost_path"],
        "task `pendulum`: `cost` traced into 9 instructions"
    );
    j.append(&session(Some((
        false,
        "task `pendulum`: `cost` is evaluated per state in LuaJIT",
    ))))
    .unwrap();
    let o = until("the resumed session's cost path", || {
        let o = get_json(addr, "/api/runs/risky");
        (o["cost_path_traced"] == false).then_some(o)
    });
    assert!(o["cost_path"]
        .as_str()
        .unwrap()
        .contains("per state in LuaJIT"));
    // A session without one (an older hetbo) keeps the last one said.
    j.append(&session(None)).unwrap();
    j.append(&Entry::Done { unix_time: 2.0 }).unwrap();
    let o = until("done", || {
        let o = get_json(addr, "/api/runs/risky");
        (o["state"] == "done").then_some(o)
    });
    assert_eq!(o["cost_path_traced"], false);
}

#[test]
fn appended_line_is_pushed_as_an_event() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("live");
    let mut j = write_run(&a, &spec("p", &["hetero"], 1, 5, 2), 1, false);
    let addr = start(&[&a]);
    let mut s = request(addr, "/api/events");
    let mut seen = String::new();
    let mut buf = [0u8; 4096];
    // The first event: the run as it is.
    until("the first event", || {
        let n = s.read(&mut buf).unwrap();
        seen.push_str(&String::from_utf8_lossy(&buf[..n]));
        seen.contains("\"episodes\":2").then_some(())
    });
    let t0 = Instant::now();
    j.append(&ep("hetero", 0, 1, 0, 0.1, 123.5, "design"))
        .unwrap();
    until("the appended episode's event", || {
        let n = s.read(&mut buf).unwrap();
        seen.push_str(&String::from_utf8_lossy(&buf[..n]));
        seen.contains("\"return\":123.5").then_some(())
    });
    let dt = t0.elapsed();
    assert!(seen.contains("event: run"), "{seen}");
    assert!(seen.contains("\"episodes\":3"), "{seen}");
    assert!(seen.contains("\"epoch\":0"), "{seen}");
    eprintln!("event {} ms after the append", dt.as_millis());
}

#[test]
fn torn_last_line_is_left_out_and_said() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("torn");
    drop(write_run(&a, &spec("p", &["hetero"], 1, 5, 2), 2, false));
    let path = a.join("journal.jsonl");
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .unwrap();
    f.write_all(br#"{"kind":"episode","method":"het"#).unwrap();
    drop(f);
    age(&path, 3600);
    let addr = start(&[&a]);
    let o = get_json(addr, "/api/runs/torn");
    assert_eq!(o["state"], "stopped");
    assert_eq!(o["episodes"], 4);
    assert_eq!(o["pending_bytes"], 31);
    assert!(o["torn"].as_str().unwrap().contains("31 bytes"), "{o}");
    // `hetbo resume` cuts the torn line and appends: read again whole.
    let d = hetbo_report::journal::read(&path).unwrap();
    let mut j = Journal::open_append(&path, d.valid_len).unwrap();
    j.append(&ep("hetero", 0, 2, 0, 0.2, 7.0, "model")).unwrap();
    let o = until("the resumed episode", || {
        let o = get_json(addr, "/api/runs/torn");
        (o["episodes"] == 5).then_some(o)
    });
    assert_eq!(o["pending_bytes"], 0);
    assert_eq!(o["state"], "running");
}

#[test]
fn not_a_run_broken_and_unknown_names_are_clear() {
    let t = tempfile::tempdir().unwrap();
    let empty = t.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let broken = t.path().join("broken");
    drop(write_run(
        &broken,
        &spec("p", &["hetero"], 1, 5, 2),
        1,
        false,
    ));
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(broken.join("journal.jsonl"))
        .unwrap();
    f.write_all(b"{not json}\n").unwrap();
    drop(f);
    let later = t.path().join("later");
    let addr = start(&[&empty, &broken, &later]);
    let o = get_json(addr, "/api/runs/empty");
    assert_eq!(o["state"], "not_a_run");
    assert!(o["message"].as_str().unwrap().contains("no journal.jsonl"));
    let o = get_json(addr, "/api/runs/broken");
    assert_eq!(o["state"], "broken");
    assert!(o["message"].as_str().unwrap().contains("line 4"), "{o}");
    let o = get_json(addr, "/api/runs/later");
    assert!(
        o["message"]
            .as_str()
            .unwrap()
            .contains("does not exist (yet)"),
        "{o}"
    );
    let (status, body) = get(addr, "/api/runs/nope");
    assert_eq!(status, 404);
    assert!(
        body.contains("no run `nope`") && body.contains("empty, broken, later"),
        "{body}"
    );
    let (status, _) = get(addr, "/api/runs/broken/surrogate?method=zzz");
    assert_eq!(status, 409);
    // A directory that does not exist yet becomes a run once written.
    drop(write_run(
        &later,
        &spec("p", &["hetero"], 1, 5, 2),
        1,
        false,
    ));
    until("the new run", || {
        let o = get_json(addr, "/api/runs/later");
        (o["state"] == "running" && o["episodes"] == 2).then_some(())
    });
}

#[test]
fn surrogate_and_compare() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("one"), t.path().join("two"));
    drop(write_run(
        &a,
        &spec("p", &["hetero", "homo"], 1, 8, 2),
        8,
        true,
    ));
    drop(write_run(&b, &spec("p", &["cmaes"], 1, 8, 2), 4, false));
    let addr = start(&[&a, &b]);
    let s = get_json(addr, "/api/runs/one/surrogate?method=hetero");
    assert!(s["model"]
        .as_str()
        .unwrap()
        .contains("refitted from the journal"));
    assert_eq!(s["method"], "hetero");
    let sl = &s["slices"][0];
    assert_eq!(sl["x"].as_array().unwrap().len(), 61);
    assert_eq!(sl["x"][60], 1.0);
    // The measured spread of every point is √2; the hetero model's σ_ν
    // has one pair per point with replicates.
    let nvm = s["noise_vs_measured"]["heteroscedastic"]
        .as_array()
        .unwrap();
    assert_eq!(nvm.len(), 8);
    assert!((nvm[0][0].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-12);
    let (status, body) = get(addr, "/api/runs/one/surrogate?method=zzz");
    assert_eq!(status, 404);
    assert!(body.contains("hetero, homo"), "{body}");
    let c = get_json(addr, "/api/compare");
    let labels: Vec<&str> = c["series"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, vec!["one/hetero", "one/homo", "two/cmaes"]);
    assert_eq!(c["series"][2]["curve_mean"].as_array().unwrap().len(), 4);
}

#[test]
fn page_and_vendored_assets_are_served_from_the_binary() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("r");
    drop(write_run(&a, &spec("p", &["hetero"], 1, 2, 2), 1, false));
    let addr = start(&[&a]);
    let (status, html) = get(addr, "/");
    assert_eq!(status, 200);
    assert!(html.contains("/assets/uPlot.iife.min.js"), "{html}");
    let (status, js) = get(addr, "/assets/uPlot.iife.min.js");
    assert_eq!(status, 200);
    let vendored = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/uplot/uPlot.iife.min.js"
    ))
    .unwrap();
    assert_eq!(js, vendored);
    // Offline: nothing the page loads points off this server.
    let (_, app) = get(addr, "/assets/dashboard.js");
    for text in [&html, &app] {
        for bad in ["http://", "https://", "//cdn"] {
            assert!(!text.contains(bad), "the page refers to `{bad}`");
        }
    }
    let (status, body) = get(addr, "/nothing");
    assert_eq!(status, 404);
    assert!(body.contains("/api/runs"));
}

#[test]
fn grid_run_has_its_spread_test() {
    let t = tempfile::tempdir().unwrap();
    let g = t.path().join("grid");
    let mut s = spec("p", &["grid"], 1, 4, 4);
    s.kind = RunKind::Grid;
    std::fs::create_dir_all(&g).unwrap();
    let mut j = Journal::create(&g.join("journal.jsonl"), &s).unwrap();
    // Four cells of four episodes; the spread grows tenfold per cell.
    for cell in 0..4usize {
        let w = 10f64.powi(cell as i32);
        for (rep, z) in [-1.5, -0.5, 0.5, 1.5].into_iter().enumerate() {
            let mut e = ep("grid", 0, cell, rep, cell as f64 / 4.0, w * z, "grid");
            if let Entry::Episode(r) = &mut e {
                r.point = cell;
                r.iter = 0;
            }
            j.append(&e).unwrap();
        }
    }
    let addr = start(&[&g]);
    let o = get_json(addr, "/api/runs/grid");
    let h = &o["summary"]["heteroscedasticity"];
    assert_eq!(h["cells"], 4);
    assert_eq!(h["episodes"], 16);
    // Per-cell std of (−1.5, −0.5, 0.5, 1.5)·w is w·√(5/3).
    let sd = (5.0f64 / 3.0).sqrt();
    assert!((h["std_min"].as_f64().unwrap() - sd).abs() < 1e-9, "{h}");
    assert!(
        (h["std_ratio"].as_f64().unwrap() - 1000.0).abs() < 1e-6,
        "{h}"
    );
    assert_eq!(h["verdict"], "heteroscedastic");
    let c = get_json(addr, "/api/compare");
    assert_eq!(c["skipped"][0]["state"], "grid (no best-so-far curve)");
}

fn point_key(q: &Value) -> (String, u64, u64, u64) {
    (
        q["method"].as_str().unwrap().to_string(),
        q["seed"].as_u64().unwrap(),
        q["iter"].as_u64().unwrap(),
        q["point"].as_u64().unwrap(),
    )
}

#[test]
fn points_since_a_cursor_are_the_new_and_the_grown_ones_in_journal_order() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("inc");
    // a/0, a/1, b/0, b/1 in that journal order, two replicates each.
    let mut j = write_run(&a, &spec("p", &["a", "b"], 1, 5, 2), 2, false);
    let addr = start(&[&a]);
    let all = get_json(addr, "/api/runs/inc/points/since?episodes=0");
    assert_eq!(
        (all["episodes"].as_u64(), all["count"].as_u64()),
        (Some(8), Some(4))
    );
    assert_eq!(
        (all["reset"].as_bool(), all["epoch"].as_u64()),
        (Some(false), Some(0))
    );
    // Every point, each as /points has it, numbered in journal order.
    let full = get_json(addr, "/api/runs/inc/points");
    let pts = all["points"].as_array().unwrap();
    assert_eq!(pts.len(), 4);
    let keys: Vec<_> = pts.iter().map(point_key).collect();
    let want = [("a", 0), ("a", 1), ("b", 0), ("b", 1)];
    for (i, (q, (m, it))) in pts.iter().zip(want).enumerate() {
        assert_eq!(q["i"], i);
        assert_eq!(keys[i], (m.to_string(), 0, it, 0));
        let same = full["points"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| point_key(f) == keys[i])
            .unwrap();
        for f in ["x", "y", "std", "n", "min", "max", "source", "score"] {
            assert_eq!(q[f], same[f], "{f} of {:?}", keys[i]);
        }
    }
    // Two new points, interleaved across methods: numbered as they came,
    // where /points sorts them by method.
    j.append(&ep("b", 0, 2, 0, 0.2, -10.0, "model")).unwrap();
    j.append(&ep("a", 0, 2, 0, 0.2, -20.0, "model")).unwrap();
    let d = until("the two new episodes", || {
        let d = get_json(addr, "/api/runs/inc/points/since?episodes=8&epoch=0");
        (d["episodes"] == 10).then_some(d)
    });
    assert_eq!(
        (d["count"].as_u64(), d["reset"].as_bool()),
        (Some(6), Some(false))
    );
    let pts = d["points"].as_array().unwrap();
    assert_eq!(pts.len(), 2, "{d}");
    assert_eq!(
        (pts[0]["i"].as_u64(), pts[0]["method"].as_str()),
        (Some(4), Some("b"))
    );
    assert_eq!(
        (pts[1]["i"].as_u64(), pts[1]["method"].as_str()),
        (Some(5), Some("a"))
    );
    assert_eq!(
        (pts[0]["y"].as_f64(), pts[0]["n"].as_u64()),
        (Some(-10.0), Some(1))
    );
    assert_eq!(
        (pts[1]["y"].as_f64(), pts[1]["n"].as_u64()),
        (Some(-20.0), Some(1))
    );
    // A replicate of an older point: that point again, grown.
    j.append(&ep("b", 0, 2, 1, 0.2, -12.0, "model")).unwrap();
    let d = until("the replicate", || {
        let d = get_json(addr, "/api/runs/inc/points/since?episodes=10&epoch=0");
        (d["episodes"] == 11).then_some(d)
    });
    let pts = d["points"].as_array().unwrap();
    assert_eq!(pts.len(), 1, "{d}");
    assert_eq!(
        (pts[0]["i"].as_u64(), pts[0]["n"].as_u64()),
        (Some(4), Some(2))
    );
    assert_eq!(pts[0]["y"], -11.0);
    assert!((pts[0]["std"].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-12);
    // Nothing new: no point.
    let d = get_json(addr, "/api/runs/inc/points/since?episodes=11&epoch=0");
    assert_eq!(d["points"].as_array().unwrap().len(), 0);
    assert_eq!(d["reset"], false);
    // A cursor that does not hold: everything again, and said.
    for bad in ["episodes=99&epoch=0", "episodes=5&epoch=7"] {
        let d = get_json(addr, &format!("/api/runs/inc/points/since?{bad}"));
        assert_eq!(d["reset"], true, "{bad}");
        assert_eq!(d["points"].as_array().unwrap().len(), 6, "{bad}");
    }
    // The journal replaced (another inode): read again whole, a new epoch.
    drop(j);
    let other = t.path().join("other");
    drop(write_run(
        &other,
        &spec("p", &["a", "b"], 1, 5, 2),
        1,
        false,
    ));
    std::fs::rename(other.join("journal.jsonl"), a.join("journal.jsonl")).unwrap();
    let d = until("the new epoch", || {
        let d = get_json(addr, "/api/runs/inc/points/since?episodes=4&epoch=0");
        (d["epoch"] == 1).then_some(d)
    });
    assert_eq!(
        (d["reset"].as_bool(), d["count"].as_u64()),
        (Some(true), Some(2))
    );
    assert_eq!(d["points"].as_array().unwrap().len(), 2);
    let e = get_json(addr, "/api/runs/inc/episodes?from=0");
    assert_eq!(e["epoch"], 1);
    let (status, body) = get(addr, "/api/runs/nope/points/since?episodes=0");
    assert_eq!(status, 404);
    assert!(body.contains("the runs are: inc"), "{body}");
}

#[test]
fn a_surrogate_is_fitted_once_per_input_and_at_a_bounded_rate() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("fit");
    let mut j = write_run(&a, &spec("p", &["hetero"], 1, 8, 2), 6, false);
    let addr = start(&[&a]);
    let ask = |what: &str| {
        let (status, head, body) = get_with_head(addr, "/api/runs/fit/surrogate?method=hetero");
        assert_eq!(status, 200, "{body}");
        let how = head
            .lines()
            .find_map(|l| l.strip_prefix("x-hetbo-fit: "))
            .unwrap_or_else(|| panic!("{what}: no x-hetbo-fit in {head}"))
            .to_string();
        (how, serde_json::from_str::<Value>(&body).unwrap())
    };
    let (how, first) = ask("the first ask");
    assert_eq!(how, "fitted");
    assert_eq!(
        (first["points"].as_u64(), first["episodes"].as_u64()),
        (Some(6), Some(12))
    );
    // The same observations: the same answer, not fitted again.
    let (how, again) = ask("the same points");
    assert_eq!(how, "same-input");
    assert_eq!(again, first);
    // A new point within the refit period: the last fit, said so.
    j.append(&ep("hetero", 0, 6, 0, 0.6, -6.0, "model"))
        .unwrap();
    until("the new episode", || {
        (get_json(addr, "/api/runs/fit")["episodes"] == 13).then_some(())
    });
    let (how, held) = ask("a new point");
    assert_eq!(how, "rate-limited");
    assert_eq!(held["points"], 6);
}
