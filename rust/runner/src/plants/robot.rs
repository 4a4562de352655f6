//! The robot path of a run: Algorithm 2's episodes on a streaming plant
//! (`plant = robot{…}`), a robot or `scripts/sim/robot_sim.py` reached over
//! Zenoh with ROS 2 messages ([`hetbo_robot::stream`]).
//!
//! Each episode runs through [`Plant`] and the one episode loop
//! ([`crate::episode::run`]): it starts through the robot's reset query or
//! a wait-for-start (`[robot] start` in `pubsub.toml`), then MPPI on the
//! experiment's rollout model (the kinematic unicycle, paper §V-E) computes
//! one action per control period; the return is the sum of the task's
//! rewards (−cost) over the observed states, as on a lockstep plant. The
//! robot keeps its own time, so it is driven to the episode's last step
//! even after the task's `done`, where the return stops. A robot error (no
//! odometry in time, a controller error, a stalled controller) has already
//! stopped the robot with a zero cmd_vel when it reaches the runner; it
//! stops the run, and the journal keeps the finished episodes for
//! `hetbo resume`.

use super::{Observed, Plant, PlantShape};
use crate::engine::{EpisodeError, EpisodeFailure};
use crate::error::{PlantError, RunnerError};
use hetbo_control::RolloutModel;
use hetbo_link::{LinkConfig, Role, Session};
use hetbo_mppi::{Builtin, Dynamics, ModelDynamics, Unicycle};
use hetbo_robot::{RobotSettings, RobotSpec, StreamError, StreamPlant};
use hetbo_script::spec::{ExperimentSpec, ModelSpec, PlantSpec};

/// A robot plant resolved from the experiment's `robot{…}` and the
/// `[robot]` table of `pubsub.toml`.
#[derive(Debug, Clone)]
pub struct RobotTarget {
    /// The experiment's robot name (a label in the journal and messages).
    pub name: String,
    /// Keys, clock, start mode, limits, with the experiment's control period
    /// and state timeout.
    pub spec: RobotSpec,
}

impl RobotTarget {
    /// Label of the plant for the journal.
    pub fn label(&self) -> String {
        format!("{} (robot {})", self.name, self.spec.cmd_key)
    }
}

/// Resolves the robots, one per worker, and opens the runtime's session
/// with their access control (`[robot.auth]`). The control period and the
/// state timeout come from the experiment's `robot{ period, timeout }` or
/// from `[robot]` (one of them, or both agreeing; else their defaults);
/// everything else comes from `[robot]` (defaults when the table is absent).
/// `--workers N` drives the first N robots of `[robot] fleet` (all of them
/// when N is not given); without a fleet there is one robot and one worker.
pub fn open(
    spec: &ExperimentSpec,
    cfg: LinkConfig,
    workers: Option<usize>,
) -> Result<(Session, LinkConfig, Vec<RobotTarget>), RunnerError> {
    let PlantSpec::Robot {
        name,
        period_s,
        endpoints,
        timeout_s,
        options,
    } = &spec.plant
    else {
        return Err(RunnerError::Config("not a robot plant".into()));
    };
    let what = format!("plant = robot{{ name = {name:?} }} ({})", spec.origin);
    if let Some(k) = options.keys().next() {
        return Err(RunnerError::Config(format!(
            "{what}: options.{k}: a robot takes no options; its keys, clock and start mode are the [robot] table of pubsub.toml (docs/robot.md)"
        )));
    }
    let mut cfg = cfg;
    if !endpoints.is_empty() {
        let listen = cfg.session.runtime.listen.clone();
        cfg = cfg
            .with_endpoints(Role::Runtime, &listen, endpoints)
            .map_err(|source| RunnerError::LinkAt {
                what: format!("{what}: endpoints"),
                source,
            })?;
    }
    // period and state_timeout have one source each: the experiment's
    // robot{ period, timeout } or pubsub.toml's [robot]; both is an error
    // unless they agree.
    let with_robot = |source| RunnerError::Robot {
        what: format!("{what} with pubsub.toml [robot]"),
        source,
    };
    let rc = cfg
        .robot
        .clone()
        .unwrap_or_default()
        .with_experiment(*period_s, *timeout_s)
        .map_err(with_robot)?;
    let mut specs = rc.validate_fleet().map_err(with_robot)?;
    match workers {
        Some(0) => {
            return Err(RunnerError::Config(format!(
                "{what}: --workers 0: a run needs at least one robot"
            )))
        }
        Some(n) if n > specs.len() => {
            let have = if rc.fleet.is_empty() {
                format!("one robot (namespace `{}`)", rc.namespace())
            } else {
                format!("{} robots (fleet = {:?})", specs.len(), rc.fleet)
            };
            return Err(RunnerError::Config(format!(
                "{what}: --workers {n}, but pubsub.toml's [robot] has {have}: a robot is driven by one worker; list one namespace per worker in [robot] fleet (docs/robot.md) or use --workers {}",
                specs.len()
            )));
        }
        Some(n) => specs.truncate(n),
        None => {}
    }
    cfg.robot = Some(rc);
    let session = hetbo_robot::open_robot_session(&cfg, Role::Runtime).map_err(|source| {
        RunnerError::Robot {
            what: what.clone(),
            source,
        }
    })?;
    let targets = specs
        .into_iter()
        .map(|spec| RobotTarget {
            name: name.clone(),
            spec,
        })
        .collect();
    Ok((session, cfg, targets))
}

/// MPPI's rollout model for a robot: a built-in with the robot's state
/// `[x, y, yaw, v, ω]` and action `[v, ω]`; the unicycle steps at the
/// control period.
fn rollout_model(spec: &ExperimentSpec, period: f64) -> Result<Box<dyn RolloutModel>, RunnerError> {
    let name = match &spec.model {
        ModelSpec::Builtin(n) => n,
        ModelSpec::Plant => {
            return Err(RunnerError::Config("model = \"plant\": a robot has no rollout service; use model = \"unicycle\"".into()))
        }
        ModelSpec::Remote { name, .. } => {
            return Err(RunnerError::Config(format!(
                "model = zenoh{{ name = {name:?} }}: a remote rollout model is not supported with a robot plant; use model = \"unicycle\""
            )))
        }
    };
    let m = match Builtin::from_name(name)? {
        Builtin::Unicycle(u) => Builtin::Unicycle(Unicycle { dt: period, ..u }),
        other => other,
    };
    let d = ModelDynamics(m);
    if d.state_dim() != 5 || d.action_dim() != 2 {
        return Err(RunnerError::Config(format!(
            "model = {name:?} has state length {} and action length {}; a robot's state is [x, y, yaw, v, omega] and its action [v, omega] (use \"unicycle\")",
            d.state_dim(),
            d.action_dim()
        )));
    }
    Ok(Box::new(d))
}

/// A streaming robot as a [`Plant`]: reset is the robot's own, told the
/// episode's seed (a simulated robot may seed its noise with it; a real
/// one has no use for it), each step waits for the next control tick, and
/// the robot is stopped at the end of every episode and on every error.
/// After an error the robot is not driven again: an episode already
/// queued would otherwise wait for it once more.
pub struct RobotPlant {
    stream: StreamPlant,
    target: RobotTarget,
    failed: Option<String>,
}

/// Subscribes to robot `target`'s odometry on `session` and checks the
/// experiment's task and rollout model against the robot's state and
/// action: the plant, its shape, and MPPI's rollout model.
pub fn connect(
    spec: &ExperimentSpec,
    session: &Session,
    target: &RobotTarget,
) -> Result<(RobotPlant, PlantShape, Box<dyn RolloutModel>), RunnerError> {
    if spec.task.obs_dim != 5 || spec.task.action_dim != 2 {
        return Err(RunnerError::Config(format!(
            "task `{}` ({}) has obs_dim {} and action_dim {}, but a robot's observation is [x, y, yaw, v, omega] (5) and its action [v, omega] (2)",
            spec.task.name, spec.task.origin, spec.task.obs_dim, spec.task.action_dim
        )));
    }
    let model = rollout_model(spec, target.spec.period)?;
    let stream =
        StreamPlant::open(session, target.spec.clone()).map_err(|source| RunnerError::Robot {
            what: format!("robot `{}`", target.name),
            source,
        })?;
    // Let the odometry subscription and the command publisher reach the
    // robot before the first reset (Zenoh declarations propagate
    // asynchronously; a command sent earlier could be lost).
    std::thread::sleep(std::time::Duration::from_millis(500));
    let shape = PlantShape {
        label: target.label(),
        kind: "robot".into(),
        obs_dim: 5,
        action_dim: 2,
        state_dim: 5,
        state_names: Vec::new(),
        // A robot's episodes depend on its clock and its odometry.
        deterministic: false,
    };
    let plant = RobotPlant {
        stream,
        target: target.clone(),
        failed: None,
    };
    Ok((plant, shape, model))
}

impl RobotPlant {
    /// Says which robot failed and how the run goes on, and remembers it.
    fn failed(&mut self, e: StreamError) -> String {
        let s = &self.target.spec;
        let msg = format!(
            "robot `{}` (cmd_vel `{}`, odom `{}`): {e}. The run stops here; its journal keeps the finished episodes — check the robot, then continue with `hetbo resume <run dir>`",
            self.target.name, s.cmd_key, s.odom_key
        );
        self.failed = Some(msg.clone());
        msg
    }

    fn stopped(&mut self, e: StreamError) -> PlantError {
        PlantError::Stopped(self.failed(e))
    }
}

impl Plant for RobotPlant {
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>, PlantError> {
        if let Some(msg) = &self.failed {
            return Err(PlantError::Stopped(msg.clone()));
        }
        // The seed goes to the robot's reset: robot_sim seeds its odometry
        // noise with it, so methods meet the same localisation error.
        self.stream
            .reset_seeded(Some(seed))
            .map_err(|e| self.stopped(e))
    }

    fn step(&mut self, action: &[f64]) -> Result<Observed, PlantError> {
        let obs = self.stream.step(action).map_err(|e| self.stopped(e))?;
        Ok(Observed {
            state: obs.clone(),
            obs,
            reward: None,
            terminated: false,
        })
    }

    fn finish(&mut self) -> Result<(), PlantError> {
        self.stream.finish().map_err(|e| self.stopped(e))
    }

    fn abort(&mut self, step: usize, error: EpisodeError) -> EpisodeError {
        let message = match error {
            EpisodeError::Lost(m) | EpisodeError::Fatal(m) => m.to_string(),
        };
        let e = self.stream.abort(StreamError::Controller { step, message });
        EpisodeFailure::RobotStopped(self.failed(e)).into()
    }

    fn runs_past_done(&self) -> bool {
        true
    }
}
