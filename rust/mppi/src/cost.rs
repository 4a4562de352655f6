//! The task cost seen by MPPI, evaluated over a whole batch of predicted states.

use crate::error::BoxError;

/// A batch of predicted observations and the controls that led to them.
///
/// Element `(j, i)` (rollout `j`, step `i`) of `obs` starts at
/// `(j * horizon + i) * obs_dim`; `actions` uses the same layout with
/// `action_dim`.
#[derive(Debug, Clone, Copy)]
pub struct CostBatch<'a> {
    /// `rollouts × horizon × obs_dim` observations.
    pub obs: &'a [f64],
    /// `rollouts × horizon × action_dim` controls (already clamped).
    pub actions: &'a [f64],
    /// Number of rollouts M.
    pub rollouts: usize,
    /// Horizon T.
    pub horizon: usize,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub action_dim: usize,
}

/// Running and terminal cost of a task: C = φ(s_T) + Σ c(s_t) (paper eq. 1).
///
/// Costs take batches so that a script-backed cost crosses into its
/// interpreter once per control step, not M × T times. A cost is used from
/// one thread at a time, so it need not be `Sync`.
pub trait Cost {
    /// Running cost c(s_t, a_t, t) of every element of the batch, written to
    /// `out` (`rollouts × horizon`, row-major).
    fn running(&self, batch: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError>;

    /// Terminal cost φ(s_T) of each rollout's last observation.
    ///
    /// `last_obs` is `rollouts × obs_dim`. Defaults to zero.
    fn terminal(&self, last_obs: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<(), BoxError> {
        let _ = (last_obs, obs_dim);
        out.iter_mut().for_each(|c| *c = 0.0);
        Ok(())
    }

    /// This cost, if it can be called from several threads at once. MPPI
    /// then evaluates each block of rollouts on the thread that rolled it
    /// out (a fused pass); a cost that keeps the default (a Lua state, say)
    /// gets the whole batch in one call on the controller's thread.
    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        None
    }

    /// The running cost as one a built-in model can add up while it rolls
    /// out ([`crate::BlockRollout::rollout_block_costed`]), if it is one: a
    /// built-in task's cost or a program. The sums have the bits of
    /// [`Cost::running`] followed by `iter().sum()` over each rollout.
    fn row_cost(&self) -> Option<RowCost<'_>> {
        None
    }

    /// Sets the task parameters (`p`) the cost reads, one value per
    /// parameter in the task's order, for the steps that follow. A cost
    /// without parameters (a built-in one) takes none.
    fn set_params(&self, values: &[f64]) -> Result<(), BoxError> {
        if values.is_empty() {
            Ok(())
        } else {
            Err(format!(
                "this cost has no task parameters, and {} values were given",
                values.len()
            )
            .into())
        }
    }
}

/// A running cost that a built-in model adds up in its own lanes as it
/// rolls out, so that the states need not be stored and read back to be
/// costed.
#[derive(Debug, Clone, Copy)]
pub enum RowCost<'a> {
    /// A built-in task's cost c(s_t); the model whose task it is shares
    /// its trigonometry with it.
    Task(crate::builtin_costs::TaskCost),
    /// A program c(s_t, a_t, t) (a traced script cost), evaluated on each
    /// state as it is made.
    Program(&'a crate::expr::Program),
}

/// A cost from a plain Rust closure `c(obs, action, t)` with zero terminal cost.
pub struct FnCost<F>(pub F);

impl<F> Cost for FnCost<F>
where
    F: Fn(&[f64], &[f64], usize) -> f64 + Sync,
{
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        each_state(b, out, &self.0);
        Ok(())
    }
    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        Some(self)
    }
}

/// Writes `f(obs, action, t)` for every element of the batch into `out`, in
/// parallel over blocks of rollouts (one block for small batches, where
/// rayon's queue costs more than it saves, and for calls from a pool thread,
/// which is already one of MPPI's parallel blocks). Each element is
/// computed on its own, so the result does not depend on the thread count.
pub(crate) fn each_state<F>(b: &CostBatch<'_>, out: &mut [f64], f: F)
where
    F: Fn(&[f64], &[f64], usize) -> f64 + Sync,
{
    use rayon::prelude::*;
    let (no, nu, t) = (b.obs_dim, b.action_dim, b.horizon);
    let rows = if b.rollouts * t < 4096 || rayon::current_thread_index().is_some() {
        b.rollouts.max(1)
    } else {
        16
    };
    out.par_chunks_mut(rows * t)
        .enumerate()
        .for_each(|(c, block)| {
            let k0 = c * rows * t;
            for (i, o) in block.iter_mut().enumerate() {
                let k = k0 + i;
                *o = f(
                    &b.obs[k * no..(k + 1) * no],
                    &b.actions[k * nu..(k + 1) * nu],
                    k % t,
                );
            }
        });
}
