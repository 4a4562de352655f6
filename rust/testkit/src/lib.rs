//! Test support of the hetbo workspace, shared by the crates' integration
//! tests (a dev-dependency only, never published):
//!
//! * [`repo`], [`scripts`], [`python`]: where things are;
//! * [`python_required`], [`fmu_required`]: the venv and the FMUs a test
//!   needs. One policy for a missing tool: the test fails, naming the
//!   command that makes it (`scripts/setup_venv.sh`,
//!   `scripts/build_fmu.sh`), never a silent skip — CI makes both first;
//! * [`free_port`], [`loopback`]: loopback endpoints on ports free right now;
//! * [`Proc`], [`run_within`], [`spawn_ready`]: child processes that are
//!   killed when a test fails and waited for with a limit;
//! * [`robot`]: `scripts/sim/robot_sim.py` as a child process, its events in
//!   robot time, and Zenoh sessions to it;
//! * [`bridge`]: the MuJoCo and FMU bridges of `scripts/sim/` as child
//!   processes and a runtime session to drive them (the tests of `tests/`).
//!
//! Every wait here takes a timeout; nothing listens beyond 127.0.0.1.

#[cfg(feature = "robot")]
pub mod bridge;
#[cfg(feature = "robot")]
pub mod robot;

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The project's `scripts/` directory.
pub fn scripts() -> PathBuf {
    repo().join("scripts")
}

/// The Python of the bridges' venv (`scripts/setup_venv.sh`): `HETBO_PYTHON`,
/// else the repository's `.venv/bin/python`.
pub fn python() -> PathBuf {
    std::env::var_os("HETBO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join(".venv/bin/python"))
}

/// [`python`], failing the test with what to do when it is missing.
pub fn python_required() -> PathBuf {
    let p = python();
    assert!(
        p.exists(),
        "this test needs the Python venv with eclipse-zenoh and mujoco: run scripts/setup_venv.sh (or set HETBO_PYTHON); {} is missing",
        p.display()
    );
    p
}

/// An FMU of `models/fmu/` (`<name>.fmu`), failing the test with what to
/// do when it is not built.
pub fn fmu_required(name: &str) -> PathBuf {
    let p = repo().join("models/fmu").join(format!("{name}.fmu"));
    assert!(
        p.exists(),
        "this test needs the FMUs: run scripts/build_fmu.sh; {} is missing",
        p.display()
    );
    p
}

/// A loopback port the OS just gave out (so parallel tests do not collide).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

/// `tcp/127.0.0.1:<port>`.
pub fn loopback(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A file's text; a missing file fails the test naming it.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A file removed on drop.
pub struct TempFile(pub PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A child process killed on drop, so a failing test leaves nothing behind.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// Waits for the process to exit, failing the test with `what()` after
    /// `limit` (the process is then killed by drop).
    pub fn wait_within(&mut self, limit: Duration, what: impl Fn() -> String) -> ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().expect("wait for a child process") {
                return s;
            }
            assert!(t0.elapsed() < limit, "{}", what());
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILLs the process and reaps it.
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Spawns `cmd` with stdout piped (stderr inherited) and waits at most
/// `limit` for its first line — the readiness line every hetbo simulator,
/// bridge and router prints — returning the running process and the line.
/// Past the limit the test fails naming `what`.
pub fn spawn_ready(cmd: &mut Command, what: &str, limit: Duration) -> (Proc, String) {
    use std::io::{BufRead, BufReader};
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {what}: {e}"));
    let stdout = child.stdout.take().expect("piped stdout");
    let p = Proc(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let line = rx
        .recv_timeout(limit)
        .unwrap_or_else(|_| panic!("{what} printed nothing within {} s", limit.as_secs()));
    (p, line)
}

/// What a finished process printed.
pub struct Finished {
    /// Its exit status.
    pub status: ExitStatus,
    /// Its stdout.
    pub stdout: String,
    /// Its stderr.
    pub stderr: String,
    /// How long it ran.
    pub took: Duration,
}

/// Runs `cmd` with stdout and stderr captured, waiting at most `limit`: past
/// that the process is killed and the test fails, showing its output.
pub fn run_within(cmd: &mut Command, limit: Duration) -> Finished {
    let t0 = Instant::now();
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {cmd:?}: {e}"));
    finish_within(child, limit, t0)
}

/// Waits at most `limit` for a child spawned with piped stdout and stderr
/// and collects what it printed; past the limit it is killed and the test
/// fails, showing its output.
pub fn wait_output(child: Child, limit: Duration) -> Finished {
    finish_within(child, limit, Instant::now())
}

fn finish_within(mut child: Child, limit: Duration, t0: Instant) -> Finished {
    use std::io::Read;
    let drain = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut r) = r {
                let _ = r.read_to_string(&mut s);
            }
            s
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|r| Box::new(r) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|r| Box::new(r) as Box<dyn Read + Send>),
    );
    let mut p = Proc(child);
    let status = loop {
        if let Some(s) = p.0.try_wait().expect("wait for a child process") {
            break s;
        }
        if t0.elapsed() > limit {
            p.kill();
            panic!(
                "the process did not finish within {limit:?}; stdout:\n{}\nstderr:\n{}",
                out.join().unwrap_or_default(),
                err.join().unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Finished {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
        took: t0.elapsed(),
    }
}
