//! The live parts of a run: tuners from the experiment's methods
//! (`hetbo-opt`), and workers that drive MPPI on a plant over Zenoh
//! (`hetbo-link`) — the embedded built-in simulator served in this process,
//! external simulators found by liveliness, or a streaming robot
//! ([`crate::robot`]).

use crate::engine::{
    EpisodeError, EpisodeOutcome, EpisodeWorker, Proposal, Proposer, Recommended, TunerFactory,
    WorkerFactory,
};
use crate::journal::DimSpec as JDim;
use hetbo_link::{
    LinkConfig, LinkError, PlantClient, Role, Session, SimAddress, SimHandle, SimOptions, SimServer,
};
use hetbo_mppi::{Builtin, Cost, Dynamics, ModelDynamics, Mppi, MppiError};
use hetbo_opt::Tuner;
use hetbo_script::spec::{ExperimentSpec, InitSpec, ModelSpec, PlantSpec, Scale, TunerSpec};
use std::sync::Mutex;
use std::time::Duration;

/// One thread's view of a loaded experiment: its validated spec and the
/// task's functions. Lua states are not `Send`, so every worker loads its own.
pub trait TaskHost {
    /// The experiment.
    fn spec(&self) -> &ExperimentSpec;
    /// MPPI's cost (batched).
    fn cost(&self) -> &dyn Cost;
    /// Reward of one plant step, from the observation after it.
    fn reward(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64, String>;
    /// Whether the episode ends at this observation.
    fn done(&self, obs: &[f64]) -> Result<bool, String>;
}

/// Loads the experiment on the calling thread.
pub type HostLoader = dyn Fn() -> Result<Box<dyn TaskHost>, String> + Sync;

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

/// Where the workers' plants are.
pub enum PlantMode {
    /// One built-in simulator per worker, served on this process's session.
    Embedded {
        /// The built-in model.
        model: String,
        /// Process noise.
        noise: f64,
        /// Randomised initial states.
        randomise: bool,
    },
    /// External simulators, one per worker.
    External(Vec<SimAddress>),
    /// A streaming robot (one worker), see [`crate::robot`].
    Robot(Box<crate::robot::RobotTarget>),
}

/// Starts the shared Zenoh session and decides the plants: the embedded
/// built-in simulators, or `workers` external ones found by liveliness
/// (`None` = every one announced).
pub struct Plants {
    /// The session.
    pub session: Session,
    /// The link configuration.
    pub cfg: LinkConfig,
    /// Plant of each worker.
    pub mode: PlantMode,
    /// Number of workers.
    pub workers: usize,
    handles: Mutex<Vec<SimHandle>>,
}

impl Plants {
    /// Opens the session and finds or prepares the plants.
    pub fn open(
        spec: &ExperimentSpec,
        cfg: LinkConfig,
        workers: Option<usize>,
    ) -> Result<Self, String> {
        match &spec.plant {
            PlantSpec::Builtin { model, noise, init } => {
                if let InitSpec::State(_) = init {
                    return Err("plant = builtin(…, { init = {…} }): a fixed initial state is not served by the built-in simulator; use init = \"random\" or \"nominal\"".into());
                }
                // The embedded plant needs no network: no listen, no connect.
                let cfg = cfg
                    .with_endpoints(Role::Runtime, &[], &[])
                    .map_err(|e| e.to_string())?;
                let session =
                    hetbo_link::open_session(&cfg, Role::Runtime).map_err(|e| e.to_string())?;
                let workers = workers.unwrap_or(1);
                Ok(Self {
                    session,
                    cfg,
                    mode: PlantMode::Embedded {
                        model: model.clone(),
                        noise: *noise,
                        randomise: *init == InitSpec::Random,
                    },
                    workers,
                    handles: Mutex::new(Vec::new()),
                })
            }
            PlantSpec::Zenoh {
                name, endpoints, ..
            } => {
                let mut cfg = cfg;
                if !endpoints.is_empty() {
                    let listen = cfg.session.runtime.listen.clone();
                    cfg = cfg
                        .with_endpoints(Role::Runtime, &listen, endpoints)
                        .map_err(|e| e.to_string())?;
                }
                // The script's `zenoh{ timeout }` when it gives one, else
                // pubsub.toml's [timeouts] (discovery's describe queries too).
                cfg = cfg
                    .with_plant_timeout(spec.plant.query_timeout_s())
                    .map_err(|e| e.to_string())?;
                let session =
                    hetbo_link::open_session(&cfg, Role::Runtime).map_err(|e| e.to_string())?;
                let found = discover_n(&session, &cfg, name, workers)?;
                let workers = found.len();
                Ok(Self {
                    session,
                    cfg,
                    mode: PlantMode::External(found),
                    workers,
                    handles: Mutex::new(Vec::new()),
                })
            }
            PlantSpec::Robot { .. } => {
                let (session, cfg, target) = crate::robot::open(spec, cfg, workers)?;
                Ok(Self {
                    session,
                    cfg,
                    mode: PlantMode::Robot(Box::new(target)),
                    workers: 1,
                    handles: Mutex::new(Vec::new()),
                })
            }
        }
    }

    /// Label of the plant for the journal.
    pub fn label(&self) -> String {
        match &self.mode {
            PlantMode::Embedded { model, .. } => format!("{model} (embedded)"),
            PlantMode::External(a) => a.first().map(|a| a.name.clone()).unwrap_or_default(),
            PlantMode::Robot(t) => t.label(),
        }
    }
}

/// Waits for `want` instances of `name` (or, with `None`, takes all seen
/// within the discovery timeout, at least one).
fn discover_n(
    session: &Session,
    cfg: &LinkConfig,
    name: &str,
    want: Option<usize>,
) -> Result<Vec<SimAddress>, String> {
    let deadline =
        std::time::Instant::now() + cfg.timeouts.discovery().max(Duration::from_millis(500));
    let mut found;
    loop {
        found = hetbo_link::discover(session, cfg, Some(name), Duration::from_millis(300))
            .map_err(|e| e.to_string())?;
        let enough = match want {
            Some(n) => found.len() >= n,
            None => !found.is_empty(),
        };
        if enough && (want.is_some() || std::time::Instant::now() >= deadline) {
            break;
        }
        if std::time::Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let key = cfg
        .liveliness_pattern(Some(name))
        .map(|k| k.to_string())
        .unwrap_or_default();
    match want {
        _ if found.is_empty() => Err(format!(
            "no simulator `{name}` answered on {key} within {:.1} s — start one with `hetbo sim {name}` or a bridge in scripts/sim/",
            cfg.timeouts.discovery().as_secs_f64()
        )),
        Some(n) if found.len() < n => Err(format!(
            "--workers {n}: only {} simulator(s) `{name}` announced on {key} ({}) — start more with `hetbo sim {name} --name …`",
            found.len(),
            found.iter().map(|a| a.instance.clone()).collect::<Vec<_>>().join(", ")
        )),
        Some(n) => Ok(found.into_iter().take(n).collect()),
        None => Ok(found),
    }
}

/// The factory of MPPI workers.
pub struct MppiWorkers<'a> {
    /// The plants.
    pub plants: &'a Plants,
    /// Loads the experiment on a worker's thread.
    pub loader: &'a HostLoader,
    /// Simulator seed (mixed with each reset seed by the simulator).
    pub sim_seed: u64,
}

impl WorkerFactory for MppiWorkers<'_> {
    fn make(&self, index: usize) -> Result<Box<dyn EpisodeWorker>, String> {
        let host = (self.loader)()?;
        let p = self.plants;
        let addr = match &p.mode {
            PlantMode::Robot(target) => {
                return Ok(Box::new(crate::robot::RobotWorker::new(
                    host, &p.session, target,
                )?))
            }
            PlantMode::Embedded {
                model,
                noise,
                randomise,
            } => {
                let m = Builtin::from_name(model).map_err(|e| e.to_string())?;
                let opts = SimOptions {
                    instance: Some(format!("embedded{index}")),
                    noise: if *noise > 0.0 {
                        vec![*noise]
                    } else {
                        Vec::new()
                    },
                    seed: self.sim_seed,
                    no_init_randomisation: !randomise,
                };
                let h = SimServer::spawn(&p.session, &p.cfg, m, opts).map_err(|e| e.to_string())?;
                let a = h.address().clone();
                if let Ok(mut v) = p.handles.lock() {
                    v.push(h);
                }
                a
            }
            PlantMode::External(v) => v
                .get(index)
                .cloned()
                .ok_or_else(|| format!("no simulator for worker {index}"))?,
        };
        let plant = PlantClient::connect(&p.session, &p.cfg, &addr).map_err(|e| e.to_string())?;
        let spec = host.spec();
        let d = plant.description();
        if d.action_dim != spec.task.action_dim || d.obs_dim != spec.task.obs_dim {
            return Err(format!(
                "plant {addr} has obs_dim {} and action_dim {}, but task `{}` ({}) expects {} and {}",
                d.obs_dim, d.action_dim, spec.task.name, spec.task.origin, spec.task.obs_dim, spec.task.action_dim
            ));
        }
        let dynamics: Box<dyn Dynamics> = match &spec.model {
            ModelSpec::Builtin(name) => Box::new(ModelDynamics(
                Builtin::from_name(name).map_err(|e| e.to_string())?,
            )),
            ModelSpec::Plant => Box::new(plant.remote_model().map_err(|e| e.to_string())?),
            ModelSpec::Remote { name, .. } => {
                let found = hetbo_link::discover(
                    &p.session,
                    &p.cfg,
                    Some(name),
                    p.cfg.timeouts.discovery(),
                )
                .map_err(|e| e.to_string())?;
                if found.is_empty() {
                    return Err(format!(
                        "no rollout model `{name}` announced — start one with `hetbo sim {name}`"
                    ));
                }
                let a = &found[index % found.len()];
                Box::new(
                    PlantClient::connect(&p.session, &p.cfg, a)
                        .and_then(|c| c.remote_model())
                        .map_err(|e| e.to_string())?,
                )
            }
        };
        if dynamics.action_dim() != spec.task.action_dim {
            return Err(format!(
                "rollout model has action_dim {}, task expects {}",
                dynamics.action_dim(),
                spec.task.action_dim
            ));
        }
        Ok(Box::new(MppiWorker {
            host,
            plant,
            dynamics,
            label: addr.to_string(),
        }))
    }
}

/// MPPI(x) on one plant.
pub struct MppiWorker {
    host: Box<dyn TaskHost>,
    plant: PlantClient,
    dynamics: Box<dyn Dynamics>,
    label: String,
}

/// MPPI with the parameters of search-space point `x`, seeded for one
/// episode; parameters MPPI refuses end the run.
pub(crate) fn mppi_at(spec: &ExperimentSpec, x: &[f64], seed: u64) -> Result<Mppi, EpisodeError> {
    let params = spec.mppi.params_at(&spec.search_space, x, &spec.task);
    let valid = params
        .validate(spec.task.action_dim)
        .map_err(|e| EpisodeError::Fatal(format!("MPPI at x = {x:?}: {e}")))?;
    Ok(Mppi::new(valid, seed))
}

fn link_err(e: LinkError) -> EpisodeError {
    match e {
        // The simulator stopped answering or its link broke: another worker can rerun this.
        LinkError::NoAnswer { .. } | LinkError::Zenoh { .. } | LinkError::NotFound { .. } => {
            EpisodeError::Lost(e.to_string())
        }
        other => EpisodeError::Fatal(other.to_string()),
    }
}

fn mppi_err(e: MppiError) -> EpisodeError {
    if let MppiError::Dynamics(inner) = &e {
        if let Some(l) = inner.downcast_ref::<LinkError>() {
            if matches!(l, LinkError::NoAnswer { .. } | LinkError::Zenoh { .. }) {
                return EpisodeError::Lost(e.to_string());
            }
        }
    }
    EpisodeError::Fatal(e.to_string())
}

impl EpisodeWorker for MppiWorker {
    fn plant(&self) -> String {
        self.label.clone()
    }

    fn episode(&mut self, x: &[f64], seed: u64) -> Result<EpisodeOutcome, EpisodeError> {
        let spec = self.host.spec();
        let mut mppi = mppi_at(spec, x, seed)?;
        let steps = spec.steps;
        let first = self.plant.reset(Some(seed)).map_err(link_err)?;
        let mut state = first.state;
        let mut g = 0.0;
        let mut taken = 0;
        for t in 0..steps {
            let a = mppi
                .step(&state, self.dynamics.as_ref(), self.host.cost())
                .map_err(mppi_err)?
                .to_vec();
            let r = self.plant.step(&a).map_err(link_err)?;
            let reward = match r.reward {
                Some(v) => v,
                None => self
                    .host
                    .reward(&r.obs, &a, t)
                    .map_err(EpisodeError::Fatal)?,
            };
            if !reward.is_finite() {
                return Err(EpisodeError::Fatal(format!(
                    "reward {reward} at step {t} is not a finite number"
                )));
            }
            g += reward;
            taken = t + 1;
            state = r.state;
            if r.terminated
                || (spec.task.has_done && self.host.done(&r.obs).map_err(EpisodeError::Fatal)?)
            {
                break;
            }
        }
        Ok(EpisodeOutcome {
            ret: g,
            steps: taken,
        })
    }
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
