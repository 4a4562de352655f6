//! # hetbo-seed
//!
//! The one home of the two small functions every seeded stream and every
//! fingerprint of hetbo is built from:
//!
//! - **SplitMix64** (Steele, Lea and Flood 2014): [`finalize`] is its output
//!   function, a bijection of `u64` with full avalanche; [`splitmix64`] is one
//!   step of the generator from a state (add the golden-ratio increment
//!   [`GAMMA`], then finalize); [`SplitMix64`] is the generator itself. The
//!   episode seeds of a run, the MPPI control noise, the built-in
//!   simulator's process noise and the tuners' per-step streams all mix
//!   their counters through these.
//! - **FNV-1a 64** ([`fnv1a`]): the fingerprint of an experiment file in the
//!   journal and the instantiation token of a controller FMU.
//!
//! No dependencies and no I/O, so the pure numerics crates (hetbo-mppi,
//! hetbo-opt) depend on it as well as the adapters. The values are part of
//! hetbo's results: a journal's episodes are reproduced from these streams,
//! so they must never change (`tests/golden.rs` pins them to the values of
//! the copies they replaced).
#![no_std]

/// The golden-ratio increment of SplitMix64, ⌊2⁶⁴/φ⌋ (odd).
pub const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output function (its finaliser): a bijection of `u64`
/// in which every input bit flips each output bit with probability ≈ ½.
/// Counter-based streams apply it to a key plus a multiple of a counter.
#[inline(always)]
pub const fn finalize(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The output of one SplitMix64 step from state `z`: `finalize(z + GAMMA)`.
/// `splitmix64(0)` is the reference generator's first output from seed 0.
#[inline(always)]
pub const fn splitmix64(z: u64) -> u64 {
    finalize(z.wrapping_add(GAMMA))
}

/// The SplitMix64 generator: each call advances the state by [`GAMMA`] and
/// returns its [`finalize`]d value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator from `seed`; its first output is `splitmix64(seed)`.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64-bit word.
    #[inline(always)]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        finalize(self.state)
    }

    /// A uniform number in [0, 1) from the next word's top 53 bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        unit_f64(self.next_u64())
    }
}

/// A uniform number in [0, 1) from a word's top 53 bits.
#[inline]
pub fn unit_f64(word: u64) -> f64 {
    (word >> 11) as f64 / (1u64 << 53) as f64
}

/// FNV-1a 64 of a byte string (offset basis 0xcbf29ce484222325, prime
/// 0x100000001b3).
pub const fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}
