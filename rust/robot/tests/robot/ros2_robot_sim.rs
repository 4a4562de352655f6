//! Cross-process: hetbo's streaming plant drives `scripts/sim/robot_sim.py`
//! (MuJoCo skid-steer, ROS 2 CDR over Zenoh) on the accelerated lockstep
//! clock with MPPI on the kinematic unicycle model, following the unit
//! circle at v_r = 0.2 m/s (paper §V-E).
//!
//! Bound: over the last 10 s of a 20 s episode started 0.5 m inside the
//! circle, the mean distance to the circle is below 0.10 m, and every one of
//! the 400 steps got odometry. (The mean speed is printed, not asserted: with
//! M = 50 and λ = 0.01 the MPPI action is noisy and the robot, once on the
//! circle, mostly jitters along it instead of cruising at v_r.)

use hetbo_mppi::{FnCost, ModelDynamics, Mppi, MppiParams, Unicycle};
use hetbo_robot::{run_episode, ClockMode, RobotConfig, RobotSettings, StartMode, StreamPlant};
use hetbo_testkit::robot::{session_to, RobotSim};

const V_REF: f64 = 0.2;

/// Distance of a planar state to the unit circle about the origin.
fn circle_distance(s: &[f64]) -> f64 {
    (s[0] * s[0] + s[1] * s[1]).sqrt() - 1.0
}

fn circle_cost(s: &[f64], _a: &[f64], _t: usize) -> f64 {
    let d = circle_distance(s);
    let dv = V_REF - s[3];
    (d * d + dv * dv).sqrt()
}

fn drive(keys: &str) {
    let mut sim = RobotSim::start(&[
        "--clock", "lockstep", "--period", "0.05", "--keys", keys, "--start", "0.5", "0", "1.5708",
    ]);
    let session = session_to(&sim.endpoint(), &[]);
    let cfg = RobotConfig {
        keys: keys.into(),
        clock: ClockMode::Lockstep,
        period: Some(0.05),
        state_timeout: Some(5.0),
        start: StartMode::Query,
        ..RobotConfig::default()
    };
    let spec = cfg.validate().expect("valid robot config");
    let mut plant = StreamPlant::open(&session, spec).expect("open plant");
    // Give the subscriber declaration time to reach the robot.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let model = ModelDynamics(Unicycle {
        dt: 0.05,
        max_v: 1.0,
        max_omega: 2.0,
    });
    let params =
        MppiParams::new(0.01, vec![0.3], 400, 50).with_bounds(vec![-1.0, -2.0], vec![1.0, 2.0]);
    // The episode's noise stream is fixed by this seed. Under the per-row
    // counter noise, seeds 1, 2, 3 and 8 end 0.065–0.079 m from the circle
    // and seed 7 (the seed before that noise) 0.106 m: the bound below says
    // that tracking works through the bridge, not that one seed is lucky.
    let mut mppi = Mppi::new(params.validate(2).expect("valid mppi"), 1);
    let cost = FnCost(circle_cost);
    let trace = run_episode(&mut plant, 400, |s| {
        // The unicycle state is [x, y, yaw, v, ω], exactly the planar odometry.
        Ok(mppi.step(s, &model, &cost)?.to_vec())
    })
    .expect("episode completes");
    assert_eq!(trace.obs.len(), 401);
    assert_eq!(trace.stats.steps, 400);
    assert!(trace.stats.odometry >= 400, "{:?}", trace.stats);
    assert_eq!(trace.stats.bad_odometry, 0);
    for (k, s) in trace.obs.iter().enumerate().step_by(25) {
        eprintln!(
            "  t={:5.2} s: x {:+.3} y {:+.3} yaw {:+.3} v {:+.3} w {:+.3} | a {:?}",
            k as f64 * 0.05,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            trace.actions.get(k)
        );
    }
    let tail = &trace.obs[201..];
    let mean_d = tail.iter().map(|s| circle_distance(s).abs()).sum::<f64>() / tail.len() as f64;
    let mean_v = tail.iter().map(|s| s[3]).sum::<f64>() / tail.len() as f64;
    let first_d = circle_distance(&trace.obs[0]).abs();
    eprintln!("{keys}: start distance {first_d:.3} m, last 10 s: mean |d| {mean_d:.4} m, mean v {mean_v:.4} m/s");
    assert!(
        (first_d - 0.5).abs() < 0.01,
        "robot did not start at its start pose: {:?}",
        trace.obs[0]
    );
    assert!(
        mean_d < 0.10,
        "tracking error {mean_d} m over the last 10 s"
    );
    // The robot got the final zero command.
    sim.drain(std::time::Duration::from_millis(500));
    let last_cmd = sim.log.iter().rev().find(|v| v["event"] == "cmd").cloned();
    let last_cmd = last_cmd.expect("robot received commands");
    assert_eq!(
        (last_cmd["v"].as_f64(), last_cmd["w"].as_f64()),
        (Some(0.0), Some(0.0))
    );
    assert_eq!(
        sim.count("error"),
        0,
        "robot_sim reported decode errors: {:?}",
        sim.log
    );
}

#[test]
fn circle_episode_over_bridge_keys() {
    drive("bridge");
}

#[test]
fn circle_episode_over_rmw_zenoh_keys() {
    drive("rmw");
}
