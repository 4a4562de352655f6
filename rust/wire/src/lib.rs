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

mod decode;
mod encode;
mod error;
mod message;

pub use decode::*;
pub use encode::*;
pub use error::*;
pub use message::*;

/// The two magic bytes that open every frame.
pub const MAGIC: [u8; 2] = *b"HB";
/// The protocol version this crate speaks.
pub const VERSION: u16 = 1;
/// Largest header accepted (bytes); headers are small, this bounds JSON parsing.
pub const MAX_HEADER: usize = 1 << 20;
/// Most dimensions an array may declare.
pub(crate) const MAX_RANK: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decode::{decode_reply_general, step_reply_fast};
    use crate::encode::obj;
    use serde_json::{json, Value};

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
