//! Feature maps φ of the noise model σ_ν(x) = z·exp(βᵀφ(x)) + ζ (paper
//! eq. (noise-model), §IV-B and the robot experiment of §V-E).
//!
//! * [`PolyFeatures`]: Legendre polynomials of the inputs scaled to [−1, 1],
//!   in one of two bases ([`PolyBasis`]). *Additive*: P_1..P_deg of each
//!   input on its own, d·deg features — the paper's degree-10 polynomial is
//!   1-D, and this is its d-dimensional form that a handful of points can
//!   still fit. *Total degree*: all products of total degree 1..=deg, the
//!   span of the monomials of that degree (C(d+deg, d) − 1 features: 65 at
//!   d = 2, deg = 10), far better conditioned than monomials. The constant
//!   term is left out either way: it would duplicate ln z.
//! * [`KernelFeatures`]: φ_j(x) = k_q(u(x), c_j), k_q an SE or RQ kernel of
//!   unit amplitude on the scaled input u(x); centres fixed or learnt.
//! * [`Features::Custom`]: any [`crate::FeatureMap`] (a Lua function in
//!   hetbo-script); its values are computed by the caller
//!   ([`crate::Data::with_features`]) so the fitted GP stays `Send + Sync`.
//! * [`farthest_points`]: centres for kernel features picked among data
//!   points (`hetbo fit --noise rq:M`).

use crate::error::{Error, Result};
use crate::FeatureMap;

/// An axis-aligned box used to scale inputs to [−1, 1]: u = 2(x−lo)/(hi−lo) − 1.
#[derive(Clone, Debug, PartialEq)]
pub struct InputBox {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl InputBox {
    /// A box from bounds; needs finite lo < hi in every dimension.
    pub fn new(lo: Vec<f64>, hi: Vec<f64>) -> Result<InputBox> {
        if lo.len() != hi.len() || lo.is_empty() {
            return Err(Error::Dimension {
                what: "input box bounds (hi vs lo)".into(),
                expected: lo.len(),
                got: hi.len(),
            });
        }
        for d in 0..lo.len() {
            if !(lo[d].is_finite() && hi[d].is_finite() && lo[d] < hi[d]) {
                return Err(Error::InvalidParameter {
                    name: format!("input box dimension {d}"),
                    value: hi[d] - lo[d],
                    why: format!("needs finite lo < hi, got [{}, {}]", lo[d], hi[d]),
                });
            }
        }
        Ok(InputBox { lo, hi })
    }

    /// The bounding box of `points` (a dimension with zero range gets width 1
    /// around its value).
    pub fn from_points(points: &[Vec<f64>]) -> Result<InputBox> {
        let first = points
            .first()
            .ok_or_else(|| Error::InvalidData("no points to take a range from".into()))?;
        let dim = first.len();
        let mut lo = vec![f64::INFINITY; dim];
        let mut hi = vec![f64::NEG_INFINITY; dim];
        for (i, p) in points.iter().enumerate() {
            if p.len() != dim {
                return Err(Error::Dimension {
                    what: format!("point {i}"),
                    expected: dim,
                    got: p.len(),
                });
            }
            for d in 0..dim {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        for d in 0..dim {
            if hi[d] <= lo[d] {
                lo[d] -= 0.5;
                hi[d] += 0.5;
            }
        }
        InputBox::new(lo, hi)
    }

    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.lo.len()
    }
    /// Lower bounds.
    pub fn lo(&self) -> &[f64] {
        &self.lo
    }
    /// Upper bounds.
    pub fn hi(&self) -> &[f64] {
        &self.hi
    }

    /// Scales `x` into `u` ∈ [−1, 1]^d.
    #[inline]
    pub fn scale(&self, x: &[f64], u: &mut [f64]) {
        for d in 0..self.lo.len() {
            u[d] = 2.0 * (x[d] - self.lo[d]) / (self.hi[d] - self.lo[d]) - 1.0;
        }
    }

    /// Inverse of [`InputBox::scale`].
    pub fn unscale(&self, u: &[f64]) -> Vec<f64> {
        (0..self.lo.len())
            .map(|d| self.lo[d] + 0.5 * (u[d] + 1.0) * (self.hi[d] - self.lo[d]))
            .collect()
    }

    /// du_d/dx_d.
    #[inline]
    pub fn scale_factor(&self, d: usize) -> f64 {
        2.0 / (self.hi[d] - self.lo[d])
    }
}

/// Which products of per-input Legendre polynomials a [`PolyFeatures`] map holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolyBasis {
    /// P_1(u_k)..P_deg(u_k) of each input k alone: d·deg features.
    Additive,
    /// Every product P_{e_1}(u_1)…P_{e_d}(u_d) with 1 ≤ Σe ≤ deg.
    TotalDegree,
}

/// Polynomial features in the Legendre basis, additive or of total degree.
#[derive(Clone, Debug, PartialEq)]
pub struct PolyFeatures {
    degree: usize,
    basis: PolyBasis,
    scaling: InputBox,
    /// Multi-indices of the products P_{e_1}(u_1)…P_{e_d}(u_d).
    exponents: Vec<Vec<usize>>,
}

fn multi_indices(dim: usize, degree: usize) -> Vec<Vec<usize>> {
    // All exponent vectors with 1 <= |e| <= degree, ordered by total degree.
    let mut out = Vec::new();
    fn rec(dim: usize, left: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>, total: usize) {
        if cur.len() == dim {
            if left == 0 {
                out.push(cur.clone());
            }
            return;
        }
        let _ = total;
        for e in (0..=left).rev() {
            cur.push(e);
            rec(dim, left - e, cur, out, total);
            cur.pop();
        }
    }
    for t in 1..=degree {
        rec(dim, t, &mut Vec::new(), &mut out, t);
    }
    out
}

/// Legendre polynomials P_0..=P_deg at u.
#[inline]
fn legendre(u: f64, deg: usize, out: &mut [f64]) {
    out[0] = 1.0;
    if deg >= 1 {
        out[1] = u;
    }
    for k in 2..=deg {
        let kf = k as f64;
        out[k] = ((2.0 * kf - 1.0) * u * out[k - 1] - (kf - 1.0) * out[k - 2]) / kf;
    }
}

impl PolyFeatures {
    /// Polynomial features of total degree `degree` ≥ 1 on inputs scaled by `scaling`.
    pub fn new(degree: usize, scaling: InputBox) -> Result<PolyFeatures> {
        PolyFeatures::with_basis(degree, PolyBasis::TotalDegree, scaling)
    }

    /// Additive polynomial features: degree 1..=`degree` of each input alone.
    pub fn additive(degree: usize, scaling: InputBox) -> Result<PolyFeatures> {
        PolyFeatures::with_basis(degree, PolyBasis::Additive, scaling)
    }

    /// Polynomial features of `degree` ≥ 1 in the given basis.
    pub fn with_basis(degree: usize, basis: PolyBasis, scaling: InputBox) -> Result<PolyFeatures> {
        if degree == 0 || degree > 30 {
            return Err(Error::InvalidParameter {
                name: "polynomial degree".into(),
                value: degree as f64,
                why: "must be in 1..=30".into(),
            });
        }
        let d = scaling.dim();
        let exponents = match basis {
            PolyBasis::TotalDegree => multi_indices(d, degree),
            // Ordered by degree, then input, like the total-degree basis.
            PolyBasis::Additive => (1..=degree)
                .flat_map(|e| {
                    (0..d).map(move |k| {
                        let mut v = vec![0; d];
                        v[k] = e;
                        v
                    })
                })
                .collect(),
        };
        Ok(PolyFeatures {
            degree,
            basis,
            scaling,
            exponents,
        })
    }

    /// Number of features of `basis` at `degree` in `dim` inputs (without
    /// building the map), for messages that say what would fit.
    pub fn count(basis: PolyBasis, dim: usize, degree: usize) -> usize {
        match basis {
            PolyBasis::Additive => dim * degree,
            PolyBasis::TotalDegree => {
                // C(dim + degree, dim) − 1
                let mut c: u128 = 1;
                for i in 1..=dim as u128 {
                    c = c * (degree as u128 + i) / i;
                }
                usize::try_from(c - 1).unwrap_or(usize::MAX)
            }
        }
    }

    /// The degree (per input for the additive basis, total otherwise).
    pub fn degree(&self) -> usize {
        self.degree
    }
    /// The basis.
    pub fn basis(&self) -> PolyBasis {
        self.basis
    }
    /// The scaling box.
    pub fn scaling(&self) -> &InputBox {
        &self.scaling
    }
    /// Input dimension.
    pub fn input_dim(&self) -> usize {
        self.scaling.dim()
    }
}

impl FeatureMap for PolyFeatures {
    fn dim(&self) -> usize {
        self.exponents.len()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> std::result::Result<(), crate::BoxError> {
        let d = self.scaling.dim();
        if x.len() != d || out.len() != self.exponents.len() {
            return Err(format!(
                "polynomial features: point of length {} (expected {d}), output of length {} (expected {})",
                x.len(),
                out.len(),
                self.exponents.len()
            )
            .into());
        }
        let mut u = vec![0.0; d];
        self.scaling.scale(x, &mut u);
        let mut p = vec![0.0; d * (self.degree + 1)];
        for k in 0..d {
            legendre(
                u[k],
                self.degree,
                &mut p[k * (self.degree + 1)..(k + 1) * (self.degree + 1)],
            );
        }
        for (o, e) in out.iter_mut().zip(&self.exponents) {
            let mut v = 1.0;
            for (k, &ek) in e.iter().enumerate() {
                if ek > 0 {
                    v *= p[k * (self.degree + 1) + ek];
                }
            }
            *o = v;
        }
        Ok(())
    }
}

/// Kernel k_q of [`KernelFeatures`], with unit amplitude, on scaled inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FeatureKernel {
    /// exp(−|u−c|²/(2ℓ²)).
    Se {
        /// Lengthscale in scaled units (the box is [−1, 1]).
        lengthscale: f64,
    },
    /// (1 + |u−c|²/(2αℓ²))^(−α) — the paper's choice for the robot.
    Rq {
        /// Lengthscale in scaled units.
        lengthscale: f64,
        /// Shape α.
        alpha: f64,
    },
}

impl FeatureKernel {
    #[inline]
    fn value_and_dr2(&self, r2: f64) -> (f64, f64) {
        // returns k and dk/d(r2_raw) where r2_raw = |u−c|²
        match *self {
            FeatureKernel::Se { lengthscale } => {
                let l2 = lengthscale * lengthscale;
                let k = (-0.5 * r2 / l2).exp();
                (k, -0.5 * k / l2)
            }
            FeatureKernel::Rq { lengthscale, alpha } => {
                let l2 = lengthscale * lengthscale;
                let t = 1.0 + 0.5 * r2 / (alpha * l2);
                let k = t.powf(-alpha);
                (k, -0.5 * k / t / l2)
            }
        }
    }
    fn validate(&self) -> Result<()> {
        let (l, a) = match *self {
            FeatureKernel::Se { lengthscale } => (lengthscale, 1.0),
            FeatureKernel::Rq { lengthscale, alpha } => (lengthscale, alpha),
        };
        for (n, v) in [
            ("feature kernel lengthscale", l),
            ("feature kernel alpha", a),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidParameter {
                    name: n.into(),
                    value: v,
                    why: "must be finite and > 0".into(),
                });
            }
        }
        Ok(())
    }
}

/// Kernel features φ_j(x) = k_q(u(x), c_j), j = 1..m.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelFeatures {
    kernel: FeatureKernel,
    scaling: InputBox,
    /// Centres in scaled units, row-major m × d.
    centres: Vec<f64>,
    learn_centres: bool,
}

impl KernelFeatures {
    /// Kernel features with centres given in the inputs' own units.
    /// With `learn_centres` the centres are hyperparameters of the fit.
    pub fn new(
        kernel: FeatureKernel,
        centres: &[Vec<f64>],
        learn_centres: bool,
        scaling: InputBox,
    ) -> Result<KernelFeatures> {
        kernel.validate()?;
        if centres.is_empty() {
            return Err(Error::InvalidParameter {
                name: "kernel feature centres".into(),
                value: 0.0,
                why: "need at least one centre".into(),
            });
        }
        let d = scaling.dim();
        let mut c = vec![0.0; centres.len() * d];
        for (j, cj) in centres.iter().enumerate() {
            if cj.len() != d {
                return Err(Error::Dimension {
                    what: format!("kernel feature centre {j}"),
                    expected: d,
                    got: cj.len(),
                });
            }
            if cj.iter().any(|v| !v.is_finite()) {
                return Err(Error::InvalidData(format!(
                    "kernel feature centre {j} is not finite"
                )));
            }
            scaling.scale(cj, &mut c[j * d..(j + 1) * d]);
        }
        Ok(KernelFeatures {
            kernel,
            scaling,
            centres: c,
            learn_centres,
        })
    }

    /// `m` centres on a regular grid over the box: m = per_dim^d, each
    /// dimension at the midpoints of `per_dim` equal cells.
    pub fn grid(
        kernel: FeatureKernel,
        per_dim: usize,
        learn_centres: bool,
        scaling: InputBox,
    ) -> Result<KernelFeatures> {
        let d = scaling.dim();
        if per_dim == 0 || per_dim.checked_pow(d as u32).is_none_or(|m| m > 4096) {
            return Err(Error::InvalidParameter {
                name: "kernel feature centres per dimension".into(),
                value: per_dim as f64,
                why: format!("must be >= 1 with at most 4096 centres in {d} dimensions"),
            });
        }
        let m = per_dim.pow(d as u32);
        let mut centres = Vec::with_capacity(m);
        for j in 0..m {
            let mut r = j;
            let mut u = vec![0.0; d];
            for ud in u.iter_mut() {
                let k = r % per_dim;
                r /= per_dim;
                *ud = -1.0 + (2.0 * k as f64 + 1.0) / per_dim as f64;
            }
            centres.push(scaling.unscale(&u));
        }
        KernelFeatures::new(kernel, &centres, learn_centres, scaling)
    }

    /// The feature kernel.
    pub fn kernel(&self) -> FeatureKernel {
        self.kernel
    }
    /// Whether centres are learnt.
    pub fn learns_centres(&self) -> bool {
        self.learn_centres
    }
    /// Number of centres m.
    pub fn n_centres(&self) -> usize {
        self.centres.len() / self.scaling.dim()
    }
    /// The scaling box.
    pub fn scaling(&self) -> &InputBox {
        &self.scaling
    }
    /// Centres in the inputs' own units.
    pub fn centres(&self) -> Vec<Vec<f64>> {
        let d = self.scaling.dim();
        self.centres
            .chunks(d)
            .map(|c| self.scaling.unscale(c))
            .collect()
    }
    /// Centres in scaled units, row-major m × d (the learnt parameters).
    pub fn scaled_centres(&self) -> &[f64] {
        &self.centres
    }
    /// Sets the centres in scaled units (row-major m × d).
    pub fn set_scaled_centres(&mut self, c: &[f64]) -> Result<()> {
        if c.len() != self.centres.len() {
            return Err(Error::Dimension {
                what: "scaled centres".into(),
                expected: self.centres.len(),
                got: c.len(),
            });
        }
        self.centres.copy_from_slice(c);
        Ok(())
    }

    /// φ(x) into `out` and, when `dphi` is given, ∂φ_j/∂c_{j,d} into
    /// `dphi[j*d + k]` (the derivative with respect to scaled centre coordinates).
    pub fn eval_with_centre_grad(&self, x: &[f64], out: &mut [f64], mut dphi: Option<&mut [f64]>) {
        let d = self.scaling.dim();
        let mut u = [0.0f64; 16];
        let mut uv;
        let u: &mut [f64] = if d <= 16 {
            &mut u[..d]
        } else {
            uv = vec![0.0; d];
            &mut uv
        };
        self.scaling.scale(x, u);
        for (j, o) in out.iter_mut().enumerate() {
            let c = &self.centres[j * d..(j + 1) * d];
            let r2: f64 = u.iter().zip(c).map(|(a, b)| (a - b) * (a - b)).sum();
            let (k, dk) = self.kernel.value_and_dr2(r2);
            *o = k;
            if let Some(g) = dphi.as_deref_mut() {
                for k2 in 0..d {
                    // d r2 / d c = −2 (u − c)
                    g[j * d + k2] = dk * (-2.0) * (u[k2] - c[k2]);
                }
            }
        }
    }
}

impl FeatureMap for KernelFeatures {
    fn dim(&self) -> usize {
        self.n_centres()
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> std::result::Result<(), crate::BoxError> {
        if x.len() != self.scaling.dim() || out.len() != self.n_centres() {
            return Err(format!(
                "kernel features: point of length {} (expected {}), output of length {} (expected {})",
                x.len(),
                self.scaling.dim(),
                out.len(),
                self.n_centres()
            )
            .into());
        }
        self.eval_with_centre_grad(x, out, None);
        Ok(())
    }
}

/// The feature map of a parametric noise model.
#[derive(Clone, Debug, PartialEq)]
pub enum Features {
    /// Polynomial features (fixed).
    Polynomial(PolyFeatures),
    /// Kernel features (centres fixed or learnt).
    Kernel(KernelFeatures),
    /// A user [`FeatureMap`] with `dim` features; its values at the data are
    /// supplied through [`crate::Data::with_features`] and at new points
    /// through the `*_with` prediction methods. Fixed (no gradient with
    /// respect to its internals).
    Custom {
        /// Number of features m.
        dim: usize,
    },
}

impl Features {
    /// Number of features m.
    pub fn dim(&self) -> usize {
        match self {
            Features::Polynomial(p) => p.dim(),
            Features::Kernel(k) => k.dim(),
            Features::Custom { dim } => *dim,
        }
    }

    /// Evaluates a built-in map; `Custom` needs the user's map and errors.
    pub fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<()> {
        match self {
            Features::Polynomial(p) => p.eval(x, out).map_err(|source| Error::FeatureMap {
                index: usize::MAX,
                source,
            }),
            Features::Kernel(k) => k.eval(x, out).map_err(|source| Error::FeatureMap {
                index: usize::MAX,
                source,
            }),
            Features::Custom { .. } => Err(Error::FeatureMapRequired(
                "use the *_with method and pass the FeatureMap".into(),
            )),
        }
    }

    /// Number of learnt feature parameters (centre coordinates).
    pub fn n_learnt(&self) -> usize {
        match self {
            Features::Kernel(k) if k.learns_centres() => k.scaled_centres().len(),
            _ => 0,
        }
    }
}

/// A deterministic farthest-point choice of `m` of `points` (at most all of
/// them), distances taken in `bx`'s scaled units: first the point nearest
/// the centroid, then each time the point farthest from those chosen. The
/// centres of kernel features then cover the data rather than its dense
/// parts.
pub fn farthest_points(points: &[Vec<f64>], m: usize, bx: &InputBox) -> Vec<Vec<f64>> {
    if points.is_empty() || m == 0 {
        return Vec::new();
    }
    let d = bx.dim();
    let scaled: Vec<Vec<f64>> = points
        .iter()
        .map(|p| {
            let mut u = vec![0.0; d];
            bx.scale(p, &mut u);
            u
        })
        .collect();
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let centroid: Vec<f64> = (0..d)
        .map(|k| scaled.iter().map(|u| u[k]).sum::<f64>() / scaled.len() as f64)
        .collect();
    let mut chosen = vec![(0..scaled.len())
        .min_by(|&i, &j| dist(&scaled[i], &centroid).total_cmp(&dist(&scaled[j], &centroid)))
        .unwrap_or(0)];
    while chosen.len() < m.min(scaled.len()) {
        let next = (0..scaled.len())
            .max_by(|&i, &j| {
                let di = chosen
                    .iter()
                    .map(|&c| dist(&scaled[i], &scaled[c]))
                    .fold(f64::INFINITY, f64::min);
                let dj = chosen
                    .iter()
                    .map(|&c| dist(&scaled[j], &scaled[c]))
                    .fold(f64::INFINITY, f64::min);
                di.total_cmp(&dj)
            })
            .unwrap_or(0);
        chosen.push(next);
    }
    chosen.iter().map(|&i| points[i].clone()).collect()
}

#[cfg(test)]
mod farthest_tests {
    use super::*;

    #[test]
    fn farthest_points_start_central_and_spread_out() {
        let pts: Vec<Vec<f64>> = [0.0, 0.1, 0.45, 0.5, 0.9, 1.0]
            .iter()
            .map(|&x| vec![x])
            .collect();
        let bx = InputBox::from_points(&pts).expect("box");
        let c = farthest_points(&pts, 3, &bx);
        assert_eq!(c, vec![vec![0.5], vec![1.0], vec![0.0]]);
        assert_eq!(farthest_points(&pts, 10, &bx).len(), 6);
        assert!(farthest_points(&[], 2, &bx).is_empty());
    }
}
