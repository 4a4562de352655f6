//! How much memory a controller of horizon T and M rollouts needs, checked
//! against one stated cap before anything is allocated. T and M come from
//! users and co-simulation masters; a product that does not fit would make
//! the allocator abort the whole process (no error, no unwinding), so every
//! place that builds a controller from outside values (`hetbo episode`,
//! `hetbo run`, `hetbo export-fmu`, the controller FMU) asks [`check_memory`]
//! first.

use crate::error::{MppiError, Result};

/// The most memory one controller may ask for, its Lua host included: 4 GiB.
pub const MEMORY_CAP: u64 = 4 << 30;

/// Bytes [`crate::Mppi`] holds for horizon `horizon`, `rollouts` rollouts,
/// `action_dim` actions and `obs_dim` observations: the nominal sequence,
/// the noise and controls (M·T·nu each), the running costs (M·T), the
/// predicted observations (M·T·no), the final observations (M·no) and four
/// per-rollout sums. Saturates instead of overflowing.
pub fn memory_needed(horizon: usize, rollouts: usize, action_dim: usize, obs_dim: usize) -> u64 {
    let (t, m, nu, no) = (
        horizon as u128,
        rollouts as u128,
        action_dim as u128,
        obs_dim as u128,
    );
    // Saturating throughout: T and M may be anything a user typed.
    let mt = m.saturating_mul(t);
    let doubles = (t.saturating_mul(nu))
        .saturating_add(mt.saturating_mul(2 * nu + 1 + no))
        .saturating_add(m.saturating_mul(4 + no))
        .saturating_add(nu);
    u64::try_from(doubles.saturating_mul(8)).unwrap_or(u64::MAX)
}

/// Refuses a controller whose buffers ([`memory_needed`]) plus `extra`
/// bytes (a Lua host) exceed [`MEMORY_CAP`], or that the system cannot
/// reserve; the message names T, M and the bytes. Returns the bytes.
pub fn check_memory(
    horizon: usize,
    rollouts: usize,
    action_dim: usize,
    obs_dim: usize,
    extra: u64,
) -> Result<u64> {
    let need = memory_needed(horizon, rollouts, action_dim, obs_dim).saturating_add(extra);
    let host = if extra > 0 {
        format!(" ({extra} of them for the Lua host)")
    } else {
        String::new()
    };
    if need > MEMORY_CAP {
        return Err(MppiError::InvalidParam {
            name: "horizon × rollouts",
            reason: format!(
                "a controller with T = {horizon}, M = {rollouts} ({action_dim} actions, {obs_dim} observations) needs {need} bytes{host}, more than the cap of {MEMORY_CAP} bytes (4 GiB); lower T or M"
            ),
        });
    }
    // Reserved and returned at once: only address space, but a system that
    // cannot give it says so here instead of aborting the process later.
    let mut probe: Vec<u8> = Vec::new();
    if probe.try_reserve_exact(need as usize).is_err() {
        return Err(MppiError::InvalidParam {
            name: "horizon × rollouts",
            reason: format!(
                "a controller with T = {horizon}, M = {rollouts} needs {need} bytes{host}, which this system cannot allocate"
            ),
        });
    }
    Ok(need)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_the_buffers_and_refuses_past_the_cap() {
        // T = 2, M = 3, nu = 1, no = 2: 2 + 3·2·5 + 3·6 + 1 = 51 doubles.
        assert_eq!(memory_needed(2, 3, 1, 2), 51 * 8);
        assert_eq!(memory_needed(usize::MAX, usize::MAX, 9, 9), u64::MAX);
        assert_eq!(check_memory(2, 3, 1, 2, 100).unwrap(), 51 * 8 + 100);
        let e = check_memory(10_000_000, 512, 1, 2, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs 204880024584 bytes"), "{e}");
        assert!(
            e.contains("T = 10000000, M = 512") && e.contains("4294967296"),
            "{e}"
        );
        // Just under and just over the cap.
        let per = memory_needed(1, 1, 1, 2);
        assert!(check_memory(1, 1, 1, 2, MEMORY_CAP - per).is_ok());
        assert!(check_memory(1, 1, 1, 2, MEMORY_CAP - per + 1).is_err());
    }
}
