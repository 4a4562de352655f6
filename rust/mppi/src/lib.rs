//! # hetbo-mppi
//!
//! Model predictive path integral control as in §III-B of the paper
//! (Williams et al.'s information-theoretic MPPI):
//!
//! * M rollouts over a horizon T of v = a* + ε, ε ~ N(0, σ_ε²) per action
//!   dimension, clamped to the action bounds; the clamped noise is the one
//!   used below.
//! * Cost of a rollout C = φ(s_T) + Σ_t c(s_t, a_t, t) (eq. 1), with the
//!   running cost summed over the T predicted states.
//! * Weights (eq. 2) w ∝ exp(−(C + (λ/σ_ε²) Σ a*·v)/λ), computed after
//!   subtracting the minimum so that the exponent never overflows.
//! * Update a* ← a* + Σ_j w_j ε_j, apply a*₀, shift and append zero (or the
//!   last action).
//!
//! The crate is pure numerics: [`Dynamics`] and [`Cost`] are the seams
//! through which Lua costs and remote simulators come in. The built-in
//! models in [`builtin_models`] are the single definition of each model, written
//! over a [`Lane`] type: `f64` for the plant, the FMU and `hetbo sim`, and
//! a four-lane register for rollouts, four per instruction, with the same
//! bits: one AVX register where the CPU has AVX2 (detected at run time),
//! wide's portable `f64x4` elsewhere. The task costs, the perturbation of
//! the noise and the rollout totals take the same lanes.
//!
//! How a step is computed:
//!
//! * ε comes from a counter-based stream: each (episode seed, step,
//!   rollout) row has its own key and word k of it is a hash of k, so the
//!   noise, and with it every action, is the same for any thread count.
//!   Where the CPU has AVX2 four words and their ziggurat samples are made
//!   at once, the rare rejections by the scalar sampler: the same row.
//! * With a local model ([`Dynamics::block_rollout`]) and a thread-safe cost
//!   ([`Cost::as_sync`]), sampling, rollout, the cost of eq. 1 and the total
//!   S_j of eq. 2 run fused, block by block of rollouts, each block on one
//!   thread while its data is in cache; a Lua cost or a remote simulator
//!   gets the whole batch in one call instead.
//! * A built-in model adds up Σₜ c(sₜ, aₜ, t) in its lanes as it rolls
//!   out ([`Cost::row_cost`], [`BlockRollout::rollout_block_costed`]) when
//!   the cost is its own task's or an [`expr::Program`], computing the
//!   trigonometry step and cost share once; the states are not read back.
//! * The weights of eq. 2 and the update Σ w ε are reductions in a fixed
//!   order (per rollout, then over fixed blocks of rollouts).
//! * A scripted cost c(s, a, t) of eq. 1 comes in as an [`expr::Program`]
//!   (the script host traces the user's function into one) and is
//!   evaluated in the same lanes, on every thread: inside the rollout
//!   with a built-in model, else in the block pass.

pub mod builtin_costs;
pub mod builtin_models;
pub mod cost;
pub mod dynamics;
pub mod error;
pub mod expr;
pub mod lane;
pub mod memory;
pub mod model;
mod mppi;
mod noise;
mod rollout;
pub mod simulator;
pub mod trig;

pub use builtin_models::{
    Acrobot, Builtin, CartPole, LaneModel, Pendulum, Unicycle, BUILTIN_NAMES,
};
pub use cost::{Cost, CostBatch, FnCost, RowCost};
pub use dynamics::{BlockRollout, Dynamics};
pub use error::{BoxError, MppiError, Result};
pub use lane::Lane;
pub use memory::{check_memory, memory_needed, MEMORY_CAP};
pub use model::{check_rollout_dims, Model, ModelDynamics};
pub use mppi::{Mppi, MppiParams, Tail, ValidParams};
pub use simulator::{SimOptionError, SimStepError, Simulator};
