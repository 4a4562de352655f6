//! Errors of the link.

use crate::wire::WireError;
use std::time::Duration;

/// Everything that can go wrong in `hetbo-link`.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// `pubsub.toml` (or a command-line override) is invalid.
    #[error("link config {source_name}: {message}")]
    Config {
        /// File name or `command line`.
        source_name: String,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A `[robot]` setting of `pubsub.toml` is invalid.
    #[error("pubsub.toml [robot]: {0}")]
    Robot(String),
    /// `pubsub.toml` is not TOML, or its `[robot]` table does not have the
    /// schema's keys and types.
    #[error("pubsub.toml [robot]: {what}: {source}")]
    RobotToml {
        /// `not TOML` or `bad table`.
        what: &'static str,
        /// TOML's error, naming the key and line (boxed: it is large).
        #[source]
        source: Box<toml::de::Error>,
    },
    /// Zenoh refused a `[robot.auth]` setting.
    #[error("pubsub.toml [robot]: auth: zenoh rejected {key}: {source}")]
    RobotAuth {
        /// The Zenoh configuration key.
        key: String,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// Reading the config file failed.
    #[error("cannot read link config {path}: {source}")]
    Io {
        /// Path that was read.
        path: String,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Zenoh refused an operation (open, declare, query).
    #[error("zenoh: {what}: {message}")]
    Zenoh {
        /// The operation.
        what: String,
        /// Zenoh's message.
        message: String,
    },
    /// Nobody answered a query in time.
    #[error(
        "no simulator answered on {key} within {} ms — start one with `hetbo sim pendulum` or a bridge in scripts/sim/",
        timeout.as_millis()
    )]
    NoAnswer {
        /// The key expression queried.
        key: String,
        /// The timeout that elapsed.
        timeout: Duration,
    },
    /// A simulator answered with a frame this side cannot decode.
    #[error("malformed reply on {key}: {source}")]
    BadReply {
        /// The key expression queried.
        key: String,
        /// What was wrong with the frame.
        #[source]
        source: WireError,
    },
    /// A simulator answered with a well-formed reply that does not fit the request.
    #[error("unexpected reply on {key}: {message}")]
    Protocol {
        /// The key expression queried.
        key: String,
        /// What does not fit.
        message: String,
    },
    /// A simulator answered with an `error` frame.
    #[error("simulator on {key} refused the request ({code}): {message}")]
    Remote {
        /// The key expression queried.
        key: String,
        /// The protocol error code.
        code: String,
        /// The simulator's message.
        message: String,
    },
    /// The caller passed arrays of the wrong size.
    #[error("{what}: expected {expected} values, got {got}")]
    Dim {
        /// What was measured.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The simulator does not serve rollouts.
    #[error("simulator {0} does not serve rollouts (describe.rollout = false)")]
    NoRollout(String),
    /// A built-in model name or option is invalid.
    #[error("{0}")]
    Model(#[from] hetbo_mppi::MppiError),
    /// A CPU wake-up latency request (`session.cpu_dma_latency_us`) failed.
    #[error("session.cpu_dma_latency_us = {us}: {message}")]
    CpuLatency {
        /// The requested latency, µs.
        us: u32,
        /// What went wrong and how to fix it.
        message: String,
    },
    /// A requested simulator is not (or no longer) announced.
    #[error(
        "no simulator {what} is announced on {key} within {} ms — start one with `hetbo sim pendulum` or a bridge in scripts/sim/",
        timeout.as_millis()
    )]
    NotFound {
        /// The name (and instance) looked for.
        what: String,
        /// The liveliness key expression.
        key: String,
        /// How long discovery waited.
        timeout: Duration,
    },
    /// Bad simulator options.
    #[error("simulator option {name}: {message}")]
    SimOption {
        /// Option name as the user writes it.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
}

impl LinkError {
    pub(crate) fn zenoh(what: impl Into<String>, e: impl std::fmt::Display) -> Self {
        Self::Zenoh {
            what: what.into(),
            message: e.to_string(),
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = LinkError> = std::result::Result<T, E>;

impl From<hetbo_mppi::SimOptionError> for LinkError {
    fn from(e: hetbo_mppi::SimOptionError) -> Self {
        Self::SimOption {
            name: e.name,
            message: e.message,
        }
    }
}
