//! hetbo-robot's integration tests, one binary (one link of zenoh): ROS 2
//! CDR against the committed `rosbags` fixtures, and the streaming plant
//! against `scripts/sim/robot_sim.py` in a child process (episode start,
//! safety stops, a run of episodes).
//!
//! Tests that set process-wide state (environment variables) are binaries of
//! their own: `ros2_auth` here, and hetbo-link's `ros2_tls` (TLS is
//! hetbo-link's build feature).

mod ros2_cdr;
mod ros2_reset;
mod ros2_robot_sim;
mod ros2_safety;
