//! # hetbo-link
//!
//! Zenoh link: config, wire protocol, lockstep plants, remote rollout models, simulator server

#![warn(missing_docs)]
