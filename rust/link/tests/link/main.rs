//! hetbo-link's integration tests, one binary (one link of zenoh): the
//! in-process client/server tests and the frame decoders. The robot's are
//! hetbo-robot's.

mod common;
mod fuzz_decoders;
mod inproc;
mod server_robustness;
