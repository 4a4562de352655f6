//! # hetbo-fmu
//!
//! FMI 2.0 co-simulation export of the built-in models

#![warn(missing_docs)]
