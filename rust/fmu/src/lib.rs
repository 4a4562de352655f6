//! # hetbo-fmu
//!
//! FMI 2.0 and FMI 3.0 co-simulation export of hetbo's built-in models
//! ([`hetbo_mppi::Builtin`]: pendulum, cartpole, acrobot, unicycle) — the
//! discrete-time dynamics x_{t+1} = F(x_t, u_t) that MPPI rolls out (§III-B,
//! eq. 1 of the paper), packaged so that FMU importers run exactly them —
//! and of the MPPI controller itself ([`controller`]: observation in, action
//! out, one MPPI step of [`hetbo_control::Controller`] per `doStep`), which
//! `hetbo export-fmu` packs with [`controller_description`] and
//! [`pack::zip_stored`]. An instantiation token `hetbo:1:mppi:<hash>` makes
//! a controller ([`FmuInstance`]), read from the archive's `resources/`; the
//! plant-model details below apply to the other tokens. docs/fmu.md is the
//! user's side.
//!
//! One shared library serves every model and both FMI versions: it exports
//! the `fmi2*` functions ([`fmi2`]) and the `fmi3*` functions ([`fmi3`]); the
//! prefixes keep them apart. `scripts/build_fmu.sh` copies it into each
//! archive next to the `modelDescription.xml` for one version (an archive
//! declares one `fmiVersion`):
//!
//! | archive                          | description              | binary                                   |
//! |----------------------------------|--------------------------|------------------------------------------|
//! | `models/fmu/<model>.fmu`         | [`model_description`]    | `binaries/linux64/<modelIdentifier>.so`  |
//! | `models/fmu/<model>_fmi3.fmu`    | [`model_description3`]   | `binaries/<arch>-linux/<modelIdentifier>.so` (FMI 3.0 platform tuple, e.g. `x86_64-linux`) |
//!
//! The GUID (FMI 3.0: instantiationToken) names the model and whether FMU
//! state support is exported (`hetbo:1:pendulum:state`), so
//! `fmi2Instantiate` / `fmi3InstantiateCoSimulation` know which model to run.
//! [`FMU_MODELS`] lists the archives, including `pendulum_nostate[_fmi3]`
//! without FMU state support (canGetAndSetFMUstate / canGetAndSetFMUState
//! false; the state functions then return an error).
//!
//! The physics is not copied: `fmi2DoStep` and `fmi3DoStep` both drive one
//! [`PlantInstance`], which calls [`hetbo_mppi::Model::step`] of the same
//! `Builtin` value the controller uses, n = h/dt times for a communication
//! step h (h must be a whole multiple of the model's dt; the discrete-time
//! model has no meaning between its steps). Both versions therefore give
//! bit-identical trajectories, and their serialized FMU states are the same
//! bytes ([`PlantSnapshot::to_bytes`]).
//!
//! Variables (value references, shared by both versions): `0..nx` the state
//! as outputs, `nx..nx+nu` the actions as inputs ([`input_name`]),
//! `nx+nu..2nx+nu` the initial state as fixed parameters `<state>_init`
//! (start = the model's nominal initial state). FMI 3.0 adds the independent
//! variable `time` at [`time_value_reference`] (2nx+nu); all are `Float64`
//! scalars there.
//!
//! FMI 3.0 specifics: co-simulation only (Model Exchange and Scheduled
//! Execution instantiation return null with a logged error); no Event Mode
//! (`eventModeUsed = true` is refused, `fmi3ExitInitializationMode` enters
//! Step Mode, `fmi3EnterStepMode` only confirms it); `fmi3DoStep` never asks
//! for event handling, never terminates, never returns early. Every other
//! function of the standard is exported (importers such as fmpy bind them all
//! at load time) and returns `fmi3Error` with a message through the logger.
//!
//! No panic crosses the C boundary: every exported function runs its body
//! under `catch_unwind` and turns a panic into `fmi2Fatal` / `fmi3Fatal`;
//! pointers are checked for null and instances by a magic number, and errors
//! go to the importer's logger callback, never to stdout/stderr.

mod boundary;
pub mod controller;
mod error;
pub mod fmi2;
pub mod fmi3;
mod instance;
mod lifecycle;
pub mod pack;
mod plant;
mod xml;

pub use controller::{ControllerInstance, CtrlSnapshot, CtrlVar};
pub use error::{FmuError, Result};
pub use instance::{resource_dir, FmuInstance, InstanceSnapshot};
pub use lifecycle::{Lifecycle, Phase};
pub use plant::{PlantInstance, PlantSnapshot, Var};
pub use xml::{
    controller_description, controller_guid, guid, input_name, model_description,
    model_description3, model_identifier, parse_guid, time_value_reference, Fmi,
    CONTROLLER_IDENTIFIER, FMU_MODELS,
};
