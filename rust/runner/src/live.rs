//! The live parts of a run: workers that drive MPPI on a plant over Zenoh
//! (`hetbo-link`) — the embedded built-in simulator served in this process,
//! external simulators found by liveliness, or a streaming robot
//! ([`crate::robot`]).

use crate::engine::{EpisodeError, EpisodeOutcome, EpisodeWorker, WorkerFactory};
use hetbo_link::{
    LinkConfig, LinkError, PlantClient, Role, Session, SimAddress, SimHandle, SimOptions, SimServer,
};
use hetbo_mppi::{Builtin, Cost, Dynamics, Model, ModelDynamics, Mppi, MppiError};
use hetbo_script::spec::{ExperimentSpec, InitSpec, ModelSpec, PlantSpec};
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
    /// External simulators, one per worker, and the experiment's
    /// `zenoh{ options }` for them (sent with describe and reset).
    External(Vec<SimAddress>, hetbo_link::Options),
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
                name,
                endpoints,
                options,
                ..
            } => {
                let options = wire_options(options)?;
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
                    mode: PlantMode::External(found, options),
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
            PlantMode::External(a, _) => a.first().map(|a| a.name.clone()).unwrap_or_default(),
            PlantMode::Robot(t) => t.label(),
        }
    }
}

/// What to start for a simulator `name` that is missing: `hetbo sim` only
/// serves the built-in models.
fn start_hint(name: &str, more: bool) -> String {
    if hetbo_mppi::BUILTIN_NAMES.contains(&name) {
        if more {
            format!("start more with `hetbo sim {name} --name …`")
        } else {
            format!("start one with `hetbo sim {name}` or a bridge in scripts/sim/")
        }
    } else {
        format!(
            "start {} simulator `{name}` (a bridge in scripts/sim/, or your own: docs/protocol.md, \"Writing a simulator\") connected to the runtime",
            if more { "more instances of the" } else { "the" }
        )
    }
}

/// The experiment's `zenoh{ options }` as the protocol's JSON options.
fn wire_options(
    options: &std::collections::BTreeMap<String, hetbo_script::spec::OptionValue>,
) -> Result<hetbo_link::Options, String> {
    use hetbo_script::spec::OptionValue;
    let mut out = hetbo_link::Options::new();
    for (k, v) in options {
        let j = match v {
            OptionValue::Number(x) => serde_json::Number::from_f64(*x)
                .map(serde_json::Value::Number)
                .ok_or_else(|| {
                    format!("zenoh{{ options.{k} = {x} }}: an option must be a finite number")
                })?,
            OptionValue::Str(s) => serde_json::Value::String(s.clone()),
            OptionValue::Bool(b) => serde_json::Value::Bool(*b),
        };
        out.insert(k.clone(), j);
    }
    Ok(out)
}

/// Waits for `want` instances of `name` (or, with `None`, takes all seen
/// within the discovery timeout, at least one).
///
/// A simulator still connecting (its reconnect delay not yet spent) is
/// waited for up to `discovery_ms`; without `want`, discovery ends once no
/// new instance has come for `connect_retry_max_ms`.
fn discover_n(
    session: &Session,
    cfg: &LinkConfig,
    name: &str,
    want: Option<usize>,
) -> Result<Vec<SimAddress>, String> {
    use std::time::Instant;
    let start = Instant::now();
    let deadline = start + cfg.timeouts.discovery().max(Duration::from_millis(500));
    let settle = Duration::from_millis(cfg.session.connect_retry_max_ms.max(300));
    let (mut found, mut last_new) = (Vec::new(), start);
    loop {
        let now_found = hetbo_link::discover(session, cfg, Some(name), Duration::from_millis(300))
            .map_err(|e| e.to_string())?;
        if now_found.len() > found.len() {
            last_new = Instant::now();
        }
        found = now_found;
        let now = Instant::now();
        let done = match want {
            Some(n) => found.len() >= n,
            None => !found.is_empty() && now >= last_new + settle,
        };
        if done || now >= deadline {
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
            "no simulator `{name}` answered on {key} within {:.1} s (discovery_ms); the runtime listens on {:?} — {}",
            cfg.timeouts.discovery().as_secs_f64(),
            cfg.session.runtime.listen,
            start_hint(name, false)
        )),
        Some(n) if found.len() < n => Err(format!(
            "--workers {n}: only {} simulator(s) `{name}` announced on {key} ({}) — {}",
            found.len(),
            found.iter().map(|a| a.instance.clone()).collect::<Vec<_>>().join(", "),
            start_hint(name, true)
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
        let mut options = hetbo_link::Options::new();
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
            PlantMode::External(v, o) => {
                options = o.clone();
                v.get(index)
                    .cloned()
                    .ok_or_else(|| format!("no simulator for worker {index}"))?
            }
        };
        let plant = PlantClient::connect_with(&p.session, &p.cfg, &addr, options)
            .map_err(|e| e.to_string())?;
        let spec = host.spec();
        let d = plant.description();
        if d.action_dim != spec.task.action_dim || d.obs_dim != spec.task.obs_dim {
            return Err(format!(
                "plant {addr} has obs_dim {} and action_dim {}, but task `{}` ({}) expects {} and {}",
                d.obs_dim, d.action_dim, spec.task.name, spec.task.origin, spec.task.obs_dim, spec.task.action_dim
            ));
        }
        let dynamics: Box<dyn Dynamics> = match &spec.model {
            ModelSpec::Builtin(name) => {
                let m = Builtin::from_name(name).map_err(|e| e.to_string())?;
                let names: Vec<String> = m.state_names().iter().map(|n| n.to_string()).collect();
                check_model_state(
                    &addr,
                    d,
                    &format!("model = {name:?} (built-in)"),
                    m.state_dim(),
                    &names,
                )?;
                Box::new(ModelDynamics(m))
            }
            ModelSpec::Plant => Box::new(plant.remote_model().map_err(|e| e.to_string())?),
            ModelSpec::Remote { name, .. } => {
                let found = match hetbo_link::wait_for(
                    &p.session,
                    &p.cfg,
                    name,
                    None,
                    p.cfg.timeouts.discovery(),
                ) {
                    Ok(_) => hetbo_link::discover(
                        &p.session,
                        &p.cfg,
                        Some(name),
                        Duration::from_millis(300),
                    )
                    .map_err(|e| e.to_string())?,
                    Err(LinkError::NotFound { .. }) => Vec::new(),
                    Err(e) => return Err(e.to_string()),
                };
                if found.is_empty() {
                    return Err(format!(
                        "no rollout model `{name}` announced within {:.1} s (discovery_ms) — {}",
                        p.cfg.timeouts.discovery().as_secs_f64(),
                        start_hint(name, false)
                    ));
                }
                let a = &found[index % found.len()];
                let c = PlantClient::connect(&p.session, &p.cfg, a).map_err(|e| e.to_string())?;
                let md = c.description();
                check_model_state(
                    &addr,
                    d,
                    &format!("model = zenoh{{ name = {name:?} }} ({a})"),
                    md.state_dim,
                    &md.state_names,
                )?;
                Box::new(c.remote_model().map_err(|e| e.to_string())?)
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

/// MPPI starts every rollout of a separate rollout model from the plant's
/// state, so the plant's state must be the model's state: the same length
/// and, where both name their entries, the same names. The error names
/// which side is which.
pub(crate) fn check_model_state(
    plant: &SimAddress,
    d: &hetbo_link::Description,
    model: &str,
    model_dim: usize,
    model_names: &[String],
) -> Result<(), String> {
    let same_names =
        d.state_names.is_empty() || model_names.is_empty() || d.state_names == model_names;
    if d.state_dim == model_dim && same_names {
        return Ok(());
    }
    Err(format!(
        "the plant's state does not fit the rollout model: plant {plant} (kind {}) has a state of {} values {:?}, {model} takes a state of {model_dim} values {:?}. MPPI starts each rollout from the plant's state, so they must be the same state — use model = \"plant\" to roll out on the plant itself, or a plant whose state is the model's",
        d.kind, d.state_dim, abbreviated(&d.state_names), abbreviated(model_names)
    ))
}

/// The first few names of a long list, and how many there are.
fn abbreviated(names: &[String]) -> String {
    if names.len() <= 6 {
        return names.join(", ");
    }
    format!("{}, … ({} in all)", names[..4].join(", "), names.len())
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

    #[test]
    fn a_plant_state_that_is_not_the_models_names_both_sides() {
        let json = r#"{"name":"pendulum","instance":"ab12cd34","kind":"fmu","state_dim":3,"obs_dim":2,"action_dim":1,"dt":0.05,"action_lo":[-2.0],"action_hi":[2.0],"state_names":["t","fmu_state_owner","fmu_state_handle"],"obs_names":["theta","theta_dot"],"action_names":["torque"],"rollout":true,"reward":false}"#;
        let mut d: hetbo_link::Description = serde_json::from_str(json).expect("description");
        let addr = SimAddress {
            name: "pendulum".into(),
            instance: "ab12cd34".into(),
        };
        let m = Builtin::from_name("pendulum").expect("pendulum");
        let names: Vec<String> = m.state_names().iter().map(|n| n.to_string()).collect();
        let e = check_model_state(&addr, &d, "model = \"pendulum\" (built-in)", 2, &names)
            .expect_err("a 3-value FMU state is not the pendulum's");
        for needle in [
            "plant pendulum/ab12cd34 (kind fmu) has a state of 3 values",
            "model = \"pendulum\" (built-in) takes a state of 2 values",
            "model = \"plant\"",
        ] {
            assert!(e.contains(needle), "`{needle}` not in: {e}");
        }
        // Same length, other names: still not the model's state.
        d.state_dim = 2;
        d.state_names = vec!["t".into(), "handle".into()];
        assert!(check_model_state(&addr, &d, "model", 2, &names).is_err());
        d.state_names = names.clone();
        assert!(check_model_state(&addr, &d, "model", 2, &names).is_ok());
    }
    use super::*;
}
