//! The simulator server against requests of any shape, models that panic,
//! and the runtime side against replies it must tolerate or time out on.
//! Real Zenoh sessions on loopback; every wait has a timeout.

use crate::common::config;
use hetbo_link::wire::{decode_reply, ErrorCode, Reply, RolloutReply, VERSION};
use hetbo_link::{
    discover, open_session, Channel, Description, Kind, LinkError, PlantClient, Role, SimOptions,
    SimServer, SimService,
};
use hetbo_mppi::{Builtin, Dynamics, Model};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::key_expr::KeyExpr;
use zenoh::query::Query;
use zenoh::Wait;

fn pendulum() -> Builtin {
    Builtin::from_name("pendulum").unwrap()
}

fn named(instance: &str) -> SimOptions {
    SimOptions {
        instance: Some(instance.into()),
        ..Default::default()
    }
}

/// A frame with a hand-written header.
fn frame(header: &Value, payload: &[f64]) -> Vec<u8> {
    let h = header.to_string();
    let mut v = b"HB".to_vec();
    v.extend_from_slice(&VERSION.to_le_bytes());
    v.extend_from_slice(&(h.len() as u32).to_le_bytes());
    v.extend_from_slice(h.as_bytes());
    for x in payload {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v
}

/// Sends raw bytes as a query and decodes the reply, waiting at most 5 s.
fn ask(rt: &zenoh::Session, key: &KeyExpr<'static>, payload: Vec<u8>) -> Reply {
    let rx = rt
        .get(key)
        .payload(payload)
        .timeout(Duration::from_secs(5))
        .wait()
        .expect("query");
    let r = rx
        .recv_timeout(Duration::from_secs(6))
        .expect("reply channel")
        .unwrap_or_else(|| panic!("no reply on {key} within 6 s"));
    let bytes = match r.result() {
        Ok(s) => s.payload().to_bytes().into_owned(),
        Err(e) => e.payload().to_bytes().into_owned(),
    };
    decode_reply(&bytes).unwrap_or_else(|e| panic!("undecodable reply on {key}: {e}"))
}

fn error_of(r: Reply) -> (ErrorCode, String) {
    match r {
        Reply::Error(e) => (e.code, e.message),
        other => panic!("expected an error reply, got {other:?}"),
    }
}

#[test]
fn zero_sized_rollouts_are_refused_and_the_simulator_keeps_serving() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let h = SimServer::spawn(&sim, &cfg, pendulum(), named("z0")).unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", Some("z0")).unwrap();
    let keys = cfg.instance_keys("pendulum", "z0").unwrap();
    for (m, t) in [
        (0, 10),
        (10, 0),
        (0, 0),
        (1_000_000_000, 0),
        (0, 1_000_000_000),
    ] {
        let req = hetbo_link::wire::encode_rollout_request(&[0.0, 0.0], &[], m, t, 1);
        let (code, msg) = error_of(ask(&rt, &keys.rollout, req));
        assert_eq!(code, ErrorCode::BadRequest, "{msg}");
        assert!(
            msg.contains(&format!("controls have shape [{m}, {t}, 1]"))
                && msg.contains("must be ≥ 1"),
            "{msg}"
        );
    }
    // The runtime side gets the same answer as a refusal, not a hang.
    match p.rollout(&[0.0, 0.0], &[], 0, 10, &mut []) {
        Err(LinkError::Remote { code, message, .. }) => {
            assert_eq!(code, "bad_request", "{message}")
        }
        other => panic!("{other:?}"),
    }
    // Still serving, and still announced.
    p.reset(Some(1)).unwrap();
    p.step(&[0.5]).unwrap();
    let mut out = vec![0.0; 3 * 4 * 2];
    p.rollout(&[0.1, 0.0], &[0.2; 12], 3, 4, &mut out).unwrap();
    assert!(
        discover(&rt, &cfg, Some("pendulum"), Duration::from_millis(500))
            .unwrap()
            .iter()
            .any(|a| a.instance == "z0")
    );
    assert!(h.stats().errors() >= 6);
}

/// A model with a bug: its step panics on a large action.
#[derive(Debug, Clone)]
struct Fragile(Builtin);

impl Model for Fragile {
    fn name(&self) -> &'static str {
        "fragile"
    }
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    fn state_names(&self) -> &'static [&'static str] {
        self.0.state_names()
    }
    fn action_names(&self) -> &'static [&'static str] {
        self.0.action_names()
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.0.action_bounds()
    }
    fn initial_state(&self) -> Vec<f64> {
        self.0.initial_state()
    }
    fn init_spread(&self) -> Vec<f64> {
        self.0.init_spread()
    }
    fn step(&self, state: &[f64], action: &[f64], next: &mut [f64]) {
        assert!(
            action[0] < 1.5,
            "fragile model: action {} too large",
            action[0]
        );
        self.0.step(state, action, next);
    }
}

#[test]
fn a_panic_in_the_model_is_answered_as_internal_and_serving_goes_on() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let h = SimServer::spawn(&sim, &cfg, Fragile(pendulum()), named("f1")).unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "fragile", Some("f1")).unwrap();
    p.reset(Some(0)).unwrap();
    for round in 0..3 {
        match p.step(&[1.9]) {
            Err(LinkError::Remote { code, message, .. }) => {
                assert_eq!(code, "internal", "{message}");
                assert!(
                    message.contains("step: the simulator failed on this request")
                        && message.contains("action 1.9 too large")
                        && message.contains("keeps serving"),
                    "{message}"
                );
            }
            other => panic!("round {round}: {other:?}"),
        }
        // The same queryable answers the next request.
        p.step(&[0.5]).unwrap();
    }
    let mut out = vec![0.0; 2 * 2 * 2];
    match p.rollout(&[0.0, 0.0], &[0.1, 1.9, 0.1, 0.1], 2, 2, &mut out) {
        Err(LinkError::Remote { code, .. }) => assert_eq!(code, "internal"),
        other => panic!("{other:?}"),
    }
    p.rollout(&[0.0, 0.0], &[0.1; 4], 2, 2, &mut out).unwrap();
    assert_eq!(h.stats().errors(), 4);
}

/// A describe reply for a fake one-dimensional plant `name/instance`.
fn fake_description(name: &str, instance: &str) -> Description {
    Description {
        name: name.into(),
        instance: instance.into(),
        kind: Kind::Builtin,
        state_dim: 1,
        obs_dim: 1,
        action_dim: 1,
        dt: 0.1,
        action_lo: vec![-1.0],
        action_hi: vec![1.0],
        state_names: vec!["x".into()],
        obs_names: vec!["x".into()],
        action_names: vec!["u".into()],
        rollout: true,
        reward: false,
        deterministic: false,
    }
}

/// Declares a queryable on `key` answering every query with `answer`
/// (`None`: keep the query and never answer it).
fn queryable(
    sim: &zenoh::Session,
    key: &KeyExpr<'static>,
    answer: impl Fn(&[u8]) -> Option<Vec<u8>> + Send + Sync + 'static,
    held: Arc<Mutex<Vec<Query>>>,
) -> zenoh::query::Queryable<()> {
    sim.declare_queryable(key.clone())
        .callback(move |q: Query| {
            let bytes = q
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            match answer(&bytes) {
                Some(reply) => {
                    let _ = q.reply(q.key_expr().clone(), reply).wait();
                }
                None => held.lock().unwrap().push(q),
            }
        })
        .wait()
        .unwrap()
}

/// The liveliness token a simulator declares, so that the runtime waits
/// for the fake one as for a real one.
fn announce(sim: &zenoh::Session, key: &KeyExpr<'static>) -> zenoh::liveliness::LivelinessToken {
    sim.liveliness().declare_token(key.clone()).wait().unwrap()
}

#[test]
fn rollout_reply_with_an_unknown_header_field_is_accepted() {
    let (cfg, _) = config(2000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let keys = cfg.instance_keys("newer", "n1").unwrap();
    let held = Arc::new(Mutex::new(Vec::new()));
    let d = Reply::Describe(fake_description("newer", "n1")).encode();
    let _qd = queryable(&sim, &keys.describe, move |_| Some(d.clone()), held.clone());
    // A newer simulator adds an optional field to its rollout replies.
    let _qr = queryable(
        &sim,
        &keys.rollout,
        |_| {
            let h = json!({"op": "rollout", "arrays": [["obs", [2, 1, 1]]], "sim_time_s": 0.002});
            Some(frame(&h, &[0.25, 0.5]))
        },
        held.clone(),
    );
    let _token = announce(&sim, &keys.liveliness);
    let p = PlantClient::connect_by_name(&rt, &cfg, "newer", Some("n1")).unwrap();
    let mut out = [0.0; 2];
    p.rollout(&[0.0], &[0.1, 0.2], 2, 1, &mut out).unwrap();
    assert_eq!(out, [0.25, 0.5]);
    let m = p.remote_model().unwrap();
    let mut out = [0.0; 2];
    m.rollout(&[0.0], &[0.1, 0.2], 2, 1, &mut out).unwrap();
    assert_eq!(out, [0.25, 0.5]);
    assert_eq!(p.rejects().total(), 0);
}

#[test]
fn a_step_past_its_timeout_is_reported_as_no_answer() {
    let (cfg, _) = config(400);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let keys = cfg.instance_keys("slow", "s1").unwrap();
    let held = Arc::new(Mutex::new(Vec::new()));
    let d = Reply::Describe(fake_description("slow", "s1")).encode();
    let _qd = queryable(&sim, &keys.describe, move |_| Some(d.clone()), held.clone());
    // A simulator that takes its time: it answers nothing before the timeout.
    let _qs = queryable(&sim, &keys.step, |_| None, held.clone());
    let _token = announce(&sim, &keys.liveliness);
    let p = PlantClient::connect_by_name(&rt, &cfg, "slow", Some("s1")).unwrap();
    for _ in 0..2 {
        let t0 = Instant::now();
        let e = p.step(&[0.0]).unwrap_err();
        let took = t0.elapsed();
        let msg = e.to_string();
        assert!(matches!(e, LinkError::NoAnswer { .. }), "{msg}");
        assert!(
            msg.contains("no simulator answered on hetbo/sim/slow/s1/step within 400 ms"),
            "{msg}"
        );
        assert!(
            took >= Duration::from_millis(390) && took < Duration::from_millis(400 + 1000),
            "took {took:?}"
        );
    }
    assert!(held.lock().unwrap().len() >= 2, "the step queries arrived");
    assert_eq!(p.rejects().total(), 0, "a timeout is not a malformed reply");
}

// ------------------------------------------------------------------ fuzz

/// A declared dimension: zero, small, large, or huge.
fn dim(rng: &mut ChaCha8Rng) -> u64 {
    match rng.random_range(0..12) {
        0 | 1 => 0,
        2..=4 => rng.random_range(1..4),
        5 | 6 => rng.random_range(4..40),
        7 => 1_000_000_000,
        8 => rng.random_range(1..=1_000_000_000),
        9 => u64::from(rng.random::<u32>()) * u64::from(rng.random::<u32>()),
        _ => 1,
    }
}

fn value(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..50) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => 1e300,
        _ => rng.random_range(-10.0..10.0),
    }
}

/// One random step or rollout request for the pendulum (state 2, action 1):
/// mostly well-declared shapes with zero, huge or wrong dimensions, payloads
/// that fit their declaration or are short, and now and then the wrong
/// channel. Returns the channel, the frame and, when the frame is well formed
/// for the pendulum, what its reply must be.
fn case(rng: &mut ChaCha8Rng) -> (Channel, Vec<u8>, Expect) {
    let rollout = rng.random_bool(0.6);
    let shape = |rng: &mut ChaCha8Rng, nominal: &[u64]| -> Vec<u64> {
        if rng.random_bool(0.8) {
            nominal
                .iter()
                .map(|&d| if rng.random_bool(0.15) { dim(rng) } else { d })
                .collect()
        } else {
            (0..rng.random_range(0..=4)).map(|_| dim(rng)).collect()
        }
    };
    let arrays: Vec<(&str, Vec<u64>)> = if rollout {
        let (m, t) = (dim(rng), dim(rng));
        vec![
            ("state", shape(rng, &[2])),
            ("controls", shape(rng, &[m, t, 1])),
        ]
    } else {
        vec![("action", shape(rng, &[1]))]
    };
    let declared: Option<u64> = arrays
        .iter()
        .map(|(_, s)| s.iter().try_fold(1u64, |n, &d| n.checked_mul(d)))
        .try_fold(0u64, |acc, n| acc.checked_add(n?));
    let fits = rng.random_bool(0.6);
    let n = match declared {
        Some(n) if fits && n <= 20_000 => n as usize,
        _ => rng.random_range(0..48),
    };
    let payload: Vec<f64> = (0..n).map(|_| value(rng)).collect();
    let op = if rollout { "rollout" } else { "step" };
    let decl: Vec<Value> = arrays.iter().map(|(n, s)| json!([n, s])).collect();
    let bytes = frame(&json!({"op": op, "arrays": decl}), &payload);
    let channel = match (rng.random_bool(0.95), rollout) {
        (true, true) | (false, false) => Channel::Rollout,
        _ => Channel::Step,
    };
    let well_formed = declared == Some(n as u64)
        && payload.iter().all(|x| x.is_finite())
        && channel
            == if rollout {
                Channel::Rollout
            } else {
                Channel::Step
            };
    let expect = match (well_formed, arrays.as_slice()) {
        (true, [("state", s), ("controls", c)]) if s == &[2] && c.len() == 3 && c[2] == 1 => {
            if c[0] == 0 || c[1] == 0 {
                Expect::ZeroShape(format!("[{}, {}, 1]", c[0], c[1]))
            } else {
                Expect::Rollout((c[0] * c[1] * 2) as usize)
            }
        }
        (true, [("action", a)]) if a == &[1] => Expect::Step,
        _ => Expect::Refusal,
    };
    (channel, bytes, expect)
}

#[derive(Debug)]
enum Expect {
    /// A rollout with this many observation values.
    Rollout(usize),
    /// A step of the pendulum.
    Step,
    /// A well-formed rollout with M or T zero: refused naming the shape.
    ZeroShape(String),
    /// Anything else: an error reply that is not `internal`.
    Refusal,
}

/// Checks one reply against what its request deserves; `Err` says why not.
fn check(reply: &[u8], expect: &Expect) -> Result<(), String> {
    let r = decode_reply(reply).map_err(|e| format!("undecodable reply: {e}"))?;
    match (expect, &r) {
        (Expect::Rollout(n), Reply::Rollout(RolloutReply { obs, .. })) if obs.len() == *n => Ok(()),
        (Expect::Step, Reply::Step(s)) if s.obs.len() == 2 => Ok(()),
        (Expect::ZeroShape(shape), Reply::Error(e))
            if e.code == ErrorCode::BadRequest
                && e.message.contains(shape.as_str())
                && e.message.contains("must be ≥ 1") =>
        {
            Ok(())
        }
        (Expect::Refusal, Reply::Error(e)) if e.code != ErrorCode::Internal => Ok(()),
        _ => Err(format!("expected {expect:?}, got {r:?}")),
    }
}

/// 100 000 random step and rollout requests through the request handling of
/// a simulator, in-process: every one is answered with a reply that fits it.
#[test]
fn fuzz_request_shapes_in_process() {
    let svc = SimService::new(pendulum(), named("fz")).unwrap();
    let reset = hetbo_link::wire::Request::Reset {
        seed: Some(3),
        options: Default::default(),
    }
    .encode();
    assert!(matches!(
        decode_reply(&svc.answer(Channel::Reset, &reset)),
        Ok(Reply::Reset(_))
    ));
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let mut seen = [0usize; 4];
    for i in 0..100_000 {
        let (channel, bytes, expect) = case(&mut rng);
        seen[match expect {
            Expect::Rollout(_) => 0,
            Expect::Step => 1,
            Expect::ZeroShape(_) => 2,
            Expect::Refusal => 3,
        }] += 1;
        let reply = svc.answer(channel, &bytes);
        if let Err(why) = check(&reply, &expect) {
            let header = String::from_utf8_lossy(&bytes[8..bytes.len().min(300)]);
            panic!("case {i} ({channel:?}, {header}): {why}");
        }
    }
    // Every kind of case was exercised.
    assert!(seen.iter().all(|&n| n >= 1000), "{seen:?}");
    assert_eq!(svc.stats().requests(), 100_001);
}

/// A sample of the same requests over Zenoh to a running simulator; then a
/// well-formed episode still works and the simulator is still announced.
#[test]
fn fuzz_request_shapes_over_zenoh() {
    let (cfg, _) = config(5000);
    let rt = open_session(&cfg, Role::Runtime).unwrap();
    let sim = open_session(&cfg, Role::Simulator).unwrap();
    let h = SimServer::spawn(&sim, &cfg, pendulum(), named("fzz")).unwrap();
    let p = PlantClient::connect_by_name(&rt, &cfg, "pendulum", Some("fzz")).unwrap();
    p.reset(Some(3)).unwrap();
    let keys = cfg.instance_keys("pendulum", "fzz").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0xfeed);
    for i in 0..3000 {
        let (channel, bytes, expect) = case(&mut rng);
        let key = match channel {
            Channel::Rollout => &keys.rollout,
            _ => &keys.step,
        };
        let rx = rt
            .get(key)
            .payload(bytes.clone())
            .timeout(Duration::from_secs(5))
            .wait()
            .unwrap();
        let r = rx
            .recv_timeout(Duration::from_secs(6))
            .ok()
            .flatten()
            .unwrap_or_else(|| panic!("case {i}: no reply within 6 s"));
        let reply = match r.result() {
            Ok(s) => s.payload().to_bytes().into_owned(),
            Err(e) => e.payload().to_bytes().into_owned(),
        };
        if let Err(why) = check(&reply, &expect) {
            let header = String::from_utf8_lossy(&bytes[8..bytes.len().min(300)]);
            panic!("case {i} ({channel:?}, {header}): {why}");
        }
    }
    p.reset(Some(4)).unwrap();
    assert_eq!(p.step(&[0.3]).unwrap().obs.len(), 2);
    assert!(
        discover(&rt, &cfg, Some("pendulum"), Duration::from_millis(500))
            .unwrap()
            .iter()
            .any(|a| a.instance == "fzz")
    );
    assert!(h.stats().requests() >= 3003);
}
