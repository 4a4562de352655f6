//! Safety against `scripts/sim/robot_sim.py` (separate process, loopback):
//! a robot never keeps driving on a dead controller.
//!
//! * Odometry stops → the plant sends a zero cmd_vel within `state_timeout`
//!   and aborts the episode with `NoState`.
//! * The controller process is SIGKILLed → the robot's own watchdog stops it
//!   within `--cmd-timeout`.
//! * The controller errors → zero cmd_vel, episode aborted with the error.

mod ros2_support;

use hetbo_link::stream::{
    run_episode, ClockMode, RobotConfig, StartMode, StreamError, StreamPlant,
};
use ros2_support::*;
use std::time::{Duration, Instant};

const CHILD_ENV: &str = "HETBO_ROBOT_TEST_CHILD_ENDPOINT";

fn wall_plant(session: &zenoh::Session, rate: f64, state_timeout: f64) -> StreamPlant {
    let cfg = RobotConfig {
        clock: ClockMode::Wall,
        time_scale: rate,
        period: Some(0.05),
        state_timeout: Some(state_timeout),
        start: StartMode::Query,
        ..RobotConfig::default()
    };
    let plant = StreamPlant::open(session, cfg.validate().expect("valid")).expect("open plant");
    std::thread::sleep(Duration::from_millis(300));
    plant
}

fn is_zero(v: &serde_json::Value) -> bool {
    v["event"] == "cmd" && v["v"].as_f64() == Some(0.0) && v["w"].as_f64() == Some(0.0)
}

#[test]
fn stopped_odometry_gives_zero_command_within_timeout() {
    let state_timeout = 0.3;
    // Robot watchdog far longer than the plant's timeout, so the zero command
    // can only come from the plant.
    let mut sim = Sim::start(&[
        "--clock",
        "wall",
        "--rate",
        "4",
        "--cmd-timeout",
        "40",
        "--stop-odom-after",
        "2.0",
    ]);
    let session = session_to(&sim.endpoint(), &[]);
    let mut plant = wall_plant(&session, 4.0, state_timeout);
    let res = run_episode(&mut plant, 10_000, |_s| Ok(vec![0.3, 0.1]));
    let end = Instant::now();
    let err = res.expect_err("episode must abort when odometry stops");
    assert!(matches!(err, StreamError::NoState { .. }), "{err}");
    assert!(err.to_string().contains("zero cmd_vel"), "{err}");
    let (stopped_at, _) = sim
        .wait_event("odom_stopped", Duration::from_secs(5))
        .expect("robot_sim stopped odometry");
    let (zero_at, _) = sim
        .wait_for(Duration::from_secs(5), is_zero)
        .expect("robot received a zero command");
    let delay = zero_at.duration_since(stopped_at).as_secs_f64();
    eprintln!("odometry stopped → zero command received after {delay:.3} s (timeout {state_timeout} s); abort took {:.3} s", end.duration_since(stopped_at).as_secs_f64());
    // The last odometry is at most one odom period (20 ms robot time) before
    // the stop event; allow 0.2 s for scheduling and the process hop.
    assert!(
        delay <= state_timeout + 0.2,
        "zero command {delay} s after odometry stopped"
    );
    assert!(
        sim.count("cmd") > 10,
        "the robot was driven before the stop"
    );
}

#[test]
fn controller_error_stops_the_robot() {
    let mut sim = Sim::start(&["--clock", "lockstep", "--cmd-timeout", "40"]);
    let session = session_to(&sim.endpoint(), &[]);
    let cfg = RobotConfig {
        clock: ClockMode::Lockstep,
        state_timeout: Some(5.0),
        ..RobotConfig::default()
    };
    let mut plant = StreamPlant::open(&session, cfg.validate().expect("valid")).expect("open");
    std::thread::sleep(Duration::from_millis(300));
    let mut k = 0;
    let err = run_episode(&mut plant, 100, |_s| {
        k += 1;
        if k == 20 {
            Err("cost returned NaN".into())
        } else {
            Ok(vec![0.4, 0.0])
        }
    })
    .expect_err("controller error aborts");
    assert!(
        matches!(err, StreamError::Controller { step: 19, .. }),
        "{err}"
    );
    let (_, z) = sim
        .wait_for(Duration::from_secs(5), is_zero)
        .expect("zero command after the controller error");
    assert!(
        z["t"].as_f64().unwrap_or(0.0) > 0.9,
        "the robot had been driving: {z}"
    );
}

/// Not a test on its own: the controller process of
/// `killed_controller_process_is_stopped_by_the_robot_watchdog`.
#[test]
fn child_controller() {
    let Ok(ep) = std::env::var(CHILD_ENV) else {
        return;
    };
    let session = session_to(&ep, &[]);
    let mut plant = wall_plant(&session, 2.0, 5.0);
    // Drives until killed.
    let _ = run_episode(&mut plant, 1_000_000, |_s| Ok(vec![0.5, 0.0]));
}

#[test]
fn killed_controller_process_is_stopped_by_the_robot_watchdog() {
    let (rate, cmd_timeout) = (2.0, 0.4);
    let mut sim = Sim::start(&["--clock", "wall", "--rate", "2", "--cmd-timeout", "0.4"]);
    let exe = std::env::current_exe().expect("test binary path");
    let mut child = std::process::Command::new(exe)
        .args([
            "--exact",
            "child_controller",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(CHILD_ENV, sim.endpoint())
        .spawn()
        .expect("spawn controller process");
    // Let it drive for a while.
    let driving = sim.wait_for(Duration::from_secs(30), |v| {
        v["event"] == "cmd" && v["t"].as_f64().unwrap_or(0.0) > 1.5
    });
    if driving.is_none() {
        let _ = child.kill();
        panic!(
            "the controller process never drove the robot: {:?}",
            sim.log
        );
    }
    let killed_at = Instant::now();
    child.kill().expect("SIGKILL the controller");
    let _ = child.wait();
    let (dog_at, dog) = sim
        .wait_event("watchdog", Duration::from_secs(5))
        .expect("robot watchdog fired");
    let delay = dog_at.duration_since(killed_at).as_secs_f64();
    let timeout_wall = cmd_timeout / rate;
    eprintln!("controller killed → robot watchdog zeroed the command after {delay:.3} s (timeout {timeout_wall} s wall): {dog}");
    assert!(delay <= timeout_wall + 0.2, "watchdog after {delay} s");
    assert!(
        sim.log
            .iter()
            .all(|(t, v)| v["event"] != "cmd" || *t <= killed_at + Duration::from_millis(50)),
        "a command arrived after the kill"
    );
}
