//! hetbo-opt's integration tests, one binary: one module per area.

mod acq;
mod lbfgsb;
mod provenance;
mod risk;
mod space;
mod tuners;
mod warp;
