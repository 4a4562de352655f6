//! One module per subcommand; each exposes `Args` (clap) and `run`.

pub mod check;
pub mod dashboard;
pub mod episode;
pub mod evaluate;
pub mod export_fmu;
pub mod fit;
pub mod grid;
pub mod ls;
pub mod plot;
pub mod resume;
pub mod run;
pub mod sim;
