//! Learnt input warping: a function that is stationary in w(u), not in u,
//! is fitted better with the warp, the warp found is the one that made it,
//! and misuse is a named error.

use hetbo_gp::{Data, FitMethod, Gp, GpConfig, InputWarp, KernelKind, NoiseSpec, Priors};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The warp that makes the test function: Kumaraswamy(0.3, 1) on u₀, the
/// identity on u₁. f = sin(3π·w(u₀)) + u₁: a ridge squeezed against u₀ = 0,
/// like MPPI's good σ_ε beside σ_ε = 0.
fn f(u: &[f64]) -> f64 {
    let w0 = u[0].powf(0.3);
    (3.0 * std::f64::consts::PI * w0).sin() + u[1]
}

fn data(seed: u64, n: usize) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let u = vec![rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        let e: f64 = StandardNormal.sample(&mut rng);
        ys.push(f(&u) + 0.05 * e);
        xs.push(u);
    }
    Data::new(xs, ys).unwrap()
}

fn rmse(gp: &Gp) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut s = 0.0;
    for _ in 0..400 {
        let u = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        let (m, _) = gp.predict_latent(&u).unwrap();
        s += (m - f(&u)).powi(2);
    }
    (s / 400.0).sqrt()
}

fn config(warp: bool, method: FitMethod) -> GpConfig {
    let mut c = GpConfig::new(KernelKind::SeArd, NoiseSpec::Homoscedastic);
    c.input_warp = warp;
    c.method = method;
    c.restarts = 4;
    c.seed = 1;
    c
}

#[test]
fn warp_is_learnt_and_predicts_better() {
    for method in [FitMethod::MaxLikelihood, FitMethod::Map(Priors::default())] {
        let mut plain_err = 0.0;
        let mut warp_err = 0.0;
        for seed in 0..4 {
            let d = data(seed, 40);
            let plain = Gp::fit(&d, &config(false, method.clone())).unwrap();
            let warped = Gp::fit(&d, &config(true, method.clone())).unwrap();
            let w = warped.hyper().input_warp.clone().expect("a warp");
            // The squeeze is against u₀ = 0: a₀ well below 1, b₀ near 1.
            // (u₁ enters linearly, which does not pin its warp down.)
            // (The fits give a₀ = 0.29–0.46, b₀ = 0.97–1.21.)
            assert!(
                (w.a[0] / 0.3).ln().abs() < 0.5,
                "{method:?} seed {seed}: {w:?}"
            );
            assert!((w.b[0]).ln().abs() < 0.3, "{method:?} seed {seed}: {w:?}");
            assert!(warped.lml() > plain.lml(), "{method:?} seed {seed}");
            plain_err += rmse(&plain);
            warp_err += rmse(&warped);
        }
        assert!(
            warp_err < 0.6 * plain_err,
            "{method:?}: RMSE {} with the warp, {} without",
            warp_err / 4.0,
            plain_err / 4.0
        );
    }
}

#[test]
fn two_stage_learns_the_warp_with_the_kernel() {
    let d = data(2, 40);
    let mut c = config(true, FitMethod::TwoStage { mean_degree: 2 });
    c.noise = NoiseSpec::Homoscedastic;
    let gp = Gp::fit(&d, &c).unwrap();
    assert!(gp.hyper().input_warp.as_ref().unwrap().a[0] < 0.6);
}

#[test]
fn misuse_is_a_named_error() {
    // Inputs outside the unit cube.
    let x = vec![
        vec![0.2, 0.1],
        vec![0.5, 1.7],
        vec![0.9, 0.3],
        vec![0.1, 0.4],
    ];
    let d = Data::new(x, vec![1.0, 2.0, 0.5, 0.1]).unwrap();
    let e = Gp::fit(&d, &config(true, FitMethod::MaxLikelihood))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("row 1 column 1 = 1.7") && e.contains("[0, 1]"),
        "{e}"
    );
    // A prediction outside it.
    let gp = Gp::fit(&data(0, 20), &config(true, FitMethod::MaxLikelihood)).unwrap();
    let e = gp.predict_latent(&[0.5, -0.2]).unwrap_err().to_string();
    assert!(e.contains("prediction point") && e.contains("-0.2"), "{e}");
    // A warm start without a warp for a warping configuration, and back.
    let plain = Gp::fit(&data(0, 20), &config(false, FitMethod::MaxLikelihood)).unwrap();
    let mut c = config(true, FitMethod::MaxLikelihood);
    c.init = Some(plain.hyper().clone());
    let e = Gp::fit(&data(0, 20), &c).unwrap_err().to_string();
    assert!(e.contains("input_warp"), "{e}");
    let mut c = config(false, FitMethod::MaxLikelihood);
    c.init = Some(gp.hyper().clone());
    assert!(Gp::fit(&data(0, 20), &c).is_err());
    // Fixed hyperparameters keep their warp (GpConfig::fixed).
    let again = Gp::fit(&data(0, 20), &GpConfig::fixed(gp.hyper().clone())).unwrap();
    assert_eq!(again.hyper().input_warp, gp.hyper().input_warp);
    let bad = InputWarp {
        a: vec![1.0, f64::NAN],
        b: vec![1.0, 1.0],
    };
    let mut h = gp.hyper().clone();
    h.input_warp = Some(bad);
    let e = Gp::fit(&data(0, 20), &GpConfig::fixed(h))
        .unwrap_err()
        .to_string();
    assert!(e.contains("input warp a[1]"), "{e}");
}
