//! # hetbo-opt
//!
//! Search spaces, acquisitions, acquisition maximiser and ask/tell tuners (paper §III-D, §V-C)

#![warn(missing_docs)]
