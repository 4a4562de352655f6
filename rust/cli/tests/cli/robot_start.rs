//! `[robot] start = "wait"` with no robot publishing odometry: the run stops
//! after one `start_timeout` with an error that says what it waited for.

use crate::support::*;

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, Instant};

#[test]
fn waiting_for_a_robot_that_is_not_there_takes_one_start_timeout() {
    let d = tempfile::tempdir().unwrap();
    let port = free_port();
    let cfg = pubsub_copy(
        d.path(),
        &[
            (
                "listen = [\"tcp/127.0.0.1:7447\"]",
                &format!("listen = [\"tcp/127.0.0.1:{port}\"]"),
            ),
            ("# [robot]\n", "[robot]\n"),
            ("# start = \"query\"", "start = \"wait\""),
            ("# start_timeout = 10.0", "start_timeout = 2.0"),
        ],
    );
    let exp = experiment_copy(
        "robot_circle",
        "robot_wait",
        &[
            ("iterations = 20", "iterations = 2"),
            ("horizon = 400", "horizon = 20"),
        ],
    );
    let mut child = hetbo()
        .args(["run", exp.0.to_str().unwrap(), "--plain", "--pubsub"])
        .arg(&cfg)
        .arg("--out")
        .arg(d.path().join("run"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn hetbo run");
    let stderr = child.stderr.take().unwrap();
    let mut p = Proc(child);
    // Each stderr line with the time it arrived.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send((Instant::now(), line));
        }
    });
    let status = p.wait_within(Duration::from_secs(60), || {
        "hetbo run did not stop within 60 s".into()
    });
    let end = Instant::now();
    let lines: Vec<(Instant, String)> = rx.try_iter().collect();
    let text: Vec<&str> = lines.iter().map(|(_, l)| l.as_str()).collect();
    let text = text.join("\n");
    assert!(!status.success(), "{text}");
    // The episodes start once the worker is ready; from then on, one wait.
    let (started, _) = lines
        .iter()
        .find(|(_, l)| l.contains("episodes already done"))
        .unwrap_or_else(|| panic!("no start line: {text}"));
    let waited = end - *started;
    assert!(
        waited >= Duration::from_millis(1900) && waited < Duration::from_millis(3000),
        "waited {waited:?} for a 2 s start_timeout: {text}"
    );
    assert!(
        text.contains("episode start (start = \"wait\"): waited 2.000 s (start_timeout) for odometry on `robot/odom`")
            && text.contains("but no odometry arrived"),
        "{text}"
    );
    assert!(!text.contains("set [robot] start = \"wait\""), "{text}");
}
