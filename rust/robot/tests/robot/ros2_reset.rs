//! The robot's reset query reaches the robot whichever side listens
//! (`scripts/sim/robot_sim.py` in a separate process, loopback): a query
//! sent before the link is up finds no queryable and is sent again until the
//! robot answers or `start_timeout` is spent.

use hetbo_robot::{ClockMode, RobotConfig, RobotSettings, StartMode, StreamError, StreamPlant};
use hetbo_testkit::free_port;
use hetbo_testkit::robot::{session_listening, session_to, RobotSim};
use std::time::{Duration, Instant};

fn plant(session: &zenoh::Session, start_timeout: f64) -> StreamPlant {
    let cfg = RobotConfig {
        clock: ClockMode::Lockstep,
        period: Some(0.05),
        state_timeout: Some(5.0),
        start: StartMode::Query,
        start_timeout,
        ..RobotConfig::default()
    };
    StreamPlant::open(session, cfg.validate().expect("valid")).expect("open plant")
}

fn at_start(obs: &[f64]) {
    assert_eq!(obs.len(), 5, "{obs:?}");
    assert!(
        (obs[0] - 0.5).abs() < 0.01 && obs[1].abs() < 0.01,
        "the reset reply is not the start pose: {obs:?}"
    );
}

#[test]
fn reset_succeeds_when_hetbo_listens_and_the_robot_connects_later() {
    let ep = hetbo_testkit::loopback(free_port());
    let session = session_listening(&ep);
    let mut p = plant(&session, 60.0);
    // The robot starts now (Python and MuJoCo take a second or more to load)
    // and connects to hetbo's session: the first queries find nobody.
    let mut sim =
        RobotSim::spawn_connecting(&ep, &["--clock", "lockstep", "--start", "0.5", "0", "0"]);
    let t0 = Instant::now();
    let obs = p
        .reset()
        .expect("the reset query is retried until the robot answers");
    eprintln!("reset answered after {:.2} s", t0.elapsed().as_secs_f64());
    at_start(&obs);
    assert!(sim.wait_event("reset", Duration::from_secs(10)).is_some());
}

#[test]
fn reset_succeeds_when_the_robot_listens_and_hetbo_connects() {
    let mut sim = RobotSim::start(&["--clock", "lockstep", "--start", "0.5", "0", "0"]);
    let session = session_to(&sim.endpoint(), &[]);
    // At once: no settling time after opening the session and the plant.
    let mut p = plant(&session, 30.0);
    let obs = p.reset().expect("reset answered");
    at_start(&obs);
    assert!(sim.wait_event("reset", Duration::from_secs(10)).is_some());
}

#[test]
fn reset_with_no_robot_fails_after_start_timeout_naming_the_attempts() {
    let ep = hetbo_testkit::loopback(free_port());
    let session = session_listening(&ep);
    let mut p = plant(&session, 1.0);
    let t0 = Instant::now();
    let err = p.reset().expect_err("nobody answers");
    let took = t0.elapsed();
    assert!(matches!(err, StreamError::NoReset { .. }), "{err}");
    assert!(err.to_string().contains("attempt"), "{err}");
    assert!(
        took >= Duration::from_millis(900) && took < Duration::from_secs(5),
        "took {took:?}"
    );
}

#[test]
fn the_reset_query_carries_the_episode_seed() {
    let mut sim = RobotSim::start(&["--clock", "lockstep", "--start", "0.5", "0", "0"]);
    let session = session_to(&sim.endpoint(), &[]);
    let mut p = plant(&session, 30.0);
    at_start(
        &p.reset_seeded(Some(18_446_744_073_709_551_615))
            .expect("reset answered"),
    );
    let ev = sim
        .wait_event("reset", Duration::from_secs(10))
        .expect("reset event");
    assert_eq!(
        ev["seed"],
        serde_json::json!(18_446_744_073_709_551_615u64),
        "{ev}"
    );
    at_start(&p.reset().expect("reset answered"));
    let ev = sim
        .wait_event("reset", Duration::from_secs(10))
        .expect("reset event");
    assert!(
        ev["seed"].is_null(),
        "a reset without a seed sent one: {ev}"
    );
}
