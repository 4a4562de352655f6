//! The messages of the protocol as Rust types: the requests a runtime
//! sends (describe, reset, step, rollout), the replies a simulator sends,
//! and the `describe` reply's [`Description`] of a simulator.

use crate::error::{ErrorCode, WireError};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// What a simulator is (`describe.kind`): hetbo's own bridges name
/// themselves with the first four; any other simulator may say what it is
/// in its own word, which `hetbo ls` shows as given.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum Kind {
    /// A `hetbo sim` built-in model.
    Builtin,
    /// A MuJoCo bridge.
    Mujoco,
    /// An FMU bridge.
    Fmu,
    /// A robot (or its simulator).
    Robot,
    /// Any other simulator, by its own name (`gazebo`, `isaac`, …).
    Other(String),
}

impl From<String> for Kind {
    fn from(s: String) -> Self {
        match s.as_str() {
            "builtin" => Self::Builtin,
            "mujoco" => Self::Mujoco,
            "fmu" => Self::Fmu,
            "robot" => Self::Robot,
            _ => Self::Other(s),
        }
    }
}

impl From<Kind> for String {
    fn from(k: Kind) -> Self {
        k.to_string()
    }
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Builtin => "builtin",
            Self::Mujoco => "mujoco",
            Self::Fmu => "fmu",
            Self::Robot => "robot",
            Self::Other(s) => s,
        })
    }
}

/// The `describe` reply: everything a worker needs to bind to a simulator.
///
/// Unknown fields are ignored (see [`decode_reply`](crate::decode_reply)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Description {
    /// Plant or model name.
    pub name: String,
    /// Instance id.
    pub instance: String,
    /// What serves it.
    pub kind: Kind,
    /// Length of the full simulator state a rollout starts from.
    pub state_dim: usize,
    /// Length of an observation.
    pub obs_dim: usize,
    /// Number of action dimensions.
    pub action_dim: usize,
    /// Control step (s).
    pub dt: f64,
    /// Lower action bounds.
    pub action_lo: Vec<f64>,
    /// Upper action bounds.
    pub action_hi: Vec<f64>,
    /// Names of the state entries.
    pub state_names: Vec<String>,
    /// Names of the observation entries.
    pub obs_names: Vec<String>,
    /// Names of the action entries.
    pub action_names: Vec<String>,
    /// Whether rollout requests are served.
    pub rollout: bool,
    /// Whether step replies carry a plant-computed reward.
    pub reward: bool,
    /// The simulator promises that an episode is a function of its reset
    /// seed and the actions sent: the same seed and actions give the same
    /// replies, bit for bit, on every instance. hetbo then runs an episode
    /// whose (x, seed) it has already run once and replays the rest.
    /// Absent means `false`: a robot, or a simulator that does not know.
    #[serde(default)]
    pub deterministic: bool,
}

impl Description {
    /// A description whose lengths, dimensions, `kind`, `dt` or bounds are
    /// inconsistent is refused at bind time, naming the field.
    pub(crate) fn check(&self) -> Result<(), WireError> {
        let bad = |m: String| Err(WireError::msg("describe", m));
        let lens = [
            ("action_lo", self.action_lo.len(), self.action_dim),
            ("action_hi", self.action_hi.len(), self.action_dim),
            ("state_names", self.state_names.len(), self.state_dim),
            ("obs_names", self.obs_names.len(), self.obs_dim),
            ("action_names", self.action_names.len(), self.action_dim),
        ];
        for (f, got, want) in lens {
            if got != want {
                return bad(format!("{f} has {got} entries, expected {want}"));
            }
        }
        if self.state_dim == 0 || self.obs_dim == 0 || self.action_dim == 0 {
            return bad("state_dim, obs_dim and action_dim must be ≥ 1".into());
        }
        if let Kind::Other(k) = &self.kind {
            if k.trim().is_empty() || k.len() > 64 || k.chars().any(char::is_control) {
                return bad(format!(
                    "kind {k:?} must be a short name (1–64 printable characters)"
                ));
            }
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad(format!("dt = {} must be a finite number > 0", self.dt));
        }
        for (i, (lo, hi)) in self.action_lo.iter().zip(&self.action_hi).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return bad(format!(
                    "action bound {i}: [{lo}, {hi}] must be finite with lo ≤ hi"
                ));
            }
        }
        Ok(())
    }
}

/// A `rollout` request: M control sequences of T steps from one full state.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutRequest {
    /// Full start state.
    pub state: Vec<f64>,
    /// `m × horizon × action_dim` controls, row-major.
    pub controls: Vec<f64>,
    /// Rollouts M.
    pub m: usize,
    /// Horizon T.
    pub horizon: usize,
    /// Action dimension.
    pub action_dim: usize,
}

/// An experiment's options for its simulator (`zenoh{ options = {…} }`):
/// names to numbers, strings or booleans. Sent with describe and reset when
/// not empty.
pub type Options = Map<String, Value>;

/// A request to a simulator.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Ask for the [`Description`], with the experiment's options (the
    /// simulator refuses options it does not take).
    Describe {
        /// The experiment's options; empty: none.
        options: Options,
    },
    /// Start an episode; `None` is the nominal initial state.
    Reset {
        /// Episode seed.
        seed: Option<u64>,
        /// The experiment's options; empty: none.
        options: Options,
    },
    /// Apply one action.
    Step {
        /// The action, `action_dim` values.
        action: Vec<f64>,
    },
    /// Roll out from a full state.
    Rollout(RolloutRequest),
}

impl Request {
    /// The `op` string.
    pub fn op(&self) -> &'static str {
        match self {
            Self::Describe { .. } => "describe",
            Self::Reset { .. } => "reset",
            Self::Step { .. } => "step",
            Self::Rollout(_) => "rollout",
        }
    }
}

/// The reply to `reset`.
#[derive(Debug, Clone, PartialEq)]
pub struct ResetReply {
    /// First observation.
    pub obs: Vec<f64>,
    /// Full state.
    pub state: Vec<f64>,
    /// Simulation time (s).
    pub t: f64,
}

/// The reply to `step`.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReply {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Full state after the step.
    pub state: Vec<f64>,
    /// Simulation time (s).
    pub t: f64,
    /// Plant-computed reward, if the plant computes one.
    pub reward: Option<f64>,
    /// The episode ended (a terminal state).
    pub terminated: bool,
    /// The episode was cut (a time limit).
    pub truncated: bool,
}

/// The reply to `rollout`.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutReply {
    /// `m × horizon × obs_dim` observations.
    pub obs: Vec<f64>,
    /// Rollouts M.
    pub m: usize,
    /// Horizon T.
    pub horizon: usize,
    /// Observation length.
    pub obs_dim: usize,
}

/// An `error` reply.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorReply {
    /// Protocol error code.
    pub code: ErrorCode,
    /// What was wrong.
    pub message: String,
}

/// A reply from a simulator.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// To `describe`.
    Describe(Description),
    /// To `reset`.
    Reset(ResetReply),
    /// To `step`.
    Step(StepReply),
    /// To `rollout`.
    Rollout(RolloutReply),
    /// Any request can be refused.
    Error(ErrorReply),
}

impl Reply {
    /// The `op` string.
    pub fn op(&self) -> &'static str {
        match self {
            Self::Describe(_) => "describe",
            Self::Reset(_) => "reset",
            Self::Step(_) => "step",
            Self::Rollout(_) => "rollout",
            Self::Error(_) => "error",
        }
    }
    /// An error reply for a rejected frame.
    pub fn from_wire_error(e: &WireError) -> Self {
        Self::Error(ErrorReply {
            code: e.code(),
            message: e.to_string(),
        })
    }
}
