//! The number type the model equations are written over: one `f64`, or four
//! of them in a SIMD register ([`wide::f64x4`]), one rollout per lane.
//!
//! Each built-in model and task cost is written once, generic over [`Lane`].
//! With `f64` it is the plant's step (and the FMU's, and `hetbo sim`'s); with
//! `f64x4` it steps four rollouts per instruction. Every operation is the
//! same IEEE operation in the same order on both, and no multiply-add is
//! fused, so a lane gives the scalar result bit for bit.

use crate::trig;
use std::ops::{Add, Div, Mul, Sub};
pub use wide::f64x4;
use wide::{CmpEq, CmpGe, CmpGt, CmpLt};

/// Arithmetic on one value or a vector of values, lane by lane.
///
/// Unary minus is [`Lane::neg`] (wide's `-x` is `0 − x`, which differs from
/// IEEE negation at zero).
pub trait Lane:
    Copy
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// A per-lane truth value.
    type Mask: Copy;
    /// Number of lanes.
    const WIDTH: usize;
    /// All lanes `x`.
    fn splat(x: f64) -> Self;
    /// −x (sign bit flipped).
    fn neg(self) -> Self;
    /// self < `rhs`, per lane.
    fn lt(self, rhs: f64) -> Self::Mask;
    /// `t` where `m` holds, else `f`.
    fn select(m: Self::Mask, t: Self, f: Self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// √x.
    fn sqrt(self) -> Self;
    /// [`f64::clamp`]: below `lo` gives `lo`, above `hi` gives `hi`, NaN stays NaN.
    fn clamp(self, lo: f64, hi: f64) -> Self;
    /// NaN lanes become 0 (an action that is not a number is applied as zero).
    fn nan_to_zero(self) -> Self;
    /// sin x as [`trig::sin`].
    fn sin(self) -> Self;
    /// cos x as [`trig::cos`].
    fn cos(self) -> Self;
    /// (sin x, cos x) as [`trig::sin_cos`].
    fn sin_cos(self) -> (Self, Self);
    /// The angle wrapped into [−π, π) as [`crate::builtin_models::wrap_angle`].
    fn wrap_angle(self) -> Self;
}

impl Lane for f64 {
    type Mask = bool;
    const WIDTH: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn neg(self) -> Self {
        -self
    }
    #[inline(always)]
    fn lt(self, rhs: f64) -> bool {
        self < rhs
    }
    #[inline(always)]
    fn select(m: bool, t: Self, f: Self) -> Self {
        if m {
            t
        } else {
            f
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn clamp(self, lo: f64, hi: f64) -> Self {
        f64::clamp(self, lo, hi)
    }
    #[inline(always)]
    fn nan_to_zero(self) -> Self {
        if self.is_nan() {
            0.0
        } else {
            self
        }
    }
    #[inline(always)]
    fn sin(self) -> Self {
        trig::sin(self)
    }
    #[inline(always)]
    fn cos(self) -> Self {
        trig::cos(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        trig::sin_cos(self)
    }
    #[inline(always)]
    fn wrap_angle(self) -> Self {
        crate::builtin_models::wrap_angle(self)
    }
}

/// A four-lane register type the rollouts and the four-lane trig run on:
/// [`f64x4`] (portable), or the AVX register `avx::Avx4` inside the AVX2
/// path. The comparisons are IEEE ordered (false for NaN), as the scalar
/// `<`, `>` and `==`.
pub(crate) trait Vector: Lane<Mask = Self> {
    /// The lanes from an array, lane k = `a[k]`.
    fn from_array(a: [f64; 4]) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f64; 4];
    /// Lane l = `x[k + l·stride]`: entry k of four rows `stride` apart.
    #[inline(always)]
    fn strided(x: &[f64], k: usize, stride: usize) -> Self {
        Self::from_array([x[k], x[k + stride], x[k + 2 * stride], x[k + 3 * stride]])
    }
    /// self == rhs, per lane.
    fn eq_v(self, rhs: Self) -> Self;
    /// self < rhs, per lane.
    fn lt_v(self, rhs: Self) -> Self;
    /// self > rhs, per lane.
    fn gt_v(self, rhs: Self) -> Self;
    /// self ≥ rhs, per lane.
    fn ge_v(self, rhs: Self) -> Self;
    /// Bitwise or of two masks.
    fn or(self, rhs: Self) -> Self;
    /// Bitwise and of two masks.
    fn and(self, rhs: Self) -> Self;
    /// Bitwise exclusive or (with −0.0: IEEE negation).
    fn xor(self, rhs: Self) -> Self;
    /// Every lane of a mask set.
    fn all(self) -> bool;
}

/// f64::clamp per lane: below `lo` gives `lo`, above `hi` gives `hi`, NaN stays.
#[inline(always)]
pub(crate) fn clamp_v<V: Vector>(x: V, lo: f64, hi: f64) -> V {
    let (l, h) = (V::splat(lo), V::splat(hi));
    let y = V::select(x.gt_v(h), h, x);
    V::select(x.lt_v(l), l, y)
}

/// NaN lanes to 0 (x == x is false exactly for NaN).
#[inline(always)]
pub(crate) fn nan_to_zero_v<V: Vector>(x: V) -> V {
    V::select(x.eq_v(x), x, V::splat(0.0))
}

/// [`crate::builtin_models::wrap_angle`] per lane.
#[inline(always)]
pub(crate) fn wrap_angle_v<V: Vector>(x: V) -> V {
    // (x + π) mod 2π is x + π itself when that lies in [0, 2π), as it does
    // for all but the steps that cross ±π; the rest take the scalar
    // remainder, lane by lane.
    use std::f64::consts::PI;
    let y = x + PI;
    let inside = y.ge_v(V::splat(0.0)).and(y.lt_v(V::splat(2.0 * PI)));
    if inside.all() {
        y - PI
    } else {
        V::from_array(x.to_array().map(crate::builtin_models::wrap_angle))
    }
}

/// The [`Lane`] methods of a [`Vector`] type, all from the generic helpers.
macro_rules! vector_lane {
    ($t:ty) => {
        impl Lane for $t {
            type Mask = $t;
            const WIDTH: usize = 4;
            #[inline(always)]
            fn splat(x: f64) -> Self {
                <$t>::splat_v(x)
            }
            #[inline(always)]
            fn neg(self) -> Self {
                self.xor(Self::splat(-0.0))
            }
            #[inline(always)]
            fn lt(self, rhs: f64) -> Self {
                self.lt_v(Self::splat(rhs))
            }
            #[inline(always)]
            fn select(m: Self, t: Self, f: Self) -> Self {
                <$t>::blend_v(m, t, f)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs_v(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt_v(self)
            }
            #[inline(always)]
            fn clamp(self, lo: f64, hi: f64) -> Self {
                $crate::lane::clamp_v(self, lo, hi)
            }
            #[inline(always)]
            fn nan_to_zero(self) -> Self {
                $crate::lane::nan_to_zero_v(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                $crate::trig::x4::sin_cos(self).0
            }
            #[inline(always)]
            fn cos(self) -> Self {
                $crate::trig::x4::sin_cos(self).1
            }
            #[inline(always)]
            fn sin_cos(self) -> (Self, Self) {
                $crate::trig::x4::sin_cos(self)
            }
            #[inline(always)]
            fn wrap_angle(self) -> Self {
                $crate::lane::wrap_angle_v(self)
            }
        }
    };
}

/// Constructors and unary operations under names that do not collide with
/// the types' own methods.
trait Raw: Sized {
    fn splat_v(x: f64) -> Self;
    fn blend_v(m: Self, t: Self, f: Self) -> Self;
    fn abs_v(self) -> Self;
    fn sqrt_v(self) -> Self;
}

impl Raw for f64x4 {
    #[inline(always)]
    fn splat_v(x: f64) -> Self {
        f64x4::splat(x)
    }
    #[inline(always)]
    fn blend_v(m: Self, t: Self, f: Self) -> Self {
        m.blend(t, f)
    }
    #[inline(always)]
    fn abs_v(self) -> Self {
        f64x4::abs(self)
    }
    #[inline(always)]
    fn sqrt_v(self) -> Self {
        f64x4::sqrt(self)
    }
}

impl Vector for f64x4 {
    #[inline(always)]
    fn from_array(a: [f64; 4]) -> Self {
        f64x4::new(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        f64x4::to_array(self)
    }
    #[inline(always)]
    fn eq_v(self, rhs: Self) -> Self {
        self.cmp_eq(rhs)
    }
    #[inline(always)]
    fn lt_v(self, rhs: Self) -> Self {
        self.cmp_lt(rhs)
    }
    #[inline(always)]
    fn gt_v(self, rhs: Self) -> Self {
        self.cmp_gt(rhs)
    }
    #[inline(always)]
    fn ge_v(self, rhs: Self) -> Self {
        self.cmp_ge(rhs)
    }
    #[inline(always)]
    fn or(self, rhs: Self) -> Self {
        self | rhs
    }
    #[inline(always)]
    fn and(self, rhs: Self) -> Self {
        self & rhs
    }
    #[inline(always)]
    fn xor(self, rhs: Self) -> Self {
        self ^ rhs
    }
    #[inline(always)]
    fn all(self) -> bool {
        f64x4::all(self)
    }
}

vector_lane!(f64x4);

#[cfg(target_arch = "x86_64")]
pub(crate) use avx::Avx4;

/// Four lanes in one 256-bit AVX register.
///
/// wide chooses its instructions when it is compiled, so on the default
/// x86-64 target its `f64x4` is two SSE2 registers even inside a function
/// compiled for AVX2. This type calls the AVX intrinsics directly; every
/// method is `#[inline(always)]`, so inside the rollout's AVX2 function
/// (reached only after run-time detection) each is one instruction.
///
/// The type is private to the crate and made only on that path (and in
/// tests after the same detection): running its methods on a CPU without
/// AVX would be an illegal instruction.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx {
    use super::{Lane, Raw, Vector};
    use core::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Sub};

    /// Four `f64` lanes in an AVX register.
    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub(crate) struct Avx4(__m256d);

    macro_rules! binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx4 {
                type Output = Avx4;
                #[inline(always)]
                fn $f(self, rhs: Avx4) -> Avx4 {
                    // SAFETY: Avx4 exists only where AVX is available (type doc).
                    Avx4(unsafe { $intr(self.0, rhs.0) })
                }
            }
            impl $tr<f64> for Avx4 {
                type Output = Avx4;
                #[inline(always)]
                fn $f(self, rhs: f64) -> Avx4 {
                    // SAFETY: as above.
                    Avx4(unsafe { $intr(self.0, _mm256_set1_pd(rhs)) })
                }
            }
        };
    }
    binop!(Add, add, _mm256_add_pd);
    binop!(Sub, sub, _mm256_sub_pd);
    binop!(Mul, mul, _mm256_mul_pd);
    binop!(Div, div, _mm256_div_pd);

    macro_rules! cmp {
        ($f:ident, $pred:ident) => {
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                // SAFETY: as above.
                Avx4(unsafe { _mm256_cmp_pd::<$pred>(self.0, rhs.0) })
            }
        };
    }

    impl Raw for Avx4 {
        #[inline(always)]
        fn splat_v(x: f64) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn blend_v(m: Self, t: Self, f: Self) -> Self {
            // SAFETY: as above. blendv takes the second operand where the mask's sign bit is set.
            Avx4(unsafe { _mm256_blendv_pd(f.0, t.0, m.0) })
        }
        #[inline(always)]
        fn abs_v(self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn sqrt_v(self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_sqrt_pd(self.0) })
        }
    }

    impl Vector for Avx4 {
        #[inline(always)]
        fn from_array(a: [f64; 4]) -> Self {
            // SAFETY: as above; loadu reads four f64 from the array, unaligned.
            Avx4(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            let mut a = [0.0; 4];
            // SAFETY: as above; storeu writes four f64 into the array.
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        cmp!(eq_v, _CMP_EQ_OQ);
        cmp!(lt_v, _CMP_LT_OQ);
        cmp!(gt_v, _CMP_GT_OQ);
        cmp!(ge_v, _CMP_GE_OQ);
        #[inline(always)]
        fn or(self, rhs: Self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_or_pd(self.0, rhs.0) })
        }
        #[inline(always)]
        fn and(self, rhs: Self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_and_pd(self.0, rhs.0) })
        }
        #[inline(always)]
        fn xor(self, rhs: Self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_xor_pd(self.0, rhs.0) })
        }
        #[inline(always)]
        fn all(self) -> bool {
            // SAFETY: as above.
            unsafe { _mm256_movemask_pd(self.0) == 0b1111 }
        }
    }

    vector_lane!(Avx4);

    /// Whether this CPU can run [`Avx4`] (and the AVX2 rollout path).
    pub(crate) fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    // Lane's bound list is satisfied by the impls above.
    const _: fn() = || {
        fn is_lane<L: Lane>() {}
        is_lane::<Avx4>();
    };
}

/// One model step on four (state, action) lanes with each four-lane type this
/// CPU runs (`"f64x4"`, and `"avx"` where AVX2 is available), for the tests
/// that hold them to the scalar step: `s[d][k]` is entry d of lane k. Each
/// lane type also runs [`crate::LaneModel::step_lanes_costed`]; the last
/// entry of its result is that step's cost per lane, and its next state
/// must equal `step_lanes`' (it panics otherwise).
#[doc(hidden)]
pub fn step_four_each<M: crate::LaneModel>(
    m: &M,
    s: &[[f64; 4]],
    a: &[[f64; 4]],
) -> Vec<(&'static str, Vec<[f64; 4]>)> {
    fn with<V: Vector, M: crate::LaneModel>(
        m: &M,
        s: &[[f64; 4]],
        a: &[[f64; 4]],
    ) -> Vec<[f64; 4]> {
        let sl: Vec<V> = s.iter().map(|x| V::from_array(*x)).collect();
        let al: Vec<V> = a.iter().map(|x| V::from_array(*x)).collect();
        let mut next = vec![V::splat(0.0); s.len()];
        m.step_lanes(&sl, &al, &mut next);
        let mut again = vec![V::splat(0.0); s.len()];
        let cost = m.step_lanes_costed(&sl, &al, &mut again);
        let bits = |v: &[V]| -> Vec<[u64; 4]> {
            v.iter().map(|x| x.to_array().map(f64::to_bits)).collect()
        };
        assert_eq!(
            bits(&next),
            bits(&again),
            "{}: step_lanes_costed moved the state",
            m.name()
        );
        let mut third = vec![V::splat(0.0); s.len()];
        let (sin, cos) = m.step_lanes_angle(&sl, &al, &mut third);
        assert_eq!(
            bits(&next),
            bits(&third),
            "{}: step_lanes_angle moved the state",
            m.name()
        );
        if let Some(d) = M::ANGLE {
            // What a cost program's sin and cos of that entry would be.
            let (want_sin, want_cos) = (sl[d].sin(), sl[d].cos());
            assert_eq!(
                bits(&[sin, cos]),
                bits(&[want_sin, want_cos]),
                "{}: angle",
                m.name()
            );
        }
        let mut out: Vec<[f64; 4]> = next.into_iter().map(V::to_array).collect();
        out.push(cost.to_array());
        out
    }
    #[allow(unused_mut)]
    let mut out = vec![("f64x4", with::<f64x4, M>(m, s, a))];
    #[cfg(target_arch = "x86_64")]
    if avx::available() {
        out.push(("avx", with::<Avx4, M>(m, s, a)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Values at every boundary an operation has: zeros, the wrap's ±π and
    /// 2π, the clamp's bounds, the trig's fast-range end, NaN, infinities.
    fn edges() -> Vec<f64> {
        let up = |x: f64| f64::from_bits(x.to_bits() + 1);
        let mut v = vec![
            0.0,
            -0.0,
            PI,
            -PI,
            up(PI),
            up(-PI),
            3.0 * PI,
            -3.0 * PI,
            2.0 * PI,
            1.0,
            -1.0,
            up(1.0),
            0.5,
            1e5,
            -1e5,
            1e-310,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            7.25,
        ];
        v.extend([PI - 1e-16, -PI + 1e-16, 0.999_999_999_999_999_9, -2.5]);
        v
    }

    /// An operation's name, its four-lane result, its scalar definition.
    type Op<'a, V> = (&'a str, V, fn(f64) -> f64);

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Each operation of a four-lane type, lane by lane, against `f64`.
    fn check<V: Vector>(what: &str) {
        let e = edges();
        for chunk in e.chunks(4).chain(e.rchunks(4)) {
            let mut a = [0.5; 4];
            a[..chunk.len()].copy_from_slice(chunk);
            let v = V::from_array(a);
            let ops: [Op<'_, V>; 9] = [
                ("neg", v.neg(), |x| -x),
                ("abs", v.abs(), f64::abs),
                ("sqrt", v.sqrt(), f64::sqrt),
                ("clamp", v.clamp(-1.0, 1.0), |x| x.clamp(-1.0, 1.0)),
                ("nan_to_zero", v.nan_to_zero(), |x| x.nan_to_zero()),
                ("sin", v.sin(), crate::trig::sin),
                ("cos", v.cos(), crate::trig::cos),
                (
                    "wrap_angle",
                    v.wrap_angle(),
                    crate::builtin_models::wrap_angle,
                ),
                ("x*2+1/x", v * 2.0 + V::splat(1.0) / v, |x| {
                    x * 2.0 + 1.0 / x
                }),
            ];
            for (name, got, f) in ops {
                for (k, (&x, g)) in a.iter().zip(got.to_array()).enumerate() {
                    assert!(
                        same(g, f(x)),
                        "{what} {name}({x:e}) lane {k}: {g:e}, scalar {:e}",
                        f(x)
                    );
                }
            }
            let lt = V::select(v.lt(1.0), V::splat(1.0), V::splat(0.0)).to_array();
            for (k, &x) in a.iter().enumerate() {
                assert_eq!(lt[k] == 1.0, x < 1.0, "{what} {x:e} < 1 lane {k}");
            }
        }
    }

    #[test]
    fn portable_lanes_equal_scalar_at_every_edge() {
        check::<f64x4>("f64x4");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_lanes_equal_scalar_at_every_edge() {
        if !avx::available() {
            eprintln!("no AVX2 on this CPU: the AVX lanes are not used, nothing to test");
            return;
        }
        check::<Avx4>("avx");
    }
}
