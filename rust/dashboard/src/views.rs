//! The JSON the page draws, each built from a run's journal with
//! hetbo-report's own derivations ([`results::summary`],
//! [`results::observations`]), so the page shows what `summary.json` and
//! `observations.csv` say.

use crate::run::{Content, RunData, RunDir, RUNNING_FOR};
use hetbo_opt::Objective;
use hetbo_report::journal::total_episodes;
use hetbo_report::results::{self, Observation};
use hetbo_report::{EpisodeRecord, RunKind};
use serde::Serialize;
use serde_json::{json, Value};
use std::time::SystemTime;

/// The state of a run directory: `done`, `running` (journal written in the
/// last minute), `stopped` (neither: killed or paused; `hetbo resume`
/// continues it), `not_a_run` or `broken` (a journal that cannot be read).
pub fn state(c: &Content) -> &'static str {
    match c {
        Content::NotARun(_) => "not_a_run",
        Content::Broken(_) => "broken",
        Content::Run(d) if d.done => "done",
        Content::Run(d) => {
            let recent = d
                .modified
                .and_then(|m| SystemTime::now().duration_since(m).ok())
                .is_some_and(|age| age < RUNNING_FOR);
            if recent {
                "running"
            } else {
                "stopped"
            }
        }
    }
}

/// Episodes journalled so far (0 when not a run).
pub fn episodes(c: &Content) -> usize {
    match c {
        Content::Run(d) => d.episodes.len(),
        _ => 0,
    }
}

/// One entry of `/api/runs`.
pub fn run_entry(r: &RunDir) -> Value {
    let c = r.content();
    run_entry_locked(r, &c)
}

/// Estimated seconds to the end, and what the estimate rests on.
fn eta(d: &RunData) -> (Option<f64>, String) {
    let total = total_episodes(&d.spec);
    let left = total.saturating_sub(d.episodes.len());
    if d.done || left == 0 {
        return (Some(0.0), "complete".into());
    }
    // A run being written: the rate this page has seen over the last minute.
    if let (Some(a), Some(b)) = (d.growth.first(), d.growth.last()) {
        let dt = b.0.duration_since(a.0).as_secs_f64();
        if b.1 > a.1 && dt >= 5.0 {
            let rate = (b.1 - a.1) as f64 / dt;
            return (
                Some(left as f64 / rate),
                format!("{rate:.2} episodes/s seen over the last {dt:.0} s"),
            );
        }
    }
    // Otherwise the recent episodes' wall times over the workers that ran them.
    let recent: Vec<&EpisodeRecord> = d
        .episodes
        .iter()
        .rev()
        .filter(|e| e.replay_of.is_none())
        .take(200)
        .collect();
    if recent.is_empty() {
        return (None, "no episode yet".into());
    }
    let mut workers: Vec<usize> = recent.iter().map(|e| e.worker).collect();
    workers.sort_unstable();
    workers.dedup();
    let wall = recent.iter().map(|e| e.wall_s).sum::<f64>() / recent.len() as f64;
    let w = workers.len().max(1);
    (
        Some(left as f64 * wall / w as f64),
        format!(
            "mean wall time {wall:.3} s of the last {} episodes over {w} workers",
            recent.len()
        ),
    )
}

/// Episodes done and planned per method.
fn per_method(d: &RunData) -> Vec<Value> {
    let total = total_episodes(&d.spec) / d.spec.methods.len().max(1);
    d.spec
        .methods
        .iter()
        .map(|m| {
            let n = d.episodes.iter().filter(|e| e.method == *m).count();
            json!({"method": m, "episodes": n, "total": total})
        })
        .collect()
}

/// The latest episodes, newest last, each with its 1-based journal
/// episode number.
pub fn recent(d: &RunData, from: usize, max: usize) -> Vec<Value> {
    let n = d.episodes.len();
    let from = from.max(n.saturating_sub(max));
    d.episodes[from.min(n)..]
        .iter()
        .enumerate()
        .map(|(i, e)| episode_json(from + i + 1, e))
        .collect()
}

fn episode_json(number: usize, e: &EpisodeRecord) -> Value {
    json!({
        "n": number,
        "method": e.method,
        "seed": e.seed,
        "iter": e.iter,
        "point": e.point,
        "rep": e.rep,
        "x": e.x,
        "return": e.ret,
        "steps": e.steps,
        "wall_s": e.wall_s,
        "source": e.source,
        "reeval": e.reeval,
        "replay": e.replay_of.is_some(),
    })
}

/// `/api/runs/{name}`: progress, ETA, the run's summary (as summary.json
/// has it), fit failures, lost workers and the latest episodes.
pub fn overview(r: &RunDir) -> Value {
    let c = r.content();
    let mut v = run_entry_locked(r, &c);
    let Content::Run(d) = &*c else { return v };
    let total = total_episodes(&d.spec);
    let (eta_s, eta_basis) = eta(d);
    let files: Vec<&str> = [
        "summary.json",
        "observations.csv",
        "reevaluations.csv",
        "grid_points.csv",
        "grid_episodes.csv",
    ]
    .into_iter()
    .filter(|f| r.dir.join(f).is_file())
    .collect();
    v["spec"] = json!(d.spec);
    v["progress"] = json!(if total > 0 {
        d.episodes.len() as f64 / total as f64
    } else {
        1.0
    });
    v["eta_s"] = json!(eta_s);
    v["eta_basis"] = json!(eta_basis);
    v["pending_bytes"] = json!(d.pending_bytes);
    if d.pending_bytes > 0 && state(&c) != "running" {
        v["torn"] = json!(format!(
            "the journal ends in a torn line ({} bytes after the last newline: a write the stopped run did not finish); it is left out, as `hetbo resume` leaves it out",
            d.pending_bytes
        ));
    }
    v["per_method"] = json!(per_method(d));
    let summary = results::summary(&d.spec, &d.episodes);
    v["fit_failures"] = json!(d.fit_failures);
    v["workers_lost"] = json!(d.workers_lost);
    v["cost_switches"] = json!(d.cost_switches);
    v["files"] = json!(files);
    match &d.cost_path {
        Some(c) => {
            v["cost_path"] = json!(c.text);
            v["cost_path_traced"] = json!(c.traced);
        }
        None => {
            v["cost_path"] = json!(
                "not in this journal (written before hetbo journalled it, or by `hetbo grid` of a run without a scripted cost): `hetbo check` on the experiment names the cost path"
            );
            v["cost_path_traced"] = Value::Null;
        }
    }
    v["risk"] = risk(d, &summary);
    v["summary"] = json!(summary);
    v["recent"] = json!(recent(d, 0, 20));
    v
}

/// A non-mean objective in words: "10 % quantile of one episode's
/// return", "mean − 1.5·std of one episode's return".
pub fn objective_text(o: &Objective) -> String {
    // Shortest decimal of the level in per cent, without float noise.
    let short = |v: f64| format!("{}", (v * 1e9).round() / 1e9);
    match *o {
        Objective::Mean => "mean of one episode's return".into(),
        Objective::Quantile { q } => {
            format!("{} % quantile of one episode's return", short(100.0 * q))
        }
        Objective::MeanMinusStd { k } => {
            format!("mean − {}·std of one episode's return", short(k))
        }
        Objective::Cvar { alpha } => {
            format!(
                "mean of the worst {} % of episodes (CVaR)",
                short(100.0 * alpha)
            )
        }
    }
}

/// The run's objective and safety bound with each method's failed tuning
/// episodes (`null` for the mean without safety: the page is as for any
/// run). The failures are summary.json's, per seed index.
fn risk(d: &RunData, summary: &results::Summary) -> Value {
    let r = &d.spec.risk;
    if r.is_neutral() {
        return Value::Null;
    }
    let failures: Vec<Value> = match &r.safety {
        None => Vec::new(),
        Some(_) => summary
            .methods
            .iter()
            .map(|m| {
                json!({
                    "method": m.method,
                    "total": m.failures.iter().sum::<usize>(),
                    "per_seed": m.failures,
                })
            })
            .collect(),
    };
    json!({
        "objective": r.objective.label(),
        "objective_text": objective_text(&r.objective),
        "mean": r.objective.is_mean(),
        "safety": r.safety.map(|s| json!({
            "min_return": s.min_return,
            "probability": s.probability,
            "enforced": s.enforced(),
        })),
        "handling": d.spec.risk_handling,
        "failures": failures,
    })
}

fn run_entry_locked(r: &RunDir, c: &Content) -> Value {
    let mut v = json!({
        "name": r.name,
        "dir": r.dir.display().to_string(),
        "state": state(c),
        "episodes": episodes(c),
        "version": r.version(),
    });
    match c {
        Content::Run(d) => {
            v["total"] = json!(total_episodes(&d.spec));
            v["experiment"] = json!(d.spec.name);
            v["kind"] = json!(d.spec.kind);
            v["methods"] = json!(d.spec.methods);
        }
        Content::NotARun(m) | Content::Broken(m) => v["message"] = json!(m),
    }
    v
}

/// One evaluated point as the page lists it.
#[derive(Serialize)]
struct Point<'a> {
    method: &'a str,
    seed: usize,
    iter: usize,
    point: usize,
    x: &'a [f64],
    y: f64,
    std: f64,
    n: usize,
    min: f64,
    max: f64,
    source: &'a str,
    /// The run's objective of the point's episodes (y for the mean).
    score: f64,
}

fn point(o: &Observation) -> Point<'_> {
    Point {
        method: &o.method,
        seed: o.seed,
        iter: o.iter,
        point: o.point,
        x: &o.x,
        y: o.y,
        std: o.std,
        n: o.returns.len(),
        min: o.returns.iter().copied().fold(f64::INFINITY, f64::min),
        max: o.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        source: &o.source,
        score: o.score,
    }
}

/// `/api/runs/{name}/points`: every evaluated point with its replicates'
/// spread and source, and each re-evaluated recommendation.
pub fn points(r: &RunDir) -> Value {
    let c = r.content();
    let Content::Run(d) = &*c else {
        return run_entry_locked(r, &c);
    };
    let obs = results::observations(&d.spec, &d.episodes);
    let re: Vec<Value> = results::reevaluations(&d.spec, &d.episodes)
        .into_iter()
        .map(|(m, r)| json!({"method": m, "seed": r.seed, "checkpoint": r.checkpoint, "x": r.x, "how": r.how, "mean": r.mean, "std": r.std, "score": r.score, "n": r.n}))
        .collect();
    json!({
        "name": r.name,
        "version": r.version(),
        "dims": d.spec.dims,
        "episodes_per_point": d.spec.episodes,
        // What each point's `score` is, and the safety bound's return.
        "objective": d.spec.risk.objective.label(),
        "min_return": d.spec.risk.safety.map(|s| s.min_return),
        "points": obs.iter().map(point).collect::<Vec<_>>(),
        "reevaluations": re,
    })
}

/// `/api/compare`: each run's methods, best so far (mean and std over
/// seeds per iteration) and re-evaluated scores, as `hetbo plot --with`
/// draws them in one figure.
pub fn compare(runs: &[&RunDir]) -> Value {
    let mut series = Vec::new();
    let mut skipped = Vec::new();
    for r in runs {
        let c = r.content();
        let Content::Run(d) = &*c else {
            skipped.push(json!({"name": r.name, "state": state(&c)}));
            continue;
        };
        if d.spec.kind == RunKind::Grid {
            skipped.push(json!({"name": r.name, "state": "grid (no best-so-far curve)"}));
            continue;
        }
        let s = results::summary(&d.spec, &d.episodes);
        for m in s.methods {
            series.push(json!({
                "run": r.name,
                "method": m.method,
                "label": format!("{}/{}", r.name, m.method),
                "curve_mean": m.curve_mean,
                "curve_std": m.curve_std,
                "mean_best_y": m.mean_best_y,
                "seeds": m.seeds.len(),
                "reevaluated": m.reevaluated,
            }));
        }
    }
    json!({"series": series, "skipped": skipped})
}

/// The key of an evaluated point: its episodes share it.
type PointKey<'a> = (&'a str, usize, usize, usize);

fn key_of(e: &EpisodeRecord) -> PointKey<'_> {
    (e.method.as_str(), e.seed, e.iter, e.point)
}

/// `/api/runs/{name}/points/since?episodes=E&epoch=K`: the evaluated points
/// a page holding the first `E` episodes lacks, for a page that follows a
/// run without reloading it.
///
/// The points are numbered in journal order (`i`: by their first
/// episode), so a new point always gets the next number; the answer holds
/// every point with an episode after the first `E` (new ones, and older
/// ones that got another replicate), each with its number, for the page
/// to append or replace. `reset` is true (and every point is in it) when
/// the cursor does not hold: another epoch (the journal was read again
/// whole: replaced, or cut by `hetbo resume`) or more episodes than the
/// journal has.
pub fn points_since(r: &RunDir, since: usize, epoch: Option<u64>) -> Value {
    let c = r.content();
    let Content::Run(d) = &*c else {
        let mut v = run_entry_locked(r, &c);
        v["points"] = json!([]);
        v["count"] = json!(0);
        v["reset"] = json!(true);
        v["epoch"] = json!(r.epoch());
        return v;
    };
    let now = r.epoch();
    let n = d.episodes.len();
    let reset = since > n || epoch.is_some_and(|k| k != now);
    let since = if reset { 0 } else { since };
    // Journal order of the points, and which ones the new episodes touch.
    let tuning = |e: &&EpisodeRecord| e.reeval.is_none();
    let mut order: std::collections::HashMap<PointKey, usize> = Default::default();
    for e in d.episodes.iter().filter(tuning) {
        let k = order.len();
        order.entry(key_of(e)).or_insert(k);
    }
    let touched: std::collections::HashSet<PointKey> = d.episodes[since..]
        .iter()
        .filter(tuning)
        .map(key_of)
        .collect();
    // Their observations, by hetbo-report's own grouping, of their episodes.
    let mine: Vec<EpisodeRecord> = d
        .episodes
        .iter()
        .filter(tuning)
        .filter(|e| touched.contains(&key_of(e)))
        .cloned()
        .collect();
    let obs = results::observations(&d.spec, &mine);
    let mut pts: Vec<(usize, Value)> = obs
        .iter()
        .map(|o| {
            let i = order
                .get(&(o.method.as_str(), o.seed, o.iter, o.point))
                .copied()
                .unwrap_or(usize::MAX);
            let mut v = json!(point(o));
            v["i"] = json!(i);
            (i, v)
        })
        .collect();
    pts.sort_by_key(|p| p.0);
    json!({
        "name": r.name,
        "version": r.version(),
        "epoch": now,
        "state": state(&c),
        "since": since,
        "episodes": n,
        "reset": reset,
        "count": order.len(),
        "dims": d.spec.dims,
        "episodes_per_point": d.spec.episodes,
        "objective": d.spec.risk.objective.label(),
        "min_return": d.spec.risk.safety.map(|s| s.min_return),
        "points": pts.into_iter().map(|p| p.1).collect::<Vec<_>>(),
    })
}
