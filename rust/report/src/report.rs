//! The figures of a run, all derived from the journal:
//!
//! * `reward_<dim>` — y against each hyper-parameter with GP mean ± 2σ
//!   (σ² = latent variance + σ_ν(x)², the spread of one evaluation),
//!   homoscedastic and heteroscedastic side by side, the best observation
//!   dashed (the paper's reward-curve figure);
//! * `noise_<dim>` — the learnt σ_ν(x) of one episode's return along each
//!   hyper-parameter, with the empirical per-point spread;
//! * `best_so_far` — best expected return so far against iteration per
//!   method, mean ± 2 std over seeds kept within the seeds' range (the
//!   paper's comparison figure);
//! * `heatmap` — for 2-D spaces, the heteroscedastic GP mean and σ_ν;
//! * `grid_spread` — a 2-D grid run's measured mean and per-cell std (Q1);
//! * `noise_vs_measured` — each GP's σ_ν against the std measured at every
//!   point with replicates.
//!
//! The GPs are fitted in the unit cube of the search space (log
//! dimensions on a log scale), SE kernel, ML-II, with polynomial noise
//! features for the heteroscedastic one, on y = mean return with n_r
//! replicates per point.

use crate::error::Result;
use crate::journal::{EpisodeRecord, RunKind, RunSpec};
use crate::plots::{self, Band, Heat, Panel};
use crate::results::{observations, Observation};
use hetbo_gp::{
    Data, Features, FitMethod, Gp, GpConfig, InputBox, KernelKind, NoiseSpec, PolyFeatures,
};
use std::path::{Path, PathBuf};

/// Unit-cube coordinate of x (log dimensions on a log scale), as the
/// figures' GPs are fitted.
pub fn to_unit(spec: &RunSpec, x: &[f64]) -> Vec<f64> {
    spec.dims
        .iter()
        .zip(x)
        .map(|(d, &v)| {
            if d.is_log() && d.lo > 0.0 && v > 0.0 {
                (v.ln() - d.lo.ln()) / (d.hi.ln() - d.lo.ln())
            } else {
                (v - d.lo) / (d.hi - d.lo)
            }
        })
        .collect()
}

fn from_unit(spec: &RunSpec, u: &[f64]) -> Vec<f64> {
    spec.dims
        .iter()
        .zip(u)
        .map(|(d, &v)| {
            if d.is_log() && d.lo > 0.0 {
                (d.lo.ln() + v * (d.hi.ln() - d.lo.ln())).exp()
            } else {
                d.lo + v * (d.hi - d.lo)
            }
        })
        .collect()
}

/// Displayed coordinate of dimension `d` (log10 for log dimensions).
fn disp(spec: &RunSpec, d: usize, v: f64) -> f64 {
    if spec.dims[d].is_log() && v > 0.0 {
        v.log10()
    } else {
        v
    }
}

fn label(spec: &RunSpec, d: usize) -> String {
    let n = match spec.dims[d].name.as_str() {
        "lambda" => "λ".to_string(),
        "sigma" => "σ_ε".to_string(),
        other => other.to_string(),
    };
    if spec.dims[d].is_log() {
        format!("log10 {n}")
    } else {
        n
    }
}

/// The two GPs of the figures.
pub struct Surrogates {
    /// Homoscedastic GP.
    pub homo: Option<Gp>,
    /// Heteroscedastic GP.
    pub hetero: Option<Gp>,
    /// Why a fit failed, if one did.
    pub notes: Vec<String>,
}

/// Fits homo and hetero GPs to the observations (unit coordinates).
pub fn fit_surrogates(spec: &RunSpec, obs: &[Observation], degree: usize) -> Surrogates {
    let mut notes = Vec::new();
    // Merge points told more than once (the start point of every seed).
    let mut pts: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    for o in obs {
        let u = to_unit(spec, &o.x);
        match pts
            .iter_mut()
            .find(|(p, _)| p.iter().zip(&u).all(|(a, b)| (a - b).abs() < 1e-12))
        {
            Some((_, r)) => r.extend(&o.returns),
            None => pts.push((u, o.returns.clone())),
        }
    }
    if pts.len() < 4 {
        notes.push(format!("{} distinct points: too few for a GP", pts.len()));
        return Surrogates {
            homo: None,
            hetero: None,
            notes,
        };
    }
    let x: Vec<Vec<f64>> = pts.iter().map(|p| p.0.clone()).collect();
    let reps: Vec<Vec<f64>> = pts.iter().map(|p| p.1.clone()).collect();
    // Each point's returns as replicates: σ_ν is one episode's standard
    // deviation, learnt from the spread between them as the tuner does.
    let data = match Data::from_replicates(x, &reps) {
        Ok(d) => d,
        Err(e) => {
            notes.push(format!("GP data: {e}"));
            return Surrogates {
                homo: None,
                hetero: None,
                notes,
            };
        }
    };
    let dim = spec.dims.len();
    // The tuner's default fit: MAP with one lengthscale prior for both
    // models and shrinkage on β, so the noise model's degree is the run's
    // whatever the number of points.
    let map = FitMethod::Map(hetbo_opt::default_map_priors(dim));
    let mut cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Homoscedastic);
    cfg.max_fit_points = 300;
    cfg.method = map.clone();
    let homo = Gp::fit(&data, &cfg)
        .map_err(|e| notes.push(format!("homoscedastic GP: {e}")))
        .ok();
    let deg = degree.max(1);
    let hetero = InputBox::new(vec![0.0; dim], vec![1.0; dim])
        .and_then(|b| PolyFeatures::additive(deg, b))
        .and_then(|p| {
            let mut c = GpConfig::new(
                KernelKind::SeIso,
                NoiseSpec::Parametric(Features::Polynomial(p)),
            );
            c.max_fit_points = 300;
            c.method = map;
            Gp::fit(&data, &c)
        })
        .map_err(|e| notes.push(format!("heteroscedastic GP (poly degree {deg}): {e}")))
        .ok();
    Surrogates {
        homo,
        hetero,
        notes,
    }
}

/// A y range for the best-so-far plot: when the first fifth of the
/// iterations (the common start point, the initial design) stretches the
/// axis to more than four times the range of the rest, zoom on the rest.
fn best_so_far_zoom(bands: &[Band]) -> Option<(f64, f64)> {
    let n = bands.iter().map(|b| b.lo.len()).max()?;
    if n < 2 {
        return None;
    }
    let k = (n / 5).clamp(1, n - 1);
    let span = |from: usize| {
        let lo = bands
            .iter()
            .flat_map(|b| b.lo.iter().skip(from).copied())
            .fold(f64::INFINITY, f64::min);
        let hi = bands
            .iter()
            .flat_map(|b| b.hi.iter().skip(from).copied())
            .fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let ((a, b), (c, d)) = (span(0), span(k));
    let ok = [a, b, c, d].iter().all(|v| v.is_finite()) && d > c;
    (ok && d - c < 0.25 * (b - a)).then_some((c, d))
}

/// One edge of a method's best-so-far band: mean + k·std over seeds per
/// iteration, kept within the seeds' own range (a ±2 std band of a few
/// skewed seeds reaches returns no seed had, above a return's maximum
/// even). Summaries without the range keep the plain band.
fn clipped(m: &crate::results::MethodSummary, k: f64) -> Vec<f64> {
    m.curve_mean
        .iter()
        .zip(&m.curve_std)
        .enumerate()
        .map(|(i, (a, s))| {
            let v = a + k * s;
            match (m.curve_min.get(i), m.curve_max.get(i)) {
                (Some(&lo), Some(&hi)) if lo <= hi => v.clamp(lo, hi),
                _ => v,
            }
        })
        .collect()
}

/// The comparison figure's panels (the paper's comparison): each method's
/// best expected return so far against iteration, mean ± 2 std over seeds,
/// and, when the run re-evaluated its recommendations, their re-evaluated
/// return against episodes spent, mean ± 1.96 s.e. over seeds. `name`,
/// `seeds` and `reevaluate` (episodes per re-evaluation) go in the titles.
pub fn comparison_panels(
    name: &str,
    seeds: usize,
    reevaluate: usize,
    methods: &[crate::results::MethodSummary],
) -> Vec<Panel> {
    let bands: Vec<Band> = methods
        .iter()
        .filter(|m| !m.curve_mean.is_empty())
        .map(|m| Band {
            label: m.method.clone(),
            x: (1..=m.curve_mean.len()).map(|i| i as f64).collect(),
            mean: m.curve_mean.clone(),
            lo: clipped(m, -2.0),
            hi: clipped(m, 2.0),
        })
        .collect();
    let mut p = Panel {
        title: format!("{name}: best y so far ({seeds} trials, ±2 std in their range)"),
        integer_x: true,
        xlabel: "iteration".into(),
        ylabel: "best y".into(),
        bands,
        points: vec![],
        hline: None,
        y_range: None,
    };
    p.y_range = best_so_far_zoom(&p.bands);
    if p.y_range.is_some() {
        p.ylabel = "best y (first iterations clipped)".into();
    }
    let mut panels = vec![p];
    // The score noise cannot inflate: each seed's recommendation run on
    // fresh episodes, mean ± 1.96 s.e. over seeds.
    let re: Vec<Band> = methods
        .iter()
        .filter(|m| !m.reevaluated.is_empty())
        .map(|m| Band {
            label: m.method.clone(),
            x: m.reevaluated
                .iter()
                .map(|c| c.episodes_spent as f64)
                .collect(),
            mean: m.reevaluated.iter().map(|c| c.mean).collect(),
            lo: m.reevaluated.iter().map(|c| c.mean - 1.96 * c.se).collect(),
            hi: m.reevaluated.iter().map(|c| c.mean + 1.96 * c.se).collect(),
        })
        .collect();
    if !re.is_empty() {
        panels.push(Panel {
            title: format!("re-evaluated recommendation ({reevaluate} fresh episodes, ±1.96 s.e.)"),
            xlabel: "episodes spent".into(),
            ylabel: "mean return".into(),
            bands: re,
            points: vec![],
            hline: None,
            y_range: None,
            integer_x: false,
        });
    }
    panels
}

/// The run's risk setting drawn over a GP slice: the objective of one
/// episode's return where it is not the mean (f + c·σ_ν with c = Φ⁻¹(q) or
/// −k, taken as normal on the return's own scale; only a GP with a noise
/// model can draw it) and the safety bound, as lines.
fn risk_lines(spec: &RunSpec, xs: &[f64], mean: &[f64], nz: &[f64], hetero: bool) -> Vec<Band> {
    let mut out = Vec::new();
    let obj = spec.risk.objective;
    if !obj.is_mean() && hetero {
        let c = obj.noise_coefficient();
        let line: Vec<f64> = mean.iter().zip(nz).map(|(m, s)| m + c * s).collect();
        out.push(Band {
            label: format!("{} of one episode (normal)", obj.label()),
            x: xs.to_vec(),
            lo: line.clone(),
            hi: line.clone(),
            mean: line,
        });
    }
    if let Some(sf) = spec.risk.safety {
        let r = vec![sf.min_return; xs.len()];
        out.push(Band {
            label: format!("failure bound {}", sf.min_return),
            x: xs.to_vec(),
            lo: r.clone(),
            hi: r.clone(),
            mean: r,
        });
    }
    out
}

/// Draws every figure into `dir`; returns the files written and notes on
/// what could not be drawn.
pub fn render(
    dir: &Path,
    spec: &RunSpec,
    eps: &[EpisodeRecord],
    noise_degree: usize,
) -> Result<(Vec<PathBuf>, Vec<String>)> {
    let obs = observations(spec, eps);
    let mut files = Vec::new();
    let sum = crate::results::summary(spec, eps);
    // Best so far.
    if spec.kind == RunKind::Run {
        let mut panels = comparison_panels(&spec.name, spec.seeds, spec.reevaluate, &sum.methods);
        // Every y of the summary is the objective's statistic.
        if !spec.risk.objective.is_mean() {
            let of = format!(" ({} of one episode's return)", spec.risk.objective.label());
            for p in &mut panels {
                if p.ylabel == "mean return" {
                    p.ylabel = format!("re-evaluated {}", spec.risk.objective.label());
                } else {
                    p.ylabel.push_str(&of);
                }
            }
        }
        files.extend(plots::panels(&dir.join("best_so_far"), &panels)?);
    }
    let s = fit_surrogates(spec, &obs, noise_degree);
    let mut notes = s.notes.clone();
    let best_obs = obs.iter().max_by(|a, b| a.y.total_cmp(&b.y));
    let Some(best) = best_obs else {
        return Ok((files, notes));
    };
    let ubest = to_unit(spec, &best.x);
    let n = 101;
    for d in 0..spec.dims.len() {
        let grid: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                let mut u = ubest.clone();
                u[d] = i as f64 / (n - 1) as f64;
                u
            })
            .collect();
        let xs: Vec<f64> = grid
            .iter()
            .map(|u| disp(spec, d, from_unit(spec, u)[d]))
            .collect();
        let pts: Vec<(f64, f64)> = obs.iter().map(|o| (disp(spec, d, o.x[d]), o.y)).collect();
        let other = if spec.dims.len() > 1 {
            " (others at the best point)"
        } else {
            ""
        };
        let mut panels = Vec::new();
        let mut noise_bands = Vec::new();
        for (name, gp) in [("homoscedastic", &s.homo), ("heteroscedastic", &s.hetero)] {
            let Some(gp) = gp else { continue };
            let preds: Vec<_> = grid.iter().filter_map(|u| gp.predict(u).ok()).collect();
            if preds.len() != grid.len() {
                notes.push(format!(
                    "{name} GP prediction failed along {}",
                    spec.dims[d].name
                ));
                continue;
            }
            let mean: Vec<f64> = preds.iter().map(|p| p.mean).collect();
            let sd: Vec<f64> = preds
                .iter()
                .map(|p| (p.latent_var + p.noise_var).max(0.0).sqrt())
                .collect();
            let nz: Vec<f64> = preds.iter().map(|p| p.noise_var.max(0.0).sqrt()).collect();
            let mut bands = vec![Band {
                label: "mean ± 2σ".into(),
                x: xs.clone(),
                lo: mean.iter().zip(&sd).map(|(m, s)| m - 2.0 * s).collect(),
                hi: mean.iter().zip(&sd).map(|(m, s)| m + 2.0 * s).collect(),
                mean: mean.clone(),
            }];
            bands.extend(risk_lines(spec, &xs, &mean, &nz, name == "heteroscedastic"));
            panels.push(Panel {
                title: format!("{name} GP{other}"),
                xlabel: label(spec, d),
                ylabel: "expected return".into(),
                bands,
                points: pts.clone(),
                hline: Some(best.y),
                // The data's range: a band that widens far from the data
                // (extrapolated σ_ν) must not squash the fit where it is.
                y_range: data_range(&pts),
                integer_x: false,
            });
            noise_bands.push(Band {
                label: format!("σ_ν ({name})"),
                x: xs.clone(),
                lo: nz.clone(),
                hi: nz.clone(),
                mean: nz,
            });
        }
        let stem = spec.dims[d].name.clone();
        if !panels.is_empty() {
            files.extend(plots::panels(&dir.join(format!("reward_{stem}")), &panels)?);
        }
        if !noise_bands.is_empty() {
            // Empirical spread of one episode's return per evaluated point.
            let spread: Vec<(f64, f64)> = obs
                .iter()
                .filter(|o| o.returns.len() > 1)
                .map(|o| (disp(spec, d, o.x[d]), o.std))
                .collect();
            let p = Panel {
                title: format!("learnt noise σ_ν of one episode{other}"),
                xlabel: label(spec, d),
                ylabel: "σ_ν (return)".into(),
                bands: noise_bands,
                points: spread,
                hline: None,
                y_range: None,
                integer_x: false,
            };
            files.extend(plots::panels(&dir.join(format!("noise_{stem}")), &[p])?);
        }
    }
    if spec.dims.len() == 2 {
        if let Some(gp) = &s.hetero {
            let m = 41;
            let us: Vec<f64> = (0..m).map(|i| i as f64 / (m - 1) as f64).collect();
            let xs: Vec<f64> = us
                .iter()
                .map(|&u| disp(spec, 0, from_unit(spec, &[u, 0.0])[0]))
                .collect();
            let ys: Vec<f64> = us
                .iter()
                .map(|&u| disp(spec, 1, from_unit(spec, &[0.0, u])[1]))
                .collect();
            let (mut mean, mut noise) = (Vec::new(), Vec::new());
            for &a in &us {
                for &b in &us {
                    match gp.predict(&[a, b]) {
                        Ok(p) => {
                            mean.push(p.mean);
                            noise.push(p.noise_var.max(0.0).sqrt());
                        }
                        Err(_) => {
                            mean.push(f64::NAN);
                            noise.push(f64::NAN);
                        }
                    }
                }
            }
            let pts: Vec<(f64, f64)> = obs
                .iter()
                .map(|o| (disp(spec, 0, o.x[0]), disp(spec, 1, o.x[1])))
                .collect();
            let h = |title: &str, values: Vec<f64>, log_scale: bool| Heat {
                title: title.into(),
                xlabel: label(spec, 0),
                ylabel: label(spec, 1),
                xs: xs.clone(),
                ys: ys.clone(),
                values,
                points: pts.clone(),
                log_scale,
            };
            files.extend(plots::heatmaps(
                &dir.join("heatmap"),
                &[
                    h("heteroscedastic GP mean", mean, false),
                    h("learnt σ_ν (log colour scale)", noise, true),
                ],
            )?);
        }
    }
    if spec.kind == RunKind::Grid && spec.dims.len() == 2 {
        files.extend(grid_spread(dir, spec, &obs)?);
    }
    files.extend(noise_against_measured(dir, spec, &obs, &s)?);
    Ok((files, notes))
}

/// The y range of scatter points, padded by a tenth of it.
fn data_range(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let hi = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let pad = 0.1 * (hi - lo).max(1e-9 * hi.abs().max(1.0));
    (lo.is_finite() && hi.is_finite()).then_some((lo - pad, hi + pad))
}

/// `grid_spread`: a 2-D grid run's measured mean return and per-cell
/// standard deviation (Q1's heatmap).
fn grid_spread(dir: &Path, spec: &RunSpec, obs: &[Observation]) -> Result<Vec<PathBuf>> {
    let axis = |d: usize| {
        let mut v: Vec<f64> = obs.iter().map(|o| o.x[d]).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (a, b) = (axis(0), axis(1));
    let (mut mean, mut std) = (
        vec![f64::NAN; a.len() * b.len()],
        vec![f64::NAN; a.len() * b.len()],
    );
    for o in obs {
        let (Some(i), Some(j)) = (
            a.iter().position(|v| *v == o.x[0]),
            b.iter().position(|v| *v == o.x[1]),
        ) else {
            continue;
        };
        mean[i * b.len() + j] = o.y;
        if o.returns.len() > 1 {
            std[i * b.len() + j] = o.std;
        }
    }
    let n = obs.iter().map(|o| o.returns.len()).min().unwrap_or(0);
    let h = |title: String, values: Vec<f64>, log_scale: bool| Heat {
        title,
        xlabel: label(spec, 0),
        ylabel: label(spec, 1),
        xs: a.iter().map(|&v| disp(spec, 0, v)).collect(),
        ys: b.iter().map(|&v| disp(spec, 1, v)).collect(),
        values,
        points: Vec::new(),
        log_scale,
    };
    plots::heatmaps(
        &dir.join("grid_spread"),
        &[
            h(format!("mean return ({n} episodes per cell)"), mean, false),
            h(
                "std of one episode's return (log colour scale)".into(),
                std,
                true,
            ),
        ],
    )
}

/// `noise_vs_measured`: the σ_ν each GP learnt at every point with
/// replicates against the standard deviation measured there; on the
/// diagonal, the model has the noise right.
fn noise_against_measured(
    dir: &Path,
    spec: &RunSpec,
    obs: &[Observation],
    s: &Surrogates,
) -> Result<Vec<PathBuf>> {
    let reps: Vec<&Observation> = obs.iter().filter(|o| o.returns.len() > 1).collect();
    if reps.len() < 2 {
        return Ok(Vec::new());
    }
    let mut panels = Vec::new();
    for (name, gp) in [("homoscedastic", &s.homo), ("heteroscedastic", &s.hetero)] {
        let Some(gp) = gp else { continue };
        let pts: Vec<(f64, f64)> = reps
            .iter()
            // σ_ν alone: the latent variance, O(n²) per point, is not drawn.
            .filter_map(|o| gp.noise_std(&to_unit(spec, &o.x)).ok().map(|s| (o.std, s)))
            .collect();
        let hi = pts.iter().flat_map(|p| [p.0, p.1]).fold(0.0f64, f64::max);
        panels.push(Panel {
            title: format!("{name} GP: learnt σ_ν against measured std"),
            xlabel: format!(
                "measured std ({}+ episodes per point)",
                reps.iter().map(|o| o.returns.len()).min().unwrap_or(0)
            ),
            ylabel: "learnt σ_ν".into(),
            bands: vec![Band {
                label: "equal".into(),
                x: vec![0.0, hi],
                mean: vec![0.0, hi],
                lo: vec![0.0, hi],
                hi: vec![0.0, hi],
            }],
            points: pts,
            hline: None,
            y_range: Some((0.0, 1.05 * hi.max(1e-12))),
            integer_x: false,
        });
    }
    if panels.is_empty() {
        return Ok(Vec::new());
    }
    plots::panels(&dir.join("noise_vs_measured"), &panels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn band(mean: &[f64]) -> Band {
        Band {
            label: "m".into(),
            x: (1..=mean.len()).map(|i| i as f64).collect(),
            mean: mean.to_vec(),
            lo: mean.iter().map(|m| m - 1.0).collect(),
            hi: mean.iter().map(|m| m + 1.0).collect(),
        }
    }

    #[test]
    fn the_best_so_far_band_stays_within_the_seeds_range() {
        // Returns ≤ 0: nine seeds at −100, one at −10 000; mean ± 2 std
        // reaches far above 0, where no seed was.
        let col: Vec<f64> = std::iter::repeat_n(-100.0, 9).chain([-10_000.0]).collect();
        let (mean, std) = crate::results::mean_std(&col);
        assert!(mean + 2.0 * std > 0.0, "the case needs a band above 0");
        let m = crate::results::MethodSummary {
            method: "m".into(),
            seeds: vec![],
            mean_best_y: mean,
            std_best_y: std,
            curve_mean: vec![mean, mean],
            curve_std: vec![std, std],
            curve_min: vec![-10_000.0, -10_000.0],
            curve_max: vec![-100.0, -100.0],
            sources: Default::default(),
            fit_failures: 0,
            reevaluated: vec![],
            failures: vec![],
        };
        let p = &comparison_panels("t", 10, 0, &[m])[0];
        let b = &p.bands[0];
        assert!(b.hi.iter().all(|&v| v <= -100.0), "{:?}", b.hi);
        assert!(b.lo.iter().all(|&v| v >= -10_000.0), "{:?}", b.lo);
        assert!(p.integer_x, "iterations are counted");
    }

    #[test]
    fn best_so_far_zooms_only_past_a_dominating_start() {
        // A start at -40 000 then values near -2: zoom on iterations 2.. .
        let mut v = vec![-40_000.0];
        v.extend((0..9).map(|i| -3.0 + 0.1 * i as f64));
        let (lo, hi) = best_so_far_zoom(&[band(&v)]).expect("zoom");
        // n = 10: the first fifth (2 iterations) is left out of the range.
        assert!(
            (lo - (-3.9)).abs() < 1e-9 && (hi - (-1.2)).abs() < 1e-9,
            "{lo} {hi}"
        );
        // A steady climb: the whole range is kept.
        let w: Vec<f64> = (0..10).map(|i| i as f64).collect();
        assert_eq!(best_so_far_zoom(&[band(&w)]), None);
        assert_eq!(best_so_far_zoom(&[band(&[1.0])]), None);
    }

    #[test]
    fn slices_draw_the_objective_and_the_failure_bound() {
        let mut spec = crate::results::tests::spec();
        let (xs, mean, nz) = (vec![0.0, 1.0], vec![10.0, 20.0], vec![1.0, 4.0]);
        // The mean without safety: nothing over the GP's band.
        assert!(risk_lines(&spec, &xs, &mean, &nz, true).is_empty());
        spec.risk.objective = hetbo_opt::Objective::Quantile { q: 0.1 };
        spec.risk.safety = Some(hetbo_opt::Safety {
            min_return: 5.0,
            probability: 0.1,
        });
        let lines = risk_lines(&spec, &xs, &mean, &nz, true);
        assert_eq!(lines.len(), 2);
        // Φ⁻¹(0.1) = −1.2815515655446004 (SciPy's norm.ppf).
        let z = -1.2815515655446004;
        for (got, want) in lines[0].mean.iter().zip([10.0 + z, 20.0 + 4.0 * z]) {
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
        assert_eq!(lines[0].label, "quantile(0.1) of one episode (normal)");
        assert_eq!(lines[1].mean, vec![5.0, 5.0]);
        // A GP without a noise model has no quantile to draw.
        let homo = risk_lines(&spec, &xs, &mean, &nz, false);
        assert_eq!(homo.len(), 1);
        assert_eq!(homo[0].label, "failure bound 5");
    }
}
