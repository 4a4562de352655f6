//! Cross-process: this test process is the runtime (listening on a fresh
//! loopback port); `hetbo sim` runs as a child process connecting to it.

use crate::support::*;

use hetbo_link::{discover, open_session, wait_for, LinkConfig, LinkError, PlantClient, Role};
use hetbo_mppi::{
    builtin_models::wrap_angle, FnCost, Model, ModelDynamics, Mppi, MppiParams, Pendulum,
};

use std::process::Command;

use std::time::{Duration, Instant};

fn config(port: u16, timeout_ms: u64) -> LinkConfig {
    let ep = format!("tcp/127.0.0.1:{port}");
    let mut c = LinkConfig::builtin()
        .with_endpoints(Role::Runtime, &[ep], &[])
        .unwrap();
    let t = &mut c.timeouts;
    (
        t.describe_ms,
        t.reset_ms,
        t.step_ms,
        t.rollout_ms,
        t.discovery_ms,
    ) = (timeout_ms, timeout_ms, timeout_ms, timeout_ms, 5000);
    c
}

/// Starts `hetbo sim` and waits (bounded) for its readiness line.
fn spawn_sim(args: &[&str], port: u16) -> Proc {
    let (p, line) = spawn_ready(
        Command::new(env!("CARGO_BIN_EXE_hetbo"))
            .arg("sim")
            .args(args)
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

fn cost(s: &[f64], a: &[f64], _t: usize) -> f64 {
    let th = wrap_angle(s[0]);
    th * th + 0.1 * s[1] * s[1] + 0.001 * a[0] * a[0]
}

#[test]
fn round_trips_and_mppi_identity_across_processes() {
    let port = free_port();
    let cfg = config(port, 3000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let _sim = spawn_sim(&["pendulum", "--name", "xp1"], port);
    let a = wait_for(&rt, &cfg, "pendulum", Some("xp1"), cfg.timeouts.discovery()).unwrap();
    let p = PlantClient::connect(&rt, &cfg, &a).unwrap();
    let d = p.description();
    assert_eq!(
        (
            d.name.as_str(),
            d.instance.as_str(),
            d.state_dim,
            d.action_dim,
            d.dt
        ),
        ("pendulum", "xp1", 2, 1, 0.05)
    );

    // Rollout round trip, bit-identical to the local model.
    let (m, t) = (8, 6);
    let controls: Vec<f64> = (0..m * t).map(|i| (i as f64 * 0.37).sin() * 2.5).collect();
    let mut remote = vec![0.0; m * t * 2];
    p.rollout(&[0.2, 0.5], &controls, m, t, &mut remote)
        .unwrap();
    let mut local = vec![0.0; m * t * 2];
    hetbo_mppi::Dynamics::rollout(
        &ModelDynamics(Pendulum::default()),
        &[0.2, 0.5],
        &controls,
        m,
        t,
        &mut local,
    )
    .unwrap();
    assert_eq!(remote, local);

    // MPPI on the remote model picks exactly the local model's actions.
    let model = p.remote_model().unwrap();
    let params = MppiParams::new(0.5, vec![1.5], 12, 50)
        .with_bounds(vec![-2.0], vec![2.0])
        .validate(1)
        .unwrap();
    let (mut ra, mut la) = (Mppi::new(params.clone(), 7), Mppi::new(params, 7));
    let lm = ModelDynamics(Pendulum::default());
    let c = FnCost(cost);
    let start = p.reset(Some(11)).unwrap().state;
    let (mut s_remote, mut s_local) = (start.clone(), start);
    for _ in 0..30 {
        let ur = ra.step(&s_remote, &model, &c).unwrap().to_vec();
        let ul = la.step(&s_local, &lm, &c).unwrap().to_vec();
        assert_eq!(ur, ul);
        s_remote = p.step(&ur).unwrap().state;
        let mut next = vec![0.0; 2];
        Pendulum::default().step(&s_local, &ul, &mut next);
        s_local = next;
        assert_eq!(s_remote, s_local);
    }
}

#[test]
fn killed_simulator_gives_the_clear_error_within_the_timeout() {
    let port = free_port();
    let cfg = config(port, 1000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let mut sim = spawn_sim(
        &[
            "cartpole", "--name", "xp2", "--noise", "0.001", "--seed", "3",
        ],
        port,
    );
    let p = PlantClient::connect_by_name(&rt, &cfg, "cartpole", Some("xp2")).unwrap();
    p.reset(Some(2)).unwrap();
    p.step(&[1.0]).unwrap();
    sim.0.kill().unwrap();
    sim.0.wait().unwrap();
    let t0 = Instant::now();
    let e = p.step(&[1.0]).unwrap_err();
    let took = t0.elapsed();
    assert!(matches!(e, LinkError::NoAnswer { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("no simulator answered on hetbo/sim/cartpole/xp2/step within 1000 ms"),
        "{msg}"
    );
    assert!(
        msg.contains("start one with `hetbo sim pendulum` or a bridge in scripts/sim/"),
        "{msg}"
    );
    assert!(took < Duration::from_millis(2000), "took {took:?}");
    // Its liveliness token is gone too.
    let gone = (0..50).any(|_| {
        std::thread::sleep(Duration::from_millis(100));
        discover(&rt, &cfg, Some("cartpole"), Duration::from_millis(200))
            .unwrap()
            .is_empty()
    });
    assert!(gone);
}

#[test]
fn bad_command_lines_fail_clearly() {
    let out = Command::new(env!("CARGO_BIN_EXE_hetbo"))
        .args(["sim", "segway"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown built-in model `segway`"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_hetbo"))
        .args([
            "sim",
            "pendulum",
            "--noise",
            "0.1,0.2,0.3",
            "--connect",
            "tcp/127.0.0.1:1",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("noise") && err.contains("3 values"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_hetbo"))
        .args(["ls", "--connect", "127.0.0.1:7447"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("session.runtime.connect"), "{err}");
}

#[test]
fn ls_lists_simulators_of_other_processes() {
    let port = free_port();
    let _a = spawn_sim(&["pendulum", "--name", "lsA"], port);
    let _b = spawn_sim(&["acrobot", "--name", "lsB"], port);
    let out = Command::new(env!("CARGO_BIN_EXE_hetbo"))
        .args([
            "ls",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--wait-ms",
            "2500",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert_eq!(
        rows[0],
        ["acrobot", "lsB", "builtin", "4", "4", "1", "0.2", "yes"],
        "{text}"
    );
    assert_eq!(
        rows[1],
        ["pendulum", "lsA", "builtin", "2", "2", "1", "0.05", "yes"],
        "{text}"
    );
}
