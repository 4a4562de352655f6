//! A Lua host rooted at the project's `scripts/`.

pub use hetbo_testkit::scripts;

/// A host rooted at `scripts/`.
pub fn host() -> hetbo_script::Host {
    hetbo_script::Host::new(scripts()).expect("host")
}

/// n values in [−3, 3) from a seeded LCG: batch inputs for the cost tests.
pub fn pseudo(n: usize, seed: u64) -> Vec<f64> {
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64) * 6.0 - 3.0
        })
        .collect()
}
