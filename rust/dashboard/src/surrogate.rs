//! The GP mean and the learnt noise σ_ν(x) over the search space, refitted
//! from the journal's observations.
//!
//! A run's journal holds observations, not models: the tuners' GPs live in
//! the running process and are never written. So the dashboard refits, and
//! it fits what `hetbo plot` draws: hetbo-report's
//! [`report::fit_surrogates`], a homoscedastic and a heteroscedastic GP
//! (SE kernel, the tuner's default MAP priors, additive polynomial noise
//! features of the run's `noise_degree`) in the unit cube of the search
//! space, on one method's observations or on all of them. Every answer
//! says so in its `model` field.

use hetbo_gp::Gp;
use hetbo_report::report::{self, Surrogates};
use hetbo_report::results::Observation;
use hetbo_report::RunSpec;
use serde_json::{json, Value};

/// Points along each slice.
const SLICE: usize = 61;
/// Most evaluated points a surrogate is fitted on.
const MAX_POINTS: usize = 400;
/// Cells per side of a 2-D heatmap.
const HEAT: usize = 31;

/// Unit-cube coordinate of x: the runner's, so the page's GPs are the figures'.
pub use hetbo_report::report::to_unit;

/// The value of dimension `d` at unit coordinate `u`.
pub fn from_unit(spec: &RunSpec, d: usize, u: f64) -> f64 {
    let s = &spec.dims[d];
    if s.is_log() && s.lo > 0.0 {
        (s.lo.ln() + u * (s.hi.ln() - s.lo.ln())).exp()
    } else {
        s.lo + u * (s.hi - s.lo)
    }
}

fn model_text(spec: &RunSpec, method: &str, points: usize) -> String {
    format!(
        "refitted from the journal's observations ({method}, {points} evaluated points): hetbo-report's report::fit_surrogates, as `hetbo plot` draws — SE kernel, the tuner's default MAP priors, noise features of degree {}; not the tuners' own models, which runs do not write",
        spec.noise_degree
    )
}

/// Mean ± 2σ (σ² = latent variance + σ_ν²) and σ_ν along one slice.
fn slice_of(gp: &Gp, grid: &[Vec<f64>]) -> Option<Value> {
    let preds: Vec<_> = grid
        .iter()
        .map(|u| gp.predict(u).ok())
        .collect::<Option<_>>()?;
    let preds: Vec<hetbo_gp::Prediction> = preds;
    let mean: Vec<f64> = preds.iter().map(|p| p.mean).collect();
    let sd: Vec<f64> = preds
        .iter()
        .map(|p| (p.latent_var + p.noise_var).max(0.0).sqrt())
        .collect();
    Some(json!({
        "mean": mean,
        "lo": mean.iter().zip(&sd).map(|(m, s)| m - 2.0 * s).collect::<Vec<_>>(),
        "hi": mean.iter().zip(&sd).map(|(m, s)| m + 2.0 * s).collect::<Vec<_>>(),
        "noise": preds.iter().map(|p| p.noise_var.max(0.0).sqrt()).collect::<Vec<_>>(),
    }))
}

/// Fits and evaluates the surrogates of `obs` (one method's, or all).
pub fn surrogate(spec: &RunSpec, method: &str, all: &[Observation]) -> Value {
    // A long run's thousands of points, thinned evenly: the fit keeps at
    // most 300 points anyway, and a page must not wait minutes for it.
    let step = all.len().div_ceil(MAX_POINTS).max(1);
    let obs: Vec<Observation> = all.iter().step_by(step).cloned().collect();
    let obs = obs.as_slice();
    let s: Surrogates = report::fit_surrogates(spec, obs, spec.noise_degree);
    let mut notes = s.notes.clone();
    if step > 1 {
        notes.push(format!(
            "fitted on {} of the {} points (every {step}th)",
            obs.len(),
            all.len()
        ));
    }
    let mut v = json!({
        "method": method,
        "model": model_text(spec, method, all.len()),
        "notes": notes,
        "fitted": {"homoscedastic": s.homo.is_some(), "heteroscedastic": s.hetero.is_some()},
    });
    let Some(best) = obs.iter().max_by(|a, b| a.y.total_cmp(&b.y)) else {
        return v;
    };
    v["best"] = json!({"x": best.x, "y": best.y});
    let ubest = to_unit(spec, &best.x);
    let gps = [("homoscedastic", &s.homo), ("heteroscedastic", &s.hetero)];
    // One slice per dimension through the best point (for d = 1, the
    // whole model; for d > 2, what a heatmap cannot show).
    let mut slices = Vec::new();
    for d in 0..spec.dims.len() {
        let grid: Vec<Vec<f64>> = (0..SLICE)
            .map(|i| {
                let mut u = ubest.clone();
                u[d] = i as f64 / (SLICE - 1) as f64;
                u
            })
            .collect();
        let xs: Vec<f64> = (0..SLICE)
            .map(|i| from_unit(spec, d, i as f64 / (SLICE - 1) as f64))
            .collect();
        let mut sl =
            json!({"dim": d, "name": spec.dims[d].name, "log": spec.dims[d].is_log(), "x": xs});
        for (name, gp) in gps {
            if let Some(gp) = gp {
                sl[name] = slice_of(gp, &grid).unwrap_or(Value::Null);
            }
        }
        slices.push(sl);
    }
    v["slices"] = json!(slices);
    if spec.dims.len() == 2 {
        if let Some(gp) = &s.hetero {
            let us: Vec<f64> = (0..HEAT).map(|i| i as f64 / (HEAT - 1) as f64).collect();
            let (mut mean, mut noise) = (Vec::new(), Vec::new());
            // Row-major: y (second dimension) outer, x inner.
            for &b in &us {
                for &a in &us {
                    match gp.predict(&[a, b]) {
                        Ok(p) => {
                            mean.push(json!(p.mean));
                            noise.push(json!(p.noise_var.max(0.0).sqrt()));
                        }
                        Err(_) => {
                            mean.push(Value::Null);
                            noise.push(Value::Null);
                        }
                    }
                }
            }
            v["heatmap"] = json!({
                "model": "heteroscedastic",
                "x": us.iter().map(|&u| from_unit(spec, 0, u)).collect::<Vec<_>>(),
                "y": us.iter().map(|&u| from_unit(spec, 1, u)).collect::<Vec<_>>(),
                "mean": mean,
                "noise": noise,
            });
        }
    }
    // σ_ν learnt against the spread measured at each point with replicates.
    let mut nvm = json!({});
    for (name, gp) in gps {
        let Some(gp) = gp else { continue };
        let pts: Vec<[f64; 2]> = obs
            .iter()
            .filter(|o| o.returns.len() > 1)
            .filter_map(|o| gp.noise_std(&to_unit(spec, &o.x)).ok().map(|s| [o.std, s]))
            .collect();
        nvm[name] = json!(pts);
    }
    v["noise_vs_measured"] = nvm;
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use hetbo_report::{DimSpec, RunKind};

    fn spec() -> RunSpec {
        RunSpec {
            experiment: "e.lua".into(),
            experiment_hash: "0".into(),
            name: "e".into(),
            task: "pendulum".into(),
            task_score: false,
            model: "pendulum".into(),
            methods: vec!["a".into()],
            seeds: 1,
            first_seed: 0,
            iterations: 1,
            episodes: 1,
            steps: 1,
            batch: 1,
            seed: 0,
            dims: vec![
                DimSpec::log("lambda", 0.01, 100.0),
                DimSpec::linear("sigma", 1.0, 3.0),
            ],
            start: None,
            plant: "p".into(),
            kind: RunKind::Run,
            noise_degree: 2,
            grid_points: None,
            reevaluate: 0,
            checkpoints: Vec::new(),
            risk: Default::default(),
            risk_handling: Default::default(),
            tuners: Default::default(),
        }
    }

    #[test]
    fn unit_coordinates_by_hand() {
        let s = spec();
        // log10: 0.01 → 0, 1 → 0.5, 100 → 1; linear: 2 → 0.5.
        let u = to_unit(&s, &[1.0, 2.0]);
        assert!(
            (u[0] - 0.5).abs() < 1e-12 && (u[1] - 0.5).abs() < 1e-12,
            "{u:?}"
        );
        assert!((from_unit(&s, 0, 0.75) - 10.0).abs() < 1e-9);
        assert!((from_unit(&s, 1, 0.25) - 1.5).abs() < 1e-12);
    }
}
