//! # hetbo-runner
//!
//! Algorithm 2 of the paper: episodes, evaluation, journal, workers, reports

#![warn(missing_docs)]
