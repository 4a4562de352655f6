//! Link benchmarks: `cargo bench -p hetbo-link --bench link`.
//!
//! Two real Zenoh sessions, talking over tcp/127.0.0.1 (runtime listens,
//! simulator connects), as `hetbo run` and `hetbo sim` do — both in this
//! process, or with `HETBO_BIN=target/release/hetbo` the simulators as
//! `hetbo sim` processes. A bare TCP ping-pong gives the floor. Each figure
//! is measured twice: with the kernel's default idle states, then holding
//! `cpu_dma_latency_us = 0`.
//! * lockstep step round trip (pendulum), median and p99;
//! * rollout request at M = 100, T = 10, nx = 4 (cartpole) against the
//!   model's own rollout time in this process.

use hetbo_link::{
    open_session, wait_for, CpuLatencyRequest, LinkConfig, PlantClient, Role, SimOptions, SimServer,
};
use hetbo_mppi::{Builtin, Dynamics, ModelDynamics};
use std::hint::black_box;
use std::net::TcpListener;
use std::time::{Duration, Instant};

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i]
}

fn time_n(n: usize, mut f: impl FnMut()) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect()
}

fn report(what: &str, v: &mut [f64]) -> f64 {
    let med = percentile(v, 0.5);
    println!(
        "{what:<44} n={:<6} median {med:>8.1} µs  p90 {:>8.1} µs  p99 {:>8.1} µs",
        v.len(),
        percentile(v, 0.9),
        percentile(v, 0.99)
    );
    med
}

/// Round trips of a 64-byte request and a 160-byte reply (a step's sizes)
/// between two threads over plain TCP loopback: the floor under any link.
fn tcp_ping_pong(n: usize) -> Vec<f64> {
    use std::io::{Read, Write};
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let echo = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        s.set_nodelay(true).unwrap();
        let (mut req, reply) = ([0u8; 64], [0u8; 160]);
        while s.read_exact(&mut req).is_ok() {
            if s.write_all(&reply).is_err() {
                break;
            }
        }
    });
    let mut c = std::net::TcpStream::connect(addr).unwrap();
    c.set_nodelay(true).unwrap();
    let (req, mut reply) = ([0u8; 64], [0u8; 160]);
    let mut once = || {
        c.write_all(&req).unwrap();
        c.read_exact(&mut reply).unwrap();
    };
    for _ in 0..500 {
        once();
    }
    let v = time_n(n, once);
    drop(c);
    let _ = echo.join();
    v
}

struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn main() {
    // As the hetbo binary does; `hetbo sim` children inherit it.
    hetbo_link::latency::default_zenoh_runtime();
    // `cargo test --benches` runs this with `--bench`; keep that quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let n = if quick { 200 } else { 20_000 };
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cfg = LinkConfig::builtin()
        .with_endpoints(Role::Runtime, std::slice::from_ref(&ep), &[])
        .and_then(|c| c.with_endpoints(Role::Simulator, &[], std::slice::from_ref(&ep)))
        .unwrap();
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let pend = Builtin::from_name("pendulum").unwrap();
    let cart = Builtin::from_name("cartpole").unwrap();
    // HETBO_BIN=<path of the hetbo binary>: the simulators run as `hetbo sim`
    // processes instead of in this one (the cross-process figures).
    let mut children = Vec::new();
    let mut servers = Vec::new();
    let sim;
    if let Ok(bin) = std::env::var("HETBO_BIN") {
        println!("simulators: `{bin} sim` processes");
        for model in ["pendulum", "cartpole"] {
            let child = std::process::Command::new(&bin)
                .args(["sim", model, "--name", "bench", "--connect", &ep])
                .stdout(std::process::Stdio::null())
                .spawn()
                .expect("spawn hetbo sim");
            children.push(KillOnDrop(child));
        }
    } else {
        println!("simulators: in this process, a second session");
        sim = open_session(&cfg, Role::Simulator).unwrap();
        for model in [pend, cart] {
            let opts = SimOptions {
                instance: Some("bench".into()),
                ..Default::default()
            };
            servers.push(SimServer::spawn(&sim, &cfg, model, opts).unwrap());
        }
    }
    let p = PlantClient::connect(
        &rt,
        &cfg,
        &wait_for(&rt, &cfg, "pendulum", Some("bench"), Duration::from_secs(5)).unwrap(),
    )
    .unwrap();
    let c = PlantClient::connect(
        &rt,
        &cfg,
        &wait_for(&rt, &cfg, "cartpole", Some("bench"), Duration::from_secs(5)).unwrap(),
    )
    .unwrap();

    p.reset(Some(1)).unwrap();
    let (m, t) = (100, 10);
    let state = [0.0, 0.0, 0.1, 0.0];
    let controls: Vec<f64> = (0..m * t)
        .map(|i| ((i * 7919) % 200) as f64 / 10.0 - 10.0)
        .collect();
    let mut out = vec![0.0; m * t * 4];
    let remote = c.remote_model().unwrap();
    let local = ModelDynamics(cart);
    let mut round = |label: &str| {
        println!("-- {label}");
        report(
            "bare TCP ping-pong (two threads, loopback)",
            &mut tcp_ping_pong(n),
        );
        for _ in 0..500 {
            p.step(&[0.1]).unwrap();
        }
        let mut v = time_n(n, || {
            black_box(p.step(&[0.1]).unwrap());
        });
        report("step round trip (pendulum, tcp loopback)", &mut v);
        for _ in 0..200 {
            remote.rollout(&state, &controls, m, t, &mut out).unwrap();
        }
        let nr = n / 4;
        let mut lv = time_n(nr, || {
            local
                .rollout(&state, &controls, m, t, black_box(&mut out))
                .unwrap();
        });
        let ml = report("cartpole rollout M=100 T=10, local model", &mut lv);
        let mut rv = time_n(nr, || {
            remote
                .rollout(&state, &controls, m, t, black_box(&mut out))
                .unwrap();
        });
        let mr = report("cartpole rollout M=100 T=10, remote (RemoteModel)", &mut rv);
        println!(
            "rollout overhead over the model's own time: median {:.1} µs",
            mr - ml
        );
    };
    round("default (the kernel's idle states)");
    // The same with session.cpu_dma_latency_us = 0, when this process may.
    match CpuLatencyRequest::new(0) {
        Ok(_held) => round("cpu_dma_latency_us = 0 (idle CPUs poll)"),
        Err(e) => println!("-- skipped the cpu_dma_latency_us = 0 round: {e}"),
    }
}
