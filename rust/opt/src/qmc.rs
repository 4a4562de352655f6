//! Quasi-random points in the unit cube: the Halton sequence with an
//! optional random shift (Cranley–Patterson rotation), used for initial
//! designs and for acquisition-maximiser starts. Low-discrepancy points
//! cover the cube more evenly than independent uniforms for small n.

/// The first `n` primes (bases of the Halton sequence).
pub fn primes(n: usize) -> Vec<u64> {
    let mut out = Vec::with_capacity(n);
    let mut c = 2u64;
    while out.len() < n {
        if out
            .iter()
            .take_while(|&&p| p * p <= c)
            .all(|&p| !c.is_multiple_of(p))
        {
            out.push(c);
        }
        c += 1;
    }
    out
}

/// Radical inverse of `i` in base `b` (van der Corput): the digits of `i`
/// mirrored about the radix point.
pub fn radical_inverse(mut i: u64, b: u64) -> f64 {
    let inv = 1.0 / b as f64;
    let mut f = inv;
    let mut r = 0.0;
    while i > 0 {
        r += (i % b) as f64 * f;
        i /= b;
        f *= inv;
    }
    r
}

/// A d-dimensional Halton sequence, optionally shifted modulo 1.
#[derive(Debug, Clone)]
pub struct Halton {
    bases: Vec<u64>,
    shift: Vec<f64>,
    index: u64,
}

impl Halton {
    /// Unshifted Halton sequence starting at index 1 (index 0 is the
    /// origin, which is skipped).
    pub fn new(d: usize) -> Self {
        Self {
            bases: primes(d),
            shift: vec![0.0; d],
            index: 1,
        }
    }

    /// Halton sequence shifted by `shift` (each in [0, 1)) modulo 1.
    pub fn shifted(shift: Vec<f64>) -> Self {
        let mut h = Self::new(shift.len());
        h.shift = shift;
        h
    }

    /// Next point.
    pub fn next_point(&mut self) -> Vec<f64> {
        let i = self.index;
        self.index += 1;
        self.bases
            .iter()
            .zip(&self.shift)
            .map(|(&b, &s)| {
                let v = radical_inverse(i, b) + s;
                v - v.floor()
            })
            .collect()
    }
}
