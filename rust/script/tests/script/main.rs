//! hetbo-script's integration tests, one binary: one module per area.

mod common;
mod doc_examples;
mod errors;
mod generated;
mod params;
mod sandbox;
mod schema;
mod scripts;
mod tasks;
mod trace;
