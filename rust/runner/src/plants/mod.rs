//! The plants a worker drives, one file per kind, each with what finds or
//! opens it: [`local`] (a built-in model stepped in this process, no
//! network), [`lockstep`] (a simulator over Zenoh, one request per step,
//! found by liveliness) and [`robot`] (a streaming robot). The episode loop
//! sees the first two, and can see the robot, through [`Plant`].

pub mod local;
pub mod lockstep;
pub mod robot;

use crate::controller::RolloutModel;
use crate::error::{PlantError, RunnerError};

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

/// One plant instance, stepped in lockstep with its controller.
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
}
