//! Cross-process: `hetbo dashboard`'s address flags and `--open`. Without
//! `--listen` the page is on 127.0.0.1 only; `--listen ADDR` binds there;
//! `--open` hands the URL to $BROWSER (here a script that writes down what
//! it was given, never a real browser); a bad address and a port in use
//! stop it with a clear message. Every wait is bounded, every connection
//! is over loopback.

use crate::support::*;

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::process::Stdio;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

const WAIT: Duration = Duration::from_secs(20);

/// A running `hetbo dashboard`: the address it printed and its stderr so far.
struct Dash {
    _proc: Proc,
    addr: SocketAddr,
    stderr: Arc<Mutex<String>>,
}

impl Dash {
    fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }
}

/// `hetbo dashboard DIR --port 0 ARGS` with `env`, once it printed its URL.
fn dashboard(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Dash {
    let mut cmd = hetbo();
    cmd.arg("dashboard")
        .arg(dir)
        .args(["--port", "0"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("spawn hetbo dashboard");
    let (out, err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let p = Proc(child);
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let stderr = Arc::new(Mutex::new(String::new()));
    let s2 = stderr.clone();
    std::thread::spawn(move || {
        let mut r = BufReader::new(err);
        let mut line = String::new();
        while r.read_line(&mut line).is_ok_and(|n| n > 0) {
            s2.lock().unwrap().push_str(&line);
            line.clear();
        }
    });
    let t0 = Instant::now();
    let mut seen = Vec::new();
    loop {
        let left = WAIT.saturating_sub(t0.elapsed());
        match rx.recv_timeout(left) {
            Ok(l) => {
                if let Some(url) = l.strip_prefix("hetbo dashboard: http://") {
                    let addr = url.split('/').next().unwrap().parse().unwrap();
                    return Dash {
                        _proc: p,
                        addr,
                        stderr,
                    };
                }
                seen.push(l);
            }
            Err(_) => panic!(
                "hetbo dashboard printed no URL within {} s: {seen:?} {}",
                WAIT.as_secs(),
                stderr.lock().unwrap()
            ),
        }
    }
}

/// The body of `GET /api/runs` at `addr`, or the connection's error.
fn api_runs(addr: SocketAddr) -> std::io::Result<String> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    s.set_write_timeout(Some(Duration::from_secs(5)))?;
    write!(
        s,
        "GET /api/runs HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut raw = String::new();
    s.read_to_string(&mut raw)?;
    Ok(raw)
}

fn serves(addr: SocketAddr) {
    let r = api_runs(addr).unwrap_or_else(|e| panic!("GET http://{addr}/api/runs: {e}"));
    assert!(
        r.starts_with("HTTP/1.1 200") && r.contains("\"name\":\"notes\""),
        "{r}"
    );
}

fn refused(addr: SocketAddr) {
    match api_runs(addr) {
        Err(e) => assert_eq!(e.kind(), ErrorKind::ConnectionRefused, "{addr}: {e}"),
        Ok(r) => panic!("{addr} answered, but nothing should listen there: {r}"),
    }
}

fn at(ip: &str, port: u16) -> SocketAddr {
    SocketAddr::new(ip.parse().unwrap(), port)
}

/// A directory the dashboard shows (as not a run: the flags are what is tested).
fn notes() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    std::fs::create_dir(t.path().join("notes")).unwrap();
    t
}

#[test]
fn dashboard_binds_loopback_unless_listen_says_otherwise() {
    let t = notes();
    let dir = t.path().join("notes");
    // No --listen: 127.0.0.1 and nothing else, not even 127.0.0.2.
    let d = dashboard(&dir, &[], &[]);
    assert_eq!(d.addr.ip().to_string(), "127.0.0.1");
    serves(d.addr);
    refused(at("127.0.0.2", d.addr.port()));
    assert!(
        !d.stderr().contains("beyond this machine"),
        "{}",
        d.stderr()
    );
    // --listen 127.0.0.2: there, and no longer on 127.0.0.1.
    let d = dashboard(&dir, &["--listen", "127.0.0.2"], &[]);
    assert_eq!(d.addr.ip().to_string(), "127.0.0.2");
    serves(d.addr);
    refused(at("127.0.0.1", d.addr.port()));
    // --listen 0.0.0.0: every interface, reached here over loopback, with
    // the warning that the page has no authentication.
    let d = dashboard(&dir, &["--listen", "0.0.0.0"], &[]);
    assert_eq!(d.addr.ip().to_string(), "0.0.0.0");
    serves(at("127.0.0.1", d.addr.port()));
    serves(at("127.0.0.2", d.addr.port()));
    let t0 = Instant::now();
    while !d.stderr().contains("beyond this machine") && t0.elapsed() < WAIT {
        std::thread::sleep(Duration::from_millis(20));
    }
    let err = d.stderr();
    assert!(
        err.contains("listens on 0.0.0.0:") && err.contains("without authentication"),
        "{err}"
    );
}

/// Waits for `path` to exist and returns its text.
fn wait_file(path: &Path, what: &str, d: &Dash) -> String {
    let t0 = Instant::now();
    while !path.is_file() {
        assert!(
            t0.elapsed() < WAIT,
            "{what}: nothing at {} within {} s; stderr: {}",
            path.display(),
            WAIT.as_secs(),
            d.stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    read(path)
}

#[test]
fn open_hands_the_url_to_the_browser_command() {
    use std::os::unix::fs::PermissionsExt;
    let t = notes();
    let dir = t.path().join("notes");
    // A browser that writes down its arguments (whole, then renamed) and exits.
    let got = t.path().join("browser-args.txt");
    let fake = t.path().join("fake-browser");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\nprintf '%s\\n' \"$@\" > '{0}.tmp' && mv '{0}.tmp' '{0}'\n",
            got.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    // $BROWSER's convention: `%s` is the URL; the first entry that starts wins.
    let browser = format!("/nonexistent/browser:{} --new-window %s", fake.display());
    let d = dashboard(&dir, &["--open"], &[("BROWSER", &browser)]);
    let args = wait_file(&got, "the fake browser", &d);
    let url = format!("http://{}/", d.addr);
    assert_eq!(args, format!("--new-window\n{url}\n"));
    serves(d.addr);
    assert!(!d.stderr().contains("warning: --open"), "{}", d.stderr());
    // Without --open nothing is started.
    std::fs::remove_file(&got).unwrap();
    let d = dashboard(&dir, &[], &[("BROWSER", &browser)]);
    serves(d.addr);
    std::thread::sleep(Duration::from_millis(300));
    assert!(!got.exists(), "a browser was started without --open");
}

#[test]
fn open_says_when_no_browser_starts_or_the_browser_fails() {
    let t = notes();
    let dir = t.path().join("notes");
    let warned = |d: &Dash, what: &str| {
        let t0 = Instant::now();
        while !d.stderr().contains("warning: --open") && t0.elapsed() < WAIT {
            std::thread::sleep(Duration::from_millis(20));
        }
        let err = d.stderr();
        let url = format!("open http://{}/ by hand", d.addr);
        assert!(err.contains(what) && err.contains(&url), "{err}");
        // The page is served all the same.
        serves(d.addr);
    };
    let d = dashboard(&dir, &["--open"], &[("BROWSER", "/nonexistent/browser")]);
    warned(&d, "cannot start $BROWSER (`/nonexistent/browser`: ");
    let d = dashboard(&dir, &["--open"], &[("BROWSER", "false")]);
    warned(&d, "`false` exited with exit status: 1");
}

#[test]
fn bad_address_and_port_in_use_are_clear() {
    let t = notes();
    let dir = t.path().join("notes");
    let f = run_within(
        hetbo()
            .arg("dashboard")
            .arg(&dir)
            .args(["--listen", "localhost:80"]),
        WAIT,
    );
    assert!(!f.status.success());
    assert!(
        f.stderr
            .contains("--listen `localhost:80`: not an address (give an IP address"),
        "{}",
        f.stderr
    );
    // A port this test holds.
    let held = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = held.local_addr().unwrap().port().to_string();
    let f = run_within(
        hetbo().arg("dashboard").arg(&dir).args(["--port", &port]),
        WAIT,
    );
    assert!(!f.status.success());
    assert!(
        f.stderr
            .contains(&format!("cannot listen on 127.0.0.1:{port}"))
            && f.stderr
                .contains("holds that port: give another --port, or --port 0"),
        "{}",
        f.stderr
    );
    assert!(
        !f.stdout.contains("hetbo dashboard: http://"),
        "{}",
        f.stdout
    );
}
