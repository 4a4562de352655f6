//! End to end: the `hetbo` binary on the built-in pendulum (stepped in
//! process, no Zenoh), small budget.

use crate::support::*;

use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// A small copy of the pendulum experiment inside scripts/ (so `require` works).
fn small_experiment(tag: &str, body_tweak: &str) -> PathBuf {
    let src = std::fs::read_to_string(repo().join("scripts/experiments/pendulum.lua"))
        .expect("pendulum.lua");
    let s = src
        .replace("iterations = 20", "iterations = 4")
        .replace("steps = 200", "steps = 30")
        .replace("episodes = 3", "episodes = 2")
        .replace("init = 5", "init = 2");
    let s = format!("{body_tweak}\n{s}");
    let p = repo().join(format!(
        "scripts/experiments/_e2e_{tag}_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, s).expect("write experiment");
    p
}

#[test]
fn e2e_run_writes_consistent_results() {
    let exp = small_experiment("run", "");
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = hetbo()
        .args([
            "run",
            exp.to_str().unwrap(),
            "--method",
            "hetero,cmaes",
            "--seeds",
            "2",
            "--plain",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&exp);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("recommended (best observed): λ ="),
        "{stdout}"
    );
    for f in [
        "journal.jsonl",
        "observations.csv",
        "summary.json",
        "best_so_far.svg",
        "best_so_far.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // 2 methods × 2 seeds × 4 iterations × 2 episodes.
    let journal = read(&out.join("journal.jsonl"));
    let episodes: Vec<serde_json::Value> = journal
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["kind"] == "episode")
        .collect();
    assert_eq!(episodes.len(), 2 * 2 * 4 * 2);
    // observations.csv: y is the mean of the journal's two returns.
    let obs = read(&out.join("observations.csv"));
    assert_eq!(obs.lines().count(), 1 + 2 * 2 * 4);
    for line in obs.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (m, s, it) = (
            f[0],
            f[1].parse::<u64>().unwrap(),
            f[2].parse::<u64>().unwrap(),
        );
        let y: f64 = f[6].parse().unwrap();
        let rets: Vec<f64> = episodes
            .iter()
            .filter(|e| e["method"] == m && e["seed"] == s && e["iter"] == it)
            .map(|e| e["return"].as_f64().unwrap())
            .collect();
        assert_eq!(rets.len(), 2);
        assert!(
            (y - (rets[0] + rets[1]) / 2.0).abs() <= 1e-9 * y.abs().max(1.0),
            "{line}"
        );
        // Every method starts at the experiment's start point (first ask).
        if it == 0 {
            let x0: Vec<f64> = episodes
                .iter()
                .find(|e| e["method"] == m && e["iter"] == 0)
                .unwrap()["x"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(x0.len(), 2);
        }
    }
    // Where each point came from: start, then BO's design (init = 2), then
    // its model; CMA-ES's own distribution after the start.
    let header: Vec<&str> = obs.lines().next().unwrap().split(',').collect();
    let src = header
        .iter()
        .position(|h| *h == "source")
        .expect("a source column");
    for line in obs.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let it: usize = f[2].parse().unwrap();
        let want = match (f[0], it) {
            (_, 0) => "start",
            ("hetero", 1) => "design",
            _ => "model",
        };
        assert_eq!(f[src], want, "{line}");
    }
    let sum: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(sum["complete"], true);
    assert_eq!(sum["episodes"], 32);
    for m in sum["methods"].as_array().unwrap() {
        assert_eq!(m["fit_failures"], 0, "{m}");
    }
}

#[test]
fn e2e_sigkill_then_resume_matches_uninterrupted() {
    // Long enough (16 episodes of 120 steps, and 2 checkpoints × 3
    // re-evaluation episodes) that the kill after the second episode
    // always lands mid-run, even on a loaded machine.
    let exp = small_experiment("resume", "");
    let _cleanup = TempFile(exp.clone());
    let body = read(&exp)
        .replace("iterations = 4", "iterations = 8")
        .replace("steps = 30", "steps = 120");
    std::fs::write(&exp, body).expect("write experiment");
    let d = tempfile::tempdir().unwrap();
    let (full, cut) = (d.path().join("full"), d.path().join("cut"));
    let o = hetbo()
        .args([
            "run",
            exp.to_str().unwrap(),
            "--method",
            "hetero",
            "--seeds",
            "1",
            "--reevaluate",
            "3",
            "--plain",
            "--out",
        ])
        .arg(&full)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let child = hetbo()
        .args([
            "run",
            exp.to_str().unwrap(),
            "--method",
            "hetero",
            "--seeds",
            "1",
            "--reevaluate",
            "3",
            "--plain",
            "--out",
        ])
        .arg(&cut)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill once a few episodes are in the journal.
    kill_after_episodes(child, &cut, 2);
    let before = read(&cut.join("journal.jsonl"))
        .matches("\"episode\"")
        .count();
    assert!(
        (2..22).contains(&before),
        "the kill did not land mid-run ({before} of 22 episodes journaled)"
    );
    let o = hetbo()
        .args(["resume", "--plain"])
        .arg(&cut)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&exp);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        read(&full.join("observations.csv")),
        read(&cut.join("observations.csv"))
    );
    assert_eq!(
        read(&full.join("summary.json")),
        read(&cut.join("summary.json"))
    );
    // Re-evaluations after iterations 5 and 8, 3 fresh episodes each.
    let re = read(&cut.join("reevaluations.csv"));
    assert_eq!(re, read(&full.join("reevaluations.csv")));
    assert_eq!(re.lines().count(), 1 + 2, "{re}");
    let after = read(&cut.join("journal.jsonl"))
        .matches("\"kind\":\"episode\"")
        .count();
    assert_eq!(after, 22, "no episode repeated or lost");

    // Both checkpoints re-evaluate on the same episodes (rep by rep), none
    // of them a run episode: a curve over checkpoints is paired.
    let mut run_seeds = std::collections::HashSet::new();
    let mut reeval: std::collections::BTreeMap<(u64, u64), u64> = Default::default();
    for l in read(&full.join("journal.jsonl")).lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        if v["kind"] != "episode" {
            continue;
        }
        let seed = v["episode_seed"].as_u64().unwrap();
        match v["reeval"].as_u64() {
            Some(c) => assert!(reeval
                .insert((c, v["rep"].as_u64().unwrap()), seed)
                .is_none()),
            None => assert!(run_seeds.insert(seed)),
        }
    }
    assert_eq!(run_seeds.len(), 16);
    for rep in 0..3 {
        let (a, b) = (reeval[&(5, rep)], reeval[&(8, rep)]);
        assert_eq!(a, b, "rep {rep}: checkpoints 5 and 8 on different episodes");
        assert!(!run_seeds.contains(&a), "rep {rep}: a run episode re-used");
    }
    assert_ne!(reeval[&(5, 0)], reeval[&(5, 1)]);
}

#[test]
fn e2e_lua_error_stops_before_any_output() {
    let exp = small_experiment("luaerr", "local x = nil + 1");
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = hetbo()
        .args(["run", exp.to_str().unwrap(), "--plain", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&exp);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("_e2e_luaerr"), "names the file: {err}");
    assert!(!out.exists(), "nothing written");
}

#[test]
fn e2e_unreachable_plant_stops_before_any_output() {
    let src = std::fs::read_to_string(repo().join("scripts/experiments/pendulum.lua")).unwrap();
    let s = src.replace(
        "plant = builtin(\"pendulum\", { init = \"random\" })",
        "plant = zenoh{ name = \"nosuchplant\", timeout = 1 }",
    );
    let p = repo().join(format!(
        "scripts/experiments/_e2e_unreach_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, s).unwrap();
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let port = 20000 + (std::process::id() % 20000);
    let o = hetbo()
        .args([
            "run",
            p.to_str().unwrap(),
            "--plain",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&p);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no simulator `nosuchplant`"), "{err}");
    assert!(!out.exists());
}

#[test]
fn check_refuses_a_noise_model_that_cannot_fit_on_init() {
    let exp = small_experiment("check", "");
    let _cleanup = TempFile(exp.clone());
    // The paper's degree-10 polynomial in its 2-D total-degree form under
    // ML: 65 features, 69 parameters, with init = 2.
    let body = read(&exp).replace(
        "noise = poly(3)",
        "noise = poly(10, \"total\"), fit = \"ml\"",
    );
    std::fs::write(&exp, body).expect("write experiment");
    let o = hetbo().arg("check").arg(&exp).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("FAIL"), "{err}");
    assert!(
        err.contains("65 noise features") && err.contains("needs 70 points"),
        "{err}"
    );
    assert!(
        err.contains("init = 2") && err.contains("fit = \"map\""),
        "{err}"
    );
    // A run refuses it the same way, before writing anything.
    let d = tempfile::tempdir().unwrap();
    let o = hetbo()
        .args(["run", exp.to_str().unwrap(), "--plain", "--out"])
        .arg(d.path().join("r"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(!d.path().join("r").exists());
    // The shipped form of it (additive, MAP) passes.
    let body = read(&exp).replace(
        "noise = poly(10, \"total\"), fit = \"ml\"",
        "noise = poly(10)",
    );
    std::fs::write(&exp, body).expect("write experiment");
    let o = hetbo().arg("check").arg(&exp).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A built-in plant opens no Zenoh session: a run succeeds with a
/// `pubsub.toml` whose session could not open (a client of a router that
/// is not there, with scouting off).
#[test]
fn e2e_builtin_run_needs_no_zenoh_session() {
    let exp = small_experiment("nozenoh", "");
    let d = tempfile::tempdir().unwrap();
    let mut section = String::new();
    let toml: Vec<String> = std::fs::read_to_string(repo().join("pubsub.toml"))
        .expect("pubsub.toml")
        .lines()
        .map(|l| {
            if l.starts_with('[') {
                section = l.to_string();
            }
            let key = l.split('=').next().unwrap_or("").trim();
            match (section.as_str(), key) {
                ("[session]", "mode") => "mode = \"client\"".into(),
                ("[session]", "multicast_scouting") => "multicast_scouting = false".into(),
                ("[session.runtime]" | "[session.simulator]", "listen") => "listen = []".into(),
                ("[session.runtime]" | "[session.simulator]", "connect") => {
                    "connect = [\"tcp/127.0.0.1:1\"]".into()
                }
                _ => l.to_string(),
            }
        })
        .collect();
    let pubsub = d.path().join("no-router.toml");
    std::fs::write(&pubsub, toml.join("\n")).unwrap();
    let o = hetbo()
        .args([
            "run",
            exp.to_str().unwrap(),
            "--method",
            "random",
            "--plain",
        ])
        .arg("--pubsub")
        .arg(&pubsub)
        .arg("--out")
        .arg(d.path().join("run"))
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&exp);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(d.path().join("run/journal.jsonl").exists());
}

#[test]
fn a_risk_run_journals_its_objective_and_resumes_to_the_same_results() {
    // The quantile objective and an enforced safety bound change what BO
    // asks; a run killed mid-way and resumed must replay them exactly.
    let exp = small_experiment("risk", "");
    let _cleanup = TempFile(exp.clone());
    let body = read(&exp)
        .replace("iterations = 4", "iterations = 7")
        .replace("episodes = 2", "episodes = 3")
        .replace("steps = 30", "steps = 100")
        .replace(
            "seed = 1,",
            "seed = 1,\n  objective = quantile(0.2),\n  safety = { min_return = 386000, probability = 0.3 },",
        );
    std::fs::write(&exp, body).expect("write experiment");
    let d = tempfile::tempdir().unwrap();
    let (full, cut) = (d.path().join("full"), d.path().join("cut"));
    let args = |out: &std::path::Path| {
        let mut c = hetbo();
        c.args([
            "run",
            exp.to_str().unwrap(),
            "--method",
            "hetero,cmaes",
            "--seeds",
            "1",
            "--reevaluate",
            "3",
            "--plain",
            "--out",
        ])
        .arg(out);
        c
    };
    let o = args(&full).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let full_out = String::from_utf8_lossy(&o.stdout).to_string();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("hetero: models quantile(0.2) through its noise model σ_ν(x), keeps out of predicted failures"),
        "{err}"
    );
    assert!(
        err.contains(
            "cmaes: is told each point's empirical quantile(0.2), cannot predict failures"
        ),
        "{err}"
    );
    let child = args(&cut)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    kill_after_episodes(child, &cut, 4);
    let o = hetbo()
        .args(["resume", "--plain"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = read(&full.join("summary.json"));
    assert_eq!(summary, read(&cut.join("summary.json")));
    assert_eq!(
        read(&full.join("observations.csv")),
        read(&cut.join("observations.csv"))
    );
    let s: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(s["objective"], "quantile(0.2)");
    assert_eq!(s["safety"]["min_return"], 386000.0);
    assert_eq!(s["risk_handling"]["hetero"]["objective"], "modelled");
    assert_eq!(s["risk_handling"]["cmaes"]["safety"], "not_applied");
    // Failures counted per trial from the journal's tuning episodes.
    let mut failed = 0;
    let journal = read(&full.join("journal.jsonl"));
    for m in s["methods"].as_array().unwrap() {
        let name = m["method"].as_str().unwrap();
        let want = journal
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|v| v["kind"] == "episode" && v["method"] == name && v.get("reeval").is_none())
            .filter(|v| v["return"].as_f64().unwrap() < 386000.0)
            .count();
        assert_eq!(m["failures"][0].as_u64().unwrap() as usize, want, "{name}");
        failed += want;
    }
    // Returns here span ≈ 3.81e5–4.0e5 over 100 steps: some tuning
    // episodes fall below the bound, so the count is tested, not just 0 = 0.
    assert!(failed > 0, "no failure to count");
    // Each re-evaluated score is the 0.2-quantile of its fresh episodes.
    let re: Vec<f64> = journal
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["kind"] == "episode" && v["method"] == "hetero" && v["reeval"] == 7)
        .map(|v| v["return"].as_f64().unwrap())
        .collect();
    assert_eq!(re.len(), 3);
    let mut sorted = re.clone();
    sorted.sort_by(f64::total_cmp);
    // Linear between order statistics: h = 0.2·2 = 0.4.
    let want = sorted[0] + 0.4 * (sorted[1] - sorted[0]);
    let hetero = &s["methods"][0];
    let last = hetero["reevaluated"].as_array().unwrap().last().unwrap();
    assert_eq!(last["checkpoint"], 7);
    let got = last["per_seed"][0].as_f64().unwrap();
    assert!(
        (got - want).abs() < 1e-9 * want.abs().max(1.0),
        "{got} vs {want}"
    );
    // The best observation is the best by the objective: its score is the
    // 0.2-quantile of its tuning episodes, y their mean, and the headline
    // says the objective first.
    let best = &s["best"];
    let x = best["x"].clone();
    let mut ys: Vec<f64> = journal
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["kind"] == "episode" && v.get("reeval").is_none())
        .filter(|v| v["method"] == best["method"] && v["seed"] == best["seed"] && v["x"] == x)
        .map(|v| v["return"].as_f64().unwrap())
        .collect();
    assert_eq!(ys.len(), 3, "{best}");
    let mean = ys.iter().sum::<f64>() / 3.0;
    ys.sort_by(f64::total_cmp);
    let q = ys[0] + 0.4 * (ys[1] - ys[0]);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9 * b.abs().max(1.0);
    assert!(
        close(best["score"].as_f64().unwrap(), q),
        "{best} vs quantile {q}"
    );
    assert!(
        close(best["y"].as_f64().unwrap(), mean),
        "{best} vs mean {mean}"
    );
    assert!(
        full_out.contains("best observed: ")
            && full_out.contains("), quantile(0.2) = ")
            && full_out.contains("noisy estimates"),
        "{full_out}"
    );
}

/// SIGKILLs `child` once `run`'s journal holds `n` episodes (or after 60 s,
/// so a run that never writes cannot hang the test).
fn kill_after_episodes(mut child: std::process::Child, run: &std::path::Path, n: usize) {
    let t0 = Instant::now();
    loop {
        let got = std::fs::read_to_string(run.join("journal.jsonl"))
            .map(|s| s.matches("\"episode\"").count())
            .unwrap_or(0);
        if got >= n || t0.elapsed() > Duration::from_secs(60) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
}

/// A run that tunes task parameters names them as dimensions in the
/// journal, observations.csv and the summary, and journals that its return
/// is the task's score.
#[test]
fn tuned_task_parameters_are_dimensions_of_the_run() {
    let exp = experiment_copy(
        "cartpole_weights",
        "cw_run",
        &[
            ("iterations = 40", "iterations = 3"),
            ("steps = 200", "steps = 20"),
            ("episodes = 3", "episodes = 1"),
        ],
    );
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = hetbo()
        .arg("run")
        .arg(&exp.0)
        .args(["--method", "random", "--plain", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("task `cartpole_weights`'s score(s, a, t)"),
        "{stdout}"
    );
    let obs = read(&out.join("observations.csv"));
    let mut lines = obs.lines();
    assert_eq!(
        lines.next(),
        Some("method,seed,iter,point,lambda,sigma,w_angle,w_pos,y,std,n,source")
    );
    // The start point sets the default weights.
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("random,0,0,0,0.05,0.1,500.0,1.0,"),
        "{obs}"
    );
    let header: serde_json::Value =
        serde_json::from_str(read(&out.join("journal.jsonl")).lines().next().unwrap()).unwrap();
    assert_eq!(header["spec"]["task_score"], true, "{header}");
    let names: Vec<&str> = header["spec"]["dims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["lambda", "sigma", "w_angle", "w_pos"]);
    let summary: serde_json::Value =
        serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["task_score"], true);
}
