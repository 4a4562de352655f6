//! What a new user meets: runs reused only for their own experiment, the
//! headline that is the run's recommendation, one return everywhere, the
//! way back after a run stops early, numbers and flags that read right,
//! output that can be scripted, and the README's own example.

use crate::support::*;
use hetbo_testkit::wait_output;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// A small copy of a shipped experiment: 3 iterations of 2 episodes of
/// 30 steps, 2 design points.
fn small(name: &str, tag: &str, extra: &[(&str, &str)]) -> TempFile {
    let mut edits: Vec<(&str, &str)> = match name {
        "pendulum" => vec![
            ("iterations = 20", "iterations = 3"),
            ("episodes = 3", "episodes = 2"),
            ("steps = 200", "steps = 30"),
            ("init = 5", "init = 2"),
        ],
        _ => vec![],
    };
    edits.extend_from_slice(extra);
    experiment_copy(name, tag, &edits)
}

fn run(exp: &Path, out: &Path, more: &[&str]) -> Finished {
    run_within(
        hetbo()
            .arg("run")
            .arg(exp)
            .args(["--plain", "--out"])
            .arg(out)
            .args(more),
        Duration::from_secs(180),
    )
}

fn ok(f: &Finished, what: &str) {
    assert!(
        f.status.success(),
        "{what} failed:\nstdout:\n{}\nstderr:\n{}",
        f.stdout,
        f.stderr
    );
}

/// A stand-in for libhetbo_fmu.so: export-fmu only copies the library.
fn fake_library(dir: &Path) -> std::path::PathBuf {
    let lib = dir.join("libhetbo_fmu.so");
    std::fs::write(&lib, b"not a library").expect("write");
    lib
}

fn cartpole_run(dir: &Path) -> std::path::PathBuf {
    let exp = experiment_copy("cartpole", "id_cart", &[("steps = 200", "steps = 20")]);
    let out = dir.join("cart");
    let f = run(
        &exp.0,
        &out,
        &["--iterations", "2", "--episodes", "1", "--trials", "1"],
    );
    ok(&f, "the cart-pole run");
    out
}

#[test]
fn a_run_is_reused_only_for_its_own_experiment() {
    let d = tempfile::tempdir().unwrap();
    let cart = cartpole_run(d.path());
    let lib = fake_library(d.path());
    // export-fmu: a pendulum controller from a cart-pole run is refused.
    let out = d.path().join("p.fmu");
    let f = run_within(
        hetbo()
            .args(["export-fmu", "scripts/experiments/pendulum.lua", "--run"])
            .arg(&cart)
            .arg("--library")
            .arg(&lib)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(60),
    );
    assert!(!f.status.success(), "accepted: {}", f.stdout);
    assert!(!out.exists(), "an FMU was written");
    for needle in ["different experiments", "task `cartpole`", "`pendulum`'s"] {
        assert!(f.stderr.contains(needle), "no {needle:?}: {}", f.stderr);
    }

    // plot --with: different experiments, not a seeds mismatch.
    let exp = small("pendulum", "id_pend", &[]);
    let pend = d.path().join("pend");
    ok(&run(&exp.0, &pend, &["--trials", "2"]), "the pendulum run");
    let f = run_within(
        hetbo()
            .arg("plot")
            .arg(&cart)
            .arg("--with")
            .arg(&pend)
            .arg("--out")
            .arg(d.path().join("cmp")),
        Duration::from_secs(60),
    );
    assert!(!f.status.success());
    assert!(
        f.stderr.contains("different experiments") && !f.stderr.contains("seeds:"),
        "{}",
        f.stderr
    );

    // resume: the run's script replaced by another experiment.
    std::fs::write(
        &exp.0,
        read(&repo().join("scripts/experiments/cartpole.lua")),
    )
    .unwrap();
    let f = run_within(
        hetbo().arg("resume").arg(&pend).arg("--plain"),
        Duration::from_secs(60),
    );
    assert!(!f.status.success());
    assert!(
        f.stderr.contains("different experiments")
            && f.stderr.contains("is now")
            && f.stderr.contains("task `cartpole`"),
        "{}",
        f.stderr
    );
}

#[test]
fn the_headline_is_the_point_the_run_hands_over() {
    let d = tempfile::tempdir().unwrap();
    let exp = small("pendulum", "headline", &[]);
    let out = d.path().join("run");
    let f = run(&exp.0, &out, &["--trials", "2", "--reevaluate", "3"]);
    ok(&f, "hetbo run --reevaluate");
    let lines: Vec<&str> = f.stdout.lines().collect();
    let rec = lines
        .iter()
        .position(|l| l.starts_with("recommended: "))
        .unwrap_or_else(|| panic!("no recommended line: {}", f.stdout));
    let best = lines
        .iter()
        .position(|l| l.starts_with("best observed: "))
        .unwrap_or_else(|| panic!("no best observed line: {}", f.stdout));
    assert!(
        best < rec,
        "the recommendation is the headline: {}",
        f.stdout
    );
    assert!(lines[best].contains("optimistic"), "{}", lines[best]);
    assert!(lines[rec].contains("re-evaluated return"), "{}", lines[rec]);
    // The summary's recommendation is the best re-evaluated one…
    let sum: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    let r = &sum["recommended"];
    assert_eq!(r["reevaluated"], true, "{r}");
    let csv = read(&out.join("reevaluations.csv"));
    let last: usize = csv
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(2)?.parse().ok())
        .max()
        .unwrap();
    let (mut best_mean, mut best_x) = (f64::NEG_INFINITY, Vec::new());
    for l in csv.lines().skip(1) {
        let c: Vec<&str> = l.split(',').collect();
        if c[2].parse::<usize>().unwrap() != last {
            continue;
        }
        let m: f64 = c[c.len() - 1].parse().unwrap();
        if m > best_mean {
            best_mean = m;
            best_x = vec![c[4].parse::<f64>().unwrap(), c[5].parse::<f64>().unwrap()];
        }
    }
    assert_eq!(r["score"].as_f64().unwrap(), best_mean);
    let rx: Vec<f64> = r["x"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(rx, best_x);
    // …and the one export-fmu --run takes.
    let fmu = d.path().join("p.fmu");
    let f = run_within(
        hetbo()
            .arg("export-fmu")
            .arg(&exp.0)
            .args(["--cost", "script", "--run"])
            .arg(&out)
            .arg("--library")
            .arg(fake_library(d.path()))
            .arg("--out")
            .arg(&fmu),
        Duration::from_secs(60),
    );
    ok(&f, "export-fmu --run");
    let cj = String::from_utf8_lossy(&std::fs::read(&fmu).unwrap()).into_owned();
    let at = cj
        .find("\"lambda\":")
        .expect("controller.json in the archive");
    let lambda: f64 = cj[at + 9..]
        .split([',', '}'])
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(lambda, best_x[0], "export-fmu took another point");
}

/// The return of one episode: `hetbo evaluate` (the run's episode loop)
/// and `hetbo episode` (the FMU's controller) on the same seed.
#[test]
fn episode_and_evaluate_give_the_same_return_with_the_experiments_defaults() {
    let exp = experiment_copy("pendulum", "same_return", &[("steps = 200", "steps = 37")]);
    let req = "{\"x\": [0.4, 1.3], \"seed_index\": 0, \"iter\": 2, \"episodes\": 1}\n";
    let mut child = hetbo()
        .arg("evaluate")
        .arg(&exp.0)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(req.as_bytes()).unwrap();
    }
    let f = wait_output(child, Duration::from_secs(60));
    ok(&f, "hetbo evaluate");
    let reply: serde_json::Value = serde_json::from_str(f.stdout.lines().next().unwrap()).unwrap();
    let g = reply["returns"][0].as_f64().unwrap();
    assert_eq!(reply["steps"][0], 37);
    // The experiment's seed is 1; the run's episode seed of trial 0,
    // iteration 2, point 0, repetition 0:
    let seed = hetbo_runner::seeds::episode_seed(1, 0, 2, 0, 0);
    let d = tempfile::tempdir().unwrap();
    let actions = d.path().join("ep.json");
    let f = run_within(
        hetbo()
            .arg("episode")
            .arg(&exp.0)
            .args(["--lambda", "0.4", "--sigma", "1.3", "--cost", "script"])
            .args(["--seed", &seed.to_string(), "--actions"])
            .arg(&actions),
        Duration::from_secs(60),
    );
    ok(&f, "hetbo episode");
    let doc: serde_json::Value = serde_json::from_str(&read(&actions)).unwrap();
    assert_eq!(doc["return"].as_f64().unwrap(), g, "{}", f.stdout);
    // Every default is the experiment's: 37 steps, not 200.
    assert_eq!(doc["actions"].as_array().unwrap().len(), 37);
    assert!(f.stdout.contains("over 37 steps"), "{}", f.stdout);
    assert!(
        f.stdout.contains("task `pendulum`'s reward") && !f.stdout.contains("Table I"),
        "{}",
        f.stdout
    );
    // The return is on the run's scale: the pendulum's +4000 per step.
    assert!(g > 37.0 * 3000.0, "{g}");
}

#[test]
fn a_run_stopped_by_a_fatal_error_or_ctrl_c_says_how_to_resume() {
    let d = tempfile::tempdir().unwrap();
    // A fatal error: the task's `done` fails on the plant.
    let task = repo().join(format!("scripts/tasks/_fatal_{}.lua", std::process::id()));
    let _task = TempFile(task.clone());
    std::fs::write(
        &task,
        read(&repo().join("scripts/tasks/pendulum.lua")).replace(
            "  reward = function",
            "  done = function(s) error(\"the plant's state is unreadable\") end,\n  reward = function",
        ),
    )
    .unwrap();
    let tname = task.file_stem().unwrap().to_string_lossy().into_owned();
    let exp = small(
        "pendulum",
        "fatal",
        &[(
            "require(\"tasks.pendulum\")",
            &format!("require(\"tasks.{tname}\")"),
        )],
    );
    let out = d.path().join("fatal");
    let f = run(&exp.0, &out, &[]);
    assert!(!f.status.success());
    let want = format!("hetbo resume {}", out.display());
    assert!(
        f.stderr.contains("unreadable") && f.stderr.contains(&want),
        "{}",
        f.stderr
    );

    // Ctrl-C: a longer run, interrupted after its first progress line.
    let exp = experiment_copy(
        "pendulum",
        "sigint",
        &[("iterations = 20", "iterations = 400")],
    );
    let out = d.path().join("sigint");
    let mut child = hetbo()
        .arg("run")
        .arg(&exp.0)
        .args(["--plain", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !out.join("journal.jsonl").is_file()
        || read(&out.join("journal.jsonl"))
            .matches("\"episode\"")
            .count()
            < 3
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no episode journalled"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let _ = child.stdin.take();
    let f = wait_output(child, Duration::from_secs(30));
    assert_eq!(f.status.code(), Some(130), "{}", f.stderr);
    let want = format!("hetbo resume {}", out.display());
    assert!(f.stderr.contains(&want), "{}", f.stderr);
}

#[test]
fn numbers_flags_and_help_read_right() {
    // λ's lower bound is 1e-10, not 0.0000000001; check names terminal and done.
    let f = run_within(
        hetbo().args(["check", "scripts/experiments/pendulum.lua"]),
        Duration::from_secs(30),
    );
    ok(&f, "hetbo check");
    assert!(
        f.stdout.contains("lambda ∈ [1e-10, 1.2]") && !f.stdout.contains("0.0000000001"),
        "{}",
        f.stdout
    );
    assert!(
        f.stdout.contains("terminal cost φ(s) = ") && f.stdout.contains("done(s) = "),
        "{}",
        f.stdout
    );
    // --workers' help says the default a run uses.
    let help = run_within(hetbo().args(["run", "--help"]), Duration::from_secs(30));
    assert!(
        help.stdout.contains("default: 1 for a built-in plant"),
        "{}",
        help.stdout
    );
    for flag in ["--trials <N>", "--seed <SEED>", "[alias: --seeds]"] {
        assert!(help.stdout.contains(flag), "no {flag}: {}", help.stdout);
    }
    for cmd in ["run", "resume", "grid", "evaluate", "sim", "ls"] {
        let h = run_within(hetbo().args([cmd, "--help"]), Duration::from_secs(30));
        assert!(
            h.stdout.contains("--pubsub <PATH>") && h.stdout.contains("[alias: --config]"),
            "hetbo {cmd}: {}",
            h.stdout
        );
    }
    // A run: one worker by default, --trials and --seed taken, the base seed
    // recorded, λ printed for people.
    let d = tempfile::tempdir().unwrap();
    let exp = small("pendulum", "flags", &[]);
    let out = d.path().join("run");
    let f = run(&exp.0, &out, &["--trials", "1", "--seed", "3"]);
    ok(&f, "hetbo run --trials 1 --seed 3");
    assert!(f.stderr.contains("1 worker on "), "{}", f.stderr);
    let header: serde_json::Value =
        serde_json::from_str(read(&out.join("journal.jsonl")).lines().next().unwrap()).unwrap();
    assert_eq!(header["spec"]["seed"], 3, "{header}");
    assert_eq!(header["spec"]["seeds"], 1, "{header}");
    let line = f
        .stdout
        .lines()
        .find(|l| l.starts_with("recommended (best observed): λ = "))
        .unwrap_or_else(|| panic!("{}", f.stdout));
    let lam = line["recommended (best observed): λ = ".len()..]
        .split(',')
        .next()
        .unwrap();
    assert!(lam.len() <= 9 && lam.parse::<f64>().is_ok(), "{line}");
    // --seeds is still --trials.
    let out2 = d.path().join("run2");
    ok(
        &run(&exp.0, &out2, &["--seeds", "1", "--seed", "3"]),
        "--seeds",
    );
    assert_eq!(
        read(&out.join("observations.csv")),
        read(&out2.join("observations.csv"))
    );
}

#[test]
fn plant_noise_is_not_called_deterministic() {
    let d = tempfile::tempdir().unwrap();
    let exp = small(
        "pendulum",
        "noisy",
        &[(
            "{ init = \"random\" }",
            "{ init = \"random\", noise = 0.01 }",
        )],
    );
    let f = run(&exp.0, &d.path().join("run"), &[]);
    ok(&f, "a run on a noisy plant");
    assert!(
        !f.stderr.contains("declares itself deterministic") && f.stderr.contains("reproducible"),
        "{}",
        f.stderr
    );
    assert!(f.stderr.contains("process noise included"), "{}", f.stderr);
}

#[test]
fn fit_writes_csv_on_stdout_one_row_per_point_and_its_report_on_stderr() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("grid.csv");
    let mut csv = String::from("lambda,sigma,rep,return\n");
    for (i, (l, s)) in [(0.1, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.5)]
        .iter()
        .enumerate()
    {
        for rep in 0..3 {
            let y = -(l - 1.0f64).powi(2) - 0.3 * s + 0.05 * (rep as f64 - 1.0) * (i as f64 + 1.0);
            csv.push_str(&format!("{l},{s},{rep},{y}\n"));
        }
    }
    std::fs::write(&data, csv).unwrap();
    let f = run_within(
        hetbo()
            .arg("fit")
            .arg(&data)
            .args(["--x", "lambda,sigma", "--y", "return"]),
        Duration::from_secs(60),
    );
    ok(&f, "hetbo fit");
    let rows: Vec<&str> = f.stdout.lines().collect();
    assert_eq!(
        rows[0], "lambda,sigma,mean,latent_std,noise_std",
        "{}",
        f.stdout
    );
    assert_eq!(
        rows.len(),
        1 + 5,
        "one row per distinct point: {}",
        f.stdout
    );
    for r in &rows[1..] {
        let cells: Vec<f64> = r.split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cells.len(), 5, "{r}");
    }
    assert!(
        f.stderr.contains("kernel: squared exponential (ARD)")
            && f.stderr.contains("lambda ")
            && !f.stderr.contains("SeArd {"),
        "{}",
        f.stderr
    );
}

#[test]
fn ls_returns_once_the_announced_simulators_answered() {
    let port = free_port();
    let d = tempfile::tempdir().unwrap();
    let cfg = pubsub_copy(
        d.path(),
        &[(
            "listen = [\"tcp/127.0.0.1:7447\"]",
            &format!("listen = [\"tcp/127.0.0.1:{port}\"]"),
        )],
    );
    let _sim = spawn_sim_ready(&[
        "pendulum",
        "--name",
        "ls_fast",
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
        "--listen",
        "tcp/127.0.0.1:0",
    ]);
    // The longest wait is 30 s; the simulator is there from the start.
    let f = run_within(
        hetbo()
            .args(["ls", "pendulum", "--wait-ms", "30000", "--pubsub"])
            .arg(&cfg),
        Duration::from_secs(60),
    );
    ok(&f, "hetbo ls");
    assert!(f.stdout.contains("ls_fast"), "{}", f.stdout);
    assert!(f.took < Duration::from_secs(20), "ls waited {:?}", f.took);
}

#[test]
fn a_misspelt_zenoh_plant_lists_the_names_that_announced_themselves() {
    let port = free_port();
    let d = tempfile::tempdir().unwrap();
    let listen = format!("listen = [\"tcp/127.0.0.1:{port}\"]");
    let cfg = pubsub_copy(
        d.path(),
        &[
            ("listen = [\"tcp/127.0.0.1:7447\"]", listen.as_str()),
            ("discovery_ms = 5000", "discovery_ms = 1500"),
        ],
    );
    let _sim = spawn_sim_ready(&[
        "pendulum",
        "--name",
        "spelt",
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
    ]);
    let exp = small(
        "pendulum",
        "misspelt",
        &[(
            "plant = builtin(\"pendulum\", { init = \"random\" })",
            "plant = zenoh{ name = \"pendulm\" }",
        )],
    );
    let f = run_within(
        hetbo()
            .arg("run")
            .arg(&exp.0)
            .args(["--plain", "--pubsub"])
            .arg(&cfg)
            .arg("--out")
            .arg(d.path().join("run")),
        Duration::from_secs(60),
    );
    assert!(!f.status.success());
    assert!(
        f.stderr.contains("no simulator `pendulm`")
            && f.stderr
                .contains("announced themselves are named `pendulum`"),
        "{}",
        f.stderr
    );
}

/// The README's own task, as a user copies it: it checks and tunes, and the
/// README's two commands are still there, word for word.
#[test]
fn the_readmes_first_hour_example_runs() {
    let readme = read(&repo().join("README.md"));
    for cmd in [
        "cargo run --release -- run scripts/experiments/pendulum.lua",
        "scripts/test.sh",
    ] {
        assert!(
            readme.contains(&format!("\n{cmd}\n")),
            "README lost `{cmd}`"
        );
    }
    let hour = readme
        .split("## The first hour")
        .nth(1)
        .expect("a first-hour section");
    let lua = hour
        .split("```lua\n")
        .nth(1)
        .and_then(|s| s.split("```").next())
        .expect("its Lua example");
    assert!(lua.lines().count() <= 20, "more than 20 lines: {lua}");
    for link in ["docs/scripting.md", "docs/protocol.md", "docs/robot.md"] {
        assert!(hour.contains(&format!("({link}")), "no link to {link}");
    }
    let p = repo().join(format!(
        "scripts/experiments/_first_hour_{}.lua",
        std::process::id()
    ));
    let _f = TempFile(p.clone());
    std::fs::write(&p, lua).unwrap();
    let f = run_within(hetbo().arg("check").arg(&p), Duration::from_secs(30));
    ok(&f, "hetbo check on the README's example");
    let d = tempfile::tempdir().unwrap();
    let f = run(
        &p,
        &d.path().join("run"),
        &["--iterations", "3", "--episodes", "1"],
    );
    ok(&f, "hetbo run on the README's example");
}
