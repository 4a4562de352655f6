//! The task of an experiment as one worker thread sees it: its validated
//! spec, MPPI's cost, and the reward and end of an episode.

use hetbo_mppi::Cost;
use hetbo_script::spec::ExperimentSpec;
use hetbo_script::ScriptError;

/// One thread's view of a loaded experiment: its validated spec and the
/// task's functions. Lua states are not `Send`, so every worker loads its own.
pub trait TaskHost {
    /// The experiment.
    fn spec(&self) -> &ExperimentSpec;
    /// MPPI's cost (batched).
    fn cost(&self) -> &dyn Cost;
    /// Reward of one plant step, from the observation after it.
    fn reward(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64, ScriptError>;
    /// Whether the episode ends at this observation.
    fn done(&self, obs: &[f64]) -> Result<bool, ScriptError>;
    /// Sets what the point `x` of the search space sets on the task (its
    /// tuned parameters, `p`) before an episode there. A host whose task
    /// has no parameters has nothing to set.
    fn set_point(&self, x: &[f64]) -> Result<(), ScriptError> {
        let _ = x;
        Ok(())
    }
}

/// Loads the experiment on the calling thread.
pub type HostLoader = dyn Fn() -> Result<Box<dyn TaskHost>, ScriptError> + Sync;
