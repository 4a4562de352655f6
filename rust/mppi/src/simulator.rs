//! A [`Model`] stepped as a plant: seeded resets and process noise. What
//! `hetbo sim` serves over the network (hetbo-link's simulator server) and
//! what the runner steps in-process for an experiment's `builtin(…)` plant.
//! One implementation, here beside the models and without any I/O, so the
//! two give the same episodes for the same seeds.

use crate::model::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A simulator option that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("simulator option {name}: {message}")]
pub struct SimOptionError {
    /// Option name as the user writes it.
    pub name: &'static str,
    /// What is wrong.
    pub message: String,
}

type Result<T, E = SimOptionError> = std::result::Result<T, E>;

/// Why a step was refused; the plant keeps its state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimStepError {
    /// The action has the wrong length.
    #[error("step: action has shape [{got}], expected [{expected}]")]
    ActionDim {
        /// Length given.
        got: usize,
        /// The model's action length.
        expected: usize,
    },
    /// No reset since the simulator started.
    #[error("step before reset: send a reset request first")]
    NotReset,
    /// The model's state left the finite numbers.
    #[error("step: state entry {entry} became {value} — reset the plant")]
    NonFinite {
        /// Which state entry.
        entry: usize,
        /// Its value.
        value: f64,
    },
}

/// The state of the episode under way.
#[derive(Debug)]
struct Episode {
    state: Vec<f64>,
    t: f64,
    rng: ChaCha8Rng,
}

/// A [`Model`] stepped as a plant: seeded resets (randomised by
/// [`Model::init_spread`]) and Gaussian process noise after each step.
#[derive(Debug)]
pub struct Simulator<M: Model> {
    model: M,
    noise: Vec<Normal<f64>>,
    seed: u64,
    randomise_init: bool,
    episode: Option<Episode>,
}

fn mix(a: u64, b: u64) -> u64 {
    // SplitMix64 of the pair, so nearby seeds give unrelated streams.
    hetbo_seed::finalize(a ^ b.wrapping_mul(hetbo_seed::GAMMA))
}

fn noise_dists(noise: &[f64], nx: usize) -> Result<Vec<Normal<f64>>> {
    let per = match noise.len() {
        0 => return Ok(Vec::new()),
        1 => vec![noise[0]; nx],
        n if n == nx => noise.to_vec(),
        n => {
            return Err(SimOptionError {
                name: "noise",
                message: format!("{n} values given; give one, or one per state entry ({nx})"),
            })
        }
    };
    per.iter()
        .map(|&s| {
            if !(s.is_finite() && s >= 0.0) {
                return Err(SimOptionError {
                    name: "noise",
                    message: format!("{s} is not a finite standard deviation ≥ 0"),
                });
            }
            Normal::new(0.0, s).map_err(|e| SimOptionError {
                name: "noise",
                message: e.to_string(),
            })
        })
        .collect()
}

impl<M: Model> Simulator<M> {
    /// `model` with process noise `noise` (none, one standard deviation for
    /// every state entry, or one per entry) and the simulator's `seed`,
    /// mixed with each reset's seed; `randomise_init` spreads the initial
    /// state of a seeded reset.
    pub fn new(model: M, noise: &[f64], seed: u64, randomise_init: bool) -> Result<Self> {
        let noise = noise_dists(noise, model.state_dim())?;
        Ok(Self {
            model,
            noise,
            seed,
            randomise_init,
            episode: None,
        })
    }

    /// The model stepped.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Starts an episode and returns its initial state; `None` is the
    /// model's nominal state, never randomised.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        let mut s = self.model.initial_state();
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.seed, seed.unwrap_or(0)));
        if seed.is_some() && self.randomise_init {
            for (x, w) in s.iter_mut().zip(self.model.init_spread()) {
                if w > 0.0 {
                    *x += rng.random_range(-w..=w);
                }
            }
        }
        self.episode = Some(Episode {
            state: s.clone(),
            t: 0.0,
            rng,
        });
        s
    }

    /// Applies `action` for one step; returns the new state and the time.
    pub fn step(&mut self, action: &[f64]) -> std::result::Result<(&[f64], f64), SimStepError> {
        let nu = self.model.action_dim();
        if action.len() != nu {
            return Err(SimStepError::ActionDim {
                got: action.len(),
                expected: nu,
            });
        }
        let ep = self.episode.as_mut().ok_or(SimStepError::NotReset)?;
        let mut next = vec![0.0; ep.state.len()];
        self.model.step(&ep.state, action, &mut next);
        for (i, x) in next.iter_mut().enumerate() {
            if let Some(n) = self.noise.get(i) {
                *x += n.sample(&mut ep.rng);
            }
        }
        if let Some(entry) = next.iter().position(|x| !x.is_finite()) {
            return Err(SimStepError::NonFinite {
                entry,
                value: next[entry],
            });
        }
        ep.t += self.model.dt();
        ep.state = next;
        Ok((&ep.state, ep.t))
    }
}
