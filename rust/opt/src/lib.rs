//! # hetbo-opt
//!
//! Search spaces, acquisitions, acquisition maximiser and ask/tell tuners (paper §III-D, §V-C)

#![warn(missing_docs)]

pub mod acq;
pub mod bo;
pub mod cmaes;
pub mod config;
pub mod error;
pub mod maximize;
pub mod qmc;
pub mod simple;
pub mod space;
pub mod tuner;

pub use acq::Acquisition;
pub use bo::{fit_prior, BoOptions, BoTuner};
pub use cmaes::{CmaEs, CmaEsOptions};
pub use config::{
    BoConfig, CmaEsConfig, FitConfig, GridConfig, KernelChoice, NoiseConfig, RandomConfig,
    TunerConfig,
};
pub use error::{OptError, Result};
pub use maximize::{maximize, MaximizerOptions};
pub use simple::{GridSearch, RandomSearch};
pub use space::{DimSpec, Scale, Space};
pub use tuner::{Recommendation, Tuner};
