//! Writes a synthetic run directory, for timing the dashboard on a run of
//! the size of a long comparison: by default 5 methods × 30 seeds × 32
//! iterations × 3 episodes, and 10 re-evaluation episodes at each of 4
//! checkpoints (20 400 episodes), over a 2-D space, in the
//! journal's own format (hetbo-report's `Entry`, one JSON line each).
//!
//! ```sh
//! cargo run -p hetbo-dashboard --example synthetic_journal -- /tmp/big [SEEDS ITERATIONS]
//! hetbo dashboard /tmp/big
//! ```
//!
//! The returns are a smooth function of x with noise that grows with λ,
//! from a fixed hash, so every run of this example writes the same file.

use hetbo_report::journal::{checkpoints_for, Entry, JOURNAL_VERSION};
use hetbo_report::{DimSpec, EpisodeRecord, RunKind, RunSpec, Start};
use std::io::{BufWriter, Write};
use std::path::PathBuf;

/// A uniform number in [0, 1) from a 64-bit key (SplitMix64).
fn unit(z: u64) -> f64 {
    hetbo_seed::unit_f64(hetbo_seed::splitmix64(z))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(
        args.first()
            .ok_or("usage: synthetic_journal OUT_DIR [SEEDS ITERATIONS]")?,
    );
    let seeds: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let iterations: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(32);
    let methods = ["hetero", "homo", "paper", "cmaes", "random"];
    let episodes = 3;
    let spec = RunSpec {
        experiment: "synthetic.lua".into(),
        experiment_hash: "0".into(),
        name: "synthetic".into(),
        task: "pendulum".into(),
        task_score: false,
        model: "pendulum".into(),
        methods: methods.iter().map(|m| m.to_string()).collect(),
        seeds,
        first_seed: 0,
        iterations,
        episodes,
        steps: 200,
        batch: 1,
        seed: 1,
        dims: vec![
            DimSpec::log("lambda", 1e-3, 1.2),
            DimSpec::linear("sigma", 0.05, 3.0),
        ],
        start: Some(vec![0.05, 0.1]),
        plant: "pendulum".into(),
        kind: RunKind::Run,
        noise_degree: 3,
        grid_points: None,
        reevaluate: 10,
        checkpoints: checkpoints_for(iterations),
        risk: Default::default(),
        risk_handling: Default::default(),
        tuners: Default::default(),
    };
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("journal.jsonl");
    let mut w = BufWriter::new(std::fs::File::create(&path)?);
    let mut line = |e: &Entry| -> std::io::Result<()> {
        serde_json::to_writer(&mut w, e)?;
        w.write_all(b"\n")
    };
    line(&Entry::Header {
        version: JOURNAL_VERSION,
        spec: Box::new(spec.clone()),
    })?;
    line(&Entry::Session {
        how: Start::Run,
        workers: 2,
        unix_time: 1.7e9,
        cost_path: None,
        tuner_notes: Vec::new(),
    })?;
    let mut n = 0u64;
    let mut episode =
        |m: usize, s: usize, it: usize, rep: usize, x: &[f64], src: &str, reeval: Option<usize>| {
            n += 1;
            let (l, sg) = (x[0].ln(), x[1]);
            let mean = -400.0 * ((l + 2.0).powi(2) / 8.0 + (sg - 1.2).powi(2) / 2.0);
            let noise = 20.0 + 60.0 * (l - 1e-3f64.ln()) / (1.2f64.ln() - 1e-3f64.ln());
            let z = unit(n * 7919 + 1) + unit(n * 104_729 + 3) - 1.0;
            Entry::Episode(EpisodeRecord {
                method: methods[m].into(),
                seed: s,
                iter: it,
                point: 0,
                rep,
                x: x.to_vec(),
                episode_seed: n,
                ret: mean + noise * z * 2.4,
                steps: 200,
                wall_s: 0.05,
                plant: "pendulum/0".into(),
                worker: (n % 2) as usize,
                source: src.into(),
                reeval,
                replay_of: None,
            })
        };
    for (m, _) in methods.iter().enumerate() {
        for s in 0..seeds {
            let key = (m * 1000 + s) as u64 * 100_000;
            for it in 0..iterations {
                let (x, src) = if it == 0 {
                    (vec![0.05, 0.1], "start")
                } else {
                    let u = unit(key + it as u64 * 2);
                    let v = unit(key + it as u64 * 2 + 1);
                    let x = vec![
                        (1e-3f64.ln() + u * (1.2f64.ln() - 1e-3f64.ln())).exp(),
                        0.05 + v * 2.95,
                    ];
                    (
                        x,
                        if it <= 5 {
                            "design"
                        } else if it % 17 == 0 {
                            "fallback"
                        } else {
                            "model"
                        },
                    )
                };
                if src == "fallback" {
                    line(&Entry::FitFailed {
                        method: methods[m].into(),
                        seed: s,
                        iter: it,
                        reason: "synthetic: the noise model's fit did not converge".into(),
                    })?;
                }
                for rep in 0..episodes {
                    line(&episode(m, s, it, rep, &x, src, None))?;
                }
                if spec.checkpoints.contains(&(it + 1)) {
                    for rep in 0..spec.reevaluate {
                        line(&episode(
                            m,
                            s,
                            it + 1,
                            rep,
                            &x,
                            "posterior-mean",
                            Some(it + 1),
                        ))?;
                    }
                }
            }
        }
    }
    line(&Entry::Done {
        unix_time: 1.7e9 + 3600.0,
    })?;
    w.flush()?;
    let bytes = std::fs::metadata(&path)?.len();
    println!(
        "{}: {n} episodes, {:.1} MB",
        path.display(),
        bytes as f64 / 1e6
    );
    Ok(())
}
