//! The controller of an experiment: the task as one thread sees it
//! ([`TaskHost`]), MPPI at a search-space point ([`mppi_at`]), and the
//! checks that bind MPPI's rollout model to the plant it controls.

use crate::error::RunnerError;
use crate::error::{EpisodeError, EpisodeFailure};
use hetbo_mppi::{Cost, Dynamics, Model, ModelDynamics, Mppi, MppiError};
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

/// MPPI with the parameters of search-space point `x`, seeded for one
/// episode; parameters MPPI refuses end the run.
pub fn mppi_at(spec: &ExperimentSpec, x: &[f64], seed: u64) -> Result<Mppi, EpisodeError> {
    let params = spec.mppi.params_at(&spec.search_space, x, &spec.task);
    let valid = params
        .validate(spec.task.action_dim)
        .map_err(|source| EpisodeFailure::MppiAt {
            x: x.to_vec(),
            source,
        })?;
    Ok(Mppi::new(valid, seed))
}

/// MPPI's rollout model, and whether its last failure was its link dying
/// (then another worker can rerun the episode) rather than the model.
pub trait RolloutModel {
    /// The model MPPI rolls out on.
    fn dynamics(&self) -> &dyn Dynamics;
    /// Whether a rollout failed because the simulator behind it stopped
    /// answering or its link broke.
    fn link_lost(&self) -> bool {
        false
    }
}

impl<M: Model + 'static> RolloutModel for ModelDynamics<M> {
    fn dynamics(&self) -> &dyn Dynamics {
        self
    }
}

/// An MPPI step's error as an episode's: lost when the rollout model's link
/// died, else fatal.
pub fn mppi_failed(e: MppiError, model: &dyn RolloutModel) -> EpisodeError {
    if matches!(e, MppiError::Dynamics(_)) && model.link_lost() {
        EpisodeError::lost(e)
    } else {
        EpisodeError::fatal(e)
    }
}

/// The shape of a plant as the controller needs it: what it is called, and
/// the lengths (and names) of its observation, action and state.
#[derive(Debug, Clone)]
pub struct PlantShape {
    /// The instance (`pendulum/a1b2c3d4`), as the journal names it.
    pub label: String,
    /// Its kind (`builtin`, `mujoco`, `fmu`, …).
    pub kind: String,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub action_dim: usize,
    /// State length.
    pub state_dim: usize,
    /// State entry names (may be empty).
    pub state_names: Vec<String>,
    /// The simulator declares its episodes a function of the reset seed
    /// and the actions (`describe.deterministic`).
    pub deterministic: bool,
}

impl PlantShape {
    /// The shape a simulator describes.
    pub fn of(label: String, d: &hetbo_link::Description) -> Self {
        Self {
            label,
            kind: d.kind.to_string(),
            obs_dim: d.obs_dim,
            action_dim: d.action_dim,
            state_dim: d.state_dim,
            state_names: d.state_names.clone(),
            deterministic: d.deterministic,
        }
    }
}

/// The task and the plant must agree on the observation and the action.
pub fn check_task(spec: &ExperimentSpec, plant: &PlantShape) -> Result<(), RunnerError> {
    if plant.action_dim != spec.task.action_dim || plant.obs_dim != spec.task.obs_dim {
        return Err(RunnerError::Config(format!(
            "plant {} has obs_dim {} and action_dim {}, but task `{}` ({}) expects {} and {}",
            plant.label,
            plant.obs_dim,
            plant.action_dim,
            spec.task.name,
            spec.task.origin,
            spec.task.obs_dim,
            spec.task.action_dim
        )));
    }
    Ok(())
}

/// MPPI starts every rollout of a separate rollout model from the plant's
/// state, so the plant's state must be the model's state: the same length
/// and, where both name their entries, the same names. The error names
/// which side is which.
pub fn check_model_state(
    plant: &PlantShape,
    model: &str,
    model_dim: usize,
    model_names: &[String],
) -> Result<(), RunnerError> {
    let same_names =
        plant.state_names.is_empty() || model_names.is_empty() || plant.state_names == model_names;
    if plant.state_dim == model_dim && same_names {
        return Ok(());
    }
    Err(RunnerError::Config(format!(
        "the plant's state does not fit the rollout model: plant {} (kind {}) has a state of {} values {:?}, {model} takes a state of {model_dim} values {:?}. MPPI starts each rollout from the plant's state, so they must be the same state — use model = \"plant\" to roll out on the plant itself, or a plant whose state is the model's",
        plant.label, plant.kind, plant.state_dim, abbreviated(&plant.state_names), abbreviated(model_names)
    )))
}

/// The first few names of a long list, and how many there are.
fn abbreviated(names: &[String]) -> String {
    if names.len() <= 6 {
        return names.join(", ");
    }
    format!("{}, … ({} in all)", names[..4].join(", "), names.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use hetbo_mppi::Builtin;

    #[test]
    fn a_plant_state_that_is_not_the_models_names_both_sides() {
        let json = r#"{"name":"pendulum","instance":"ab12cd34","kind":"fmu","state_dim":3,"obs_dim":2,"action_dim":1,"dt":0.05,"action_lo":[-2.0],"action_hi":[2.0],"state_names":["t","fmu_state_owner","fmu_state_handle"],"obs_names":["theta","theta_dot"],"action_names":["torque"],"rollout":true,"reward":false}"#;
        let d: hetbo_link::Description = serde_json::from_str(json).expect("description");
        let mut plant = PlantShape::of("pendulum/ab12cd34".into(), &d);
        let m = Builtin::from_name("pendulum").expect("pendulum");
        let names: Vec<String> = m.state_names().iter().map(|n| n.to_string()).collect();
        let e = check_model_state(&plant, "model = \"pendulum\" (built-in)", 2, &names)
            .expect_err("a 3-value FMU state is not the pendulum's")
            .to_string();
        for needle in [
            "plant pendulum/ab12cd34 (kind fmu) has a state of 3 values",
            "model = \"pendulum\" (built-in) takes a state of 2 values",
            "model = \"plant\"",
        ] {
            assert!(e.contains(needle), "`{needle}` not in: {e}");
        }
        // Same length, other names: still not the model's state.
        plant.state_dim = 2;
        plant.state_names = vec!["t".into(), "handle".into()];
        assert!(check_model_state(&plant, "model", 2, &names).is_err());
        plant.state_names = names.clone();
        assert!(check_model_state(&plant, "model", 2, &names).is_ok());
    }
}
