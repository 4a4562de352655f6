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
    /// The angle wrapped into [−π, π) as [`crate::models::wrap_angle`].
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
        crate::models::wrap_angle(self)
    }
}

impl Lane for f64x4 {
    type Mask = f64x4;
    const WIDTH: usize = 4;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        f64x4::splat(x)
    }
    #[inline(always)]
    fn neg(self) -> Self {
        trig::x4::neg(self)
    }
    #[inline(always)]
    fn lt(self, rhs: f64) -> f64x4 {
        self.cmp_lt(f64x4::splat(rhs))
    }
    #[inline(always)]
    fn select(m: f64x4, t: Self, f: Self) -> Self {
        m.blend(t, f)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64x4::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64x4::sqrt(self)
    }
    #[inline(always)]
    fn clamp(self, lo: f64, hi: f64) -> Self {
        let (l, h) = (f64x4::splat(lo), f64x4::splat(hi));
        let x = self.cmp_gt(h).blend(h, self);
        self.cmp_lt(l).blend(l, x)
    }
    #[inline(always)]
    fn nan_to_zero(self) -> Self {
        // x == x is false exactly for NaN.
        self.cmp_eq(self).blend(self, f64x4::ZERO)
    }
    #[inline(always)]
    fn sin(self) -> Self {
        trig::x4::sin_cos(self).0
    }
    #[inline(always)]
    fn cos(self) -> Self {
        trig::x4::sin_cos(self).1
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        trig::x4::sin_cos(self)
    }
    #[inline(always)]
    fn wrap_angle(self) -> Self {
        // (x + π) mod 2π is x + π itself when that lies in [0, 2π), as it
        // does for all but the steps that cross ±π; the rest take the
        // scalar remainder, lane by lane.
        use std::f64::consts::PI;
        let y = self + PI;
        let inside = y.cmp_ge(f64x4::ZERO) & y.cmp_lt(f64x4::splat(2.0 * PI));
        if inside.all() {
            y - PI
        } else {
            let a = self.to_array();
            f64x4::new(a.map(crate::models::wrap_angle))
        }
    }
}
