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
//!
//! Where the CPU has AVX2 a row is drawn four words at a time: the
//! counters, SplitMix64 and the ziggurat's fast path (≈ 99 % of samples:
//! one word, a table look-up, a multiply and a compare) in lanes; a lane the
//! fast path rejects, and every sample after it in the group, is drawn by
//! the scalar sampler from the same word on. So the row is the scalar
//! row bit for bit, whatever the lanes do. The layer table the fast path
//! reads is read out of rand_distr's own sampler ([`layers`]), so it is
//! exactly the one the scalar path uses.

use rand::RngCore;
use rand_distr::{Distribution, StandardNormal};

use hetbo_seed::{finalize as mix, GAMMA};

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
        #[cfg(target_arch = "x86_64")]
        if crate::lane::avx::available() {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { lanes::row_avx2(key, out) };
            return;
        }
        row_scalar(key, 0, out);
    }
}

/// The samples of row `key` from word `k + 1` on, one at a time.
#[inline]
fn row_scalar(key: u64, k: u64, out: &mut [f64]) {
    let mut g = Row { key, k };
    for x in out {
        *x = StandardNormal.sample(&mut g);
    }
}

/// The ziggurat's 256 layers as the fast path reads them: a sample from
/// word w is x = u·x[i] (i = w & 0xff, u ∈ [−1, 1) from w's top 52 bits),
/// kept if |x| < next[i]; otherwise the sampler goes on to its slow path.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct Layers {
    /// (x[i], next[i]) side by side, for one 16-byte load per sample.
    pairs: [[f64; 2]; 256],
}

/// Reads the layer table out of rand_distr's `StandardNormal` (its tables
/// are private): the word with layer i and u = 2⁻¹⁰ takes the fast path and
/// returns x = 2⁻¹⁰·x[i] exactly, a power-of-two scaling. Layer 255 never
/// passes the fast path (its lower edge is 0), so it is read through its
/// slow path with the uniform draw next to 1, which accepts. A layer whose
/// read-out does not go as planned gets `next` = 0: the lanes then leave
/// every sample of it to the scalar sampler, which is slower but still
/// exact, so the stream never depends on this read-out being right.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn layers() -> &'static Layers {
    static LAYERS: std::sync::OnceLock<Layers> = std::sync::OnceLock::new();
    LAYERS.get_or_init(|| {
        /// Hands out its words, then words that end any sampler quickly.
        struct Script {
            words: [u64; 2],
            used: usize,
        }
        impl RngCore for Script {
            fn next_u64(&mut self) -> u64 {
                self.used += 1;
                // Past the script: layer 128 at u = 0 returns at once.
                self.words
                    .get(self.used - 1)
                    .copied()
                    .unwrap_or((1u64 << 63) | 128)
            }
            fn next_u32(&mut self) -> u32 {
                (self.next_u64() >> 32) as u32
            }
            fn fill_bytes(&mut self, dst: &mut [u8]) {
                dst.fill(0);
            }
        }
        const SCALE: f64 = 1.0 / 1024.0;
        // u = (2 + 2·m/2⁵²) − 3 = 2⁻¹⁰ for this 52-bit fraction m.
        const M: u64 = (1 << 51) | (1 << 41);
        let mut x = [f64::NAN; 256];
        for (i, xi) in x.iter_mut().enumerate() {
            let (words, want) = if i < 255 {
                ([(M << 12) | i as u64, 0], 1)
            } else {
                ([(M << 12) | 255, u64::MAX], 2)
            };
            let mut s = Script { words, used: 0 };
            let v: f64 = StandardNormal.sample(&mut s);
            if s.used == want {
                *xi = v / SCALE;
            }
        }
        let mut next = [0.0; 256];
        for i in 0..255 {
            // The fast path's bound for layer i is the next layer's edge;
            // layer 255's is 0, so it always leaves the lanes.
            if x[i].is_finite() && x[i + 1].is_finite() && x[i + 1] < x[i] {
                next[i] = x[i + 1];
            }
        }
        let mut pairs = [[0.0; 2]; 256];
        for (i, p) in pairs.iter_mut().enumerate() {
            *p = [if x[i].is_finite() { x[i] } else { 0.0 }, next[i]];
        }
        Layers { pairs }
    })
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    use super::{layers, row_scalar, Row, GAMMA};
    use core::arch::x86_64::*;
    use rand_distr::{Distribution, StandardNormal};

    /// a·c mod 2⁶⁴ per lane, from 32 × 32 → 64-bit products (AVX2 has no
    /// 64-bit multiply).
    #[inline(always)]
    unsafe fn mul64(a: __m256i, c: u64) -> __m256i {
        let c_lo = _mm256_set1_epi64x((c & 0xFFFF_FFFF) as i64);
        let c_hi = _mm256_set1_epi64x((c >> 32) as i64);
        let lo = _mm256_mul_epu32(a, c_lo);
        let cross = _mm256_add_epi64(
            _mm256_mul_epu32(_mm256_srli_epi64::<32>(a), c_lo),
            _mm256_mul_epu32(a, c_hi),
        );
        _mm256_add_epi64(lo, _mm256_slli_epi64::<32>(cross))
    }

    /// [`hetbo_seed::finalize`] per lane.
    #[inline(always)]
    unsafe fn mix4(mut z: __m256i) -> __m256i {
        z = mul64(
            _mm256_xor_si256(z, _mm256_srli_epi64::<30>(z)),
            0xBF58_476D_1CE4_E5B9,
        );
        z = mul64(
            _mm256_xor_si256(z, _mm256_srli_epi64::<27>(z)),
            0x94D0_49BB_1331_11EB,
        );
        _mm256_xor_si256(z, _mm256_srli_epi64::<31>(z))
    }

    /// The row of `key` into `out`, four words per step (module doc).
    /// Returns how many samples the scalar sampler drew.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn row_avx2(key: u64, out: &mut [f64]) -> usize {
        let t = layers();
        let n = out.len();
        let step = [1u64, 2, 3, 4].map(|l| l.wrapping_mul(GAMMA) as i64);
        let step = _mm256_loadu_si256(step.as_ptr().cast());
        let low8 = _mm256_set1_epi64x(0xff);
        let exp = _mm256_set1_epi64x(0x4000_0000_0000_0000);
        let three = _mm256_set1_pd(3.0);
        let sign = _mm256_set1_pd(-0.0);
        let (mut o, mut k, mut slow) = (0usize, 0u64, 0usize);
        while o + 4 <= n {
            // Words k+1 … k+4 of the row.
            let base = _mm256_set1_epi64x(key.wrapping_add(k.wrapping_mul(GAMMA)) as i64);
            let bits = mix4(_mm256_add_epi64(base, step));
            let i: [u64; 4] = core::mem::transmute(_mm256_and_si256(bits, low8));
            let u = _mm256_sub_pd(
                _mm256_castsi256_pd(_mm256_or_si256(_mm256_srli_epi64::<12>(bits), exp)),
                three,
            );
            // (x, edge) of each lane's layer: four 16-byte loads and two
            // shuffles, cheaper here than two gathers.
            let p = |l: usize| _mm_loadu_pd(t.pairs[(i[l] & 0xff) as usize].as_ptr());
            let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(p(0)), p(2));
            let b = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(p(1)), p(3));
            let x = _mm256_mul_pd(u, _mm256_unpacklo_pd(a, b));
            let edge = _mm256_unpackhi_pd(a, b);
            let fast = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, x), edge);
            let fast = _mm256_movemask_pd(fast) as u32;
            if fast == 0b1111 {
                _mm256_storeu_pd(out.as_mut_ptr().add(o), x);
                o += 4;
                k += 4;
                continue;
            }
            // Keep the lanes before the first rejection; draw that sample
            // with the scalar sampler from its own word on.
            let keep = fast.trailing_ones() as usize;
            let mut v = [0.0; 4];
            _mm256_storeu_pd(v.as_mut_ptr(), x);
            out[o..o + keep].copy_from_slice(&v[..keep]);
            o += keep;
            let mut g = Row {
                key,
                k: k + keep as u64,
            };
            out[o] = StandardNormal.sample(&mut g);
            o += 1;
            k = g.k;
            slow += 1;
        }
        row_scalar(key, k, &mut out[o..]);
        slow + (n - o)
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

    /// The layer table read out of rand_distr: the ziggurat's edges fall
    /// from x₀ ≈ 3.91 through R ≈ 3.654 (its tail start) towards 0, and
    /// every layer but the last has a fast path.
    #[test]
    fn the_layer_table_is_the_ziggurats() {
        let t = &layers().pairs;
        assert!((t[0][0] - 3.910757959537).abs() < 1e-9, "x0 = {}", t[0][0]);
        assert!((t[1][0] - 3.654152885361).abs() < 1e-9, "R = {}", t[1][0]);
        assert!(t.windows(2).all(|w| w[1][0] < w[0][0] && w[1][0] > 0.0));
        assert!((0..255).all(|i| t[i][1] == t[i + 1][0]));
        assert_eq!(t[255][1], 0.0);
    }

    /// The lane rows are the scalar rows bit for bit, over rows long and
    /// short, keys many, and enough samples that the slow paths (rejected
    /// lanes, the tail layer, the last layer) are all taken.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lane_rows_equal_scalar_rows() {
        if !crate::lane::avx::available() {
            eprintln!("no AVX2 on this CPU: lane rows not tested");
            return;
        }
        let (mut slow, mut total, mut tail) = (0, 0, 0);
        for r in 0..3000u64 {
            let key = mix(r.wrapping_mul(0x1234_5678_9ABC_DEF1));
            let len = (r % 203) as usize;
            let (mut a, mut b) = (vec![0.0; len], vec![1.0; len]);
            row_scalar(key, 0, &mut a);
            // SAFETY: AVX2 checked above.
            slow += unsafe { lanes::row_avx2(key, &mut b) };
            total += len;
            tail += a.iter().filter(|x| x.abs() > 3.654152885361).count();
            let (ab, bb): (Vec<u64>, Vec<u64>) = (
                a.iter().map(|x| x.to_bits()).collect(),
                b.iter().map(|x| x.to_bits()).collect(),
            );
            assert_eq!(ab, bb, "row {r} (length {len})");
        }
        // ≈ 1.2 % rejections + the last layer + the remainders.
        assert!(
            slow > total / 100,
            "{slow} of {total} drawn by the scalar sampler"
        );
        assert!(tail > 0, "no sample from the tail");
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
