//! Random search and grid search.

use crate::error::{OptError, Result};
use crate::space::Space;
use crate::tuner::{check_start, History, Recommendation, Source, Tuner};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Uniform random search in the unit cube (log dimensions are therefore
/// sampled log-uniformly). Recommends the best observed y.
#[derive(Debug, Clone)]
pub struct RandomSearch {
    space: Space,
    rng: ChaCha8Rng,
    start: Option<Vec<f64>>,
    hist: History,
    source: Source,
}

impl RandomSearch {
    /// A random search with its own seed and an optional first point.
    pub fn new(space: Space, seed: u64, start: Option<Vec<f64>>) -> Result<Self> {
        check_start(&space, &start)?;
        Ok(Self {
            space,
            rng: ChaCha8Rng::seed_from_u64(seed),
            start,
            hist: History::default(),
            source: Source::Design,
        })
    }
}

impl Tuner for RandomSearch {
    fn ask(&mut self) -> Result<Vec<f64>> {
        if let Some(x) = self.start.take() {
            self.source = Source::Start;
            return Ok(x);
        }
        self.source = Source::Design;
        let u: Vec<f64> = (0..self.space.dim())
            .map(|_| self.rng.random::<f64>())
            .collect();
        Ok(self.space.from_unit(&u))
    }
    fn tell(&mut self, x: &[f64], y: f64) -> Result<()> {
        self.hist.push(&self.space, x, y).map(|_| ())
    }
    fn name(&self) -> &str {
        "random"
    }
    fn last_source(&self) -> Source {
        self.source
    }
    fn best(&self) -> Option<Recommendation> {
        self.hist.best_observed()
    }
    fn n_told(&self) -> usize {
        self.hist.len()
    }
}

/// Full-factorial grid: `points[i]` values per dimension, evenly spaced in
/// the unit cube (so log dimensions are spaced geometrically), including
/// both bounds. Integer dimensions keep their distinct rounded values only.
/// Enumerated lexicographically, the last dimension varying fastest; after
/// the last point `ask` returns [`OptError::Exhausted`]. Recommends the best
/// observed y.
#[derive(Debug, Clone)]
pub struct GridSearch {
    space: Space,
    values: Vec<Vec<f64>>,
    next: usize,
    total: usize,
    start: Option<Vec<f64>>,
    hist: History,
    source: Source,
}

impl GridSearch {
    /// `points` has one entry per dimension, or one entry for all; each ≥ 1.
    pub fn new(space: Space, points: &[usize], start: Option<Vec<f64>>) -> Result<Self> {
        check_start(&space, &start)?;
        let d = space.dim();
        let per: Vec<usize> = match points.len() {
            1 => vec![points[0]; d],
            n if n == d => points.to_vec(),
            n => {
                return Err(OptError::InvalidConfig {
                    tuner: "grid",
                    field: "points",
                    reason: format!("has {n} entries; give 1 (for all) or {d} (one per dimension)"),
                })
            }
        };
        let mut values = Vec::with_capacity(d);
        for (i, (k, dim)) in per.iter().zip(space.dims()).enumerate() {
            if *k == 0 {
                return Err(OptError::InvalidConfig {
                    tuner: "grid",
                    field: "points",
                    reason: format!("dimension `{}` has 0 points", dim.name),
                });
            }
            let mut vals: Vec<f64> = Vec::with_capacity(*k);
            let mut unit = vec![0.5; d];
            for j in 0..*k {
                unit[i] = if *k == 1 {
                    0.5
                } else {
                    j as f64 / (*k - 1) as f64
                };
                let v = space.from_unit(&unit)[i];
                // Rounding on integer dimensions can merge neighbours.
                if vals.last() != Some(&v) {
                    vals.push(v);
                }
            }
            values.push(vals);
        }
        let total = values
            .iter()
            .try_fold(1usize, |acc, v| acc.checked_mul(v.len()))
            .ok_or(OptError::InvalidConfig {
                tuner: "grid",
                field: "points",
                reason: "the grid has more points than fit in usize".into(),
            })?;
        Ok(Self {
            space,
            values,
            next: 0,
            total,
            start,
            hist: History::default(),
            source: Source::Design,
        })
    }

    /// Number of grid points (without the start point).
    pub fn len(&self) -> usize {
        self.total
    }

    /// True when the grid has no points (never: every dimension has ≥ 1).
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// The distinct values of each dimension.
    pub fn values(&self) -> &[Vec<f64>] {
        &self.values
    }
}

impl Tuner for GridSearch {
    fn ask(&mut self) -> Result<Vec<f64>> {
        if let Some(x) = self.start.take() {
            self.source = Source::Start;
            return Ok(x);
        }
        self.source = Source::Design;
        if self.next >= self.total {
            return Err(OptError::Exhausted(self.total));
        }
        let mut rem = self.next;
        let mut x = vec![0.0; self.values.len()];
        for (i, vals) in self.values.iter().enumerate().rev() {
            x[i] = vals[rem % vals.len()];
            rem /= vals.len();
        }
        self.next += 1;
        Ok(x)
    }
    fn tell(&mut self, x: &[f64], y: f64) -> Result<()> {
        self.hist.push(&self.space, x, y).map(|_| ())
    }
    fn name(&self) -> &str {
        "grid"
    }
    fn last_source(&self) -> Source {
        self.source
    }
    fn best(&self) -> Option<Recommendation> {
        self.hist.best_observed()
    }
    fn n_told(&self) -> usize {
        self.hist.len()
    }
}
