//! `scripts/sim/robot_sim.py` as a child process on a loopback port, its
//! JSON event lines, and Zenoh peer sessions to it.
//!
//! On the lockstep clock (`--clock lockstep`) robot time only advances when a
//! command arrives, by `--period` per command, so the events' robot times
//! (`t`) say in what order things happened to the robot whatever the load on
//! the machine: tests assert on them, not on wall-clock delays.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// A command the robot received, at robot time `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cmd {
    /// Robot time at which the command arrived, s.
    pub t: f64,
    /// Linear velocity, m/s.
    pub v: f64,
    /// Angular velocity, rad/s.
    pub w: f64,
}

impl Cmd {
    /// The command of a `cmd` event.
    pub fn of(e: &Value) -> Option<Cmd> {
        (e["event"] == "cmd").then(|| Cmd {
            t: e["t"].as_f64().unwrap_or(f64::NAN),
            v: e["v"].as_f64().unwrap_or(f64::NAN),
            w: e["w"].as_f64().unwrap_or(f64::NAN),
        })
    }

    /// Both velocities exactly zero: the robot is told to stop.
    pub fn is_zero(&self) -> bool {
        self.v == 0.0 && self.w == 0.0
    }
}

/// Robot time `t` of an event.
pub fn robot_time(e: &Value) -> f64 {
    e["t"].as_f64().unwrap_or(f64::NAN)
}

/// The commands among `events`, in order.
pub fn cmds(events: &[Value]) -> Vec<Cmd> {
    events.iter().filter_map(Cmd::of).collect()
}

/// How many of `events` are named `name`.
pub fn count(events: &[Value], name: &str) -> usize {
    events.iter().filter(|v| v["event"] == name).count()
}

/// robot_sim.py running as a child process (killed on drop).
pub struct RobotSim {
    child: Child,
    events: Receiver<Value>,
    /// Every event received so far, in order.
    pub log: Vec<Value>,
    /// The port it listens on (127.0.0.1).
    pub port: u16,
}

impl RobotSim {
    /// Starts robot_sim.py listening on a free loopback port with `args` and
    /// waits (at most 60 s) for its `ready` event.
    pub fn start(args: &[&str]) -> RobotSim {
        Self::start_on(crate::free_port(), args)
    }

    /// [`RobotSim::start`] on a given port.
    pub fn start_on(port: u16, args: &[&str]) -> RobotSim {
        let mut sim = Self::spawn(port, &[], args);
        if sim.wait_event("ready", Duration::from_secs(60)).is_none() {
            panic!("robot_sim.py did not become ready within 60 s");
        }
        sim
    }

    /// Starts robot_sim.py connecting to `connect` (and listening on a free
    /// port) with `args`, without waiting for it: the caller's session may
    /// not see it yet.
    pub fn spawn_connecting(connect: &str, args: &[&str]) -> RobotSim {
        Self::spawn(crate::free_port(), &["--connect", connect], args)
    }

    fn spawn(port: u16, connect: &[&str], args: &[&str]) -> RobotSim {
        let mut child = Command::new(crate::python_required())
            .arg(crate::scripts().join("sim/robot_sim.py"))
            .args(["--listen", &crate::loopback(port)])
            .args(connect)
            .args(["--max-wall", "300"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn robot_sim.py");
        let out = child.stdout.take().expect("stdout");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(|l| l.ok()) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    if tx.send(v).is_err() {
                        break;
                    }
                }
            }
        });
        RobotSim {
            child,
            events: rx,
            log: Vec::new(),
            port,
        }
    }

    /// Its loopback endpoint.
    pub fn endpoint(&self) -> String {
        crate::loopback(self.port)
    }

    /// Collects events until one named `name` arrives (or the timeout).
    pub fn wait_event(&mut self, name: &str, timeout: Duration) -> Option<Value> {
        self.wait_for(timeout, |v| v["event"] == name)
    }

    /// Collects events until one satisfies `pred` (or the timeout).
    pub fn wait_for(&mut self, timeout: Duration, pred: impl Fn(&Value) -> bool) -> Option<Value> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => {
                    self.log.push(v.clone());
                    if pred(&v) {
                        return Some(v);
                    }
                }
                Err(_) => return None,
            }
        }
    }

    /// Collects events until the whole log satisfies `pred` (checked now
    /// and after each event), or the timeout; says whether it did.
    pub fn wait_until(&mut self, timeout: Duration, pred: impl Fn(&[Value]) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            if pred(&self.log) {
                return true;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => self.log.push(v),
                Err(_) => return false,
            }
        }
    }

    /// Collects whatever arrives within `settle`.
    pub fn drain(&mut self, settle: Duration) {
        let _ = self.wait_for(settle, |_| false);
    }

    /// How many events named `name` arrived so far.
    pub fn count(&self, name: &str) -> usize {
        count(&self.log, name)
    }

    /// The commands received so far.
    pub fn cmds(&self) -> Vec<Cmd> {
        cmds(&self.log)
    }

    /// The last command received so far, as `(v, ω)`.
    pub fn last_cmd(&self) -> Option<(f64, f64)> {
        self.cmds().last().map(|c| (c.v, c.w))
    }

    /// SIGKILLs robot_sim.py and reaps it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for RobotSim {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A Zenoh peer session connected to `endpoint`, listening nowhere, with
/// extra JSON5 settings.
pub fn session_to(endpoint: &str, extra: &[(&str, String)]) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").expect("mode");
    c.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("connect");
    c.insert_json5("listen/endpoints", "[]").expect("listen");
    for (k, v) in extra {
        c.insert_json5(k, v).expect("extra config");
    }
    zenoh::open(c).wait().expect("open zenoh session")
}

/// A Zenoh peer session listening on `endpoint` and connecting to nobody.
pub fn session_listening(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").expect("mode");
    c.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("listen");
    c.insert_json5("connect/endpoints", "[]").expect("connect");
    zenoh::open(c).wait().expect("open zenoh session")
}
