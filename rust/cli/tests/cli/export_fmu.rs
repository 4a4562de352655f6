//! `hetbo export-fmu` packs the controller an experiment (and a run's
//! recommendation) describes; refusals say why. fmpy runs the archives in
//! tests/python/test_fmu_controller.py.

use crate::support::*;

use std::time::Duration;

/// The entry `name` of a stored (uncompressed) ZIP archive, as export-fmu writes them.
fn entry(zip: &[u8], name: &str) -> Option<Vec<u8>> {
    let u16_at = |i: usize| u16::from_le_bytes([zip[i], zip[i + 1]]) as usize;
    let u32_at =
        |i: usize| u32::from_le_bytes([zip[i], zip[i + 1], zip[i + 2], zip[i + 3]]) as usize;
    let mut i = 0;
    while i + 30 <= zip.len() && zip[i..i + 4] == *b"PK\x03\x04" {
        let (size, nlen, xlen) = (u32_at(i + 18), u16_at(i + 26), u16_at(i + 28));
        let n = &zip[i + 30..i + 30 + nlen];
        let data = i + 30 + nlen + xlen;
        if n == name.as_bytes() {
            return Some(zip[data..data + size].to_vec());
        }
        i = data + size;
    }
    None
}

/// A directory with a stand-in FMU library and a run directory whose
/// summary is `summary`: what export-fmu reads of a run.
fn fake_run(summary: &str) -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let lib = dir.path().join("libhetbo_fmu.so");
    std::fs::write(&lib, b"not really a library").expect("write");
    let run = dir.path().join("run");
    std::fs::create_dir(&run).expect("mkdir");
    std::fs::write(run.join("summary.json"), summary).expect("write summary");
    (dir, lib, run)
}

#[test]
fn exports_the_runs_recommendation_with_its_scripts() {
    let (dir, lib, run) = fake_run(
        r#"{"experiment": "pendulum", "task": "pendulum", "model": "pendulum", "dims": ["lambda", "sigma"],
            "best": {"method": "hetero", "seed": 0, "x": [0.3, 1.25], "y": -10.0, "std": 1.0}}"#,
    );
    let out = dir.path().join("p.fmu");
    let f = run_within(
        hetbo()
            .args([
                "export-fmu",
                "scripts/experiments/pendulum.lua",
                "--cost",
                "script",
            ])
            .arg("--run")
            .arg(&run)
            .arg("--library")
            .arg(&lib)
            .arg("--out")
            .arg(&out)
            .args(["--fmi", "2", "--seed", "42"]),
        Duration::from_secs(60),
    );
    assert!(f.status.success(), "{}", f.stderr);
    assert!(f.stdout.contains("best observed point"), "{}", f.stdout);
    let zip = std::fs::read(&out).expect("the archive");
    let spec: serde_json::Value =
        serde_json::from_slice(&entry(&zip, "resources/controller.json").expect("controller.json"))
            .expect("json");
    assert_eq!(spec["lambda"], 0.3);
    assert_eq!(spec["sigma"], serde_json::json!([1.25]));
    assert_eq!(spec["seed"], 42);
    assert_eq!(spec["horizon"], 10);
    assert_eq!(
        entry(&zip, "binaries/linux64/hetbo_mppi.so").expect("binary"),
        b"not really a library"
    );
    let md = String::from_utf8(entry(&zip, "modelDescription.xml").expect("xml")).expect("utf-8");
    assert!(md.contains("fmiVersion=\"2.0\"") && md.contains("hetbo:1:mppi:"));
    for s in ["experiments/pendulum.lua", "tasks/pendulum.lua"] {
        let carried = entry(&zip, &format!("resources/scripts/{s}")).expect(s);
        assert_eq!(
            carried,
            std::fs::read(repo().join("scripts").join(s)).expect(s)
        );
    }
}

#[test]
fn refusals_say_why() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("p.fmu");
    let cases: [(&[&str], &str); 3] = [
        (&["--fmi", "4"], "expected 2 or 3"),
        (
            &["--library", "/nonexistent/libhetbo_fmu.so"],
            "cannot read",
        ),
        (&["--lambda=-1"], "lambda"),
    ];
    for (extra, says) in cases {
        let lib = dir.path().join("lib.so");
        std::fs::write(&lib, b"x").expect("write");
        let mut c = hetbo();
        c.args(["export-fmu", "scripts/experiments/pendulum.lua", "--out"])
            .arg(&out);
        if !extra.contains(&"--library") {
            c.arg("--library").arg(&lib);
        }
        let f = run_within(c.args(extra), Duration::from_secs(60));
        assert!(!f.status.success(), "{extra:?} was accepted");
        assert!(f.stderr.contains(says), "{extra:?}: {}", f.stderr);
        assert!(!out.exists());
    }
}

/// A run that tuned task parameters hands them to the controller: the
/// export carries every parameter of the task at the run's point (the
/// untuned at their defaults), which the FMU's controller then sets.
#[test]
fn a_point_with_tuned_task_parameters_carries_them() {
    let (dir, lib, run) = fake_run(
        r#"{"experiment": "cartpole_weights", "task": "cartpole_weights", "model": "cartpole",
            "dims": ["lambda", "sigma", "w_angle", "w_pos"],
            "best": {"method": "bo_hetero", "seed": 0, "x": [0.3, 1.25, 120.0, 2.0], "y": -10.0, "std": 1.0}}"#,
    );
    let out = dir.path().join("p.fmu");
    let f = run_within(
        hetbo()
            .args(["export-fmu", "scripts/experiments/cartpole_weights.lua"])
            .arg("--run")
            .arg(&run)
            .arg("--library")
            .arg(&lib)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(60),
    );
    assert!(f.status.success(), "{}", f.stderr);
    let zip = std::fs::read(&out).expect("the archive");
    let spec: serde_json::Value =
        serde_json::from_slice(&entry(&zip, "resources/controller.json").expect("controller.json"))
            .expect("json");
    assert_eq!(
        spec["task_params"],
        serde_json::json!([
            ["w_angle", 120.0],
            ["w_omega", 1.0],
            ["w_pos", 2.0],
            ["w_vel", 1.0]
        ])
    );
    // Away from the defaults the Rust cost of `cartpole` is not the task's.
    assert_eq!(
        spec["cost"],
        serde_json::json!({"script": {"experiment": "experiments/cartpole_weights.lua"}})
    );
    // The FMU (FMI 3.0 by default) declares them as tunable parameters
    // starting at the run's values.
    let md = String::from_utf8(entry(&zip, "modelDescription.xml").expect("modelDescription.xml"))
        .expect("utf-8");
    for (name, start) in [
        ("w_angle", "120.0"),
        ("w_omega", "1.0"),
        ("w_pos", "2.0"),
        ("w_vel", "1.0"),
    ] {
        let var = md
            .lines()
            .find(|l| l.contains(&format!("<Float64 name=\"task.{name}\"")))
            .unwrap_or_else(|| panic!("no task.{name} in:\n{md}"));
        assert!(
            var.contains("causality=\"parameter\"") && var.contains("variability=\"tunable\""),
            "{var}"
        );
        assert!(var.contains(&format!("start=\"{start}\"")), "{var}");
    }
    // and asking for it is refused rather than dropping the weights.
    let f = run_within(
        hetbo()
            .args([
                "export-fmu",
                "scripts/experiments/cartpole_weights.lua",
                "--cost",
                "builtin",
            ])
            .arg("--run")
            .arg(&run)
            .arg("--library")
            .arg(&lib)
            .arg("--out")
            .arg(dir.path().join("q.fmu")),
        Duration::from_secs(60),
    );
    assert!(!f.status.success());
    assert!(
        f.stderr
            .contains("has no task parameters, and this point sets w_angle = 120, w_pos = 2"),
        "{}",
        f.stderr
    );
}
