//! `plant = builtin(…)`: the built-in model stepped in this process, with
//! no session and nothing encoded (this file needs no network crate). It
//! steps the same [`Simulator`] that `hetbo sim` serves, so a run gives the
//! same episodes for the same seeds as one on a `hetbo sim` plant.

use super::{Observed, Plant, PlantShape};
use crate::error::{PlantError, RunnerError};
use hetbo_control::RolloutModel;
use hetbo_mppi::{Builtin, Model, ModelDynamics, Simulator};

/// A built-in model as one worker's plant.
#[derive(Debug)]
pub struct LocalPlant {
    sim: Simulator<Builtin>,
    label: String,
}

impl LocalPlant {
    /// Worker `index`'s plant: built-in `model` with process noise `noise`
    /// (standard deviation on every state entry; 0 for none), randomised
    /// initial states when `randomise`, and the run's simulator `seed`,
    /// mixed with each reset's.
    pub fn new(
        model: &str,
        noise: f64,
        randomise: bool,
        seed: u64,
        index: usize,
    ) -> Result<(Self, PlantShape), RunnerError> {
        let m = Builtin::from_name(model)?;
        let noise = if noise > 0.0 { vec![noise] } else { Vec::new() };
        // The instance name the journal has always recorded for this plant.
        let label = format!("{}/embedded{index}", m.name());
        let shape = PlantShape {
            label: label.clone(),
            // The kind a `hetbo sim` plant of this model describes itself as.
            kind: "builtin".into(),
            obs_dim: m.state_dim(),
            action_dim: m.action_dim(),
            state_dim: m.state_dim(),
            state_names: m.state_names().iter().map(|n| n.to_string()).collect(),
            // Its noise is drawn from the run's seed and the reset seed.
            deterministic: true,
        };
        let sim = Simulator::new(m, &noise, seed, randomise).map_err(|source| {
            RunnerError::SimOption {
                what: format!("plant = builtin({model:?})"),
                source,
            }
        })?;
        Ok((Self { sim, label }, shape))
    }
}

impl Plant for LocalPlant {
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>, PlantError> {
        Ok(self.sim.reset(Some(seed)))
    }

    fn step(&mut self, action: &[f64]) -> Result<Observed, PlantError> {
        match self.sim.step(action) {
            Ok((next, _)) => Ok(Observed {
                obs: next.to_vec(),
                state: next.to_vec(),
                reward: None,
                terminated: false,
            }),
            Err(source) => Err(PlantError::Local {
                plant: self.label.clone(),
                source,
            }),
        }
    }

    fn rollouts(&self) -> Option<Result<Box<dyn RolloutModel>, RunnerError>> {
        Some(Ok(Box::new(ModelDynamics(*self.sim.model()))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::EpisodeError;

    #[test]
    fn a_local_plant_is_seeded_and_refuses_a_bad_action_fatally() {
        let (mut p, shape) = LocalPlant::new("pendulum", 0.1, true, 7, 3).expect("pendulum");
        assert_eq!(shape.label, "pendulum/embedded3");
        assert_eq!((shape.obs_dim, shape.action_dim), (2, 1));
        let s0 = p.reset(11).expect("reset");
        let a = p.step(&[0.5]).expect("step");
        assert_eq!(p.reset(11).expect("reset"), s0, "same seed, same start");
        assert_eq!(p.step(&[0.5]).expect("step"), a, "same seed, same noise");
        assert_ne!(p.reset(12).expect("reset"), s0);
        let e = EpisodeError::from(p.step(&[0.5, 1.0]).expect_err("two actions"));
        assert!(matches!(e, EpisodeError::Fatal(_)), "{e:?}");
        assert_eq!(
            e.to_string(),
            "plant pendulum/embedded3: step: action has shape [2], expected [1]"
        );
        // The simulator's own error is kept as the source, not flattened.
        let source = std::error::Error::source(&e).expect("a source");
        assert!(
            source.downcast_ref::<hetbo_mppi::SimStepError>().is_some(),
            "{source:?}"
        );
        let m = p.rollouts().expect("a built-in rolls out").expect("model");
        assert!(!m.link_lost());
        assert_eq!(m.dynamics().state_dim(), 2);
    }
}
