//! `pubsub.toml`: the Zenoh session and the key expression of every channel.
//!
//! The file is parsed once into [`LinkConfig`], validated (unknown keys,
//! malformed key expressions, missing placeholders and zero timeouts are
//! errors naming the field), and then trusted by the rest of the crate.
//!
//! It is the one schema of the file: the `[robot]` table's types are
//! [`robot`]'s, a submodule of this one, and hetbo-robot checks and drives
//! what they say.

use crate::error::{LinkError, Result};
use serde::Deserialize;
use std::path::Path;
use std::time::Duration;
use zenoh::key_expr::KeyExpr;

pub mod robot;
pub use robot::{
    AuthConfig, ClockMode, RobotConfig, StartMode, DEFAULT_PERIOD_S, DEFAULT_STATE_TIMEOUT_S,
};

/// The `pubsub.toml` committed at the repository root; the built-in default.
pub const DEFAULT_PUBSUB_TOML: &str = include_str!("../../../pubsub.toml");

/// What a session is for: it decides which settings of `pubsub.toml`
/// beyond `[session]` the session takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// Lockstep plants and their discovery: holds
    /// `session.cpu_dma_latency_us` when it is set.
    Lockstep,
    /// A robot (hetbo-robot): takes `[robot.auth]`.
    Robot,
}

/// Which side of the link a process is: it decides the endpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `hetbo run`, `hetbo ls`: listens; simulators connect to it.
    Runtime,
    /// `hetbo sim` and the Python bridges: connect to the runtime with retry.
    Simulator,
}

/// The whole `pubsub.toml`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// The Zenoh session.
    pub session: SessionConfig,
    /// Key expressions of every channel.
    pub keys: KeysConfig,
    /// Query and discovery timeouts; a field left out takes its default.
    #[serde(default)]
    pub timeouts: TimeoutsConfig,
    /// `[robot]`, optional: a robot reached by ROS 2 messages (docs/robot.md).
    #[serde(default)]
    pub robot: Option<RobotConfig>,
}

/// `[session]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SessionConfig {
    /// Zenoh mode: `peer` (no router) or `client` (through a router).
    pub mode: String,
    /// Multicast scouting (off: processes meet through explicit endpoints).
    pub multicast_scouting: bool,
    /// Gossip scouting: peers tell each other about peers they know.
    pub gossip_scouting: bool,
    /// First delay between connection attempts (ms).
    pub connect_retry_init_ms: u64,
    /// Longest delay between connection attempts (ms).
    pub connect_retry_max_ms: u64,
    /// Optional CPU wake-up latency request (µs) held by every process that
    /// opens a session with this file (see [`crate::latency`]).
    #[serde(default)]
    pub cpu_dma_latency_us: Option<u32>,
    /// Endpoints of the runtime side.
    pub runtime: Endpoints,
    /// Endpoints of simulators.
    pub simulator: Endpoints,
}

/// `listen` and `connect` endpoints of one role.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Endpoints {
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to (retried in the background until they answer).
    pub connect: Vec<String>,
}

/// `[keys]`: templates with `{name}` and `{instance}` placeholders.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KeysConfig {
    /// Describe queryable.
    pub describe: String,
    /// Reset queryable.
    pub reset: String,
    /// Step queryable.
    pub step: String,
    /// Rollout queryable.
    pub rollout: String,
    /// Liveliness token of a simulator.
    pub liveliness: String,
    /// State publication of a streaming plant.
    pub state: String,
    /// Action publication to a streaming plant.
    pub action: String,
}

/// `[timeouts]`, all in milliseconds. A field the file leaves out takes its
/// [`Default`], the value the committed `pubsub.toml` shows.
///
/// The query timeouts of a `zenoh{…}` plant come from one place,
/// [`LinkConfig::with_plant_timeout`]: the experiment's `zenoh{ timeout }`
/// when it gives one, else these.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TimeoutsConfig {
    /// Describe query.
    pub describe_ms: u64,
    /// Reset query.
    pub reset_ms: u64,
    /// Step query.
    pub step_ms: u64,
    /// Rollout query.
    pub rollout_ms: u64,
    /// How long discovery waits for a simulator not yet announced.
    pub discovery_ms: u64,
}

impl Default for TimeoutsConfig {
    fn default() -> Self {
        Self {
            describe_ms: 2000,
            reset_ms: 5000,
            step_ms: 2000,
            rollout_ms: 5000,
            discovery_ms: 5000,
        }
    }
}

impl TimeoutsConfig {
    /// Describe timeout.
    pub fn describe(&self) -> Duration {
        Duration::from_millis(self.describe_ms)
    }
    /// Reset timeout.
    pub fn reset(&self) -> Duration {
        Duration::from_millis(self.reset_ms)
    }
    /// Step timeout.
    pub fn step(&self) -> Duration {
        Duration::from_millis(self.step_ms)
    }
    /// Rollout timeout.
    pub fn rollout(&self) -> Duration {
        Duration::from_millis(self.rollout_ms)
    }
    /// Discovery timeout.
    pub fn discovery(&self) -> Duration {
        Duration::from_millis(self.discovery_ms)
    }
}

/// Command-line overrides of a [`LinkConfig`]; empty lists keep the file's values.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Replace the role's listen endpoints.
    pub listen: Vec<String>,
    /// Replace the role's connect endpoints.
    pub connect: Vec<String>,
    /// Replace every query timeout (not discovery).
    pub timeout_ms: Option<u64>,
}

fn cfg_err(source: &str, message: impl Into<String>) -> LinkError {
    LinkError::Config {
        source_name: source.to_string(),
        message: message.into(),
    }
}

/// Which placeholders a key template must contain.
const NEEDS_INSTANCE: bool = true;

impl LinkConfig {
    /// Parses and validates TOML text; `source` names it in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Self> {
        let cfg: LinkConfig = toml::from_str(text).map_err(|e| cfg_err(source, e.to_string()))?;
        cfg.validate(source)?;
        Ok(cfg)
    }

    /// Reads and validates a `pubsub.toml`.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| LinkError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// The committed default (the repository's `pubsub.toml`, compiled in).
    pub fn builtin() -> Self {
        // The file is part of the crate and checked by a unit test, so this
        // cannot fail for a user; fall back to a panic-free parse error path.
        match Self::from_toml(DEFAULT_PUBSUB_TOML, "built-in pubsub.toml") {
            Ok(c) => c,
            Err(e) => unreachable!("the committed pubsub.toml is invalid: {e}"),
        }
    }

    /// `path` if given, else `./pubsub.toml` if it exists, else the built-in default.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        match path {
            Some(p) => Self::from_file(p),
            None => {
                let local = Path::new("pubsub.toml");
                if local.is_file() {
                    Self::from_file(local)
                } else {
                    Ok(Self::builtin())
                }
            }
        }
    }

    /// Applies command-line overrides for `role` and re-validates.
    pub fn with_overrides(mut self, role: Role, o: &Overrides) -> Result<Self> {
        let ep = match role {
            Role::Runtime => &mut self.session.runtime,
            Role::Simulator => &mut self.session.simulator,
        };
        if !o.listen.is_empty() {
            ep.listen = o.listen.clone();
        }
        if !o.connect.is_empty() {
            ep.connect = o.connect.clone();
        }
        if let Some(t) = o.timeout_ms {
            let t_ = &mut self.timeouts;
            t_.describe_ms = t;
            t_.reset_ms = t;
            t_.step_ms = t;
            t_.rollout_ms = t;
        }
        self.validate("command line")?;
        Ok(self)
    }

    /// The query timeouts of a run on a `zenoh{…}` plant, in order of
    /// precedence: the experiment's `zenoh{ timeout = s }` when the script
    /// gives one (it replaces the describe, reset, step and rollout
    /// timeouts), else this file's `[timeouts]`, whose fields left out take
    /// the defaults. Discovery keeps `timeouts.discovery_ms` either way.
    pub fn with_plant_timeout(mut self, script_timeout_s: Option<f64>) -> Result<Self> {
        let Some(s) = script_timeout_s else {
            return Ok(self);
        };
        let ms = s * 1000.0;
        if !(0.5..=3_600_000.0).contains(&ms) {
            return Err(cfg_err(
                "the experiment",
                format!("zenoh{{ timeout = {s} }}: must be between 0.001 and 3600 seconds"),
            ));
        }
        let ms = ms.round() as u64;
        let t = &mut self.timeouts;
        t.describe_ms = ms;
        t.reset_ms = ms;
        t.step_ms = ms;
        t.rollout_ms = ms;
        Ok(self)
    }

    /// Only the given endpoints for `role` (tests and embedded use).
    pub fn with_endpoints(self, role: Role, listen: &[String], connect: &[String]) -> Result<Self> {
        let mut s = self;
        let ep = match role {
            Role::Runtime => &mut s.session.runtime,
            Role::Simulator => &mut s.session.simulator,
        };
        ep.listen = listen.to_vec();
        ep.connect = connect.to_vec();
        s.validate("endpoints")?;
        Ok(s)
    }

    fn validate(&self, src: &str) -> Result<()> {
        match self.session.mode.as_str() {
            "peer" => {}
            // Across machines every process connects to a Zenoh router (docs/cluster.md).
            "client" => {
                for (role, ep) in [
                    ("runtime", &self.session.runtime),
                    ("simulator", &self.session.simulator),
                ] {
                    if !ep.listen.is_empty() {
                        return Err(cfg_err(src, format!("session.mode = \"client\": a client does not listen; session.{role}.listen must be [] (it is {:?}); connect to the router instead", ep.listen)));
                    }
                }
            }
            m => {
                return Err(cfg_err(
                    src,
                    format!("session.mode = {m:?}: use \"peer\" (processes meet through explicit endpoints) or \"client\" (every process connects to a Zenoh router)"),
                ))
            }
        }
        if self.session.connect_retry_init_ms == 0
            || self.session.connect_retry_max_ms < self.session.connect_retry_init_ms
        {
            return Err(cfg_err(
                src,
                "session.connect_retry_init_ms must be > 0 and ≤ connect_retry_max_ms",
            ));
        }
        for (role, ep) in [
            ("runtime", &self.session.runtime),
            ("simulator", &self.session.simulator),
        ] {
            for (kind, list) in [("listen", &ep.listen), ("connect", &ep.connect)] {
                for e in list {
                    check_endpoint(e)
                        .map_err(|m| cfg_err(src, format!("session.{role}.{kind}: {m}")))?;
                }
            }
        }
        let k = &self.keys;
        for (field, tpl, inst) in [
            ("describe", &k.describe, NEEDS_INSTANCE),
            ("reset", &k.reset, NEEDS_INSTANCE),
            ("step", &k.step, NEEDS_INSTANCE),
            ("rollout", &k.rollout, NEEDS_INSTANCE),
            ("liveliness", &k.liveliness, NEEDS_INSTANCE),
            ("state", &k.state, !NEEDS_INSTANCE),
            ("action", &k.action, !NEEDS_INSTANCE),
        ] {
            check_template(tpl, inst)
                .map_err(|m| cfg_err(src, format!("keys.{field} = {tpl:?}: {m}")))?;
        }
        let t = &self.timeouts;
        for (f, v) in [
            ("describe_ms", t.describe_ms),
            ("reset_ms", t.reset_ms),
            ("step_ms", t.step_ms),
            ("rollout_ms", t.rollout_ms),
            ("discovery_ms", t.discovery_ms),
        ] {
            if v == 0 || v > 3_600_000 {
                return Err(cfg_err(
                    src,
                    format!("timeouts.{f} = {v}: must be between 1 and 3600000 ms"),
                ));
            }
        }
        Ok(())
    }

    /// The Zenoh configuration of a session for `role` and `purpose`: the
    /// `[session]` settings, and for a robot its `[robot.auth]` access
    /// control (docs/cluster.md: lockstep sessions take none).
    pub fn zenoh_config_for(&self, role: Role, purpose: Purpose) -> Result<zenoh::Config> {
        let mut c = self.zenoh_config(role)?;
        if let (Purpose::Robot, Some(robot)) = (purpose, &self.robot) {
            robot.auth.apply(&mut c)?;
        }
        Ok(c)
    }

    /// The Zenoh configuration of a session for `role`: the `[session]`
    /// settings alone.
    pub fn zenoh_config(&self, role: Role) -> Result<zenoh::Config> {
        let s = &self.session;
        let ep = match role {
            Role::Runtime => &s.runtime,
            Role::Simulator => &s.simulator,
        };
        let mut c = zenoh::Config::default();
        let mut set = |k: &str, v: String| {
            c.insert_json5(k, &v)
                .map_err(|e| LinkError::zenoh(format!("config {k} = {v}"), e))
        };
        set("mode", js(&s.mode))?;
        set("listen/endpoints", js(&ep.listen))?;
        set("connect/endpoints", js(&ep.connect))?;
        set(
            "scouting/multicast/enabled",
            s.multicast_scouting.to_string(),
        )?;
        set("scouting/gossip/enabled", s.gossip_scouting.to_string())?;
        // Retry connecting in the background forever, quickly at first, so a
        // simulator started before the runtime meets it soon after it starts.
        set("connect/timeout_ms", "-1".into())?;
        set("connect/exit_on_failure", "false".into())?;
        if s.mode == "client" {
            // A client meets nobody without its router: opening waits for
            // it at most discovery_ms, then fails instead of hanging.
            set("connect/timeout_ms", self.timeouts.discovery_ms.to_string())?;
            set("connect/exit_on_failure", "true".into())?;
        }
        set(
            "connect/retry",
            format!(
                "{{\"period_init_ms\": {}, \"period_max_ms\": {}, \"period_increase_factor\": 2.0}}",
                s.connect_retry_init_ms, s.connect_retry_max_ms
            ),
        )?;
        // A busy listen port is an error at open, not a silent retry.
        set("listen/exit_on_failure", "true".into())?;
        // Session open waits at most this long for the configured peers.
        set("scouting/delay", "200".into())?;
        Ok(c)
    }

    /// Key expressions of one simulator instance.
    pub fn instance_keys(&self, name: &str, instance: &str) -> Result<InstanceKeys> {
        check_chunk("name", name)?;
        check_chunk("instance", instance)?;
        let k = &self.keys;
        let f = |t: &String| -> Result<KeyExpr<'static>> {
            let s = fill(t, name, instance);
            KeyExpr::try_from(s.clone()).map_err(|e| cfg_err("keys", format!("{s}: {e}")))
        };
        Ok(InstanceKeys {
            describe: f(&k.describe)?,
            reset: f(&k.reset)?,
            step: f(&k.step)?,
            rollout: f(&k.rollout)?,
            liveliness: f(&k.liveliness)?,
        })
    }

    /// The liveliness key expression matching all instances of `name`, or
    /// all simulators when `name` is `None`.
    pub fn liveliness_pattern(&self, name: Option<&str>) -> Result<KeyExpr<'static>> {
        if let Some(n) = name {
            check_chunk("name", n)?;
        }
        let s = fill(&self.keys.liveliness, name.unwrap_or("*"), "*");
        KeyExpr::try_from(s.clone()).map_err(|e| cfg_err("keys.liveliness", format!("{s}: {e}")))
    }

    /// Splits a liveliness key into (name, instance) using the template.
    pub fn parse_liveliness(&self, key: &str) -> Option<(String, String)> {
        let tpl: Vec<&str> = self.keys.liveliness.split('/').collect();
        let got: Vec<&str> = key.split('/').collect();
        if tpl.len() != got.len() {
            return None;
        }
        let (mut name, mut inst) = (None, None);
        for (t, g) in tpl.iter().zip(&got) {
            match *t {
                "{name}" => name = Some(g.to_string()),
                "{instance}" => inst = Some(g.to_string()),
                lit if lit != *g => return None,
                _ => {}
            }
        }
        Some((name?, inst?))
    }
}

/// A small config value as a JSON5 literal (strings and string lists only).
fn js<T: serde::Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// Key expressions of one simulator instance, ready to query.
#[derive(Debug, Clone)]
pub struct InstanceKeys {
    /// Describe queryable.
    pub describe: KeyExpr<'static>,
    /// Reset queryable.
    pub reset: KeyExpr<'static>,
    /// Step queryable.
    pub step: KeyExpr<'static>,
    /// Rollout queryable.
    pub rollout: KeyExpr<'static>,
    /// Liveliness token.
    pub liveliness: KeyExpr<'static>,
}

fn fill(t: &str, name: &str, instance: &str) -> String {
    t.replace("{name}", name).replace("{instance}", instance)
}

/// A name or instance must be one key-expression chunk without wildcards.
pub fn check_chunk(what: &str, v: &str) -> Result<()> {
    let bad = v.is_empty()
        || v.chars()
            .any(|c| matches!(c, '/' | '*' | '$' | '?' | '#' | '{' | '}') || c.is_whitespace());
    if bad {
        return Err(LinkError::Config {
            source_name: what.to_string(),
            message: format!("{what} {v:?} must be a non-empty word without '/', '*', '$', '?', '#', braces or spaces"),
        });
    }
    Ok(())
}

/// What is wrong with a key template of `[keys]`.
#[derive(Debug, thiserror::Error)]
enum TemplateError {
    #[error("must contain {{name}} exactly once, as a whole chunk between slashes")]
    Name,
    #[error("must contain {{instance}} exactly once, as a whole chunk between slashes")]
    Instance,
    #[error("must not contain {{instance}} (streaming channels are per plant)")]
    PerPlant,
    #[error("unknown placeholder (only {{name}} and {{instance}} exist)")]
    Placeholder,
    #[error("not a valid key expression: {0}")]
    KeyExpr(#[source] zenoh::Error),
    #[error("{0} must not contain wildcards")]
    Wildcard(String),
}

fn check_template(t: &str, needs_instance: bool) -> std::result::Result<(), TemplateError> {
    let chunks: Vec<&str> = t.split('/').collect();
    let count = |p: &str| chunks.iter().filter(|c| **c == p).count();
    if count("{name}") != 1 {
        return Err(TemplateError::Name);
    }
    let ni = count("{instance}");
    if needs_instance && ni != 1 {
        return Err(TemplateError::Instance);
    }
    if !needs_instance && ni != 0 {
        return Err(TemplateError::PerPlant);
    }
    if chunks
        .iter()
        .any(|c| c.contains('{') && *c != "{name}" && *c != "{instance}")
    {
        return Err(TemplateError::Placeholder);
    }
    let sample = fill(t, "n", "i");
    let ke = zenoh::key_expr::keyexpr::new(&sample).map_err(TemplateError::KeyExpr)?;
    if sample.contains('*') || sample.contains('$') {
        return Err(TemplateError::Wildcard(ke.to_string()));
    }
    Ok(())
}

/// What is wrong with an endpoint of `[session]`.
#[derive(Debug, thiserror::Error)]
enum EndpointError {
    #[error("{endpoint:?} is not an endpoint: {source}")]
    Parse {
        endpoint: String,
        #[source]
        source: zenoh::Error,
    },
    #[error("{0:?}: this hetbo was built without TLS; tls/ endpoints need `cargo build --release --features tls` (docs/robot.md)")]
    NoTls(String),
    #[error("{0:?}: only tcp/ endpoints (and tls/ in a build with --features tls) are supported")]
    Protocol(String),
}

fn check_endpoint(e: &str) -> std::result::Result<(), EndpointError> {
    let ep: zenoh::config::EndPoint = e.parse().map_err(|source| EndpointError::Parse {
        endpoint: e.to_string(),
        source,
    })?;
    match ep.protocol().as_str() {
        "tcp" => Ok(()),
        "tls" if cfg!(feature = "tls") => Ok(()),
        "tls" => Err(EndpointError::NoTls(e.to_string())),
        _ => Err(EndpointError::Protocol(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_file_is_valid() {
        let c = LinkConfig::from_toml(DEFAULT_PUBSUB_TOML, "pubsub.toml").unwrap();
        assert_eq!(
            c.session.runtime.listen,
            vec!["tcp/127.0.0.1:7447".to_string()]
        );
        assert_eq!(
            c.session.simulator.connect,
            vec!["tcp/127.0.0.1:7447".to_string()]
        );
        assert!(!c.session.multicast_scouting);
        let k = c.instance_keys("pendulum", "a1b2c3d4").unwrap();
        assert_eq!(k.step.as_str(), "hetbo/sim/pendulum/a1b2c3d4/step");
        assert_eq!(k.liveliness.as_str(), "hetbo/alive/pendulum/a1b2c3d4");
        assert_eq!(
            c.liveliness_pattern(None).unwrap().as_str(),
            "hetbo/alive/*/*"
        );
        assert_eq!(
            c.parse_liveliness("hetbo/alive/pendulum/x1"),
            Some(("pendulum".into(), "x1".into()))
        );
        assert_eq!(c.parse_liveliness("hetbo/alive/pendulum"), None);
        c.zenoh_config(Role::Runtime).unwrap();
        c.zenoh_config(Role::Simulator).unwrap();
    }

    /// The committed file shows the defaults; a file may leave them out;
    /// an experiment's `zenoh{ timeout }` wins over both.
    #[test]
    fn timeouts_default_and_the_plant_timeout_wins() {
        let c = LinkConfig::from_toml(DEFAULT_PUBSUB_TOML, "pubsub.toml").unwrap();
        assert_eq!(c.timeouts, TimeoutsConfig::default());
        let i = DEFAULT_PUBSUB_TOML.find("\n[timeouts]\n").unwrap() + 1;
        let j = DEFAULT_PUBSUB_TOML[i..].find("discovery_ms").unwrap() + i;
        let j = DEFAULT_PUBSUB_TOML[j..].find('\n').unwrap() + j;
        let partial = format!(
            "{}[timeouts]\nstep_ms = 700\n{}",
            &DEFAULT_PUBSUB_TOML[..i],
            &DEFAULT_PUBSUB_TOML[j..]
        );
        let p = LinkConfig::from_toml(&partial, "partial.toml").unwrap();
        assert_eq!(p.timeouts.step_ms, 700);
        assert_eq!(p.timeouts.reset_ms, TimeoutsConfig::default().reset_ms);
        let kept = p.clone().with_plant_timeout(None).unwrap();
        assert_eq!(kept.timeouts, p.timeouts);
        let s = p.with_plant_timeout(Some(0.25)).unwrap().timeouts;
        assert_eq!(
            (
                s.describe_ms,
                s.reset_ms,
                s.step_ms,
                s.rollout_ms,
                s.discovery_ms
            ),
            (250, 250, 250, 250, 5000)
        );
        for bad in [0.0, 1e-6, 4000.0, f64::NAN] {
            let e = LinkConfig::builtin()
                .with_plant_timeout(Some(bad))
                .unwrap_err()
                .to_string();
            assert!(e.contains("zenoh{ timeout = "), "{e}");
        }
    }

    #[test]
    fn cpu_dma_latency_is_optional_and_typed() {
        let c = LinkConfig::from_toml(DEFAULT_PUBSUB_TOML, "pubsub.toml").unwrap();
        assert_eq!(c.session.cpu_dma_latency_us, None);
        let with = DEFAULT_PUBSUB_TOML.replace(
            "connect_retry_max_ms = 1000\n",
            "connect_retry_max_ms = 1000\ncpu_dma_latency_us = 0\n",
        );
        let c = LinkConfig::from_toml(&with, "t.toml").unwrap();
        assert_eq!(c.session.cpu_dma_latency_us, Some(0));
        let bad = with.replace("cpu_dma_latency_us = 0", "cpu_dma_latency_us = -1");
        let e = LinkConfig::from_toml(&bad, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cpu_dma_latency_us"), "{e}");
    }

    #[test]
    fn unknown_key_is_rejected() {
        let t = DEFAULT_PUBSUB_TOML.replace("[timeouts]", "[timeouts]\nstep_msec = 3");
        let e = LinkConfig::from_toml(&t, "x.toml").unwrap_err().to_string();
        assert!(e.contains("step_msec"), "{e}");
    }

    #[test]
    fn bad_templates_are_rejected() {
        let base = LinkConfig::builtin();
        for (bad, why) in [
            ("hetbo/sim/{name}/step", "{instance}"),
            ("hetbo/sim/{instance}/step", "{name}"),
            ("hetbo/sim/x{name}/{instance}/step", "{name}"),
            ("hetbo//{name}/{instance}", "key expression"),
            ("hetbo/*/{name}/{instance}", "wildcards"),
            ("hetbo/{name}/{instance}/{other}", "placeholder"),
        ] {
            let mut c = base.clone();
            c.keys.step = bad.to_string();
            let e = c.validate("t").unwrap_err().to_string();
            assert!(e.contains("keys.step") && e.contains(why), "{bad}: {e}");
        }
        let mut c = base.clone();
        c.keys.state = "hetbo/robot/{name}/{instance}/state".into();
        assert!(c.validate("t").is_err());
    }

    #[test]
    fn overrides_replace_endpoints_and_are_checked() {
        let o = Overrides {
            connect: vec!["tcp/127.0.0.1:7448".into()],
            ..Default::default()
        };
        let c = LinkConfig::builtin()
            .with_overrides(Role::Simulator, &o)
            .unwrap();
        assert_eq!(
            c.session.simulator.connect,
            vec!["tcp/127.0.0.1:7448".to_string()]
        );
        let o = Overrides {
            listen: vec!["127.0.0.1:7448".into()],
            ..Default::default()
        };
        let e = LinkConfig::builtin()
            .with_overrides(Role::Runtime, &o)
            .unwrap_err()
            .to_string();
        assert!(e.contains("session.runtime.listen"), "{e}");
        let o = Overrides {
            timeout_ms: Some(0),
            ..Default::default()
        };
        assert!(LinkConfig::builtin()
            .with_overrides(Role::Runtime, &o)
            .is_err());
    }

    #[test]
    fn names_must_be_single_chunks() {
        let c = LinkConfig::builtin();
        for bad in ["", "a/b", "a*", "a b", "$x"] {
            assert!(c.instance_keys(bad, "i").is_err(), "{bad:?}");
            assert!(c.instance_keys("n", bad).is_err(), "{bad:?}");
        }
    }
}
