//! Decoding: frames into messages. Every length is checked before it is
//! read, so no input panics; a bad frame is a [`WireError`] naming what was
//! wrong and where.

use crate::error::{ErrorCode, RejectStats, WireError};
use crate::message::{
    Description, ErrorReply, Options, Reply, Request, ResetReply, RolloutReply, RolloutRequest,
    StepReply,
};
use crate::{MAGIC, MAX_HEADER, MAX_RANK, VERSION};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::{Map, Value};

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

pub(crate) fn bad(m: impl Into<String>) -> WireError {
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
pub(crate) fn with_options(mut m: Map<String, Value>, options: &Options) -> Map<String, Value> {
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
pub(crate) fn step_reply_fast(bytes: &[u8]) -> Option<StepReply> {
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
pub(crate) fn decode_reply_general(bytes: &[u8]) -> Result<Reply, WireError> {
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
