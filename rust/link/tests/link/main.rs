//! hetbo-link's integration tests, one binary (one link of zenoh): the
//! in-process client/server tests, the frame decoders, ROS 2 CDR, and the
//! robot tests against `scripts/sim/robot_sim.py` in a child process.
//!
//! Tests that set process-wide state (environment variables) are binaries of
//! their own: `ros2_auth`, `ros2_tls`.

mod common;
mod fuzz_decoders;
mod inproc;
mod ros2_cdr;
mod ros2_reset;
mod ros2_robot_sim;
mod ros2_safety;
mod server_robustness;
