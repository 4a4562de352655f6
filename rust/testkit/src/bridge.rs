//! The cross-process harness of `tests/` (hetbo-integration): the hetbo
//! runtime (the test's process, `hetbo-link`'s client) against the Python
//! bridges of `scripts/sim/` started as child processes, over Zenoh on
//! `tcp/127.0.0.1:<free port>`. It implements no equation of the paper; it
//! checks that MPPI's rollouts (§III-B, eq. 1–2) and Algorithm 2's episodes
//! reach MuJoCo and FMU physics intact.
//!
//! The bridges need the venv of `scripts/setup_venv.sh` and the FMUs of
//! `scripts/build_fmu.sh`: a missing one fails the test with the command
//! that makes it ([`crate::python_required`], [`crate::fmu_required`]),
//! as every other test of the workspace does.

use crate::{free_port, repo};
use hetbo_link::{open_session, wait_for, LinkConfig, PlantClient, Role, SimAddress};
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Errors of the harness.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// A bridge process could not be started or did not become ready.
    #[error("bridge {cmd}: {reason}\n--- bridge stderr ---\n{stderr}")]
    Bridge {
        /// The command line.
        cmd: String,
        /// What went wrong.
        reason: String,
        /// What the bridge wrote to stderr.
        stderr: String,
    },
    /// The link failed.
    #[error(transparent)]
    Link(#[from] hetbo_link::LinkError),
}

/// Result alias of the harness.
pub type Result<T, E = HarnessError> = std::result::Result<T, E>;

/// How long a bridge may take to import MuJoCo/fmpy and declare its keys.
pub const READY_TIMEOUT: Duration = Duration::from_secs(120);

/// The runtime side: a session listening on its own free loopback port.
pub struct Runtime {
    /// Link configuration (built-in pubsub.toml, this runtime's endpoint).
    pub cfg: LinkConfig,
    /// The runtime's session.
    pub session: zenoh::Session,
    /// `tcp/127.0.0.1:<port>` the bridges connect to.
    pub endpoint: String,
}

impl Runtime {
    /// Opens the session on a free port.
    pub fn new() -> Result<Self> {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let cfg = LinkConfig::builtin().with_endpoints(
            Role::Runtime,
            std::slice::from_ref(&endpoint),
            &[],
        )?;
        let session = open_session(&cfg, Role::Runtime)?;
        Ok(Self {
            cfg,
            session,
            endpoint,
        })
    }

    /// Starts `scripts/sim/<script>` connected to this runtime and binds a client to it.
    pub fn bridge(
        &self,
        python: &Path,
        script: &str,
        args: &[&str],
    ) -> Result<(Bridge, PlantClient)> {
        let b = Bridge::spawn(python, script, args, &self.endpoint)?;
        let client = self.bind(&b)?;
        Ok((b, client))
    }

    /// Waits for the bridge's liveliness token, then connects a [`PlantClient`].
    pub fn bind(&self, b: &Bridge) -> Result<PlantClient> {
        let a = wait_for(
            &self.session,
            &self.cfg,
            &b.address.name,
            Some(&b.address.instance),
            Duration::from_secs(30),
        )?;
        Ok(PlantClient::connect(&self.session, &self.cfg, &a)?)
    }
}

/// A bridge child process; killed when dropped.
pub struct Bridge {
    child: Child,
    /// Name and instance it serves.
    pub address: SimAddress,
    /// Its ready line (JSON).
    pub ready: serde_json::Value,
    stderr: Arc<Mutex<String>>,
}

impl Bridge {
    /// Spawns `python scripts/sim/<script> <args> --connect <endpoint> --listen=`
    /// and waits (at most [`READY_TIMEOUT`]) for its ready line.
    pub fn spawn(python: &Path, script: &str, args: &[&str], endpoint: &str) -> Result<Self> {
        let path = format!("scripts/sim/{script}");
        let mut all: Vec<&str> = args.to_vec();
        all.extend(["--connect", endpoint, "--listen="]);
        let b = Self::spawn_raw(python, &path, &all)?;
        if b.address.name.is_empty() || b.address.instance.is_empty() {
            return Err(HarnessError::Bridge {
                cmd: path,
                reason: format!("ready line {} lacks name/instance", b.ready),
                stderr: b.stderr(),
            });
        }
        Ok(b)
    }

    /// Spawns `python <script> <args>` (script relative to the repository
    /// root) and waits (at most [`READY_TIMEOUT`]) for a JSON ready line.
    pub fn spawn_raw(python: &Path, script: &str, args: &[&str]) -> Result<Self> {
        let root = repo();
        let path = root.join(script);
        let cmd_line = format!("{} {} {}", python.display(), path.display(), args.join(" "));
        let mut cmd = Command::new(python);
        // The bridges keep Zenoh's own runtime layout, as they do when a
        // user starts them (the hetbo binary's layout is its own).
        if std::env::var("ZENOH_RUNTIME").is_ok_and(|v| v == hetbo_link::latency::ZENOH_RUNTIME) {
            cmd.env_remove("ZENOH_RUNTIME");
        }
        let mut child = cmd
            .arg(&path)
            .args(args)
            .current_dir(&root)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| HarnessError::Bridge {
                cmd: cmd_line.clone(),
                reason: e.to_string(),
                stderr: String::new(),
            })?;
        let stderr = Arc::new(Mutex::new(String::new()));
        if let Some(mut err) = child.stderr.take() {
            let buf = stderr.clone();
            std::thread::spawn(move || {
                let mut chunk = [0u8; 4096];
                while let Ok(n) = err.read(&mut chunk) {
                    if n == 0 {
                        break;
                    }
                    if let Ok(mut b) = buf.lock() {
                        b.push_str(&String::from_utf8_lossy(&chunk[..n]));
                    }
                }
            });
        }
        let (tx, rx) = mpsc::channel();
        if let Some(out) = child.stdout.take() {
            std::thread::spawn(move || {
                let mut lines = BufReader::new(out).lines();
                if let Some(Ok(l)) = lines.next() {
                    let _ = tx.send(l);
                }
                // Keep draining so the bridge never blocks on a full pipe.
                for _ in lines {}
            });
        }
        let fail = |child: &mut Child, reason: String, stderr: &Arc<Mutex<String>>| {
            let _ = child.kill();
            let _ = child.wait();
            std::thread::sleep(Duration::from_millis(100));
            let s = stderr.lock().map(|s| s.clone()).unwrap_or_default();
            HarnessError::Bridge {
                cmd: cmd_line.clone(),
                reason,
                stderr: s,
            }
        };
        let line = match rx.recv_timeout(READY_TIMEOUT) {
            Ok(l) => l,
            Err(_) => {
                return Err(fail(
                    &mut child,
                    format!("no ready line within {READY_TIMEOUT:?}"),
                    &stderr,
                ))
            }
        };
        let ready: serde_json::Value = match serde_json::from_str(&line) {
            Ok(v) => v,
            Err(e) => {
                return Err(fail(
                    &mut child,
                    format!("ready line {line:?} is not JSON: {e}"),
                    &stderr,
                ))
            }
        };
        let field = |k: &str| ready[k].as_str().unwrap_or_default().to_string();
        let address = SimAddress {
            name: field("name"),
            instance: field("instance"),
        };
        Ok(Self {
            child,
            address,
            ready,
            stderr,
        })
    }

    /// Kills the bridge at once (SIGKILL), as a crash would.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Stops the bridge as Ctrl-C would (SIGTERM), waits at most `timeout`
    /// for it to exit, then kills it. Returns whether it exited by itself.
    pub fn terminate(&mut self, timeout: Duration) -> bool {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .is_ok_and(|s| s.success());
        let deadline = std::time::Instant::now() + timeout;
        while sent && std::time::Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                // Let the stderr reader take the last lines.
                std::thread::sleep(Duration::from_millis(100));
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.kill();
        false
    }

    /// What the bridge wrote to stderr so far.
    pub fn stderr(&self) -> String {
        self.stderr.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.kill();
    }
}
