//! Codec benchmarks: `cargo bench -p hetbo-wire --bench codec`.
//!
//! A lockstep loop encodes a step request and decodes a step reply per
//! control step, and a rollout reply of M × T observations per MPPI step;
//! these are the frames measured, at the sizes of the pendulum (step) and
//! of cartpole at M = 100, T = 10 (rollout).
// criterion_main! defines `main` without a doc comment.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use hetbo_wire::{
    decode_reply, decode_request, encode_rollout_request, encode_step_request, Reply, RolloutReply,
    StepReply, StepReplyWriter,
};
use std::hint::black_box;

/// A step reply as the Python bridges write it (`op` and `arrays` first).
fn python_step_reply() -> Vec<u8> {
    let h = br#"{"op":"step","arrays":[["obs",[2]],["state",[2]]],"t":0.05,"reward":null,"terminated":false,"truncated":false}"#;
    let mut b = b"HB\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u32).to_le_bytes());
    b.extend_from_slice(h);
    for x in [0.1f64, -0.2, 0.1, -0.2] {
        b.extend_from_slice(&x.to_le_bytes());
    }
    b
}

fn codec(c: &mut Criterion) {
    let step = python_step_reply();
    c.bench_function("decode step reply (bridge form)", |b| {
        b.iter(|| decode_reply(black_box(&step)))
    });
    let rust_step = Reply::Step(StepReply {
        obs: vec![0.1, -0.2],
        state: vec![0.1, -0.2],
        t: 0.05,
        reward: Some(-1.5),
        terminated: false,
        truncated: false,
    });
    c.bench_function("encode step reply", |b| {
        b.iter(|| black_box(&rust_step).encode())
    });
    let rust_step = rust_step.encode();
    c.bench_function("decode step reply (hetbo sim form)", |b| {
        b.iter(|| decode_reply(black_box(&rust_step)))
    });
    // The native MuJoCo step's reply (rust/pystep): pendulum-sized, 2 + 5 values.
    let mut w = StepReplyWriter::new(2, 5);
    let mut out = Vec::new();
    c.bench_function("write step reply (native step)", |b| {
        b.iter(|| {
            let _ = w.set(black_box(0.05), None, false, false);
            out.resize(w.frame_len(), 0);
            w.write([0.1, -0.2, 0.05, 0.1, -0.2, 0.0, 0.0], &mut out)
        })
    });
    c.bench_function("encode step request", |b| {
        b.iter(|| encode_step_request(black_box(&[0.5])))
    });
    let req = encode_step_request(&[0.5]);
    c.bench_function("decode step request", |b| {
        b.iter(|| decode_request(black_box(&req)))
    });
    let controls = vec![0.25; 100 * 10];
    c.bench_function("encode rollout request M=100 T=10", |b| {
        b.iter(|| encode_rollout_request(black_box(&[0.0; 4]), black_box(&controls), 100, 10, 1))
    });
    let rollout = Reply::Rollout(RolloutReply {
        obs: vec![0.5; 100 * 10 * 4],
        m: 100,
        horizon: 10,
        obs_dim: 4,
    })
    .encode();
    c.bench_function("decode rollout reply M=100 T=10 nx=4", |b| {
        b.iter_batched(
            || (),
            |()| decode_reply(black_box(&rollout)),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, codec);
criterion_main!(benches);
