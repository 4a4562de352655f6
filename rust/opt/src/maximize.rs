//! Acquisition maximiser: the best of a large quasi-random + random sample,
//! then bounded L-BFGS (hetbo-gp's projected L-BFGS-B) from the best few of
//! that sample and from a few further random starts, in the unit cube.

use crate::error::{OptError, Result};
use crate::qmc::Halton;
use hetbo_gp::lbfgs::{minimize, LbfgsOptions};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Settings of [`maximize`].
#[derive(Debug, Clone, PartialEq)]
pub struct MaximizerOptions {
    /// Size of the screening sample (half Halton, half uniform).
    pub raw_samples: usize,
    /// L-BFGS starts taken from the best of the screening sample.
    pub top_starts: usize,
    /// Further L-BFGS starts at uniform random points.
    pub random_starts: usize,
    /// L-BFGS iterations per start.
    pub max_iters: usize,
}

impl Default for MaximizerOptions {
    fn default() -> Self {
        Self {
            raw_samples: 1024,
            top_starts: 6,
            random_starts: 2,
            max_iters: 30,
        }
    }
}

/// Maximises an acquisition over `[0, 1]^d`.
///
/// `values(points)` returns the acquisition at many points (screening);
/// `value_grad(u, grad)` returns it at one point and writes its gradient.
/// `extra` are additional screening points (for instance the observed
/// points). Returns the best point and its value.
pub fn maximize<V, G>(
    d: usize,
    rng: &mut ChaCha8Rng,
    opts: &MaximizerOptions,
    extra: &[Vec<f64>],
    mut values: V,
    mut value_grad: G,
) -> Result<(Vec<f64>, f64)>
where
    V: FnMut(&[Vec<f64>]) -> Result<Vec<f64>>,
    G: FnMut(&[f64], &mut [f64]) -> Result<f64>,
{
    let n_q = opts.raw_samples / 2;
    let shift: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
    let mut halton = Halton::shifted(shift);
    let mut pts: Vec<Vec<f64>> = Vec::with_capacity(opts.raw_samples + extra.len());
    for _ in 0..n_q {
        pts.push(halton.next_point());
    }
    for _ in n_q..opts.raw_samples {
        pts.push((0..d).map(|_| rng.random::<f64>()).collect());
    }
    pts.extend(extra.iter().cloned());
    let vals = values(&pts)?;
    let mut order: Vec<usize> = (0..pts.len()).filter(|&i| vals[i].is_finite()).collect();
    if order.is_empty() {
        return Err(OptError::Numerical(
            "acquisition is not finite anywhere in the screening sample".into(),
        ));
    }
    order.sort_by(|&a, &b| vals[b].total_cmp(&vals[a]));
    let mut best_u = pts[order[0]].clone();
    let mut best_v = vals[order[0]];
    let mut starts: Vec<Vec<f64>> = order
        .iter()
        .take(opts.top_starts)
        .map(|&i| pts[i].clone())
        .collect();
    for _ in 0..opts.random_starts {
        starts.push((0..d).map(|_| rng.random::<f64>()).collect());
    }
    let lb = LbfgsOptions {
        max_iters: opts.max_iters,
        max_evals: opts.max_iters * 4,
        // An acquisition optimum needs no more than ~7 digits.
        gtol: 1e-6,
        ftol: 1e-7,
        ..LbfgsOptions::default()
    };
    let lo = vec![0.0; d];
    let hi = vec![1.0; d];
    let mut failure: Option<OptError> = None;
    for s in &starts {
        // Minimise −acq; an evaluation error ends this start (value +∞).
        let r = minimize(
            |u, g| match value_grad(u, g) {
                Ok(v) if v.is_finite() => {
                    g.iter_mut().for_each(|x| *x = -*x);
                    -v
                }
                Ok(_) => f64::INFINITY,
                Err(e) => {
                    failure.get_or_insert(e);
                    f64::INFINITY
                }
            },
            s,
            &lo,
            &hi,
            &lb,
        );
        if r.f.is_finite() && -r.f > best_v {
            best_v = -r.f;
            best_u = r.x;
        }
    }
    if let Some(e) = failure {
        if !best_v.is_finite() {
            return Err(e);
        }
    }
    Ok((best_u, best_v))
}
