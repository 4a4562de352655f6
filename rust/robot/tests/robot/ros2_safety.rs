//! Safety against `scripts/sim/robot_sim.py` (separate process, loopback,
//! lockstep clock): a robot never keeps driving on a dead controller.
//!
//! On the lockstep clock robot time advances by one `--period` per command
//! and stands still otherwise, so the assertions are about order in robot
//! time, not wall-clock delays:
//!
//! * Odometry stops → the next command the robot receives is zero, at the
//!   robot time odometry stopped (no further period driven), and the episode
//!   aborts with `NoState`.
//! * The controller errors → the next command is zero, right after the last
//!   action in robot time, and the episode aborts with the error.
//!
//! A killed controller process is stopped by the robot's own watchdog:
//! `rust/testkit/tests/robot_watchdog.rs`.

use hetbo_robot::{
    run_episode, ClockMode, RobotConfig, RobotSettings, StartMode, StreamError, StreamPlant,
};
use hetbo_testkit::robot::{robot_time, session_to, Cmd, RobotSim};
use std::time::Duration;

/// robot_sim's `--period`: robot seconds per lockstep command.
const PERIOD: f64 = 0.05;
/// robot_sim's `--period` on its command line.
const PERIOD_ARG: &str = "0.05";
/// Robot time equality: MuJoCo sums its time steps.
const EPS: f64 = 1e-6;

/// A lockstep plant with a state timeout (wall seconds) far beyond any stall
/// of a loaded machine, so that only a robot that stopped publishing trips
/// it. The reset query's reply means both sessions know each other's
/// subscribers, so the first odometry is not missed.
fn lockstep_plant(session: &zenoh::Session, state_timeout: f64) -> StreamPlant {
    let cfg = RobotConfig {
        clock: ClockMode::Lockstep,
        state_timeout: Some(state_timeout),
        start: StartMode::Query,
        start_timeout: 60.0,
        ..RobotConfig::default()
    };
    StreamPlant::open(session, cfg.validate().expect("valid")).expect("open plant")
}

/// The commands in the robot's log after the event at `from`.
fn cmds_after(log: &[serde_json::Value], from: usize) -> Vec<Cmd> {
    log[from + 1..].iter().filter_map(Cmd::of).collect()
}

#[test]
fn stopped_odometry_gives_zero_command_within_timeout() {
    // The robot's watchdog (wall time on the lockstep clock) far longer than
    // the plant's state timeout, so a zero command can only come from hetbo.
    let mut sim = RobotSim::start(&[
        "--clock",
        "lockstep",
        "--period",
        PERIOD_ARG,
        "--cmd-timeout",
        "600",
        "--stop-odom-after",
        "1.0",
    ]);
    let session = session_to(&sim.endpoint(), &[]);
    let mut plant = lockstep_plant(&session, 3.0);
    let err = run_episode(&mut plant, 10_000, |_s| Ok(vec![0.3, 0.1]))
        .expect_err("episode must abort when odometry stops");
    assert!(matches!(err, StreamError::NoState { .. }), "{err}");
    assert!(err.to_string().contains("zero cmd_vel"), "{err}");
    let stats = plant.stats().clone();
    assert_eq!(stats.zero_commands, 1, "{stats:?}");
    drop(plant);

    // Up to the plant's zero command on drop: the abort's zero, then that.
    let stopped = sim
        .wait_event("odom_stopped", Duration::from_secs(30))
        .expect("robot_sim stopped odometry");
    let t_stop = robot_time(&stopped);
    assert!(
        (1.0 - EPS..1.0 + PERIOD + EPS).contains(&t_stop),
        "odometry stopped at robot time {t_stop}"
    );
    assert!(
        sim.wait_until(Duration::from_secs(30), |log| log
            .iter()
            .filter_map(Cmd::of)
            .filter(|c| c.is_zero())
            .count()
            >= 2),
        "no zero command reached the robot: {:?}",
        sim.log
    );
    let stop = sim
        .log
        .iter()
        .position(|v| v["event"] == "odom_stopped")
        .expect("odom_stopped in the log");
    // Before the stop: the controller's commands, one period apart.
    let before: Vec<Cmd> = sim.log[..stop].iter().filter_map(Cmd::of).collect();
    assert_eq!(
        before.len(),
        (t_stop / PERIOD).round() as usize,
        "one command per period until odometry stopped: {before:?}"
    );
    for (k, c) in before.iter().enumerate() {
        assert!(
            (c.t - k as f64 * PERIOD).abs() < EPS && (c.v, c.w) == (0.3, 0.1),
            "command {k}: {c:?}"
        );
    }
    assert_eq!(stats.steps, before.len(), "{stats:?}");
    // After it: the first command is zero, at the robot time odometry
    // stopped (k = 0 further periods driven), and nothing but zeros follows.
    let after = cmds_after(&sim.log, stop);
    let first = after.first().expect("a command after odometry stopped");
    assert!(
        first.is_zero(),
        "the first command after odometry stopped drives the robot: {after:?}"
    );
    assert!(
        (first.t - t_stop).abs() < EPS,
        "zero command at robot time {}, odometry stopped at {t_stop}",
        first.t
    );
    assert!(
        after.iter().all(Cmd::is_zero),
        "a drive command after the zero: {after:?}"
    );
    assert_eq!(
        sim.count("watchdog"),
        0,
        "the robot's own watchdog fired: {:?}",
        sim.log
    );
}

#[test]
fn controller_error_stops_the_robot() {
    let mut sim = RobotSim::start(&[
        "--clock",
        "lockstep",
        "--period",
        PERIOD_ARG,
        "--cmd-timeout",
        "600",
    ]);
    let session = session_to(&sim.endpoint(), &[]);
    let mut plant = lockstep_plant(&session, 30.0);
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
    assert!(err.to_string().contains("cost returned NaN"), "{err}");
    assert!(
        sim.wait_until(Duration::from_secs(30), |log| log
            .iter()
            .filter_map(Cmd::of)
            .count()
            >= 20),
        "fewer than 20 commands reached the robot: {:?}",
        sim.log
    );
    let cmds = sim.cmds();
    // 19 actions, one period apart in robot time, then the zero command
    // right after the last of them: not one period more driven.
    for (i, c) in cmds[..19].iter().enumerate() {
        assert!(
            (c.t - i as f64 * PERIOD).abs() < EPS && (c.v, c.w) == (0.4, 0.0),
            "command {i}: {c:?}"
        );
    }
    let zero = cmds[19];
    assert!(zero.is_zero(), "command 20 is not the zero: {cmds:?}");
    assert!(
        (zero.t - 19.0 * PERIOD).abs() < EPS,
        "zero command at robot time {}, expected {}",
        zero.t,
        19.0 * PERIOD
    );
    assert!(
        cmds[19..].iter().all(Cmd::is_zero),
        "a drive command after the zero: {cmds:?}"
    );
    assert_eq!(sim.count("watchdog"), 0, "{:?}", sim.log);
}
