//! `plant = zenoh{…}`: external simulators over Zenoh, one request per
//! reset and step ([`PlantClient`]), found by liveliness; and remote rollout
//! models (`model = zenoh{…}` or `model = "plant"`), found the same way.

use super::{Observed, Plant, PlantShape};
use crate::error::{PlantError, RunnerError};
use hetbo_control::RolloutModel;
use hetbo_link::{LinkConfig, LinkError, PlantClient, RemoteModel, Role, Session, SimAddress};
use hetbo_mppi::{BoxError, Dynamics};
use hetbo_script::spec::{ExperimentSpec, OptionValue, PlantSpec};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The simulators of a `zenoh{…}` plant, found on the runtime's session.
pub struct Simulators {
    /// The session.
    pub session: Session,
    /// The link configuration, with the experiment's endpoints and timeout.
    pub cfg: LinkConfig,
    /// One instance per worker.
    pub found: Vec<SimAddress>,
    /// The experiment's `zenoh{ options }`, sent with describe and reset.
    pub options: hetbo_link::Options,
}

/// Opens the runtime's session for the experiment's `zenoh{…}` plant and
/// waits for `workers` instances (`None` = every one announced).
pub fn open(
    spec: &ExperimentSpec,
    cfg: LinkConfig,
    workers: Option<usize>,
) -> Result<Simulators, RunnerError> {
    let PlantSpec::Zenoh {
        name,
        endpoints,
        options,
        ..
    } = &spec.plant
    else {
        return Err(RunnerError::Config("not a zenoh{…} plant".into()));
    };
    let options = wire_options(options)?;
    let mut cfg = cfg;
    if !endpoints.is_empty() {
        let listen = cfg.session.runtime.listen.clone();
        cfg = cfg.with_endpoints(Role::Runtime, &listen, endpoints)?;
    }
    // The script's `zenoh{ timeout }` when it gives one, else
    // pubsub.toml's [timeouts] (discovery's describe queries too).
    cfg = cfg.with_plant_timeout(spec.plant.query_timeout_s())?;
    let session = hetbo_link::open_session(&cfg, Role::Runtime)?;
    let found = discover_n(&session, &cfg, name, workers)?;
    Ok(Simulators {
        session,
        cfg,
        found,
        options,
    })
}

/// Binds to simulator `addr` and describes its shape.
pub fn connect(
    session: &Session,
    cfg: &LinkConfig,
    addr: &SimAddress,
    options: hetbo_link::Options,
) -> Result<(PlantClient, PlantShape), RunnerError> {
    let plant = PlantClient::connect_with(session, cfg, addr, options)?;
    let shape = PlantShape::of(addr.to_string(), plant.description());
    Ok((plant, shape))
}

impl Plant for PlantClient {
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>, PlantError> {
        Ok(PlantClient::reset(self, Some(seed))?.state)
    }

    fn step(&mut self, action: &[f64]) -> Result<Observed, PlantError> {
        let r = PlantClient::step(self, action)?;
        Ok(Observed {
            obs: r.obs,
            state: r.state,
            reward: r.reward,
            terminated: r.terminated,
        })
    }

    fn rollouts(&self) -> Option<Result<Box<dyn RolloutModel>, RunnerError>> {
        Some(
            self.remote_model()
                .map(|m| Box::new(LinkRollouts::new(m)) as Box<dyn RolloutModel>)
                .map_err(RunnerError::from),
        )
    }
}

/// A remote rollout model that notes when its simulator stopped answering,
/// so that MPPI's error can be told apart from a refused request.
pub struct LinkRollouts {
    model: RemoteModel,
    lost: AtomicBool,
}

impl LinkRollouts {
    /// Watches `model`.
    pub fn new(model: RemoteModel) -> Self {
        Self {
            model,
            lost: AtomicBool::new(false),
        }
    }
}

impl Dynamics for LinkRollouts {
    fn state_dim(&self) -> usize {
        self.model.state_dim()
    }
    fn obs_dim(&self) -> usize {
        self.model.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.model.action_dim()
    }
    fn dt(&self) -> f64 {
        self.model.dt()
    }
    fn rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        self.model
            .query_rollout(state, controls, m, horizon, out)
            .map_err(|e| {
                if matches!(e, LinkError::NoAnswer { .. } | LinkError::Zenoh { .. }) {
                    self.lost.store(true, Ordering::Relaxed);
                }
                Box::new(e) as BoxError
            })
    }
}

impl RolloutModel for LinkRollouts {
    fn dynamics(&self) -> &dyn Dynamics {
        self
    }
    fn link_lost(&self) -> bool {
        self.lost.load(Ordering::Relaxed)
    }
}

/// The rollout model `model = zenoh{ name }` for worker `index`: one of the
/// instances announced, and its shape (for the state check).
pub fn remote_model(
    session: &Session,
    cfg: &LinkConfig,
    name: &str,
    index: usize,
) -> Result<(LinkRollouts, PlantShape), RunnerError> {
    let found = match hetbo_link::wait_for(session, cfg, name, None, cfg.timeouts.discovery()) {
        Ok(_) => hetbo_link::discover(session, cfg, Some(name), Duration::from_millis(300))?,
        Err(LinkError::NotFound { .. }) => Vec::new(),
        Err(e) => return Err(e.into()),
    };
    if found.is_empty() {
        return Err(RunnerError::Config(format!(
            "no rollout model `{name}` announced within {:.1} s (discovery_ms); {} — {}",
            cfg.timeouts.discovery().as_secs_f64(),
            announced_instead(session, cfg),
            start_hint(name, false)
        )));
    }
    let a = &found[index % found.len()];
    let c = PlantClient::connect(session, cfg, a)?;
    let shape = PlantShape::of(a.to_string(), c.description());
    Ok((LinkRollouts::new(c.remote_model()?), shape))
}

/// The simulators that did announce themselves, for a plant name that
/// none answered to (a misspelt name is then plain to see).
fn announced_instead(session: &Session, cfg: &LinkConfig) -> String {
    match hetbo_link::discover(session, cfg, None, Duration::from_millis(300)) {
        Ok(all) if !all.is_empty() => {
            let mut names: Vec<String> = all.iter().map(|a| a.name.clone()).collect();
            names.sort();
            names.dedup();
            format!(
                "the simulators that announced themselves are named {}",
                names
                    .iter()
                    .map(|n| format!("`{n}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
        Ok(_) => "no simulator of any name announced itself".into(),
        Err(e) => format!("listing the announced simulators failed: {e}"),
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
    options: &BTreeMap<String, OptionValue>,
) -> Result<hetbo_link::Options, RunnerError> {
    let mut out = hetbo_link::Options::new();
    for (k, v) in options {
        let j = match v {
            OptionValue::Number(x) => serde_json::Number::from_f64(*x)
                .map(serde_json::Value::Number)
                .ok_or_else(|| {
                    RunnerError::Config(format!(
                        "zenoh{{ options.{k} = {x} }}: an option must be a finite number"
                    ))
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
) -> Result<Vec<SimAddress>, RunnerError> {
    let start = Instant::now();
    let deadline = start + cfg.timeouts.discovery().max(Duration::from_millis(500));
    let settle = Duration::from_millis(cfg.session.connect_retry_max_ms.max(300));
    let (mut found, mut last_new) = (Vec::new(), start);
    loop {
        let now_found = hetbo_link::discover(session, cfg, Some(name), Duration::from_millis(300))?;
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
        _ if found.is_empty() => Err(RunnerError::Config(format!(
            "no simulator `{name}` answered on {key} within {:.1} s (discovery_ms); {}; the runtime listens on {:?} — {}",
            cfg.timeouts.discovery().as_secs_f64(),
            announced_instead(session, cfg),
            cfg.session.runtime.listen,
            start_hint(name, false)
        ))),
        Some(n) if found.len() < n => Err(RunnerError::Config(format!(
            "--workers {n}: only {} simulator(s) `{name}` announced on {key} ({}) — {}",
            found.len(),
            found.iter().map(|a| a.instance.clone()).collect::<Vec<_>>().join(", "),
            start_hint(name, true)
        ))),
        Some(n) => Ok(found.into_iter().take(n).collect()),
        None => Ok(found),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::EpisodeError;

    #[test]
    fn only_a_dead_link_loses_an_episode() {
        let lost = PlantError::Link(hetbo_link::LinkError::NoAnswer {
            key: "hetbo/sim/pendulum/a/step".into(),
            timeout: std::time::Duration::from_millis(10),
        });
        assert!(matches!(EpisodeError::from(lost), EpisodeError::Lost(_)));
        let refused = PlantError::Link(hetbo_link::LinkError::NoRollout("pendulum/a".into()));
        assert!(matches!(
            EpisodeError::from(refused),
            EpisodeError::Fatal(_)
        ));
    }
}
