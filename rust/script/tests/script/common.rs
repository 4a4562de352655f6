//! A Lua host rooted at the project's `scripts/`.

pub use hetbo_testkit::scripts;

/// A host rooted at `scripts/`.
pub fn host() -> hetbo_script::Host {
    hetbo_script::Host::new(scripts()).expect("host")
}
