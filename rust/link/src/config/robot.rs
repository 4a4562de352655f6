//! `[robot]`: a robot reached by ROS 2 messages (hetbo-robot drives it), as
//! `pubsub.toml` writes it. Only the schema and its defaults live here, with
//! the access control it writes into a Zenoh config; hetbo-robot checks the
//! settings and resolves the ROS 2 key expressions.

use crate::error::LinkError;
use serde::Deserialize;

/// Who keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// The robot's own clock: one action per `period / time_scale` wall seconds.
    Wall,
    /// A simulated robot that advances one `period` per command and then
    /// publishes one odometry (`robot_sim.py --clock lockstep`).
    Lockstep,
}

/// How an episode starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartMode {
    /// Query `reset_key`; the robot (or an operator's service) puts itself at
    /// the start and answers with an Odometry.
    Query,
    /// Wait for fresh odometry with the robot at rest (the operator has
    /// placed it at the start).
    Wait,
}

/// Zenoh access control for a robot session.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthConfig {
    /// User name presented to the robot (zenoh usrpwd authentication).
    pub user: Option<String>,
    /// Name of the environment variable holding the password (never the
    /// password itself in a file under version control).
    pub password_env: Option<String>,
    /// File of accepted `user:password` lines, for the side that requires
    /// authentication of its peers.
    pub dictionary_file: Option<String>,
    /// TLS: the CA certificate that signs the peers' certificates.
    pub root_ca_certificate: Option<String>,
    /// TLS: this side's certificate (PEM).
    pub certificate: Option<String>,
    /// TLS: this side's private key (PEM).
    pub private_key: Option<String>,
}

/// The `[robot]` section of `pubsub.toml`, as written (see the file for the
/// meaning of each field).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// `bridge` (zenoh-bridge-ros2dds) or `rmw` (rmw_zenoh).
    #[serde(default = "d_keys")]
    pub keys: String,
    /// ROS namespace of the robot (`robot` → `/robot/cmd_vel`); absent:
    /// `robot`, or the fleet's.
    #[serde(default)]
    pub namespace: Option<String>,
    /// A fleet of identical robots (or robot_sim processes), by namespace:
    /// worker i of `--workers N` drives the i-th, so N of them run episodes
    /// side by side. Empty: the one robot of `namespace`.
    #[serde(default)]
    pub fleet: Vec<String>,
    /// zenoh-bridge-ros2dds namespace prefix (empty: none).
    #[serde(default)]
    pub bridge_prefix: String,
    /// ROS_DOMAIN_ID for rmw keys.
    #[serde(default)]
    pub domain: u32,
    /// Command topic.
    #[serde(default = "d_cmd")]
    pub cmd_topic: String,
    /// Odometry topic.
    #[serde(default = "d_odom")]
    pub odom_topic: String,
    /// Control period in robot seconds, when this file gives it (else the
    /// experiment's `robot{ period }`, else [`DEFAULT_PERIOD_S`]).
    #[serde(default)]
    pub period: Option<f64>,
    /// `wall` or `lockstep`.
    #[serde(default = "d_clock")]
    pub clock: ClockMode,
    /// Robot seconds per wall second (1 for a real robot).
    #[serde(default = "d_one")]
    pub time_scale: f64,
    /// Wall seconds without odometry (or without a controller step) before
    /// the robot is stopped and the episode aborted, when this file gives
    /// it (else the experiment's `robot{ timeout }`, else
    /// [`DEFAULT_STATE_TIMEOUT_S`]).
    #[serde(default)]
    pub state_timeout: Option<f64>,
    /// `query` or `wait`.
    #[serde(default = "d_start")]
    pub start: StartMode,
    /// Reset query key (`{namespace}` is replaced).
    #[serde(default = "d_reset_key")]
    pub reset_key: String,
    /// Wall seconds to wait for the reset answer or the start condition.
    #[serde(default = "d_start_timeout")]
    pub start_timeout: f64,
    /// `start = "wait"`: the robot counts as at rest below this speed (m/s and rad/s).
    #[serde(default = "d_rest")]
    pub rest_speed: f64,
    /// Limits applied to every command: |v| ≤ max_v, |ω| ≤ max_omega.
    #[serde(default = "d_max_v")]
    pub max_v: f64,
    /// Yaw-rate limit (rad/s).
    #[serde(default = "d_max_w")]
    pub max_omega: f64,
    /// Access control.
    #[serde(default)]
    pub auth: AuthConfig,
}

fn d_keys() -> String {
    "bridge".into()
}
fn d_cmd() -> String {
    "cmd_vel".into()
}
fn d_odom() -> String {
    "odom".into()
}
fn d_clock() -> ClockMode {
    ClockMode::Wall
}
fn d_one() -> f64 {
    1.0
}
fn d_start() -> StartMode {
    StartMode::Query
}
fn d_reset_key() -> String {
    "{namespace}/hetbo/reset".into()
}
fn d_start_timeout() -> f64 {
    10.0
}
fn d_rest() -> f64 {
    0.02
}
fn d_max_v() -> f64 {
    1.0
}
fn d_max_w() -> f64 {
    2.0
}

impl Default for RobotConfig {
    fn default() -> Self {
        // The serde defaults are the one place defaults are written.
        toml::from_str("").unwrap_or_else(|_| unreachable!("an empty [robot] table deserialises"))
    }
}

/// The control period when neither `pubsub.toml` nor the experiment gives
/// one: 50 Hz.
pub const DEFAULT_PERIOD_S: f64 = 0.02;

/// The state timeout when neither `pubsub.toml` nor the experiment gives
/// one: five periods of a 50 Hz robot. A robot drives on its last command
/// for at most this long after its odometry stops.
pub const DEFAULT_STATE_TIMEOUT_S: f64 = 0.1;

impl RobotConfig {
    /// Parses the `[robot]` table of a `pubsub.toml` text; a missing table
    /// gives the defaults, unknown keys are errors.
    pub fn from_pubsub_toml(text: &str) -> Result<Self, LinkError> {
        let doc: toml::Table = toml::from_str(text).map_err(|source| LinkError::RobotToml {
            what: "not TOML",
            source: Box::new(source),
        })?;
        match doc.get("robot") {
            None => Ok(Self::default()),
            Some(v) => {
                v.clone()
                    .try_into()
                    .map_err(|source: toml::de::Error| LinkError::RobotToml {
                        what: "the table",
                        source: Box::new(source),
                    })
            }
        }
    }

    /// The robot's namespace: `namespace`, else the fleet's first, else
    /// `robot`.
    pub fn namespace(&self) -> &str {
        match (&self.namespace, self.fleet.first()) {
            (Some(ns), _) => ns,
            (None, Some(ns)) => ns,
            (None, None) => "robot",
        }
    }
}

impl AuthConfig {
    /// Writes the access-control settings into a Zenoh session config:
    /// `transport/auth/usrpwd` for user/password, `transport/link/tls` for
    /// certificates. The password is read from the named environment variable.
    pub fn apply(&self, conf: &mut zenoh::Config) -> Result<(), LinkError> {
        let set = |conf: &mut zenoh::Config, key: &str, val: &str| {
            let json = serde_json::to_string(val).unwrap_or_default();
            conf.insert_json5(key, &json)
                .map_err(|source| LinkError::RobotAuth {
                    key: key.to_string(),
                    source,
                })
        };
        if let (Some(user), Some(var)) = (&self.user, &self.password_env) {
            let pw = std::env::var(var).map_err(|_| {
                LinkError::Robot(format!(
                    "auth.password_env: environment variable `{var}` is not set"
                ))
            })?;
            set(conf, "transport/auth/usrpwd/user", user)?;
            set(conf, "transport/auth/usrpwd/password", &pw)?;
        }
        if let Some(dict) = &self.dictionary_file {
            if !std::path::Path::new(dict).is_file() {
                return Err(LinkError::Robot(format!(
                    "auth.dictionary_file: `{dict}` is not a file"
                )));
            }
            set(conf, "transport/auth/usrpwd/dictionary_file", dict)?;
        }
        if !cfg!(feature = "tls") {
            if let Some(f) = [
                ("root_ca_certificate", &self.root_ca_certificate),
                ("certificate", &self.certificate),
                ("private_key", &self.private_key),
            ]
            .iter()
            .find_map(|(f, v)| v.as_ref().map(|_| *f))
            {
                return Err(LinkError::Robot(format!(
                    "auth.{f}: this hetbo was built without TLS; TLS settings need `cargo build --release --features tls` (docs/robot.md)"
                )));
            }
        }
        if let Some(ca) = &self.root_ca_certificate {
            set(conf, "transport/link/tls/root_ca_certificate", ca)?;
        }
        if let (Some(cert), Some(key)) = (&self.certificate, &self.private_key) {
            set(conf, "transport/link/tls/listen_certificate", cert)?;
            set(conf, "transport/link/tls/listen_private_key", key)?;
            set(conf, "transport/link/tls/connect_certificate", cert)?;
            set(conf, "transport/link/tls/connect_private_key", key)?;
            conf.insert_json5("transport/link/tls/enable_mtls", "true")
                .map_err(|source| LinkError::RobotAuth {
                    key: "transport/link/tls/enable_mtls".into(),
                    source,
                })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::{LinkConfig, Purpose, Role};

    /// The committed pubsub.toml with a `[robot.auth]` whose password
    /// variable is not set.
    fn with_auth() -> LinkConfig {
        let text = format!(
            "{}\n[robot.auth]\nuser = \"hetbo\"\npassword_env = \"HETBO_TEST_PASSWORD_NEVER_SET_7f3a\"\n",
            crate::config::DEFAULT_PUBSUB_TOML
        );
        LinkConfig::from_toml(&text, "pubsub.toml").expect("parses")
    }

    #[test]
    fn robot_auth_is_taken_by_robot_sessions_only() {
        let cfg = with_auth();
        cfg.zenoh_config_for(Role::Runtime, Purpose::Lockstep)
            .expect("a lockstep session takes no [robot.auth]");
        let Err(e) = cfg.zenoh_config_for(Role::Runtime, Purpose::Robot) else {
            panic!("a robot session reads the password variable");
        };
        let e = e.to_string();
        assert_eq!(
            e,
            "pubsub.toml [robot]: auth.password_env: environment variable `HETBO_TEST_PASSWORD_NEVER_SET_7f3a` is not set"
        );
    }
}
