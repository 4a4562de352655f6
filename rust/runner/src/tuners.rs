//! Tuners from the experiment: its search space as hetbo-opt and the
//! journal see it, each method's [`hetbo_opt::TunerConfig`] built for one
//! trial (with the script's Lua noise feature map where it has one), and
//! the wrapper through which the engine drives a hetbo-opt tuner.

use crate::engine::{Notice, Proposal, Proposer, Recommended, TunerFactory};
pub use crate::error::TunerBuildError;
use crate::error::TunerError;
use hetbo_gp::FeatureMap;
use hetbo_opt::DimSpec;
use hetbo_opt::RiskHandling;
use hetbo_opt::Tuner;
use hetbo_script::spec::{ExperimentSpec, Method};

/// The run's search space as the journal records it.
pub fn dims_of(spec: &ExperimentSpec) -> Vec<DimSpec> {
    spec.search_space.dim_specs()
}

/// The search space as `hetbo-opt` sees it.
pub fn opt_space(spec: &ExperimentSpec) -> Result<hetbo_opt::Space, TunerBuildError> {
    hetbo_opt::Space::new(spec.search_space.dim_specs()).map_err(TunerBuildError::Space)
}

/// Wraps a `hetbo-opt` tuner.
pub struct OptProposer(pub Box<dyn Tuner>);

impl Proposer for OptProposer {
    fn ask(&mut self, q: usize) -> Result<Vec<Proposal>, TunerError> {
        // One ask at a time, so each point keeps its own source (BO's
        // batch is q asks with the earlier ones pending).
        (0..q)
            .map(|_| {
                let x = self.0.ask()?;
                Ok(Proposal {
                    x,
                    source: self.0.last_source(),
                })
            })
            .collect()
    }
    fn tell(&mut self, xs: &[Vec<f64>], returns: &[Vec<f64>]) -> Result<(), TunerError> {
        for (x, r) in xs.iter().zip(returns) {
            self.0.tell_replicates(x, r)?;
        }
        Ok(())
    }
    fn notices(&mut self) -> Vec<Notice> {
        self.0
            .take_events()
            .into_iter()
            .map(|e| match e {
                hetbo_opt::TunerEvent::FitFailed { n_told, reason } => {
                    Notice::FitFailed(format!("GP fit on {n_told} points failed: {reason}"))
                }
                hetbo_opt::TunerEvent::NoSafePoint { probability, .. } => {
                    Notice::NoSafePoint { probability }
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

impl SpecTuners<'_> {
    /// The tuner of `method` for the trial seeded `seed`, starting from
    /// the experiment's start point.
    pub fn tuner(&self, method: &str, seed: u64) -> Result<Box<dyn Tuner>, TunerBuildError> {
        let m = self
            .spec
            .methods
            .iter()
            .find(|m| m.name == method)
            .ok_or_else(|| TunerBuildError::NoMethod(method.to_string()))?;
        let space = opt_space(self.spec)?;
        let mut cfg = m.tuner.for_trial(seed, self.spec.start.clone());
        if let Some(n) = self.grid_points {
            cfg = cfg.with_grid_points(n);
        }
        Ok(self.aimed(m, cfg.build(space, self.lua_map(m)))?.0)
    }

    /// How `method` takes the experiment's objective and safety bound
    /// (hetbo-opt's `aim`): modelled, told the empirical statistic, or not
    /// applied — what the run's header and summary say of each method.
    pub fn risk_handling(&self, method: &str) -> Result<RiskHandling, TunerBuildError> {
        let m = self
            .spec
            .methods
            .iter()
            .find(|m| m.name == method)
            .ok_or_else(|| TunerBuildError::NoMethod(method.to_string()))?;
        let space = opt_space(self.spec)?;
        let cfg = m.tuner.for_trial(
            crate::seeds::tuner_seed(self.spec.seed, 0),
            self.spec.start.clone(),
        );
        Ok(self.aimed(m, cfg.build(space, self.lua_map(m)))?.1)
    }

    /// A built tuner handed the experiment's risk setting.
    fn aimed(
        &self,
        m: &Method,
        built: hetbo_opt::Result<Box<dyn Tuner>>,
    ) -> Result<(Box<dyn Tuner>, RiskHandling), TunerBuildError> {
        built
            .and_then(|t| hetbo_opt::aim(t, self.spec.risk))
            .map_err(|source| TunerBuildError::Method {
                method: m.name.clone(),
                origin: m.origin.clone(),
                source,
            })
    }

    /// The script's Lua φ(x) of method `m`, which lives in the experiment
    /// loaded on this thread, by the handle `m`'s configuration carries (an
    /// alias such as `hetero` carries its method's).
    fn lua_map(&self, m: &Method) -> Option<Box<dyn FeatureMap>> {
        let f = self.experiment?.feature_map(m.tuner.custom_map()?)?;
        Some(Box::new(f.clone()) as Box<dyn FeatureMap>)
    }
}

impl TunerFactory for SpecTuners<'_> {
    fn make(&self, method: &str, seed: u64) -> Result<Box<dyn Proposer>, TunerError> {
        let t = self.tuner(method, seed)?;
        Ok(Box::new(OptProposer(t)))
    }
}

/// Builds every method's tuner of a loaded experiment as a run would (with
/// seed index 0's seed), so that a configuration no run could use — a
/// noise model that cannot be fitted on the initial design, prior data it
/// cannot be fitted to — fails at load (`hetbo check`) rather than mid-run.
pub fn check_tuners(exp: &hetbo_script::Experiment) -> Result<(), TunerBuildError> {
    let tuners = SpecTuners {
        spec: &exp.spec,
        grid_points: None,
        experiment: Some(exp),
    };
    for m in &exp.spec.methods {
        tuners.tuner(&m.name, crate::seeds::tuner_seed(exp.spec.seed, 0))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use hetbo_opt::{RandomConfig, TunerConfig};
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
        let random = TunerConfig::Random(RandomConfig::default());
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).expect("scripts/experiments") {
            let path = entry.expect("entry").path();
            // `_…` files are other tests' temporary copies, which come and go.
            let temporary = path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('_'));
            if temporary || path.extension().is_none_or(|e| e != "lua") {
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
                let bo = m.tuner.bo();
                let init = bo.map_or(1, |b| b.design_size(exp.spec.search_space.dims.len()));
                // Random search only ever asks its design.
                let design_only = m.tuner.same_kind(&random);
                for it in 0..exp.spec.iterations {
                    let p = t.ask(1).expect("ask").remove(0);
                    let want = if m.tuner.grid().is_some() {
                        "design"
                    } else if it == 0 && exp.spec.start.is_some() {
                        "start"
                    } else if design_only || (bo.is_some() && it < init) {
                        "design"
                    } else {
                        "model"
                    };
                    assert_eq!(
                        p.source.as_str(),
                        want,
                        "{} method {} iteration {it}",
                        path.display(),
                        m.name
                    );
                    assert!(t.notices().is_empty());
                    let reps: Vec<f64> = (0..exp.spec.episodes.max(1))
                        .map(|_| synthetic(&space, &p.x, &mut rng))
                        .collect();
                    t.tell(&[p.x], &[reps]).expect("tell");
                }
                let rec = t.recommend().expect("a recommendation");
                if bo.is_some() {
                    assert_eq!(rec.how, "posterior-mean", "{} {}", path.display(), m.name);
                }
            }
            seen += 1;
        }
        assert!(seen >= 6, "found {seen} experiments");
    }

    /// A Lua φ(x) reaches the tuner, also through an alias of its method;
    /// a homoscedastic alias made from it needs none.
    #[test]
    fn a_lua_feature_map_is_handed_to_the_tuner() {
        let src = "return experiment{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{ horizon = 10, rollouts = 10 },\n search_space = { lambda = {0.1, 1}, sigma = {0.1, 1} },\n tuner = bo{ init = 3, noise = function(x) return { x[1], x[2] } end },\n iterations = 2, episodes = 1, steps = 10 }\n";
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts");
        let host = hetbo_script::Host::new(root).expect("host");
        let exp = host
            .load_experiment_source(src, "lua_map.lua")
            .expect("loads");
        check_tuners(&exp).expect("builds with its map");
        let mut spec = exp.spec.clone();
        spec.methods = crate::app::resolve_methods(&exp.spec, &["hetero".into(), "homo".into()])
            .expect("aliases");
        let tuners = SpecTuners {
            spec: &spec,
            grid_points: None,
            experiment: Some(&exp),
        };
        for m in ["hetero", "homo"] {
            tuners.tuner(m, 1).expect(m);
        }
        let without = SpecTuners {
            spec: &spec,
            grid_points: None,
            experiment: None,
        };
        let e = without.tuner("hetero", 1).err().expect("no map, no tuner");
        assert!(e.to_string().starts_with("method `hetero` ("), "{e}");
    }
}
