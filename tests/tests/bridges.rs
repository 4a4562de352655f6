//! The runtime (this process, hetbo-link's client) against the Python bridges
//! (child processes) over Zenoh on tcp/127.0.0.1, each test on its own free
//! port. Every wait is bounded by a timeout from pubsub.toml or the harness.

use hetbo_link::wire::{self, Reply};
use hetbo_link::{LinkError, PlantClient};
use hetbo_mppi::{Builtin, Cost, CostBatch, Dynamics, Model, Mppi, MppiParams};
use hetbo_testkit::bridge::Runtime;
use hetbo_testkit::{fmu_required, python_required};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// One deterministic torque sequence within ±2 N·m (and beyond, to check clamping).
fn torques(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 2.2 * (0.37 * k as f64).sin() * (0.11 * k as f64).cos())
        .collect()
}

/// Test 1. Built-in pendulum (hetbo-mppi), MuJoCo pendulum (models/pendulum.xml
/// through mujoco_bridge.py) and FMU pendulum (models/fmu/pendulum.fmu through
/// fmu_bridge.py) under one action sequence from the nominal state.
///
/// Tolerances: the FMU runs hetbo-mppi's own `Pendulum::step`, so it must be
/// bit-identical. MuJoCo integrates the same uniform rod (I = ml²/3) with its
/// semi-implicit Euler at the same dt, the built-in scheme, so only rounding
/// differs: 1e-9 over 100 steps — provided |θ̇| stays under the built-in
/// 8 rad/s clip, which MuJoCo does not have (asserted as the premise).
#[test]
fn pendulum_builtin_mujoco_fmu_agree() {
    let py = python_required();
    let fmu_path = fmu_required("pendulum");
    let rt = Runtime::new().expect("runtime session");
    let (_mj, mj) = rt
        .bridge(&py, "mujoco_bridge.py", &["--mjcf", "models/pendulum.xml"])
        .expect("mujoco bridge");
    let fmu_arg = fmu_path.display().to_string();
    let (_fm, fm) = rt
        .bridge(&py, "fmu_bridge.py", &["--fmu", &fmu_arg])
        .expect("fmu bridge");

    let model = Builtin::from_name("pendulum").expect("built-in");
    let mut s = model.initial_state();
    let mut next = vec![0.0; 2];
    let r_mj = mj.reset(None).expect("mujoco reset");
    let r_fm = fm.reset(None).expect("fmu reset");
    assert_eq!(r_mj.obs, s);
    assert_eq!(r_fm.obs, s);
    let mut worst: f64 = 0.0;
    for (k, u) in torques(100).into_iter().enumerate() {
        model.step(&s, &[u], &mut next);
        s.copy_from_slice(&next);
        assert!(
            s[1].abs() < 8.0,
            "premise: step {k} reaches the 8 rad/s clip"
        );
        let o_mj = mj.step(&[u]).expect("mujoco step").obs;
        let o_fm = fm.step(&[u]).expect("fmu step").obs;
        assert_eq!(o_fm, s, "FMU differs from the built-in model at step {k}");
        for i in 0..2 {
            worst = worst.max((o_mj[i] - s[i]).abs());
        }
    }
    assert!(
        worst < 1e-9,
        "MuJoCo pendulum deviates by {worst:e} from the built-in model"
    );
    eprintln!("pendulum: max |MuJoCo - built-in| over 100 steps = {worst:e}; FMU bit-identical");
}

/// Test 1 for FMI 3.0: the FMU pendulum packed as FMI 3.0
/// (models/fmu/pendulum_fmi3.fmu, the `fmi3*` API of the same library)
/// through fmu_bridge.py's FMI 3.0 path, under test 1's action sequence.
/// Tolerance as for the FMI 2.0 FMU in test 1: bit-identical, since behind
/// `fmi3DoStep` runs hetbo-mppi's own `Pendulum::step`. The rollout path
/// (fmi3 FMU state get/set) is checked against the built-in model too.
#[test]
fn fmi3_pendulum_bridge_matches_builtin() {
    let py = python_required();
    let path = fmu_required("pendulum_fmi3");
    let rt = Runtime::new().expect("runtime session");
    let arg = path.display().to_string();
    let (_b, plant) = rt
        .bridge(&py, "fmu_bridge.py", &["--fmu", &arg])
        .expect("FMI 3.0 fmu bridge");
    let d = plant.description().clone();
    assert!(
        d.rollout,
        "the FMI 3.0 pendulum declares canGetAndSetFMUState"
    );
    assert_eq!((d.obs_dim, d.action_dim, d.dt), (2, 1, 0.05));

    let model = Builtin::from_name("pendulum").expect("built-in");
    let mut s = model.initial_state();
    let mut next = vec![0.0; 2];
    assert_eq!(plant.reset(None).expect("reset").obs, s);
    let mut last = None;
    for (k, u) in torques(100).into_iter().enumerate() {
        model.step(&s, &[u], &mut next);
        s.copy_from_slice(&next);
        let r = plant.step(&[u]).expect("FMI 3.0 step");
        assert_eq!(
            r.obs, s,
            "FMI 3.0 FMU differs from the built-in model at step {k}"
        );
        assert!(!r.terminated);
        last = Some(r);
    }
    let Some(last) = last else { return };
    assert!((last.t - 5.0).abs() < 1e-9, "t = {}", last.t);

    // Rollout from the final state (two sequences, ten steps) against the
    // built-in model rolled out by hand from the same state.
    let (m, h) = (2, 10);
    let controls: Vec<f64> = (0..m * h).map(|i| 2.5 * (0.7 * i as f64).cos()).collect();
    let mut out = vec![0.0; m * h * 2];
    plant
        .rollout(&last.state, &controls, m, h, &mut out)
        .expect("FMI 3.0 rollout");
    let (lo, hi) = model.action_bounds();
    for j in 0..m {
        let mut x = s.clone();
        for k in 0..h {
            // The bridge clamps to the inputs' min/max = the model's bounds.
            let u = controls[j * h + k].clamp(lo[0], hi[0]);
            model.step(&x, &[u], &mut next);
            x.copy_from_slice(&next);
            let o = &out[(j * h + k) * 2..(j * h + k + 1) * 2];
            assert_eq!(o, &x[..], "rollout {j} step {k}");
        }
    }
}

/// HalfCheetah-v5 running cost on obs = [qpos[1:] (8), qvel (9)]: the
/// negative forward speed qvel[0] = obs[8] plus Gymnasium's 0.1·|a|².
struct CheetahCost;

impl Cost for CheetahCost {
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), hetbo_mppi::BoxError> {
        for (k, c) in out.iter_mut().enumerate() {
            let o = &b.obs[k * b.obs_dim..(k + 1) * b.obs_dim];
            let a = &b.actions[k * b.action_dim..(k + 1) * b.action_dim];
            *c = -o[8] + 0.1 * a.iter().map(|x| x * x).sum::<f64>();
        }
        Ok(())
    }
}

/// Test 2. MPPI rolling out on the MuJoCo bridge's HalfCheetah physics
/// (RemoteModel, one rollout query per control step) runs 50 control steps
/// and moves forward.
#[test]
fn mppi_on_half_cheetah_bridge_moves_forward() {
    let py = python_required();
    let rt = Runtime::new().expect("runtime session");
    let (_b, plant) = rt
        .bridge(
            &py,
            "mujoco_bridge.py",
            &["--gym", "HalfCheetah-v5", "--threads", "2"],
        )
        .expect("bridge");
    let d = plant.description().clone();
    assert_eq!((d.state_dim, d.obs_dim, d.action_dim), (19, 17, 6));
    let model = plant.remote_model().expect("rollout model");
    assert_eq!(model.obs_dim(), 17);
    let p = MppiParams::new(0.1, vec![0.6; 6], 15, 48)
        .with_bounds(d.action_lo.clone(), d.action_hi.clone())
        .validate(6)
        .expect("params");
    let mut mppi = Mppi::new(p, 7);
    let first = plant.reset(Some(3)).expect("reset");
    let x0 = first.state[1]; // FULLPHYSICS: [time, qpos...], qpos[0] = root x
    let mut state = first.state;
    let mut reward = 0.0;
    for k in 0..50 {
        let a = mppi
            .step(&state, &model, &CheetahCost)
            .unwrap_or_else(|e| panic!("MPPI step {k}: {e}"))
            .to_vec();
        let r = plant
            .step(&a)
            .unwrap_or_else(|e| panic!("plant step {k}: {e}"));
        reward += r.reward.expect("HalfCheetah reports Gymnasium's reward");
        state = r.state;
    }
    let dx = state[1] - x0;
    eprintln!("half_cheetah: 50 MPPI steps moved {dx:.3} m, Gymnasium return {reward:.2}");
    assert!(
        dx > 0.5,
        "the cheetah moved {dx} m in 2.5 s; MPPI through the bridge should run forward"
    );
    assert!(reward > 0.0);
}

/// Test 3. A bridge killed mid-episode: the next step fails with a clear
/// "no simulator answered" error within the step timeout, never a hang.
#[test]
fn killed_bridge_gives_a_clear_error_within_the_timeout() {
    let py = python_required();
    let rt = Runtime::new().expect("runtime session");
    let (mut b, plant) = rt
        .bridge(&py, "mujoco_bridge.py", &["--mjcf", "models/pendulum.xml"])
        .expect("bridge");
    plant.reset(Some(1)).expect("reset");
    for _ in 0..5 {
        plant.step(&[0.5]).expect("step while alive");
    }
    b.kill();
    let timeout = Duration::from_millis(rt.cfg.timeouts.step_ms);
    let t0 = Instant::now();
    let err = plant
        .step(&[0.5])
        .expect_err("a step on a dead bridge must fail");
    let took = t0.elapsed();
    let msg = err.to_string();
    eprintln!("killed bridge: error after {took:?}: {msg}");
    assert!(
        matches!(err, LinkError::NoAnswer { .. }),
        "expected NoAnswer, got {err:?}"
    );
    assert!(
        msg.contains(&format!("hetbo/sim/pendulum/{}/step", b.address.instance)),
        "{msg}"
    );
    // Bounded by the timeout (plus the client's 250 ms backstop and slack for a loaded machine).
    assert!(
        took < timeout + Duration::from_secs(3),
        "took {took:?} with a {timeout:?} timeout"
    );
}

/// Test 4. An FMU without state support (pendulum_nostate.fmu) is served as
/// a plant; rolling out on it is refused — by the client (describe.rollout is
/// false) and by the bridge (an `unsupported` error reply).
#[test]
fn nostate_fmu_is_a_plant_and_refuses_rollouts() {
    let py = python_required();
    let path = fmu_required("pendulum_nostate");
    let rt = Runtime::new().expect("runtime session");
    let arg = path.display().to_string();
    let (_b, plant) = rt
        .bridge(&py, "fmu_bridge.py", &["--fmu", &arg])
        .expect("bridge");
    let d = plant.description();
    assert!(!d.rollout);
    let model = Builtin::from_name("pendulum").expect("built-in");
    let r = plant.reset(None).expect("reset");
    let mut s = model.initial_state();
    assert_eq!(r.obs, s);
    let mut next = vec![0.0; 2];
    for u in torques(20) {
        model.step(&s, &[u], &mut next);
        s.copy_from_slice(&next);
        assert_eq!(plant.step(&[u]).expect("plant step").obs, s);
    }
    let e = plant
        .remote_model()
        .expect_err("no rollout model without FMU state");
    assert!(matches!(e, LinkError::NoRollout(_)), "{e:?}");
    let mut out = vec![0.0; 2 * 3 * 2];
    let e = plant
        .rollout(&r.state, &[0.0; 6], 2, 3, &mut out)
        .expect_err("the bridge must refuse");
    let msg = e.to_string();
    eprintln!("nostate rollout: {msg}");
    match e {
        LinkError::Remote { code, message, .. } => {
            assert_eq!(code, "unsupported");
            assert!(message.contains("canGetAndSetFMUstate=false"), "{message}");
        }
        other => panic!("expected an unsupported error reply, got {other:?}"),
    }
    // Still a working plant afterwards.
    plant
        .step(&[0.0])
        .expect("plant step after the refused rollout");
}

fn raw_query(rt: &Runtime, key: &str, payload: Vec<u8>) -> Reply {
    let rx = rt
        .session
        .get(key)
        .payload(payload)
        .timeout(Duration::from_secs(10))
        .wait()
        .expect("query");
    let reply = rx
        .recv_timeout(Duration::from_secs(12))
        .expect("reply channel")
        .expect("a reply before the timeout");
    let bytes = match reply.result() {
        Ok(s) => s.payload().to_bytes().into_owned(),
        Err(e) => e.payload().to_bytes().into_owned(),
    };
    wire::decode_reply(&bytes).expect("the bridge's reply is a valid frame")
}

fn frame(header: &str, payload: &[f64]) -> Vec<u8> {
    let mut v = b"HB".to_vec();
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&(header.len() as u32).to_le_bytes());
    v.extend_from_slice(header.as_bytes());
    for x in payload {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v
}

/// Test 5. Bad requests — wrong shapes, NaN actions, unknown fields, bad
/// frames, another version — get error replies, and the bridges keep serving.
#[test]
fn bad_requests_get_error_replies_and_bridges_keep_serving() {
    let py = python_required();
    let path = fmu_required("pendulum");
    let rt = Runtime::new().expect("runtime session");
    let arg = path.display().to_string();
    let (_m, mj) = rt
        .bridge(&py, "mujoco_bridge.py", &["--mjcf", "models/pendulum.xml"])
        .expect("mujoco bridge");
    let (_f, fm) = rt
        .bridge(&py, "fmu_bridge.py", &["--fmu", &arg])
        .expect("fmu bridge");
    for plant in [&mj, &fm] {
        let a = plant.address().clone();
        let key = |op: &str| format!("hetbo/sim/{}/{}/{op}", a.name, a.instance);
        let step_before_reset = raw_query(
            &rt,
            &key("step"),
            frame(r#"{"op":"step","arrays":[["action",[1]]]}"#, &[0.0]),
        );
        // A bridge serves steps only after a reset.
        if let Reply::Error(e) = &step_before_reset {
            assert_eq!(e.code.as_str(), "not_reset");
        } else {
            panic!("{a}: step before reset answered {step_before_reset:?}");
        }
        plant.reset(Some(9)).expect("reset");
        let cases: Vec<(&str, Vec<u8>, &str, &str)> = vec![
            (
                "step",
                frame(r#"{"op":"step","arrays":[["action",[3]]]}"#, &[0.0; 3]),
                "bad_request",
                "shape [3]",
            ),
            (
                "step",
                frame(r#"{"op":"step","arrays":[["action",[1]]]}"#, &[f64::NAN]),
                "bad_request",
                "non-finite",
            ),
            (
                "step",
                frame(
                    r#"{"op":"step","arrays":[["action",[1]]],"actoin":1}"#,
                    &[0.0],
                ),
                "bad_request",
                "unknown",
            ),
            (
                "reset",
                frame(r#"{"op":"reset","arrays":[]}"#, &[]),
                "bad_request",
                "seed",
            ),
            (
                "reset",
                frame(r#"{"op":"reset","arrays":[],"seed":-3}"#, &[]),
                "bad_request",
                "seed",
            ),
            (
                "step",
                frame(r#"{"op":"step","arrays":[["action",[1]]]}"#, &[]),
                "bad_frame",
                "payload",
            ),
            (
                "step",
                b"XX\x01\x00\x02\x00\x00\x00{}".to_vec(),
                "bad_frame",
                "magic",
            ),
            (
                "step",
                b"HB\x07\x00\x02\x00\x00\x00{}".to_vec(),
                "version",
                "version 7",
            ),
            (
                "step",
                b"HB\x01\x00\x03\x00\x00\x00{x}".to_vec(),
                "bad_frame",
                "JSON",
            ),
            (
                "describe",
                frame(r#"{"op":"describe","arrays":[],"verbose":true}"#, &[]),
                "bad_request",
                "unknown",
            ),
            (
                "rollout",
                frame(
                    r#"{"op":"rollout","arrays":[["state",[1]],["controls",[1,1,1]]]}"#,
                    &[0.0, 0.0],
                ),
                "bad_request",
                "state has shape [1]",
            ),
        ];
        for (op, payload, code, words) in cases {
            match raw_query(&rt, &key(op), payload) {
                Reply::Error(e) => {
                    assert_eq!(e.code.as_str(), code, "{a} {op}: {}", e.message);
                    assert!(
                        e.message.contains(words),
                        "{a} {op}: message {:?} lacks {words:?}",
                        e.message
                    );
                }
                other => panic!("{a} {op}: expected an error reply, got {other:?}"),
            }
            // Keeps serving: a good step right after each bad request.
            plant
                .step(&[0.3])
                .unwrap_or_else(|e| panic!("{a}: step after a bad {op} request: {e}"));
        }
    }
}

fn options(pairs: &[(&str, serde_json::Value)]) -> hetbo_link::Options {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

/// Test 6. An experiment's `zenoh{ options = {…} }` reach the bridges in
/// describe and reset: the FMU bridge sets FMU variables named by options
/// as start values, the MuJoCo bridge checks `env` against the env it
/// serves, and an option a bridge does not take is refused by name.
#[test]
fn options_reach_the_bridges_in_describe_and_reset() {
    let py = python_required();
    let path = fmu_required("pendulum");
    let rt = Runtime::new().expect("runtime session");
    let arg = path.display().to_string();
    let (fb, plain) = rt
        .bridge(&py, "fmu_bridge.py", &["--fmu", &arg])
        .expect("fmu bridge");
    let a = plain.address().clone();
    let with = PlantClient::connect_with(
        &rt.session,
        &rt.cfg,
        &a,
        options(&[("theta_init", serde_json::json!(2.0))]),
    )
    .expect("the FMU bridge takes an FMU variable as an option");
    assert_eq!(with.reset(None).expect("reset").obs[0], 2.0);
    // Without options the nominal start again (the options are per request).
    assert_eq!(
        plain.reset(None).expect("reset").obs[0],
        std::f64::consts::PI
    );
    let e = PlantClient::connect_with(
        &rt.session,
        &rt.cfg,
        &a,
        options(&[("thetta_init", serde_json::json!(2.0))]),
    )
    .expect_err("no such variable");
    assert!(e.to_string().contains("thetta_init"), "{e}");
    drop(fb);

    let (_mb, gym) = rt
        .bridge(
            &py,
            "mujoco_bridge.py",
            &["--gym", "HalfCheetah-v5", "--threads", "1"],
        )
        .expect("mujoco bridge");
    let g = gym.address().clone();
    let ok = PlantClient::connect_with(
        &rt.session,
        &rt.cfg,
        &g,
        options(&[("env", serde_json::json!("HalfCheetah-v5"))]),
    )
    .expect("env matches");
    ok.reset(Some(1)).expect("reset with options");
    let e = PlantClient::connect_with(
        &rt.session,
        &rt.cfg,
        &g,
        options(&[("env", serde_json::json!("Hopper-v5"))]),
    )
    .expect_err("another env");
    let m = e.to_string();
    assert!(
        m.contains("Hopper-v5") && m.contains("HalfCheetah-v5"),
        "{m}"
    );
}
