//! Real Zenoh sessions in one process: a runtime session listening on a
//! loopback port and simulator sessions connecting to it over TCP.

use crate::common::{config, pendulum_cost};
use hetbo_link::wire::{decode_reply, ErrorCode, Reply};
use hetbo_link::{
    discover, list, open_session, wait_for, LinkError, PlantClient, Role, SimOptions, SimServer,
};
use hetbo_mppi::{Builtin, Dynamics, FnCost, Model, ModelDynamics, Mppi, MppiParams, Pendulum};
use std::time::{Duration, Instant};
use zenoh::Wait;

fn pendulum() -> Builtin {
    Builtin::from_name("pendulum").unwrap()
}

/// Gymnasium Pendulum-v1 step, written out independently of hetbo-mppi.
fn gym_pendulum(th: f64, thdot: f64, u: f64) -> (f64, f64) {
    let u = u.clamp(-2.0, 2.0);
    let w = (thdot + (3.0 * 10.0 / 2.0 * th.sin() + 3.0 * u) * 0.05).clamp(-8.0, 8.0);
    (th + w * 0.05, w)
}

#[test]
fn describe_reset_step_rollout_round_trip() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let h = SimServer::spawn(
        &sim,
        &cfg,
        pendulum(),
        SimOptions {
            instance: Some("rt1".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let a = wait_for(&rt, &cfg, "pendulum", Some("rt1"), cfg.timeouts.discovery()).unwrap();
    let p = PlantClient::connect(&rt, &cfg, &a).unwrap();
    let d = p.description();
    assert_eq!(
        (d.state_dim, d.obs_dim, d.action_dim, d.dt),
        (2, 2, 1, 0.05)
    );
    assert_eq!(
        (d.action_lo.clone(), d.action_hi.clone()),
        (vec![-2.0], vec![2.0])
    );
    assert_eq!(d.state_names, ["theta", "theta_dot"]);
    assert!(d.rollout && !d.reward);

    let r = p.reset(None).unwrap();
    assert_eq!(r.state, vec![std::f64::consts::PI, 0.0]);
    assert_eq!(r.t, 0.0);
    let (mut th, mut w) = (r.state[0], r.state[1]);
    for (k, u) in [0.5, -3.0, 1.25, 2.0].into_iter().enumerate() {
        let s = p.step(&[u]).unwrap();
        (th, w) = gym_pendulum(th, w, u);
        assert!(
            (s.state[0] - th).abs() < 1e-12 && (s.state[1] - w).abs() < 1e-12,
            "{:?} vs {th} {w}",
            s.state
        );
        assert_eq!(s.obs, s.state);
        assert!((s.t - 0.05 * (k + 1) as f64).abs() < 1e-12);
        assert_eq!((s.reward, s.terminated, s.truncated), (None, false, false));
    }

    let (m, t) = (5, 7);
    let controls: Vec<f64> = (0..m * t)
        .map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.5)
        .collect();
    let start = [0.3, -1.0];
    let mut remote = vec![0.0; m * t * 2];
    p.rollout(&start, &controls, m, t, &mut remote).unwrap();
    let mut local = vec![0.0; m * t * 2];
    ModelDynamics(Pendulum::default())
        .rollout(&start, &controls, m, t, &mut local)
        .unwrap();
    assert_eq!(remote, local, "remote rollout must be bit-identical");
    // Rollouts do not disturb the episode.
    let s = p.step(&[0.0]).unwrap();
    let (th2, w2) = gym_pendulum(th, w, 0.0);
    assert!((s.state[0] - th2).abs() < 1e-12 && (s.state[1] - w2).abs() < 1e-12);
    assert_eq!(h.stats().errors(), 0);
    assert_eq!(p.rejects().total(), 0);
}

#[test]
fn mppi_over_remote_model_matches_local_model() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let _h = SimServer::spawn(&sim, &cfg, pendulum(), SimOptions::default()).unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", None).unwrap();
    let remote = p.remote_model().unwrap();
    let local = ModelDynamics(Pendulum::default());
    let params = MppiParams::new(1.0, vec![1.0], 15, 64)
        .with_bounds(vec![-2.0], vec![2.0])
        .validate(1)
        .unwrap();
    let cost = FnCost(pendulum_cost);
    let (mut a, mut b) = (Mppi::new(params.clone(), 42), Mppi::new(params, 42));
    let mut state = p.reset(Some(5)).unwrap().state;
    let mut local_state = state.clone();
    for _ in 0..40 {
        let ua = a.step(&state, &remote, &cost).unwrap().to_vec();
        let ub = b.step(&local_state, &local, &cost).unwrap().to_vec();
        assert_eq!(ua, ub, "remote and local MPPI chose different actions");
        state = p.step(&ua).unwrap().state;
        let mut next = vec![0.0; 2];
        Pendulum::default().step(&local_state, &ub, &mut next);
        local_state = next;
        assert_eq!(state, local_state);
    }
}

#[test]
fn embedded_server_on_the_runtime_session() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let _h = SimServer::spawn(
        &rt,
        &cfg,
        Builtin::from_name("cartpole").unwrap(),
        SimOptions::default(),
    )
    .unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "cartpole", None).unwrap();
    assert_eq!(p.description().state_dim, 4);
    p.reset(Some(1)).unwrap();
    assert_eq!(p.step(&[1.0]).unwrap().state.len(), 4);
    // Usable from another thread (Send).
    let q = p.clone();
    std::thread::spawn(move || q.step(&[0.0]).map(|s| s.t))
        .join()
        .unwrap()
        .unwrap();
}

#[test]
fn seeds_and_noise_are_reproducible() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let opts = SimOptions {
        instance: Some("noisy".into()),
        noise: vec![0.01],
        seed: 9,
        ..Default::default()
    };
    let _h = SimServer::spawn(&rt, &cfg, pendulum(), opts).unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", Some("noisy")).unwrap();
    let run = |seed| {
        let mut v = vec![p.reset(Some(seed)).unwrap().state];
        for _ in 0..5 {
            v.push(p.step(&[0.3]).unwrap().state);
        }
        v
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a, b);
    assert_ne!(a[0], c[0]);
    // Initial state within nominal ± init_spread.
    let (nom, spread) = (pendulum().initial_state(), pendulum().init_spread());
    for s in [&a[0], &c[0]] {
        for i in 0..2 {
            assert!((s[i] - nom[i]).abs() <= spread[i]);
        }
    }
    // The noise acts: a noisy step differs from the deterministic model.
    let mut next = vec![0.0; 2];
    Pendulum::default().step(&a[0], &[0.3], &mut next);
    assert_ne!(next, a[1]);
    assert!((next[0] - a[1][0]).abs() < 0.1);
    // reset(None) is the nominal state.
    assert_eq!(p.reset(None).unwrap().state, nom);
}

#[test]
fn bad_requests_get_error_replies_and_the_server_keeps_serving() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let h = SimServer::spawn(
        &rt,
        &cfg,
        pendulum(),
        SimOptions {
            instance: Some("e1".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", Some("e1")).unwrap();
    match p.step(&[0.0]) {
        Err(LinkError::Remote { code, .. }) => assert_eq!(code, "not_reset"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(p.step(&[0.0, 1.0]), Err(LinkError::Dim { .. })));
    let keys = cfg.instance_keys("pendulum", "e1").unwrap();
    let raw = |key: &zenoh::key_expr::KeyExpr<'static>, payload: Vec<u8>| -> Reply {
        let rx = rt
            .get(key)
            .payload(payload)
            .timeout(Duration::from_secs(2))
            .wait()
            .unwrap();
        let r = rx.recv_timeout(Duration::from_secs(3)).unwrap().unwrap();
        decode_reply(&r.result().unwrap().payload().to_bytes()).unwrap()
    };
    let cases: Vec<(Vec<u8>, ErrorCode, &str)> = vec![
        (b"garbage".to_vec(), ErrorCode::BadFrame, "shorter"),
        (
            b"HB\x07\x00\x02\x00\x00\x00{}".to_vec(),
            ErrorCode::Version,
            "version 7",
        ),
        (
            hetbo_link::wire::encode_step_request(&[1.0, 2.0]),
            ErrorCode::BadRequest,
            "expected [1]",
        ),
        (
            hetbo_link::wire::Request::Describe {
                options: Default::default(),
            }
            .encode(),
            ErrorCode::BadRequest,
            "step queryable got a describe",
        ),
        (
            hetbo_link::wire::encode_rollout_request(&[0.0; 3], &[0.0; 4], 2, 2, 1),
            ErrorCode::BadRequest,
            "expected [2]",
        ),
    ];
    for (i, (bytes, code, needle)) in cases.into_iter().enumerate() {
        let key = if i == 4 { &keys.rollout } else { &keys.step };
        match raw(key, bytes) {
            Reply::Error(e) => {
                assert_eq!(e.code, code, "{}", e.message);
                assert!(e.message.contains(needle), "{} lacks {needle}", e.message);
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(h.stats().rejects.bad_frame(), 1);
    assert_eq!(h.stats().rejects.version(), 1);
    assert!(h.stats().errors() >= 6);
    // Still serving.
    p.reset(Some(0)).unwrap();
    p.step(&[0.1]).unwrap();
}

#[test]
fn stopped_simulator_gives_the_clear_error_within_the_timeout() {
    let (cfg, _) = config(800);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let h = SimServer::spawn(
        &sim,
        &cfg,
        pendulum(),
        SimOptions {
            instance: Some("gone".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", Some("gone")).unwrap();
    p.reset(Some(1)).unwrap();
    p.step(&[0.0]).unwrap();
    drop(h);
    sim.close().wait().unwrap();
    let t0 = Instant::now();
    let e = p.step(&[0.0]).unwrap_err();
    let took = t0.elapsed();
    let msg = e.to_string();
    assert!(matches!(e, LinkError::NoAnswer { .. }), "{msg}");
    assert!(
        msg.contains("no simulator answered on hetbo/sim/pendulum/gone/step within 800 ms"),
        "{msg}"
    );
    assert!(msg.contains("hetbo sim pendulum"), "{msg}");
    // Within the timeout plus the backstop, never a hang.
    assert!(took < Duration::from_millis(800 + 1000), "took {took:?}");
    assert!(
        discover(&rt, &cfg, Some("pendulum"), Duration::from_millis(300))
            .unwrap()
            .is_empty()
    );
}

#[test]
fn nothing_announced_is_a_clear_error() {
    let (mut cfg, _) = config(300);
    cfg.timeouts.discovery_ms = 300;
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let e = PlantClient::connect_by_name(&rt, &cfg, "acrobot", None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no simulator acrobot is announced on hetbo/alive/acrobot/*"),
        "{e}"
    );
    let a = hetbo_link::SimAddress {
        name: "acrobot".into(),
        instance: "nope".into(),
    };
    let e = PlantClient::connect(&rt, &cfg, &a).unwrap_err().to_string();
    assert!(
        e.starts_with("no simulator answered on hetbo/sim/acrobot/nope/describe within 300 ms"),
        "{e}"
    );
}

#[test]
fn simulator_started_first_meets_the_runtime_started_later() {
    let (cfg, _) = config(2000);
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let _h = SimServer::spawn(
        &sim,
        &cfg,
        pendulum(),
        SimOptions {
            instance: Some("early".into()),
            ..Default::default()
        },
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", Some("early")).unwrap();
    p.reset(None).unwrap();
}

#[test]
fn discovery_lists_every_instance() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let s1 = open_session(&cfg, Role::Simulator).unwrap();
    let s2 = open_session(&cfg, Role::Simulator).unwrap();
    let _a = SimServer::spawn(
        &s1,
        &cfg,
        pendulum(),
        SimOptions {
            instance: Some("p1".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let _b = SimServer::spawn(
        &s2,
        &cfg,
        pendulum(),
        SimOptions {
            instance: Some("p2".into()),
            ..Default::default()
        },
    )
    .unwrap();
    let _c = SimServer::spawn(
        &s2,
        &cfg,
        Builtin::from_name("unicycle").unwrap(),
        SimOptions {
            instance: Some("u1".into()),
            ..Default::default()
        },
    )
    .unwrap();
    wait_for(&rt, &cfg, "pendulum", Some("p2"), cfg.timeouts.discovery()).unwrap();
    wait_for(&rt, &cfg, "pendulum", Some("p1"), cfg.timeouts.discovery()).unwrap();
    wait_for(&rt, &cfg, "unicycle", Some("u1"), cfg.timeouts.discovery()).unwrap();
    let p = discover(&rt, &cfg, Some("pendulum"), Duration::from_millis(500)).unwrap();
    let ids: Vec<_> = p.iter().map(|a| a.to_string()).collect();
    assert_eq!(ids, ["pendulum/p1", "pendulum/p2"]);
    let all = list(&rt, &cfg, None, Duration::from_millis(500)).unwrap();
    let got: Vec<_> = all
        .iter()
        .map(|l| {
            (
                l.address.to_string(),
                l.description.as_ref().map(|d| d.state_dim).unwrap(),
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            ("pendulum/p1".to_string(), 2),
            ("pendulum/p2".to_string(), 2),
            ("unicycle/u1".to_string(), 5)
        ]
    );
}
