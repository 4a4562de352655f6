//! # hetbo-robot
//!
//! A robot reached over Zenoh with ROS 2 messages, as a plant of hetbo: the
//! experiments of the paper's §V-E, where MPPI on a kinematic unicycle model
//! drives a robot (or `scripts/sim/robot_sim.py`) and each episode of
//! Algorithm 2 runs on the robot's own clock.
//!
//! * [`ros2`] — CDR encoding of `geometry_msgs/msg/Twist` and
//!   `nav_msgs/msg/Odometry`, the key expressions of zenoh-bridge-ros2dds and
//!   rmw_zenoh, and rmw_zenoh's attachment.
//! * [`stream`] — the streaming plant ([`StreamPlant`]): odometry in, one
//!   command per control period out, deadlines counted; its safety stop (a
//!   zero command on a missing state, a controller error or stall, and on
//!   drop); the robot's settings checked and its key expressions resolved
//!   ([`RobotSettings`], [`RobotSpec`]); the robot's session
//!   ([`open_robot_session`], with `[robot.auth]`).
//!
//! The `[robot]` table's schema is part of `pubsub.toml`'s, in hetbo-link
//! ([`hetbo_link::config::robot`]), re-exported here; the session is opened
//! by hetbo-link's one opener. Dependencies point one way: this crate uses
//! hetbo-link, and hetbo-runner uses both.

pub mod ros2;
pub mod stream;

pub use hetbo_link::config::{
    AuthConfig, ClockMode, RobotConfig, StartMode, DEFAULT_PERIOD_S, DEFAULT_STATE_TIMEOUT_S,
};
pub use stream::{
    open_robot_session, robot_zenoh_config, run_episode, run_episode_seeded, EpisodeTrace,
    RobotSettings, RobotSpec, StreamError, StreamPlant, StreamStats,
};
