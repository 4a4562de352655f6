//! Additive Legendre features: values against independent formulas for the
//! Legendre polynomials (the closed forms of P_1..P_5, and for higher
//! degrees the explicit sum P_n(u) = 2⁻ⁿ Σ_k C(n,k)² (u−1)ⁿ⁻ᵏ (u+1)ᵏ, which
//! shares nothing with the three-term recurrence), on inputs scaled to
//! [−1, 1] by their box; feature counts and ordering; the total-degree
//! count C(d+deg, d) − 1 against brute-force enumeration; and the two bases
//! coinciding in one dimension.

use hetbo_gp::{
    log_marginal_likelihood, BoxError, Data, FeatureMap, Features, Hyper, InputBox, Kernel,
    NoiseModel, PolyBasis, PolyFeatures,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// P_1..P_5 in closed form.
fn legendre_closed(n: usize, u: f64) -> f64 {
    match n {
        1 => u,
        2 => (3.0 * u * u - 1.0) / 2.0,
        3 => (5.0 * u.powi(3) - 3.0 * u) / 2.0,
        4 => (35.0 * u.powi(4) - 30.0 * u * u + 3.0) / 8.0,
        5 => (63.0 * u.powi(5) - 70.0 * u.powi(3) + 15.0 * u) / 8.0,
        _ => panic!("no closed form for P_{n} here"),
    }
}

fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |c, i| c * (n - i) as f64 / (i + 1) as f64)
}

/// P_n(u) = 2⁻ⁿ Σ_k C(n,k)² (u−1)ⁿ⁻ᵏ (u+1)ᵏ.
fn legendre_sum(n: usize, u: f64) -> f64 {
    let s: f64 = (0..=n)
        .map(|k| binomial(n, k).powi(2) * (u - 1.0).powi((n - k) as i32) * (u + 1.0).powi(k as i32))
        .sum();
    s / 2f64.powi(n as i32)
}

/// A box that is not the unit cube, so the scaling is exercised.
fn odd_box(d: usize) -> InputBox {
    let lo: Vec<f64> = (0..d).map(|k| -2.0 + 0.7 * k as f64).collect();
    let hi: Vec<f64> = (0..d).map(|k| 3.0 + 1.3 * k as f64).collect();
    InputBox::new(lo, hi).unwrap()
}

fn random_point(b: &InputBox, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..b.dim())
        .map(|k| rng.random_range(b.lo()[k]..b.hi()[k]))
        .collect()
}

fn eval(f: &PolyFeatures, x: &[f64]) -> Vec<f64> {
    let mut out = vec![f64::NAN; f.dim()];
    f.eval(x, &mut out).unwrap();
    out
}

/// The documented order: degree 1 of inputs 0..d, then degree 2 of inputs
/// 0..d, …, so feature (e − 1)·d + k is P_e(u_k).
fn expected_additive(x: &[f64], b: &InputBox, deg: usize, p: fn(usize, f64) -> f64) -> Vec<f64> {
    let d = b.dim();
    let u: Vec<f64> = (0..d)
        .map(|k| 2.0 * (x[k] - b.lo()[k]) / (b.hi()[k] - b.lo()[k]) - 1.0)
        .collect();
    let mut out = Vec::new();
    for e in 1..=deg {
        for uk in &u {
            out.push(p(e, *uk));
        }
    }
    out
}

fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (j, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * w.abs().max(1.0),
            "{what}: feature {j} = {g}, expected {w}"
        );
    }
}

#[test]
fn additive_features_equal_closed_form_legendre() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for d in 1..=3 {
        let b = odd_box(d);
        let f = PolyFeatures::additive(5, b.clone()).unwrap();
        assert_eq!(f.basis(), PolyBasis::Additive);
        assert_eq!(f.degree(), 5);
        assert_eq!(f.input_dim(), d);
        for _ in 0..50 {
            let x = random_point(&b, &mut rng);
            let want = expected_additive(&x, &b, 5, legendre_closed);
            assert_close(&format!("d = {d}, x = {x:?}"), &eval(&f, &x), &want, 1e-12);
        }
    }
}

#[test]
fn additive_features_of_high_degree_equal_the_explicit_sum() {
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    // The sum formula itself, against the closed forms (so it is not wrong
    // in the same way as the code under test could be).
    for _ in 0..20 {
        let u = rng.random_range(-1.0..1.0);
        for n in 1..=5 {
            assert!((legendre_sum(n, u) - legendre_closed(n, u)).abs() < 1e-13);
        }
    }
    for d in 1..=3 {
        let b = odd_box(d);
        let f = PolyFeatures::additive(9, b.clone()).unwrap();
        for _ in 0..30 {
            let x = random_point(&b, &mut rng);
            let want = expected_additive(&x, &b, 9, legendre_sum);
            assert_close(&format!("d = {d}, x = {x:?}"), &eval(&f, &x), &want, 1e-10);
        }
    }
}

/// At the corners of the box u = ±1, where P_n(1) = 1 and P_n(−1) = (−1)ⁿ.
#[test]
fn additive_features_at_the_box_corners() {
    let b = odd_box(2);
    let f = PolyFeatures::additive(6, b.clone()).unwrap();
    let x = vec![b.lo()[0], b.hi()[1]];
    let v = eval(&f, &x);
    for e in 1..=6 {
        let sign = if e % 2 == 0 { 1.0 } else { -1.0 };
        assert!((v[(e - 1) * 2] - sign).abs() < 1e-12, "P_{e}(-1): {v:?}");
        assert!((v[(e - 1) * 2 + 1] - 1.0).abs() < 1e-12, "P_{e}(1): {v:?}");
    }
}

/// Brute-force number of exponent vectors e ∈ ℕ^d with 1 ≤ Σe ≤ deg.
fn enumerate_total_degree(d: usize, deg: usize) -> usize {
    let mut count = 0;
    let mut e = vec![0usize; d];
    loop {
        let s: usize = e.iter().sum();
        if (1..=deg).contains(&s) {
            count += 1;
        }
        // Odometer over {0..=deg}^d.
        let mut k = 0;
        loop {
            if k == d {
                return count;
            }
            e[k] += 1;
            if e[k] <= deg {
                break;
            }
            e[k] = 0;
            k += 1;
        }
    }
}

#[test]
fn feature_counts() {
    assert_eq!(PolyFeatures::count(PolyBasis::TotalDegree, 2, 10), 65);
    assert_eq!(PolyFeatures::count(PolyBasis::Additive, 2, 10), 20);
    for d in 1..=4 {
        for deg in 1..=6 {
            let b = odd_box(d);
            let add = PolyFeatures::additive(deg, b.clone()).unwrap();
            assert_eq!(add.dim(), d * deg, "additive d = {d}, deg = {deg}");
            assert_eq!(PolyFeatures::count(PolyBasis::Additive, d, deg), d * deg);
            let tot = PolyFeatures::with_basis(deg, PolyBasis::TotalDegree, b).unwrap();
            let brute = enumerate_total_degree(d, deg);
            assert_eq!(tot.dim(), brute, "total degree d = {d}, deg = {deg}");
            assert_eq!(
                PolyFeatures::count(PolyBasis::TotalDegree, d, deg),
                brute,
                "count, d = {d}, deg = {deg}"
            );
            let binom = binomial(d + deg, d).round() as usize - 1;
            assert_eq!(brute, binom, "C({}, {d}) - 1", d + deg);
        }
    }
    // Larger cases of the formula alone.
    assert_eq!(PolyFeatures::count(PolyBasis::TotalDegree, 10, 10), 184_755);
    assert_eq!(PolyFeatures::count(PolyBasis::TotalDegree, 3, 30), 5455);
}

#[test]
fn one_input_both_bases_coincide() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let b = odd_box(1);
    for deg in 1..=10 {
        let add = PolyFeatures::with_basis(deg, PolyBasis::Additive, b.clone()).unwrap();
        let tot = PolyFeatures::with_basis(deg, PolyBasis::TotalDegree, b.clone()).unwrap();
        assert_eq!(add.dim(), deg);
        assert_eq!(tot.dim(), deg);
        for _ in 0..10 {
            let x = random_point(&b, &mut rng);
            let (va, vt) = (eval(&add, &x), eval(&tot, &x));
            assert_eq!(va, vt, "deg = {deg}, x = {x:?}");
        }
    }
}

/// Every additive feature is also a total-degree feature (the products
/// with one non-zero exponent), and in 2-D at degree ≥ 2 the total-degree
/// basis holds strictly more (the products P_1(u_0)·P_1(u_1), …).
#[test]
fn additive_is_a_subset_of_total_degree() {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let b = odd_box(2);
    let add = PolyFeatures::additive(4, b.clone()).unwrap();
    let tot = PolyFeatures::new(4, b.clone()).unwrap();
    assert!(tot.dim() > add.dim());
    let x = random_point(&b, &mut rng);
    let (va, vt) = (eval(&add, &x), eval(&tot, &x));
    for (j, a) in va.iter().enumerate() {
        assert!(
            vt.iter().any(|t| (t - a).abs() < 1e-13),
            "additive feature {j} = {a} is not among the total-degree ones {vt:?}"
        );
    }
    let u0 = 2.0 * (x[0] - b.lo()[0]) / (b.hi()[0] - b.lo()[0]) - 1.0;
    let u1 = 2.0 * (x[1] - b.lo()[1]) / (b.hi()[1] - b.lo()[1]) - 1.0;
    let cross = u0 * u1;
    assert!(vt.iter().any(|t| (t - cross).abs() < 1e-13));
    assert!(va.iter().all(|a| (a - cross).abs() > 1e-9));
}

#[test]
fn degree_out_of_range_and_bad_lengths_are_errors() {
    let b = odd_box(2);
    assert!(PolyFeatures::additive(0, b.clone()).is_err());
    assert!(PolyFeatures::additive(31, b.clone()).is_err());
    assert!(PolyFeatures::additive(30, b.clone()).is_ok());
    let f = PolyFeatures::additive(3, b).unwrap();
    let mut out = vec![0.0; 6];
    assert!(f.eval(&[0.0], &mut out).is_err());
    let mut short = vec![0.0; 5];
    assert!(f.eval(&[0.0, 0.0], &mut short).is_err());
}

/// The closed forms as a user feature map.
struct ClosedForms {
    b: InputBox,
    deg: usize,
}

impl FeatureMap for ClosedForms {
    fn dim(&self) -> usize {
        self.b.dim() * self.deg
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<(), BoxError> {
        out.copy_from_slice(&expected_additive(x, &self.b, self.deg, legendre_closed));
        Ok(())
    }
}

/// The built-in additive map inside a noise model gives the same
/// likelihood and gradient as the closed forms supplied as a custom map.
#[test]
fn additive_noise_model_matches_a_custom_closed_form_map() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let b = InputBox::new(vec![0.0, -1.0], vec![1.0, 2.0]).unwrap();
    let x: Vec<Vec<f64>> = (0..25).map(|_| random_point(&b, &mut rng)).collect();
    let y: Vec<f64> = x
        .iter()
        .map(|p| (3.0 * p[0]).sin() + 0.3 * p[1] + 0.2 * rng.random_range(-1.0..1.0))
        .collect();
    let map = ClosedForms {
        b: b.clone(),
        deg: 5,
    };
    let beta: Vec<f64> = (0..10).map(|_| rng.random_range(-0.4..0.4)).collect();
    let kernel = Kernel::SeArd {
        variance: 0.7,
        lengthscales: vec![0.3, 0.8],
    };
    let hyper = |features| Hyper {
        input_warp: None,
        kernel: kernel.clone(),
        noise: NoiseModel::Parametric {
            z: 0.2,
            beta: beta.clone(),
            zeta: 0.03,
            features,
        },
    };
    let built_in = hyper(Features::Polynomial(PolyFeatures::additive(5, b).unwrap()));
    let custom = hyper(Features::Custom { dim: 10 });
    let data = Data::new(x.clone(), y.clone()).unwrap();
    let data_custom = Data::new(x, y).unwrap().with_features(&map).unwrap();
    let (va, ga) = log_marginal_likelihood(&data, &built_in, false).unwrap();
    let (vc, gc) = log_marginal_likelihood(&data_custom, &custom, false).unwrap();
    assert!((va - vc).abs() <= 1e-10 * va.abs().max(1.0), "{va} vs {vc}");
    assert_close("gradient", &ga, &gc, 1e-9);
}
