//! Regret benchmark with a *noisy trap*: does modelling the noise keep BO
//! away from a local optimum whose lucky observations look better than the
//! quiet global optimum?
//!
//! `cargo run -p hetbo-opt --release --example regret [-- SEEDS [N_R]]`
//! (defaults: 30 seeds, n_r = 3 episodes per evaluation).
//!
//! Objective on the unit cube, maximised: Gaussian bumps on a baseline of
//! 10. The global optimum (mean 100) is a narrow bump with episode noise
//! sd ≈ 2; the trap (mean 90) is a wide bump — easier to find — whose
//! episode noise sd is 2 + 28·bump_trap(x), 30 at its centre. One
//! evaluation is n_r episodes, told with `tell_replicates` (model-free
//! tuners get their mean). Budget: 30 evaluations in 1-D, 40 in 2-D, all
//! methods starting at the same poor point 0.05·𝟙. Common random numbers:
//! the noise of evaluation i, episode j of seed s is drawn from a stream
//! seeded by (s, i, j), the same for every method.
//!
//! Simple regret = f* − f(x̂), f the true mean and x̂ the method's
//! recommendation (`Tuner::best`: BO the evaluated point with the highest
//! posterior mean, the model-free methods the best observed mean return),
//! at the mid checkpoint and after the last evaluation. Paired differences
//! against BO-hetero (replicates) get a two-sided Wilcoxon signed-rank test
//! (normal approximation, zeros dropped, tie-corrected variance). The run
//! panics if a BO ask after the initial design was not the model's.

use hetbo_opt::acq::norm_cdf;
use hetbo_opt::qmc::Halton;
use hetbo_opt::{
    Acquisition, BoConfig, BoTuner, CmaEsConfig, DimSpec, FitConfig, NoiseConfig,
    NoiseLearningConfig, RandomConfig, Recommendation, Source, Space, Tuner, TunerConfig,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Baseline of the mean outside the bumps.
const BASELINE: f64 = 10.0;
/// Peak means.
const GLOBAL_PEAK: f64 = 100.0;
const TRAP_PEAK: f64 = 90.0;
/// Episode noise sd: `QUIET + LOUD·bump_trap(x)`.
const QUIET: f64 = 2.0;
const LOUD: f64 = 28.0;

/// One test problem: a narrow quiet global bump and a wide noisy trap.
#[derive(Debug, Clone)]
struct Problem {
    d: usize,
    global: Vec<f64>,
    global_width: f64,
    trap: Vec<f64>,
    trap_width: f64,
    budget: usize,
    mid: usize,
}

impl Problem {
    fn new(d: usize) -> Self {
        if d == 1 {
            Self {
                d,
                global: vec![0.80],
                global_width: 0.05,
                trap: vec![0.30],
                trap_width: 0.12,
                budget: 30,
                mid: 15,
            }
        } else {
            Self {
                d,
                global: vec![0.75, 0.25],
                global_width: 0.08,
                trap: vec![0.30, 0.60],
                trap_width: 0.15,
                budget: 40,
                mid: 20,
            }
        }
    }

    fn bump(x: &[f64], c: &[f64], w: f64) -> f64 {
        let r2: f64 = x.iter().zip(c).map(|(a, b)| (a - b) * (a - b)).sum();
        (-r2 / (2.0 * w * w)).exp()
    }

    fn dist(x: &[f64], c: &[f64]) -> f64 {
        x.iter()
            .zip(c)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }

    fn mean(&self, x: &[f64]) -> f64 {
        BASELINE
            + (GLOBAL_PEAK - BASELINE) * Self::bump(x, &self.global, self.global_width)
            + (TRAP_PEAK - BASELINE) * Self::bump(x, &self.trap, self.trap_width)
    }

    fn noise_sd(&self, x: &[f64]) -> f64 {
        QUIET + LOUD * Self::bump(x, &self.trap, self.trap_width)
    }

    /// Within two bump widths of the trap's centre.
    fn in_trap(&self, x: &[f64]) -> bool {
        Self::dist(x, &self.trap) <= 2.0 * self.trap_width
    }

    /// Within two bump widths of the global optimum.
    fn at_global(&self, x: &[f64]) -> bool {
        Self::dist(x, &self.global) <= 2.0 * self.global_width
    }

    /// Largest true mean, on a fine grid (step 1e-5 in 1-D, 5e-4 in 2-D).
    fn f_star(&self) -> f64 {
        let k = if self.d == 1 { 100_001 } else { 2_001 };
        let t = |i: usize| i as f64 / (k - 1) as f64;
        let mut best = f64::NEG_INFINITY;
        if self.d == 1 {
            for i in 0..k {
                best = best.max(self.mean(&[t(i)]));
            }
        } else {
            for i in 0..k {
                for j in 0..k {
                    best = best.max(self.mean(&[t(i), t(j)]));
                }
            }
        }
        best
    }

    fn space(&self) -> Space {
        let names = ["lambda", "sigma"];
        Space::new(
            (0..self.d)
                .map(|i| DimSpec::linear(names[i], 0.0, 1.0))
                .collect(),
        )
        .expect("unit-cube space")
    }

    fn start(&self) -> Vec<f64> {
        vec![0.05; self.d]
    }
}

/// SplitMix64 of (seed, i, j): the noise stream of evaluation i, episode j.
fn stream(seed: u64, i: u64, j: u64) -> u64 {
    hetbo_seed::finalize(
        seed.wrapping_mul(0xD1B5_4A32_D192_ED03)
            ^ i.wrapping_mul(hetbo_seed::GAMMA)
            ^ j.wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
    )
}

/// The n_r episode returns of evaluation `i` at `x` (common random numbers).
fn episodes(p: &Problem, x: &[f64], seed: u64, i: usize, n_r: usize) -> Vec<f64> {
    (0..n_r)
        .map(|j| {
            let mut rng = ChaCha8Rng::seed_from_u64(stream(seed, i as u64, j as u64));
            let z: f64 = StandardNormal.sample(&mut rng);
            p.mean(x) + p.noise_sd(x) * z
        })
        .collect()
}

/// Start point, then a randomly shifted Halton sequence; recommends the
/// best observed mean return.
struct HaltonOnly {
    start: Option<Vec<f64>>,
    seq: Halton,
    hist: Vec<(Vec<f64>, f64)>,
    source: Source,
}

impl HaltonOnly {
    fn new(d: usize, seed: u64, start: Vec<f64>) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(stream(seed, u64::MAX, 7));
        let shift = (0..d).map(|_| rng.random::<f64>()).collect();
        Self {
            start: Some(start),
            seq: Halton::shifted(shift),
            hist: Vec::new(),
            source: Source::Design,
        }
    }
}

impl Tuner for HaltonOnly {
    fn ask(&mut self) -> hetbo_opt::Result<Vec<f64>> {
        Ok(match self.start.take() {
            Some(x) => {
                self.source = Source::Start;
                x
            }
            None => {
                self.source = Source::Design;
                self.seq.next_point()
            }
        })
    }
    fn tell(&mut self, x: &[f64], y: f64) -> hetbo_opt::Result<()> {
        self.hist.push((x.to_vec(), y));
        Ok(())
    }
    fn last_source(&self) -> Source {
        self.source
    }
    fn name(&self) -> &str {
        "halton"
    }
    fn best(&self) -> Option<Recommendation> {
        let mut best: Option<&(Vec<f64>, f64)> = None;
        for h in &self.hist {
            if best.is_none_or(|b| h.1 > b.1) {
                best = Some(h);
            }
        }
        best.map(|(x, y)| Recommendation {
            x: x.clone(),
            value: *y,
            by_model: false,
        })
    }
    fn n_told(&self) -> usize {
        self.hist.len()
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Method {
    HeteroReplicates,
    HeteroMeans,
    HeteroTwoStage,
    HeteroAei,
    HomoUcb,
    HomoAei,
    Cmaes,
    Random,
    Halton,
}

const METHODS: [Method; 9] = [
    Method::HeteroReplicates,
    Method::HeteroMeans,
    Method::HeteroTwoStage,
    Method::HeteroAei,
    Method::HomoUcb,
    Method::HomoAei,
    Method::Cmaes,
    Method::Random,
    Method::Halton,
];

/// Noise features of BO-hetero: additive Legendre polynomials of degree
/// 1–3 in each input (the project's default experiment setting).
const HETERO_NOISE: NoiseConfig = NoiseConfig::Poly {
    degree: 3,
    total: false,
};
const UCB: Acquisition = Acquisition::Ucb { kappa: 1.2 };

impl Method {
    fn label(self) -> &'static str {
        match self {
            Method::HeteroReplicates => "BO-hetero, replicates (MAP, UCB)",
            Method::HeteroMeans => "BO-hetero, means only (MAP, UCB)",
            Method::HeteroTwoStage => "BO-hetero, two-stage (paper, UCB)",
            Method::HeteroAei => "BO-hetero, replicates (MAP, aug. EI)",
            Method::HomoUcb => "BO-homo (MAP, UCB)",
            Method::HomoAei => "BO-homo (MAP, aug. EI)",
            Method::Cmaes => "CMA-ES (σ0 = 0.3, λ = 2)",
            Method::Random => "random search",
            Method::Halton => "Halton design only",
        }
    }

    fn bo(self) -> Option<BoConfig> {
        let (noise, fit, noise_learning, acquisition) = match self {
            Method::HeteroReplicates => (
                HETERO_NOISE,
                FitConfig::default(),
                NoiseLearningConfig::Replicates,
                UCB,
            ),
            Method::HeteroMeans => (
                HETERO_NOISE,
                FitConfig::default(),
                NoiseLearningConfig::Means,
                UCB,
            ),
            Method::HeteroTwoStage => (
                HETERO_NOISE,
                FitConfig::TwoStage { mean_degree: 2 },
                NoiseLearningConfig::Replicates,
                UCB,
            ),
            Method::HeteroAei => (
                HETERO_NOISE,
                FitConfig::default(),
                NoiseLearningConfig::Replicates,
                Acquisition::AugmentedEi,
            ),
            Method::HomoUcb => (
                NoiseConfig::Homo,
                FitConfig::default(),
                NoiseLearningConfig::Replicates,
                UCB,
            ),
            Method::HomoAei => (
                NoiseConfig::Homo,
                FitConfig::default(),
                NoiseLearningConfig::Replicates,
                Acquisition::AugmentedEi,
            ),
            _ => return None,
        };
        Some(BoConfig {
            n_init: Some(5),
            acquisition,
            noise,
            fit,
            noise_learning,
            refit: true,
            ..BoConfig::default()
        })
    }

    /// Initial design size (start included): 5, or the least a fit of this
    /// BO variant accepts if that is more (the two-stage fit).
    fn n_init(self, p: &Problem) -> usize {
        let Some(mut cfg) = self.bo() else {
            return 1;
        };
        let space = p.space();
        let accepts = |cfg: &BoConfig| {
            cfg.options(&space)
                .and_then(|o| BoTuner::new(space.clone(), o))
                .is_ok()
        };
        let mut n = cfg.design_size(space.dim());
        while !accepts(&cfg) {
            n += 1;
            cfg.n_init = Some(n);
            assert!(
                n < p.budget,
                "{}: no initial design below the budget of {} is accepted",
                self.label(),
                p.budget
            );
        }
        n
    }

    fn build(self, p: &Problem, seed: u64, n_init: usize) -> Box<dyn Tuner> {
        let start = p.start();
        let space = p.space();
        if let Some(cfg) = self.bo() {
            let cfg = BoConfig {
                seed,
                start: Some(start),
                n_init: Some(n_init),
                ..cfg
            };
            let mut opts = cfg.options(&space).expect("valid BO options");
            // Seeds run in parallel already.
            opts.parallel = false;
            return Box::new(BoTuner::new(space, opts).expect("valid BO tuner"));
        }
        match self {
            Method::Cmaes => TunerConfig::Cmaes(CmaEsConfig {
                seed,
                start: Some(start),
                sigma0: 0.3,
                population: Some(2),
            })
            .build(space, None)
            .expect("valid CMA-ES"),
            Method::Random => TunerConfig::Random(RandomConfig {
                seed,
                start: Some(start),
            })
            .build(space, None)
            .expect("valid random search"),
            Method::Halton => Box::new(HaltonOnly::new(p.d, seed, start)),
            _ => unreachable!("BO methods are built above"),
        }
    }
}

/// What one (problem, method, seed) run produced.
#[derive(Debug, Clone, Default)]
struct Run {
    regret_mid: f64,
    regret_end: f64,
    trap_mid: bool,
    trap_end: bool,
    global_end: bool,
    /// Evaluations in the trap basin.
    evals_in_trap: usize,
    /// f* − the best true mean among the evaluated points (what a perfect
    /// recommendation would achieve).
    oracle_end: f64,
    /// Some evaluated point's true mean exceeds the trap's peak.
    found_better: bool,
    /// ... and so does the final recommendation's.
    kept_better: bool,
    /// Asks after the initial design by source.
    model: usize,
    fallback: usize,
    other: usize,
    fit_failed: usize,
    /// Recommendations (mid, end) that were not the model's, for BO.
    rec_not_by_model: usize,
    secs: f64,
}

fn run(p: &Problem, f_star: f64, m: Method, seed: u64, n_init: usize, n_r: usize) -> Run {
    let t0 = Instant::now();
    let mut tuner = m.build(p, seed, n_init);
    let mut r = Run::default();
    let mut best_true = f64::NEG_INFINITY;
    let what = |i: usize| format!("{} ({}-D, seed {seed}, evaluation {i})", m.label(), p.d);
    for i in 0..p.budget {
        let x = tuner
            .ask()
            .unwrap_or_else(|e| panic!("{}: ask failed: {e}", what(i)));
        if i >= n_init {
            match tuner.last_source() {
                Source::Model => r.model += 1,
                Source::Fallback => r.fallback += 1,
                _ => r.other += 1,
            }
        }
        r.fit_failed += tuner.take_events().len();
        r.evals_in_trap += usize::from(p.in_trap(&x));
        best_true = best_true.max(p.mean(&x));
        let ys = episodes(p, &x, seed, i, n_r);
        tuner
            .tell_replicates(&x, &ys)
            .unwrap_or_else(|e| panic!("{}: tell failed: {e}", what(i)));
        if i + 1 == p.mid || i + 1 == p.budget {
            let rec = tuner.best().expect("a recommendation after a tell");
            r.rec_not_by_model += usize::from(m.bo().is_some() && !rec.by_model);
            let regret = f_star - p.mean(&rec.x);
            if i + 1 == p.mid {
                r.regret_mid = regret;
                r.trap_mid = p.in_trap(&rec.x);
            } else {
                r.regret_end = regret;
                r.trap_end = p.in_trap(&rec.x);
                r.global_end = p.at_global(&rec.x);
                r.oracle_end = f_star - best_true;
                r.found_better = best_true > TRAP_PEAK;
                r.kept_better = p.mean(&rec.x) > TRAP_PEAK;
            }
        }
    }
    r.secs = t0.elapsed().as_secs_f64();
    r
}

/// Mean and standard error.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, (var / n).sqrt())
}

/// Two-sided Wilcoxon signed-rank test of paired differences `d`, normal
/// approximation without continuity correction. Zeros (|d| ≤ 1e-9) are
/// dropped (Wilcoxon's convention), tied |d| share their mean rank and the
/// variance is reduced by Σ(t³ − t)/48 over tie groups of size t.
/// Returns (W+, z, p, number of non-zero differences); p = 1 without any.
fn wilcoxon(d: &[f64]) -> (f64, f64, f64, usize) {
    let mut nz: Vec<f64> = d.iter().copied().filter(|v| v.abs() > 1e-9).collect();
    let n = nz.len();
    if n == 0 {
        return (0.0, 0.0, 1.0, 0);
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let same = |a: f64, b: f64| (a.abs() - b.abs()).abs() <= 1e-9 * a.abs().max(1.0);
    let mut w_plus = 0.0;
    let mut ties = 0.0;
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && same(nz[i], nz[j]) {
            j += 1;
        }
        // Ranks i+1..=j share their mean.
        let rank = (i + 1 + j) as f64 / 2.0;
        w_plus += rank * nz[i..j].iter().filter(|v| **v > 0.0).count() as f64;
        let t = (j - i) as f64;
        ties += t * t * t - t;
        i = j;
    }
    let nf = n as f64;
    let mu = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties / 48.0;
    if var <= 0.0 {
        return (w_plus, 0.0, 1.0, n);
    }
    let z = (w_plus - mu) / var.sqrt();
    (w_plus, z, (2.0 * norm_cdf(-z.abs())).min(1.0), n)
}

fn fmt_p(p: f64) -> String {
    if p < 1e-3 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.first().map_or(30, |s| {
        s.parse()
            .unwrap_or_else(|_| panic!("SEEDS must be an integer, got {s:?}"))
    });
    let n_r: usize = args.get(1).map_or(3, |s| {
        s.parse()
            .unwrap_or_else(|_| panic!("N_R must be an integer, got {s:?}"))
    });
    assert!(seeds >= 1, "need at least one seed");
    assert!(
        n_r >= 2,
        "n_r must be at least 2 (the spread of replicates is learnt from)"
    );

    let t0 = Instant::now();
    let problems = [Problem::new(1), Problem::new(2)];
    let f_stars: Vec<f64> = problems.iter().map(Problem::f_star).collect();
    let n_inits: Vec<Vec<usize>> = problems
        .iter()
        .map(|p| METHODS.iter().map(|m| m.n_init(p)).collect())
        .collect();

    // Jobs (problem, method, seed), the slow ones (BO in 2-D) first.
    let mut jobs: Vec<(usize, usize, u64)> = Vec::new();
    for pi in [1, 0] {
        for (mi, m) in METHODS.iter().enumerate() {
            if m.bo().is_some() {
                jobs.extend((0..seeds).map(|s| (pi, mi, s)));
            }
        }
    }
    for pi in [1, 0] {
        for (mi, m) in METHODS.iter().enumerate() {
            if m.bo().is_none() {
                jobs.extend((0..seeds).map(|s| (pi, mi, s)));
            }
        }
    }
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let next = AtomicUsize::new(0);
    let mut results: Vec<Vec<Vec<Run>>> =
        vec![vec![vec![Run::default(); seeds as usize]; METHODS.len()]; problems.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&(pi, mi, seed)) = jobs.get(k) else {
                            break;
                        };
                        let r = run(
                            &problems[pi],
                            f_stars[pi],
                            METHODS[mi],
                            seed,
                            n_inits[pi][mi],
                            n_r,
                        );
                        out.push(((pi, mi, seed), r));
                    }
                    out
                })
            })
            .collect();
        for h in handles {
            for ((pi, mi, seed), r) in h.join().expect("a benchmark run panicked") {
                results[pi][mi][seed as usize] = r;
            }
        }
    });
    let wall = t0.elapsed().as_secs_f64();

    let argv = if args.is_empty() {
        String::new()
    } else {
        format!(" -- {}", args.join(" "))
    };
    println!("`cargo run -p hetbo-opt --release --example regret{argv}`\n");
    println!(
        "{seeds} seeds, n_r = {n_r} episodes per evaluation, start 0.05·𝟙, {threads} threads, \
         wall time {wall:.0} s.\n"
    );
    println!(
        "Regret = f* − true mean at the recommendation, mean ± std. err. over seeds. \
         Δ = regret − regret of BO-hetero (replicates) on the same seed (> 0: worse), \
         p = two-sided Wilcoxon signed-rank test of those paired differences. \
         \"trap\" / \"global\": fraction of seeds whose recommendation lies within two \
         bump widths of the trap / the global optimum; \"evals in trap\": share of all \
         evaluations there. \"best evaluated\": f* − the best true mean among the evaluated \
         points (the regret of a perfect recommendation). \"found\": seeds that evaluated a \
         point whose true mean beats the trap's peak (90); \"kept\": those of them whose final \
         recommendation beats it too. \"model / fallback\": asks after the initial design \
         (BO: n_init points, start included; the others: the start point), summed over seeds.\n"
    );
    for (pi, p) in problems.iter().enumerate() {
        println!(
            "### {}-D: budget {} evaluations (checkpoint {}), f* = {:.3}; global optimum at {:?} \
             (width {}, noise sd {:.1}), trap at {:?} (width {}, mean {:.0}, noise sd {:.0})\n",
            p.d,
            p.budget,
            p.mid,
            f_stars[pi],
            p.global,
            p.global_width,
            p.noise_sd(&p.global),
            p.trap,
            p.trap_width,
            p.mean(&p.trap),
            p.noise_sd(&p.trap),
        );
        let (mid, end) = (p.mid, p.budget);
        println!(
            "| method | n_init | regret @{mid} | regret @{end} | Δ @{end} | p @{mid} | p @{end} \
             | trap @{mid} | trap @{end} | global @{end} | evals in trap | best evaluated @{end} | found | kept | model / fallback | s/run |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        let reference = &results[pi][0];
        for (mi, m) in METHODS.iter().enumerate() {
            let rs = &results[pi][mi];
            let col = |f: &dyn Fn(&Run) -> f64| -> Vec<f64> { rs.iter().map(f).collect() };
            let (rm, rme) = mean_se(&col(&|r| r.regret_mid));
            let (re, ree) = mean_se(&col(&|r| r.regret_end));
            let (ro, roe) = mean_se(&col(&|r| r.oracle_end));
            let found = rs.iter().filter(|r| r.found_better).count();
            let kept = rs
                .iter()
                .filter(|r| r.found_better && r.kept_better)
                .count();
            let diff = |f: &dyn Fn(&Run) -> f64| -> Vec<f64> {
                rs.iter().zip(reference).map(|(a, b)| f(a) - f(b)).collect()
            };
            let (delta, cell_mid, cell_end) = if mi == 0 {
                ("—".to_string(), "—".to_string(), "—".to_string())
            } else {
                let de = diff(&|r| r.regret_end);
                let (dm, dse) = mean_se(&de);
                let (_, _, p_mid, _) = wilcoxon(&diff(&|r| r.regret_mid));
                let (_, _, p_end, _) = wilcoxon(&de);
                (format!("{dm:+.2} ± {dse:.2}"), fmt_p(p_mid), fmt_p(p_end))
            };
            let frac = |f: &dyn Fn(&Run) -> bool| {
                rs.iter().filter(|r| f(r)).count() as f64 / rs.len() as f64
            };
            let evals_trap = rs.iter().map(|r| r.evals_in_trap).sum::<usize>() as f64
                / (rs.len() * p.budget) as f64;
            let model: usize = rs.iter().map(|r| r.model).sum();
            let fallback: usize = rs.iter().map(|r| r.fallback).sum();
            let secs = rs.iter().map(|r| r.secs).sum::<f64>() / rs.len() as f64;
            let n_init = if m.bo().is_some() {
                n_inits[pi][mi].to_string()
            } else {
                "—".to_string()
            };
            println!(
                "| {} | {n_init} | {rm:.2} ± {rme:.2} | {re:.2} ± {ree:.2} | {delta} | {cell_mid} | {cell_end} \
                 | {:.2} | {:.2} | {:.2} | {evals_trap:.2} | {ro:.2} ± {roe:.2} | {found} | {kept} | {model} / {fallback} | {secs:.2} |",
                m.label(),
                frac(&|r| r.trap_mid),
                frac(&|r| r.trap_end),
                frac(&|r| r.global_end),
            );
        }
        println!();
    }

    // The model must have acted: every BO ask after the initial design is
    // the acquisition maximiser's, every BO recommendation the GP's.
    let mut failures = Vec::new();
    for (pi, p) in problems.iter().enumerate() {
        for (mi, m) in METHODS.iter().enumerate() {
            if m.bo().is_none() {
                continue;
            }
            for (seed, r) in results[pi][mi].iter().enumerate() {
                let expected = p.budget - n_inits[pi][mi];
                if r.fallback > 0 || r.model != expected || r.rec_not_by_model > 0 {
                    failures.push(format!(
                        "{} ({}-D, seed {seed}): {} model asks of {expected}, {} fallback asks, \
                         {} fit failures, {} recommendations not from the GP",
                        m.label(),
                        p.d,
                        r.model,
                        r.fallback,
                        r.fit_failed,
                        r.rec_not_by_model
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "BO did not act through its model on every ask after the initial design:\n{}",
        failures.join("\n")
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Darwin's Zea mays differences (scipy.stats.wilcoxon's documentation
    /// example): no ties, no zeros. W− = 10 + 14 = 24, so W+ = 120 − 24 = 96;
    /// μ = 15·16/4 = 60, σ² = 15·16·31/24 = 310, z = 36/√310 = 2.044663,
    /// p = 2Φ(−2.044663) = 0.040888 (scipy, method="approx": 0.0408881).
    #[test]
    fn wilcoxon_textbook_example() {
        let d = [
            6.0, 8.0, 14.0, 16.0, 23.0, 24.0, 28.0, 29.0, 41.0, -48.0, 49.0, 56.0, 60.0, -67.0,
            75.0,
        ];
        let (w, z, p, n) = wilcoxon(&d);
        assert_eq!(n, 15);
        assert_eq!(w, 96.0);
        assert!((z - 2.044_663).abs() < 1e-5, "z = {z}");
        assert!((p - 0.040_888).abs() < 1e-5, "p = {p}");
        // Antisymmetric in the sign of the differences.
        let neg: Vec<f64> = d.iter().map(|v| -v).collect();
        let (_, zn, pn, _) = wilcoxon(&neg);
        assert!((zn + z).abs() < 1e-12 && (pn - p).abs() < 1e-12);
    }

    /// Zeros and ties, worked by hand: d = [0, 1, −1, 2, 2, −3, 4, 0, 5, 5].
    /// Dropping the zeros leaves n = 8; |d| ranks 1.5, 1.5, 3.5, 3.5, 5, 6,
    /// 7.5, 7.5, so W+ = 1.5 + 3.5 + 3.5 + 6 + 7.5 + 7.5 = 29.5. μ = 18,
    /// σ² = 8·9·17/24 − 3·(2³ − 2)/48 = 51 − 0.375 = 50.625,
    /// z = 11.5/√50.625 = 1.616275, p = 2Φ(−1.616275) = 0.106035.
    #[test]
    fn wilcoxon_zeros_and_ties() {
        let d = [0.0, 1.0, -1.0, 2.0, 2.0, -3.0, 4.0, 0.0, 5.0, 5.0];
        let (w, z, p, n) = wilcoxon(&d);
        assert_eq!(n, 8);
        assert_eq!(w, 29.5);
        assert!((z - 1.616_275).abs() < 1e-5, "z = {z}");
        assert!((p - 0.106_035).abs() < 1e-5, "p = {p}");
        assert_eq!(wilcoxon(&[0.0, 0.0]), (0.0, 0.0, 1.0, 0));
    }

    #[test]
    fn problem_shape() {
        for d in [1, 2] {
            let p = Problem::new(d);
            let fs = p.f_star();
            assert!((fs - 100.0).abs() < 0.1, "f* = {fs}");
            assert!((p.mean(&p.trap) - 90.0).abs() < 0.1);
            assert!((p.noise_sd(&p.trap) - 30.0).abs() < 1e-9);
            assert!(p.noise_sd(&p.global) < 2.1);
            assert!(p.mean(&p.start()) < 25.0);
            assert!(!p.in_trap(&p.global) && !p.at_global(&p.trap));
        }
        // The same (seed, evaluation, episode) gives the same noise at any point.
        let p = Problem::new(1);
        let a = episodes(&p, &[0.1], 3, 4, 3);
        let b = episodes(&p, &[0.1], 3, 4, 3);
        assert_eq!(a, b);
    }
}
