//! Results derived from the journal: `observations.csv`, `summary.json`,
//! the grid data, and the series the plots draw.

use crate::error::{ReportError, Result};
use crate::files::write_atomic;
use crate::journal::{EpisodeRecord, RunKind, RunSpec};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

/// One evaluated point: y = mean of its n_r returns (Algorithm 2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observation {
    /// Method.
    pub method: String,
    /// Seed index.
    pub seed: usize,
    /// Iteration.
    pub iter: usize,
    /// Batch point.
    pub point: usize,
    /// Hyper-parameters.
    pub x: Vec<f64>,
    /// Mean return y.
    pub y: f64,
    /// Sample standard deviation of the returns (0 for one episode).
    pub std: f64,
    /// The returns g_j in repetition order.
    pub returns: Vec<f64>,
    /// Where x came from (`start`, `design`, `model`, `fallback`).
    pub source: String,
    /// The run's objective of the returns ([`RunSpec::risk`]): y itself
    /// for the mean, else the empirical quantile or mean − k·std.
    pub score: f64,
}

/// The run's objective of some episode returns: their mean `mean` for the
/// mean objective (bit for bit what runs without one report), else the
/// empirical statistic (NaN if there are too few returns for it, which
/// the run's settings rule out).
pub fn score(spec: &RunSpec, returns: &[f64], mean: f64) -> f64 {
    if spec.risk.objective.is_mean() {
        mean
    } else {
        spec.risk.objective.empirical(returns).unwrap_or(f64::NAN)
    }
}

/// Groups the run's episodes (not the re-evaluations) into observations,
/// in (method order, seed, iter, point) order.
pub fn observations(spec: &RunSpec, eps: &[EpisodeRecord]) -> Vec<Observation> {
    let mut groups: BTreeMap<(usize, usize, usize, usize), Vec<&EpisodeRecord>> = BTreeMap::new();
    for e in eps.iter().filter(|e| e.reeval.is_none()) {
        let m = spec
            .methods
            .iter()
            .position(|m| *m == e.method)
            .unwrap_or(usize::MAX);
        groups
            .entry((m, e.seed, e.iter, e.point))
            .or_default()
            .push(e);
    }
    let mut out = Vec::new();
    for ((_, seed, iter, point), mut g) in groups {
        g.sort_by_key(|e| e.rep);
        let returns: Vec<f64> = g.iter().map(|e| e.ret).collect();
        let (y, std) = mean_std(&returns);
        let score = score(spec, &returns, y);
        out.push(Observation {
            score,
            method: g[0].method.clone(),
            seed,
            iter,
            point,
            x: g[0].x.clone(),
            y,
            std,
            returns,
            source: g[0].source.clone(),
        });
    }
    out
}

/// A recommendation's re-evaluation: one (method, seed, checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reevaluation {
    /// Seed index.
    pub seed: usize,
    /// Iterations done when it was recommended.
    pub checkpoint: usize,
    /// The recommendation.
    pub x: Vec<f64>,
    /// `posterior-mean` or `best-observed`.
    pub how: String,
    /// Mean of the fresh episodes.
    pub mean: f64,
    /// Sample standard deviation of the fresh episodes' returns.
    pub std: f64,
    /// Fresh episodes.
    pub n: usize,
    /// The run's objective over the fresh episodes (`mean` for the mean).
    pub score: f64,
}

/// The complete re-evaluations, in (method order, seed, checkpoint) order.
pub fn reevaluations(spec: &RunSpec, eps: &[EpisodeRecord]) -> Vec<(String, Reevaluation)> {
    let mut groups: BTreeMap<(usize, usize, usize), Vec<&EpisodeRecord>> = BTreeMap::new();
    for e in eps {
        if let Some(c) = e.reeval {
            let m = spec
                .methods
                .iter()
                .position(|m| *m == e.method)
                .unwrap_or(usize::MAX);
            groups.entry((m, e.seed, c)).or_default().push(e);
        }
    }
    groups
        .into_iter()
        .filter(|(_, g)| g.len() == spec.reevaluate)
        .map(|((_, seed, checkpoint), g)| {
            let rets: Vec<f64> = g.iter().map(|e| e.ret).collect();
            let (mean, std) = mean_std(&rets);
            (
                g[0].method.clone(),
                Reevaluation {
                    score: score(spec, &rets, mean),
                    seed,
                    checkpoint,
                    x: g[0].x.clone(),
                    how: g[0].source.clone(),
                    mean,
                    std,
                    n: rets.len(),
                },
            )
        })
        .collect()
}

/// Episodes spent by one (method, seed) in its first `iters` iterations.
pub fn episodes_spent(spec: &RunSpec, iters: usize) -> usize {
    (0..iters.min(spec.iterations))
        .map(|i| crate::journal::points_at(spec, i))
        .sum::<usize>()
        * spec.episodes
}

/// One method's re-evaluated score at one checkpoint, over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointScore {
    /// Iterations done.
    pub checkpoint: usize,
    /// Episodes each seed had spent by then.
    pub episodes_spent: usize,
    /// Seeds re-evaluated.
    pub seeds: usize,
    /// Mean over seeds of the re-evaluated objective (the mean return,
    /// or the run's quantile or mean − k·std over the fresh episodes).
    pub mean: f64,
    /// Its standard error (std over seeds / √seeds).
    pub se: f64,
    /// Each seed's re-evaluated objective, by seed index.
    pub per_seed: Vec<f64>,
    /// Mean over seeds of the best observed y by then (biased upwards by
    /// noise; beside the re-evaluation for comparison).
    pub best_observed: f64,
    /// Seeds whose recommendation came from the model's posterior mean.
    pub by_model: usize,
}

/// Mean and sample standard deviation (n − 1; 0 when n < 2).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (m, 0.0);
    }
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
    (m, var.sqrt())
}

/// Best y so far after each iteration of one (method, seed); iterations
/// not (yet) complete are left out.
pub fn best_so_far(spec: &RunSpec, obs: &[Observation], method: &str, seed: usize) -> Vec<f64> {
    let mine: Vec<&Observation> = obs
        .iter()
        .filter(|o| o.method == method && o.seed == seed)
        .collect();
    best_so_far_of(spec, &mine)
}

/// [`best_so_far`] of one (method, seed)'s observations.
fn best_so_far_of(spec: &RunSpec, mine: &[&Observation]) -> Vec<f64> {
    let mut per_iter: BTreeMap<usize, Vec<&Observation>> = BTreeMap::new();
    for &o in mine {
        per_iter.entry(o.iter).or_default().push(o);
    }
    let mut best = f64::NEG_INFINITY;
    let mut out = Vec::new();
    for it in 0..spec.iterations {
        let Some(v) = per_iter.get(&it) else { break };
        if v.iter().any(|o| o.returns.len() < spec.episodes) {
            break;
        }
        for o in v {
            best = best.max(o.score);
        }
        out.push(best);
    }
    out
}

/// Per-seed best of one method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedBest {
    /// Seed index.
    pub seed: usize,
    /// Best observed y.
    pub best_y: f64,
    /// Its x.
    pub best_x: Vec<f64>,
    /// Iteration it was found at.
    pub iter: usize,
    /// Iterations completed.
    pub iterations: usize,
}

/// Summary of one method over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// Method.
    pub method: String,
    /// Each seed's best.
    pub seeds: Vec<SeedBest>,
    /// Mean over seeds of the final best y.
    pub mean_best_y: f64,
    /// Standard deviation over seeds of the final best y.
    pub std_best_y: f64,
    /// Mean over seeds of best-so-far y per iteration.
    pub curve_mean: Vec<f64>,
    /// Standard deviation over seeds per iteration.
    pub curve_std: Vec<f64>,
    /// Lowest best-so-far y over seeds per iteration (the figure's band
    /// stays within the seeds' range); empty in older summaries.
    #[serde(default)]
    pub curve_min: Vec<f64>,
    /// Highest best-so-far y over seeds per iteration.
    #[serde(default)]
    pub curve_max: Vec<f64>,
    /// Observations by source (`start`, `design`, `model`, `fallback`).
    pub sources: BTreeMap<String, usize>,
    /// Asks whose model fit failed (the `fallback` observations).
    pub fit_failures: usize,
    /// Re-evaluated recommendations per checkpoint (`--reevaluate`).
    pub reevaluated: Vec<CheckpointScore>,
    /// With a safety bound: each seed's tuning episodes below it, by seed
    /// index (re-evaluations not counted).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<usize>,
}

/// `summary.json`. Contains no wall times, so a resumed run's summary is
/// identical to an uninterrupted one's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Experiment name.
    pub experiment: String,
    /// Task name (empty for a journal that did not record it).
    pub task: String,
    /// The task's return adds up its `score`, not its reward.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub task_score: bool,
    /// MPPI's rollout model (see [`RunSpec::model`]).
    pub model: String,
    /// `run` or `grid`.
    pub kind: RunKind,
    /// Hyper-parameter names.
    pub dims: Vec<String>,
    /// n_BO, n_r, n_e, q.
    pub iterations: usize,
    /// n_r.
    pub episodes_per_point: usize,
    /// n_e.
    pub steps_per_episode: usize,
    /// q.
    pub batch: usize,
    /// Episodes in the journal.
    pub episodes: usize,
    /// Whether every planned episode is present.
    pub complete: bool,
    /// Of `episodes`, those replayed from an identical one (same x, same
    /// seed, deterministic plants) rather than run: each method is charged
    /// for them all the same.
    pub replayed: usize,
    /// Fresh episodes per re-evaluation (0: none).
    pub reevaluate: usize,
    /// Per method.
    pub methods: Vec<MethodSummary>,
    /// Best observation overall: method, seed, x, y. Optimistic: the
    /// highest of many noisy means.
    pub best: Option<BestOverall>,
    /// The point the run hands over ([`recommendation`]): the best
    /// re-evaluated recommendation when there are re-evaluations, else the
    /// best observed point.
    pub recommended: Option<Recommendation>,
    /// The objective every score above is of (`mean`, `quantile(0.1)`,
    /// …); absent for the mean.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objective: Option<String>,
    /// The safety bound failures are counted against, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<hetbo_opt::Safety>,
    /// How each method took the objective and safety bound.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub risk_handling: BTreeMap<String, hetbo_opt::RiskHandling>,
    /// A grid run's test of the return's spread across its cells (Q1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heteroscedasticity: Option<crate::stats::Heteroscedasticity>,
}

/// The best observation of the whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BestOverall {
    /// Method.
    pub method: String,
    /// Seed.
    pub seed: usize,
    /// x.
    pub x: Vec<f64>,
    /// y.
    pub y: f64,
    /// Return spread (sample std) at that point.
    pub std: f64,
    /// The objective's statistic of its episodes, by which it is the best,
    /// when the objective is not the mean (y is then their mean).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
}

/// The point a run hands over (to `hetbo export-fmu --run`, and as the
/// last line of `hetbo run`), and how it scored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recommendation {
    /// Method.
    pub method: String,
    /// Seed index.
    pub seed: usize,
    /// The point.
    pub x: Vec<f64>,
    /// `true`: `score` is the objective (the mean, or the run's quantile or
    /// mean − k·std) of fresh episodes, an unbiased score; `false`: it is
    /// the best observed one (optimistic).
    pub reevaluated: bool,
    /// For a re-evaluated point, the checkpoint (iterations done) whose
    /// recommendation it is; else the iteration it was observed at (0-based).
    pub iter: usize,
    /// How the recommendation was chosen: `posterior-mean` or
    /// `best-observed` (a re-evaluated one), `best-observed` otherwise.
    pub how: String,
    /// The objective of its `episodes` episodes (the mean return by default).
    pub score: f64,
    /// Sample standard deviation of one episode's return there.
    pub std: f64,
    /// Episodes behind `score`.
    pub episodes: usize,
}

/// The run's recommendation: at the last checkpoint with complete
/// re-evaluations, the seed's recommendation whose fresh episodes scored
/// best; without re-evaluations, the best observed point (optimistic: the
/// highest of many noisy means).
pub fn recommendation(spec: &RunSpec, eps: &[EpisodeRecord]) -> Option<Recommendation> {
    let re = reevaluations(spec, eps);
    if let Some(last) = re.iter().map(|(_, r)| r.checkpoint).max() {
        let (m, r) = re
            .iter()
            .filter(|(_, r)| r.checkpoint == last)
            .max_by(|a, b| a.1.score.total_cmp(&b.1.score))?;
        return Some(Recommendation {
            method: m.clone(),
            seed: r.seed,
            x: r.x.clone(),
            reevaluated: true,
            iter: last,
            how: r.how.clone(),
            score: r.score,
            std: r.std,
            episodes: r.n,
        });
    }
    let obs = observations(spec, eps);
    let b = best_observation(&obs)?;
    Some(Recommendation {
        method: b.method.clone(),
        seed: b.seed,
        x: b.x.clone(),
        reevaluated: false,
        iter: b.iter,
        how: "best-observed".into(),
        score: b.score,
        std: b.std,
        episodes: b.returns.len(),
    })
}

/// The observation with the highest score (y for the mean), the first of equals in
/// (method, seed, iteration, point) order.
fn best_observation(obs: &[Observation]) -> Option<&Observation> {
    obs.iter().fold(None, |b: Option<&Observation>, o| match b {
        Some(b) if o.score <= b.score => Some(b),
        _ if o.score.is_nan() => b,
        _ => Some(o),
    })
}

/// Builds the summary.
pub fn summary(spec: &RunSpec, eps: &[EpisodeRecord]) -> Summary {
    let obs = observations(spec, eps);
    let re = reevaluations(spec, eps);
    let mut methods = Vec::new();
    let best = best_observation(&obs).map(|b| BestOverall {
        method: b.method.clone(),
        seed: b.seed,
        x: b.x.clone(),
        y: b.y,
        std: b.std,
        score: (!spec.risk.objective.is_mean()).then_some(b.score),
    });
    // Each (method, seed)'s observations, found once: a scan per seed made
    // a summary quadratic in the run's size (the dashboard asks for one as
    // a long run grows).
    let mut by_run: HashMap<(&str, usize), Vec<&Observation>> = HashMap::new();
    for o in &obs {
        by_run
            .entry((o.method.as_str(), o.seed))
            .or_default()
            .push(o);
    }
    let none: Vec<&Observation> = Vec::new();
    for m in &spec.methods {
        let mut seeds = Vec::new();
        let mut curves = Vec::new();
        for s in spec.first_seed..spec.first_seed + spec.seeds {
            let mine = by_run.get(&(m.as_str(), s)).unwrap_or(&none);
            let curve = best_so_far_of(spec, mine);
            if let Some(b) = mine.iter().max_by(|a, b| a.score.total_cmp(&b.score)) {
                seeds.push(SeedBest {
                    seed: s,
                    best_y: b.score,
                    best_x: b.x.clone(),
                    iter: b.iter,
                    iterations: curve.len(),
                });
            }
            curves.push(curve);
        }
        let finals: Vec<f64> = seeds.iter().map(|s| s.best_y).collect();
        let (mean_best_y, std_best_y) = mean_std(&finals);
        let len = curves.iter().map(|c| c.len()).min().unwrap_or(0);
        let (mut curve_mean, mut curve_std) = (Vec::new(), Vec::new());
        let (mut curve_min, mut curve_max) = (Vec::new(), Vec::new());
        for i in 0..len {
            let col: Vec<f64> = curves.iter().map(|c| c[i]).collect();
            let (mu, sd) = mean_std(&col);
            curve_mean.push(mu);
            curve_std.push(sd);
            curve_min.push(col.iter().copied().fold(f64::INFINITY, f64::min));
            curve_max.push(col.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        }
        let mut sources = BTreeMap::new();
        for o in obs.iter().filter(|o| o.method == *m) {
            *sources.entry(o.source.clone()).or_insert(0) += 1;
        }
        let fit_failures = sources.get("fallback").copied().unwrap_or(0);
        let mut reevaluated = Vec::new();
        for &c in &spec.checkpoints {
            let mine: Vec<&Reevaluation> = re
                .iter()
                .filter(|(rm, r)| rm == m && r.checkpoint == c)
                .map(|(_, r)| r)
                .collect();
            if mine.is_empty() {
                continue;
            }
            let per_seed: Vec<f64> = mine.iter().map(|r| r.score).collect();
            let (mean, sd) = mean_std(&per_seed);
            let bests: Vec<f64> = mine
                .iter()
                .filter_map(|r| {
                    let k = r.seed.checked_sub(spec.first_seed)?;
                    curves.get(k).and_then(|cv| cv.get(c - 1)).copied()
                })
                .collect();
            reevaluated.push(CheckpointScore {
                checkpoint: c,
                episodes_spent: episodes_spent(spec, c),
                seeds: mine.len(),
                mean,
                se: sd / (mine.len() as f64).sqrt(),
                per_seed,
                best_observed: mean_std(&bests).0,
                by_model: mine.iter().filter(|r| r.how == "posterior-mean").count(),
            });
        }
        let failures = match &spec.risk.safety {
            Some(sf) => (spec.first_seed..spec.first_seed + spec.seeds)
                .map(|s| {
                    by_run
                        .get(&(m.as_str(), s))
                        .unwrap_or(&none)
                        .iter()
                        .map(|o| sf.failures(&o.returns))
                        .sum()
                })
                .collect(),
            None => Vec::new(),
        };
        methods.push(MethodSummary {
            failures,
            method: m.clone(),
            seeds,
            mean_best_y,
            std_best_y,
            curve_mean,
            curve_std,
            curve_min,
            curve_max,
            sources,
            fit_failures,
            reevaluated,
        });
    }
    Summary {
        experiment: spec.name.clone(),
        task: spec.task.clone(),
        task_score: spec.task_score,
        model: spec.model.clone(),
        recommended: recommendation(spec, eps),
        objective: (!spec.risk.objective.is_mean()).then(|| spec.risk.objective.label()),
        safety: spec.risk.safety,
        risk_handling: spec.risk_handling.clone(),
        kind: spec.kind,
        dims: spec.dims.iter().map(|d| d.name.clone()).collect(),
        iterations: spec.iterations,
        episodes_per_point: spec.episodes,
        steps_per_episode: spec.steps,
        batch: spec.batch,
        episodes: eps.len(),
        complete: eps.len() == crate::journal::total_episodes(spec),
        replayed: eps.iter().filter(|e| e.replay_of.is_some()).count(),
        reevaluate: spec.reevaluate,
        methods,
        best,
        heteroscedasticity: if spec.kind == RunKind::Grid {
            let cells: Vec<&[f64]> = obs.iter().map(|o| o.returns.as_slice()).collect();
            crate::stats::heteroscedasticity(&cells)
        } else {
            None
        },
    }
}

/// Formats a float so that it reads back bit-exactly (Rust's shortest
/// round-trip representation).
fn f(x: f64) -> String {
    format!("{x:?}")
}

/// `observations.csv`: method, seed, iter, point, the x columns, y, std,
/// n, source.
pub fn observations_csv(spec: &RunSpec, obs: &[Observation]) -> String {
    let mut s = String::from("method,seed,iter,point");
    for d in &spec.dims {
        let _ = write!(s, ",{}", d.name);
    }
    s.push_str(",y,std,n,source\n");
    for o in obs {
        let _ = write!(s, "{},{},{},{}", o.method, o.seed, o.iter, o.point);
        for x in &o.x {
            let _ = write!(s, ",{}", f(*x));
        }
        let _ = writeln!(
            s,
            ",{},{},{},{}",
            f(o.y),
            f(o.std),
            o.returns.len(),
            o.source
        );
    }
    s
}

/// `reevaluations.csv`: method, seed, checkpoint, episodes spent, the x
/// columns, how it was chosen, n, the re-evaluated mean.
pub fn reevaluations_csv(spec: &RunSpec, eps: &[EpisodeRecord]) -> String {
    let mut s = String::from("method,seed,checkpoint,episodes_spent");
    for d in &spec.dims {
        let _ = write!(s, ",{}", d.name);
    }
    s.push_str(",how,n,mean\n");
    for (m, r) in reevaluations(spec, eps) {
        let _ = write!(
            s,
            "{m},{},{},{}",
            r.seed,
            r.checkpoint,
            episodes_spent(spec, r.checkpoint)
        );
        for x in &r.x {
            let _ = write!(s, ",{}", f(*x));
        }
        let _ = writeln!(s, ",{},{},{}", r.how, r.n, f(r.mean));
    }
    s
}

/// Grid data, one row per episode (the layout `hetbo fit --x … --y return`
/// reads): the x columns, the repetition, the episode seed and the return.
pub fn episodes_csv(spec: &RunSpec, eps: &[EpisodeRecord]) -> String {
    let mut s = String::new();
    for d in &spec.dims {
        let _ = write!(s, "{},", d.name);
    }
    s.push_str("rep,episode_seed,return\n");
    let mut sorted: Vec<&EpisodeRecord> = eps.iter().collect();
    sorted.sort_by_key(|e| (e.point, e.rep));
    for e in sorted {
        for x in &e.x {
            let _ = write!(s, "{},", f(*x));
        }
        let _ = writeln!(s, "{},{},{}", e.rep, e.episode_seed, f(e.ret));
    }
    s
}

/// Grid points with their spread: x columns, n, mean, std, min, max.
pub fn grid_points_csv(spec: &RunSpec, obs: &[Observation]) -> String {
    let mut s = String::new();
    for d in &spec.dims {
        let _ = write!(s, "{},", d.name);
    }
    s.push_str("n,mean,std,min,max\n");
    for o in obs {
        for x in &o.x {
            let _ = write!(s, "{},", f(*x));
        }
        let min = o.returns.iter().copied().fold(f64::INFINITY, f64::min);
        let max = o.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(
            s,
            "{},{},{},{},{}",
            o.returns.len(),
            f(o.y),
            f(o.std),
            f(min),
            f(max)
        );
    }
    s
}

/// Writes observations.csv, summary.json (and the grid CSVs for a grid
/// run) into `dir`, each atomically.
pub fn write_all(dir: &Path, spec: &RunSpec, eps: &[EpisodeRecord]) -> Result<Summary> {
    let obs = observations(spec, eps);
    write_atomic(
        &dir.join("observations.csv"),
        observations_csv(spec, &obs).as_bytes(),
    )?;
    if spec.reevaluate > 0 {
        write_atomic(
            &dir.join("reevaluations.csv"),
            reevaluations_csv(spec, eps).as_bytes(),
        )?;
    }
    let sum = summary(spec, eps);
    let json = serde_json::to_string_pretty(&sum).map_err(ReportError::Summary)?;
    write_atomic(&dir.join("summary.json"), (json + "\n").as_bytes())?;
    if spec.kind == RunKind::Grid {
        write_atomic(
            &dir.join("grid_episodes.csv"),
            episodes_csv(spec, eps).as_bytes(),
        )?;
        write_atomic(
            &dir.join("grid_points.csv"),
            grid_points_csv(spec, &obs).as_bytes(),
        )?;
    }
    Ok(sum)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::journal::DimSpec;

    /// A small run's header, for the tests of this crate.
    pub(crate) fn spec() -> RunSpec {
        RunSpec {
            experiment: "e.lua".into(),
            experiment_hash: "0".into(),
            name: "e".into(),
            task: String::new(),
            task_score: false,
            model: String::new(),
            methods: vec!["a".into(), "b".into()],
            seeds: 2,
            first_seed: 0,
            iterations: 2,
            episodes: 2,
            steps: 1,
            batch: 1,
            seed: 0,
            dims: vec![DimSpec::linear("lambda", 0.0, 1.0)],
            start: None,
            plant: "p".into(),
            kind: RunKind::Run,
            noise_degree: 4,
            grid_points: None,
            reevaluate: 0,
            checkpoints: Vec::new(),
            risk: Default::default(),
            risk_handling: Default::default(),
            tuners: Default::default(),
        }
    }

    fn ep(method: &str, seed: usize, iter: usize, rep: usize, x: f64, ret: f64) -> EpisodeRecord {
        EpisodeRecord {
            method: method.into(),
            seed,
            iter,
            point: 0,
            rep,
            x: vec![x],
            episode_seed: 0,
            ret,
            steps: 1,
            wall_s: 0.0,
            plant: String::new(),
            worker: 0,
            source: "design".into(),
            reeval: None,
            replay_of: None,
        }
    }

    #[test]
    fn summary_by_hand() {
        let s = spec();
        // method a: seed 0 y = [1, 3] → best-so-far [1, 3]; seed 1 y = [2, 0] → [2, 2].
        let eps = vec![
            ep("a", 0, 0, 0, 0.1, 0.0),
            ep("a", 0, 0, 1, 0.1, 2.0),
            ep("a", 0, 1, 0, 0.2, 3.0),
            ep("a", 0, 1, 1, 0.2, 3.0),
            ep("a", 1, 0, 1, 0.3, 1.0),
            ep("a", 1, 0, 0, 0.3, 3.0),
            ep("a", 1, 1, 0, 0.4, 0.0),
            ep("a", 1, 1, 1, 0.4, 0.0),
        ];
        let sum = summary(&s, &eps);
        let a = &sum.methods[0];
        assert_eq!(a.curve_mean, vec![1.5, 2.5]);
        let sd = (0.5f64).sqrt();
        assert!((a.curve_std[0] - sd).abs() < 1e-15 && (a.curve_std[1] - sd).abs() < 1e-15);
        assert_eq!(a.mean_best_y, 2.5);
        assert_eq!(a.seeds[0].best_x, vec![0.2]);
        let best = sum.best.unwrap();
        assert_eq!((best.method.as_str(), best.seed, best.y), ("a", 0, 3.0));
        assert!(!sum.complete);
        let obs = observations(&s, &eps);
        // Returns kept in repetition order even when journalled out of order.
        assert_eq!(obs[2].returns, vec![3.0, 1.0]);
        assert_eq!(obs[0].std, 2f64.sqrt());
        let csv = observations_csv(&s, &obs);
        assert_eq!(
            csv.lines().next().unwrap(),
            "method,seed,iter,point,lambda,y,std,n,source"
        );
        assert_eq!(
            csv.lines().nth(1).unwrap(),
            "a,0,0,0,0.1,1.0,1.4142135623730951,2,design"
        );
        assert_eq!(a.sources.get("design"), Some(&4));
        assert_eq!(a.fit_failures, 0);
    }

    #[test]
    fn reevaluations_by_hand() {
        let mut s = spec();
        s.reevaluate = 2;
        s.checkpoints = vec![1, 2];
        let re = |seed: usize, c: usize, rep: usize, ret: f64, how: &str| {
            let mut e = ep("a", seed, c, rep, 0.5, ret);
            e.reeval = Some(c);
            e.source = how.into();
            e
        };
        let mut eps = vec![
            ep("a", 0, 0, 0, 0.1, 0.0),
            ep("a", 0, 0, 1, 0.1, 2.0),
            ep("a", 0, 1, 0, 0.2, 3.0),
            ep("a", 0, 1, 1, 0.2, 3.0),
            ep("a", 1, 0, 1, 0.3, 1.0),
            ep("a", 1, 0, 0, 0.3, 3.0),
            ep("a", 1, 1, 0, 0.4, 0.0),
            ep("a", 1, 1, 1, 0.4, 0.0),
            // After iteration 1: seed 0 re-evaluates at 4, seed 1 at 8.
            re(0, 1, 0, 3.0, "posterior-mean"),
            re(0, 1, 1, 5.0, "posterior-mean"),
            re(1, 1, 1, 9.0, "best-observed"),
            re(1, 1, 0, 7.0, "best-observed"),
            // After iteration 2: only one of seed 0's two episodes is in.
            re(0, 2, 0, 1.0, "posterior-mean"),
        ];
        let sum = summary(&s, &eps);
        let a = &sum.methods[0];
        // Re-evaluation episodes are not observations.
        assert_eq!(observations(&s, &eps).len(), 4);
        assert_eq!(a.reevaluated.len(), 1, "checkpoint 2 is incomplete");
        let c = &a.reevaluated[0];
        assert_eq!((c.checkpoint, c.seeds, c.episodes_spent), (1, 2, 2));
        assert_eq!(c.per_seed, vec![4.0, 8.0]);
        assert_eq!(c.mean, 6.0);
        // s.e. = sample std over seeds (√8) / √2 = 2.
        assert!((c.se - 2.0).abs() < 1e-12);
        // Best observed after iteration 1: seed 0 has y = 1, seed 1 y = 2.
        assert_eq!(c.best_observed, 1.5);
        assert_eq!(c.by_model, 1);
        eps.push(re(0, 2, 1, 3.0, "posterior-mean"));
        let sum = summary(&s, &eps);
        let c2 = &sum.methods[0].reevaluated;
        assert_eq!(c2.len(), 2);
        assert_eq!((c2[1].checkpoint, c2[1].seeds, c2[1].mean), (2, 1, 2.0));
        let csv = reevaluations_csv(&s, &eps);
        assert_eq!(
            csv.lines().next().unwrap(),
            "method,seed,checkpoint,episodes_spent,lambda,how,n,mean"
        );
        assert_eq!(
            csv.lines().nth(2).unwrap(),
            "a,0,2,4,0.5,posterior-mean,2,2.0"
        );
    }

    #[test]
    fn the_recommendation_is_the_best_reevaluated_point_not_the_luckiest() {
        let mut s = spec();
        s.reevaluate = 2;
        s.checkpoints = vec![2];
        let re = |seed: usize, rep: usize, x: f64, ret: f64| {
            let mut e = ep("a", seed, 2, rep, x, ret);
            e.reeval = Some(2);
            e.source = "posterior-mean".into();
            e
        };
        // Seed 0 observed y = 10 at x = 0.9 (lucky); seed 1's best is 3 at 0.4.
        let eps = vec![
            ep("a", 0, 0, 0, 0.1, 0.0),
            ep("a", 0, 0, 1, 0.1, 0.0),
            ep("a", 0, 1, 0, 0.9, 20.0),
            ep("a", 0, 1, 1, 0.9, 0.0),
            ep("a", 1, 0, 0, 0.3, 1.0),
            ep("a", 1, 0, 1, 0.3, 1.0),
            ep("a", 1, 1, 0, 0.4, 3.0),
            ep("a", 1, 1, 1, 0.4, 3.0),
            // Re-evaluated: 0.9 scores −5 ± 1, 0.4 scores 2 ± 2.
            re(0, 0, 0.9, -4.0),
            re(0, 1, 0.9, -6.0),
            re(1, 0, 0.4, 0.0),
            re(1, 1, 0.4, 4.0),
        ];
        let sum = summary(&s, &eps);
        let best = sum.best.as_ref().unwrap();
        assert_eq!((best.x.clone(), best.y), (vec![0.9], 10.0));
        let r = sum.recommended.as_ref().unwrap();
        assert!(r.reevaluated);
        assert_eq!(
            (r.seed, r.x.clone(), r.score, r.episodes),
            (1, vec![0.4], 2.0, 2)
        );
        assert!((r.std - 8f64.sqrt()).abs() < 1e-12);
        assert_eq!(recommendation(&s, &eps).as_ref(), Some(r));
        // Without re-evaluations, the best observed point, said as such.
        let plain: Vec<EpisodeRecord> = eps.into_iter().filter(|e| e.reeval.is_none()).collect();
        let r = recommendation(&s, &plain).unwrap();
        assert!(!r.reevaluated);
        assert_eq!(
            (r.x, r.score, r.how.as_str()),
            (vec![0.9], 10.0, "best-observed")
        );
        // The seeds' range per iteration: seed 0 [0, 10], seed 1 [1, 3].
        let a = &summary(&s, &plain).methods[0];
        assert_eq!(a.curve_min, vec![0.0, 3.0]);
        assert_eq!(a.curve_max, vec![1.0, 10.0]);
    }

    #[test]
    fn incomplete_iteration_is_not_in_curve() {
        let s = spec();
        let eps = vec![
            ep("a", 0, 0, 0, 0.1, 1.0),
            ep("a", 0, 0, 1, 0.1, 1.0),
            ep("a", 0, 1, 0, 0.2, 9.0),
        ];
        let obs = observations(&s, &eps);
        assert_eq!(best_so_far(&s, &obs, "a", 0), vec![1.0]);
    }
}
