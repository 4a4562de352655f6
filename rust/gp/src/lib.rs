//! # hetbo-gp
//!
//! Gaussian processes with heteroscedastic noise sigma(x) = z exp(beta^T phi(x)) + zeta (paper §III-C, §IV-B)

#![warn(missing_docs)]
