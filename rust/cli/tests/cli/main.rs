//! The `hetbo` binary's cross-process tests, one test binary: each module
//! runs `hetbo` (and simulators, robots, routers) as child processes on
//! loopback ports of their own.

mod support;

mod dashboard_flags;
mod e2e_run;
mod e2e_workers;
mod evaluate;
mod export_fmu;
mod first_hour;
mod foreign_sim;
mod golden;
mod grid;
mod link_sim;
mod ls;
mod plant_options;
mod plant_timeouts;
mod plot_with;
mod pubsub_flags;
mod resume_tuners;
mod robot_run;
mod robot_start;
mod run_output;
mod seed_ranges;
mod stdio_plant;
