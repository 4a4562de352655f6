//! Tuner behaviour: determinism and journal replay, bounds, integer
//! dimensions, grid enumeration, convergence, config validation.

use hetbo_opt::{
    BoConfig, CmaEs, CmaEsConfig, CmaEsOptions, DimSpec, GridConfig, GridSearch, NoiseConfig,
    OptError, RandomConfig, Space, Tuner, TunerConfig,
};

fn space2() -> Space {
    Space::new(vec![
        DimSpec::linear("lambda", 0.0, 1.2),
        DimSpec::log("sigma", 0.01, 3.0),
    ])
    .unwrap()
}

fn objective(x: &[f64]) -> f64 {
    let a = x[0] / 1.2 - 0.6;
    let b = (x[1] / 0.01).ln() / 300f64.ln() - 0.4;
    10.0 - 20.0 * (a * a + b * b) + (7.0 * x[0]).sin()
}

fn small_bo(noise: NoiseConfig, seed: u64) -> TunerConfig {
    TunerConfig::Bo(BoConfig {
        seed,
        noise,
        n_init: Some(4),
        raw_samples: 256,
        gp_restarts: 2,
        start: Some(vec![0.1, 0.05]),
        ..BoConfig::default()
    })
}

fn configs() -> Vec<TunerConfig> {
    vec![
        small_bo(NoiseConfig::Homo, 3),
        small_bo(
            NoiseConfig::Poly {
                degree: 2,
                total: false,
            },
            4,
        ),
        TunerConfig::Bo(BoConfig {
            input_warp: hetbo_opt::InputWarpConfig::Kumaraswamy,
            ..match small_bo(NoiseConfig::Homo, 7) {
                TunerConfig::Bo(b) => b,
                _ => unreachable!(),
            }
        }),
        TunerConfig::Cmaes(CmaEsConfig {
            seed: 5,
            start: Some(vec![0.1, 0.05]),
            sigma0: 0.3,
            population: Some(3),
        }),
        TunerConfig::Random(RandomConfig {
            seed: 6,
            start: Some(vec![0.1, 0.05]),
        }),
        TunerConfig::Grid(GridConfig {
            points: vec![4],
            start: Some(vec![0.1, 0.05]),
        }),
    ]
}

/// Deterministic pseudo-noise so the replay sees identical y values.
fn noisy(x: &[f64], i: usize) -> f64 {
    objective(x) + 0.3 * ((i as f64 * 12.9898).sin() * 43758.5453).fract()
}

#[test]
fn same_seed_same_tells_same_asks_and_journal_replay_resumes() {
    for cfg in configs() {
        let space = space2();
        let mut a = cfg.build(space.clone(), None).unwrap();
        let mut journal = Vec::new();
        for i in 0..14 {
            let x = a.ask().unwrap();
            let y = noisy(&x, i);
            a.tell(&x, y).unwrap();
            journal.push((x, y));
        }
        assert_eq!(
            journal[0].0,
            vec![0.1, 0.05],
            "{}: start point first",
            a.name()
        );
        // A run killed after 9 evaluations, resumed by replaying the journal.
        let mut b = cfg.build(space.clone(), None).unwrap();
        for (x, y) in &journal[..9] {
            let asked = b.ask().unwrap();
            assert_eq!(&asked, x, "{}: replayed ask differs", b.name());
            b.tell(x, *y).unwrap();
        }
        for (i, (x, y)) in journal.iter().enumerate().skip(9) {
            let asked = b.ask().unwrap();
            assert_eq!(&asked, x, "{}: resumed ask {i} differs", b.name());
            b.tell(x, *y).unwrap();
        }
        assert_eq!(a.best(), b.best(), "{}", a.name());
        assert_eq!(b.n_told(), 14);
        // A different seed gives a different sequence (grid has no seed).
        if cfg.grid().is_none() {
            let cfg2 = cfg.for_trial(1000, Some(vec![0.1, 0.05]));
            let mut c = cfg2.build(space, None).unwrap();
            let mut differs = false;
            for (i, (x, y)) in journal.iter().enumerate() {
                let asked = c.ask().unwrap();
                differs |= &asked != x;
                c.tell(&asked, if &asked == x { *y } else { noisy(&asked, i) })
                    .unwrap();
            }
            assert!(differs, "{}: another seed gave identical asks", a.name());
        }
    }
}

#[test]
fn asks_respect_bounds_and_integer_dims() {
    let space = Space::new(vec![
        DimSpec::linear("lambda", 1e-10, 1.2),
        DimSpec::linear("horizon", 5.0, 30.0).integer(),
        DimSpec::log("rollouts", 10.0, 500.0).integer(),
    ])
    .unwrap();
    let f = |x: &[f64]| {
        -(x[0] - 0.7).powi(2) - ((x[1] - 12.0) / 25.0).powi(2) - ((x[2] / 100.0).ln()).powi(2)
    };
    let mut cfgs = vec![
        TunerConfig::Bo(BoConfig {
            n_init: Some(4),
            raw_samples: 256,
            gp_restarts: 1,
            ..BoConfig::default()
        }),
        TunerConfig::Cmaes(CmaEsConfig {
            seed: 1,
            start: None,
            sigma0: 2.0,
            population: Some(2),
        }),
        TunerConfig::Random(RandomConfig::default()),
        TunerConfig::Grid(GridConfig {
            points: vec![3, 4, 3],
            start: None,
        }),
    ];
    for cfg in cfgs.drain(..) {
        let mut t = cfg.build(space.clone(), None).unwrap();
        for _ in 0..20 {
            let x = match t.ask() {
                Ok(x) => x,
                Err(OptError::Exhausted(36)) => break,
                Err(e) => panic!("{}: {e}", t.name()),
            };
            space.check(&x).unwrap();
            assert_eq!(x[1].fract(), 0.0, "{}", t.name());
            assert_eq!(x[2].fract(), 0.0, "{}", t.name());
            t.tell(&x, f(&x)).unwrap();
        }
    }
}

#[test]
fn grid_enumerates_exactly() {
    let space = Space::new(vec![
        DimSpec::linear("a", 0.0, 1.0),
        DimSpec::log("b", 1.0, 100.0),
        DimSpec::linear("t", 1.0, 3.0).integer(),
    ])
    .unwrap();
    let mut g = GridSearch::new(space, &[3, 3, 5], None).unwrap();
    // integer dim: 5 evenly spaced values on [1, 3] round to 1, 2, 2, 3, 3 → {1, 2, 3}
    assert_eq!(g.values()[2], vec![1.0, 2.0, 3.0]);
    assert_eq!(g.len(), 27);
    let mut got = Vec::new();
    loop {
        match g.ask() {
            Ok(x) => got.push(x),
            Err(OptError::Exhausted(27)) => break,
            Err(e) => panic!("{e}"),
        }
    }
    let mut want = Vec::new();
    for a in [0.0, 0.5, 1.0] {
        for b in [1.0, 10.0, 100.0] {
            for t in [1.0, 2.0, 3.0] {
                want.push(vec![a, b, t]);
            }
        }
    }
    assert_eq!(got.len(), 27);
    for (g, w) in got.iter().zip(&want) {
        for (p, q) in g.iter().zip(w) {
            assert!((p - q).abs() < 1e-12 * q.abs().max(1.0), "{g:?} vs {w:?}");
        }
    }
}

fn cmaes_run(
    space: Space,
    f: impl Fn(&[f64]) -> f64,
    pop: usize,
    sigma0: f64,
    evals: usize,
    seed: u64,
) -> (Vec<f64>, CmaEs) {
    let mut t = CmaEs::new(
        space,
        CmaEsOptions {
            sigma0,
            population: pop,
            seed,
            start: None,
        },
    )
    .unwrap();
    for _ in 0..evals {
        let x = t.ask().unwrap();
        let y = f(&x);
        t.tell(&x, y).unwrap();
    }
    (t.best().unwrap().x, t)
}

#[test]
fn cmaes_converges_on_sphere_and_rosenbrock_in_bounds() {
    let c = [1.0, -2.0, 0.5, 3.0, -4.0];
    let dims: Vec<DimSpec> = (0..5)
        .map(|i| DimSpec::linear(format!("x{i}"), -5.0, 5.0))
        .collect();
    let sphere = |x: &[f64]| -x.iter().zip(&c).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
    for (pop, seed) in [(10, 1), (2, 2)] {
        let (best, t) = cmaes_run(
            Space::new(dims.clone()).unwrap(),
            sphere,
            pop,
            0.3,
            3000,
            seed,
        );
        for (b, ci) in best.iter().zip(&c) {
            assert!(
                (b - ci).abs() < 1e-3,
                "pop {pop}: {best:?}, sigma {}",
                t.sigma()
            );
        }
    }
    // optimum outside the box on two coordinates: ends on the bound
    let c2 = [7.0, -9.0, 0.5];
    let d3: Vec<DimSpec> = (0..3)
        .map(|i| DimSpec::linear(format!("x{i}"), -5.0, 5.0))
        .collect();
    let (best, _) = cmaes_run(
        Space::new(d3).unwrap(),
        |x| -x.iter().zip(&c2).map(|(a, b)| (a - b).powi(2)).sum::<f64>(),
        6,
        0.3,
        2000,
        3,
    );
    assert!(
        best[0] > 4.99 && best[1] < -4.99 && (best[2] - 0.5).abs() < 1e-2,
        "{best:?}"
    );
    let rosen = |x: &[f64]| -(100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2));
    let sp = Space::new(vec![
        DimSpec::linear("a", -2.0, 2.0),
        DimSpec::linear("b", -2.0, 2.0),
    ])
    .unwrap();
    let (best, _) = cmaes_run(sp, rosen, 6, 0.3, 3000, 4);
    assert!(
        (best[0] - 1.0).abs() < 1e-3 && (best[1] - 1.0).abs() < 2e-3,
        "{best:?}"
    );
}

fn bo_run(cfg: BoConfig, space: Space, f: impl Fn(&[f64]) -> f64, n: usize) -> Vec<f64> {
    let mut t = TunerConfig::Bo(cfg).build(space, None).unwrap();
    for _ in 0..n {
        let x = t.ask().unwrap();
        let y = f(&x);
        t.tell(&x, y).unwrap();
    }
    t.best().unwrap().x
}

#[test]
fn bo_finds_the_optimum_of_smooth_functions() {
    // 1-D: global bump at 0.65, a lower one at 0.2.
    let f1 = |x: &[f64]| {
        (-(x[0] - 0.65f64).powi(2) / 0.02).exp() + 0.6 * (-(x[0] - 0.2f64).powi(2) / 0.01).exp()
    };
    let s1 = Space::new(vec![DimSpec::linear("x", 0.0, 1.0)]).unwrap();
    for noise in [
        NoiseConfig::Homo,
        NoiseConfig::Poly {
            degree: 2,
            total: false,
        },
    ] {
        let cfg = BoConfig {
            seed: 1,
            noise: noise.clone(),
            refit: true,
            ..BoConfig::default()
        };
        let best = bo_run(cfg, s1.clone(), f1, 15);
        assert!((best[0] - 0.65).abs() < 0.02, "{noise:?}: {best:?}");
    }
    // 2-D: bump at (0.7, 0.3) with a second one at (0.2, 0.8), one log dim.
    let s2 = Space::new(vec![
        DimSpec::linear("a", 0.0, 1.0),
        DimSpec::log("b", 0.01, 1.0),
    ])
    .unwrap();
    let f2 = |x: &[f64]| {
        let b = (x[1] / 0.01).ln() / 100f64.ln();
        (-((x[0] - 0.7).powi(2) + (b - 0.3).powi(2)) / 0.05).exp()
            + 0.7 * (-((x[0] - 0.2).powi(2) + (b - 0.8).powi(2)) / 0.02).exp()
    };
    for acq in [
        hetbo_opt::Acquisition::Ucb { kappa: 1.2 },
        hetbo_opt::Acquisition::LogEi { xi: 0.0 },
    ] {
        let cfg = BoConfig {
            seed: 2,
            acquisition: acq,
            refit: true,
            ..BoConfig::default()
        };
        let best = bo_run(cfg, s2.clone(), f2, 30);
        let b = (best[1] / 0.01).ln() / 100f64.ln();
        assert!(
            (best[0] - 0.7).abs() < 0.05 && (b - 0.3).abs() < 0.05,
            "{acq:?}: {best:?}"
        );
    }
}

/// A narrow ridge squeezed against the lower bound (as MPPI's good σ_ε
/// beside σ_ε = 0): with `input_warp`, the GP learns a warp that stretches
/// that end (a < 1) and BO finds the ridge.
#[test]
fn bo_with_an_input_warp_finds_a_ridge_beside_the_bound() {
    let space = Space::new(vec![DimSpec::linear("x", 0.0, 1.0)]).unwrap();
    // Peak at x = 0.45⁴ ≈ 0.041, half a unit down at x ≈ 0.022 and 0.066.
    let f = |x: &[f64]| 2.0 * (-(x[0].powf(0.25) - 0.45).powi(2) / 0.005).exp() - x[0];
    for seed in 0..3 {
        let cfg = BoConfig {
            seed,
            noise: NoiseConfig::Homo,
            input_warp: hetbo_opt::InputWarpConfig::Kumaraswamy,
            start: Some(vec![0.5]),
            ..BoConfig::default()
        };
        let mut t = hetbo_opt::BoTuner::new(space.clone(), cfg.options(&space).unwrap()).unwrap();
        for _ in 0..20 {
            let x = t.ask().unwrap();
            t.tell(&x, f(&x)).unwrap();
        }
        let best = t.best().unwrap().x;
        assert!(
            (best[0].powf(0.25) - 0.45).abs() < 0.05,
            "seed {seed}: {best:?}"
        );
        let w = t
            .hyper()
            .and_then(|h| h.input_warp.clone())
            .expect("a learnt warp");
        assert!(w.a[0] < 1.0, "seed {seed}: {w:?}");
    }
}

/// The default input warp (`auto`) is on for the mean objective and off
/// for a quantile objective or an enforced safety bound; the explicit
/// settings hold whatever the risk.
#[test]
fn the_default_input_warp_follows_the_objective() {
    use hetbo_opt::{InputWarpConfig, Objective, Risk, Safety};
    let space = space2();
    let tuner = |w: InputWarpConfig, risk: Option<Risk>| {
        let cfg = BoConfig {
            input_warp: w,
            start: Some(vec![0.1, 0.05]),
            ..BoConfig::default()
        };
        let mut t = hetbo_opt::BoTuner::new(space.clone(), cfg.options(&space).unwrap()).unwrap();
        if let Some(r) = risk {
            t.set_risk(&r).unwrap();
        }
        t.input_warp_on()
    };
    let quantile = Risk {
        objective: Objective::Quantile { q: 0.1 },
        safety: None,
    };
    let safe = Risk {
        objective: Objective::Mean,
        safety: Some(Safety {
            min_return: 0.0,
            probability: 0.1,
        }),
    };
    assert_eq!(BoConfig::default().input_warp, InputWarpConfig::Auto);
    assert!(tuner(InputWarpConfig::Auto, None));
    assert!(!tuner(InputWarpConfig::Auto, Some(quantile)));
    assert!(!tuner(InputWarpConfig::Auto, Some(safe)));
    assert!(tuner(InputWarpConfig::Kumaraswamy, Some(quantile)));
    assert!(!tuner(InputWarpConfig::None, None));
}

#[test]
fn bo_batch_asks_are_distinct_and_in_bounds() {
    let space = space2();
    let mut t = small_bo(NoiseConfig::Homo, 9)
        .build(space.clone(), None)
        .unwrap();
    for i in 0..6 {
        let x = t.ask().unwrap();
        t.tell(&x, noisy(&x, i)).unwrap();
    }
    let batch = t.ask_batch(4).unwrap();
    for (i, x) in batch.iter().enumerate() {
        space.check(x).unwrap();
        for y in &batch[..i] {
            assert!(
                x.iter().zip(y).any(|(a, b)| (a - b).abs() > 1e-6),
                "{batch:?}"
            );
        }
    }
    for (i, x) in batch.iter().enumerate() {
        t.tell(x, noisy(x, 10 + i)).unwrap();
    }
    assert_eq!(t.n_told(), 10);
}

#[test]
fn invalid_configs_and_inputs_are_errors() {
    let s = space2();
    let bad_bo = |f: fn(&mut BoConfig)| {
        let mut c = BoConfig::default();
        f(&mut c);
        TunerConfig::Bo(c)
            .build(space2(), None)
            .err()
            .map(|e| e.to_string())
    };
    assert!(bad_bo(|c| c.n_init = Some(0)).unwrap().contains("n_init"));
    assert!(
        bad_bo(|c| c.acquisition = hetbo_opt::Acquisition::Ucb { kappa: -1.0 })
            .unwrap()
            .contains("kappa")
    );
    assert!(
        bad_bo(|c| c.acquisition = hetbo_opt::Acquisition::LogEi { xi: f64::NAN })
            .unwrap()
            .contains("xi")
    );
    assert!(bad_bo(|c| c.noise = NoiseConfig::Poly {
        degree: 0,
        total: false
    })
    .unwrap()
    .contains("degree"));
    assert!(
        bad_bo(|c| c.noise = NoiseConfig::Custom { dim: 3, map: None })
            .unwrap()
            .contains("feature map")
    );
    assert!(bad_bo(|c| c.raw_samples = 0)
        .unwrap()
        .contains("raw_samples"));
    assert!(bad_bo(|c| c.acq_restarts = 0)
        .unwrap()
        .contains("acq_restarts"));
    assert!(bad_bo(|c| c.start = Some(vec![5.0, 1.0]))
        .unwrap()
        .contains("lambda"));
    let e = TunerConfig::Cmaes(CmaEsConfig {
        seed: 0,
        start: None,
        sigma0: 0.0,
        population: Some(2),
    })
    .build(s.clone(), None);
    assert!(e.err().unwrap().to_string().contains("sigma0"));
    let e = TunerConfig::Cmaes(CmaEsConfig {
        seed: 0,
        start: None,
        sigma0: 0.3,
        population: Some(1),
    })
    .build(s.clone(), None);
    assert!(e.err().unwrap().to_string().contains("population"));
    let e = TunerConfig::Grid(GridConfig {
        points: vec![2, 2, 2],
        start: None,
    })
    .build(s.clone(), None);
    assert!(e.err().unwrap().to_string().contains("points"));
    let e = TunerConfig::Grid(GridConfig {
        points: vec![0],
        start: None,
    })
    .build(s.clone(), None);
    assert!(e.err().unwrap().to_string().contains("0 points"));
    let e = TunerConfig::Random(RandomConfig {
        seed: 0,
        start: Some(vec![0.5]),
    })
    .build(s.clone(), None);
    assert!(matches!(e.err().unwrap(), OptError::DimMismatch { .. }));
    // observations
    let mut t = TunerConfig::Random(RandomConfig::default())
        .build(s.clone(), None)
        .unwrap();
    let x = t.ask().unwrap();
    assert!(matches!(t.tell(&x, f64::NAN), Err(OptError::NonFiniteY(_))));
    assert!(matches!(
        t.tell(&[9.0, 0.1], 1.0),
        Err(OptError::OutOfBounds { .. })
    ));
}

#[test]
fn hyperparameters_fixed_after_first_fit_or_refit_or_prior() {
    let space = space2();
    let run = |refit: bool, prior: Option<hetbo_gp::Hyper>| {
        let cfg = BoConfig {
            seed: 1,
            n_init: Some(4),
            raw_samples: 128,
            refit,
            noise: NoiseConfig::Poly {
                degree: 2,
                total: false,
            },
            // A prior handed in as raw hyperparameters is on the returns' own scale.
            warp: hetbo_opt::WarpConfig::None,
            ..BoConfig::default()
        };
        let mut opts = cfg.options(&space).unwrap();
        opts.prior = prior;
        let mut t = hetbo_opt::BoTuner::new(space.clone(), opts).unwrap();
        let mut hs = Vec::new();
        for i in 0..14 {
            let x = t.ask().unwrap();
            t.tell(&x, noisy(&x, i)).unwrap();
            if let Some(h) = t.hyper() {
                hs.push(h.clone());
            }
        }
        assert_eq!(t.name(), "bo-hetero");
        hs
    };
    let kept = run(false, None);
    assert!(
        kept.len() >= 4 && kept.windows(2).all(|w| w[0] == w[1]),
        "θ changed with refit = false"
    );
    let refit = run(true, None);
    assert!(
        refit.windows(2).any(|w| w[0] != w[1]),
        "θ never changed with refit = true"
    );
    // a prior is used as given from the first ask on
    let prior = kept[0].clone();
    let with_prior = run(true, Some(prior.clone()));
    assert_eq!(with_prior.len(), 14);
    assert!(with_prior.iter().all(|h| *h == prior));
}

#[test]
fn configs_deserialise_and_reject_unknown_keys() {
    let c: TunerConfig = serde_json::from_str(
        r#"{"kind": "bo", "seed": 7, "noise": {"kind": "poly", "degree": 10},
            "acquisition": {"kind": "ucb", "kappa": 1.2}, "start": [0.1, 0.5]}"#,
    )
    .unwrap();
    let b = c.bo().expect("a BO config");
    assert_eq!(
        b.noise,
        NoiseConfig::Poly {
            degree: 10,
            total: false
        }
    );
    assert_eq!(b.n_init, None);
    assert_eq!(b.design_size(2), 5);
    // Refit every iteration, by MAP, learning from replicates.
    assert!(b.refit);
    assert_eq!(b.fit, hetbo_opt::FitConfig::default());
    assert!(matches!(
        b.fit,
        hetbo_opt::FitConfig::Map {
            shrinkage: true,
            ..
        }
    ));
    assert_eq!(b.noise_learning, hetbo_opt::NoiseLearningConfig::Replicates);
    // One default per setting: `{"kind": "bo"}` is BoConfig::default(),
    // the configuration a script's `bo{}` gets too.
    let c: TunerConfig = serde_json::from_str(r#"{"kind": "bo"}"#).unwrap();
    assert_eq!(c, TunerConfig::Bo(BoConfig::default()));
    assert_eq!(c.bo().unwrap().noise, NoiseConfig::default_hetero());
    let c: TunerConfig = serde_json::from_str(r#"{"kind": "cmaes", "sigma0": 0.5}"#).unwrap();
    assert_eq!(
        c,
        TunerConfig::Cmaes(CmaEsConfig {
            seed: 0,
            start: None,
            sigma0: 0.5,
            population: None
        })
    );
    // Hansen's and pycma's default population, 4 + ⌊3 ln d⌋.
    let pops: Vec<usize> = (1..=7).map(hetbo_opt::default_population).collect();
    assert_eq!(pops, [4, 6, 7, 8, 8, 9, 9]);
    for bad in [
        r#"{"kind": "bo", "kapa": 1.2}"#,
        r#"{"kind": "cmaes", "sigma": 0.5}"#,
        r#"{"kind": "grid"}"#,
        r#"{"kind": "bo", "noise": {"kind": "poly", "deg": 3}}"#,
        r#"{"kind": "annealing"}"#,
    ] {
        assert!(serde_json::from_str::<TunerConfig>(bad).is_err(), "{bad}");
    }
    let d: DimSpec =
        serde_json::from_str(r#"{"name": "horizon", "lo": 5, "hi": 30, "integer": true}"#).unwrap();
    assert!(d.integer);
    assert!(
        serde_json::from_str::<DimSpec>(r#"{"name": "h", "lo": 5, "hi": 30, "log": true}"#)
            .is_err()
    );
}

/// Bad observations for BO: non-finite y is refused naming the value;
/// duplicate points, constant returns and too few points for the noise
/// model's parameters never panic — an ask gives a valid point (the design
/// goes on until the model is identifiable) or a clear error.
#[test]
fn bo_bad_observations_are_errors_or_handled() {
    for noise in [
        NoiseConfig::Homo,
        NoiseConfig::Poly {
            degree: 2,
            total: false,
        },
    ] {
        let mut t = small_bo(noise.clone(), 9).build(space2(), None).unwrap();
        let x = t.ask().unwrap();
        for y in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(matches!(t.tell(&x, y), Err(OptError::NonFiniteY(_))));
        }
        assert_eq!(t.n_told(), 0);
        // The same point told again and again, with the same return.
        for _ in 0..12 {
            t.tell(&x, 3.0).unwrap();
        }
        let s = space2();
        for _ in 0..3 {
            let a = t.ask().unwrap();
            assert!(s.to_unit(&a).is_ok(), "{noise:?}: ask {a:?} out of bounds");
            t.tell(&a, 3.0).unwrap();
        }
        // Duplicates with different returns (replicates) next to a few points.
        for i in 0..6 {
            t.tell(&x, 3.0 + i as f64).unwrap();
        }
        let a = t.ask().unwrap();
        assert!(s.to_unit(&a).is_ok());
        assert!(t.best().is_some());
    }
    // Degree-4 noise in 2-D has 14 features (17 parameters): with 3 points
    // BO keeps to the initial design instead of failing.
    let cfg = TunerConfig::Bo(BoConfig {
        seed: 1,
        noise: NoiseConfig::Poly {
            degree: 4,
            total: false,
        },
        n_init: Some(2),
        raw_samples: 64,
        ..BoConfig::default()
    });
    let mut t = cfg.build(space2(), None).unwrap();
    for _ in 0..3 {
        let a = t.ask().unwrap();
        t.tell(&a, objective(&a)).unwrap();
    }
    let a = t.ask().unwrap();
    assert!(space2().to_unit(&a).is_ok());
}

/// Beyond the paper's two dimensions the default grows: a design of
/// max(5, 2d) points and a lengthscale per dimension, so a cost weight and
/// λ need not share one scale. d = 2 keeps the paper's 5 points and SE.
#[test]
fn bo_defaults_grow_with_the_dimension() {
    use hetbo_gp::KernelKind;
    use hetbo_opt::KernelChoice;
    let b = BoConfig::default();
    let space = |d: usize| {
        Space::new(
            (0..d)
                .map(|i| DimSpec::linear(format!("x{i}"), 0.0, 1.0))
                .collect(),
        )
        .unwrap()
    };
    for (d, n, kernel) in [
        (1, 5, KernelKind::SeIso),
        (2, 5, KernelKind::SeIso),
        (3, 6, KernelKind::SeArd),
        (4, 8, KernelKind::SeArd),
        (6, 12, KernelKind::SeArd),
    ] {
        let o = b.options(&space(d)).unwrap();
        assert_eq!((o.n_init, o.kernel), (n, kernel), "d = {d}");
        assert_eq!(hetbo_opt::default_design_size(d), n);
        let r = b.resolved(d);
        assert_eq!(r.n_init, Some(n));
        assert_ne!(r.kernel, KernelChoice::Auto);
    }
    // What a user sets wins in any dimension.
    let set = BoConfig {
        n_init: Some(7),
        kernel: KernelChoice::Se,
        ..BoConfig::default()
    };
    let o = set.options(&space(6)).unwrap();
    assert_eq!((o.n_init, o.kernel), (7, KernelKind::SeIso));
    // The paper's preset names its kernel, so it stays SE in any dimension.
    assert_eq!(BoConfig::paper().kernel.resolve(6), KernelChoice::Se);
}
