//! The tuners of a run, built from the experiment's methods (`hetbo-opt`),
//! and the search space they work in.

use crate::engine::{Proposal, Proposer, Recommended, TunerFactory};
use crate::journal::DimSpec as JDim;
use hetbo_opt::Tuner;
use hetbo_script::spec::{ExperimentSpec, Scale, TunerSpec};

/// The run's search space as journal dimensions.
pub fn dims_of(spec: &ExperimentSpec) -> Vec<JDim> {
    spec.search_space
        .dims
        .iter()
        .map(|d| JDim {
            name: d.name.clone(),
            lo: d.lo,
            hi: d.hi,
            log: d.scale == Scale::Log,
        })
        .collect()
}

/// The search space as `hetbo-opt` sees it.
pub fn opt_space(spec: &ExperimentSpec) -> Result<hetbo_opt::Space, String> {
    let dims = spec
        .search_space
        .dims
        .iter()
        .map(|d| {
            let s = match d.scale {
                Scale::Log => hetbo_opt::DimSpec::log(d.name.clone(), d.lo, d.hi),
                Scale::Linear => hetbo_opt::DimSpec::linear(d.name.clone(), d.lo, d.hi),
            };
            if d.integer {
                s.integer()
            } else {
                s
            }
        })
        .collect();
    hetbo_opt::Space::new(dims).map_err(|e| e.to_string())
}

/// Wraps a `hetbo-opt` tuner.
pub struct OptProposer(pub Box<dyn Tuner>);

impl Proposer for OptProposer {
    fn ask(&mut self, q: usize) -> Result<Vec<Proposal>, String> {
        // One ask at a time, so each point keeps its own source (BO's
        // batch is q asks with the earlier ones pending).
        (0..q)
            .map(|_| {
                let x = self.0.ask().map_err(|e| e.to_string())?;
                Ok(Proposal {
                    x,
                    source: self.0.last_source().as_str().to_string(),
                })
            })
            .collect()
    }
    fn tell(&mut self, xs: &[Vec<f64>], returns: &[Vec<f64>]) -> Result<(), String> {
        for (x, r) in xs.iter().zip(returns) {
            self.0.tell_replicates(x, r).map_err(|e| e.to_string())?;
        }
        Ok(())
    }
    fn fit_failures(&mut self) -> Vec<String> {
        self.0
            .take_events()
            .into_iter()
            .map(|e| match e {
                hetbo_opt::TunerEvent::FitFailed { n_told, reason } => {
                    format!("GP fit on {n_told} points failed: {reason}")
                }
            })
            .collect()
    }
    fn recommend(&self) -> Option<Recommended> {
        self.0.best().map(|r| Recommended {
            x: r.x,
            how: if r.by_model {
                "posterior-mean"
            } else {
                "best-observed"
            }
            .into(),
        })
    }
}

/// Builds tuners from the experiment's methods, by method name.
pub struct SpecTuners<'a> {
    /// The experiment.
    pub spec: &'a ExperimentSpec,
    /// Grid points per dimension override (`hetbo grid --points`).
    pub grid_points: Option<usize>,
    /// The experiment as loaded on the coordinating thread, for its Lua
    /// noise feature maps (`noise = function(x) … end`).
    pub experiment: Option<&'a hetbo_script::Experiment>,
}

impl TunerFactory for SpecTuners<'_> {
    fn make(&self, method: &str, seed: u64) -> Result<Box<dyn Proposer>, String> {
        let m = self
            .spec
            .methods
            .iter()
            .find(|m| m.name == method)
            .ok_or_else(|| format!("the experiment has no method `{method}`"))?;
        let space = opt_space(self.spec)?;
        let start = self.spec.start.clone();
        let t: Box<dyn Tuner> = match &m.tuner {
            TunerSpec::Random => Box::new(
                hetbo_opt::RandomSearch::new(space, seed, start).map_err(|e| e.to_string())?,
            ),
            TunerSpec::Grid { points } => {
                let n = self.grid_points.unwrap_or(*points);
                // A grid is the whole grid: the experiment's start point
                // (for the tuners' common first episode) would take the
                // place of a cell.
                Box::new(hetbo_opt::GridSearch::new(space, &[n], None).map_err(|e| e.to_string())?)
            }
            TunerSpec::Cmaes(c) => {
                let population = c.popsize.unwrap_or(2);
                Box::new(
                    hetbo_opt::CmaEs::new(
                        space,
                        hetbo_opt::CmaEsOptions {
                            sigma0: c.sigma0,
                            population,
                            seed,
                            start,
                        },
                    )
                    .map_err(|e| e.to_string())?,
                )
            }
            TunerSpec::Bo(b) => {
                // A Lua φ(x) lives in the experiment loaded on this thread;
                // the method may be an alias (`hetero`) of the script's own.
                let lua = match (&b.noise, self.experiment) {
                    (hetbo_script::spec::NoiseSpec::Function { .. }, Some(e)) => e
                        .spec
                        .methods
                        .iter()
                        .position(|em| em.name == m.name)
                        .or_else(|| e.spec.methods.iter().position(|em| em.tuner == m.tuner))
                        .and_then(|i| e.feature_map(i))
                        .map(|f| Box::new(f.clone()) as Box<dyn hetbo_gp::FeatureMap>),
                    _ => None,
                };
                crate::bo::make_bo(self.spec, m, space, seed, start, lua)?
            }
        };
        Ok(Box::new(OptProposer(t)))
    }
}

/// Builds every method's tuner of a loaded experiment as a run would (with
/// seed index 0's seed), so that a configuration no run could use — a
/// noise model that cannot be fitted on the initial design, a bad prior
/// data file — fails at load (`hetbo check`) rather than mid-run.
pub fn check_tuners(exp: &hetbo_script::Experiment) -> Result<(), String> {
    let tuners = SpecTuners {
        spec: &exp.spec,
        grid_points: None,
        experiment: Some(exp),
    };
    for m in &exp.spec.methods {
        tuners
            .make(&m.name, crate::seeds::tuner_seed(exp.spec.seed, 0))
            .map_err(|e| format!("method `{}`: {e}", m.name))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// A smooth return over the unit cube with noise that grows along the
    /// first dimension: enough for every tuner to have something to model.
    fn synthetic(space: &hetbo_opt::Space, x: &[f64], rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        let u = space.to_unit(x).expect("asks are in the space");
        let mean: f64 = 100.0
            - 80.0
                * u.iter()
                    .enumerate()
                    .map(|(k, v)| (v - 0.3 - 0.2 * k as f64).powi(2))
                    .sum::<f64>();
        let e: f64 = StandardNormal.sample(rng);
        mean + (1.0 + 15.0 * u[0]) * e
    }

    /// Every shipped experiment's methods, as a run builds them, propose
    /// from their model after the initial design: no fallback, no design
    /// growing past `init`, for every iteration of the experiment.
    #[test]
    fn shipped_experiments_ask_from_the_model_after_init() {
        let dir =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/experiments");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).expect("scripts/experiments") {
            let path = entry.expect("entry").path();
            if path.extension().is_none_or(|e| e != "lua") {
                continue;
            }
            let exp = hetbo_script::load_experiment(&path).expect("shipped experiments load");
            check_tuners(&exp).expect("shipped tuners build");
            let space = opt_space(&exp.spec).expect("space");
            let tuners = SpecTuners {
                spec: &exp.spec,
                grid_points: None,
                experiment: Some(&exp),
            };
            for m in &exp.spec.methods {
                let mut t = tuners
                    .make(&m.name, crate::seeds::tuner_seed(exp.spec.seed, 0))
                    .expect("tuner");
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
                let init = match &m.tuner {
                    TunerSpec::Bo(b) => b.init,
                    _ => 1,
                };
                for it in 0..exp.spec.iterations {
                    let p = t.ask(1).expect("ask").remove(0);
                    let want = match (it, &exp.spec.start, &m.tuner) {
                        (_, _, TunerSpec::Grid { .. }) => "design",
                        (0, Some(_), _) => "start",
                        (_, _, TunerSpec::Random) => "design",
                        (_, _, TunerSpec::Bo(_)) if it < init => "design",
                        _ => "model",
                    };
                    assert_eq!(
                        p.source,
                        want,
                        "{} method {} iteration {it}",
                        path.display(),
                        m.name
                    );
                    assert!(t.fit_failures().is_empty());
                    let reps: Vec<f64> = (0..exp.spec.episodes.max(1))
                        .map(|_| synthetic(&space, &p.x, &mut rng))
                        .collect();
                    t.tell(&[p.x], &[reps]).expect("tell");
                }
                let rec = t.recommend().expect("a recommendation");
                if let TunerSpec::Bo(_) = m.tuner {
                    assert_eq!(rec.how, "posterior-mean", "{} {}", path.display(), m.name);
                }
            }
            seen += 1;
        }
        assert!(seen >= 6, "found {seen} experiments");
    }
}
