//! The control noise ε ~ N(0, 1) of §III-B (scaled by σ_ε by the caller), as
//! a counter-based stream: sample k of rollout j at control step n is a
//! function of (seed, n, j, k) alone, so any split of the rollouts over
//! threads draws the same numbers.
//!
//! Uniform words come from ChaCha8 blocks: the key from the episode seed,
//! the stream number from the control step, the block counter from the
//! rollout (each rollout owns a run of whole blocks). Four pairs of words
//! become eight normals at once by the Box–Muller transform in `f64x4`
//! lanes.

use crate::lane::f64x4;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wide::i32x4;

/// Words of one ChaCha block; each rollout starts on a block boundary.
const BLOCK_WORDS: usize = 16;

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

    /// A generator positioned at control step `step`, for [`Noise::row`].
    pub(crate) fn at_step(&self, step: u64) -> ChaCha8Rng {
        let mut g = self.key.clone();
        g.set_stream(step);
        g
    }

    /// Fills `out` with the standard normals of rollout `rollout` (`g` from
    /// [`Noise::at_step`]). The row length fixes how many blocks a rollout
    /// owns, so a row is the same whatever other rows are drawn.
    pub(crate) fn row(g: &mut ChaCha8Rng, rollout: usize, out: &mut [f64]) {
        let words = out.len().div_ceil(BLOCK_WORDS) * BLOCK_WORDS;
        g.set_word_pos(rollout as u128 * words as u128);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { row_avx2(g, out) };
        }
        row_any(g, out)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn row_avx2(g: &mut ChaCha8Rng, out: &mut [f64]) {
    row_any(g, out)
}

#[inline(always)]
fn row_any(g: &mut ChaCha8Rng, out: &mut [f64]) {
    let mut w = [0u32; 8];
    for chunk in out.chunks_mut(8) {
        g.fill(&mut w[..]);
        let z = box_muller(w);
        chunk.copy_from_slice(&z[..chunk.len()]);
    }
}

/// Eight standard normals from eight uniform words: words 0–3 give the
/// radii, 4–7 the angles.
#[inline(always)]
fn box_muller(w: [u32; 8]) -> [f64; 8] {
    const TWO_M32: f64 = 1.0 / 4_294_967_296.0;
    // u32 → f64 through i32 lanes (one conversion instruction): w − 2³¹.
    let lanes = |a: [u32; 4]| f64x4::from_i32x4(i32x4::new(a.map(|x| (x ^ 0x8000_0000) as i32)));
    let a = lanes([w[0], w[1], w[2], w[3]]);
    let b = lanes([w[4], w[5], w[6], w[7]]);
    // u ∈ (0, 1), never 0, so ln u is finite (|z| ≤ 6.7).
    let u = (a + 2_147_483_648.5) * TWO_M32;
    let r = (u.ln() * -2.0).sqrt();
    // θ ∈ [−π, π): the fast range of the lane sine.
    let theta = (b * TWO_M32) * std::f64::consts::TAU;
    let (s, c) = crate::trig::x4::sin_cos(theta);
    let (zc, zs) = ((r * c).to_array(), (r * s).to_array());
    [zc[0], zc[1], zc[2], zc[3], zs[0], zs[1], zs[2], zs[3]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_depend_on_seed_step_and_rollout_only() {
        let draw = |seed: u64, step: u64, j: usize, len: usize| {
            let mut g = Noise::new(seed).at_step(step);
            let mut v = vec![0.0; len];
            Noise::row(&mut g, j, &mut v);
            v
        };
        let a = draw(9, 3, 5, 37);
        // Drawing other rows first does not move this one.
        let mut g = Noise::new(9).at_step(3);
        let mut junk = vec![0.0; 37];
        for j in [7, 1, 4] {
            Noise::row(&mut g, j, &mut junk);
        }
        let mut b = vec![0.0; 37];
        Noise::row(&mut g, 5, &mut b);
        assert_eq!(a, b);
        assert_ne!(a, draw(9, 4, 5, 37));
        assert_ne!(a, draw(9, 3, 6, 37));
        assert_ne!(a, draw(10, 3, 5, 37));
        // A longer row starts with other numbers only if it owns more blocks.
        assert_eq!(a[..30], draw(9, 3, 5, 40)[..30]);
    }

    #[test]
    fn moments_are_standard_normal() {
        let n = Noise::new(1);
        let mut g = n.at_step(0);
        let (rows, len) = (400, 250);
        let mut all = Vec::with_capacity(rows * len);
        let mut v = vec![0.0; len];
        for j in 0..rows {
            Noise::row(&mut g, j, &mut v);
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
