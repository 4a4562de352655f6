//! The control noise ε ~ N(0, 1) of §III-B (scaled by σ_ε by the caller), as
//! a counter-based stream: sample k of rollout j at control step n is a
//! function of (seed, n, j, k) alone, so any split of the rollouts over
//! threads draws the same numbers.
//!
//! Each (seed, step, rollout) has a 64-bit row key, and word k of the row is
//! the SplitMix64 output function applied to key + (k + 1)·γ (γ the golden
//! ratio constant): a counter-based generator, the counter being the word's
//! index, so a row can be drawn alone, in any order, on any thread. A
//! ziggurat (rand_distr's `StandardNormal`, one word per sample but for its
//! rare rejections) turns the words into normals.
//!
//! Measured here: ChaCha8 blocks through the same ziggurat spent more time
//! making words than the rest of the MPPI step together, and a four-lane
//! Box–Muller on the portable (SSE2) build of the lane type cost three
//! times the ziggurat per sample.

use rand::RngCore;
use rand_distr::{Distribution, StandardNormal};

const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output function: a bijection of u64 with good avalanche.
#[inline(always)]
pub(crate) fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seeded source of per-(step, rollout) Gaussian rows.
#[derive(Debug, Clone)]
pub(crate) struct Noise {
    key: u64,
}

/// The words of one row: a counter and its key.
struct Row {
    key: u64,
    k: u64,
}

impl RngCore for Row {
    #[inline(always)]
    fn next_u64(&mut self) -> u64 {
        self.k = self.k.wrapping_add(1);
        mix(self.key.wrapping_add(self.k.wrapping_mul(GAMMA)))
    }
    #[inline(always)]
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for c in dst.chunks_mut(8) {
            let w = self.next_u64().to_le_bytes();
            c.copy_from_slice(&w[..c.len()]);
        }
    }
}

impl Noise {
    /// The stream of an episode seed.
    pub(crate) fn new(seed: u64) -> Self {
        Self {
            key: mix(seed.wrapping_add(GAMMA)),
        }
    }

    /// Fills `out` with the standard normals of rollout `rollout` at control
    /// step `step`.
    pub(crate) fn row(&self, step: u64, rollout: usize, out: &mut [f64]) {
        // Row keys: the episode key, mixed with the step, mixed with the
        // rollout; distinct rows land 2⁶⁴-far apart on average, so their
        // counters never meet in practice.
        let key =
            mix(mix(self.key ^ step.wrapping_mul(GAMMA)) ^ (rollout as u64).wrapping_add(GAMMA));
        let mut g = Row { key, k: 0 };
        for x in out {
            *x = StandardNormal.sample(&mut g);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_depend_on_seed_step_and_rollout_only() {
        let draw = |seed: u64, step: u64, j: usize, len: usize| {
            let mut v = vec![0.0; len];
            Noise::new(seed).row(step, j, &mut v);
            v
        };
        let a = draw(9, 3, 5, 37);
        // Drawing other rows first does not move this one.
        let g = Noise::new(9);
        let mut junk = vec![0.0; 37];
        for (n, j) in [(3, 7), (2, 5), (3, 4)] {
            g.row(n, j, &mut junk);
        }
        let mut b = vec![0.0; 37];
        g.row(3, 5, &mut b);
        assert_eq!(a, b);
        assert_ne!(a, draw(9, 4, 5, 37));
        assert_ne!(a, draw(9, 3, 6, 37));
        assert_ne!(a, draw(10, 3, 5, 37));
        // A longer row starts with the same numbers.
        assert_eq!(a[..], draw(9, 3, 5, 40)[..37]);
    }

    #[test]
    fn moments_are_standard_normal() {
        let g = Noise::new(1);
        let (rows, len) = (400, 250);
        let mut all = Vec::with_capacity(rows * len);
        let mut v = vec![0.0; len];
        for j in 0..rows {
            g.row(j as u64 % 3, j, &mut v);
            all.extend_from_slice(&v);
        }
        let k = all.len() as f64;
        let mean = all.iter().sum::<f64>() / k;
        let var = all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / k;
        let m4 = all.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / k;
        // 10⁵ samples: standard errors ≈ 0.003 (mean), 0.0045 (var), 0.025 (kurtosis).
        assert!(mean.abs() < 0.015, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        assert!(
            (m4 / (var * var) - 3.0).abs() < 0.12,
            "kurtosis {}",
            m4 / (var * var)
        );
        let tail = all.iter().filter(|x| x.abs() > 2.0).count() as f64 / k;
        assert!((tail - 0.0455).abs() < 0.004, "P(|z| > 2) = {tail}");
        assert!(all.iter().all(|x| x.is_finite()));
    }
}
