//! hetbo-mppi's integration tests, one binary: one module per area.

mod controller;
mod gym_reference;
mod lanes;
