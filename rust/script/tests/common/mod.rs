//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The project's `scripts/` directory.
pub fn scripts() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts")
}

/// A host rooted at `scripts/`.
pub fn host() -> hetbo_script::Host {
    hetbo_script::Host::new(scripts()).expect("host")
}
