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
}

/// Loads the experiment on the calling thread.
pub type HostLoader = dyn Fn() -> Result<Box<dyn TaskHost>, ScriptError> + Sync;
