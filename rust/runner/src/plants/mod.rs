//! The plants a worker drives, one file per kind, each with what finds or
//! opens it: [`local`] (a built-in model stepped in this process, no
//! network), [`lockstep`] (a simulator over Zenoh, one request per step,
//! found by liveliness) and [`robot`] (a streaming robot). Every kind runs
//! through [`Plant`] and the one episode loop, [`crate::episode::run`]:
//! a new kind is one file implementing [`Plant`] (reset and step; the
//! hooks have defaults) and its arm in [`crate::worker::Plants`].

pub mod local;
pub mod lockstep;
pub mod robot;

use crate::engine::EpisodeError;
use crate::error::{PlantError, RunnerError};
use hetbo_control::RolloutModel;
use hetbo_script::spec::ExperimentSpec;

/// What a plant reports after a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// What the task's reward and `done` see.
    pub obs: Vec<f64>,
    /// The full state, MPPI's next start.
    pub state: Vec<f64>,
    /// The plant's own reward, when it computes one.
    pub reward: Option<f64>,
    /// The plant ended the episode.
    pub terminated: bool,
}

/// One plant instance, stepped in lockstep with its controller by
/// [`crate::episode::run`].
pub trait Plant {
    /// Starts an episode from `seed` and returns its initial state.
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>, PlantError>;
    /// Applies `action` for one control step.
    fn step(&mut self, action: &[f64]) -> Result<Observed, PlantError>;
    /// The plant's own physics as MPPI's rollout model (`model = "plant"`),
    /// batched M × T per control step; `None` when it serves none.
    fn rollouts(&self) -> Option<Result<Box<dyn RolloutModel>, RunnerError>> {
        None
    }
    /// The episode ran its steps (or the task ended it): a plant that must
    /// be told (a robot is stopped) is told here.
    fn finish(&mut self) -> Result<(), PlantError> {
        Ok(())
    }
    /// The controller or the task failed at step `step` with `error`; the
    /// episode ends with the error returned (a robot is stopped first).
    fn abort(&mut self, step: usize, error: EpisodeError) -> EpisodeError {
        let _ = step;
        error
    }
    /// Whether the plant keeps its own time: it is stepped to the episode's
    /// last step even after the task's `done` (a robot), and the return
    /// still stops at `done`. Lockstep plants stop at `done`.
    fn runs_past_done(&self) -> bool {
        false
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
    use hetbo_mppi::{Builtin, Model};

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
