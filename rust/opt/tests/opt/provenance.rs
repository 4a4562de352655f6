//! What acted: every ask's source, fit failures reported as events and
//! never silently replaced, models that cannot fit on the initial design
//! refused at build, one design shared by the BO variants of a seed.

use hetbo_opt::{
    Acquisition, BoConfig, DimSpec, FitConfig, NoiseConfig, NoiseLearningConfig, OptError, Source,
    Space, Tuner, TunerConfig, TunerEvent,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn space() -> Space {
    Space::new(vec![
        DimSpec::linear("lambda", 1e-10, 1.2),
        DimSpec::linear("sigma", 1e-10, 3.0),
    ])
    .unwrap()
}

fn bo(noise: NoiseConfig, seed: u64) -> BoConfig {
    BoConfig {
        seed,
        noise,
        n_init: Some(5),
        raw_samples: 256,
        gp_restarts: 2,
        start: Some(vec![0.05, 0.1]),
        ..BoConfig::default()
    }
}

/// A return whose mean peaks at (0.8, 1.8) and whose noise grows with λ.
fn episode(x: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let (a, b) = (x[0] / 1.2 - 0.65, x[1] / 3.0 - 0.6);
    let mean = 100.0 - 150.0 * (a * a + b * b);
    let sd = 1.0 + 12.0 * x[0] / 1.2;
    let e: f64 = StandardNormal.sample(rng);
    mean + sd * e
}

fn run(t: &mut dyn Tuner, iters: usize, reps: usize, seed: u64) -> Vec<Source> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sources = Vec::new();
    for _ in 0..iters {
        let x = t.ask().unwrap();
        sources.push(t.last_source());
        let ys: Vec<f64> = (0..reps).map(|_| episode(&x, &mut rng)).collect();
        t.tell_replicates(&x, &ys).unwrap();
    }
    sources
}

#[test]
fn asks_after_the_design_come_from_the_model() {
    for (noise, acq) in [
        (NoiseConfig::Homo, Acquisition::Ucb { kappa: 1.2 }),
        (
            NoiseConfig::Poly {
                degree: 3,
                total: false,
            },
            Acquisition::Ucb { kappa: 1.2 },
        ),
        (
            NoiseConfig::Poly {
                degree: 3,
                total: false,
            },
            Acquisition::AugmentedEi,
        ),
    ] {
        let mut c = bo(noise.clone(), 7);
        c.acquisition = acq;
        let mut t = TunerConfig::Bo(c).build(space(), None).unwrap();
        let s = run(t.as_mut(), 15, 3, 1);
        assert_eq!(s[0], Source::Start, "{noise:?}");
        assert!(s[1..5].iter().all(|&x| x == Source::Design), "{s:?}");
        assert!(
            s[5..].iter().all(|&x| x == Source::Model),
            "{noise:?} {acq:?}: {s:?}"
        );
        assert!(t.take_events().is_empty());
        let rec = t.best().unwrap();
        assert!(rec.by_model, "the recommendation is the posterior mean's");
    }
}

#[test]
fn a_failed_fit_is_an_event_and_a_fallback_ask() {
    // ML of the additive degree-3 model in 2-D: 2 + 6 + 2 = 10 parameters,
    // so 11 points are needed; told only 2 of the 11 design points, the
    // first model ask cannot fit.
    let mut c = bo(
        NoiseConfig::Poly {
            degree: 3,
            total: false,
        },
        3,
    );
    c.fit = FitConfig::Ml;
    c.n_init = Some(11);
    c.start = None;
    let mut t = TunerConfig::Bo(c).build(space(), None).unwrap();
    let xs: Vec<Vec<f64>> = (0..11).map(|_| t.ask().unwrap()).collect();
    assert_eq!(t.last_source(), Source::Design);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for x in &xs[..2] {
        t.tell_replicates(x, &[episode(x, &mut rng), episode(x, &mut rng)])
            .unwrap();
    }
    let x = t.ask().unwrap();
    assert_eq!(t.last_source(), Source::Fallback);
    assert!(space().check(&x).is_ok());
    let ev = t.take_events();
    assert_eq!(ev.len(), 1, "{ev:?}");
    let TunerEvent::FitFailed { n_told, reason } = &ev[0] else {
        panic!("not a fit failure: {:?}", ev[0])
    };
    assert_eq!(*n_told, 2);
    // 10 of kernel and noise, 4 of the default input warp (2 per dimension).
    assert!(reason.contains("ML fit of 14 parameters"), "{reason}");
    assert!(t.take_events().is_empty(), "events are handed out once");
    // Without a fit, the recommendation says it is the best observed y.
    assert!(!t.best().unwrap().by_model);
}

#[test]
fn a_model_that_cannot_fit_on_the_design_is_refused_at_build() {
    let mut c = bo(
        NoiseConfig::Poly {
            degree: 10,
            total: true,
        },
        1,
    );
    c.fit = FitConfig::Ml;
    let Err(e) = TunerConfig::Bo(c).build(space(), None) else {
        panic!("poly(10, total) under ML with init = 5 must be refused")
    };
    let msg = e.to_string();
    assert!(matches!(e, OptError::InvalidConfig { field: "init", .. }));
    // 65 features: 2 kernel + 65 + 2 noise parameters, 70 points.
    assert!(msg.contains("65 noise features"), "{msg}");
    assert!(msg.contains("needs 70 points"), "{msg}");
    assert!(msg.contains("init = 5"), "{msg}");
    assert!(msg.contains("fit = \"map\""), "{msg}");
    // The same model under MAP (the default) is accepted.
    let c = bo(
        NoiseConfig::Poly {
            degree: 10,
            total: true,
        },
        1,
    );
    assert!(TunerConfig::Bo(c).build(space(), None).is_ok());
    // As is the additive degree-10 model under ML with enough points.
    let mut c = bo(
        NoiseConfig::Poly {
            degree: 10,
            total: false,
        },
        1,
    );
    c.fit = FitConfig::Ml;
    c.n_init = Some(25);
    assert!(TunerConfig::Bo(c).build(space(), None).is_ok());
}

#[test]
fn homo_and_hetero_of_one_seed_share_the_design() {
    let mut a = TunerConfig::Bo(bo(NoiseConfig::Homo, 11))
        .build(space(), None)
        .unwrap();
    let mut b = TunerConfig::Bo(bo(
        NoiseConfig::Poly {
            degree: 3,
            total: false,
        },
        11,
    ))
    .build(space(), None)
    .unwrap();
    for _ in 0..5 {
        let (xa, xb) = (a.ask().unwrap(), b.ask().unwrap());
        assert_eq!(xa, xb);
        a.tell(&xa, 1.0).unwrap();
        b.tell(&xb, 1.0).unwrap();
    }
}

#[test]
fn both_noise_learnings_act_and_differ() {
    let mut out = Vec::new();
    for nl in [NoiseLearningConfig::Replicates, NoiseLearningConfig::Means] {
        let mut c = bo(
            NoiseConfig::Poly {
                degree: 2,
                total: false,
            },
            5,
        );
        c.noise_learning = nl;
        let mut t = TunerConfig::Bo(c).build(space(), None).unwrap();
        let s = run(t.as_mut(), 10, 4, 9);
        assert!(s[5..].iter().all(|&x| x == Source::Model), "{nl:?}: {s:?}");
        out.push(t.ask().unwrap());
    }
    // The spread between replicates changes the model, so the asks differ.
    assert_ne!(out[0], out[1]);
}
