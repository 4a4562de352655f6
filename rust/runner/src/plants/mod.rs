//! The plants a worker drives, one file per kind, each with what finds or
//! opens it: [`local`] (a built-in model stepped in this process, no
//! network), [`lockstep`] (a simulator over Zenoh, one request per step,
//! found by liveliness), [`robot`] (a streaming robot) and the registered
//! kinds, such as [`stdio`] (a simulator process spoken to over its
//! standard input and output). Every kind runs through [`Plant`] and the
//! one episode loop, [`crate::episode::run`].
//!
//! **A new kind is one file.** Put `src/plants/NAME.rs` here with a
//! `pub const KIND: PlantKind` (its name and the function that opens it),
//! a [`PlantPool`] and a [`Plant`]; the build script finds every file that
//! declares `KIND` and lists it in [`KINDS`], and an experiment names it
//! with `plant = plant("NAME", { … })`. The scripts cannot check a kind's
//! options (hetbo-script sits below the runner), so [`KindOptions`] does
//! when the kind opens, and `hetbo check` opens nothing but checks them
//! too ([`check_kind`]); its errors name the script's line. The three
//! kinds above have their own constructors (`builtin`, `zenoh`, `robot`),
//! checked as the script loads.

pub mod local;
pub mod lockstep;
pub mod robot;

// The registered kinds: `pub mod NAME;` for each file declaring `KIND`,
// and `KINDS`, written by build.rs.
include!(concat!(env!("OUT_DIR"), "/plant_kinds.rs"));

use crate::engine::EpisodeError;
use crate::error::{PlantError, RunnerError};
use hetbo_control::RolloutModel;
use hetbo_script::spec::{ExperimentSpec, OptionValue};
use std::collections::BTreeMap;

/// A kind of plant an experiment names with `plant("NAME", { … })`: what
/// a file under `src/plants/` declares as `pub const KIND`.
pub struct PlantKind {
    /// The name in `plant("NAME", …)`.
    pub name: &'static str,
    /// The option keys it takes (for "did you mean" and `hetbo check`).
    pub options: &'static [&'static str],
    /// Checks the options and prepares the run's plants, `workers` of them
    /// when the run asks for a number (`--workers`), else as many as the
    /// kind finds or makes. It starts nothing (plants start in
    /// [`PlantPool::plant`]), so [`check_kind`] can call it.
    pub open: OpenKind,
}

/// What opens a registered kind's plants: its options, and the number of
/// workers the run asks for.
pub type OpenKind = fn(&KindOptions<'_>, Option<usize>) -> Result<Box<dyn PlantPool>, RunnerError>;

/// The plants of one run of a registered kind: one per worker.
pub trait PlantPool: Send + Sync {
    /// Starts or connects worker `index`'s plant (`index < workers()`);
    /// `sim_seed` is the run's simulator seed, for a plant that mixes it
    /// with each reset's.
    fn plant(
        &self,
        index: usize,
        sim_seed: u64,
    ) -> Result<(Box<dyn Plant>, PlantShape), RunnerError>;
    /// How many workers it serves.
    fn workers(&self) -> usize {
        1
    }
    /// The journal's name for the run's plant.
    fn label(&self) -> String {
        String::new()
    }
}

/// The registered kind named `name`, or an error listing the kinds, with
/// the nearest name, at the script's line `origin`.
pub fn find_kind(name: &str, origin: &str) -> Result<&'static PlantKind, RunnerError> {
    if let Some(k) = KINDS.iter().find(|k| k.name == name) {
        return Ok(k);
    }
    let names: Vec<&str> = KINDS.iter().map(|k| k.name).collect();
    let hint = hetbo_script::nearest_name(&names, name)
        .map(|n| format!("; did you mean `{n}`?"))
        .unwrap_or_default();
    Err(RunnerError::Config(format!(
        "{origin}: plant(\"{name}\", …): no plant kind `{name}`{hint} The registered kinds are {}; the others have their own constructors: builtin(…), zenoh{{…}}, robot{{…}}",
        KINDS
            .iter()
            .map(|k| format!("`{}` ({})", k.name, k.options.join(", ")))
            .collect::<Vec<_>>()
            .join(", ")
    )))
}

/// Checks `plant("NAME", { … })`'s name and options without starting any
/// plant, for `hetbo check`.
pub fn check_kind(
    name: &str,
    options: &BTreeMap<String, OptionValue>,
    origin: &str,
) -> Result<(), RunnerError> {
    let kind = find_kind(name, origin)?;
    (kind.open)(&KindOptions::new(kind.name, options, origin), None).map(|_| ())
}

/// A registered kind's options, read once and checked: each getter names
/// the option and the script's line in its error, and [`KindOptions::finish`]
/// refuses a key the kind does not take.
pub struct KindOptions<'a> {
    kind: &'static str,
    options: &'a BTreeMap<String, OptionValue>,
    origin: &'a str,
}

impl<'a> KindOptions<'a> {
    /// The options of `plant(kind, options)` written at `origin`.
    pub fn new(
        kind: &'static str,
        options: &'a BTreeMap<String, OptionValue>,
        origin: &'a str,
    ) -> Self {
        Self {
            kind,
            options,
            origin,
        }
    }

    /// An error about option `key`, at the script's line.
    pub fn error(&self, key: &str, message: impl std::fmt::Display) -> RunnerError {
        RunnerError::Config(format!(
            "{}: plant(\"{}\", {{ {key} = … }}): {message}",
            self.origin, self.kind
        ))
    }

    /// A required string option.
    pub fn string(&self, key: &str) -> Result<String, RunnerError> {
        match self.options.get(key) {
            Some(OptionValue::Str(s)) => Ok(s.clone()),
            Some(other) => Err(self.error(key, format!("expected a string, got {other:?}"))),
            None => Err(self.error(key, "missing (a string)")),
        }
    }

    /// An optional number, > 0 and finite.
    pub fn positive(&self, key: &str) -> Result<Option<f64>, RunnerError> {
        match self.options.get(key) {
            Some(OptionValue::Number(x)) if x.is_finite() && *x > 0.0 => Ok(Some(*x)),
            Some(other) => Err(self.error(key, format!("expected a number > 0, got {other:?}"))),
            None => Ok(None),
        }
    }

    /// Refuses any key but `known`, naming the nearest one.
    pub fn finish(&self, known: &[&str]) -> Result<(), RunnerError> {
        for k in self.options.keys() {
            if !known.contains(&k.as_str()) {
                let hint = hetbo_script::nearest_name(known, k)
                    .map(|n| format!("; did you mean `{n}`?"))
                    .unwrap_or_default();
                return Err(self.error(
                    k,
                    format!("unknown option{hint} (it takes {})", known.join(", ")),
                ));
            }
        }
        Ok(())
    }
}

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
