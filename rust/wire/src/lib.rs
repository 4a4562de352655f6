//! # hetbo-wire
//!
//! The wire protocol between hetbo's runtime and its simulators, version 1,
//! as `docs/protocol.md` specifies it: the frame (`b"HB"`, a u16 LE version,
//! a u32 LE header length, a JSON header, then the arrays the header names,
//! packed f64 LE), the header of every message (describe, reset, step,
//! rollout, error) and its arrays. No network: `hetbo-link` carries these
//! frames over Zenoh, and the MuJoCo bridge's native step (`rust/pystep`)
//! writes its step replies with [`StepReplyWriter`]. The Python half of the
//! codec is `scripts/sim/hbproto/wire.py`; both are checked against the
//! committed frames of `tests/fixtures/wire`.
//!
//! Decoding checks every length before reading, so no input panics: a frame
//! is either decoded into a typed message ([`decode_request`],
//! [`decode_reply`]) or rejected with a [`WireError`] naming what was wrong
//! and where. [`RejectStats`] counts rejections by protocol error code.
//!
//! ```
//! use hetbo_wire::{decode_request, encode_step_request, Request};
//! let frame = encode_step_request(&[0.5]);
//! assert_eq!(decode_request(&frame).unwrap(), Request::Step { action: vec![0.5] });
//! ```

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::sync::atomic::{AtomicU64, Ordering};

/// The two magic bytes that open every frame.
pub const MAGIC: [u8; 2] = *b"HB";
/// The protocol version this crate speaks.
pub const VERSION: u16 = 1;
/// Largest header accepted (bytes); headers are small, this bounds JSON parsing.
pub const MAX_HEADER: usize = 1 << 20;
/// Most dimensions an array may declare.
const MAX_RANK: usize = 4;

/// Protocol error codes (`error.code`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Magic, lengths or JSON.
    BadFrame,
    /// Another protocol version.
    Version,
    /// Unknown or missing field, wrong shape, non-finite number.
    BadRequest,
    /// The operation is not served by this simulator.
    Unsupported,
    /// Step before reset.
    NotReset,
    /// The simulator failed.
    Internal,
}

impl ErrorCode {
    /// The code as it appears on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::BadFrame => "bad_frame",
            Self::Version => "version",
            Self::BadRequest => "bad_request",
            Self::Unsupported => "unsupported",
            Self::NotReset => "not_reset",
            Self::Internal => "internal",
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a frame was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Magic, lengths, JSON syntax.
    #[error("bad frame: {0}")]
    BadFrame(String),
    /// The frame speaks another protocol version.
    #[error("protocol version {got}, this side speaks version {VERSION}")]
    Version {
        /// The version in the frame.
        got: u16,
    },
    /// A well-formed frame whose message is wrong (fields, shapes, numbers).
    #[error("{op}: {message}")]
    BadMessage {
        /// The `op` of the message.
        op: String,
        /// What is wrong.
        message: String,
    },
}

impl WireError {
    /// The protocol error code an `error` reply to this carries.
    pub fn code(&self) -> ErrorCode {
        match self {
            Self::BadFrame(_) => ErrorCode::BadFrame,
            Self::Version { .. } => ErrorCode::Version,
            Self::BadMessage { .. } => ErrorCode::BadRequest,
        }
    }
    fn msg(op: &str, m: impl Into<String>) -> Self {
        Self::BadMessage {
            op: op.to_string(),
            message: m.into(),
        }
    }
}

/// Counts of rejected frames, by error code; shared between threads.
#[derive(Debug, Default)]
pub struct RejectStats {
    bad_frame: AtomicU64,
    version: AtomicU64,
    bad_request: AtomicU64,
}

impl RejectStats {
    /// Records one rejection.
    pub fn record(&self, e: &WireError) {
        let c = match e.code() {
            ErrorCode::BadFrame => &self.bad_frame,
            ErrorCode::Version => &self.version,
            _ => &self.bad_request,
        };
        c.fetch_add(1, Ordering::Relaxed);
    }
    /// Frames rejected for magic, lengths or JSON.
    pub fn bad_frame(&self) -> u64 {
        self.bad_frame.load(Ordering::Relaxed)
    }
    /// Frames rejected for their version.
    pub fn version(&self) -> u64 {
        self.version.load(Ordering::Relaxed)
    }
    /// Frames rejected for their content.
    pub fn bad_request(&self) -> u64 {
        self.bad_request.load(Ordering::Relaxed)
    }
    /// All rejections.
    pub fn total(&self) -> u64 {
        self.bad_frame() + self.version() + self.bad_request()
    }
}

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
/// Unknown fields are ignored (see [`decode_reply`]).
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
    fn check(&self) -> Result<(), WireError> {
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

// ---------------------------------------------------------------- encoding

/// Writes a frame: header object (the `arrays` entry is added here) and arrays.
fn frame(op: &str, mut header: Map<String, Value>, arrays: &[(&str, &[usize], &[f64])]) -> Vec<u8> {
    header.insert("op".into(), Value::String(op.into()));
    let decl: Vec<Value> = arrays.iter().map(|(n, s, _)| json!([n, s])).collect();
    header.insert("arrays".into(), Value::Array(decl));
    // Serialising a Map of plain values cannot fail.
    let h = serde_json::to_vec(&Value::Object(header)).unwrap_or_default();
    let n: usize = arrays.iter().map(|(_, _, d)| d.len()).sum();
    let mut out = Vec::with_capacity(8 + h.len() + 8 * n);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    for (_, _, d) in arrays {
        for x in d.iter() {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}

fn obj(v: Value) -> Map<String, Value> {
    match v {
        Value::Object(m) => m,
        _ => Map::new(),
    }
}

/// Encodes a rollout request from borrowed slices (no copy into a [`Request`]).
pub fn encode_rollout_request(
    state: &[f64],
    controls: &[f64],
    m: usize,
    horizon: usize,
    action_dim: usize,
) -> Vec<u8> {
    frame(
        "rollout",
        Map::new(),
        &[
            ("state", &[state.len()], state),
            ("controls", &[m, horizon, action_dim], controls),
        ],
    )
}

/// Encodes a step request from a borrowed action.
pub fn encode_step_request(action: &[f64]) -> Vec<u8> {
    frame("step", Map::new(), &[("action", &[action.len()], action)])
}

impl Request {
    /// The frame of this request.
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Self::Describe { options } => frame("describe", with_options(Map::new(), options), &[]),
            Self::Reset { seed, options } => frame(
                "reset",
                with_options(obj(json!({ "seed": seed })), options),
                &[],
            ),
            Self::Step { action } => encode_step_request(action),
            Self::Rollout(r) => {
                encode_rollout_request(&r.state, &r.controls, r.m, r.horizon, r.action_dim)
            }
        }
    }
}

impl Reply {
    /// The frame of this reply.
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Self::Describe(d) => frame(
                "describe",
                obj(serde_json::to_value(d).unwrap_or(Value::Null)),
                &[],
            ),
            Self::Reset(r) => frame(
                "reset",
                obj(json!({ "t": r.t })),
                &[
                    ("obs", &[r.obs.len()], &r.obs),
                    ("state", &[r.state.len()], &r.state),
                ],
            ),
            Self::Step(s) => frame(
                "step",
                obj(
                    json!({ "t": s.t, "reward": s.reward, "terminated": s.terminated, "truncated": s.truncated }),
                ),
                &[
                    ("obs", &[s.obs.len()], &s.obs),
                    ("state", &[s.state.len()], &s.state),
                ],
            ),
            Self::Rollout(r) => frame(
                "rollout",
                Map::new(),
                &[("obs", &[r.m, r.horizon, r.obs_dim], &r.obs)],
            ),
            Self::Error(e) => frame(
                "error",
                obj(json!({ "code": e.code, "message": e.message })),
                &[],
            ),
        }
    }
}

/// The 8-byte prefix of a frame whose header is `header_len` bytes: magic,
/// [`VERSION`], header length. A header longer than [`MAX_HEADER`] is refused
/// here, since no decoder would take it.
#[inline]
pub fn frame_prefix(header_len: usize) -> Result<[u8; 8], WireError> {
    if header_len > MAX_HEADER {
        return Err(bad(format!(
            "header length {header_len} exceeds the {MAX_HEADER}-byte limit"
        )));
    }
    let mut p = [0u8; 8];
    p[..2].copy_from_slice(&MAGIC);
    p[2..4].copy_from_slice(&VERSION.to_le_bytes());
    // MAX_HEADER < 2³², so the length fits its u32.
    p[4..].copy_from_slice(&(header_len as u32).to_le_bytes());
    Ok(p)
}

/// Writes the step replies of one simulator's shapes into a caller's buffer,
/// as a lockstep server does once per control step.
///
/// The header differs from step to step only in its four values, so it is
/// kept as text and only its tail rewritten: `op` and `arrays` first, as the
/// Python bridges write them, then `t`, `reward`, `terminated`, `truncated`.
/// Numbers are written in the shortest decimal that reads back to the same
/// f64, without an exponent (`0.05`, `0`, `0.0000001`); [`decode_reply`]
/// reads every form back to the same values.
#[derive(Debug, Clone)]
pub struct StepReplyWriter {
    header: String,
    /// Length of the header up to and including `"t":`.
    base: usize,
    n_obs: usize,
    n_state: usize,
}

impl StepReplyWriter {
    /// A writer for replies of `n_obs` observations and `n_state` state values.
    pub fn new(n_obs: usize, n_state: usize) -> Self {
        let header =
            format!(r#"{{"op":"step","arrays":[["obs",[{n_obs}]],["state",[{n_state}]]],"t":"#);
        Self {
            base: header.len(),
            header,
            n_obs,
            n_state,
        }
    }

    /// Sets the header's values for the next [`Self::write`]; non-finite
    /// values are refused (a reply carries finite numbers only).
    #[inline]
    pub fn set(
        &mut self,
        t: f64,
        reward: Option<f64>,
        terminated: bool,
        truncated: bool,
    ) -> Result<(), WireError> {
        use std::fmt::Write;
        if !t.is_finite() || reward.is_some_and(|r| !r.is_finite()) {
            return Err(WireError::msg(
                "step",
                format!("t = {t}, reward = {reward:?}: a reply's numbers must be finite"),
            ));
        }
        self.header.truncate(self.base);
        // Writing to a String cannot fail.
        let _ = write!(self.header, "{t}");
        match reward {
            Some(r) => {
                let _ = write!(self.header, r#","reward":{r}"#);
            }
            None => self.header.push_str(r#","reward":null"#),
        }
        // Constant pieces, not formatting: this runs once per control step.
        self.header.push_str(match (terminated, truncated) {
            (false, false) => r#","terminated":false,"truncated":false}"#,
            (true, false) => r#","terminated":true,"truncated":false}"#,
            (false, true) => r#","terminated":false,"truncated":true}"#,
            (true, true) => r#","terminated":true,"truncated":true}"#,
        });
        Ok(())
    }

    /// The header of the values last [`Self::set`] (JSON text).
    pub fn header(&self) -> &[u8] {
        self.header.as_bytes()
    }

    /// The frame's length in bytes: what [`Self::write`] fills.
    #[inline]
    pub fn frame_len(&self) -> usize {
        8 + self.header.len() + 8 * (self.n_obs + self.n_state)
    }

    /// Writes the frame into `out` (exactly [`Self::frame_len`] bytes):
    /// prefix, header, then `values`, the observation followed by the state.
    /// A buffer or a number of values that does not match is refused, naming
    /// both sizes.
    pub fn write(
        &self,
        values: impl IntoIterator<Item = f64>,
        out: &mut [u8],
    ) -> Result<(), WireError> {
        if out.len() != self.frame_len() {
            return Err(WireError::msg(
                "step",
                format!(
                    "reply buffer of {} bytes, the frame needs {}",
                    out.len(),
                    self.frame_len()
                ),
            ));
        }
        let h = self.header.as_bytes();
        let (head, payload) = out.split_at_mut(8 + h.len());
        head[..8].copy_from_slice(&frame_prefix(h.len())?);
        head[8..].copy_from_slice(h);
        let want = self.n_obs + self.n_state;
        let mut values = values.into_iter();
        let mut n = 0;
        // zip asks the slots first, so no value past the last slot is taken.
        for (dst, x) in payload.chunks_exact_mut(8).zip(&mut values) {
            dst.copy_from_slice(&x.to_le_bytes());
            n += 1;
        }
        if n != want || values.next().is_some() {
            let got = if n == want {
                format!("more than {want}")
            } else {
                n.to_string()
            };
            return Err(WireError::msg(
                "step",
                format!("{got} obs and state values, the reply declares {want}"),
            ));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- decoding

/// One declared array.
struct Array {
    name: String,
    shape: Vec<usize>,
    data: Vec<f64>,
}

/// Which way a frame travels; it decides what an unknown header field means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    /// Runtime to simulator: an unknown field is a typo, and an error.
    Request,
    /// Simulator to runtime: an unknown field is an optional field of a
    /// newer peer, and ignored (docs/protocol.md, Versioning).
    Reply,
}

/// A frame split into its header object and arrays; nothing op-specific checked yet.
struct RawFrame {
    op: String,
    side: Side,
    header: Map<String, Value>,
    arrays: Vec<Array>,
}

fn bad(m: impl Into<String>) -> WireError {
    WireError::BadFrame(m.into())
}

/// The header and payload of a frame, after its 8-byte prefix is checked.
fn prefix(bytes: &[u8]) -> Result<(&[u8], &[u8]), WireError> {
    if bytes.len() < 8 {
        return Err(bad(format!(
            "{} bytes is shorter than the 8-byte frame prefix",
            bytes.len()
        )));
    }
    if bytes[0..2] != MAGIC {
        return Err(bad(format!(
            "magic is {:02x?}, expected \"HB\"",
            &bytes[0..2]
        )));
    }
    let version = u16::from_le_bytes([bytes[2], bytes[3]]);
    if version != VERSION {
        return Err(WireError::Version { got: version });
    }
    let hlen = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) as usize;
    if hlen > MAX_HEADER {
        return Err(bad(format!(
            "header length {hlen} exceeds the {MAX_HEADER}-byte limit"
        )));
    }
    let rest = &bytes[8..];
    if hlen > rest.len() {
        return Err(bad(format!(
            "header length {hlen} but only {} bytes follow the prefix",
            rest.len()
        )));
    }
    Ok(rest.split_at(hlen))
}

/// The little-endian f64s of a payload, one per whole 8-byte chunk (a
/// trailing partial chunk is not read): how every array travels.
pub fn f64s(payload: &[u8]) -> impl Iterator<Item = f64> + '_ {
    payload
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
}

fn split(bytes: &[u8], side: Side) -> Result<RawFrame, WireError> {
    let (h, payload) = prefix(bytes)?;
    let header: Value =
        serde_json::from_slice(h).map_err(|e| bad(format!("header is not valid JSON: {e}")))?;
    let Value::Object(header) = header else {
        return Err(bad("header is not a JSON object"));
    };
    let op = match header.get("op") {
        Some(Value::String(s)) => s.clone(),
        Some(_) => return Err(bad("header field `op` is not a string")),
        None => return Err(bad("header has no `op`")),
    };
    let decl = match header.get("arrays") {
        Some(Value::Array(a)) => a,
        Some(_) => return Err(WireError::msg(&op, "`arrays` is not a list")),
        None => return Err(WireError::msg(&op, "header has no `arrays`")),
    };
    let mut shapes = Vec::with_capacity(decl.len());
    let mut total: usize = 0;
    for (i, d) in decl.iter().enumerate() {
        let pair = match d {
            Value::Array(p) if p.len() == 2 => p,
            _ => {
                return Err(WireError::msg(
                    &op,
                    format!("arrays[{i}] is not a [name, shape] pair"),
                ))
            }
        };
        let Value::String(name) = &pair[0] else {
            return Err(WireError::msg(
                &op,
                format!("arrays[{i}] name is not a string"),
            ));
        };
        let Value::Array(dims) = &pair[1] else {
            return Err(WireError::msg(
                &op,
                format!("array `{name}` shape is not a list"),
            ));
        };
        if dims.len() > MAX_RANK {
            return Err(WireError::msg(
                &op,
                format!(
                    "array `{name}` has {} dimensions (at most {MAX_RANK})",
                    dims.len()
                ),
            ));
        }
        let mut shape = Vec::with_capacity(dims.len());
        let mut n: usize = 1;
        for v in dims {
            let k = v
                .as_u64()
                .and_then(|k| usize::try_from(k).ok())
                .ok_or_else(|| {
                    WireError::msg(
                        &op,
                        format!("array `{name}` shape entry {v} is not a non-negative integer"),
                    )
                })?;
            n = n
                .checked_mul(k)
                .ok_or_else(|| WireError::msg(&op, format!("array `{name}` shape overflows")))?;
            shape.push(k);
        }
        total = total
            .checked_add(n)
            .ok_or_else(|| WireError::msg(&op, "array sizes overflow"))?;
        shapes.push((name.clone(), shape, n));
    }
    let want = total
        .checked_mul(8)
        .ok_or_else(|| WireError::msg(&op, "array sizes overflow"))?;
    if payload.len() != want {
        return Err(bad(format!(
            "{op}: arrays declare {total} f64 ({want} bytes) but {} bytes follow the header",
            payload.len()
        )));
    }
    let mut arrays = Vec::with_capacity(shapes.len());
    let mut vals = f64s(payload);
    for (name, shape, n) in shapes {
        // A payload of exactly 8·total bytes yields exactly n values here.
        let data: Vec<f64> = vals.by_ref().take(n).collect();
        arrays.push(Array { name, shape, data });
    }
    Ok(RawFrame {
        op,
        side,
        header,
        arrays,
    })
}

/// The field names of a struct that derives `Deserialize` (serde passes
/// them to `deserialize_struct`; this deserializer only records them).
fn field_names<T: DeserializeOwned>() -> &'static [&'static str] {
    use serde::de::{Deserializer, Visitor};

    #[derive(Debug)]
    struct Recorded;
    impl std::fmt::Display for Recorded {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("field names recorded")
        }
    }
    impl std::error::Error for Recorded {}
    impl serde::de::Error for Recorded {
        fn custom<D: std::fmt::Display>(_: D) -> Self {
            Recorded
        }
    }
    struct Probe<'a>(&'a mut &'static [&'static str]);
    impl<'de> Deserializer<'de> for Probe<'_> {
        type Error = Recorded;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Recorded> {
            Err(Recorded)
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Recorded> {
            *self.0 = fields;
            Err(Recorded)
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
            bytes byte_buf option unit unit_struct newtype_struct seq tuple
            tuple_struct map enum identifier ignored_any
        }
    }
    let mut fields: &'static [&'static str] = &[];
    let _ = T::deserialize(Probe(&mut fields));
    fields
}

impl RawFrame {
    /// Deserialises the header into `T`. The one rule for header fields
    /// `T` does not know: a request is refused naming the field (a typo is
    /// an error), a reply ignores it (an optional field of a newer peer).
    fn fields<T: DeserializeOwned>(&mut self) -> Result<T, WireError> {
        let mut h = std::mem::take(&mut self.header);
        h.remove("op");
        h.remove("arrays");
        if self.side == Side::Request {
            let known = field_names::<T>();
            if let Some(k) = h.keys().find(|k| !known.contains(&k.as_str())) {
                let expected = match known {
                    [] => "this request has no fields besides `op` and `arrays`".to_string(),
                    k => format!(
                        "expected {}",
                        k.iter()
                            .map(|f| format!("`{f}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                };
                return Err(WireError::msg(
                    &self.op,
                    format!("unknown field `{k}` ({expected})"),
                ));
            }
        }
        serde_json::from_value(Value::Object(h))
            .map_err(|e| WireError::msg(&self.op, e.to_string()))
    }

    /// Checks the arrays are exactly `names` with the given ranks, returns them in order.
    fn take(&mut self, want: &[(&str, usize)]) -> Result<Vec<Array>, WireError> {
        let got: Vec<&str> = self.arrays.iter().map(|a| a.name.as_str()).collect();
        let names: Vec<&str> = want.iter().map(|w| w.0).collect();
        if got != names {
            return Err(WireError::msg(
                &self.op,
                format!("arrays are {got:?}, expected {names:?}"),
            ));
        }
        for (a, (n, rank)) in self.arrays.iter().zip(want) {
            if a.shape.len() != *rank {
                return Err(WireError::msg(
                    &self.op,
                    format!(
                        "array `{n}` has shape {:?}, expected {rank} dimension(s)",
                        a.shape
                    ),
                ));
            }
        }
        Ok(std::mem::take(&mut self.arrays))
    }

    fn finite(&self, a: &Array) -> Result<(), WireError> {
        if let Some(i) = a.data.iter().position(|x| !x.is_finite()) {
            return Err(WireError::msg(
                &self.op,
                format!("`{}` entry {i} is {} (must be finite)", a.name, a.data[i]),
            ));
        }
        Ok(())
    }
}

// Header fields beyond `op` and `arrays`. Whether an unknown one is an
// error or ignored is decided in one place, [`RawFrame::fields`], by the
// frame's direction.
#[derive(Deserialize)]
struct NoFields {}

#[derive(Deserialize)]
struct DescribeFields {
    #[serde(default)]
    options: Options,
}

#[derive(Deserialize)]
struct ResetFields {
    seed: Option<u64>,
    #[serde(default)]
    options: Options,
}

/// `options` only when there are some: a simulator that takes none sees
/// the requests it always saw.
fn with_options(mut m: Map<String, Value>, options: &Options) -> Map<String, Value> {
    if !options.is_empty() {
        m.insert("options".into(), Value::Object(options.clone()));
    }
    m
}

/// Option values are numbers, strings or booleans.
fn check_options(op: &str, options: &Options) -> Result<(), WireError> {
    for (k, v) in options {
        if !(v.is_number() || v.is_string() || v.is_boolean()) {
            return Err(WireError::msg(
                op,
                format!("options.{k} is {v}: an option is a number, a string or a boolean"),
            ));
        }
    }
    Ok(())
}

#[derive(Deserialize)]
struct ResetReplyFields {
    t: f64,
}

#[derive(Deserialize)]
struct StepReplyFields {
    t: f64,
    reward: Option<f64>,
    terminated: bool,
    truncated: bool,
}

#[derive(Deserialize)]
struct ErrorFields {
    code: ErrorCode,
    message: String,
}

/// Decodes a request frame.
pub fn decode_request(bytes: &[u8]) -> Result<Request, WireError> {
    let mut f = split(bytes, Side::Request)?;
    match f.op.as_str() {
        "describe" => {
            let DescribeFields { options } = f.fields()?;
            check_options("describe", &options)?;
            f.take(&[])?;
            Ok(Request::Describe { options })
        }
        "reset" => {
            // `seed` must be present (null allowed): a missing field is an error.
            if !f.header.contains_key("seed") {
                return Err(WireError::msg(
                    "reset",
                    "missing field `seed` (an integer or null)",
                ));
            }
            let ResetFields { seed, options } = f.fields()?;
            check_options("reset", &options)?;
            f.take(&[])?;
            Ok(Request::Reset { seed, options })
        }
        "step" => {
            let NoFields {} = f.fields()?;
            let mut a = f.take(&[("action", 1)])?;
            f.finite(&a[0])?;
            Ok(Request::Step {
                action: std::mem::take(&mut a[0].data),
            })
        }
        "rollout" => {
            let NoFields {} = f.fields()?;
            let mut a = f.take(&[("state", 1), ("controls", 3)])?;
            f.finite(&a[0])?;
            f.finite(&a[1])?;
            let sh = a[1].shape.clone();
            Ok(Request::Rollout(RolloutRequest {
                state: std::mem::take(&mut a[0].data),
                controls: std::mem::take(&mut a[1].data),
                m: sh[0],
                horizon: sh[1],
                action_dim: sh[2],
            }))
        }
        other => Err(WireError::msg(
            other,
            "unknown request op (expected describe, reset, step or rollout)",
        )),
    }
}

/// Decodes a reply frame.
///
/// Requests are strict (an unknown field is a typo and an error); replies
/// ignore header fields they do not know, so that a simulator may add an
/// optional reply field without a version bump (docs/protocol.md,
/// Versioning). Unknown arrays, wrong shapes and non-finite numbers are
/// still errors.
pub fn decode_reply(bytes: &[u8]) -> Result<Reply, WireError> {
    if let Some(r) = step_reply_fast(bytes) {
        return Ok(Reply::Step(r));
    }
    decode_reply_general(bytes)
}

/// `["name", [n]]`: a one-dimensional array's declaration.
type VectorDecl<'a> = (&'a str, (usize,));

/// The header of a well-formed step reply, read in one pass without building
/// a JSON tree. Borrowed names fail on escapes, a missing `reward` fails
/// (`deserialize_with` lifts serde's missing-`Option` default), and any other
/// departure fails too — the general decoder then gives its answer.
#[derive(Deserialize)]
struct StepHead<'a> {
    #[serde(borrow)]
    op: &'a str,
    #[serde(borrow)]
    arrays: (VectorDecl<'a>, VectorDecl<'a>),
    t: f64,
    #[serde(deserialize_with = "present")]
    reward: Option<f64>,
    terminated: bool,
    truncated: bool,
}

fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    Option::<f64>::deserialize(d)
}

/// A lockstep loop decodes a step reply per control step, so well-formed
/// ones skip the general decoder's JSON tree; `None` for anything else
/// (errors included), which [`decode_reply_general`] then decodes — so the
/// result is always the general decoder's.
fn step_reply_fast(bytes: &[u8]) -> Option<StepReply> {
    let (h, payload) = prefix(bytes).ok()?;
    let head: StepHead = serde_json::from_slice(h).ok()?;
    let ((on, (n_obs,)), (sn, (n_state,))) = head.arrays;
    if head.op != "step" || on != "obs" || sn != "state" {
        return None;
    }
    if payload.len() != n_obs.checked_add(n_state)?.checked_mul(8)? {
        return None;
    }
    let mut vals = f64s(payload);
    let obs: Vec<f64> = vals.by_ref().take(n_obs).collect();
    let state: Vec<f64> = vals.collect();
    let finite = obs.iter().chain(&state).all(|x| x.is_finite())
        && head.t.is_finite()
        && head.reward.is_none_or(f64::is_finite);
    finite.then_some(StepReply {
        obs,
        state,
        t: head.t,
        reward: head.reward,
        terminated: head.terminated,
        truncated: head.truncated,
    })
}

/// [`decode_reply`] without the step fast path.
fn decode_reply_general(bytes: &[u8]) -> Result<Reply, WireError> {
    let mut f = split(bytes, Side::Reply)?;
    match f.op.as_str() {
        "describe" => {
            f.take(&[])?;
            let d: Description = f.fields()?;
            d.check()?;
            Ok(Reply::Describe(d))
        }
        "reset" => {
            let mut a = f.take(&[("obs", 1), ("state", 1)])?;
            f.finite(&a[0])?;
            f.finite(&a[1])?;
            let ResetReplyFields { t } = f.fields()?;
            Ok(Reply::Reset(ResetReply {
                obs: std::mem::take(&mut a[0].data),
                state: std::mem::take(&mut a[1].data),
                t,
            }))
        }
        "step" => {
            for k in ["reward", "terminated", "truncated", "t"] {
                if !f.header.contains_key(k) {
                    return Err(WireError::msg("step", format!("missing field `{k}`")));
                }
            }
            let mut a = f.take(&[("obs", 1), ("state", 1)])?;
            f.finite(&a[0])?;
            f.finite(&a[1])?;
            let s: StepReplyFields = f.fields()?;
            if let Some(r) = s.reward.filter(|r| !r.is_finite()) {
                return Err(WireError::msg(
                    "step",
                    format!("reward is {r} (must be finite)"),
                ));
            }
            Ok(Reply::Step(StepReply {
                obs: std::mem::take(&mut a[0].data),
                state: std::mem::take(&mut a[1].data),
                t: s.t,
                reward: s.reward,
                terminated: s.terminated,
                truncated: s.truncated,
            }))
        }
        "rollout" => {
            let NoFields {} = f.fields()?;
            let mut a = f.take(&[("obs", 3)])?;
            f.finite(&a[0])?;
            let sh = a[0].shape.clone();
            Ok(Reply::Rollout(RolloutReply {
                obs: std::mem::take(&mut a[0].data),
                m: sh[0],
                horizon: sh[1],
                obs_dim: sh[2],
            }))
        }
        "error" => {
            f.take(&[])?;
            let e: ErrorFields = f.fields()?;
            Ok(Reply::Error(ErrorReply {
                code: e.code,
                message: e.message,
            }))
        }
        other => Err(WireError::msg(
            other,
            "unknown reply op (expected describe, reset, step, rollout or error)",
        )),
    }
}

/// [`decode_request`], recording a rejection in `stats`.
pub fn decode_request_counted(bytes: &[u8], stats: &RejectStats) -> Result<Request, WireError> {
    decode_request(bytes).inspect_err(|e| stats.record(e))
}

/// [`decode_reply`], recording a rejection in `stats`.
pub fn decode_reply_counted(bytes: &[u8], stats: &RejectStats) -> Result<Reply, WireError> {
    decode_reply(bytes).inspect_err(|e| stats.record(e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc() -> Description {
        Description {
            name: "pendulum".into(),
            instance: "a1b2c3d4".into(),
            kind: Kind::Builtin,
            state_dim: 2,
            obs_dim: 2,
            action_dim: 1,
            dt: 0.05,
            action_lo: vec![-2.0],
            action_hi: vec![2.0],
            state_names: vec!["theta".into(), "theta_dot".into()],
            obs_names: vec!["theta".into(), "theta_dot".into()],
            action_names: vec!["torque".into()],
            rollout: true,
            reward: false,
            deterministic: true,
        }
    }

    #[test]
    fn a_simulator_that_does_not_say_is_not_deterministic() {
        let mut v = serde_json::to_value(desc()).expect("a description");
        assert_eq!(v["deterministic"], json!(true));
        if let Some(o) = v.as_object_mut() {
            o.remove("deterministic");
        }
        let d: Description = serde_json::from_value(v).expect("still a description");
        assert!(!d.deterministic);
    }

    #[test]
    fn requests_round_trip() {
        let mut options = Options::new();
        options.insert("env".into(), json!("HalfCheetah-v5"));
        options.insert("gain".into(), json!(2.5));
        options.insert("render".into(), json!(false));
        let reqs = [
            Request::Describe {
                options: Options::new(),
            },
            Request::Describe {
                options: options.clone(),
            },
            Request::Reset {
                seed: None,
                options: Options::new(),
            },
            Request::Reset {
                seed: Some(u64::MAX),
                options: options.clone(),
            },
            Request::Step {
                action: vec![0.5, -1.25],
            },
            Request::Rollout(RolloutRequest {
                state: vec![1.0, 2.0],
                controls: (0..6).map(f64::from).collect(),
                m: 3,
                horizon: 2,
                action_dim: 1,
            }),
        ];
        for r in reqs {
            assert_eq!(decode_request(&r.encode()).unwrap(), r);
        }
    }

    #[test]
    fn options_are_sent_only_when_given_and_must_be_scalars() {
        let plain = Request::Reset {
            seed: Some(1),
            options: Options::new(),
        }
        .encode();
        assert!(!String::from_utf8_lossy(&plain).contains("options"));
        let bad = raw(
            1,
            r#"{"op":"reset","arrays":[],"seed":1,"options":{"env":["a"]}}"#,
            &[],
        );
        let e = decode_request(&bad).expect_err("a list is not an option value");
        assert!(e.to_string().contains("options.env"), "{e}");
        let bad = raw(1, r#"{"op":"describe","arrays":[],"options":3}"#, &[]);
        assert!(decode_request(&bad).is_err());
    }

    #[test]
    fn describe_kind_is_open() {
        // A third-party simulator names itself; the names hetbo knows map
        // to their variants, both ways.
        for (word, kind) in [
            ("gazebo", Kind::Other("gazebo".into())),
            ("builtin", Kind::Builtin),
            ("robot", Kind::Robot),
        ] {
            let mut d = desc();
            d.kind = kind.clone();
            let back = decode_reply(&Reply::Describe(d.clone()).encode()).unwrap();
            assert_eq!(back, Reply::Describe(d));
            assert_eq!(kind.to_string(), word);
            let json = serde_json::to_string(&kind).unwrap();
            assert_eq!(json, format!("\"{word}\""));
            assert_eq!(serde_json::from_str::<Kind>(&json).unwrap(), kind);
        }
        for bad in ["", "   ", "a\nb"] {
            let mut d = desc();
            d.kind = Kind::Other(bad.into());
            let e = decode_reply(&Reply::Describe(d).encode()).unwrap_err();
            assert!(e.to_string().contains("kind"), "{bad:?}: {e}");
        }
    }

    #[test]
    fn replies_round_trip() {
        let reps = [
            Reply::Describe(desc()),
            Reply::Reset(ResetReply {
                obs: vec![1.0, 2.0],
                state: vec![1.0, 2.0, 3.0],
                t: 0.0,
            }),
            Reply::Step(StepReply {
                obs: vec![1.0],
                state: vec![2.0],
                t: 0.05,
                reward: Some(-1.5),
                terminated: true,
                truncated: false,
            }),
            Reply::Step(StepReply {
                obs: vec![1.0],
                state: vec![2.0],
                t: 0.05,
                reward: None,
                terminated: false,
                truncated: true,
            }),
            Reply::Rollout(RolloutReply {
                obs: vec![0.25; 12],
                m: 2,
                horizon: 3,
                obs_dim: 2,
            }),
            Reply::Error(ErrorReply {
                code: ErrorCode::NotReset,
                message: "step before reset".into(),
            }),
        ];
        for r in reps {
            assert_eq!(decode_reply(&r.encode()).unwrap(), r);
        }
    }

    /// The byte layout of docs/protocol.md, written out by hand.
    #[test]
    fn frame_layout_matches_the_protocol_page() {
        let b = encode_step_request(&[1.5]);
        assert_eq!(&b[0..4], b"HB\x01\x00");
        let h = u32::from_le_bytes([b[4], b[5], b[6], b[7]]) as usize;
        let header: Value = serde_json::from_slice(&b[8..8 + h]).unwrap();
        assert_eq!(header, json!({"op": "step", "arrays": [["action", [1]]]}));
        assert_eq!(&b[8 + h..], &[0, 0, 0, 0, 0, 0, 0xf8, 0x3f]);
    }

    fn raw(version: u16, header: &str, payload: &[f64]) -> Vec<u8> {
        let mut v = b"HB".to_vec();
        v.extend_from_slice(&version.to_le_bytes());
        v.extend_from_slice(&(header.len() as u32).to_le_bytes());
        v.extend_from_slice(header.as_bytes());
        for x in payload {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v
    }

    #[test]
    fn malformed_frames_name_the_problem() {
        let cases: Vec<(Vec<u8>, ErrorCode, &str)> = vec![
            (b"HB\x01".to_vec(), ErrorCode::BadFrame, "shorter"),
            (
                b"XY\x01\x00\x00\x00\x00\x00".to_vec(),
                ErrorCode::BadFrame,
                "magic",
            ),
            (
                raw(2, r#"{"op":"describe","arrays":[]}"#, &[]),
                ErrorCode::Version,
                "version 2",
            ),
            (
                raw(1, r#"{"op":"describe","arrays":[]"#, &[]),
                ErrorCode::BadFrame,
                "JSON",
            ),
            (
                raw(1, r#"[1,2]"#, &[]),
                ErrorCode::BadFrame,
                "not a JSON object",
            ),
            (
                raw(1, r#"{"op":"describe","arrays":[],"extra":1}"#, &[]),
                ErrorCode::BadRequest,
                "extra",
            ),
            (
                raw(1, r#"{"op":"reset","arrays":[]}"#, &[]),
                ErrorCode::BadRequest,
                "seed",
            ),
            (
                raw(1, r#"{"op":"reset","arrays":[],"seed":-1}"#, &[]),
                ErrorCode::BadRequest,
                "reset",
            ),
            (
                raw(1, r#"{"op":"step","arrays":[["action",[2]]]}"#, &[1.0]),
                ErrorCode::BadFrame,
                "8 bytes follow",
            ),
            (
                raw(1, r#"{"op":"step","arrays":[["action",[1]]]}"#, &[1.0, 2.0]),
                ErrorCode::BadFrame,
                "16 bytes",
            ),
            (
                raw(1, r#"{"op":"step","arrays":[["action",[1]]]}"#, &[f64::NAN]),
                ErrorCode::BadRequest,
                "NaN",
            ),
            (
                raw(1, r#"{"op":"step","arrays":[["action",[1,1]]]}"#, &[1.0]),
                ErrorCode::BadRequest,
                "shape",
            ),
            (
                raw(1, r#"{"op":"step","arrays":[["actoin",[1]]]}"#, &[1.0]),
                ErrorCode::BadRequest,
                "actoin",
            ),
            (
                raw(
                    1,
                    r#"{"op":"rollout","arrays":[["state",[1]],["controls",[2,1]]]}"#,
                    &[0.0, 1.0, 2.0],
                ),
                ErrorCode::BadRequest,
                "controls",
            ),
            (
                raw(
                    1,
                    r#"{"op":"step","arrays":[["action",[4294967296,4294967296,4294967296]]]}"#,
                    &[],
                ),
                ErrorCode::BadRequest,
                "overflow",
            ),
            (
                raw(1, r#"{"op":"jump","arrays":[]}"#, &[]),
                ErrorCode::BadRequest,
                "unknown request op",
            ),
        ];
        for (bytes, code, needle) in cases {
            let e = decode_request(&bytes).unwrap_err();
            assert_eq!(e.code(), code, "{e}");
            assert!(e.to_string().contains(needle), "{e} lacks {needle}");
        }
    }

    #[test]
    fn bad_replies_are_rejected() {
        let mut d = serde_json::to_value(desc()).unwrap();
        d["action_lo"] = json!([]);
        let mut h = obj(d);
        h.insert("op".into(), "describe".into());
        h.insert("arrays".into(), json!([]));
        let e = decode_reply(&raw(1, &Value::Object(h).to_string(), &[])).unwrap_err();
        assert!(e.to_string().contains("action_lo"), "{e}");
        let e = decode_reply(&raw(1, r#"{"op":"step","arrays":[["obs",[1]],["state",[1]]],"t":0,"terminated":false,"truncated":false}"#, &[1.0, 1.0])).unwrap_err();
        assert!(e.to_string().contains("reward"), "{e}");
        let e = decode_reply(&raw(
            1,
            r#"{"op":"error","arrays":[],"code":"oops","message":"x"}"#,
            &[],
        ))
        .unwrap_err();
        assert!(e.to_string().contains("oops"), "{e}");
    }

    #[test]
    fn replies_ignore_unknown_fields_requests_do_not() {
        let step = r#"{"op":"step","arrays":[["obs",[1]],["state",[1]]],"t":0.5,"reward":-1.0,"terminated":false,"truncated":false,"contact":true}"#;
        match decode_reply(&raw(1, step, &[2.0, 3.0])).unwrap() {
            Reply::Step(r) => {
                assert_eq!((r.obs, r.state, r.t), (vec![2.0], vec![3.0], 0.5));
                assert_eq!(r.reward, Some(-1.0));
            }
            other => panic!("{other:?}"),
        }
        let reset = r#"{"op":"reset","arrays":[["obs",[1]],["state",[1]]],"t":0,"note":"x"}"#;
        assert!(matches!(
            decode_reply(&raw(1, reset, &[0.0, 0.0])),
            Ok(Reply::Reset(_))
        ));
        let mut d = serde_json::to_value(desc()).unwrap();
        d["firmware"] = json!("2.1");
        let mut h = obj(d);
        h.insert("op".into(), "describe".into());
        h.insert("arrays".into(), json!([]));
        assert_eq!(
            decode_reply(&raw(1, &Value::Object(h).to_string(), &[])).unwrap(),
            Reply::Describe(desc())
        );
        // Rollout and error replies follow the same rule.
        let rollout = r#"{"op":"rollout","arrays":[["obs",[1,1,2]]],"sim_time_s":0.01}"#;
        match decode_reply(&raw(1, rollout, &[1.0, 2.0])).unwrap() {
            Reply::Rollout(r) => assert_eq!(
                (r.obs, r.m, r.horizon, r.obs_dim),
                (vec![1.0, 2.0], 1, 1, 2)
            ),
            other => panic!("{other:?}"),
        }
        let error = r#"{"op":"error","arrays":[],"code":"internal","message":"x","trace":"y"}"#;
        assert!(matches!(
            decode_reply(&raw(1, error, &[])),
            Ok(Reply::Error(ErrorReply {
                code: ErrorCode::Internal,
                ..
            }))
        ));
        // An extra array is not an optional field: still an error.
        let extra = r#"{"op":"reset","arrays":[["obs",[1]],["state",[1]],["x",[1]]],"t":0}"#;
        assert!(decode_reply(&raw(1, extra, &[0.0, 0.0, 0.0])).is_err());
        let req = r#"{"op":"step","arrays":[["action",[1]]],"contact":true}"#;
        let e = decode_request(&raw(1, req, &[0.0])).unwrap_err();
        assert_eq!(e.code(), ErrorCode::BadRequest);
        assert!(e.to_string().contains("unknown field `contact`"), "{e}");
        let req = r#"{"op":"reset","arrays":[],"seed":1,"sed":2}"#;
        let e = decode_request(&raw(1, req, &[])).unwrap_err();
        assert_eq!(e.code(), ErrorCode::BadRequest);
        let m = e.to_string();
        assert!(
            m.contains("unknown field `sed`") && m.contains("`seed`"),
            "{m}"
        );
        let req = r#"{"op":"rollout","arrays":[["state",[1]],["controls",[1,1,1]]],"fast":1}"#;
        let e = decode_request(&raw(1, req, &[0.0, 0.0])).unwrap_err();
        assert!(e.to_string().contains("unknown field `fast`"), "{e}");
    }

    #[test]
    fn stats_count_by_code() {
        let s = RejectStats::default();
        let _ = decode_request_counted(b"", &s);
        let _ = decode_request_counted(&raw(9, "{}", &[]), &s);
        let _ = decode_request_counted(&raw(1, r#"{"op":"x","arrays":[]}"#, &[]), &s);
        let _ = decode_request_counted(
            &Request::Describe {
                options: Options::new(),
            }
            .encode(),
            &s,
        );
        assert_eq!(
            (s.bad_frame(), s.version(), s.bad_request(), s.total()),
            (1, 1, 1, 3)
        );
    }

    /// Step reply headers: the well-formed ones the fast path takes and the
    /// near misses it must hand to the general decoder.
    const STEP_HEADERS: &[&str] = &[
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]]],"t":1e-3,"reward":-2.5,"terminated":true,"truncated":false,"extra":[1]}"#,
        r#"{ "truncated":true, "terminated":false, "reward":3, "t":7, "arrays":[["obs",[2]],["state",[3]]], "op":"step" }"#,
        r#"{"op":"step","arrays":[["obs",[4]],["state",[1]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]]],"t":0.05,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["ob\u0073",[2]],["state",[3]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["state",[3]],["obs",[2]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[1,2]],["state",[3]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]]],"t":0.05,"t":0.1,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]]],"t":"0","reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]]],"t":1e400,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"reset","arrays":[["obs",[2]],["state",[3]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"step","arrays":[["obs",[2]],["state",[3]],["x",[0]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#,
        r#"{"op":"error","arrays":[],"code":"internal","message":"diverged"}"#,
    ];

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4000))]
        /// Whatever the bytes, decode_reply answers as the general decoder:
        /// the fast path only ever skips work.
        #[test]
        fn step_fast_path_agrees_with_the_general_decoder(
            hi in 0..STEP_HEADERS.len(),
            vals in proptest::collection::vec(
                proptest::prop_oneof![8 => -1e3f64..1e3, 1 => proptest::prelude::Just(f64::NAN),
                                      1 => proptest::prelude::Just(f64::INFINITY)], 0..7),
            edits in proptest::collection::vec((proptest::prelude::any::<usize>(), proptest::prelude::any::<u8>()), 0..3),
        ) {
            let mut b = raw(1, STEP_HEADERS[hi], &vals);
            for (i, x) in edits {
                let n = b.len();
                b[i % n] = x;
            }
            let got = format!("{:?}", decode_reply(&b));
            let want = format!("{:?}", decode_reply_general(&b));
            proptest::prop_assert_eq!(got, want);
        }
    }

    #[test]
    fn step_fast_path_takes_the_well_formed_replies() {
        for (i, h) in STEP_HEADERS.iter().enumerate() {
            let b = raw(1, h, &[1.0, 2.0, 3.0, 4.0, 5.0]);
            let fast = step_reply_fast(&b);
            assert_eq!(fast.is_some(), i < 4, "{h}");
            if let Some(r) = fast {
                assert_eq!(Ok(Reply::Step(r)), decode_reply_general(&b), "{h}");
            }
        }
        let b = raw(1, STEP_HEADERS[0], &[1.0, f64::NAN, 3.0, 4.0, 5.0]);
        assert!(step_reply_fast(&b).is_none());
        assert!(decode_reply(&b)
            .unwrap_err()
            .to_string()
            .contains("must be finite"));
    }
}
