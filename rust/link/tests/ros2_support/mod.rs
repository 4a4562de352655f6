//! Shared helpers of the robot tests: start `scripts/sim/robot_sim.py` as a
//! child process on a free loopback port, read its JSON event lines, and open
//! a Zenoh peer session to it. Every wait has a timeout.

#![allow(dead_code)]

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};
use zenoh::Wait;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python of the bridges' venv (`scripts/setup_venv.sh`), or `HETBO_PYTHON`.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("HETBO_PYTHON") {
        return PathBuf::from(p);
    }
    let p = repo().join(".venv/bin/python");
    assert!(
        p.exists(),
        "robot tests need the Python venv with eclipse-zenoh and mujoco: run scripts/setup_venv.sh (or set HETBO_PYTHON); {} is missing",
        p.display()
    );
    p
}

pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind an ephemeral loopback port");
    l.local_addr().expect("local addr").port()
}

pub struct Sim {
    pub child: Child,
    pub events: Receiver<(Instant, Value)>,
    pub log: Vec<(Instant, Value)>,
    pub port: u16,
}

impl Sim {
    /// Starts robot_sim.py listening on a free port with `args`, waits for
    /// its `ready` event.
    pub fn start(args: &[&str]) -> Sim {
        let port = free_port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let script = repo().join("scripts/sim/robot_sim.py");
        let mut child = Command::new(python())
            .arg(script)
            .args(["--listen", &ep, "--max-wall", "120"])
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
                    if tx.send((Instant::now(), v)).is_err() {
                        break;
                    }
                }
            }
        });
        let mut sim = Sim {
            child,
            events: rx,
            log: Vec::new(),
            port,
        };
        sim.wait_event("ready", Duration::from_secs(60))
            .expect("robot_sim.py did not become ready within 60 s");
        sim
    }

    /// Starts robot_sim.py connecting to `connect` (and listening on a free
    /// port) with `args`, without waiting for it: the caller's session may
    /// not see it yet.
    pub fn spawn_connecting(connect: &str, args: &[&str]) -> Sim {
        let port = free_port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let script = repo().join("scripts/sim/robot_sim.py");
        let mut child = Command::new(python())
            .arg(script)
            .args(["--listen", &ep, "--connect", connect, "--max-wall", "120"])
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
                    if tx.send((Instant::now(), v)).is_err() {
                        break;
                    }
                }
            }
        });
        Sim {
            child,
            events: rx,
            log: Vec::new(),
            port,
        }
    }

    pub fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    /// Collects events until one named `name` arrives (or the timeout).
    pub fn wait_event(&mut self, name: &str, timeout: Duration) -> Option<(Instant, Value)> {
        self.wait_for(timeout, |v| v["event"] == name)
    }

    pub fn wait_for(
        &mut self,
        timeout: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> Option<(Instant, Value)> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok((t, v)) => {
                    self.log.push((t, v.clone()));
                    if pred(&v) {
                        return Some((t, v));
                    }
                }
                Err(_) => return None,
            }
        }
    }

    /// Drains whatever has arrived so far.
    pub fn drain(&mut self, settle: Duration) {
        let _ = self.wait_for(settle, |_| false);
    }

    pub fn count(&self, name: &str) -> usize {
        self.log.iter().filter(|(_, v)| v["event"] == name).count()
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A peer session connected to `endpoint`, with extra JSON5 settings.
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

/// A peer session listening on `endpoint` and connecting to nobody.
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

/// Distance of a planar state to the unit circle about the origin.
pub fn circle_distance(s: &[f64]) -> f64 {
    (s[0] * s[0] + s[1] * s[1]).sqrt() - 1.0
}
