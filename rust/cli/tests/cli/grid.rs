//! `hetbo grid` end to end on the built-in pendulum: the whole grid is run
//! (no cell replaced by the experiment's start point), and the Q1 test in
//! summary.json agrees with the episodes it was computed from.

use crate::support::*;

#[test]
fn grid_covers_every_cell_and_tests_the_spread() {
    let src = std::fs::read_to_string(repo().join("scripts/experiments/pendulum.lua"))
        .expect("pendulum.lua");
    let s = src.replace("steps = 200", "steps = 40");
    let exp = repo().join(format!(
        "scripts/experiments/_e2e_grid_{}.lua",
        std::process::id()
    ));
    std::fs::write(&exp, s).unwrap();
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("grid");
    let o = hetbo()
        .args([
            "grid",
            exp.to_str().unwrap(),
            "--points",
            "4",
            "--repeats",
            "4",
        ])
        .args(["--plain", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&exp);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("Brown–Forsythe F(15, 48)"), "{stdout}");

    // 4 × 4 cells, each the product of the axes' 4 values: the start point
    // (λ = 0.05, σ = 0.1) is not among them.
    let pts = std::fs::read_to_string(out.join("grid_points.csv")).unwrap();
    let rows: Vec<Vec<f64>> = pts
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 16, "{pts}");
    let axis = |c: usize| {
        let mut v: Vec<f64> = rows.iter().map(|r| r[c]).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    assert_eq!((axis(0).len(), axis(1).len()), (4, 4), "{pts}");
    assert!((axis(0)[3] - 1.2).abs() < 1e-12 && (axis(1)[3] - 3.0).abs() < 1e-12);

    // Brown–Forsythe recomputed here from grid_episodes.csv.
    let eps = std::fs::read_to_string(out.join("grid_episodes.csv")).unwrap();
    let header: Vec<&str> = eps.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (cl, cs, cr) = (col("lambda"), col("sigma"), col("return"));
    let mut cells: std::collections::BTreeMap<(u64, u64), Vec<f64>> = Default::default();
    for l in eps.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let x = |c: usize| f[c].parse::<f64>().unwrap();
        cells
            .entry((x(cl).to_bits(), x(cs).to_bits()))
            .or_default()
            .push(x(cr));
    }
    assert_eq!(cells.len(), 16);
    let z: Vec<Vec<f64>> = cells
        .values()
        .map(|c| {
            let mut s = c.clone();
            s.sort_by(f64::total_cmp);
            let med = 0.5 * (s[1] + s[2]);
            c.iter().map(|v| (v - med).abs()).collect()
        })
        .collect();
    let all: Vec<f64> = z.iter().flatten().copied().collect();
    let grand = all.iter().sum::<f64>() / all.len() as f64;
    let means: Vec<f64> = z.iter().map(|g| g.iter().sum::<f64>() / 4.0).collect();
    let between: f64 = means.iter().map(|m| 4.0 * (m - grand).powi(2)).sum();
    let within: f64 = z
        .iter()
        .zip(&means)
        .map(|(g, m)| g.iter().map(|v| (v - m).powi(2)).sum::<f64>())
        .sum();
    let f_here = (between / 15.0) / (within / 48.0);

    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let h = &sum["heteroscedasticity"];
    let bf = &h["brown_forsythe"];
    assert_eq!(
        (h["cells"].as_u64(), h["episodes"].as_u64()),
        (Some(16), Some(64))
    );
    assert_eq!(
        (bf["df1"].as_f64(), bf["df2"].as_f64()),
        (Some(15.0), Some(48.0))
    );
    let f = bf["f"].as_f64().unwrap();
    assert!((f - f_here).abs() <= 1e-9 * f_here.abs(), "{f} vs {f_here}");
    let p = bf["p"].as_f64().unwrap();
    let verdict = h["verdict"].as_str().unwrap();
    assert_eq!(verdict == "heteroscedastic", p < 0.01, "{h}");
    for fig in ["grid_spread.png", "noise_vs_measured.png", "heatmap.png"] {
        assert!(out.join(fig).exists(), "{fig} missing");
    }
}
