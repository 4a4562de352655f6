//! Deterministic seeds: every episode's seed is a function of where it sits
//! in the run, never of which worker ran it or when.

pub use hetbo_seed::fnv1a;
use hetbo_seed::splitmix64 as mix;

fn chain(parts: &[u64]) -> u64 {
    parts
        .iter()
        .fold(0x6865_7462_6f00_0000u64, |h, &p| mix(h ^ mix(p)))
}

/// Seed of a tuner: (experiment seed, seed index). Not the method: every
/// method of one seed draws the same initial design, so methods are
/// compared on common random numbers.
pub fn tuner_seed(exp_seed: u64, seed_idx: usize) -> u64 {
    chain(&[exp_seed, seed_idx as u64, 0x7475_6e65])
}

/// Seed of one episode: (experiment seed, seed index, iteration, batch
/// point, repetition), never the method, so the methods of one seed see
/// the same episode seeds (common random numbers: a paired comparison).
/// It seeds the plant's reset and the controller.
pub fn episode_seed(exp_seed: u64, seed_idx: usize, iter: usize, point: usize, rep: usize) -> u64 {
    chain(&[
        exp_seed,
        seed_idx as u64,
        iter as u64,
        point as u64,
        rep as u64,
    ])
}

/// Seed of re-evaluation episode `rep` of a seed's recommendation. Tagged,
/// so disjoint from every run episode's seed; the same for every method and
/// every checkpoint, so a seed's re-evaluated returns differ between
/// methods and between checkpoints only by the recommendation, never by the
/// episodes (a curve over checkpoints is paired, like a column of methods).
pub fn reeval_seed(exp_seed: u64, seed_idx: usize, rep: usize) -> u64 {
    chain(&[exp_seed, seed_idx as u64, 0x7265_6576_616c, rep as u64])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_are_those_of_committed_runs() {
        // Printed by the seed functions before SplitMix64 moved to
        // hetbo-seed: a changed value would change every committed run.
        assert_eq!(episode_seed(1, 2, 3, 4, 5), 0x90fb_7f07_81f5_a7f8);
        assert_eq!(tuner_seed(7, 3), 0x0eb9_8995_c384_a32d);
        assert_eq!(reeval_seed(7, 3, 9), 0x1552_63be_0680_4d08);
    }

    #[test]
    fn fnv_matches_reference_vectors() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn splitmix_matches_reference() {
        // SplitMix64 from state 0: first output of the reference generator.
        assert_eq!(mix(0), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn episode_seeds_differ_per_coordinate() {
        let base = episode_seed(1, 0, 0, 0, 0);
        assert_ne!(base, episode_seed(2, 0, 0, 0, 0));
        assert_ne!(base, episode_seed(1, 1, 0, 0, 0));
        assert_ne!(base, episode_seed(1, 0, 1, 0, 0));
        assert_ne!(base, episode_seed(1, 0, 0, 1, 0));
        assert_ne!(base, episode_seed(1, 0, 0, 0, 1));
        assert_eq!(base, episode_seed(1, 0, 0, 0, 0));
    }

    #[test]
    fn reevaluation_seeds_are_disjoint_from_run_seeds() {
        let run: std::collections::HashSet<u64> = (0..4)
            .flat_map(|s| {
                (0..30).flat_map(move |i| (0..5).map(move |r| episode_seed(1, s, i, 0, r)))
            })
            .collect();
        for s in 0..4 {
            for r in 0..30 {
                assert!(!run.contains(&reeval_seed(1, s, r)));
            }
        }
        assert_ne!(reeval_seed(1, 0, 0), reeval_seed(1, 1, 0));
        assert_ne!(reeval_seed(1, 0, 0), reeval_seed(1, 0, 1));
    }
}
