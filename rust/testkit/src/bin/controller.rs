//! A controller process for the robot-watchdog test: connects to a robot
//! (`scripts/sim/robot_sim.py --clock lockstep`) at `ENDPOINT` and drives it
//! with a constant `[v, ω]` on the lockstep clock until it is killed.
//!
//! ```text
//! hetbo-test-controller ENDPOINT V OMEGA
//! ```
//!
//! Run without its arguments it exits with an error.

use hetbo_robot::{run_episode, ClockMode, RobotConfig, RobotSettings, StartMode, StreamPlant};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parsed = match args.as_slice() {
        [ep, v, w] => v
            .parse::<f64>()
            .ok()
            .zip(w.parse::<f64>().ok())
            .map(|(v, w)| (ep.clone(), v, w)),
        _ => None,
    };
    let Some((ep, v, w)) = parsed else {
        eprintln!("usage: hetbo-test-controller ENDPOINT V OMEGA (a controller process the robot-watchdog test kills)");
        return ExitCode::from(2);
    };
    let session = hetbo_testkit::robot::session_to(&ep, &[]);
    let cfg = RobotConfig {
        clock: ClockMode::Lockstep,
        start: StartMode::Query,
        start_timeout: 60.0,
        // Far longer than any stall of a loaded machine: this process must
        // never stop the robot itself; only its death may.
        state_timeout: Some(120.0),
        ..RobotConfig::default()
    };
    let spec = match cfg.validate() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("hetbo-test-controller: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut plant = match StreamPlant::open(&session, spec) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("hetbo-test-controller: {e}");
            return ExitCode::FAILURE;
        }
    };
    // Drives until killed.
    match run_episode(&mut plant, 1_000_000, |_s| Ok(vec![v, w])) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hetbo-test-controller: {e}");
            ExitCode::FAILURE
        }
    }
}
