//! Built-in step models and the adapter that rolls them out in parallel.

use crate::dynamics::{BlockRollout, Dynamics};
use crate::error::{BoxError, MppiError, Result};
use rayon::prelude::*;

/// A deterministic discrete-time model s' = f(s, a) with one step of `dt`.
///
/// This is the single definition of each built-in model: the in-process
/// controller, `hetbo sim` and the FMU export all call it.
pub trait Model: Send + Sync {
    /// Short lower-case name (`pendulum`, `cartpole`, …).
    fn name(&self) -> &'static str;
    /// State length.
    fn state_dim(&self) -> usize;
    /// Action length.
    fn action_dim(&self) -> usize;
    /// Step length in seconds.
    fn dt(&self) -> f64;
    /// Names of the state entries, in order.
    fn state_names(&self) -> &'static [&'static str];
    /// Names of the action entries, in order.
    fn action_names(&self) -> &'static [&'static str];
    /// Lower and upper action bounds.
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// The nominal initial state (before any randomisation).
    fn initial_state(&self) -> Vec<f64>;
    /// Half-width of the uniform initial-state randomisation per entry, as
    /// the Gymnasium environment does it.
    fn init_spread(&self) -> Vec<f64>;
    /// One step: writes f(state, action) into `next`. The action is clamped
    /// to the bounds inside.
    fn step(&self, state: &[f64], action: &[f64], next: &mut [f64]);

    /// Rolls out `controls` (`rows × horizon × action_dim`) from `state`,
    /// writing the state after each control to `out` (`rows × horizon ×
    /// state_dim`). Lengths are checked by the caller.
    ///
    /// A rollout is a chain of dependent steps, so one at a time the CPU
    /// waits on each step's latency. This steps a group of rollouts together
    /// at each time so that independent chains overlap, reading the previous
    /// row in place. Generic over `Self`, so [`Model::step`] inlines into the
    /// loop; [`Builtin`](crate::Builtin) dispatches once per call, not per step.
    #[inline]
    fn rollout_rows(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64])
    where
        Self: Sized,
    {
        const GROUP: usize = 8;
        let (nx, nu) = (self.state_dim(), self.action_dim());
        let (row_o, row_u) = (horizon * nx, horizon * nu);
        for (o, u) in out
            .chunks_mut(GROUP * row_o)
            .zip(controls.chunks(GROUP * row_u))
        {
            let g = o.len() / row_o;
            for j in 0..g {
                self.step(
                    state,
                    &u[j * row_u..j * row_u + nu],
                    &mut o[j * row_o..j * row_o + nx],
                );
            }
            for i in 1..horizon {
                for j in 0..g {
                    let k = j * row_o + i * nx;
                    let (done, next) = o.split_at_mut(k);
                    let a = j * row_u + i * nu;
                    self.step(&done[k - nx..], &u[a..a + nu], &mut next[..nx]);
                }
            }
        }
    }

    /// [`Model::rollout_rows`], and `sums[j]` = Σₜ c(s_jt, a_jt, t) over
    /// row j's states under the running cost `cost` (one entry per row),
    /// with the bits of [`crate::Cost::running`] summed by `iter().sum()`.
    /// Returns false, having done nothing, where this model has no fused
    /// pass for this cost (the default); the built-in models have one for
    /// their own task's cost, which shares their trigonometry, and for any
    /// program of their state and action lengths.
    fn rollout_rows_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        let _ = (state, controls, horizon, out, cost, sums);
        false
    }
}

/// Rolls out a [`Model`] for MPPI, one rollout per rayon task.
///
/// Each rollout is independent, so the result does not depend on the thread
/// count.
pub struct ModelDynamics<M>(pub M);

impl<M: Model> Dynamics for ModelDynamics<M> {
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    fn rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        let (nx, nu) = (self.0.state_dim(), self.0.action_dim());
        check_rollout_dims(state, controls, out, m, horizon, nx, nu, nx)?;
        if m == 0 || horizon == 0 || nx == 0 {
            // Nothing to roll out; and the chunks below must not be empty.
            return Ok(());
        }
        // Small batches are faster on one thread than through rayon's queue.
        let chunk = if m * horizon < 2048 { m } else { 8.max(m / 64) };
        out.par_chunks_mut(chunk * horizon * nx)
            .zip(controls.par_chunks(chunk * horizon * nu))
            .for_each(|(o, u)| self.0.rollout_rows(state, u, horizon, o));
        Ok(())
    }
    fn block_rollout(&self) -> Option<&dyn BlockRollout> {
        Some(self)
    }
}

impl<M: Model> BlockRollout for ModelDynamics<M> {
    fn rollout_block(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]) {
        if horizon > 0 && self.0.state_dim() > 0 {
            self.0.rollout_rows(state, controls, horizon, out);
        }
    }
    fn rollout_block_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        horizon > 0
            && self.0.state_dim() > 0
            && self
                .0
                .rollout_rows_costed(state, controls, horizon, out, cost, sums)
    }
}

/// Shared length checks for rollout implementations.
#[allow(clippy::too_many_arguments)]
pub fn check_rollout_dims(
    state: &[f64],
    controls: &[f64],
    out: &[f64],
    m: usize,
    horizon: usize,
    nx: usize,
    nu: usize,
    no: usize,
) -> Result<()> {
    // Saturating: a product too large for memory is a mismatch, not an overflow.
    let len = |per: usize| m.saturating_mul(horizon).saturating_mul(per);
    let want = [
        ("rollout start state", nx, state.len()),
        ("rollout controls", len(nu), controls.len()),
        ("rollout output", len(no), out.len()),
    ];
    for (what, expected, got) in want {
        if expected != got {
            return Err(MppiError::Dim {
                what,
                expected,
                got,
            });
        }
    }
    Ok(())
}
