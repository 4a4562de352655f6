//! Sine and cosine for the model steps and task costs.
//!
//! MPPI evaluates a trigonometric function two to six times per predicted
//! state (M × T of them per control step), and the platform `sin`/`cos` are
//! function calls with several branches on the argument's range. These are
//! branch-free on the range MPPI sees (|x| < 10⁵ rad), inline, and agree with
//! the platform functions to within a few units in the last place (tested
//! below); outside that range, and for non-finite input, they call the
//! platform functions.
//!
//! Method: x = k·π/2 + r with k the nearest integer to 2x/π and r computed
//! by three-part Cody–Waite subtraction (π/2 = P1 + P2 + P3, P1 and P2 with
//! 33 significant bits so that k·P1 and k·P2 are exact for |k| < 2²⁰), then
//! the Taylor polynomials of sin and cos on |r| ≤ π/4 + ε, truncated where
//! the next term is below 5·10⁻¹⁷, and the quadrant k mod 4 picks and signs
//! one of them.

const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
const P1: f64 = 1.570_796_326_734_125_6;
const P2: f64 = 6.077_100_506_303_966e-11;
const P3: f64 = 2.022_266_248_795_950_6e-21;
/// Adding and subtracting 1.5·2⁵² rounds to the nearest integer without a
/// libm call (valid for |y| < 2⁵¹).
const ROUND: f64 = 6_755_399_441_055_744.0;
/// Beyond this |x| the reduction above loses exactness; use the platform.
const LIMIT: f64 = 1.0e5;

// 1/n! for the Taylor series.
const S3: f64 = -1.0 / 6.0;
const S5: f64 = 1.0 / 120.0;
const S7: f64 = -1.0 / 5_040.0;
const S9: f64 = 1.0 / 362_880.0;
const S11: f64 = -1.0 / 39_916_800.0;
const S13: f64 = 1.0 / 6_227_020_800.0;
const S15: f64 = -1.0 / 1_307_674_368_000.0;
const C2: f64 = -0.5;
const C4: f64 = 1.0 / 24.0;
const C6: f64 = -1.0 / 720.0;
const C8: f64 = 1.0 / 40_320.0;
const C10: f64 = -1.0 / 3_628_800.0;
const C12: f64 = 1.0 / 479_001_600.0;
const C14: f64 = -1.0 / 87_178_291_200.0;
const C16: f64 = 1.0 / 20_922_789_888_000.0;

#[inline(always)]
fn reduce(x: f64) -> (f64, u64) {
    let k = (x * TWO_OVER_PI + ROUND) - ROUND;
    let r = ((x - k * P1) - k * P2) - k * P3;
    (r, k as i64 as u64)
}

#[inline(always)]
fn sin_poly(r: f64) -> f64 {
    let z = r * r;
    let p = S13 + z * S15;
    let p = S11 + z * p;
    let p = S9 + z * p;
    let p = S7 + z * p;
    let p = S5 + z * p;
    let p = S3 + z * p;
    r + r * z * p
}

#[inline(always)]
fn cos_poly(r: f64) -> f64 {
    let z = r * r;
    let p = C14 + z * C16;
    let p = C12 + z * p;
    let p = C10 + z * p;
    let p = C8 + z * p;
    let p = C6 + z * p;
    let p = C4 + z * p;
    let p = C2 + z * p;
    1.0 + z * p
}

/// sin of the reduced argument in quadrant `q`: (sin, cos, −sin, −cos)[q mod 4].
#[inline(always)]
fn quadrant(r: f64, q: u64) -> f64 {
    let v = if q & 1 == 0 { sin_poly(r) } else { cos_poly(r) };
    f64::from_bits(v.to_bits() ^ ((q & 2) << 62))
}

/// sin x.
#[inline]
pub fn sin(x: f64) -> f64 {
    if x.abs() >= LIMIT || x.is_nan() {
        return x.sin();
    }
    if x == 0.0 {
        return x; // keeps the sign of zero
    }
    let (r, q) = reduce(x);
    quadrant(r, q)
}

/// cos x = sin(x + π/2): the same reduction, one quadrant on.
#[inline]
pub fn cos(x: f64) -> f64 {
    if x.abs() >= LIMIT || x.is_nan() {
        return x.cos();
    }
    let (r, q) = reduce(x);
    quadrant(r, q.wrapping_add(1))
}

/// (sin x, cos x) with one reduction.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() >= LIMIT || x.is_nan() {
        return x.sin_cos();
    }
    if x == 0.0 {
        return (x, 1.0);
    }
    let (r, q) = reduce(x);
    (quadrant(r, q), quadrant(r, q.wrapping_add(1)))
}

/// The same functions on four lanes at once, bit for bit equal to the scalar
/// ones above: the same reduction and polynomials, the quadrant taken from k
/// in floating point (k − 4·round(k/4) ∈ {−2, …, 2}) instead of from its
/// integer bits, and lanes outside the fast range sent to the scalar path.
/// Written once over the crate's four-lane types (portable and AVX).
pub(crate) mod x4 {
    use super::*;
    use crate::lane::Vector;

    #[inline(always)]
    fn round<V: Vector>(y: V) -> V {
        (y + ROUND) - ROUND
    }

    #[inline(always)]
    fn sin_poly<V: Vector>(r: V) -> V {
        let z = r * r;
        let p = z * S15 + S13;
        let p = z * p + S11;
        let p = z * p + S9;
        let p = z * p + S7;
        let p = z * p + S5;
        let p = z * p + S3;
        r + r * z * p
    }

    #[inline(always)]
    fn cos_poly<V: Vector>(r: V) -> V {
        let z = r * r;
        let p = z * C16 + C14;
        let p = z * p + C12;
        let p = z * p + C10;
        let p = z * p + C8;
        let p = z * p + C6;
        let p = z * p + C4;
        let p = z * p + C2;
        z * p + 1.0
    }

    /// (sin x, cos x) per lane.
    #[inline(always)]
    pub(crate) fn sin_cos<V: Vector>(x: V) -> (V, V) {
        let k = round(x * TWO_OVER_PI);
        let r = ((x - k * P1) - k * P2) - k * P3;
        let (sp, cp) = (sin_poly(r), cos_poly(r));
        let q = k - round(k * 0.25) * 4.0;
        let aq = q.abs();
        let odd = aq.eq_v(V::splat(1.0));
        let two = aq.eq_v(V::splat(2.0));
        // sin: quadrants 0..3 give s, c, −s, −c; cos is one quadrant on.
        let s0 = V::select(odd, cp, sp);
        let s = V::select(two.or(q.eq_v(V::splat(-1.0))), s0.neg(), s0);
        let c0 = V::select(odd, sp, cp);
        let c = V::select(two.or(q.eq_v(V::splat(1.0))), c0.neg(), c0);
        // sin(±0) = ±0, as the scalar path's early return keeps it.
        let s = V::select(x.eq_v(V::splat(0.0)), x, s);
        let fast = x.abs().lt_v(V::splat(LIMIT));
        if fast.all() {
            (s, c)
        } else {
            slow(x)
        }
    }

    /// Lanes with |x| ≥ the fast range or NaN: the scalar functions, lane by lane.
    #[cold]
    #[inline(never)]
    fn slow<V: Vector>(x: V) -> (V, V) {
        let a = x.to_array();
        let (mut s, mut c) = ([0.0; 4], [0.0; 4]);
        for k in 0..4 {
            (s[k], c[k]) = super::sin_cos(a[k]);
        }
        (V::from_array(s), V::from_array(c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Distance in units in the last place, for values of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        if a.signum() != b.signum() {
            return u64::MAX;
        }
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    fn check(x: f64) {
        let (s, c) = sin_cos(x);
        assert_eq!(s, sin(x));
        assert_eq!(c, cos(x));
        // Absolute agreement everywhere, relative where the value is not tiny
        // (near a zero of sin/cos both functions are ill-conditioned in x).
        for (got, want) in [(s, x.sin()), (c, x.cos())] {
            assert!((got - want).abs() <= 3.0e-16, "x = {x}: {got} vs {want}");
            if want.abs() > 1e-3 {
                assert!(ulps(got, want) <= 4, "x = {x}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn special_values() {
        for x in [0.0, -0.0, 1e-300, -1e-300, 1e-8, 0.5, 1.0, 3.0] {
            check(x);
        }
        assert_eq!(sin(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(sin(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(cos(0.0), 1.0);
        assert!(sin(f64::NAN).is_nan() && cos(f64::INFINITY).is_nan());
        assert_eq!(sin(1e7), 1e7f64.sin());
        // Multiples of π/2 and the quadrant boundaries.
        for k in -40..=40 {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            check(x);
            check(x + std::f64::consts::FRAC_PI_4);
            check(x - std::f64::consts::FRAC_PI_4);
        }
    }

    #[test]
    fn dense_sweep_of_the_range_models_see() {
        let mut x = -50.0;
        while x < 50.0 {
            check(x);
            x += 0.000_977;
        }
    }

    fn check_x4(x: [f64; 4]) {
        let (s, c) = x4::sin_cos(wide::f64x4::new(x));
        let mut got = vec![(s.to_array(), c.to_array())];
        #[cfg(target_arch = "x86_64")]
        if crate::lane::avx::available() {
            use crate::lane::Vector;
            let (s, c) = x4::sin_cos(crate::lane::Avx4::from_array(x));
            got.push((s.to_array(), c.to_array()));
        }
        for (s, c) in got {
            check_lanes(x, s, c);
        }
    }

    fn check_lanes(x: [f64; 4], s: [f64; 4], c: [f64; 4]) {
        for (k, &xk) in x.iter().enumerate() {
            let (ws, wc) = sin_cos(xk);
            assert_eq!(s[k].to_bits(), ws.to_bits(), "sin {xk}");
            assert_eq!(c[k].to_bits(), wc.to_bits(), "cos {xk}");
            assert_eq!(ws.to_bits(), sin(xk).to_bits());
            assert_eq!(wc.to_bits(), cos(xk).to_bits());
        }
    }

    #[test]
    fn four_lanes_equal_scalar_bit_for_bit() {
        let h = std::f64::consts::FRAC_PI_2;
        check_x4([0.0, -0.0, 1e-300, -1e-300]);
        check_x4([f64::NAN, 1e7, -1e5, f64::INFINITY]);
        check_x4([1e5 - 1.0, 2.0, 3.0, 4.0]);
        for k in -40..=40 {
            let x = k as f64 * h;
            check_x4([x, x + h / 2.0, x - h / 2.0, -x]);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        #[test]
        fn four_lanes_agree(a in -1.0e5f64..1.0e5, b in -50.0f64..50.0, c in -4.0f64..4.0, d in -1.5e5f64..1.5e5) {
            check_x4([a, b, c, d]);
        }
        #[test]
        fn agrees_with_platform(x in -1.0e5f64..1.0e5) {
            check(x);
        }
        #[test]
        fn agrees_near_zero(x in -1.0e-3f64..1.0e-3) {
            check(x);
        }
    }
}
