//! Output warping: a monotone transform of the returns before the GP sees
//! them, for objectives whose returns span orders of magnitude (a cliff
//! where the controller fails: cart-pole's −40 000 beside a plateau near
//! −5). The GP's stationary latent cannot follow such a drop and a
//! plateau's detail at once; on the warped scale the drop is a few units.
//!
//! The warp is the Yeo–Johnson power transform (Yeo & Johnson 2000)
//! applied to robustly standardised returns, z = (y − median)/IQR:
//!
//! ψ_λ(z) = ((1 + z)^λ − 1)/λ for z ≥ 0, −((1 − z)^(2−λ) − 1)/(2 − λ) for
//! z < 0 (logarithms at λ = 0 and λ = 2),
//!
//! with λ maximising the profile log-likelihood of a normal model of the
//! warped values, −n/2·ln σ̂²(λ) + (λ − 1)·Σ sign(z)·ln(1 + |z|) — the
//! choice of scikit-learn's `PowerTransformer` and SciPy's
//! `yeojohnson_normmax`, which the tests check against. The median and IQR
//! (not the mean and standard deviation, which the cliff itself dominates)
//! keep the plateau at unit scale whatever the return's units.
//!
//! ψ is strictly increasing, so the order of returns, and thus which
//! point is best, is kept; replicates are warped one by one, so the noise
//! model learns the spread on the warped scale.

use crate::error::{OptError, Result};

/// λ is searched in this interval (a grid, then golden-section refinement).
const LAMBDA_RANGE: (f64, f64) = (-5.0, 7.0);

/// A fitted warp: ψ_λ((y − center)/scale).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warp {
    /// Median of the returns it was fitted on.
    pub center: f64,
    /// Their interquartile range (the standard deviation if that is 0, 1
    /// if both are).
    pub scale: f64,
    /// Yeo–Johnson exponent.
    pub lambda: f64,
}

/// Yeo–Johnson transform of `z` with exponent `lambda`.
pub fn yeo_johnson(z: f64, lambda: f64) -> f64 {
    // expm1/ln1p keep it accurate near λ = 0, 2 and z = 0.
    if z >= 0.0 {
        let l = z.ln_1p();
        if lambda.abs() < 1e-12 {
            l
        } else {
            (lambda * l).exp_m1() / lambda
        }
    } else {
        let l = (-z).ln_1p();
        let p = 2.0 - lambda;
        if p.abs() < 1e-12 {
            -l
        } else {
            -(p * l).exp_m1() / p
        }
    }
}

/// Profile log-likelihood of `lambda` for the (standardised) values `z`
/// (SciPy's `yeojohnson_llf`).
pub fn yeo_johnson_llf(z: &[f64], lambda: f64) -> f64 {
    let n = z.len() as f64;
    let t: Vec<f64> = z.iter().map(|&v| yeo_johnson(v, lambda)).collect();
    let mean = t.iter().sum::<f64>() / n;
    let var = t.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let jac: f64 = z.iter().map(|&v| v.signum() * v.abs().ln_1p()).sum();
    -0.5 * n * var.ln() + (lambda - 1.0) * jac
}

/// The λ in −5 … 7 maximising [`yeo_johnson_llf`]: the best of a
/// grid of 49, refined by golden sections in the cells beside it.
pub fn yeo_johnson_normmax(z: &[f64]) -> f64 {
    let (lo, hi) = LAMBDA_RANGE;
    let n = 48;
    let at = |i: usize| lo + (hi - lo) * i as f64 / n as f64;
    let score = |l: f64| {
        let v = yeo_johnson_llf(z, l);
        if v.is_nan() {
            f64::NEG_INFINITY
        } else {
            v
        }
    };
    let best = (0..=n)
        .max_by(|&a, &b| score(at(a)).total_cmp(&score(at(b))))
        .unwrap_or(n / 2);
    let (mut a, mut b) = (at(best.saturating_sub(1)), at((best + 1).min(n)));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (score(c), score(d));
    while b - a > 1e-10 {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = score(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = score(d);
        }
    }
    0.5 * (a + b)
}

/// The inverse of [`yeo_johnson`] in its first argument.
pub fn yeo_johnson_inverse(v: f64, lambda: f64) -> f64 {
    if v >= 0.0 {
        if lambda.abs() < 1e-12 {
            v.exp_m1()
        } else {
            let b = lambda * v;
            if b <= -1.0 {
                return f64::INFINITY;
            }
            (b.ln_1p() / lambda).exp_m1()
        }
    } else {
        let p = 2.0 - lambda;
        if p.abs() < 1e-12 {
            -(-v).exp_m1()
        } else {
            let b = -p * v;
            if b <= -1.0 {
                return f64::NEG_INFINITY;
            }
            -(b.ln_1p() / p).exp_m1()
        }
    }
}

/// Quantile `q` of sorted values, linear between order statistics
/// (NumPy's default).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = q * (sorted.len() - 1) as f64;
    let i = h.floor() as usize;
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + (h - i as f64) * (sorted[j] - sorted[i])
}

impl Warp {
    /// Fits the warp to returns `ys` (every replicate of every point).
    pub fn fit(ys: &[f64]) -> Result<Warp> {
        if ys.is_empty() {
            return Err(OptError::InvalidConfig {
                tuner: "bo",
                field: "warp",
                reason: "no returns to fit the output warp on".into(),
            });
        }
        if let Some(bad) = ys.iter().find(|y| !y.is_finite()) {
            return Err(OptError::InvalidConfig {
                tuner: "bo",
                field: "warp",
                reason: format!("a return is {bad}; the output warp needs finite returns"),
            });
        }
        let mut s = ys.to_vec();
        s.sort_by(f64::total_cmp);
        let center = quantile(&s, 0.5);
        let iqr = quantile(&s, 0.75) - quantile(&s, 0.25);
        let n = ys.len() as f64;
        let mean = ys.iter().sum::<f64>() / n;
        let std = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / n).sqrt();
        let scale = [iqr, std].into_iter().find(|v| *v > 0.0).unwrap_or(1.0);
        let z: Vec<f64> = ys.iter().map(|y| (y - center) / scale).collect();
        // All returns equal: any λ fits; the identity keeps them.
        let lambda = if std > 0.0 {
            yeo_johnson_normmax(&z)
        } else {
            1.0
        };
        Ok(Warp {
            center,
            scale,
            lambda,
        })
    }

    /// The warped value of return `y`.
    pub fn apply(&self, y: f64) -> f64 {
        yeo_johnson((y - self.center) / self.scale, self.lambda)
    }

    /// The return whose warped value is `v` (the inverse of
    /// [`Warp::apply`]); ±∞ beyond the range a bounded branch can reach.
    pub fn invert(&self, v: f64) -> f64 {
        self.center + self.scale * yeo_johnson_inverse(v, self.lambda)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transform_is_increasing_and_continuous_at_its_special_exponents() {
        for lambda in [-5.0, -1.0, 0.0, 1e-13, 0.5, 1.0, 2.0, 2.0 + 1e-13, 3.5, 7.0] {
            let mut last = f64::NEG_INFINITY;
            for i in -400..=400 {
                let z = i as f64 * 0.05;
                let v = yeo_johnson(z, lambda);
                assert!(v > last, "not increasing at z = {z}, λ = {lambda}");
                last = v;
            }
            assert_eq!(yeo_johnson(0.0, lambda), 0.0);
        }
        // λ = 1 is the identity.
        for z in [-3.0, -0.2, 0.0, 0.7, 12.0] {
            assert!((yeo_johnson(z, 1.0) - z).abs() < 1e-12);
        }
        // The logarithmic cases are the limits of the power cases.
        for z in [-4.0, 2.5] {
            assert!((yeo_johnson(z, 1e-7) - yeo_johnson(z, 0.0)).abs() < 1e-5);
            assert!((yeo_johnson(z, 2.0 - 1e-7) - yeo_johnson(z, 2.0)).abs() < 1e-5);
        }
    }

    #[test]
    fn the_inverse_undoes_the_transform() {
        for lambda in [-5.0, -1.0, 0.0, 0.5, 1.0, 2.0, 3.5, 7.0] {
            for i in -40..=40 {
                let z = i as f64 * 0.25;
                let back = yeo_johnson_inverse(yeo_johnson(z, lambda), lambda);
                assert!(
                    (back - z).abs() < 1e-9 * (1.0 + z.abs()),
                    "λ = {lambda}, z = {z}: {back}"
                );
            }
        }
        let w = Warp {
            center: -3.0,
            scale: 2.5,
            lambda: 0.3,
        };
        assert!((w.invert(w.apply(-11.0)) + 11.0).abs() < 1e-9);
    }

    #[test]
    fn constant_returns_get_the_identity_exponent_and_bad_returns_an_error() {
        let w = Warp::fit(&[-3.0; 6]).unwrap();
        assert_eq!((w.center, w.scale, w.lambda), (-3.0, 1.0, 1.0));
        let e = Warp::fit(&[1.0, f64::NAN]).unwrap_err().to_string();
        assert!(e.contains("NaN") && e.contains("warp"), "{e}");
        assert!(Warp::fit(&[]).is_err());
    }
}
