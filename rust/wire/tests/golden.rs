//! hetbo-wire against the golden frames of `tests/fixtures/wire`
//! (docs/protocol.md §Golden frames): every frame decodes to what
//! `frames.json` describes, or is rejected with its code, and the encoders
//! write exactly the frames they are listed for. `tests/python/
//! test_wire_golden.py` checks the Python codec against the same files.

use hetbo_wire::{
    decode_reply, decode_request, ErrorCode, Reply, Request, StepReplyWriter, WireError,
};
use serde_json::{json, Map, Value};
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/wire")
}

fn frames() -> Vec<Value> {
    let path = fixtures().join("frames.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc: Value = serde_json::from_str(&text).expect("frames.json is JSON");
    doc["frames"].as_array().expect("frames is a list").clone()
}

/// A described number's f64 bits (numbers, or "NaN", "inf", "-inf").
fn bits(v: &Value) -> u64 {
    match v {
        Value::String(s) => match s.as_str() {
            "NaN" => f64::NAN,
            "inf" => f64::INFINITY,
            "-inf" => f64::NEG_INFINITY,
            other => panic!("unknown special value {other:?}"),
        },
        n => n.as_f64().expect("a number"),
    }
    .to_bits()
}

/// One decoded array: name, shape, values.
type Arr = (String, Vec<usize>, Vec<f64>);

/// A decoded message as frames.json describes one: op, fields, arrays.
type Generic = (String, Map<String, Value>, Vec<Arr>);

fn generic_request(r: &Request) -> Generic {
    let mut fields = Map::new();
    let arrays = match r {
        Request::Describe { options } => {
            if !options.is_empty() {
                fields.insert("options".into(), Value::Object(options.clone()));
            }
            vec![]
        }
        Request::Reset { seed, options } => {
            fields.insert("seed".into(), json!(seed));
            if !options.is_empty() {
                fields.insert("options".into(), Value::Object(options.clone()));
            }
            vec![]
        }
        Request::Step { action } => vec![("action".into(), vec![action.len()], action.clone())],
        Request::Rollout(r) => vec![
            ("state".into(), vec![r.state.len()], r.state.clone()),
            (
                "controls".into(),
                vec![r.m, r.horizon, r.action_dim],
                r.controls.clone(),
            ),
        ],
    };
    (r.op().into(), fields, arrays)
}

fn generic_reply(r: &Reply) -> Generic {
    let (fields, arrays) = match r {
        Reply::Describe(d) => (serde_json::to_value(d).expect("a description"), vec![]),
        Reply::Reset(r) => (
            json!({ "t": r.t }),
            vec![
                ("obs".into(), vec![r.obs.len()], r.obs.clone()),
                ("state".into(), vec![r.state.len()], r.state.clone()),
            ],
        ),
        Reply::Step(s) => (
            json!({ "t": s.t, "reward": s.reward, "terminated": s.terminated, "truncated": s.truncated }),
            vec![
                ("obs".into(), vec![s.obs.len()], s.obs.clone()),
                ("state".into(), vec![s.state.len()], s.state.clone()),
            ],
        ),
        Reply::Rollout(r) => (
            json!({}),
            vec![("obs".into(), vec![r.m, r.horizon, r.obs_dim], r.obs.clone())],
        ),
        Reply::Error(e) => (json!({ "code": e.code, "message": e.message }), vec![]),
    };
    let Value::Object(fields) = fields else {
        unreachable!("fields are built as objects")
    };
    (r.op().into(), fields, arrays)
}

/// Equal JSON values, integers and floats alike (`1` = `1.0`).
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_u64(), y.as_u64()) {
            (Some(p), Some(q)) => p == q,
            _ => x.as_f64() == y.as_f64(),
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

/// Decodes a frame of `side` into its generic form and its re-encoding.
fn decode(side: &str, data: &[u8]) -> Result<(Generic, Vec<u8>), WireError> {
    Ok(match side {
        "request" => {
            let r = decode_request(data)?;
            (generic_request(&r), r.encode())
        }
        "reply" => {
            let r = decode_reply(data)?;
            (generic_reply(&r), r.encode())
        }
        other => panic!("unknown side {other:?}"),
    })
}

fn read(f: &Value) -> (&str, Vec<u8>) {
    let file = f["file"].as_str().expect("file");
    let data = std::fs::read(fixtures().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    (file, data)
}

#[test]
fn golden_frames_decode_and_re_encode() {
    let mut checked = 0;
    for f in frames().iter().filter(|f| f.get("reject").is_none()) {
        let (file, data) = read(f);
        let ((op, fields, arrays), encoded) = decode(f["side"].as_str().expect("side"), &data)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(op, f["op"], "{file}");
        let mut want = f["fields"].as_object().expect("fields").clone();
        for k in f["unknown_fields"].as_array().into_iter().flatten() {
            want.remove(k.as_str().expect("a field name"));
        }
        assert!(
            same(&Value::Object(fields.clone()), &Value::Object(want.clone())),
            "{file}: fields {fields:?}, described {want:?}"
        );
        let described = f["arrays"].as_array().expect("arrays");
        assert_eq!(arrays.len(), described.len(), "{file}");
        for ((name, shape, vals), d) in arrays.iter().zip(described) {
            assert_eq!(name, &d[0], "{file}");
            let want_shape: Vec<usize> = serde_json::from_value(d[1].clone()).expect("a shape");
            assert_eq!(shape, &want_shape, "{file}: {name}");
            let got: Vec<u64> = vals.iter().map(|x| x.to_bits()).collect();
            let want: Vec<u64> = d[2].as_array().expect("values").iter().map(bits).collect();
            assert_eq!(got, want, "{file}: {name}");
        }
        let by: Vec<&str> = f["encoded_by"]
            .as_array()
            .expect("encoded_by")
            .iter()
            .filter_map(Value::as_str)
            .collect();
        if by.contains(&"rust") {
            assert_eq!(encoded, data, "{file}: Request/Reply::encode");
        }
        if by.contains(&"native_step") {
            let (obs, state) = (&arrays[0].2, &arrays[1].2);
            let mut w = StepReplyWriter::new(obs.len(), state.len());
            let flag = |k: &str| fields[k].as_bool().expect("a boolean");
            let t = fields["t"].as_f64().expect("t");
            w.set(
                t,
                fields["reward"].as_f64(),
                flag("terminated"),
                flag("truncated"),
            )
            .unwrap_or_else(|e| panic!("{file}: {e}"));
            let mut out = vec![0u8; w.frame_len()];
            w.write(obs.iter().chain(state).copied(), &mut out)
                .unwrap_or_else(|e| panic!("{file}: {e}"));
            assert_eq!(out, data, "{file}: StepReplyWriter");
        }
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} golden frames");
}

#[test]
fn golden_frames_are_rejected_with_their_code() {
    let mut checked = 0;
    for f in frames().iter().filter(|f| f.get("reject").is_some()) {
        let (file, data) = read(f);
        let e = match decode(f["side"].as_str().expect("side"), &data) {
            Ok(((op, ..), _)) => panic!("{file}: decoded as {op}, expected a rejection"),
            Err(e) => e,
        };
        let want: ErrorCode = serde_json::from_value(f["reject"].clone()).expect("an error code");
        assert_eq!(e.code(), want, "{file}: {e}");
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} rejected frames");
}

#[test]
fn step_reply_writer_refuses_what_does_not_fit() {
    let mut w = StepReplyWriter::new(1, 2);
    assert!(w.set(f64::NAN, None, false, false).is_err());
    assert!(w.set(0.0, Some(f64::INFINITY), false, false).is_err());
    w.set(0.5, None, false, false).expect("finite values");
    let mut short = vec![0u8; w.frame_len() - 1];
    let e = w.write([1.0, 2.0, 3.0], &mut short).unwrap_err();
    assert!(e.to_string().contains("buffer"), "{e}");
    let mut out = vec![0u8; w.frame_len()];
    let e = w.write([1.0, 2.0], &mut out).unwrap_err();
    assert!(e.to_string().contains("2 obs and state values"), "{e}");
    let e = w.write([1.0, 2.0, 3.0, 4.0], &mut out).unwrap_err();
    assert!(e.to_string().contains("more than 3"), "{e}");
    w.write([1.0, 2.0, 3.0], &mut out).expect("fits");
    assert!(matches!(decode_reply(&out), Ok(Reply::Step(s)) if s.state == [2.0, 3.0]));
}
