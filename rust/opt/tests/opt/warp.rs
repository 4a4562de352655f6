//! The output warp against SciPy's Yeo–Johnson (fixtures from
//! tests/opt/gen_scipy_warp_fixtures.py), and when BO fits and keeps it.

use hetbo_gp::{Features, FitMethod, GpConfig, InputBox, KernelKind, NoiseSpec, PolyFeatures};
use hetbo_opt::warp::{yeo_johnson, yeo_johnson_llf};
use hetbo_opt::{
    default_map_priors, fit_prior, BoOptions, BoTuner, DimSpec, Source, Space, Tuner, Warp,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

fn cases() -> Vec<Value> {
    let path = format!(
        "{}/../../tests/opt/fixtures/scipy_yeojohnson.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn the_warp_agrees_with_scipy() {
    for c in cases() {
        let name = c["name"].as_str().unwrap();
        let y = floats(&c["y"]);
        let w = Warp::fit(&y).unwrap();
        let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * (1.0 + b.abs());
        assert!(
            close(w.center, c["center"].as_f64().unwrap(), 1e-12),
            "{name} center"
        );
        assert!(
            close(w.scale, c["scale"].as_f64().unwrap(), 1e-12),
            "{name} scale"
        );
        let lambda = c["lambda"].as_f64().unwrap();
        assert!(
            (w.lambda - lambda).abs() < 1e-5,
            "{name}: λ {} against SciPy's {lambda}",
            w.lambda
        );
        let z: Vec<f64> = y.iter().map(|v| (v - w.center) / w.scale).collect();
        let llf = c["llf"].as_f64().unwrap();
        assert!(close(yeo_johnson_llf(&z, lambda), llf, 1e-10), "{name} llf");
        assert!(
            yeo_johnson_llf(&z, w.lambda) >= llf - 1e-9,
            "{name}: not the maximum"
        );
        for (zi, want) in z.iter().zip(floats(&c["warped"])) {
            assert!(
                close(yeo_johnson(*zi, lambda), want, 1e-10),
                "{name} ψ({zi})"
            );
            assert!(
                close(w.apply(w.center + zi * w.scale), want, 1e-4),
                "{name} apply"
            );
        }
    }
}

#[test]
fn the_cliff_case_is_a_few_units_deep_once_warped() {
    let c = cases().into_iter().find(|c| c["name"] == "cliff").unwrap();
    let y = floats(&c["y"]);
    let w = Warp::fit(&y).unwrap();
    let warped: Vec<f64> = y.iter().map(|&v| w.apply(v)).collect();
    let (plateau, cliff): (Vec<_>, Vec<_>) = y.iter().zip(&warped).partition(|(y, _)| **y > -100.0);
    let lo = |v: &[(&f64, &f64)]| v.iter().map(|p| *p.1).fold(f64::INFINITY, f64::min);
    let hi = |v: &[(&f64, &f64)]| v.iter().map(|p| *p.1).fold(f64::NEG_INFINITY, f64::max);
    let spread = hi(&plateau) - lo(&plateau);
    let drop = lo(&plateau) - hi(&cliff);
    // 40 000 raw against a plateau of a few units: on the warped scale the
    // drop is within an order of magnitude of the plateau's own spread.
    assert!(
        drop > 0.0 && drop < 10.0 * spread,
        "drop {drop}, plateau spread {spread}"
    );
}

fn space() -> Space {
    Space::new(vec![
        DimSpec::linear("lambda", 1e-10, 1.2),
        DimSpec::linear("sigma", 1e-10, 3.0),
    ])
    .unwrap()
}

/// A plateau with a cliff at σ_ε < 0.6, as cart-pole's.
fn episode(x: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let e: f64 = StandardNormal.sample(rng);
    if x[1] < 0.6 {
        -40_000.0 + 500.0 * e
    } else {
        -5.0 - (x[0] - 0.4).powi(2) - (x[1] - 2.0).powi(2) + 0.5 * e
    }
}

fn poly2() -> NoiseSpec {
    let unit = InputBox::new(vec![0.0; 2], vec![1.0; 2]).unwrap();
    NoiseSpec::Parametric(Features::Polynomial(
        PolyFeatures::additive(2, unit).unwrap(),
    ))
}

fn tuner(refit: bool) -> BoTuner {
    let mut o = BoOptions::new(poly2(), 3);
    o.start = Some(vec![0.05, 0.1]);
    o.refit = refit;
    o.fit = FitMethod::Map(default_map_priors(2));
    o.warp = true;
    o.gp_restarts = 1;
    o.maximizer.raw_samples = 128;
    BoTuner::new(space(), o).unwrap()
}

#[test]
fn bo_fits_its_warp_with_the_hyperparameters_and_keeps_it_when_they_are_kept() {
    for refit in [false, true] {
        let mut t = tuner(refit);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut told = Vec::new();
        let mut first = None;
        for _ in 0..9 {
            let x = t.ask().unwrap();
            if t.last_source() == Source::Model {
                let w = *t.warp().expect("a model ask has a warp");
                let all: Vec<f64> = told.iter().flatten().copied().collect();
                if refit {
                    assert_eq!(
                        w,
                        Warp::fit(&all).unwrap(),
                        "refit: warp of all told returns"
                    );
                } else {
                    let f = *first.get_or_insert(w);
                    assert_eq!(w, f, "kept with the first fit's hyperparameters");
                }
            } else {
                assert!(t.warp().is_none(), "no warp before the first fit");
            }
            let ys: Vec<f64> = (0..3).map(|_| episode(&x, &mut rng)).collect();
            told.push(ys.clone());
            t.tell_replicates(&x, &ys).unwrap();
        }
        if !refit {
            let all: Vec<f64> = told.iter().flatten().copied().collect();
            assert_ne!(first, Some(Warp::fit(&all).unwrap()), "the data grew");
        }
    }
}

#[test]
fn a_prior_is_learnt_on_warped_returns_and_its_warp_is_used_from_the_start() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for i in 0..6 {
        for j in 0..6 {
            let x = vec![1.2 * i as f64 / 5.0, 3.0 * j as f64 / 5.0];
            for _ in 0..4 {
                ys.push(episode(&x, &mut rng));
                xs.push(x.clone());
            }
        }
    }
    let noise = poly2();
    let cfg = GpConfig::new(KernelKind::SeIso, noise.clone());
    let (hyper, w) = fit_prior(&space(), &xs, &ys, &cfg, true).unwrap();
    assert_eq!(w, Some(Warp::fit(&ys).unwrap()));
    let (_, none) = fit_prior(&space(), &xs, &ys, &cfg, false).unwrap();
    assert_eq!(none, None);
    let mut o = BoOptions::new(noise, 1);
    o.warp = true;
    o.prior = Some(hyper);
    o.prior_warp = w;
    let t = BoTuner::new(space(), o).unwrap();
    assert_eq!(t.warp().copied(), w);
}

#[test]
fn a_prior_and_its_warp_must_go_together() {
    let noise = poly2();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let xs: Vec<Vec<f64>> = (0..30)
        .map(|i| vec![1.2 * (i % 6) as f64 / 5.0, 3.0 * (i / 6) as f64 / 4.0])
        .collect();
    let ys: Vec<f64> = xs.iter().map(|x| episode(x, &mut rng)).collect();
    let cfg = GpConfig::new(KernelKind::SeIso, noise.clone());
    let (plain, _) = fit_prior(&space(), &xs, &ys, &cfg, false).unwrap();
    let (warped, w) = fit_prior(&space(), &xs, &ys, &cfg, true).unwrap();
    let mut o = BoOptions::new(noise.clone(), 1);
    o.warp = true;
    o.prior = Some(plain);
    let e = BoTuner::new(space(), o).unwrap_err().to_string();
    assert!(e.contains("warp") && e.contains("unwarped"), "{e}");
    let mut o = BoOptions::new(noise, 1);
    o.prior = Some(warped);
    o.prior_warp = w;
    let e = BoTuner::new(space(), o).unwrap_err().to_string();
    assert!(e.contains("prior_warp"), "{e}");
}
