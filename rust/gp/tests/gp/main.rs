//! hetbo-gp's integration tests, one binary: one module per area.

mod additive;
mod bad_input;
mod gradients;
mod input_warp;
mod map_priors;
mod recovery;
mod replicates;
mod sklearn;
