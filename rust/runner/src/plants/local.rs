//! `plant = builtin(…)`: the built-in model stepped in this process, with
//! no session and nothing encoded. It steps the same [`Simulator`] that
//! `hetbo sim` serves, so a run gives the same episodes for the same seeds
//! as one on a `hetbo sim` plant.

use super::{Observed, Plant};
use crate::controller::{PlantShape, RolloutModel};
use crate::error::{PlantError, RunnerError};
use hetbo_link::Simulator;
use hetbo_mppi::{Builtin, Model, ModelDynamics};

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
            kind: hetbo_link::Kind::Builtin.to_string(),
            obs_dim: m.state_dim(),
            action_dim: m.action_dim(),
            state_dim: m.state_dim(),
            state_names: m.state_names().iter().map(|n| n.to_string()).collect(),
        };
        let sim =
            Simulator::new(m, &noise, seed, randomise).map_err(|source| RunnerError::LinkAt {
                what: format!("plant = builtin({model:?})"),
                source,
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
