//! `hetbo resume` holds a run to the tuners it started with: a run begun by
//! a hetbo whose `bo{}` default differed goes on with the journalled
//! configuration, not the resuming hetbo's defaults.
//!
//! The "older hetbo" is simulated by a journal whose header records
//! `input_warp = "none"` for a method that the experiment leaves at its
//! default (`auto`, the Kumaraswamy warp here): the first four episodes of
//! a run of the same experiment with `input_warp = "none"` written in,
//! re-headed to the default experiment. Those episodes (the start point
//! and the first design point) do not depend on the warp; every model
//! proposal after them does.

use crate::support::*;

use std::path::Path;

/// FNV-1a 64, as the header's `experiment_hash` (an independent copy).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn run(exp: &Path, out: &Path) {
    let o = hetbo()
        .args([
            "run",
            exp.to_str().unwrap(),
            "--seeds",
            "1",
            "--plain",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn resume(dir: &Path, extra: &[&str]) -> std::process::Output {
    hetbo()
        .args(["resume", "--plain"])
        .args(extra)
        .arg(dir)
        .output()
        .unwrap()
}

/// `from`'s journal cut to its header and first `n` episodes, re-headed to
/// `exp`, with `edit` applied to the header's run; in `dir`.
fn cut_journal(
    from: &Path,
    exp: &Path,
    n: usize,
    dir: &Path,
    edit: impl Fn(&mut serde_json::Map<String, serde_json::Value>),
) {
    std::fs::create_dir_all(dir).unwrap();
    let text = read(&from.join("journal.jsonl"));
    let mut lines = text.lines();
    let mut head: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    head["spec"]["experiment"] = exp.display().to_string().into();
    // An experiment is named after its file.
    head["spec"]["name"] = exp.file_stem().unwrap().to_str().unwrap().into();
    head["spec"]["experiment_hash"] =
        format!("{:016x}", fnv1a(&std::fs::read(exp).unwrap())).into();
    edit(head["spec"].as_object_mut().unwrap());
    let mut out = format!("{head}\n");
    let mut eps = 0;
    for l in lines {
        if eps == n {
            break;
        }
        if l.contains("\"kind\":\"episode\"") {
            eps += 1;
        }
        out.push_str(l);
        out.push('\n');
    }
    assert_eq!(eps, n);
    std::fs::write(dir.join("journal.jsonl"), out).unwrap();
}

fn observations(dir: &Path) -> String {
    read(&dir.join("observations.csv"))
}

#[test]
fn a_resume_goes_on_with_the_tuners_the_run_started_with() {
    let plain = small_pendulum(
        "tuners_default",
        "plant = builtin(\"pendulum\", { init = \"random\" })",
        6,
        2,
        30,
    );
    let pinned = small_pendulum(
        "tuners_none",
        "plant = builtin(\"pendulum\", { init = \"random\" })",
        6,
        2,
        30,
    );
    let s = read(&pinned.0).replace("init = 2", "init = 2, input_warp = \"none\"");
    std::fs::write(&pinned.0, s).unwrap();
    let d = tempfile::tempdir().unwrap();
    let (with_none, with_default) = (d.path().join("none"), d.path().join("default"));
    run(&pinned.0, &with_none);
    run(&plain.0, &with_default);
    // The test can fail: the warp changes what the model proposes.
    assert_ne!(observations(&with_none), observations(&with_default));
    let head: serde_json::Value = serde_json::from_str(
        read(&with_default.join("journal.jsonl"))
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(
        head["spec"]["tuners"]["bo_hetero"]["input_warp"], "auto",
        "{head}"
    );

    // Begun as `none`: resumed as `none`, said on stderr and in the journal.
    let cut = d.path().join("cut");
    cut_journal(&with_none, &plain.0, 4, &cut, |_| {});
    let o = resume(&cut, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("method `bo_hetero`: resumed with the tuner configuration the run started with; this hetbo's would differ in input_warp (`none` then, `auto` now)"),
        "{err}"
    );
    assert_eq!(observations(&cut), observations(&with_none));
    let last_session = read(&cut.join("journal.jsonl"))
        .lines()
        .rfind(|l| l.contains("\"kind\":\"session\""))
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .unwrap();
    assert_eq!(last_session["how"], "resume");
    assert!(
        last_session["tuner_notes"][0]
            .as_str()
            .unwrap()
            .contains("input_warp (`none` then, `auto` now)"),
        "{last_session}"
    );

    // A journal that lacks the setting cannot say what the run used.
    let lacking = d.path().join("lacking");
    cut_journal(&with_none, &plain.0, 4, &lacking, |s| {
        s["tuners"]["bo_hetero"]
            .as_object_mut()
            .unwrap()
            .remove("input_warp");
    });
    let o = resume(&lacking, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "resumed a run it cannot hold to its tuners"
    );
    assert!(
        err.contains("method `bo_hetero`'s journal lacks settings this hetbo has added since the run began: input_warp (not recorded, `auto` now)")
            && err.contains("--accept-tuner-change"),
        "{err}"
    );
    assert_eq!(
        read(&lacking.join("journal.jsonl"))
            .matches("\"kind\":\"episode\"")
            .count(),
        4,
        "a refused resume wrote to the journal"
    );
    let o = resume(&lacking, &["--accept-tuner-change"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: --accept-tuner-change: method `bo_hetero`'s journal lacks settings"),
        "{err}"
    );
    // With this hetbo's configuration, the rest is the default's run.
    assert_eq!(observations(&lacking), observations(&with_default));

    // A journal from before tuners were recorded: resumed, with a warning.
    let old = d.path().join("old");
    cut_journal(&with_none, &plain.0, 4, &old, |s| {
        s.remove("tuners");
    });
    let o = resume(&old, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("predates recorded tuner configurations"),
        "{err}"
    );
}
