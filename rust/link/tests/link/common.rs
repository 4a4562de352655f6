//! Loopback configs on free ports for the in-process link tests.

use hetbo_link::{LinkConfig, Role};
use hetbo_testkit::free_port;

/// The committed config with the runtime listening on a fresh port, the
/// simulators connecting to it, and short timeouts.
pub fn config(timeout_ms: u64) -> (LinkConfig, String) {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let mut cfg = LinkConfig::builtin()
        .with_endpoints(Role::Runtime, std::slice::from_ref(&ep), &[])
        .and_then(|c| {
            c.with_endpoints(
                Role::Simulator,
                &["tcp/127.0.0.1:0".into()],
                std::slice::from_ref(&ep),
            )
        })
        .expect("valid test config");
    let t = &mut cfg.timeouts;
    t.describe_ms = timeout_ms;
    t.reset_ms = timeout_ms;
    t.step_ms = timeout_ms;
    t.rollout_ms = timeout_ms;
    t.discovery_ms = 3000;
    (cfg, ep)
}

/// Pendulum cost of the paper's Table I in the Gymnasium form, as a closure.
pub fn pendulum_cost(s: &[f64], a: &[f64], _t: usize) -> f64 {
    let th = hetbo_mppi::builtin_models::wrap_angle(s[0]);
    th * th + 0.1 * s[1] * s[1] + 0.001 * a[0] * a[0]
}
