//! # hetbo-link
//!
//! The lockstep Zenoh link between hetbo's runtime and its plants: the
//! `pubsub.toml` configuration (the whole schema, `[robot]` included), the
//! one session opener, the wire protocol of `docs/protocol.md`, lockstep
//! plants, remote rollout models and the built-in simulator server. A robot
//! reached with ROS 2 messages is hetbo-robot's, on top of this crate.
//!
//! It implements no equation of the paper itself; it carries the rollouts of
//! MPPI (§III-B, eq. 1–2: M × T predicted states per control step) and the
//! episodes of Algorithm 2 (reset, then n_e steps) to an external simulator.
//!
//! ## Runtime side (synchronous; use from any thread)
//!
//! ```no_run
//! use hetbo_link::{open_session, LinkConfig, PlantClient, Role};
//! # fn main() -> hetbo_link::Result<()> {
//! let cfg = LinkConfig::load(None)?;                    // ./pubsub.toml or the built-in one
//! let session = open_session(&cfg, Role::Runtime)?;     // listens on tcp/127.0.0.1:7447
//! let plant = PlantClient::connect_by_name(&session, &cfg, "pendulum", None)?;
//! let model = plant.remote_model()?;                    // impl hetbo_mppi::Dynamics
//! let first = plant.reset(Some(17))?;
//! let next = plant.step(&[0.5])?;
//! # let _ = (model, first, next); Ok(()) }
//! ```
//!
//! * [`open_session`] — one session per process; [`Role::Runtime`] listens,
//!   [`Role::Simulator`] connects with retry, so either may start first.
//!   [`open_session_for`] is the one opener behind it, for a lockstep
//!   session or a robot's ([`Purpose`]).
//! * [`discover`], [`wait_for`], [`list`] — liveliness discovery.
//! * [`PlantClient`] — `describe` (at connect), `reset`, `step`, `rollout`;
//!   `Clone + Send + Sync`. Every call waits at most its timeout and then
//!   fails with [`LinkError::NoAnswer`] ("no simulator answered on `<key>`
//!   within `<t>` — start one with `hetbo sim pendulum` …"): a simulator that
//!   vanished mid-episode is reported, never waited for.
//! * [`RemoteModel`] — [`hetbo_mppi::Dynamics`] over the rollout queryable,
//!   one query per MPPI step; bit-identical to the local model for built-ins.
//!
//! ## Simulator side
//!
//! [`SimServer::spawn`] serves any [`hetbo_mppi::Model`] (e.g.
//! [`hetbo_mppi::Builtin`]) on a session — the session of `hetbo sim`, or the
//! runtime's own session for the in-process default plant — and returns a
//! [`SimHandle`] that stops serving when dropped. [`SimService`] is the
//! request handling without the network (frame in, frame out): shapes are
//! checked before anything is computed, and a panic in a model is answered
//! with an `internal` error instead of killing the serving thread. Both step
//! a [`hetbo_mppi::Simulator`], which the runner also steps in-process for a
//! `builtin(…)` plant, without a session or this crate.
//!
//! ## Wire
//!
//! [`wire`] (the `hetbo-wire` crate) encodes and decodes frames; decoders never panic, reject with a
//! [`WireError`] and count rejections in [`RejectStats`].

pub mod client;
pub mod config;
pub mod error;
pub mod latency;
pub mod server;

pub use client::{
    discover, list, open_session, open_session_for, sessions_opened, wait_for, Listing,
    PlantClient, RemoteModel, SimAddress,
};
pub use config::{InstanceKeys, LinkConfig, Overrides, Purpose, Role};
pub use error::{LinkError, Result};
/// The wire protocol, `hetbo-wire`: re-exported so users of the link name
/// one crate.
pub use hetbo_wire as wire;
pub use latency::CpuLatencyRequest;
pub use server::{Channel, SimHandle, SimOptions, SimServer, SimService};
pub use wire::{Description, Kind, Options, RejectStats, ResetReply, StepReply, WireError};
pub use zenoh::Session;
