//! Rust-native task costs of the paper's Table I for the built-in models
//! (cost = −reward, constant offsets dropped since they do not change the
//! MPPI weights). They back `hetbo episode` and serve as the reference the
//! Lua costs are benchmarked against.

use crate::cost::{Cost, CostBatch};
use crate::error::BoxError;
use crate::trig;

/// Running cost of one state for a named task.
pub type StateCost = fn(&[f64], &[f64]) -> f64;

/// Pendulum (Table I): r = −(50 (cos θ − 1)² + θ̇²) + 4000; θ = 0 upright.
pub fn pendulum(s: &[f64], _a: &[f64]) -> f64 {
    let c = trig::cos(s[0]) - 1.0;
    50.0 * c * c + s[1] * s[1]
}

/// Cartpole (Table I): r = −(x² + 500 sin²θ + ẋ² + θ̇²) on `[x, ẋ, θ, θ̇]`.
pub fn cartpole(s: &[f64], _a: &[f64]) -> f64 {
    let st = trig::sin(s[2]);
    s[0] * s[0] + 500.0 * st * st + s[1] * s[1] + s[3] * s[3]
}

/// Acrobot: the tip height −cos θ₁ − cos(θ₁ + θ₂) (θ₁ = 0 hanging down) as
/// reward, so the cost is cos θ₁ + cos(θ₁ + θ₂), lowest with both links up.
pub fn acrobot(s: &[f64], _a: &[f64]) -> f64 {
    trig::cos(s[0]) + trig::cos(s[0] + s[1])
}

/// Unicycle circle following (§V-E): √(d² + (v_r − v)²), d the distance to
/// a circle of radius 1 m about the origin, v_r = 0.2 m/s.
pub fn unicycle_circle(s: &[f64], _a: &[f64]) -> f64 {
    let d = (s[0] * s[0] + s[1] * s[1]).sqrt() - 1.0;
    let dv = 0.2 - s[3];
    (d * d + dv * dv).sqrt()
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

/// The Rust-native cost of a built-in model as a [`Cost`], with the
/// per-state function inlined into the batch loop (a fn pointer, as
/// [`for_model`] gives, is called per state instead).
pub fn builtin(name: &str) -> Option<Box<dyn Cost + Send + Sync>> {
    Some(match name {
        "pendulum" => Box::new(StateFnCost(pendulum)),
        "cartpole" => Box::new(StateFnCost(cartpole)),
        "acrobot" => Box::new(StateFnCost(acrobot)),
        "unicycle" => Box::new(StateFnCost(unicycle_circle)),
        _ => return None,
    })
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
}
