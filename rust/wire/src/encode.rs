//! Encoding: messages into frames, and the step-reply writer a lockstep
//! server reuses once per control step.

use crate::decode::{bad, with_options};
use crate::error::WireError;
use crate::message::{Reply, Request};
use crate::{MAGIC, MAX_HEADER, VERSION};
use serde_json::{json, Map, Value};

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

pub(crate) fn obj(v: Value) -> Map<String, Value> {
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
/// f64, without an exponent (`0.05`, `0`, `0.0000001`); [`decode_reply`](crate::decode_reply)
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
