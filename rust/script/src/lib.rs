//! # hetbo-script
//!
//! LuaJIT host for experiments, tasks, costs and noise feature maps

#![warn(missing_docs)]
