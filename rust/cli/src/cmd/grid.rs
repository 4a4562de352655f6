//! `hetbo grid`: grid search with repeated episodes — the best setting
//! (Table II's last columns) and the spread per point (the
//! heteroscedasticity), saved for `hetbo fit` and `noise = prior(...)`.

use anyhow::Result;
use hetbo_runner::app::{self, RunOptions};
use hetbo_runner::output::num;
use std::path::PathBuf;

/// Flags of `hetbo grid`.
#[derive(clap::Args)]
pub struct Args {
    /// Experiment script.
    pub experiment: PathBuf,
    /// Points per dimension (default: the experiment's grid{…}, else 10).
    #[arg(long)]
    pub points: Option<usize>,
    /// Episodes per grid point (default: the experiment's `episodes`).
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Run directory (default results/EXPERIMENT-grid-TIME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Parallel workers (default as for `hetbo run`: 1 for a built-in
    /// plant, every announced simulator for a zenoh plant).
    #[arg(long)]
    pub workers: Option<usize>,
    /// JSON progress and result.
    #[arg(long)]
    pub json: bool,
    /// Plain progress lines even on a terminal.
    #[arg(long)]
    pub plain: bool,
    /// pubsub.toml to use (default: ./pubsub.toml if present, else the
    /// built-in one); `--config` is the same flag.
    #[arg(long, visible_alias = "config", value_name = "PATH")]
    pub pubsub: Option<PathBuf>,
    /// Runtime listen endpoints.
    #[arg(long)]
    pub listen: Vec<String>,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let o = RunOptions {
        experiment: a.experiment.clone(),
        episodes: a.repeats,
        out: a.out.clone(),
        workers: a.workers,
        batch: 1,
        progress: Some(super::run::mode(a.json, a.plain)),
        pubsub: a.pubsub.clone(),
        listen: a.listen.clone(),
        grid_points: a.points,
        ..Default::default()
    };
    let r = app::run(&o, hetbo_runner::RunKind::Grid)?;
    super::run::print_report(&r, a.json);
    if !a.json {
        let pts = std::fs::read_to_string(r.dir.join("grid_points.csv")).unwrap_or_default();
        let mut rows: Vec<Vec<f64>> = pts
            .lines()
            .skip(1)
            .map(|l| l.split(',').filter_map(|v| v.parse().ok()).collect())
            .collect();
        let d = r.dims.len();
        rows.retain(|row| row.len() == d + 5);
        if !rows.is_empty() {
            let stds: Vec<f64> = rows.iter().map(|row| row[d + 2]).collect();
            let (lo, hi) = stds
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &s| {
                    (a.min(s), b.max(s))
                });
            out!(
                "per-point spread of one episode's return (std): {} … {} over {} points",
                num(lo),
                num(hi),
                rows.len()
            );
            rows.sort_by(|a, b| b[d + 1].total_cmp(&a[d + 1]));
            out!("top points ({}, n, mean, std):", r.dims.join(", "));
            for row in rows.iter().take(5) {
                let xs: Vec<String> = row[..d].iter().map(|v| num(*v)).collect();
                out!(
                    "  {}  n={} mean={} std={}",
                    xs.join(", "),
                    row[d],
                    num(row[d + 1]),
                    num(row[d + 2])
                );
            }
        }
        match &r.summary.heteroscedasticity {
            Some(h) => {
                let ratio = |r: Option<f64>| r.map_or("∞ (a cell without spread)".into(), num);
                out!(
                    "heteroscedasticity: std max/min {} over {} cells, {} over the {} cells of the top half by mean; Brown–Forsythe F({}, {}) = {}, p = {} (Levene F = {}, p = {}): {}",
                    ratio(h.std_ratio),
                    h.cells,
                    ratio(h.top_half_std_ratio),
                    h.top_half_cells,
                    h.brown_forsythe.df1,
                    h.brown_forsythe.df2,
                    num(h.brown_forsythe.f),
                    num(h.brown_forsythe.p),
                    num(h.levene.f),
                    num(h.levene.p),
                    h.verdict
                );
            }
            None => out!("heteroscedasticity: not tested (it needs two or more cells with two or more episodes each)"),
        }
        out!(
            "data for `hetbo fit` / noise = prior(...): {}",
            r.dir.join("grid_episodes.csv").display()
        );
    }
    Ok(())
}
