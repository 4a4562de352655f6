//! Input warping: the kernel sees w(u) instead of u, with w a learnt,
//! strictly increasing map of each coordinate of the unit cube.
//!
//! w_q(u) = 1 − (1 − v^a_q)^b_q, v = ε + (1 − 2ε)·u, the CDF of a
//! Kumaraswamy(a_q, b_q) distribution (Snoek et al. 2014 warp with the Beta
//! CDF; the Kumaraswamy CDF has the same shapes and a closed form). a < 1
//! stretches the region near u = 0, b < 1 the one near u = 1. A stationary
//! kernel on w(u) is non-stationary on u: it can hold a narrow ridge beside
//! a bound (MPPI's good σ_ε next to σ_ε = 0) without shrinking its
//! lengthscale everywhere. a = b = 1 is the identity up to ε.
//!
//! The concentrations are learnt with the other hyperparameters (ML or MAP),
//! in log space; the gradient of the likelihood follows from ∂k/∂w and
//! ∂w/∂ln a, ∂w/∂ln b (see `fit.rs`). ε keeps w' finite at the bounds.

use crate::error::{Error, Result};

/// Shift of the unit interval that keeps w'(0) and w'(1) finite.
pub const EPS: f64 = 1e-6;

/// Inputs are expected in [0, 1]; values this far outside (rounding of a
/// caller's own scaling) are clamped, beyond it they are an error.
const SLACK: f64 = 1e-9;

/// Bounds of a and b while learning (log-space bounds of the optimiser).
pub(crate) const CONCENTRATION_BOUNDS: (f64, f64) = (0.05, 20.0);

/// Standard deviation of ln a and ln b under MAP: ln a ~ N(0, 0.75),
/// BoTorch's prior for its Kumaraswamy warp (variance 0.75), which keeps a
/// warp near the identity unless the data ask for one.
pub const PRIOR_LOG_SD: f64 = 0.866_025_403_784_438_6;

/// Kumaraswamy-CDF warp of each coordinate of the unit cube.
#[derive(Clone, Debug, PartialEq)]
pub struct InputWarp {
    /// a_q > 0 per dimension.
    pub a: Vec<f64>,
    /// b_q > 0 per dimension.
    pub b: Vec<f64>,
}

impl InputWarp {
    /// a = b = 1 in `d` dimensions (the identity up to ε).
    pub fn identity(d: usize) -> InputWarp {
        InputWarp {
            a: vec![1.0; d],
            b: vec![1.0; d],
        }
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.a.len()
    }

    /// Checks lengths and that every concentration is finite and > 0.
    pub fn validate(&self, d: usize) -> Result<()> {
        for (what, v) in [("input warp a", &self.a), ("input warp b", &self.b)] {
            if v.len() != d {
                return Err(Error::Dimension {
                    what: what.into(),
                    expected: d,
                    got: v.len(),
                });
            }
            if let Some(q) = v.iter().position(|c| !(c.is_finite() && *c > 0.0)) {
                return Err(Error::InvalidParameter {
                    name: format!("{what}[{q}]"),
                    value: v[q],
                    why: "must be finite and > 0".into(),
                });
            }
        }
        Ok(())
    }

    /// `[ln a…, ln b…]`.
    pub(crate) fn log_params(&self) -> Vec<f64> {
        self.a.iter().chain(&self.b).map(|c| c.ln()).collect()
    }

    /// From `[ln a…, ln b…]`.
    pub(crate) fn from_log_params(p: &[f64]) -> InputWarp {
        let d = p.len() / 2;
        InputWarp {
            a: p[..d].iter().map(|v| v.exp()).collect(),
            b: p[d..].iter().map(|v| v.exp()).collect(),
        }
    }

    /// w(u) into `out`; with `dx`, also w'(u) per coordinate.
    pub fn apply(&self, u: &[f64], out: &mut [f64], mut dx: Option<&mut [f64]>) {
        for q in 0..u.len() {
            let (a, b) = (self.a[q], self.b[q]);
            let v = EPS + (1.0 - 2.0 * EPS) * u[q].clamp(0.0, 1.0);
            let t = v.powf(a);
            let s = 1.0 - t;
            out[q] = 1.0 - s.powf(b);
            if let Some(g) = dx.as_deref_mut() {
                // dw/du = (1 − 2ε)·b·s^(b−1)·a·v^(a−1)
                g[q] = (1.0 - 2.0 * EPS) * b * s.powf(b - 1.0) * a * t / v;
            }
        }
    }

    /// w(u) into `out` and ∂w_q/∂ln a_q, ∂w_q/∂ln b_q into `da`, `db`.
    pub(crate) fn apply_with_param_grad(
        &self,
        u: &[f64],
        out: &mut [f64],
        da: &mut [f64],
        db: &mut [f64],
    ) {
        for q in 0..u.len() {
            let (a, b) = (self.a[q], self.b[q]);
            let v = EPS + (1.0 - 2.0 * EPS) * u[q].clamp(0.0, 1.0);
            let t = v.powf(a);
            let s = 1.0 - t;
            let sb = s.powf(b);
            out[q] = 1.0 - sb;
            // ∂w/∂ln a = b·s^(b−1)·t·a·ln v ; ∂w/∂ln b = −b·s^b·ln s
            da[q] = b * s.powf(b - 1.0) * t * a * v.ln();
            db[q] = -b * sb * s.ln();
        }
    }
}

/// Checks that `x` (row-major, `d` columns) lies in the unit cube, within
/// [`SLACK`]; names the first entry that does not.
pub(crate) fn check_unit(x: &[f64], d: usize, what: &str) -> Result<()> {
    if let Some(k) = x.iter().position(|v| !(*v >= -SLACK && *v <= 1.0 + SLACK)) {
        return Err(Error::InvalidData(format!(
            "{what} row {} column {} = {}: input warping needs inputs in [0, 1] \
             (scale them to the unit cube first)",
            k / d.max(1),
            k % d.max(1),
            x[k]
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Kumaraswamy CDF written out directly, without the ε shift.
    fn cdf(x: f64, a: f64, b: f64) -> f64 {
        1.0 - (1.0 - x.powf(a)).powf(b)
    }

    #[test]
    fn is_the_kumaraswamy_cdf_and_increasing() {
        let w = InputWarp {
            a: vec![0.3, 2.0],
            b: vec![1.7, 0.5],
        };
        let mut prev = [f64::NEG_INFINITY; 2];
        for k in 0..=100 {
            let u = k as f64 / 100.0;
            let mut out = [0.0; 2];
            w.apply(&[u, u], &mut out, None);
            for q in 0..2 {
                let want = cdf(EPS + (1.0 - 2.0 * EPS) * u, w.a[q], w.b[q]);
                assert!((out[q] - want).abs() < 1e-15, "{u} {q}");
                assert!(out[q] > prev[q], "not increasing at {u}");
                prev[q] = out[q];
            }
        }
        // The median of Kumaraswamy(a, b) is (1 − 2^(−1/b))^(1/a).
        let med = (1.0 - 2f64.powf(-1.0 / 1.7)).powf(1.0 / 0.3);
        let mut out = [0.0; 2];
        w.apply(&[(med - EPS) / (1.0 - 2.0 * EPS), 0.5], &mut out, None);
        assert!((out[0] - 0.5).abs() < 1e-12, "{}", out[0]);
    }

    #[test]
    fn identity_and_gradients_match_differences() {
        let id = InputWarp::identity(1);
        let mut o = [0.0];
        id.apply(&[0.37], &mut o, None);
        assert!((o[0] - 0.37).abs() < 1e-6);
        let w = InputWarp {
            a: vec![0.4, 3.0],
            b: vec![2.5, 0.7],
        };
        let h = 1e-6;
        for u in [[0.01, 0.99], [0.3, 0.6], [0.8, 0.05]] {
            let (mut out, mut dx) = ([0.0; 2], [0.0; 2]);
            w.apply(&u, &mut out, Some(&mut dx));
            let (mut da, mut db) = ([0.0; 2], [0.0; 2]);
            let mut o2 = [0.0; 2];
            w.apply_with_param_grad(&u, &mut o2, &mut da, &mut db);
            assert_eq!(out, o2);
            for q in 0..2 {
                let (mut up, mut um) = (u, u);
                up[q] += h;
                um[q] -= h;
                let (mut p, mut m) = ([0.0; 2], [0.0; 2]);
                w.apply(&up, &mut p, None);
                w.apply(&um, &mut m, None);
                let fd = (p[q] - m[q]) / (2.0 * h);
                assert!((fd - dx[q]).abs() < 1e-6 * fd.abs().max(1.0), "dx {q}");
                for (which, g) in [(0, da[q]), (1, db[q])] {
                    let mut lp = w.log_params();
                    let mut lm = w.log_params();
                    lp[which * 2 + q] += h;
                    lm[which * 2 + q] -= h;
                    let (mut p, mut m) = ([0.0; 2], [0.0; 2]);
                    InputWarp::from_log_params(&lp).apply(&u, &mut p, None);
                    InputWarp::from_log_params(&lm).apply(&u, &mut m, None);
                    let fd = (p[q] - m[q]) / (2.0 * h);
                    assert!((fd - g).abs() < 1e-7, "param {which} dim {q}: {fd} vs {g}");
                }
            }
        }
    }

    #[test]
    fn bad_values_are_named() {
        let w = InputWarp {
            a: vec![1.0, -2.0],
            b: vec![1.0, 1.0],
        };
        let e = w.validate(2).unwrap_err().to_string();
        assert!(e.contains("input warp a[1]") && e.contains("-2"), "{e}");
        let e = InputWarp::identity(1).validate(2).unwrap_err().to_string();
        assert!(e.contains("expected 2, got 1"), "{e}");
        let e = check_unit(&[0.5, 0.2, 0.1, 1.5], 2, "data")
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 1 column 1 = 1.5"), "{e}");
        assert!(check_unit(&[0.0, 1.0 + 1e-12], 2, "data").is_ok());
    }
}
