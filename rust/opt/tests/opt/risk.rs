//! Objectives over the episode distribution and safe exploration, on
//! synthetic functions whose quantile and failure region are known.

use hetbo_opt::{
    aim, BoConfig, BoTuner, DimSpec, Handling, NoiseConfig, Objective, Risk, Safety, Source, Space,
    Tuner, TunerConfig, TunerEvent,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::atomic::{AtomicUsize, Ordering};

fn line() -> Space {
    Space::new(vec![DimSpec::linear("x", 0.0, 1.0)]).unwrap()
}

/// One episode's return: mean −(x − 0.7)², standard deviation 0.05 + 0.6x.
/// Its 0.1-quantile f − 1.2816·s peaks at x = 0.7 − 0.6·1.2816/2 ≈ 0.315,
/// far from the mean's peak at 0.7.
fn episode(x: f64, rng: &mut ChaCha8Rng) -> f64 {
    let e: f64 = StandardNormal.sample(rng);
    -(x - 0.7).powi(2) + (0.05 + 0.6 * x) * e
}

fn true_quantile(x: f64) -> f64 {
    -(x - 0.7).powi(2) - 1.2815515655446004 * (0.05 + 0.6 * x)
}

fn hetero(seed: u64) -> BoConfig {
    BoConfig {
        seed,
        start: Some(vec![0.05]),
        noise: NoiseConfig::Poly {
            degree: 2,
            total: false,
        },
        raw_samples: 256,
        gp_restarts: 2,
        ..BoConfig::default()
    }
}

fn bo_tuner(cfg: &BoConfig) -> BoTuner {
    BoTuner::new(line(), cfg.options(&line()).unwrap()).unwrap()
}

#[test]
fn the_quantile_of_a_heteroscedastic_function_is_recovered_by_the_noise_model() {
    let q = Risk {
        objective: Objective::Quantile { q: 0.1 },
        safety: None,
    };
    let mut t = bo_tuner(&hetero(1));
    let taken = t.set_risk(&q).unwrap();
    assert!(taken.objective, "BO-hetero models the quantile");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for i in 0..16 {
        let x = i as f64 / 15.0;
        let ys: Vec<f64> = (0..8).map(|_| episode(x, &mut rng)).collect();
        t.tell_replicates(&[x], &ys).unwrap();
    }
    let mut err = 0.0;
    let mut worst: f64 = 0.0;
    for i in 0..=36 {
        let x = i as f64 / 40.0;
        let d = (t.predict_objective(&[x]).unwrap() - true_quantile(x)).abs();
        err += d / 37.0;
        worst = worst.max(d);
    }
    // On [0, 0.9] the quantile spans [−0.80, −0.45]; a constant noise
    // model would be off by up to 1.28·0.3 ≈ 0.38 at the ends. Measured:
    // mean error 0.03, worst 0.11 at x = 0.9; at x = 1, the edge of the
    // data, the shrunk noise features fall short (−0.70 for −0.92).
    eprintln!("predicted 0.1-quantile on [0, 0.9]: mean error {err:.3}, worst {worst:.3}");
    assert!(err < 0.05, "mean error of the predicted 0.1-quantile {err}");
    assert!(worst < 0.12, "worst error {worst}");
}

fn true_cvar(x: f64) -> f64 {
    // The normal's CVaR at 0.1: f − φ(Φ⁻¹(0.1))/0.1 · s.
    -(x - 0.7).powi(2) - 1.7549833193248672 * (0.05 + 0.6 * x)
}

#[test]
fn the_cvar_is_recovered_by_the_noise_model_better_than_by_the_episodes() {
    let c = Risk {
        objective: Objective::Cvar { alpha: 0.1 },
        safety: None,
    };
    let mut t = bo_tuner(&hetero(1));
    assert!(
        t.set_risk(&c).unwrap().objective,
        "BO-hetero models the CVaR"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Each point's own estimate from its n_r episodes, as a model-free
    // tuner sees it (the first 5 of the 8 told to the model: the risk
    // benchmark's n_r).
    let (mut own5, mut own8) = (0.0, 0.0);
    for i in 0..16 {
        let x = i as f64 / 15.0;
        let ys: Vec<f64> = (0..8).map(|_| episode(x, &mut rng)).collect();
        own5 += (c.objective.empirical(&ys[..5]).unwrap() - true_cvar(x)).abs() / 16.0;
        own8 += (c.objective.empirical(&ys).unwrap() - true_cvar(x)).abs() / 16.0;
        t.tell_replicates(&[x], &ys).unwrap();
    }
    let mut model = 0.0;
    let mut at_points = 0.0;
    for i in 0..=36 {
        let x = i as f64 / 40.0;
        model += (t.predict_objective(&[x]).unwrap() - true_cvar(x)).abs() / 37.0;
    }
    for i in 0..16 {
        let x = i as f64 / 15.0;
        at_points += (t.predict_objective(&[x]).unwrap() - true_cvar(x)).abs() / 16.0;
    }
    eprintln!(
        "CVaR(0.1) mean error: model {model:.3} on [0, 0.9], {at_points:.3} at the 16 points; \
         each point's own episodes {own5:.3} (5), {own8:.3} (8)"
    );
    assert!(model < 0.06, "mean error of the predicted CVaR {model}");
    assert!(
        at_points < own5 / 2.0 && at_points < own8,
        "the model's CVaR at the points ({at_points}) should beat their own episodes' \
         ({own5} of 5, {own8} of 8)"
    );
}

/// Runs `budget` points of `n_r` episodes; returns the recommendation.
fn run(tuner: &mut dyn Tuner, budget: usize, n_r: usize, seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..budget {
        let x = tuner.ask().unwrap();
        let ys: Vec<f64> = (0..n_r).map(|_| episode(x[0], &mut rng)).collect();
        tuner.tell_replicates(&x, &ys).unwrap();
    }
    tuner.best().unwrap().x[0]
}

#[test]
fn bo_hetero_aims_at_the_quantile_and_the_default_at_the_mean() {
    let mut near_q = 0;
    let mut mean_x = 0.0;
    for seed in 0..6 {
        let cfg = TunerConfig::Bo(hetero(seed));
        let risk = Risk {
            objective: Objective::Quantile { q: 0.1 },
            safety: None,
        };
        let (mut t, h) = aim(cfg.build(line(), None).unwrap(), risk).unwrap();
        assert_eq!(h.objective, Handling::Modelled);
        let x = run(t.as_mut(), 20, 5, 100 + seed);
        near_q += usize::from((x - 0.315).abs() < 0.12);
        let mut m = cfg.build(line(), None).unwrap();
        let x = run(m.as_mut(), 20, 5, 100 + seed);
        mean_x += x;
    }
    assert!(
        near_q >= 5,
        "quantile recommendations near 0.315: {near_q} of 6"
    );
    // The mean's optimum is where the noise is loudest: its recommendations
    // scatter more, but to the right of the quantile's.
    assert!(
        mean_x / 6.0 > 0.55,
        "mean recommendations average {}",
        mean_x / 6.0
    );
}

#[test]
fn tuners_without_a_noise_model_are_told_the_empirical_statistic() {
    let risk = Risk {
        objective: Objective::Quantile { q: 0.1 },
        safety: Some(Safety {
            min_return: -1.0,
            probability: 0.1,
        }),
    };
    let homo = TunerConfig::Bo(BoConfig {
        noise: NoiseConfig::Homo,
        ..hetero(3)
    });
    let (_, h) = aim(homo.build(line(), None).unwrap(), risk).unwrap();
    assert_eq!(h.objective, Handling::Empirical);
    assert_eq!(h.safety, Handling::Modelled);
    let random: TunerConfig =
        serde_json::from_str(r#"{"kind": "random", "seed": 2, "start": [0.5]}"#).unwrap();
    let (mut t, h) = aim(random.build(line(), None).unwrap(), risk).unwrap();
    assert_eq!(
        (h.objective, h.safety),
        (Handling::Empirical, Handling::NotApplied)
    );
    let x = t.ask().unwrap();
    t.tell_replicates(&x, &[3.0, -1.0, 7.5, 0.25, 2.0]).unwrap();
    // np.quantile([3, -1, 7.5, 0.25, 2], 0.1) = -0.5
    assert_eq!(t.best().unwrap().value, -0.5);
    // A neutral risk leaves the tuner as it is.
    let (_, h) = aim(random.build(line(), None).unwrap(), Risk::default()).unwrap();
    assert_eq!(
        (h.objective, h.safety),
        (Handling::NotAsked, Handling::NotAsked)
    );
}

#[test]
fn safety_without_a_start_point_is_refused_with_the_reason() {
    let cfg = TunerConfig::Bo(BoConfig {
        start: None,
        ..hetero(1)
    });
    let risk = Risk {
        objective: Objective::Mean,
        safety: Some(Safety {
            min_return: -1.0,
            probability: 0.1,
        }),
    };
    let e = aim(cfg.build(line(), None).unwrap(), risk)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("safety") && e.contains("start"), "{e}");
}

/// A plane rising towards the corner (1, 1) whose episodes spread more and
/// more on the way: mean 1 + x₀ + x₁, standard deviation
/// 0.05 + 3·(x₀ + x₁ − 1)₊². With failures below 0.5 and p = 0.1, the
/// settings past x₀ + x₁ ≈ 1.78 fail more often than allowed, and the
/// mean's optimum is among them.
fn spread(x: &[f64]) -> (f64, f64) {
    let a = x[0] + x[1];
    (1.0 + a, 0.05 + 3.0 * (a - 1.0).max(0.0).powi(2))
}

/// A plane rising towards a cliff: x₀ + x₁ > 1.4 fails (return −5).
fn cliff(x: &[f64]) -> (f64, f64) {
    if x[0] + x[1] > 1.4 {
        (-5.0, 0.3)
    } else {
        (x[0] + x[1], 0.1)
    }
}

/// Asks kept near a point seen safe, over every `safe_runs` call.
static SAFE_ASKS: AtomicUsize = AtomicUsize::new(0);

/// Over `seeds` runs on `task` (mean and sd of an episode): the share of
/// proposals after the start whose true failure probability exceeds
/// `safety`'s, the share where it exceeds twice that, and the share of
/// tuning episodes that failed.
fn safe_runs(
    task: fn(&[f64]) -> (f64, f64),
    safety: Safety,
    on: bool,
    seeds: u64,
) -> (f64, f64, f64) {
    let space = Space::new(vec![
        DimSpec::linear("a", 0.0, 1.0),
        DimSpec::linear("b", 0.0, 1.0),
    ])
    .unwrap();
    let (mut unsafe_asks, mut very, mut asked, mut failed, mut episodes) = (0, 0, 0, 0, 0);
    for seed in 0..seeds {
        let cfg = TunerConfig::Bo(BoConfig {
            seed,
            start: Some(vec![0.2, 0.2]),
            raw_samples: 256,
            gp_restarts: 2,
            ..BoConfig::default()
        });
        let risk = Risk {
            objective: Objective::Mean,
            safety: on.then_some(safety),
        };
        let (mut t, _) = aim(cfg.build(space.clone(), None).unwrap(), risk).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        for i in 0..20 {
            let x = t.ask().unwrap();
            // An ask the safety rule kept near a point seen safe says so in
            // its source, and only such an ask.
            let kept = t
                .take_events()
                .iter()
                .any(|e| matches!(e, TunerEvent::NoSafePoint { .. }));
            assert_eq!(kept, t.last_source() == Source::Safe, "seed {seed} ask {i}");
            SAFE_ASKS.fetch_add(usize::from(kept), Ordering::Relaxed);
            let (m, sd) = task(&x);
            if i > 0 {
                asked += 1;
                let p_true = hetbo_opt::acq::norm_cdf((safety.min_return - m) / sd);
                unsafe_asks += usize::from(p_true > safety.probability);
                very += usize::from(p_true > 2.0 * safety.probability);
            }
            let ys: Vec<f64> = (0..3)
                .map(|_| {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    m + sd * e
                })
                .collect();
            failed += safety.failures(&ys);
            episodes += ys.len();
            t.tell_replicates(&x, &ys).unwrap();
        }
        let _ = rng.random::<f64>();
    }
    let n = asked as f64;
    (
        unsafe_asks as f64 / n,
        very as f64 / n,
        failed as f64 / episodes as f64,
    )
}

#[test]
fn safe_exploration_keeps_out_of_settings_predicted_to_fail() {
    let safety = Safety {
        min_return: 0.5,
        probability: 0.1,
    };
    let free = safe_runs(spread, safety, false, 8);
    let safe = safe_runs(spread, safety, true, 8);
    eprintln!(
        "without safety {free:?}, with {safe:?}; asks kept near a safe point: {}",
        SAFE_ASKS.load(Ordering::Relaxed)
    );
    // Without safety BO climbs into the loud corner. With it, it climbs to
    // the edge of what the model predicts safe: proposals just past the
    // true edge (failure probability 0.1–0.2, where the model's σ_ν is a
    // little off) remain, proposals well inside the failure region do not.
    assert!(
        free.1 > 0.2,
        "without safety {} of proposals had P(fail) > 0.2",
        free.1
    );
    assert!(
        safe.1 <= 0.02,
        "with safety {} of proposals had P(fail) > 0.2",
        safe.1
    );
    // Measured: P(fail) > 0.1 for 43 % of proposals without, 30 % with;
    // failed episodes 9.0 % without, 5.6 % with.
    assert!(
        safe.0 < free.0,
        "P(fail) > 0.1: {} with safety, {} without",
        safe.0,
        free.0
    );
    assert!(
        safe.2 < 0.75 * free.2,
        "failed episodes {} with safety, {} without",
        safe.2,
        free.2
    );
}

#[test]
fn safe_exploration_probes_a_cliff_less_often() {
    // A cliff breaks the model's smoothness: the first probe across it
    // cannot be predicted. Safety still cuts the failed episodes.
    let safety = Safety {
        min_return: -1.0,
        probability: 0.1,
    };
    let free = safe_runs(cliff, safety, false, 8);
    let safe = safe_runs(cliff, safety, true, 8);
    eprintln!("without safety {free:?}, with {safe:?}");
    assert!(
        safe.2 < 0.8 * free.2,
        "failed episodes {} with safety, {} without",
        safe.2,
        free.2
    );
}

#[test]
fn a_quantile_recommends_only_points_with_the_episodes_it_needs() {
    let risk = Risk {
        objective: Objective::Quantile { q: 0.1 },
        safety: None,
    };
    let mut t = bo_tuner(&hetero(3));
    t.set_risk(&risk).unwrap();
    // One return has no 10 % quantile: nothing to recommend by it.
    t.tell(&[0.5], 10.0).unwrap();
    assert!(t.best().is_none(), "{:?}", t.best());
    // With a second point a GP can be fitted, and the model ranks them.
    t.tell_replicates(&[0.2], &[1.0, 2.0, 3.0]).unwrap();
    assert!(t.best().is_some_and(|b| b.by_model));
}
