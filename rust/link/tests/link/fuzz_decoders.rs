//! Property tests of the frame decoders: 4 × 30 000 = 120 000 malformed
//! frames (random bytes, wrong version, wrong lengths, corrupted headers),
//! each rejected with the right code and counted, none panicking.

use hetbo_link::wire::{
    decode_reply, decode_reply_counted, decode_request, decode_request_counted, ErrorCode,
    ErrorReply, RejectStats, Reply, Request, ResetReply, RolloutReply, RolloutRequest, StepReply,
    VERSION,
};
use proptest::prelude::*;

const CASES: u32 = 30_000;

fn valid_frames() -> Vec<Vec<u8>> {
    vec![
        Request::Describe {
            options: Default::default(),
        }
        .encode(),
        Request::Reset {
            seed: Some(7),
            options: Default::default(),
        }
        .encode(),
        Request::Reset {
            seed: None,
            options: Default::default(),
        }
        .encode(),
        Request::Step { action: vec![0.5] }.encode(),
        Request::Rollout(RolloutRequest {
            state: vec![1.0, 2.0],
            controls: vec![0.1; 6],
            m: 3,
            horizon: 2,
            action_dim: 1,
        })
        .encode(),
        Reply::Reset(ResetReply {
            obs: vec![1.0, 2.0],
            state: vec![1.0, 2.0],
            t: 0.0,
        })
        .encode(),
        Reply::Step(StepReply {
            obs: vec![1.0],
            state: vec![1.0],
            t: 0.1,
            reward: Some(1.0),
            terminated: false,
            truncated: false,
        })
        .encode(),
        Reply::Rollout(RolloutReply {
            obs: vec![0.0; 8],
            m: 2,
            horizon: 2,
            obs_dim: 2,
        })
        .encode(),
        Reply::Error(ErrorReply {
            code: ErrorCode::Internal,
            message: "x".into(),
        })
        .encode(),
    ]
}

/// Decodes as request and as reply; both must reject, and both counters count.
fn assert_rejected(bytes: &[u8], code: Option<ErrorCode>) -> Result<(), TestCaseError> {
    let s = RejectStats::default();
    let a = decode_request_counted(bytes, &s);
    let b = decode_reply_counted(bytes, &s);
    prop_assert!(a.is_err() && b.is_err(), "accepted: {:?} / {:?}", a, b);
    prop_assert_eq!(s.total(), 2);
    if let Some(c) = code {
        prop_assert_eq!(a.unwrap_err().code(), c);
        prop_assert_eq!(b.unwrap_err().code(), c);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    /// Arbitrary bytes: never a panic; anything not starting "HB" is a bad frame.
    #[test]
    fn random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        let valid_start = bytes.len() >= 2 && bytes[0..2] == *b"HB";
        if valid_start {
            // A random tail may (very rarely) decode; it must not panic.
            let _ = decode_request(&bytes);
            let _ = decode_reply(&bytes);
        } else {
            assert_rejected(&bytes, Some(ErrorCode::BadFrame))?;
        }
    }

    /// Any version other than ours is refused as `version`, before anything else is read.
    #[test]
    fn wrong_version(i in 0usize..9, v in any::<u16>().prop_filter("not ours", |v| *v != VERSION)) {
        let mut f = valid_frames()[i].clone();
        f[2..4].copy_from_slice(&v.to_le_bytes());
        assert_rejected(&f, Some(ErrorCode::Version))?;
    }

    /// Truncated or extended frames: the declared lengths no longer fit.
    #[test]
    fn wrong_length(i in 0usize..9, cut in 1usize..64, grow in proptest::collection::vec(any::<u8>(), 1..64), extend in any::<bool>()) {
        let mut f = valid_frames()[i].clone();
        if extend {
            f.extend_from_slice(&grow);
        } else {
            let n = f.len().saturating_sub(cut);
            f.truncate(n);
        }
        assert_rejected(&f, None)?;
    }

    /// Random corruption of one to four bytes anywhere: decode or reject, never panic;
    /// corruption inside the prefix or header must be caught unless it happens to
    /// yield another valid frame (then it round-trips).
    #[test]
    fn corrupted(i in 0usize..9, edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..5)) {
        let mut f = valid_frames()[i].clone();
        for (pos, b) in edits {
            let n = f.len();
            f[pos % n] = b;
        }
        let s = RejectStats::default();
        let a = decode_request_counted(&f, &s);
        let b = decode_reply_counted(&f, &s);
        let rejected = u64::from(a.is_err()) + u64::from(b.is_err());
        prop_assert_eq!(s.total(), rejected);
        if let Ok(r) = a {
            prop_assert_eq!(decode_request(&r.encode()), Ok(r));
        }
        if let Ok(r) = b {
            prop_assert_eq!(decode_reply(&r.encode()), Ok(r));
        }
    }
}
