//! MAP with per-parameter priors by name (the experiment's `priors = {…}`).

use hetbo_gp::{
    Data, Features, FitMethod, Gp, GpConfig, InputBox, KernelKind, NoiseModel, NoiseSpec,
    ParamPrior, PolyFeatures, Priors,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn data() -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for _ in 0..60 {
        let x: f64 = rng.random_range(0.0..1.0);
        let e: f64 = StandardNormal.sample(&mut rng);
        xs.push(vec![x]);
        ys.push((4.0 * x).sin() + (0.1 + 0.3 * x) * e);
    }
    Data::new(xs, ys).unwrap()
}

fn fit(by_name: Vec<ParamPrior>) -> Result<Gp, hetbo_gp::Error> {
    let features =
        Features::Polynomial(PolyFeatures::new(2, InputBox::new(vec![0.0], vec![1.0])?)?);
    let mut cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Parametric(features));
    cfg.method = FitMethod::Map(Priors {
        by_name,
        ..Priors::default()
    });
    cfg.restarts = 2;
    cfg.seed = 5;
    Gp::fit(&data(), &cfg)
}

fn prior(name: &str, mean: f64, sd: f64) -> ParamPrior {
    ParamPrior {
        name: name.into(),
        mean,
        sd,
    }
}

fn z_and_beta(gp: &Gp) -> (f64, Vec<f64>) {
    match &gp.hyper().noise {
        NoiseModel::Parametric { z, beta, .. } => (*z, beta.clone()),
        other => panic!("{other:?}"),
    }
}

#[test]
fn tight_priors_pin_their_parameters() {
    // A very tight prior on ln z: the fitted z follows its mean (the ratio
    // of two fits is e^Δmean whatever the units), and tight β priors pin β.
    let a = fit(vec![
        prior("z", 0.5f64.ln(), 1e-4),
        prior("beta", 0.25, 1e-4),
    ])
    .unwrap();
    let b = fit(vec![
        prior("z", 2.0f64.ln(), 1e-4),
        prior("beta", 0.25, 1e-4),
    ])
    .unwrap();
    let ((za, ba), (zb, bb)) = (z_and_beta(&a), z_and_beta(&b));
    assert!((zb / za - 4.0).abs() < 0.01, "z ratio {}", zb / za);
    for v in ba.iter().chain(&bb) {
        assert!((v - 0.25).abs() < 1e-2, "beta {v}");
    }
    // Without named priors β is free and lands elsewhere.
    let (_, free) = z_and_beta(&fit(vec![]).unwrap());
    assert!(free.iter().any(|v| (v - 0.25).abs() > 0.05), "{free:?}");
}

#[test]
fn a_prior_on_a_missing_parameter_is_a_clear_error() {
    let e = fit(vec![prior("sigma_n", 0.0, 1.0)])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sigma_n") && e.contains("no such parameter"),
        "{e}"
    );
    assert!(e.contains("ln z"), "lists the model's parameters: {e}");
    let e = fit(vec![prior("z", 0.0, 0.0)]).unwrap_err().to_string();
    assert!(e.contains("sd > 0"), "{e}");
}
