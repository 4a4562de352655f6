//! # hetbo-fmu
//!
//! FMI 2.0 co-simulation export of hetbo's built-in models
//! ([`hetbo_mppi::Builtin`]: pendulum, cartpole, acrobot, unicycle).
//!
//! One shared library serves every model: `scripts/build_fmu.sh` copies it
//! into each `models/fmu/<name>.fmu` as `binaries/linux64/<modelIdentifier>.so`
//! next to the `modelDescription.xml` that [`model_description`] writes. The
//! GUID names the model and whether FMU state support is exported
//! (`hetbo:1:pendulum:state`), so `fmi2Instantiate` knows which model to run.
//!
//! The physics is not copied: `fmi2DoStep` calls [`hetbo_mppi::Model::step`]
//! of the same `Builtin` value the controller uses, n = h/dt times for a
//! communication step h (h must be a whole multiple of the model's dt; the
//! discrete-time model has no meaning between its steps).
//!
//! Variables (value references): `0..nx` the state as outputs, `nx..nx+nu`
//! the actions as inputs ([`input_name`]), `nx+nu..2nx+nu` the initial state as fixed
//! parameters `<state>_init` (start = the model's nominal initial state).
//!
//! No panic crosses the C boundary: every exported function runs its body
//! under `catch_unwind` and turns a panic into `fmi2Fatal`.

#![warn(missing_docs)]

mod error;
pub mod ffi;
mod instance;
mod xml;

pub use error::{FmuError, Result};
pub use instance::{Instance, Phase, Snapshot, Var};
pub use xml::{guid, input_name, model_description, model_identifier, parse_guid, FMU_MODELS};
