//! Rust-native task costs of the paper's Table I for the built-in models
//! (cost = −reward, constant offsets dropped since they do not change the
//! MPPI weights). They back `hetbo episode` and serve as the reference the
//! Lua costs are benchmarked against.

use crate::cost::{Cost, CostBatch};
use crate::error::BoxError;
use crate::lane::Lane;

/// Running cost of one state for a named task.
pub type StateCost = fn(&[f64], &[f64]) -> f64;

/// Pendulum (Table I): r = −(50 (cos θ − 1)² + θ̇²) + 4000; θ = 0 upright.
#[inline(always)]
fn pendulum_l<L: Lane>(s: &[L]) -> L {
    pendulum_cos(s[0].cos(), s[1])
}

/// [`pendulum_l`] from cos θ and θ̇, for a step that has cos θ already.
#[inline(always)]
pub(crate) fn pendulum_cos<L: Lane>(cos: L, thdot: L) -> L {
    let c = cos - 1.0;
    c * 50.0 * c + thdot * thdot
}

/// Cartpole (Table I): r = −(x² + 500 sin²θ + ẋ² + θ̇²) on `[x, ẋ, θ, θ̇]`.
#[inline(always)]
fn cartpole_l<L: Lane>(s: &[L]) -> L {
    cartpole_sin(s, s[2].sin())
}

/// [`cartpole_l`] from the state and its sin θ, for a step that has it.
#[inline(always)]
pub(crate) fn cartpole_sin<L: Lane>(s: &[L], st: L) -> L {
    s[0] * s[0] + st * 500.0 * st + s[1] * s[1] + s[3] * s[3]
}

/// Acrobot: cos θ₁ + cos(θ₁ + θ₂), minus the tip height.
#[inline(always)]
fn acrobot_l<L: Lane>(s: &[L]) -> L {
    s[0].cos() + (s[0] + s[1]).cos()
}

/// Unicycle circle following: √(d² + (v_r − v)²).
#[inline(always)]
fn unicycle_l<L: Lane>(s: &[L]) -> L {
    let d = (s[0] * s[0] + s[1] * s[1]).sqrt() - 1.0;
    let dv = L::splat(0.2) - s[3];
    (d * d + dv * dv).sqrt()
}

/// Pendulum (Table I): r = −(50 (cos θ − 1)² + θ̇²) + 4000; θ = 0 upright.
pub fn pendulum(s: &[f64], _a: &[f64]) -> f64 {
    pendulum_l(s)
}

/// Cartpole (Table I): r = −(x² + 500 sin²θ + ẋ² + θ̇²) on `[x, ẋ, θ, θ̇]`.
pub fn cartpole(s: &[f64], _a: &[f64]) -> f64 {
    cartpole_l(s)
}

/// Acrobot: the tip height −cos θ₁ − cos(θ₁ + θ₂) (θ₁ = 0 hanging down) as
/// reward, so the cost is cos θ₁ + cos(θ₁ + θ₂), lowest with both links up.
pub fn acrobot(s: &[f64], _a: &[f64]) -> f64 {
    acrobot_l(s)
}

/// Unicycle circle following (§V-E): √(d² + (v_r − v)²), d the distance to
/// a circle of radius 1 m about the origin, v_r = 0.2 m/s.
pub fn unicycle_circle(s: &[f64], _a: &[f64]) -> f64 {
    unicycle_l(s)
}

/// The Rust-native cost for a built-in model name.
pub fn for_model(name: &str) -> Option<StateCost> {
    Some(match name {
        "pendulum" => pendulum,
        "cartpole" => cartpole,
        "acrobot" => acrobot,
        "unicycle" => unicycle_circle,
        _ => return None,
    })
}

/// The Rust-native cost of a built-in model as a [`Cost`]: a [`TaskCost`].
pub fn builtin(name: &str) -> Option<Box<dyn Cost + Send + Sync>> {
    TaskCost::for_model(name).map(|c| Box::new(c) as Box<dyn Cost + Send + Sync>)
}

/// The running cost of a built-in model's task, written once over [`Lane`]
/// (the functions above are its `f64` form), as a thread-safe [`Cost`] with
/// the cost inlined into the batch loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskCost {
    /// [`pendulum`].
    Pendulum,
    /// [`cartpole`].
    CartPole,
    /// [`acrobot`].
    Acrobot,
    /// [`unicycle_circle`].
    UnicycleCircle,
}

/// The running cost of one state (or one per lane) under `task`; with a
/// constant `task` the match compiles away.
#[inline(always)]
pub(crate) fn task_lanes<L: Lane>(task: TaskCost, s: &[L]) -> L {
    match task {
        TaskCost::Pendulum => pendulum_l(s),
        TaskCost::CartPole => cartpole_l(s),
        TaskCost::Acrobot => acrobot_l(s),
        TaskCost::UnicycleCircle => unicycle_l(s),
    }
}

impl TaskCost {
    /// The task cost of a built-in model name.
    pub fn for_model(name: &str) -> Option<Self> {
        Some(match name {
            "pendulum" => Self::Pendulum,
            "cartpole" => Self::CartPole,
            "acrobot" => Self::Acrobot,
            "unicycle" => Self::UnicycleCircle,
            _ => return None,
        })
    }

    /// The state length the cost reads.
    pub const fn obs_dim(self) -> usize {
        match self {
            Self::Pendulum => 2,
            Self::CartPole | Self::Acrobot => 4,
            Self::UnicycleCircle => 5,
        }
    }
}

impl Cost for TaskCost {
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        let need = self.obs_dim();
        let n = b.rollouts * b.horizon;
        if b.obs_dim < need || b.obs.len() < n * b.obs_dim || out.len() < n {
            return Err(format!(
                "the {self:?} cost reads {need} observation entries; the batch has {} × {} of length {}",
                b.rollouts, b.horizon, b.obs_dim
            )
            .into());
        }
        // One match per batch, so that the loop has the cost inlined.
        match self {
            Self::Pendulum => lane_batch::<PendulumL>(b, out),
            Self::CartPole => lane_batch::<CartPoleL>(b, out),
            Self::Acrobot => lane_batch::<AcrobotL>(b, out),
            Self::UnicycleCircle => lane_batch::<UnicycleL>(b, out),
        }
        Ok(())
    }
    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        Some(self)
    }
    fn row_cost(&self) -> Option<crate::cost::RowCost<'_>> {
        Some(crate::cost::RowCost::Task(*self))
    }
}

/// A task's running cost of one state, over any [`Lane`] type.
trait LaneCost {
    /// The state entries it reads ([`TaskCost::obs_dim`]).
    const DIM: usize;
    fn eval<L: Lane>(s: &[L]) -> L;
}

macro_rules! lane_cost {
    ($t:ident, $f:ident, $task:expr) => {
        struct $t;
        impl LaneCost for $t {
            const DIM: usize = $task.obs_dim();
            #[inline(always)]
            fn eval<L: Lane>(s: &[L]) -> L {
                $f(s)
            }
        }
    };
}
lane_cost!(PendulumL, pendulum_l, TaskCost::Pendulum);
lane_cost!(CartPoleL, cartpole_l, TaskCost::CartPole);
lane_cost!(AcrobotL, acrobot_l, TaskCost::Acrobot);
lane_cost!(UnicycleL, unicycle_l, TaskCost::UnicycleCircle);

/// Evaluates a per-state cost over the batch (in parallel over blocks of
/// rows for a large batch from outside the pool).
///
/// Four states at a time in AVX lanes where the CPU has AVX2, else one at
/// a time in `f64` (on the portable SSE2 build of the lane type the
/// four-lane sine, which evaluates both polynomials and selects, measured
/// slower than the scalar one, which branches to one). Same bits either way.
fn lane_batch<C: LaneCost>(b: &CostBatch<'_>, out: &mut [f64]) {
    use rayon::prelude::*;
    let (t, no) = (b.horizon, b.obs_dim);
    if t == 0 || b.rollouts == 0 {
        return;
    }
    let n = b.rollouts * t;
    let each = |obs: &[f64], out: &mut [f64]| states::<C>(obs, no, out);
    if n < 4096 || rayon::current_thread_index().is_some() {
        return each(&b.obs[..n * no], &mut out[..n]);
    }
    const ROWS: usize = 16;
    out[..n]
        .par_chunks_mut(ROWS * t)
        .zip(b.obs[..n * no].par_chunks(ROWS * t * no))
        .for_each(|(o, s)| each(s, o));
}

/// `out[k]` = the cost of state k of `obs` (rows of length `no`).
fn states<C: LaneCost>(obs: &[f64], no: usize, out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if crate::lane::avx::available() {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { states_avx2::<C>(obs, no, out) };
    }
    for (o, s) in out.iter_mut().zip(obs.chunks_exact(no)) {
        *o = C::eval::<f64>(s);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn states_avx2<C: LaneCost>(obs: &[f64], no: usize, out: &mut [f64]) {
    use crate::lane::{Avx4, Vector};
    const MAX: usize = 8;
    debug_assert!(C::DIM <= MAX && C::DIM <= no);
    let n = out.len().min(obs.len() / no);
    let mut s = [Avx4::splat(0.0); MAX];
    let mut k = 0;
    while k + 4 <= n {
        let base = k * no;
        for (d, sd) in s.iter_mut().enumerate().take(C::DIM) {
            *sd = Avx4::strided(obs, base + d, no);
        }
        out[k..k + 4].copy_from_slice(&C::eval(&s[..C::DIM]).to_array());
        k += 4;
    }
    for j in k..n {
        out[j] = C::eval::<f64>(&obs[j * no..(j + 1) * no]);
    }
}

/// A [`Cost`] from a per-state function c(s, a), evaluated in parallel over
/// rollouts. With a fn item or closure (`StateFnCost(costs::pendulum)`) the
/// function inlines into the loop; with a [`StateCost`] pointer it is called.
#[derive(Clone, Copy)]
pub struct StateFnCost<F = StateCost>(pub F);

impl<F> Cost for StateFnCost<F>
where
    F: Fn(&[f64], &[f64]) -> f64 + Sync,
{
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        let f = &self.0;
        crate::cost::each_state(b, out, |s, a, _t| f(s, a));
        Ok(())
    }
    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        Some(self)
    }
}
