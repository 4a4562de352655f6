//! The shared SplitMix64 and FNV-1a give exactly what the copies they
//! replaced gave (in hetbo-runner's seeds, hetbo-mppi's noise, hetbo-link's
//! simulator, hetbo-opt's BO tuner and hetbo-fmu's controller token), so
//! every committed run's streams are unchanged. Two checks: a table of
//! values printed by the old copies before they were removed, and the old
//! copies themselves, kept verbatim below, against the shared functions
//! on 100 000 inputs.

use hetbo_seed::{finalize, fnv1a, splitmix64, SplitMix64, GAMMA};

// --- the replaced copies, verbatim ----------------------------------------

/// hetbo-runner seeds.rs `mix`.
fn old_runner_mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// hetbo-runner seeds.rs `fnv1a`.
fn old_runner_fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// hetbo-mppi noise.rs `mix`.
fn old_mppi_mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// hetbo-link sim.rs `mix`.
fn old_sim_mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// hetbo-opt bo.rs `mix`.
fn old_bo_mix(seed: u64, a: u64, b: u64) -> u64 {
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// hetbo-fmu xml.rs `controller_guid`'s hash.
fn old_fmu_fnv(spec_json: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in spec_json.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

// --- how each call site now composes the shared functions -----------------

fn new_sim_mix(a: u64, b: u64) -> u64 {
    finalize(a ^ b.wrapping_mul(GAMMA))
}

fn new_bo_mix(seed: u64, a: u64, b: u64) -> u64 {
    finalize(seed ^ a.wrapping_mul(GAMMA) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
}

// --- values printed by the old copies ---------------------------------------

const ZS: [u64; 6] = [0, 1, 42, GAMMA, u64::MAX, 0x0123_4567_89AB_CDEF];

#[test]
fn splitmix64_gives_the_runner_copys_values() {
    let want = [
        0xe220a8397b1dcdaf,
        0x910a2dec89025cc1,
        0xbdd732262feb6e95,
        0x6e789e6aa1b965f4,
        0xe4d971771b652c20,
        0x157a3807a48faa9d,
    ];
    for (z, w) in ZS.iter().zip(want) {
        assert_eq!(splitmix64(*z), w, "splitmix64({z:#x})");
    }
}

#[test]
fn finalize_gives_the_noise_copys_values() {
    let want = [
        0x0000000000000000,
        0x5692161d100b05e5,
        0xa759ea27d4727622,
        0xe220a8397b1dcdaf,
        0xb4d055fcf2cbbd7b,
        0xb2c058e4ebb5112c,
    ];
    for (z, w) in ZS.iter().zip(want) {
        assert_eq!(finalize(*z), w, "finalize({z:#x})");
    }
}

#[test]
fn simulator_and_tuner_mixes_give_their_copies_values() {
    let sim = [
        (0u64, 0u64, 0x0000000000000000u64),
        (1, 2, 0xbeeb8da1658eec67),
        (42, 7, 0x53ad348af3ddaf4b),
        (u64::MAX, 3, 0x8f33834013b31f7c),
    ];
    for (a, b, w) in sim {
        assert_eq!(new_sim_mix(a, b), w, "sim mix({a}, {b})");
    }
    let bo = [
        (0u64, 0u64, 0u64, 0x0000000000000000u64),
        (1, 2, 3, 0x4ebfe70c10481412),
        (42, 7, 11, 0xd9f7009aef0c7ea4),
        (u64::MAX, 5, u64::MAX, 0x0b13cf81414205e7),
    ];
    for (s, a, b, w) in bo {
        assert_eq!(new_bo_mix(s, a, b), w, "bo mix({s}, {a}, {b})");
    }
}

#[test]
fn fnv1a_gives_the_copies_values() {
    let want: [(&str, u64); 5] = [
        ("", 0xcbf29ce484222325),
        ("a", 0xaf63dc4c8601ec8c),
        ("foobar", 0x85944171f73967e8),
        ("hetero", 0xa413e40245c5beda),
        ("{\"lambda\":1.0}", 0x7bca5152dd7357e7),
    ];
    for (s, w) in want {
        assert_eq!(fnv1a(s.as_bytes()), w, "fnv1a({s:?})");
    }
}

#[test]
fn generator_is_the_reference_stream() {
    // The stream from state 12345, as the old copies' generator drew it.
    let mut g = SplitMix64::new(12345);
    let want = [
        0x22118258a9d111a0u64,
        0x346edce5f713f8ed,
        0x1e9a57bc80e6721d,
        0x2d160e7e5c3f42ca,
    ];
    for w in want {
        assert_eq!(g.next_u64(), w);
    }
    assert_eq!(SplitMix64::new(7).next_u64(), splitmix64(7));
}

// --- the old copies against the shared functions, everywhere ---------------

#[test]
fn shared_functions_equal_the_old_copies_on_many_inputs() {
    let mut g = SplitMix64::new(0x5eed);
    for _ in 0..100_000 {
        let (a, b, c) = (g.next_u64(), g.next_u64(), g.next_u64());
        assert_eq!(splitmix64(a), old_runner_mix(a));
        assert_eq!(finalize(a), old_mppi_mix(a));
        assert_eq!(new_sim_mix(a, b), old_sim_mix(a, b));
        assert_eq!(new_bo_mix(a, b, c), old_bo_mix(a, b, c));
        // small counters, as the call sites pass them
        let (i, j) = (b % 64, c % 64);
        assert_eq!(new_sim_mix(a, i), old_sim_mix(a, i));
        assert_eq!(new_bo_mix(a, i, j), old_bo_mix(a, i, j));
    }
    let text = "{\"model\":\"pendulum\",\"lambda\":0.7,\"sigma\":[0.5]}";
    for n in 0..=text.len() {
        let s = &text[..n];
        assert_eq!(fnv1a(s.as_bytes()), old_runner_fnv1a(s.as_bytes()));
        assert_eq!(fnv1a(s.as_bytes()), old_fmu_fnv(s));
    }
}
