//! The control noise ε ~ N(0, 1) of §III-B (scaled by σ_ε by the caller), as
//! a counter-based stream: sample k of rollout j at control step n is a
//! function of (seed, n, j, k) alone, so any split of the rollouts over
//! threads draws the same numbers.
//!
//! The words come from ChaCha8 blocks: the key from the episode seed, the
//! 64-bit stream number from (step, rollout), the block counter from zero;
//! a ziggurat (rand_distr's `StandardNormal`) turns them into normals. Each
//! (step, rollout) owning a whole stream, a row may take as many words as
//! the ziggurat's rare rejections need without touching another row's.
//!
//! (A four-lane Box–Muller on these words was measured too: on the
//! portable SSE2 build of the lane type, its log, square root and sine cost
//! three times the scalar ziggurat per sample.)

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A seeded source of per-(step, rollout) Gaussian rows.
#[derive(Debug, Clone)]
pub(crate) struct Noise {
    key: ChaCha8Rng,
}

impl Noise {
    /// The stream of an episode seed.
    pub(crate) fn new(seed: u64) -> Self {
        Self {
            key: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A generator to draw rows with, one per thread or block.
    pub(crate) fn generator(&self) -> ChaCha8Rng {
        self.key.clone()
    }

    /// Fills `out` with the standard normals of rollout `rollout` at control
    /// step `step` (`g` from [`Noise::generator`]).
    ///
    /// Steps and rollouts below 2³² each have their own stream; beyond
    /// that (more than four billion steps in one episode, or rollouts)
    /// streams would repeat.
    pub(crate) fn row(g: &mut ChaCha8Rng, step: u64, rollout: usize, out: &mut [f64]) {
        g.set_stream((step << 32) | (rollout as u64 & 0xFFFF_FFFF));
        g.set_word_pos(0);
        for x in out {
            *x = StandardNormal.sample(g);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_depend_on_seed_step_and_rollout_only() {
        let draw = |seed: u64, step: u64, j: usize, len: usize| {
            let mut g = Noise::new(seed).generator();
            let mut v = vec![0.0; len];
            Noise::row(&mut g, step, j, &mut v);
            v
        };
        let a = draw(9, 3, 5, 37);
        // Drawing other rows first does not move this one.
        let mut g = Noise::new(9).generator();
        let mut junk = vec![0.0; 37];
        for (n, j) in [(3, 7), (2, 5), (3, 4)] {
            Noise::row(&mut g, n, j, &mut junk);
        }
        let mut b = vec![0.0; 37];
        Noise::row(&mut g, 3, 5, &mut b);
        assert_eq!(a, b);
        assert_ne!(a, draw(9, 4, 5, 37));
        assert_ne!(a, draw(9, 3, 6, 37));
        assert_ne!(a, draw(10, 3, 5, 37));
        // A longer row starts with the same numbers.
        assert_eq!(a[..], draw(9, 3, 5, 40)[..37]);
    }

    #[test]
    fn moments_are_standard_normal() {
        let mut g = Noise::new(1).generator();
        let (rows, len) = (400, 250);
        let mut all = Vec::with_capacity(rows * len);
        let mut v = vec![0.0; len];
        for j in 0..rows {
            Noise::row(&mut g, j as u64 % 3, j, &mut v);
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
