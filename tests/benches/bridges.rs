//! Bridge benchmarks (run: `cargo bench -p hetbo-integration --bench bridges`).
//!
//! 1. Step round trip runtime → bridge → runtime: `PlantClient::step` on the
//!    MuJoCo pendulum bridge, against a bare Python Zenoh queryable that
//!    answers a prebuilt reply of the same size (scripts/bench_bridges.py
//!    echo), both queried from this process in the same run, interleaved, with
//!    the query options PlantClient uses. Median and p99; the bridge's
//!    overhead is the ratio of the medians. Both Python processes time their
//!    callbacks and the bench prints those medians too.
//! 2. Rollout throughput on HalfCheetah-v5 (M = 256, T = 150, frame skip 5)
//!    through the bridge (`RemoteModel::rollout`) against `mujoco.rollout`
//!    called directly in Python with the same thread count.
//!
//! Environment: `BENCH_STEPS` (default 2000), `BENCH_REPS` (default 5),
//! `BENCH_THREADS` (default 2); `BENCH_PYTHON_STEP=1` makes the pendulum
//! bridge step in Python (`--python-step`) instead of its native step.

use hetbo_link::{wire, CpuLatencyRequest};
use hetbo_mppi::Dynamics;
use hetbo_testkit::bridge::{Bridge, Runtime};
use hetbo_testkit::python_required;
use std::process::Command;
use std::time::{Duration, Instant};
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::Wait;

fn env_usize(k: &str, d: usize) -> usize {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

fn quantiles(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.99))
}

fn main() {
    // This process as the hetbo binary; the harness starts the bridges with
    // Zenoh's default layout, as a user would.
    hetbo_link::latency::default_zenoh_runtime();
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo test --benches` probing: nothing to list
    }
    let py = python_required();
    let steps = env_usize("BENCH_STEPS", 2000);
    let reps = env_usize("BENCH_REPS", 5);
    let threads = env_usize("BENCH_THREADS", 2);
    let python_step = std::env::var("BENCH_PYTHON_STEP").is_ok_and(|v| v == "1");
    let mut pendulum = vec!["--mjcf", "models/pendulum.xml", "--threads", "0"];
    if python_step {
        pendulum.push("--python-step");
    }
    let rt = match Runtime::new() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("bench: cannot open the runtime session: {e}");
            std::process::exit(1);
        }
    };
    let fail = |what: &str, e: &dyn std::fmt::Display| -> ! {
        eprintln!("bench: {what}: {e}");
        std::process::exit(1);
    };

    // --- 1. step round trips: bare Python get/reply against the bridge ---
    // The bridge times its own callbacks and logs them when it stops.
    std::env::set_var("HETBO_BRIDGE_TIMING", "1");
    let key = format!("hetbo/bench/echo/{}", std::process::id());
    let req = wire::encode_step_request(&[0.5]);
    let get = |payload: Vec<u8>| -> Duration {
        let t0 = Instant::now();
        // The query options PlantClient uses: the first reply is delivered as
        // it arrives (the default consolidation would hold it for the final).
        let rx = rt
            .session
            .get(&key)
            .payload(payload)
            .target(QueryTarget::BestMatching)
            .consolidation(ConsolidationMode::None)
            .timeout(Duration::from_secs(5))
            .wait()
            .unwrap_or_else(|e| fail("get", &e));
        match rx.recv_timeout(Duration::from_secs(6)) {
            Ok(Some(_)) => t0.elapsed(),
            _ => fail("echo", &"no reply"),
        }
    };
    // Interleaved, one bare query then one bridge step, so that both see the
    // same machine: on a shared VM the background shifts within a run.
    let round = |label: &str| {
        let mut echo = Bridge::spawn_raw(
            &py,
            "scripts/bench_bridges.py",
            &["echo", "--key", &key, "--connect", &rt.endpoint],
        )
        .unwrap_or_else(|e| fail("echo", &e));
        let (mut b, plant) = rt
            .bridge(&py, "mujoco_bridge.py", &pendulum)
            .unwrap_or_else(|e| fail("bridge", &e));
        plant.reset(Some(0)).unwrap_or_else(|e| fail("reset", &e));
        // The echo queryable may need a moment to be routed.
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let rx = rt
                .session
                .get(&key)
                .payload(req.clone())
                .timeout(Duration::from_secs(1))
                .wait()
                .unwrap_or_else(|e| fail("get", &e));
            if let Ok(Some(_)) = rx.recv_timeout(Duration::from_secs(2)) {
                break;
            }
            if Instant::now() > deadline {
                fail("echo", &"never answered");
            }
        }
        for _ in 0..200 {
            get(req.clone());
            plant.step(&[0.5]).unwrap_or_else(|e| fail("step", &e));
        }
        let mut bare = Vec::with_capacity(steps);
        let mut bridge = Vec::with_capacity(steps);
        for _ in 0..steps {
            bare.push(get(req.clone()).as_secs_f64() * 1e3);
            let t0 = Instant::now();
            plant.step(&[0.5]).unwrap_or_else(|e| fail("step", &e));
            bridge.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let (bm, b99) = quantiles(bare);
        let (sm, s99) = quantiles(bridge);
        println!("step round trip, {steps} queries each, {label}:");
        println!("  bare Python zenoh get/reply   median {bm:.3} ms  p99 {b99:.3} ms");
        println!(
            "  PlantClient::step -> MuJoCo pendulum bridge  median {sm:.3} ms  p99 {s99:.3} ms"
        );
        println!("  bridge / bare (median)        {:.2}x", sm / bm);
        b.terminate(Duration::from_secs(5));
        echo.terminate(Duration::from_secs(5));
        for line in echo.stderr().lines().filter(|l| l.contains("timing")) {
            println!("  in the bare echo: {line}");
        }
        // Which step served: the bridge says when it is not the native one.
        let fallback = b
            .stderr()
            .lines()
            .find(|l| l.contains("step served in Python"))
            .map(str::to_owned);
        println!(
            "  the bridge's step: {}",
            fallback.unwrap_or_else(|| "native (rust/pystep)".into())
        );
        for line in b.stderr().lines().filter(|l| l.contains("timing step")) {
            println!("  in the bridge: {line}");
        }
    };
    round("the kernel's idle states");
    match CpuLatencyRequest::new(0) {
        Ok(_held) => round("cpu_dma_latency_us = 0 (idle CPUs poll)"),
        Err(e) => println!("skipped the cpu_dma_latency_us = 0 round: {e}"),
    }

    // --- 2. rollout throughput on HalfCheetah ---------------------------
    let th = threads.to_string();
    let (b, plant) = rt
        .bridge(
            &py,
            "mujoco_bridge.py",
            &["--gym", "HalfCheetah-v5", "--threads", &th],
        )
        .unwrap_or_else(|e| fail("bridge", &e));
    let model = plant
        .remote_model()
        .unwrap_or_else(|e| fail("remote model", &e));
    let s0 = plant
        .reset(Some(0))
        .unwrap_or_else(|e| fail("reset", &e))
        .state;
    let (m, t) = (256usize, 150usize);
    let controls: Vec<f64> = (0..m * t * 6).map(|i| ((i as f64) * 0.618).sin()).collect();
    let mut out = vec![0.0; m * t * model.obs_dim()];
    let mut times = Vec::new();
    for r in 0..=reps {
        let t0 = Instant::now();
        model
            .rollout(&s0, &controls, m, t, &mut out)
            .unwrap_or_else(|e| fail("rollout", &e));
        if r > 0 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    drop(b);
    let (rm, _) = quantiles(times);
    let direct = Command::new(&py)
        .args([
            "scripts/bench_bridges.py",
            "rollout-direct",
            "--threads",
            &th,
            "--reps",
            &reps.to_string(),
        ])
        .current_dir(hetbo_testkit::repo())
        .output()
        .unwrap_or_else(|e| fail("rollout-direct", &e));
    let line = String::from_utf8_lossy(&direct.stdout)
        .lines()
        .last()
        .unwrap_or_default()
        .to_string();
    let v: serde_json::Value = serde_json::from_str(&line)
        .unwrap_or_else(|e| fail(&format!("rollout-direct output {line:?}"), &e));
    let dm = v["median_s"].as_f64().unwrap_or(f64::NAN);
    let steps_phys = (m * t * 5) as f64;
    println!(
        "rollout HalfCheetah-v5 M={m} T={t} (x5 frame skip), {threads} threads, median of {reps}:"
    );
    println!(
        "  through the bridge (RemoteModel)  {rm:.3} s  ({:.0} physics steps/s)",
        steps_phys / rm
    );
    println!(
        "  mujoco.rollout direct in Python   {dm:.3} s  ({:.0} physics steps/s)",
        steps_phys / dm
    );
    println!("  bridge / direct throughput        {:.2}x", dm / rm);
}
