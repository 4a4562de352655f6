//! Is the return's noise heteroscedastic? The paper's Q1, measured on a
//! grid run (`hetbo grid`): n episodes at every cell of a λ × σ_ε grid give
//! one sample of the return's spread per cell.
//!
//! * the spread per cell (sample standard deviation) and its ratio max/min,
//!   over all cells and over the cells whose mean return is in the top half
//!   (where a tuner spends its episodes, and where a fit learns σ_ν);
//! * the Brown–Forsythe test of equal variances across cells: a one-way
//!   ANOVA of the absolute deviations from each cell's median, robust to the
//!   skewed returns of a controller that sometimes fails (Levene's
//!   mean-centred form is reported beside it);
//! * a verdict at level [`ALPHA`].
//!
//! The F distribution's tail comes from the regularised incomplete beta
//! function (continued fraction, modified Lentz), tested against closed
//! forms and F-table values.

use serde::Serialize;

/// Level of the homoscedasticity test behind the verdict.
pub const ALPHA: f64 = 0.01;

/// An F test's statistic, degrees of freedom and upper-tail p-value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FTest {
    /// The statistic.
    pub f: f64,
    /// Numerator degrees of freedom (cells − 1).
    pub df1: f64,
    /// Denominator degrees of freedom (episodes − cells).
    pub df2: f64,
    /// P(F ≥ f) under equal variances.
    pub p: f64,
}

/// Q1 on one grid: the spread per cell and the tests of equal spread.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Heteroscedasticity {
    /// Cells with at least two episodes (the others carry no spread).
    pub cells: usize,
    /// Episodes in those cells.
    pub episodes: usize,
    /// Smallest and largest per-cell standard deviation.
    pub std_min: f64,
    /// Largest per-cell standard deviation.
    pub std_max: f64,
    /// `std_max / std_min` over all cells (`None` when some cell has no
    /// spread at all, e.g. a deterministic plant).
    pub std_ratio: Option<f64>,
    /// Cells whose mean return is at least the median cell mean.
    pub top_half_cells: usize,
    /// max/min standard deviation over the top half.
    pub top_half_std_ratio: Option<f64>,
    /// Brown–Forsythe (median-centred Levene) test across cells.
    pub brown_forsythe: FTest,
    /// Levene's mean-centred test across cells.
    pub levene: FTest,
    /// `heteroscedastic` when Brown–Forsythe rejects equal variances at
    /// [`ALPHA`], else `not shown heteroscedastic`.
    pub verdict: String,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

fn sample_std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// One-way ANOVA F of |y − centre(group)| across groups (Levene's family).
fn levene_with(groups: &[&[f64]], centre: fn(&[f64]) -> f64) -> Option<FTest> {
    let groups: Vec<&[f64]> = groups.iter().copied().filter(|g| g.len() >= 2).collect();
    let k = groups.len();
    let n: usize = groups.iter().map(|g| g.len()).sum();
    if k < 2 || n <= k {
        return None;
    }
    let z: Vec<Vec<f64>> = groups
        .iter()
        .map(|g| {
            let c = centre(g);
            g.iter().map(|y| (y - c).abs()).collect()
        })
        .collect();
    let zbar_i: Vec<f64> = z.iter().map(|zi| mean(zi)).collect();
    let zbar = z.iter().flatten().sum::<f64>() / n as f64;
    let between: f64 = z
        .iter()
        .zip(&zbar_i)
        .map(|(zi, m)| zi.len() as f64 * (m - zbar).powi(2))
        .sum();
    let within: f64 = z
        .iter()
        .zip(&zbar_i)
        .map(|(zi, m)| zi.iter().map(|v| (v - m).powi(2)).sum::<f64>())
        .sum();
    let (df1, df2) = ((k - 1) as f64, (n - k) as f64);
    let f = if within > 0.0 {
        (between / df1) / (within / df2)
    } else if between > 0.0 {
        f64::INFINITY
    } else {
        // Every deviation equal: nothing distinguishes the cells.
        0.0
    };
    Some(FTest {
        f,
        df1,
        df2,
        p: f_sf(f, df1, df2),
    })
}

/// Brown–Forsythe test: Levene's test on deviations from each group's
/// median. Groups with fewer than two values are left out; `None` when
/// fewer than two groups remain.
pub fn brown_forsythe(groups: &[&[f64]]) -> Option<FTest> {
    levene_with(groups, median)
}

/// Levene's test on deviations from each group's mean.
pub fn levene(groups: &[&[f64]]) -> Option<FTest> {
    levene_with(groups, mean)
}

/// Q1 for the returns of each grid cell. `None` when fewer than two cells
/// have two or more episodes.
pub fn heteroscedasticity(cells: &[&[f64]]) -> Option<Heteroscedasticity> {
    let cells: Vec<&[f64]> = cells.iter().copied().filter(|c| c.len() >= 2).collect();
    let bf = brown_forsythe(&cells)?;
    let lv = levene(&cells)?;
    let stds: Vec<f64> = cells.iter().map(|c| sample_std(c)).collect();
    let means: Vec<f64> = cells.iter().map(|c| mean(c)).collect();
    let ratio = |s: &[f64]| {
        let lo = s.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo > 0.0).then(|| hi / lo)
    };
    let m = median(&means);
    let top: Vec<f64> = stds
        .iter()
        .zip(&means)
        .filter(|(_, &mu)| mu >= m)
        .map(|(&s, _)| s)
        .collect();
    Some(Heteroscedasticity {
        cells: cells.len(),
        episodes: cells.iter().map(|c| c.len()).sum(),
        std_min: stds.iter().copied().fold(f64::INFINITY, f64::min),
        std_max: stds.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        std_ratio: ratio(&stds),
        top_half_cells: top.len(),
        top_half_std_ratio: ratio(&top),
        brown_forsythe: bf,
        levene: lv,
        verdict: if bf.p < ALPHA {
            "heteroscedastic".into()
        } else {
            "not shown heteroscedastic".into()
        },
    })
}

/// Upper tail P(F ≥ f) of the F distribution with (d1, d2) degrees of
/// freedom: I_{d2/(d2 + d1 f)}(d2/2, d1/2).
pub fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    if f.is_nan() {
        return f64::NAN;
    }
    if f <= 0.0 {
        return 1.0;
    }
    if f.is_infinite() {
        return 0.0;
    }
    beta_reg(0.5 * d2, 0.5 * d1, d2 / (d2 + d1 * f))
}

fn ln_beta(a: f64, b: f64) -> f64 {
    libm::lgamma(a) + libm::lgamma(b) - libm::lgamma(a + b)
}

/// The regularised incomplete beta function I_x(a, b), a, b > 0.
pub fn beta_reg(a: f64, b: f64, x: f64) -> f64 {
    if !(a > 0.0 && b > 0.0) || x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (a * x.ln() + b * (1.0 - x).ln() - ln_beta(a, b)).exp();
    // The continued fraction converges fast for x below the mean a/(a+b);
    // above it, the symmetry I_x(a, b) = 1 − I_{1−x}(b, a).
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// The continued fraction of I_x(a, b), evaluated by the modified Lentz
/// method.
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    const EPS: f64 = 1e-15;
    let guard = |v: f64| if v.abs() < TINY { TINY } else { v };
    let mut c = 1.0;
    let mut d = 1.0 / guard(1.0 - (a + b) * x / (a + 1.0));
    let mut h = d;
    for m in 1..=1000 {
        let m = m as f64;
        // Even step: d_{2m} = m(b − m)x / ((a + 2m − 1)(a + 2m)).
        let even = m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
        d = 1.0 / guard(1.0 + even * d);
        c = guard(1.0 + even / c);
        h *= d * c;
        // Odd step: d_{2m+1} = −(a + m)(a + b + m)x / ((a + 2m)(a + 2m + 1)).
        let odd = -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
        d = 1.0 / guard(1.0 + odd * d);
        c = guard(1.0 + odd / c);
        let step = d * c;
        h *= step;
        if (step - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incomplete_beta_matches_closed_forms() {
        for &x in &[1e-6, 0.01, 0.2, 0.5, 0.77, 0.999] {
            for &a in &[0.3, 1.0, 2.5, 40.0] {
                // I_x(a, 1) = x^a and I_x(1, b) = 1 − (1 − x)^b.
                assert!(
                    (beta_reg(a, 1.0, x) - x.powf(a)).abs() < 1e-12,
                    "a={a} x={x}"
                );
                let want = 1.0 - (1.0 - x).powf(a);
                assert!((beta_reg(1.0, a, x) - want).abs() < 1e-12, "b={a} x={x}");
            }
            // I_x(½, ½) = (2/π) asin √x.
            let want = 2.0 / std::f64::consts::PI * x.sqrt().asin();
            assert!((beta_reg(0.5, 0.5, x) - want).abs() < 1e-12, "x={x}");
        }
    }

    #[test]
    fn f_tail_matches_table_values() {
        // Upper critical values of F from the standard tables.
        for &(f, d1, d2, p) in &[
            (4.102_821, 2.0, 10.0, 0.05),
            (4.102_685, 5.0, 20.0, 0.01),
            (4.170_877, 1.0, 30.0, 0.05),
            (2.347_878, 10.0, 20.0, 0.05),
            (2.124_155, 20.0, 20.0, 0.05),
        ] {
            let got = f_sf(f, d1, d2);
            assert!((got - p).abs() < 5e-6, "F({d1},{d2}) at {f}: {got} vs {p}");
        }
        assert_eq!(f_sf(0.0, 3.0, 7.0), 1.0);
        assert_eq!(f_sf(f64::INFINITY, 3.0, 7.0), 0.0);
    }

    #[test]
    fn brown_forsythe_by_hand() {
        // Medians 2 and 5: z = [1, 0, 2] and [5, 0, 5]; between-group sum
        // of squares 49/6, within 56/3, so F = 4 · (49/6) / (56/3) = 1.75.
        let g1 = [1.0, 2.0, 4.0];
        let g2 = [0.0, 5.0, 10.0];
        let t = brown_forsythe(&[&g1, &g2]).unwrap();
        assert!((t.f - 1.75).abs() < 1e-12, "{t:?}");
        assert_eq!((t.df1, t.df2), (1.0, 4.0));
        // F(1, 4) = t(4)²: two-sided p from t(4)'s closed-form CDF.
        let tt = 1.75f64.sqrt();
        let s = 1.0 + tt * tt / 4.0;
        let cdf = 0.5 + 0.375 * tt / s.sqrt() * (1.0 - tt * tt / (12.0 * s));
        assert!(
            (t.p - 2.0 * (1.0 - cdf)).abs() < 1e-12,
            "{} vs {}",
            t.p,
            2.0 * (1.0 - cdf)
        );
    }

    #[test]
    fn verdicts_follow_the_spread() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = Normal::new(0.0, 1.0).unwrap();
        let cells = |scale: &dyn Fn(usize) -> f64, rng: &mut rand_chacha::ChaCha8Rng| {
            (0..36)
                .map(|c| {
                    (0..10)
                        .map(|_| c as f64 + scale(c) * n.sample(rng))
                        .collect()
                })
                .collect::<Vec<Vec<f64>>>()
        };
        let homo = cells(&|_| 1.0, &mut rng);
        let refs: Vec<&[f64]> = homo.iter().map(|c| c.as_slice()).collect();
        let h = heteroscedasticity(&refs).unwrap();
        assert_eq!(h.verdict, "not shown heteroscedastic", "{h:?}");
        assert_eq!((h.cells, h.episodes, h.top_half_cells), (36, 360, 18));
        let het = cells(&|c| 0.2 + c as f64 / 5.0, &mut rng);
        let refs: Vec<&[f64]> = het.iter().map(|c| c.as_slice()).collect();
        let h = heteroscedasticity(&refs).unwrap();
        assert_eq!(h.verdict, "heteroscedastic", "{h:?}");
        assert!(
            h.brown_forsythe.p < 1e-10 && h.std_ratio.unwrap() > 5.0,
            "{h:?}"
        );
        // Too little to test: one cell, or cells of one episode.
        assert!(heteroscedasticity(&[&[1.0, 2.0]]).is_none());
        assert!(heteroscedasticity(&[&[1.0], &[2.0]]).is_none());
        // A deterministic cell has no spread: no ratio, not a division by 0.
        let h = heteroscedasticity(&[&[1.0, 1.0], &[0.0, 2.0], &[3.0, 5.0]]).unwrap();
        assert_eq!(h.std_ratio, None);
    }
}
