//! Training data: inputs, observations, replicate counts and (for custom
//! feature maps) precomputed features.

use crate::error::{Error, Result};
use crate::FeatureMap;

/// Observations (x_i, y_i) for the GP.
///
/// **Repeated episodes.** Rows with the same x are kept as replicates: each
/// row is one observation with its own noise term. This is exact (the GP
/// posterior equals the one from averaged data) and keeps the spread between
/// replicates visible to the noise model, which averaging would hide. When
/// only the mean of n_r episodes is known, give it as one row with
/// [`Data::with_counts`]: its noise variance is then σ_ν(x)²/n_r, so σ_ν is
/// always the standard deviation of a *single* episode's return.
///
/// **Replicates, HetGP style** ([`Data::from_replicates`]): one row per
/// distinct point with the mean ȳ_i of its c_i returns, plus their
/// within-point sum of squares S_i = Σ_j (y_ij − ȳ_i)². The likelihood then
/// factorises exactly into the GP likelihood of the means (noise
/// σ_ν(x_i)²/c_i) and S_i ~ σ_ν(x_i)²·χ²(c_i − 1) (Binois, Gramacy and
/// Ludkovski 2018, eq. 7): the noise model sees c_i − 1 degrees of freedom
/// per point that the means cannot absorb, at the cost of an n × n rather
/// than a Σc_i × Σc_i factorisation.
#[derive(Clone, Debug)]
pub struct Data {
    pub(crate) x: Vec<f64>,
    pub(crate) dim: usize,
    pub(crate) y: Vec<f64>,
    pub(crate) counts: Vec<f64>,
    /// Within-point sums of squares S_i of the replicates (None: only the
    /// means are known).
    pub(crate) ss: Option<Vec<f64>>,
    /// Custom features, row-major n × m.
    pub(crate) phi: Option<(usize, Vec<f64>)>,
}

impl Data {
    /// Data from points `x` (all of one dimension ≥ 1) and observations `y`.
    /// Every value must be finite.
    pub fn new(x: Vec<Vec<f64>>, y: Vec<f64>) -> Result<Data> {
        if x.is_empty() {
            return Err(Error::InvalidData("no observations".into()));
        }
        if x.len() != y.len() {
            return Err(Error::Dimension {
                what: "y (one value per point)".into(),
                expected: x.len(),
                got: y.len(),
            });
        }
        let dim = x[0].len();
        if dim == 0 {
            return Err(Error::InvalidData("points have dimension 0".into()));
        }
        let mut flat = Vec::with_capacity(x.len() * dim);
        for (i, p) in x.iter().enumerate() {
            if p.len() != dim {
                return Err(Error::Dimension {
                    what: format!("point {i}"),
                    expected: dim,
                    got: p.len(),
                });
            }
            if let Some(d) = p.iter().position(|v| !v.is_finite()) {
                return Err(Error::InvalidData(format!(
                    "x[{i}][{d}] = {} is not finite",
                    p[d]
                )));
            }
            flat.extend_from_slice(p);
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidData(format!(
                "y[{i}] = {} is not finite",
                y[i]
            )));
        }
        let n = y.len();
        Ok(Data {
            x: flat,
            dim,
            y,
            counts: vec![1.0; n],
            ss: None,
            phi: None,
        })
    }

    /// One row per point from its replicate returns `reps[i]` (≥ 1 each):
    /// the mean, the count and the within-point sum of squares, so the fit
    /// learns σ_ν from the spread between replicates as well as from the
    /// means (see the type's doc).
    pub fn from_replicates(x: Vec<Vec<f64>>, reps: &[Vec<f64>]) -> Result<Data> {
        if reps.len() != x.len() {
            return Err(Error::Dimension {
                what: "replicate groups (one per point)".into(),
                expected: x.len(),
                got: reps.len(),
            });
        }
        let mut means = Vec::with_capacity(reps.len());
        let mut counts = Vec::with_capacity(reps.len());
        let mut ss = Vec::with_capacity(reps.len());
        for (i, r) in reps.iter().enumerate() {
            if r.is_empty() {
                return Err(Error::InvalidData(format!("point {i} has no returns")));
            }
            if let Some(j) = r.iter().position(|v| !v.is_finite()) {
                return Err(Error::InvalidData(format!(
                    "return {j} of point {i} = {} is not finite",
                    r[j]
                )));
            }
            let m = r.iter().sum::<f64>() / r.len() as f64;
            means.push(m);
            counts.push(r.len());
            ss.push(r.iter().map(|v| (v - m) * (v - m)).sum::<f64>());
        }
        let mut data = Data::new(x, means)?.with_counts(counts)?;
        data.ss = Some(ss);
        Ok(data)
    }

    /// Declares y_i to be the mean of `counts[i]` ≥ 1 episodes.
    pub fn with_counts(mut self, counts: Vec<usize>) -> Result<Data> {
        if counts.len() != self.y.len() {
            return Err(Error::Dimension {
                what: "counts (one per point)".into(),
                expected: self.y.len(),
                got: counts.len(),
            });
        }
        if let Some(i) = counts.iter().position(|&c| c == 0) {
            return Err(Error::InvalidData(format!(
                "counts[{i}] = 0 (must be >= 1)"
            )));
        }
        self.counts = counts.iter().map(|&c| c as f64).collect();
        Ok(self)
    }

    /// Evaluates a custom feature map at every point (needed when the noise
    /// model uses [`crate::Features::Custom`]). Errors name the point.
    pub fn with_features(mut self, map: &dyn FeatureMap) -> Result<Data> {
        let m = map.dim();
        if m == 0 {
            return Err(Error::InvalidParameter {
                name: "custom feature map dimension".into(),
                value: 0.0,
                why: "must be >= 1".into(),
            });
        }
        let n = self.y.len();
        let mut phi = vec![0.0; n * m];
        for i in 0..n {
            let out = &mut phi[i * m..(i + 1) * m];
            map.eval(&self.x[i * self.dim..(i + 1) * self.dim], out)
                .map_err(|source| Error::FeatureMap { index: i, source })?;
            if let Some(k) = out.iter().position(|v| !v.is_finite()) {
                return Err(Error::FeatureMap {
                    index: i,
                    source: format!("feature {k} = {} is not finite", out[k]).into(),
                });
            }
        }
        self.phi = Some((m, phi));
        Ok(self)
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.y.len()
    }
    /// Always false (empty data is rejected).
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Point i.
    pub fn x(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }
    /// Observations.
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    /// Replicate counts (1 unless set).
    pub fn counts(&self) -> &[f64] {
        &self.counts
    }
    /// One row per distinct point of `x` (bit-identical coordinates), the
    /// rows at it being its replicates ([`Data::from_replicates`]): the
    /// likelihood of every row, at the cost of the distinct points only.
    /// Points keep their order of first appearance.
    pub fn grouped(x: Vec<Vec<f64>>, y: Vec<f64>) -> Result<Data> {
        if x.len() != y.len() {
            return Err(Error::Dimension {
                what: "y (one value per point)".into(),
                expected: x.len(),
                got: y.len(),
            });
        }
        let mut pts: Vec<Vec<f64>> = Vec::new();
        let mut reps: Vec<Vec<f64>> = Vec::new();
        let mut at: std::collections::HashMap<Vec<u64>, usize> = std::collections::HashMap::new();
        for (p, v) in x.into_iter().zip(y) {
            let key: Vec<u64> = p.iter().map(|c| c.to_bits()).collect();
            let i = *at.entry(key).or_insert_with(|| {
                pts.push(p);
                reps.push(Vec::new());
                pts.len() - 1
            });
            reps[i].push(v);
        }
        Data::from_replicates(pts, &reps)
    }

    /// Within-point sums of squares, when built from replicates.
    pub fn sum_squares(&self) -> Option<&[f64]> {
        self.ss.as_deref()
    }
    /// The same data with the within-point spread dropped: the GP then
    /// sees only the means (with their counts), as ML on means does.
    pub fn means_only(mut self) -> Data {
        self.ss = None;
        self
    }
    /// Points as owned rows.
    pub fn points(&self) -> Vec<Vec<f64>> {
        self.x.chunks(self.dim).map(|c| c.to_vec()).collect()
    }
}
