//! What `hetbo run` and `hetbo resume` do with their output streams: a
//! reader that goes away (a pipe closed early, as `| head -1` does) stops
//! the run cleanly and resumably, and a torn journal line is reported once.

use crate::support::*;

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

/// The built-in pendulum, long enough (2 seeds × 30 iterations × 3
/// episodes) that it is still running when the test closes the pipe.
fn experiment(tag: &str) -> TempFile {
    experiment_copy(
        "pendulum",
        tag,
        &[
            ("iterations = 20", "iterations = 30"),
            ("steps = 200", "steps = 100"),
        ],
    )
}

/// Every line of the journal is whole JSON: nothing torn, nothing half written.
fn journal_lines(dir: &Path) -> Vec<serde_json::Value> {
    let text = read(&dir.join("journal.jsonl"));
    assert!(text.ends_with('\n'), "journal ends in a torn line");
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

fn count(lines: &[serde_json::Value], kind: &str) -> usize {
    lines.iter().filter(|v| v["kind"] == kind).count()
}

/// Spawns `hetbo <args>` with one stream piped to the test, reads one line
/// of it, closes it, and waits (bounded) for hetbo to end. Returns the exit
/// code and what hetbo wrote to its other stream.
fn close_after_first_line(args: &[&str], close_stdout: bool) -> (Option<i32>, String) {
    let mut cmd = hetbo();
    cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("spawn hetbo run");
    let (closing, other): (Box<dyn Read + Send>, Box<dyn Read + Send>) = if close_stdout {
        (
            Box::new(child.stdout.take().unwrap()),
            Box::new(child.stderr.take().unwrap()),
        )
    } else {
        (
            Box::new(child.stderr.take().unwrap()),
            Box::new(child.stdout.take().unwrap()),
        )
    };
    let other = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = BufReader::new(other).read_to_string(&mut s);
        s
    });
    let mut p = Proc(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut r = BufReader::new(closing);
        let mut line = String::new();
        let _ = r.read_line(&mut line);
        // Dropping the reader closes the pipe's read end.
        drop(r);
        let _ = tx.send(line);
    });
    let first = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("hetbo printed no first line within 30 s");
    assert!(!first.is_empty(), "hetbo closed its stream without a line");
    let status = p.wait_within(Duration::from_secs(60), || {
        "hetbo did not end within 60 s of its reader going away".into()
    });
    (status.code(), other.join().unwrap_or_default())
}

/// Continues the run in `dir` to its end and checks it is complete.
fn resume_completes(dir: &Path) {
    let r = run_within(
        hetbo().arg("resume").arg(dir).arg("--plain"),
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "resume failed: {}", r.stderr);
    let lines = journal_lines(dir);
    assert_eq!(count(&lines, "episode"), 2 * 30 * 3);
    assert_eq!(count(&lines, "done"), 1);
}

#[test]
fn json_progress_into_a_pipe_closed_early_stops_the_run_resumably() {
    let exp = experiment("closed_stdout");
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = out.to_str().unwrap();
    let run = [
        "run",
        exp.0.to_str().unwrap(),
        "--json",
        "--seeds",
        "2",
        "--out",
        o,
    ];
    let (code, stderr) = close_after_first_line(&run, true);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(code, Some(141), "{stderr}");
    assert!(
        stderr.contains("stdout was closed (broken pipe), so the run stopped")
            && stderr.contains(&format!("hetbo resume {o}")),
        "{stderr}"
    );
    // Stopped early, between two whole journal lines.
    let lines = journal_lines(&out);
    assert_eq!(count(&lines, "done"), 0);
    let done = count(&lines, "episode");
    assert!(done < 2 * 30 * 3);
    // `hetbo resume` into a pipe closed early stops the same way.
    let (code, stderr) = close_after_first_line(&["resume", o, "--json"], true);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(code, Some(141), "{stderr}");
    let lines = journal_lines(&out);
    assert_eq!(count(&lines, "done"), 0);
    assert!(count(&lines, "episode") >= done);
    resume_completes(&out);
}

#[test]
fn plain_progress_into_a_stderr_pipe_closed_early_stops_the_run_resumably() {
    let exp = experiment("closed_stderr");
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let o = out.to_str().unwrap();
    let run = [
        "run",
        exp.0.to_str().unwrap(),
        "--plain",
        "--seeds",
        "2",
        "--out",
        o,
    ];
    let (code, stdout) = close_after_first_line(&run, false);
    assert!(!stdout.contains("panicked"), "{stdout}");
    assert_eq!(code, Some(141), "{stdout}");
    journal_lines(&out);
    resume_completes(&out);
}

#[test]
fn resume_says_once_that_it_drops_a_torn_last_line() {
    let exp = experiment_copy(
        "pendulum",
        "torn",
        &[
            ("iterations = 20", "iterations = 3"),
            ("steps = 200", "steps = 20"),
            ("episodes = 3", "episodes = 2"),
            ("init = 5", "init = 2"),
        ],
    );
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let r = run_within(
        hetbo()
            .args([
                "run",
                exp.0.to_str().unwrap(),
                "--plain",
                "--seeds",
                "1",
                "--out",
            ])
            .arg(&out),
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", r.stderr);
    // As if killed in the middle of a write: the last two lines (an episode
    // and `done`) are gone and a third of a line was written.
    let jpath = out.join("journal.jsonl");
    let text = read(&jpath);
    let keep: Vec<&str> = text.lines().collect();
    let keep = &keep[..keep.len() - 2];
    let torn = r#"{"kind":"episode","method":"bo_he"#;
    std::fs::write(&jpath, format!("{}\n{torn}", keep.join("\n"))).unwrap();
    let r = run_within(
        hetbo().arg("resume").arg(&out).arg("--plain"),
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let warnings: Vec<&str> = r.stderr.lines().filter(|l| l.contains("torn")).collect();
    assert_eq!(warnings.len(), 1, "{}", r.stderr);
    assert!(
        warnings[0].starts_with(&format!(
            "warning: journal `{}` ends in a torn line ({} bytes after the last newline",
            jpath.display(),
            torn.len()
        )),
        "{}",
        warnings[0]
    );
    let lines = journal_lines(&out);
    assert_eq!(count(&lines, "episode"), 3 * 2);
    assert_eq!(count(&lines, "done"), 1);
}

/// `hetbo fit … | head -1`: the predictions (far more than a pipe holds)
/// go to a stdout closed after the first line; hetbo stops with 141 and
/// no panic.
#[test]
fn fit_into_a_pipe_closed_early_stops_without_a_panic() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data.csv");
    let mut csv = String::from("x,y\n");
    for i in 0..30 {
        let x = i as f64 / 29.0;
        csv.push_str(&format!(
            "{x},{}\n",
            (6.0 * x).sin() + 0.1 * ((i * 7 % 5) as f64)
        ));
    }
    std::fs::write(&data, csv).unwrap();
    let grid = d.path().join("grid.csv");
    let mut g = String::from("x\n");
    for i in 0..40_000 {
        g.push_str(&format!("{}\n", i as f64 / 40_000.0));
    }
    std::fs::write(&grid, g).unwrap();
    let args = [
        "fit",
        data.to_str().unwrap(),
        "--x",
        "x",
        "--y",
        "y",
        "--predict",
        grid.to_str().unwrap(),
    ];
    let (code, stderr) = close_after_first_line(&args, true);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(code, Some(141), "{stderr}");
}
