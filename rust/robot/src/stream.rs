//! The streaming plant: a robot reached over Zenoh with ROS 2 messages.
//!
//! Unlike a lockstep simulator, a robot owns its time. The plant subscribes
//! to the robot's `nav_msgs/msg/Odometry`, and at a fixed control period
//! publishes the MPPI action as a `geometry_msgs/msg/Twist` (see
//! [`crate::ros2`] for the encoding and key conventions). The control loop is
//! Algorithm 2's inner loop (paper §IV) with the plant's clock in charge:
//! [`StreamPlant::step`] publishes the action and returns the newest state at
//! the next tick; a step that arrives after its tick is a missed deadline,
//! counted in [`StreamStats`].
//!
//! Safety: a robot never keeps driving on a dead controller.
//! * No odometry within `state_timeout` → a zero Twist is published and the
//!   step fails with [`StreamError::NoState`].
//! * A controller error inside [`run_episode`] → zero Twist, then the error.
//! * A controller that stalls (no step for `state_timeout`) → the plant's
//!   watchdog thread publishes a zero Twist; the next step fails with
//!   [`StreamError::Stalled`].
//! * Dropping the plant publishes a zero Twist.
//! * A killed controller process cannot publish anything: the robot's own
//!   watchdog must stop it (`scripts/sim/robot_sim.py --cmd-timeout`).
//!
//! Episode start: an operator-defined reset query (the robot answers with
//! its first Odometry, as `robot_sim.py` does) or a wait-for-start (fresh
//! odometry with the robot at rest). See `docs/robot.md`.

use crate::ros2::{self, KeyStyle, Odometry, RmwAttachment, Twist};
pub use hetbo_link::config::{
    AuthConfig, ClockMode, RobotConfig, StartMode, DEFAULT_PERIOD_S, DEFAULT_STATE_TIMEOUT_S,
};
use hetbo_link::{LinkConfig, LinkError, Purpose, Role};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use thiserror::Error;
use zenoh::Wait;

/// Errors of the streaming plant. Every error that ends an episode is raised
/// after a zero command has been published (or its publication failed, which
/// is reported too).
#[derive(Debug, Error)]
pub enum StreamError {
    /// A `[robot]` setting is invalid.
    #[error("pubsub.toml [robot]: {0}")]
    Config(String),
    /// A robot of the fleet has an invalid setting.
    #[error("pubsub.toml [robot]: fleet robot `{namespace}`: {source}")]
    Fleet {
        /// The robot's namespace.
        namespace: String,
        /// What is wrong with it.
        #[source]
        source: Box<StreamError>,
    },
    /// The link refused the robot's session settings (pubsub.toml's
    /// session keys or `[robot.auth]`).
    #[error(transparent)]
    Link(Box<LinkError>),
    /// Opening the Zenoh session, a publisher or a subscriber failed.
    #[error("zenoh: {what}: {message}")]
    Zenoh {
        /// What was being done.
        what: String,
        /// Zenoh's message.
        message: String,
    },
    /// No odometry arrived in time; the robot was sent a zero command.
    #[error("no odometry on `{key}` for {waited:.3} s (state_timeout {timeout:.3} s): robot stopped with a zero cmd_vel and the episode aborted — is the robot (or scripts/sim/robot_sim.py) running and publishing odom?")]
    NoState {
        /// Odometry key expression.
        key: String,
        /// Time since the last odometry (or since the wait began).
        waited: f64,
        /// Configured timeout.
        timeout: f64,
    },
    /// The reset query got no usable answer.
    #[error("episode start: no robot answered the reset query on `{key}` within {timeout:.3} s ({detail}) — start the robot's reset service, or set [robot] start = \"wait\"")]
    NoReset {
        /// Query key.
        key: String,
        /// Timeout.
        timeout: f64,
        /// What went wrong.
        detail: String,
    },
    /// `start = "wait"`: no odometry, or none with the robot at rest, arrived in time.
    #[error("episode start (start = \"wait\"): waited {timeout:.3} s (start_timeout) for odometry on `{key}` showing the robot at rest (|v| and |ω| ≤ {rest_speed}), but {detail} — check that the robot (or scripts/sim/robot_sim.py) is running, publishes odom and stands still at the start")]
    NoStart {
        /// Odometry key expression.
        key: String,
        /// How long the start waited (`start_timeout`).
        timeout: f64,
        /// `rest_speed`.
        rest_speed: f64,
        /// What arrived instead.
        detail: String,
    },
    /// The controller did not step in time; the watchdog stopped the robot.
    #[error("controller stalled: no action for more than {timeout:.3} s, the plant's watchdog sent a zero cmd_vel and the episode aborted")]
    Stalled {
        /// Configured timeout.
        timeout: f64,
    },
    /// The controller failed; the robot was stopped.
    #[error("controller error at step {step}: {message}; robot stopped with a zero cmd_vel and the episode aborted")]
    Controller {
        /// Step index.
        step: usize,
        /// The controller's error.
        message: String,
    },
    /// An action of the wrong length or with a non-finite entry.
    #[error("action {action:?} at step {step}: {reason}; robot stopped with a zero cmd_vel")]
    BadAction {
        /// Step index.
        step: usize,
        /// The action.
        action: Vec<f64>,
        /// What is wrong.
        reason: String,
    },
    /// Step called before reset.
    #[error("step before reset: call reset() to start an episode")]
    NotReset,
    /// A name could not form a key expression.
    #[error(transparent)]
    Ros2(#[from] ros2::Ros2Error),
}

/// Result of this module.
pub type Result<T, E = StreamError> = std::result::Result<T, E>;

/// A link error on the robot's path (its session, its `[robot]` table) as
/// the robot says it: a `[robot]` setting or a refused session config is
/// [`StreamError::Config`], a session Zenoh did not open
/// [`StreamError::Zenoh`], any other refusal keeps the link's error
/// ([`StreamError::Link`]).
impl From<LinkError> for StreamError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::Robot(m) => Self::Config(m),
            LinkError::Zenoh { what, message } => Self::Zenoh { what, message },
            other => Self::Link(Box::new(other)),
        }
    }
}

fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> StreamError {
    let what = what.into();
    move |e| StreamError::Zenoh {
        what,
        message: e.to_string(),
    }
}

/// A checked robot configuration with the key expressions resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// Raw settings.
    pub config: RobotConfig,
    /// The control period in robot seconds (`period`, or its default).
    pub period: f64,
    /// The state timeout in wall seconds (`state_timeout`, or its default).
    pub state_timeout: f64,
    /// Key style.
    pub style: KeyStyle,
    /// Where actions are published.
    pub cmd_key: String,
    /// Where odometry is subscribed.
    pub odom_key: String,
    /// Reset query key.
    pub reset_key: String,
}

/// The checks of a `[robot]` table that need the ROS 2 key conventions, and
/// the merge with the experiment's `robot{ period, timeout }`: what makes a
/// [`RobotConfig`] (the schema, in hetbo-link's `pubsub.toml`) a robot to
/// drive.
pub trait RobotSettings: Sized {
    /// Takes the experiment's `robot{ period, timeout }`: each setting has
    /// one source. A value only one side gives is taken; both giving
    /// different values is an error naming both (a safety setting is never
    /// silently replaced).
    fn with_experiment(self, period: Option<f64>, timeout: Option<f64>) -> Result<Self>;
    /// Checks every field and resolves the key expressions of every robot:
    /// the fleet's, in order, or the one robot's.
    fn validate_fleet(&self) -> Result<Vec<RobotSpec>>;
    /// Checks every field and resolves the key expressions (of the fleet's
    /// first robot when there is a fleet: [`RobotSettings::validate_fleet`]
    /// gives them all).
    fn validate(&self) -> Result<RobotSpec>;
}

impl RobotSettings for RobotConfig {
    fn with_experiment(mut self, period: Option<f64>, timeout: Option<f64>) -> Result<Self> {
        for (field, script, mine) in [
            ("period", period, &mut self.period),
            ("timeout", timeout, &mut self.state_timeout),
        ] {
            let key = if field == "timeout" {
                "state_timeout"
            } else {
                "period"
            };
            match (script, *mine) {
                (Some(a), Some(b)) if a != b => {
                    return Err(StreamError::Config(format!(
                        "{key} = {b} conflicts with the experiment's robot{{ {field} = {a} }}: the {key} has one source; remove one of them"
                    )))
                }
                (Some(a), _) => *mine = Some(a),
                (None, _) => {}
            }
        }
        Ok(self)
    }

    fn validate_fleet(&self) -> Result<Vec<RobotSpec>> {
        if self.fleet.is_empty() {
            return Ok(vec![self.validate()?]);
        }
        self.validate()?;
        self.fleet
            .iter()
            .map(|ns| {
                let one = RobotConfig {
                    namespace: Some(ns.clone()),
                    fleet: Vec::new(),
                    ..self.clone()
                };
                one.validate().map_err(|e| StreamError::Fleet {
                    namespace: ns.clone(),
                    source: Box::new(e),
                })
            })
            .collect()
    }

    fn validate(&self) -> Result<RobotSpec> {
        let bad = |f: &str, why: String| Err(StreamError::Config(format!("{f}: {why}")));
        if let (Some(ns), false) = (&self.namespace, self.fleet.is_empty()) {
            return bad(
                "namespace",
                format!("`{ns}` beside fleet = {:?}: a fleet names every robot's namespace; remove one of them", self.fleet),
            );
        }
        for (i, ns) in self.fleet.iter().enumerate() {
            if ns.trim_matches('/').is_empty() {
                return bad("fleet", format!("entry {} is an empty namespace", i + 1));
            }
            if self.fleet[..i].contains(ns) {
                return bad(
                    "fleet",
                    format!("`{ns}` is listed twice: two workers would drive one robot"),
                );
            }
        }
        if self.fleet.len() > 1 && !self.reset_key.contains("{namespace}") {
            return bad(
                "reset_key",
                format!("`{}` has no {{namespace}}: every robot of the fleet would answer the same reset", self.reset_key),
            );
        }
        let period = self.period.unwrap_or(DEFAULT_PERIOD_S);
        let state_timeout = self.state_timeout.unwrap_or(DEFAULT_STATE_TIMEOUT_S);
        for (name, v) in [
            ("period", period),
            ("time_scale", self.time_scale),
            ("state_timeout", state_timeout),
            ("start_timeout", self.start_timeout),
            ("rest_speed", self.rest_speed),
            ("max_v", self.max_v),
            ("max_omega", self.max_omega),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return bad(name, format!("must be a finite number > 0, got {v}"));
            }
        }
        let style = match self.keys.as_str() {
            "bridge" => KeyStyle::Bridge {
                prefix: self.bridge_prefix.clone(),
            },
            "rmw" => KeyStyle::RmwZenoh {
                domain: self.domain,
            },
            other => {
                return bad(
                    "keys",
                    format!("`{other}` is neither \"bridge\" nor \"rmw\""),
                )
            }
        };
        let cmd_key = ros2::topic_key(
            &style,
            self.namespace(),
            &self.cmd_topic,
            ros2::TWIST_DDS_TYPE,
            ros2::TWIST_TYPE_HASH,
        )?;
        // Subscribe to any type hash: distributions before Jazzy publish others.
        let odom_key = ros2::topic_key(
            &style,
            self.namespace(),
            &self.odom_topic,
            ros2::ODOMETRY_DDS_TYPE,
            "*",
        )?;
        let ns = self.namespace().trim_matches('/');
        let reset_key = self
            .reset_key
            .replace("{namespace}", ns)
            .trim_matches('/')
            .to_string();
        for (what, k) in [
            ("cmd key", &cmd_key),
            ("odom key", &odom_key),
            ("reset_key", &reset_key),
        ] {
            if zenoh::key_expr::KeyExpr::try_from(k.as_str()).is_err() {
                return bad(what, format!("`{k}` is not a valid Zenoh key expression"));
            }
        }
        let a = &self.auth;
        if a.user.is_some() != a.password_env.is_some() {
            return bad("auth", "user and password_env go together".into());
        }
        if a.certificate.is_some() != a.private_key.is_some() {
            return bad("auth", "certificate and private_key go together".into());
        }
        Ok(RobotSpec {
            config: self.clone(),
            period,
            state_timeout,
            style,
            cmd_key,
            odom_key,
            reset_key,
        })
    }
}

/// The Zenoh config of a robot deployment: the session settings of
/// `pubsub.toml` for `role` plus its `[robot.auth]` access control.
pub fn robot_zenoh_config(cfg: &LinkConfig, role: Role) -> Result<zenoh::Config> {
    if let Some(robot) = &cfg.robot {
        robot.validate()?;
    }
    Ok(cfg.zenoh_config_for(role, Purpose::Robot)?)
}

/// Opens the Zenoh session of a robot deployment for `role`: the `[robot]`
/// table checked, then hetbo-link's one session opener with the session
/// settings plus `[robot.auth]` ([`robot_zenoh_config`]).
pub fn open_robot_session(cfg: &LinkConfig, role: Role) -> Result<zenoh::Session> {
    if let Some(robot) = &cfg.robot {
        robot.validate()?;
    }
    Ok(hetbo_link::open_session_for(cfg, role, Purpose::Robot)?)
}

/// Counters of one episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StreamStats {
    /// Steps taken.
    pub steps: usize,
    /// Steps whose action came after its tick (wall clock only).
    pub missed_deadlines: usize,
    /// Largest lateness past a tick, in wall seconds.
    pub max_overrun: f64,
    /// Odometry messages received.
    pub odometry: u64,
    /// Odometry payloads that failed to decode (ignored, counted).
    pub bad_odometry: u64,
    /// Zero commands sent by the safety paths.
    pub zero_commands: u64,
}

#[derive(Default)]
struct Latest {
    odom: Option<Odometry>,
    count: u64,
    bad: u64,
    at: Option<Instant>,
    last_error: Option<String>,
}

type Shared = Arc<(Mutex<Latest>, Condvar)>;

/// Publishes Twists with the rmw_zenoh attachment where needed.
struct CmdSender {
    session: zenoh::Session,
    key: String,
    rmw: bool,
    gid: [u8; 16],
    seq: Mutex<i64>,
}

impl CmdSender {
    fn send(&self, t: &Twist) -> Result<()> {
        let payload = ros2::encode_twist(t);
        let mut put = self.session.put(&self.key, payload);
        if self.rmw {
            let mut seq = self.seq.lock().unwrap_or_else(|p| p.into_inner());
            *seq += 1;
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as i64)
                .unwrap_or(0);
            let att = RmwAttachment {
                sequence_number: *seq,
                source_timestamp: stamp,
                source_gid: self.gid,
            };
            put = put.attachment(att.encode().to_vec());
        }
        put.wait()
            .map_err(zerr(format!("publishing cmd_vel on `{}`", self.key)))
    }
}

struct Watchdog {
    last_step: Mutex<Instant>,
    armed: AtomicBool,
    fired: AtomicBool,
    stop: AtomicBool,
}

/// A robot as a plant: see the module docs.
pub struct StreamPlant {
    spec: RobotSpec,
    session: zenoh::Session,
    sender: Arc<CmdSender>,
    latest: Shared,
    _sub: zenoh::pubsub::Subscriber<()>,
    watchdog: Arc<Watchdog>,
    dog_thread: Option<std::thread::JoinHandle<()>>,
    stats: StreamStats,
    t0: Option<Instant>,
    tick: u64,
    seen: u64,
}

impl StreamPlant {
    /// Subscribes to the robot's odometry and prepares the command publisher
    /// on an open session.
    pub fn open(session: &zenoh::Session, spec: RobotSpec) -> Result<Self> {
        let latest: Shared = Arc::new((Mutex::new(Latest::default()), Condvar::new()));
        let l2 = latest.clone();
        let sub = session
            .declare_subscriber(&spec.odom_key)
            .callback(move |sample| {
                let decoded = ros2::decode_odometry(&sample.payload().to_bytes());
                let (m, cv) = &*l2;
                let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
                match decoded {
                    Ok(o) => {
                        g.odom = Some(o);
                        g.count += 1;
                        g.at = Some(Instant::now());
                    }
                    Err(e) => {
                        g.bad += 1;
                        g.last_error = Some(e.to_string());
                    }
                }
                cv.notify_all();
            })
            .wait()
            .map_err(zerr(format!(
                "subscribing to odometry on `{}`",
                spec.odom_key
            )))?;
        let sender = Arc::new(CmdSender {
            session: session.clone(),
            key: spec.cmd_key.clone(),
            rmw: matches!(spec.style, KeyStyle::RmwZenoh { .. }),
            gid: session.zid().to_le_bytes(),
            seq: Mutex::new(0),
        });
        let watchdog = Arc::new(Watchdog {
            last_step: Mutex::new(Instant::now()),
            armed: AtomicBool::new(false),
            fired: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let (dog, snd) = (watchdog.clone(), sender.clone());
        let timeout = Duration::from_secs_f64(spec.state_timeout);
        let dog_thread = std::thread::Builder::new()
            .name("hetbo-robot-watchdog".into())
            .spawn(move || {
                while !dog.stop.load(Ordering::Acquire) {
                    std::thread::sleep(Duration::from_millis(5).min(timeout / 4));
                    if !dog.armed.load(Ordering::Acquire) {
                        continue;
                    }
                    let last = *dog.last_step.lock().unwrap_or_else(|p| p.into_inner());
                    if last.elapsed() > timeout {
                        dog.armed.store(false, Ordering::Release);
                        dog.fired.store(true, Ordering::Release);
                        // Best effort: the error surfaces at the next step.
                        let _ = snd.send(&Twist::zero());
                    }
                }
            })
            .map_err(|e| StreamError::Zenoh {
                what: "starting the watchdog thread".into(),
                message: e.to_string(),
            })?;
        Ok(Self {
            spec,
            session: session.clone(),
            sender,
            latest,
            _sub: sub,
            watchdog,
            dog_thread: Some(dog_thread),
            stats: StreamStats::default(),
            t0: None,
            tick: 0,
            seen: 0,
        })
    }

    /// The resolved configuration.
    pub fn spec(&self) -> &RobotSpec {
        &self.spec
    }

    /// Counters of the current (or last) episode.
    pub fn stats(&self) -> &StreamStats {
        &self.stats
    }

    /// Observation length: `[x, y, yaw, v, ω]`.
    pub fn obs_dim(&self) -> usize {
        5
    }

    /// Action length: `[v, ω]`.
    pub fn action_dim(&self) -> usize {
        2
    }

    /// Publishes a zero command (the robot stops) and disarms the watchdog.
    pub fn stop(&mut self) -> Result<()> {
        self.watchdog.armed.store(false, Ordering::Release);
        self.stats.zero_commands += 1;
        self.sender.send(&Twist::zero())
    }

    /// Ends an episode: the zero command and, on the lockstep clock, the
    /// reading that command advances the robot to. Waiting for it puts the
    /// zero before the next reset: else it can reach the robot after that
    /// reset and step the new episode once at rest, and its reading can be
    /// taken for the new episode's first, so that an episode's return would
    /// depend on message timing, not only on its seed.
    pub fn finish(&mut self) -> Result<()> {
        let before = {
            let (m, _) = &*self.latest;
            m.lock().unwrap_or_else(|p| p.into_inner()).count
        };
        self.stop()?;
        if matches!(self.spec.config.clock, ClockMode::Lockstep) {
            let timeout = Duration::from_secs_f64(self.spec.state_timeout);
            self.wait_newer(before, timeout)
                .map_err(|e| StreamError::Zenoh {
                    what: "waiting for the robot to apply the final zero command".into(),
                    message: e.to_string(),
                })?;
        }
        Ok(())
    }

    /// Stops the robot because of `e` (the controller failed): `e`, or
    /// the error of sending the zero command after it.
    pub fn abort(&mut self, e: StreamError) -> StreamError {
        match self.stop() {
            Ok(()) => e,
            Err(z) => StreamError::Zenoh {
                what: format!("sending the zero command after: {e}"),
                message: z.to_string(),
            },
        }
    }

    /// Starts an episode (reset query or wait-for-start) and returns the
    /// first observation.
    pub fn reset(&mut self) -> Result<Vec<f64>> {
        self.reset_seeded(None)
    }

    /// [`Self::reset`] for the episode with this seed: a reset query carries
    /// it as its payload (decimal ASCII), so that a simulated robot can make
    /// its own noise a function of the episode (robot_sim's odometry noise);
    /// a robot's reset service may ignore it. `None` sends no payload.
    pub fn reset_seeded(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        self.watchdog.armed.store(false, Ordering::Release);
        self.watchdog.fired.store(false, Ordering::Release);
        self.stats = StreamStats::default();
        let (start, timeout) = (
            self.spec.config.start,
            Duration::from_secs_f64(self.spec.config.start_timeout),
        );
        let obs = match start {
            StartMode::Query => self.reset_by_query(timeout, seed)?,
            StartMode::Wait => self.wait_for_start(timeout)?,
        };
        let (m, _) = &*self.latest;
        self.seen = m.lock().unwrap_or_else(|p| p.into_inner()).count;
        self.t0 = Some(Instant::now());
        self.tick = 0;
        *self
            .watchdog
            .last_step
            .lock()
            .unwrap_or_else(|p| p.into_inner()) = Instant::now();
        self.watchdog.armed.store(true, Ordering::Release);
        Ok(obs)
    }

    /// The reset query, sent again until a reply comes or `timeout` is
    /// spent. A query sent before the session's link to the robot is up
    /// finds no queryable and ends at once with no reply, whichever side
    /// listens; so "no reply" is retried within the timeout. A reply — an
    /// Odometry, or an error the robot sends — ends the wait.
    fn reset_by_query(&mut self, timeout: Duration, seed: Option<u64>) -> Result<Vec<f64>> {
        let key = self.spec.reset_key.clone();
        let fail = |detail: String| StreamError::NoReset {
            key: key.clone(),
            timeout: timeout.as_secs_f64(),
            detail,
        };
        let start = Instant::now();
        let mut attempts = 0u32;
        loop {
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Err(fail(format!(
                    "no reply to {attempts} attempt(s) — no queryable on the key, or the link to the robot never came up"
                )));
            }
            attempts += 1;
            let mut query = self.session.get(&key).timeout(left);
            if let Some(seed) = seed {
                query = query.payload(seed.to_string());
            }
            let replies = query
                .wait()
                .map_err(|e| fail(format!("query failed: {e}")))?;
            // The channel closes at the query's timeout, or at once when no
            // queryable matched; the margin is a backstop.
            if let Ok(Some(reply)) = replies.recv_timeout(left + Duration::from_millis(200)) {
                return match reply.result() {
                    Ok(sample) => {
                        let o = ros2::decode_odometry(&sample.payload().to_bytes())
                            .map_err(|e| fail(format!("reply is not an Odometry: {e}")))?;
                        Ok(o.planar_state().to_vec())
                    }
                    // Zenoh's own reply at the query's timeout: no answer.
                    Err(e) if e.payload().to_bytes().as_ref() == b"Timeout" => continue,
                    Err(e) => Err(fail(format!(
                        "error reply: {:?}",
                        e.payload().try_to_string()
                    ))),
                };
            }
            std::thread::sleep(
                Duration::from_millis(20).min(timeout.saturating_sub(start.elapsed())),
            );
        }
    }

    fn wait_for_start(&mut self, timeout: Duration) -> Result<Vec<f64>> {
        let rest = self.spec.config.rest_speed;
        let start = Instant::now();
        let (m, cv) = &*self.latest;
        let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
        let first = g.count;
        loop {
            if g.count > first {
                if let Some(o) = &g.odom {
                    let s = o.planar_state();
                    if s[3].abs() <= rest && s[4].abs() <= rest {
                        return Ok(s.to_vec());
                    }
                }
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                let detail = match (&g.odom, g.count - first) {
                    (_, 0) => "no odometry arrived".to_string(),
                    (Some(o), n) => {
                        let s = o.planar_state();
                        format!(
                            "the robot was moving in all {n} odometry message(s) (last |v| = {:.3}, |ω| = {:.3})",
                            s[3].abs(),
                            s[4].abs()
                        )
                    }
                    (None, n) => format!("{n} odometry message(s) arrived, none decodable"),
                };
                return Err(StreamError::NoStart {
                    key: self.spec.odom_key.clone(),
                    timeout: timeout.as_secs_f64(),
                    rest_speed: rest,
                    detail,
                });
            }
            g = cv
                .wait_timeout(g, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    /// Publishes `action = [v, ω]` (clamped to the limits) and returns the
    /// state at the next control tick. Any error has stopped the robot.
    pub fn step(&mut self, action: &[f64]) -> Result<Vec<f64>> {
        let step = self.stats.steps;
        let Some(t0) = self.t0 else {
            return Err(StreamError::NotReset);
        };
        if self.watchdog.fired.load(Ordering::Acquire) {
            let e = StreamError::Stalled {
                timeout: self.spec.state_timeout,
            };
            return Err(self.abort(e));
        }
        if action.len() != 2 || action.iter().any(|a| !a.is_finite()) {
            let reason = if action.len() != 2 {
                format!("expected 2 entries [v, omega], got {}", action.len())
            } else {
                "non-finite entry".into()
            };
            let e = StreamError::BadAction {
                step,
                action: action.to_vec(),
                reason,
            };
            return Err(self.abort(e));
        }
        let cfg = self.spec.config.clone();
        let v = action[0].clamp(-cfg.max_v, cfg.max_v);
        let w = action[1].clamp(-cfg.max_omega, cfg.max_omega);
        *self
            .watchdog
            .last_step
            .lock()
            .unwrap_or_else(|p| p.into_inner()) = Instant::now();
        let before = {
            let (m, _) = &*self.latest;
            m.lock().unwrap_or_else(|p| p.into_inner()).count
        };
        if let Err(e) = self.sender.send(&Twist::planar(v, w)) {
            return Err(self.abort(e));
        }
        self.stats.steps += 1;
        let timeout = Duration::from_secs_f64(self.spec.state_timeout);
        let obs = match cfg.clock {
            ClockMode::Lockstep => self.wait_newer(before, timeout),
            ClockMode::Wall => {
                let period = Duration::from_secs_f64(self.spec.period / cfg.time_scale);
                let now = Instant::now();
                let this_tick = t0 + period.mul_f64(self.tick as f64);
                // Lateness of this action against its own tick.
                if self.tick > 0 && now > this_tick + period / 10 {
                    self.stats.missed_deadlines += 1;
                    let late = (now - this_tick).as_secs_f64();
                    self.stats.max_overrun = self.stats.max_overrun.max(late);
                    // Skip the ticks already gone instead of bunching commands.
                    self.tick = ((now - t0).as_secs_f64() / period.as_secs_f64()).floor() as u64;
                }
                self.tick += 1;
                let next = t0 + period.mul_f64(self.tick as f64);
                std::thread::sleep(next.saturating_duration_since(Instant::now()));
                self.latest_fresh(timeout)
            }
        };
        match obs {
            Ok(o) => {
                *self
                    .watchdog
                    .last_step
                    .lock()
                    .unwrap_or_else(|p| p.into_inner()) = Instant::now();
                Ok(o)
            }
            Err(e) => Err(self.abort(e)),
        }
    }

    fn sync_stats(&mut self, g: &Latest) {
        self.stats.odometry = g.count - self.seen.min(g.count);
        self.stats.bad_odometry = g.bad;
    }

    fn wait_newer(&mut self, before: u64, timeout: Duration) -> Result<Vec<f64>> {
        let start = Instant::now();
        let latest = self.latest.clone();
        let (m, cv) = &*latest;
        let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if g.count > before {
                if let Some(o) = &g.odom {
                    let s = o.planar_state().to_vec();
                    self.sync_stats(&g);
                    return Ok(s);
                }
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                self.sync_stats(&g);
                return Err(StreamError::NoState {
                    key: self.spec.odom_key.clone(),
                    waited: start.elapsed().as_secs_f64(),
                    timeout: timeout.as_secs_f64(),
                });
            }
            g = cv
                .wait_timeout(g, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    fn latest_fresh(&mut self, timeout: Duration) -> Result<Vec<f64>> {
        let latest = self.latest.clone();
        let (m, _) = &*latest;
        let g = m.lock().unwrap_or_else(|p| p.into_inner());
        self.sync_stats(&g);
        let age = g.at.map(|t| t.elapsed());
        match (&g.odom, age) {
            (Some(o), Some(a)) if a <= timeout => Ok(o.planar_state().to_vec()),
            _ => Err(StreamError::NoState {
                key: self.spec.odom_key.clone(),
                waited: age.map(|a| a.as_secs_f64()).unwrap_or(f64::INFINITY),
                timeout: timeout.as_secs_f64(),
            }),
        }
    }
}

impl Drop for StreamPlant {
    fn drop(&mut self) {
        // A plant that goes away leaves the robot stopped.
        let _ = self.sender.send(&Twist::zero());
        self.watchdog.stop.store(true, Ordering::Release);
        if let Some(h) = self.dog_thread.take() {
            let _ = h.join();
        }
    }
}

/// What one streamed episode did.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeTrace {
    /// Observation after reset, then after each step.
    pub obs: Vec<Vec<f64>>,
    /// The actions sent.
    pub actions: Vec<Vec<f64>>,
    /// Counters.
    pub stats: StreamStats,
}

/// Runs one episode of `steps` control periods: reset, then `controller`
/// (e.g. an MPPI step) on each state and [`StreamPlant::step`]. A controller
/// error stops the robot and aborts; at the end the robot is stopped.
pub fn run_episode<F>(plant: &mut StreamPlant, steps: usize, controller: F) -> Result<EpisodeTrace>
where
    F: FnMut(&[f64]) -> std::result::Result<Vec<f64>, Box<dyn std::error::Error + Send + Sync>>,
{
    run_episode_seeded(plant, None, steps, controller)
}

/// [`run_episode`] whose reset is told the episode's seed
/// ([`StreamPlant::reset_seeded`]).
pub fn run_episode_seeded<F>(
    plant: &mut StreamPlant,
    seed: Option<u64>,
    steps: usize,
    mut controller: F,
) -> Result<EpisodeTrace>
where
    F: FnMut(&[f64]) -> std::result::Result<Vec<f64>, Box<dyn std::error::Error + Send + Sync>>,
{
    let mut obs = vec![plant.reset_seeded(seed)?];
    let mut actions = Vec::with_capacity(steps);
    for k in 0..steps {
        let s = obs.last().cloned().unwrap_or_default();
        let a = match controller(&s) {
            Ok(a) => a,
            Err(e) => {
                let err = StreamError::Controller {
                    step: k,
                    message: e.to_string(),
                };
                return Err(plant.abort(err));
            }
        };
        let next = plant.step(&a)?;
        actions.push(a);
        obs.push(next);
    }
    plant.finish()?;
    Ok(EpisodeTrace {
        obs,
        actions,
        stats: plant.stats().clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        let spec = RobotConfig::default()
            .validate()
            .expect("defaults are valid");
        assert_eq!(spec.cmd_key, "robot/cmd_vel");
        assert_eq!(spec.odom_key, "robot/odom");
        assert_eq!(spec.reset_key, "robot/hetbo/reset");
    }

    #[test]
    fn period_and_state_timeout_have_one_source() {
        let d = RobotConfig::default().validate().expect("valid");
        assert_eq!((d.period, d.state_timeout), (0.02, 0.1));
        let file = RobotConfig::from_pubsub_toml("[robot]\nstate_timeout = 0.2\n").expect("parses");
        // The file alone, the experiment alone, both agreeing.
        let s = file
            .clone()
            .with_experiment(None, None)
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(s.state_timeout, 0.2);
        let s = RobotConfig::default()
            .with_experiment(Some(0.05), Some(0.3))
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!((s.period, s.state_timeout), (0.05, 0.3));
        let s = file
            .clone()
            .with_experiment(None, Some(0.2))
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(s.state_timeout, 0.2);
        // Both, different: an error naming both.
        let e = file.with_experiment(None, Some(1.0)).expect_err("conflict");
        let m = e.to_string();
        assert!(
            m.contains("state_timeout = 0.2") && m.contains("robot{ timeout = 1 }"),
            "{m}"
        );
        let p = RobotConfig::from_pubsub_toml("[robot]\nperiod = 0.05\n").unwrap();
        assert!(p.with_experiment(Some(0.02), None).is_err());
    }

    #[test]
    fn rmw_keys() {
        let c = RobotConfig::from_pubsub_toml(
            "[robot]\nkeys = \"rmw\"\ndomain = 3\nnamespace = \"r1\"\n",
        )
        .expect("parses");
        let spec = c.validate().expect("valid");
        assert_eq!(
            spec.cmd_key,
            format!(
                "3/r1/cmd_vel/{}/{}",
                ros2::TWIST_DDS_TYPE,
                ros2::TWIST_TYPE_HASH
            )
        );
        assert_eq!(
            spec.odom_key,
            format!("3/r1/odom/{}/*", ros2::ODOMETRY_DDS_TYPE)
        );
    }

    #[test]
    fn a_fleet_resolves_each_robots_keys_in_order() {
        let c =
            RobotConfig::from_pubsub_toml("[robot]\nfleet = [\"r1\", \"r2\"]\n").expect("parses");
        let specs = c.validate_fleet().expect("valid");
        let keys: Vec<(&str, &str, &str)> = specs
            .iter()
            .map(|s| {
                (
                    s.cmd_key.as_str(),
                    s.odom_key.as_str(),
                    s.reset_key.as_str(),
                )
            })
            .collect();
        assert_eq!(
            keys,
            [
                ("r1/cmd_vel", "r1/odom", "r1/hetbo/reset"),
                ("r2/cmd_vel", "r2/odom", "r2/hetbo/reset")
            ]
        );
        // One robot is a fleet of one; validate() gives the fleet's first.
        assert_eq!(c.validate().expect("valid").cmd_key, "r1/cmd_vel");
        let one = RobotConfig::default().validate_fleet().expect("valid");
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].cmd_key, "robot/cmd_vel");
    }

    #[test]
    fn a_bad_fleet_is_named() {
        for (toml, needle) in [
            ("namespace = \"a\"\nfleet = [\"b\", \"c\"]", "beside fleet"),
            ("fleet = [\"a\", \"b\", \"a\"]", "`a` is listed twice"),
            ("fleet = [\"a\", \"/\"]", "entry 2 is an empty namespace"),
            (
                "fleet = [\"a\", \"b\"]\nreset_key = \"reset\"",
                "every robot of the fleet",
            ),
        ] {
            let c = RobotConfig::from_pubsub_toml(&format!("[robot]\n{toml}\n")).expect("parses");
            let e = c.validate_fleet().expect_err(toml).to_string();
            assert!(e.contains(needle), "{toml}: {e}");
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let e =
            RobotConfig::from_pubsub_toml("[robot]\nperiood = 0.1\n").expect_err("typo rejected");
        assert!(e.to_string().contains("periood"), "{e}");
        let c = RobotConfig::from_pubsub_toml("[robot]\nperiod = -1.0\n").expect("parses");
        assert!(c
            .validate()
            .expect_err("negative")
            .to_string()
            .contains("period"));
        let c = RobotConfig::from_pubsub_toml("[robot]\nkeys = \"dds\"\n").expect("parses");
        assert!(c.validate().is_err());
        let c = RobotConfig::from_pubsub_toml("[robot.auth]\nuser = \"a\"\n").expect("parses");
        assert!(c
            .validate()
            .expect_err("no password")
            .to_string()
            .contains("password_env"));
    }

    #[test]
    fn a_robot_session_refused_by_its_auth_names_the_setting_once() {
        let text = format!(
            "{}\n[robot.auth]\nuser = \"hetbo\"\npassword_env = \"HETBO_TEST_PASSWORD_NEVER_SET_41c9\"\n",
            hetbo_link::config::DEFAULT_PUBSUB_TOML
        );
        let cfg = LinkConfig::from_toml(&text, "pubsub.toml").expect("parses");
        let Err(e) = open_robot_session(&cfg, Role::Runtime) else {
            panic!("no password, yet the session opened");
        };
        assert!(matches!(e, StreamError::Config(_)), "{e:?}");
        assert_eq!(
            e.to_string(),
            "pubsub.toml [robot]: auth.password_env: environment variable `HETBO_TEST_PASSWORD_NEVER_SET_41c9` is not set"
        );
    }
}
