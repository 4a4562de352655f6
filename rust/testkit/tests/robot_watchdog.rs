//! A killed controller process cannot send a zero command: the robot's own
//! watchdog must stop it. `hetbo-test-controller` drives
//! `scripts/sim/robot_sim.py` on the lockstep clock through hetbo's
//! `StreamPlant` and is SIGKILLed mid-episode; in robot time the watchdog
//! stops the robot within one period of the last command it received, and
//! nothing commands the robot after that.

use hetbo_testkit::robot::{cmds, RobotSim};
use hetbo_testkit::Proc;
use std::process::Command;
use std::time::Duration;

/// robot_sim's `--period`: robot seconds per lockstep command.
const PERIOD: f64 = 0.05;

#[test]
fn killed_controller_process_is_stopped_by_the_robot_watchdog() {
    // The robot's watchdog is wall time (lockstep robot time stands still
    // without commands); 2 s is far beyond any gap between two commands of a
    // live controller, and the test is robust to one firing early anyway.
    let mut sim = RobotSim::start(&[
        "--clock",
        "lockstep",
        "--period",
        "0.05",
        "--cmd-timeout",
        "2",
    ]);
    let mut ctl = Proc(
        Command::new(env!("CARGO_BIN_EXE_hetbo-test-controller"))
            .args([sim.endpoint().as_str(), "0.5", "0.0"])
            .spawn()
            .expect("spawn the controller process"),
    );
    // Let it drive 30 periods of robot time.
    let driving = sim.wait_for(Duration::from_secs(60), |v| {
        v["event"] == "cmd" && v["t"].as_f64().unwrap_or(0.0) >= 30.0 * PERIOD - 1e-9
    });
    assert!(
        driving.is_some(),
        "the controller process never drove the robot: {:?}",
        sim.log
    );
    ctl.kill();
    // The watchdog that stops the robot is the one after its last command.
    let mut watchdog = None;
    for _ in 0..10 {
        let Some(w) = sim.wait_event("watchdog", Duration::from_secs(30)) else {
            break;
        };
        let at = sim.log.len() - 1;
        sim.drain(Duration::from_millis(500));
        if cmds(&sim.log[at..]).is_empty() {
            watchdog = Some((at, w));
            break;
        }
    }
    let (at, dog) = watchdog.unwrap_or_else(|| {
        panic!(
            "the robot's watchdog did not stop it after the controller was killed: {:?}",
            sim.log
        )
    });
    let before = cmds(&sim.log[..at]);
    let last = *before.last().expect("commands before the watchdog");
    assert_eq!(
        (last.v, last.w),
        (0.5, 0.0),
        "the killed controller's last command was a drive command, not a stop: {before:?}"
    );
    assert!(
        before.iter().all(|c| !c.is_zero()),
        "a zero command before the kill: the controller stopped the robot itself: {before:?}"
    );
    // Lockstep: the last command advanced the robot one period, then robot
    // time stood still until the watchdog stopped it.
    let t_dog = dog["t"].as_f64().expect("watchdog t");
    assert!(
        (t_dog - (last.t + PERIOD)).abs() < 1e-6,
        "watchdog at robot time {t_dog}, last command at {}: {dog}",
        last.t
    );
    // Every command advanced robot time by exactly one period (counted from
    // the last watchdog before, if one fired early: it free-runs the robot).
    let from = sim.log[..at]
        .iter()
        .rposition(|v| v["event"] == "watchdog")
        .map_or(0, |i| i + 1);
    let run = cmds(&sim.log[from..at]);
    assert!(run.len() >= 2, "too few commands to compare: {run:?}");
    for pair in run.windows(2) {
        assert!(
            (pair[1].t - pair[0].t - PERIOD).abs() < 1e-6,
            "commands {pair:?} not one period apart in robot time"
        );
    }
}
