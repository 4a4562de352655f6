//! Synthetic heteroscedastic regret benchmark shaped like MPPI's response:
//! the noise standard deviation grows along the first parameter (like the
//! temperature λ, paper Fig. 2), the best mean sits in the noisy half and a
//! lower local optimum in the quiet half.
//!
//! `cargo run -p hetbo-opt --release --example regret [-- SEEDS [BUDGET]]`
//!
//! Each method gets the same budget of single-episode evaluations
//! (n_r = 1) and starts from the same predefined point (§V-D). Simple
//! regret = f* − f(x̂) with f the *true mean* and x̂ the method's
//! recommendation (`Tuner::best`: for BO the evaluated point with the
//! highest posterior mean, for CMA-ES and random search the point with the
//! best observed y). A second table recommends the best observed y for
//! every method.

use hetbo_gp::{GpConfig, KernelKind};
use hetbo_opt::{
    fit_prior, BoConfig, BoTuner, CmaEsConfig, DimSpec, FitConfig, NoiseConfig, RandomConfig,
    Space, Tuner, TunerConfig,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// True mean on the unit square/interval.
fn mean(x: &[f64]) -> f64 {
    let g = |c: &[f64], w: f64| -> f64 {
        let r2: f64 = x.iter().zip(c).map(|(a, b)| (a - b) * (a - b)).sum();
        (-r2 / (2.0 * w * w)).exp()
    };
    if x.len() == 1 {
        100.0 * g(&[0.72], 0.08) + 70.0 * g(&[0.25], 0.12)
    } else {
        100.0 * g(&[0.72, 0.4], 0.12) + 70.0 * g(&[0.25, 0.7], 0.15)
    }
}

/// Noise standard deviation of one episode: grows with the first coordinate.
fn noise_sd(x: &[f64]) -> f64 {
    2.0 + 30.0 * x[0] * x[0]
}

fn observe(x: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    mean(x) + noise_sd(x) * z
}

fn f_star(d: usize) -> f64 {
    let k = if d == 1 { 20001 } else { 801 };
    let mut best = f64::NEG_INFINITY;
    if d == 1 {
        for i in 0..k {
            best = best.max(mean(&[i as f64 / (k - 1) as f64]));
        }
    } else {
        for i in 0..k {
            for j in 0..k {
                best = best.max(mean(&[
                    i as f64 / (k - 1) as f64,
                    j as f64 / (k - 1) as f64,
                ]));
            }
        }
    }
    best
}

fn space(d: usize) -> Space {
    let names = ["lambda", "sigma"];
    Space::new(
        (0..d)
            .map(|i| DimSpec::linear(names[i], 0.0, 1.0))
            .collect(),
    )
    .unwrap()
}

/// Preliminary grid-search data: `per_dim` points per dimension, `reps` episodes each.
fn grid_data(d: usize, rng: &mut ChaCha8Rng) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (per_dim, reps) = if d == 1 { (10, 4) } else { (6, 3) };
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let pts: Vec<Vec<f64>> = if d == 1 {
        (0..per_dim)
            .map(|i| vec![i as f64 / (per_dim - 1) as f64])
            .collect()
    } else {
        (0..per_dim * per_dim)
            .map(|k| {
                vec![
                    (k / per_dim) as f64 / (per_dim - 1) as f64,
                    (k % per_dim) as f64 / (per_dim - 1) as f64,
                ]
            })
            .collect()
    };
    for p in pts {
        for _ in 0..reps {
            ys.push(observe(&p, rng));
            xs.push(p.clone());
        }
    }
    (xs, ys)
}

#[derive(Clone, Copy, PartialEq)]
enum Method {
    BoHeteroOnline,
    BoHeteroMap,
    BoHomoOnline,
    BoHeteroPrior,
    BoHomoPrior,
    Cmaes,
    Random,
}

impl Method {
    fn label(self) -> &'static str {
        match self {
            Method::BoHeteroOnline => "BO-hetero (poly-2 noise, refit each step)",
            Method::BoHeteroMap => "BO-hetero (poly-2 noise, MAP refit each step, β sd 0.5)",
            Method::BoHomoOnline => "BO-homo (refit each step)",
            Method::BoHeteroPrior => "BO-hetero (noise = prior from grid data, fixed)",
            Method::BoHomoPrior => "BO-homo (θ from grid data, fixed)",
            Method::Cmaes => "CMA-ES (σ0 = 0.3 of range, λ = 2)",
            Method::Random => "random search",
        }
    }
}

const METHODS: [Method; 7] = [
    Method::BoHeteroOnline,
    Method::BoHeteroMap,
    Method::BoHomoOnline,
    Method::BoHeteroPrior,
    Method::BoHomoPrior,
    Method::Cmaes,
    Method::Random,
];

fn build(m: Method, d: usize, seed: u64, start: Vec<f64>) -> Box<dyn Tuner> {
    let sp = space(d);
    let bo = |noise: NoiseConfig| BoConfig {
        seed,
        start: Some(start.clone()),
        n_init: 5,
        noise,
        refit: true,
        ..BoConfig::default()
    };
    match m {
        Method::BoHeteroOnline => TunerConfig::Bo(bo(NoiseConfig::Poly { degree: 2 }))
            .build(sp)
            .unwrap(),
        Method::BoHeteroMap => TunerConfig::Bo(BoConfig {
            fit: FitConfig::Map {
                log_sd: 1.5,
                beta_sd: 0.5,
                by_name: Vec::new(),
            },
            ..bo(NoiseConfig::Poly { degree: 2 })
        })
        .build(sp)
        .unwrap(),
        Method::BoHomoOnline => TunerConfig::Bo(bo(NoiseConfig::Homo)).build(sp).unwrap(),
        Method::BoHeteroPrior | Method::BoHomoPrior => {
            let noise = if m == Method::BoHeteroPrior {
                NoiseConfig::Poly { degree: 2 }
            } else {
                NoiseConfig::Homo
            };
            let cfg = bo(noise);
            let mut opts = cfg.options(&sp).unwrap();
            let mut prng = ChaCha8Rng::seed_from_u64(seed ^ 0xDA7A);
            let (xs, ys) = grid_data(d, &mut prng);
            let mut gcfg = GpConfig::new(KernelKind::SeIso, opts.noise.clone());
            gcfg.seed = seed;
            opts.prior = Some(fit_prior(&sp, &xs, &ys, &gcfg).unwrap());
            Box::new(BoTuner::new(sp, opts).unwrap())
        }
        Method::Cmaes => TunerConfig::Cmaes(CmaEsConfig {
            seed,
            start: Some(start),
            sigma0: 0.3,
            population: 2,
        })
        .build(sp)
        .unwrap(),
        Method::Random => TunerConfig::Random(RandomConfig {
            seed,
            start: Some(start),
        })
        .build(sp)
        .unwrap(),
    }
}

fn stats(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, (var / n).sqrt())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let budget: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(30);
    // regret[rule][dim][method] = per-seed regrets
    let mut regret = vec![vec![vec![Vec::new(); METHODS.len()]; 2]; 2];
    let t0 = std::time::Instant::now();
    for (di, d) in [1usize, 2].into_iter().enumerate() {
        let fs = f_star(d);
        let start = vec![0.05; d];
        for seed in 0..seeds {
            for (mi, &m) in METHODS.iter().enumerate() {
                let mut t = build(m, d, seed, start.clone());
                let mut obs_rng = ChaCha8Rng::seed_from_u64(1000 + seed);
                let mut best_obs = (f64::NEG_INFINITY, start.clone());
                for _ in 0..budget {
                    let x = t.ask().unwrap();
                    let y = observe(&x, &mut obs_rng);
                    if y > best_obs.0 {
                        best_obs = (y, x.clone());
                    }
                    t.tell(&x, y).unwrap();
                }
                let rec = t.best().unwrap().x;
                regret[0][di][mi].push(fs - mean(&rec));
                regret[1][di][mi].push(fs - mean(&best_obs.1));
                let _ = obs_rng.random::<u8>();
            }
        }
    }
    let titles = [
        "Recommendation: each tuner's `best()` (BO: evaluated point with the highest posterior mean; CMA-ES, random: best observed y)",
        "Recommendation: best observed y, for every method",
    ];
    println!(
        "Mean simple regret (true mean, f* = 100 in 1-D and 2-D) after {budget} evaluations, {seeds} seeds, mean ± std. err.\n"
    );
    for (rule, title) in titles.iter().enumerate() {
        println!("{title}\n");
        println!("| method | 1-D | 2-D |");
        println!("|---|---|---|");
        for (mi, m) in METHODS.iter().enumerate() {
            let (a, ae) = stats(&regret[rule][0][mi]);
            let (b, be) = stats(&regret[rule][1][mi]);
            println!("| {} | {a:.2} ± {ae:.2} | {b:.2} ± {be:.2} |", m.label());
        }
        println!();
    }
    eprintln!("({:.1} s)", t0.elapsed().as_secs_f64());
}
