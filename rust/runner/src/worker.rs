//! The workers of a run: the experiment's plants, opened by kind
//! ([`Plants`]), each paired with MPPI on the experiment's rollout model
//! ([`MppiWorkers`]); a worker runs its episodes with the one episode loop
//! ([`MppiWorker`], [`crate::episode::run`]), whatever its plant.

use crate::engine::{EpisodeError, EpisodeOutcome, EpisodeWorker, WorkerFactory};
use crate::error::RunnerError;
use crate::plants::local::LocalPlant;
use crate::plants::robot::RobotTarget;
use crate::plants::{
    check_model_state, check_task, find_kind, lockstep, robot, KindOptions, Plant, PlantPool,
    PlantShape,
};
use crate::task::{HostLoader, TaskHost};
use hetbo_control::{Controller, RolloutModel};
use hetbo_link::{LinkConfig, Role, Session, SimAddress};
use hetbo_mppi::{Builtin, Model, ModelDynamics};
use hetbo_script::spec::{ExperimentSpec, InitSpec, ModelSpec, PlantSpec};

/// Where the workers' plants are.
pub enum PlantMode {
    /// One built-in plant per worker, stepped in this process.
    Local {
        /// The built-in model.
        model: String,
        /// Process noise.
        noise: f64,
        /// Randomised initial states.
        randomise: bool,
    },
    /// External simulators, one per worker, and the experiment's
    /// `zenoh{ options }` for them (sent with describe and reset).
    Lockstep(Vec<SimAddress>, hetbo_link::Options),
    /// Streaming robots, one per worker, see [`crate::plants::robot`].
    Robot(Vec<RobotTarget>),
    /// A registered kind's plants (`plant("KIND", …)`), see [`crate::plants`].
    Kind(Box<dyn PlantPool>),
}

/// The runtime's Zenoh session and its configuration.
pub struct Link {
    /// The session.
    pub session: Session,
    /// The link configuration.
    pub cfg: LinkConfig,
}

/// The plants of a run: the built-in plants, or `workers` external ones
/// found by liveliness (`None` = every one announced), or a robot; and the
/// Zenoh session, which a run on built-in plants only opens when its
/// rollout model is a remote one.
pub struct Plants {
    /// The session, when a plant or the rollout model is over Zenoh.
    pub link: Option<Link>,
    /// Plant of each worker.
    pub mode: PlantMode,
    /// Number of workers.
    pub workers: usize,
}

impl Plants {
    /// Finds or prepares the plants, opening the session they need.
    pub fn open(
        spec: &ExperimentSpec,
        cfg: LinkConfig,
        workers: Option<usize>,
    ) -> Result<Self, RunnerError> {
        match &spec.plant {
            PlantSpec::Builtin { model, noise, init } => {
                if let InitSpec::State(_) = init {
                    return Err(RunnerError::Config("plant = builtin(…, { init = {…} }): a fixed initial state is not served by the built-in simulator; use init = \"random\" or \"nominal\"".into()));
                }
                // The built-in plant needs no network; only a remote
                // rollout model does.
                let link = Link::for_model(spec, cfg)?;
                Ok(Self {
                    link,
                    mode: PlantMode::Local {
                        model: model.clone(),
                        noise: *noise,
                        randomise: *init == InitSpec::Random,
                    },
                    workers: workers.unwrap_or(1),
                })
            }
            PlantSpec::Zenoh { .. } => {
                let s = lockstep::open(spec, cfg, workers)?;
                Ok(Self {
                    workers: s.found.len(),
                    mode: PlantMode::Lockstep(s.found, s.options),
                    link: Some(Link {
                        session: s.session,
                        cfg: s.cfg,
                    }),
                })
            }
            PlantSpec::Kind {
                kind,
                options,
                origin,
            } => {
                let k = find_kind(kind, origin)?;
                let pool = (k.open)(&KindOptions::new(k.name, options, origin), workers)?;
                // A remote rollout model is the only use of a session here.
                let link = Link::for_model(spec, cfg)?;
                Ok(Self {
                    link,
                    workers: pool.workers(),
                    mode: PlantMode::Kind(pool),
                })
            }
            PlantSpec::Robot { .. } => {
                let (session, cfg, targets) = crate::plants::robot::open(spec, cfg, workers)?;
                Ok(Self {
                    link: Some(Link { session, cfg }),
                    workers: targets.len(),
                    mode: PlantMode::Robot(targets),
                })
            }
        }
    }

    /// Label of the plant for the journal.
    pub fn label(&self) -> String {
        match &self.mode {
            PlantMode::Local { model, .. } => format!("{model} (embedded)"),
            PlantMode::Lockstep(a, _) => a.first().map(|a| a.name.clone()).unwrap_or_default(),
            PlantMode::Kind(pool) => pool.label(),
            PlantMode::Robot(t) => match t.as_slice() {
                [one] => one.label(),
                all => format!(
                    "{} (fleet of {}: {})",
                    all.first().map(|t| t.name.as_str()).unwrap_or_default(),
                    all.len(),
                    all.iter()
                        .map(|t| t.spec.cmd_key.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            },
        }
    }

    fn link(&self) -> Result<&Link, RunnerError> {
        self.link
            .as_ref()
            .ok_or_else(|| RunnerError::Config("this plant has no Zenoh session".into()))
    }
}

impl Link {
    /// The session a plant without a network of its own needs: one only
    /// for a remote rollout model, found without listening or connecting.
    fn for_model(spec: &ExperimentSpec, cfg: LinkConfig) -> Result<Option<Self>, RunnerError> {
        Ok(match spec.model {
            ModelSpec::Remote { .. } => {
                let cfg = cfg.with_endpoints(Role::Runtime, &[], &[])?;
                let session = hetbo_link::open_session(&cfg, Role::Runtime)?;
                Some(Link { session, cfg })
            }
            ModelSpec::Builtin(_) | ModelSpec::Plant => None,
        })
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

/// A worker's plant, opened.
struct Opened {
    plant: Box<dyn Plant>,
    shape: PlantShape,
    /// The plant's own rollout model, for a plant that brings one (a
    /// robot: the unicycle at its control period).
    model: Option<Box<dyn RolloutModel>>,
}

impl MppiWorkers<'_> {
    /// Worker `index`'s plant.
    fn plant(&self, spec: &ExperimentSpec, index: usize) -> Result<Opened, RunnerError> {
        let p = self.plants;
        let (plant, shape, model): (Box<dyn Plant>, _, _) = match &p.mode {
            PlantMode::Robot(targets) => {
                let target = targets
                    .get(index)
                    .ok_or_else(|| RunnerError::Config(format!("no robot for worker {index}")))?;
                let link = p.link()?;
                let (plant, shape, model) = robot::connect(spec, &link.session, target)?;
                (Box::new(plant), shape, Some(model))
            }
            PlantMode::Local {
                model,
                noise,
                randomise,
            } => {
                let (plant, shape) =
                    LocalPlant::new(model, *noise, *randomise, self.sim_seed, index)?;
                (Box::new(plant), shape, None)
            }
            PlantMode::Kind(pool) => {
                let (plant, shape) = pool.plant(index, self.sim_seed)?;
                (plant, shape, None)
            }
            PlantMode::Lockstep(v, o) => {
                let addr = v.get(index).ok_or_else(|| {
                    RunnerError::Config(format!("no simulator for worker {index}"))
                })?;
                let link = p.link()?;
                let (plant, shape) = lockstep::connect(&link.session, &link.cfg, addr, o.clone())?;
                (Box::new(plant), shape, None)
            }
        };
        Ok(Opened {
            plant,
            shape,
            model,
        })
    }

    /// The experiment's rollout model for worker `index` on `plant`, and
    /// whether it is a function of its inputs.
    fn rollout_model(
        &self,
        spec: &ExperimentSpec,
        plant: &dyn Plant,
        shape: &PlantShape,
        index: usize,
    ) -> Result<(Box<dyn RolloutModel>, bool), RunnerError> {
        Ok(match &spec.model {
            ModelSpec::Builtin(name) => {
                let m = Builtin::from_name(name)?;
                let names: Vec<String> = m.state_names().iter().map(|n| n.to_string()).collect();
                check_model_state(
                    shape,
                    &format!("model = {name:?} (built-in)"),
                    m.state_dim(),
                    &names,
                )?;
                (Box::new(ModelDynamics(m)), true)
            }
            ModelSpec::Plant => {
                let model = plant.rollouts().unwrap_or_else(|| {
                    Err(RunnerError::Config(format!(
                        "model = \"plant\": plant {} serves no rollouts",
                        shape.label
                    )))
                })?;
                (model, true)
            }
            ModelSpec::Remote { name, .. } => {
                let link = self.plants.link()?;
                let (model, model_shape) =
                    lockstep::remote_model(&link.session, &link.cfg, name, index)?;
                check_model_state(
                    shape,
                    &format!("model = zenoh{{ name = {name:?} }} ({})", model_shape.label),
                    model_shape.state_dim,
                    &model_shape.state_names,
                )?;
                (Box::new(model), model_shape.deterministic)
            }
        })
    }
}

impl WorkerFactory for MppiWorkers<'_> {
    fn make(&self, index: usize) -> Result<Box<dyn EpisodeWorker>, RunnerError> {
        let host = (self.loader)()?;
        let spec = host.spec();
        let Opened {
            plant,
            shape,
            model: own_model,
        } = self.plant(spec, index)?;
        check_task(spec, &shape)?;
        // An episode is a function of (x, seed) when the plant and the
        // rollout model both are (MPPI itself is seeded).
        let (dynamics, model_deterministic) = match own_model {
            Some(m) => (m, true),
            None => self.rollout_model(spec, plant.as_ref(), &shape, index)?,
        };
        let action_dim = dynamics.dynamics().action_dim();
        if action_dim != spec.task.action_dim {
            return Err(RunnerError::Config(format!(
                "rollout model has action_dim {action_dim}, task expects {}",
                spec.task.action_dim
            )));
        }
        Ok(Box::new(MppiWorker {
            host,
            plant,
            dynamics,
            label: shape.label,
            deterministic: shape.deterministic && model_deterministic,
        }))
    }
}

/// MPPI(x) on one plant of any kind.
pub struct MppiWorker {
    host: Box<dyn TaskHost>,
    plant: Box<dyn Plant>,
    dynamics: Box<dyn RolloutModel>,
    label: String,
    deterministic: bool,
}

impl EpisodeWorker for MppiWorker {
    fn plant(&self) -> String {
        self.label.clone()
    }

    fn deterministic(&self) -> bool {
        self.deterministic
    }

    fn episode(&mut self, x: &[f64], seed: u64) -> Result<EpisodeOutcome, EpisodeError> {
        let host = self.host.as_ref();
        let spec = host.spec();
        // The tuned task parameters of x, before MPPI costs anything there.
        host.set_point(x).map_err(EpisodeError::fatal)?;
        let mut controller = Controller::at(spec, x, seed, self.dynamics.as_ref(), host.cost())?;
        crate::episode::run(
            &mut controller,
            self.plant.as_mut(),
            host,
            seed,
            spec.steps,
            None,
        )
    }
}
