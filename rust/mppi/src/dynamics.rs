//! The rollout model seen by MPPI: a batch of control sequences in, predicted
//! observations out.

use crate::error::BoxError;

/// A model MPPI can roll out on: built-in Rust models, a remote simulator's
/// physics over Zenoh, or anything else that predicts the future.
///
/// One required method, [`Dynamics::rollout`], takes the whole batch at once so
/// that a remote simulator answers one request per control step.
pub trait Dynamics: Send + Sync {
    /// Length of the full state a rollout starts from.
    fn state_dim(&self) -> usize;
    /// Length of one predicted observation (what the cost sees).
    /// Defaults to the state length.
    fn obs_dim(&self) -> usize {
        self.state_dim()
    }
    /// Number of action dimensions.
    fn action_dim(&self) -> usize;
    /// Duration of one control step in seconds.
    fn dt(&self) -> f64;
    /// Roll out `m` control sequences of `horizon` steps from `state`.
    ///
    /// `controls` is `m × horizon × action_dim`, row-major; `out` has room for
    /// `m × horizon × obs_dim` and receives the observation after each control.
    fn rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<(), BoxError>;

    /// This model as a [`BlockRollout`], if it is one: then MPPI rolls out
    /// each block of rollouts right after sampling its noise, on the thread
    /// that sampled it, while the block is in cache. A remote simulator,
    /// which must see the whole batch in one request, keeps the default.
    fn block_rollout(&self) -> Option<&dyn BlockRollout> {
        None
    }
}

/// A model that rolls out any block of rows on the calling thread, with no
/// I/O: cheap to call once per block of rollouts from any thread.
pub trait BlockRollout: Sync {
    /// Rolls out `controls` (`rows × horizon × action_dim`) from `state`
    /// into `out` (`rows × horizon × obs_dim`); lengths are the caller's to
    /// get right, as in [`crate::Model::rollout_rows`].
    fn rollout_block(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]);

    /// [`BlockRollout::rollout_block`], and `sums[j]` = Σₜ c(s_jt) of row
    /// j under the running cost `cost`, in the same pass (see
    /// [`crate::Model::rollout_rows_costed`]). Returns false, having done
    /// nothing, where the model has no such pass for this cost (the
    /// default): the caller then costs the states itself.
    fn rollout_block_costed(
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
