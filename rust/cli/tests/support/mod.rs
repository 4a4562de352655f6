//! Helpers shared by the `hetbo` binary's cross-process tests.
// Each test file uses its own subset.
#![allow(dead_code)]

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};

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
    pub fn wait_within(
        &mut self,
        limit: std::time::Duration,
        what: impl Fn() -> String,
    ) -> std::process::ExitStatus {
        let t0 = std::time::Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().expect("wait for a child process") {
                return s;
            }
            assert!(t0.elapsed() < limit, "{}", what());
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

/// A file removed on drop (experiment copies live in scripts/experiments so
/// that `require("tasks.…")` resolves).
pub struct TempFile(pub PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The `hetbo` binary under test, run from the repository root.
pub fn hetbo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hetbo"));
    c.current_dir(repo());
    c
}

/// A loopback port free right now.
pub fn free_port() -> u16 {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind an ephemeral loopback port");
    l.local_addr().expect("local addr").port()
}

/// A file's text; a missing file fails the test naming it.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// What a finished `hetbo` process printed.
pub struct Finished {
    /// Its exit status.
    pub status: std::process::ExitStatus,
    /// Its stdout.
    pub stdout: String,
    /// Its stderr.
    pub stderr: String,
    /// How long it ran.
    pub took: std::time::Duration,
}

/// Runs `cmd` with stdout and stderr captured, waiting at most `limit`: past
/// that the process is killed and the test fails, showing its stderr.
pub fn run_within(cmd: &mut Command, limit: std::time::Duration) -> Finished {
    use std::io::Read;
    use std::process::Stdio;
    let t0 = std::time::Instant::now();
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn hetbo");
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
        if let Some(s) = p.0.try_wait().expect("wait for hetbo") {
            break s;
        }
        if t0.elapsed() > limit {
            let _ = p.0.kill();
            let _ = p.0.wait();
            panic!(
                "hetbo did not finish within {limit:?}; stderr:\n{}",
                err.join().unwrap_or_default()
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    Finished {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
        took: t0.elapsed(),
    }
}

/// A copy of `scripts/experiments/<name>.lua` (inside scripts/ so that
/// `require` resolves) with each `(from, to)` replacement made; every `from`
/// must occur, so a changed experiment fails the test loudly.
pub fn experiment_copy(name: &str, tag: &str, edits: &[(&str, &str)]) -> TempFile {
    let mut s = read(&repo().join(format!("scripts/experiments/{name}.lua")));
    for (from, to) in edits {
        assert!(s.contains(from), "{name}.lua changed: no {from:?}");
        s = s.replace(from, to);
    }
    let p = repo().join(format!(
        "scripts/experiments/_{tag}_{}.lua",
        std::process::id()
    ));
    std::fs::write(&p, s).expect("write experiment copy");
    TempFile(p)
}

/// The committed pubsub.toml with each `(from, to)` replacement made (every
/// `from` must occur), written to `dir`.
pub fn pubsub_copy(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut s = read(&repo().join("pubsub.toml"));
    for (from, to) in edits {
        assert!(s.contains(from), "pubsub.toml changed: no {from:?}");
        s = s.replace(from, to);
    }
    let p = dir.join("pubsub.toml");
    std::fs::write(&p, s).expect("write pubsub.toml");
    p
}

/// Starts `hetbo sim <args>` and waits (at most 20 s) for its readiness line.
pub fn spawn_sim_ready(args: &[&str]) -> Proc {
    use std::io::BufRead;
    let mut child = hetbo()
        .arg("sim")
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .expect("spawn hetbo sim");
    let stdout = child.stdout.take().expect("piped stdout");
    let p = Proc(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let line = rx
        .recv_timeout(std::time::Duration::from_secs(20))
        .expect("hetbo sim printed nothing within 20 s");
    assert!(
        line.starts_with("serving "),
        "unexpected first line: {line:?}"
    );
    p
}
