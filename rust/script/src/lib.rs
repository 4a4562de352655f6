//! # hetbo-script
//!
//! LuaJIT host for experiments, tasks, costs and noise feature maps.

#![warn(missing_docs)]

pub mod error;
pub mod spec;

pub use error::{Result, ScriptError};
