//! The learning problem: log marginal likelihood (Rasmussen & Williams
//! eq. 2.30) of y ~ N(m, K + Σ_ν) and its analytic gradient
//! ∂L/∂θ = ½ tr((ααᵀ − (K+Σ)⁻¹) ∂(K+Σ)/∂θ) (eq. 5.9), in standardised
//! output units, over the parameter vector
//! `[kernel ln-params…, noise params…]` with noise params
//! `[ln σ_n]` or `[ln z, β…, ln ζ, centres…]`.

use crate::chol;
use crate::error::{Error, Result};
use crate::features::{Features, KernelFeatures};
use crate::input_warp::InputWarp;
use crate::kernel::Kernel;
use crate::noise::NoiseModel;

/// Largest relative diagonal jitter (relative to the mean diagonal).
pub(crate) const MAX_JITTER: f64 = 1e-4;

/// Factorises `k` (column-major, lower triangle) in `l`, escalating the
/// diagonal jitter 0, 1e-10, 1e-9, … 1e-4 (relative). Returns the jitter used.
pub(crate) fn factor_with_jitter(k: &[f64], n: usize, l: &mut Vec<f64>) -> Result<f64> {
    let mean_diag = (0..n).map(|i| k[i * n + i]).sum::<f64>() / n as f64;
    if !mean_diag.is_finite() || mean_diag <= 0.0 {
        return Err(Error::NotPositiveDefinite { jitter: 0.0, n });
    }
    let mut rel = 0.0;
    loop {
        l.clear();
        l.extend_from_slice(k);
        if rel > 0.0 {
            for i in 0..n {
                l[i * n + i] += rel * mean_diag;
            }
        }
        if chol::factor(l, n) {
            return Ok(rel);
        }
        rel = if rel == 0.0 { 1e-10 } else { rel * 10.0 };
        if rel > MAX_JITTER * 1.0001 {
            return Err(Error::NotPositiveDefinite {
                jitter: MAX_JITTER,
                n,
            });
        }
    }
}

/// Gaussian prior N(mean, sd²) per entry of the parameter vector, except
/// for an optional group (the β's) that shares one scale.
#[derive(Clone, Debug)]
pub(crate) struct PriorVec {
    pub mean: Vec<f64>,
    pub sd: Vec<f64>,
    pub group: Option<SharedScale>,
}

/// β_k | τ² ~ N(0, τ²), τ² ~ InvGamma(a, b), τ integrated out: the β's of
/// one model share a scale, so one strong β does not license the others.
/// The marginal is a multivariate Student-t with 2a degrees of freedom:
/// log p(β) = −(a + m/2)·ln(1 + |β|²/(2b)) + const.
#[derive(Clone, Debug)]
pub(crate) struct SharedScale {
    pub start: usize,
    pub len: usize,
    pub shape: f64,
    pub scale: f64,
}

impl SharedScale {
    fn log_density(&self, beta: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let (a, b, m) = (self.shape, self.scale, self.len as f64);
        let r2: f64 = beta.iter().map(|v| v * v).sum();
        let t = 1.0 + r2 / (2.0 * b);
        // Normalising constant of the multivariate t (θ-free, kept so the
        // log prior is a density).
        let c =
            ln_gamma(a + 0.5 * m) - ln_gamma(a) - 0.5 * m * (2.0 * std::f64::consts::PI * b).ln();
        if let Some(g) = grad {
            for (gk, v) in g.iter_mut().zip(beta) {
                *gk += -(a + 0.5 * m) * (v / b) / t;
            }
        }
        c - (a + 0.5 * m) * t.ln()
    }
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; |error| < 1e-13).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

impl PriorVec {
    pub fn log_density(&self, theta: &[f64], mut grad: Option<&mut [f64]>) -> f64 {
        let mut lp = 0.0;
        let c = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let grouped = |i: usize| {
            self.group
                .as_ref()
                .is_some_and(|g| i >= g.start && i < g.start + g.len)
        };
        for i in 0..theta.len() {
            if grouped(i) {
                continue;
            }
            let z = (theta[i] - self.mean[i]) / self.sd[i];
            lp += -0.5 * z * z - self.sd[i].ln() - c;
            if let Some(g) = grad.as_deref_mut() {
                g[i] += -(theta[i] - self.mean[i]) / (self.sd[i] * self.sd[i]);
            }
        }
        if let Some(sh) = &self.group {
            let r = sh.start..sh.start + sh.len;
            lp += sh.log_density(&theta[r.clone()], grad.map(|g| &mut g[r]));
        }
        lp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_known_values() {
        // Γ(1) = Γ(2) = 1, Γ(1/2) = √π, Γ(5) = 24, Γ(7.5) = 1871.25431…
        assert!(ln_gamma(1.0).abs() < 1e-13);
        assert!(ln_gamma(2.0).abs() < 1e-13);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(7.5) - 1_871.254_305_797_788_6_f64.ln()).abs() < 1e-12);
    }

    /// The shared-scale prior integrates to one (numerically, m = 1, 2).
    #[test]
    fn shared_scale_prior_is_a_density() {
        let sh = |len| SharedScale {
            start: 0,
            len,
            shape: 1.5,
            scale: 0.4,
        };
        let h = 0.01;
        let one: f64 = (-4000..=4000)
            .map(|k| (sh(1).log_density(&[k as f64 * h], None)).exp() * h)
            .sum();
        assert!((one - 1.0).abs() < 2e-3, "{one}");
        let h = 0.04;
        let mut two = 0.0;
        for i in -500..=500 {
            for j in -500..=500 {
                two += sh(2).log_density(&[i as f64 * h, j as f64 * h], None).exp() * h * h;
            }
        }
        assert!((two - 1.0).abs() < 1e-2, "{two}");
    }

    #[test]
    fn shared_scale_gradient_matches_differences() {
        let sh = SharedScale {
            start: 0,
            len: 3,
            shape: 1.0,
            scale: 0.5,
        };
        let b = [0.3, -1.2, 2.0];
        let mut g = [0.0; 3];
        sh.log_density(&b, Some(&mut g));
        for k in 0..3 {
            let (mut p, mut m) = (b, b);
            p[k] += 1e-6;
            m[k] -= 1e-6;
            let fd = (sh.log_density(&p, None) - sh.log_density(&m, None)) / 2e-6;
            assert!((fd - g[k]).abs() < 1e-7, "{k}: {fd} vs {}", g[k]);
        }
    }
}

/// The noise part of a problem: fixed features or learnt centres.
#[derive(Clone, Debug)]
pub(crate) enum NoiseKind {
    Homo,
    /// Features fixed: φ row-major n × m.
    Fixed {
        m: usize,
        phi: Vec<f64>,
    },
    /// Kernel features with learnt centres (template).
    Learnt {
        feats: KernelFeatures,
    },
}

/// A likelihood problem in standardised units (borrowed inputs).
pub(crate) struct Problem<'a> {
    pub n: usize,
    pub d: usize,
    pub x: &'a [f64],
    pub y: Vec<f64>,
    pub inv_counts: Vec<f64>,
    /// Per point (c_i − 1, S_i): the replicates' degrees of freedom and
    /// within-point sum of squares (standardised units), when known.
    pub within: Option<Vec<(f64, f64)>>,
    pub kernel: Kernel,
    pub noise: NoiseKind,
    pub nk: usize,
    pub nn: usize,
    /// Input-warp parameters (2d, after the noise's; 0 without a warp):
    /// the kernel then sees w(x), the noise features x itself.
    pub nw: usize,
    pub prior: Option<PriorVec>,
}

/// Reusable buffers of one evaluation thread.
#[derive(Default)]
pub(crate) struct Workspace {
    pub k: Vec<f64>,
    pub l: Vec<f64>,
    pub kinv: Vec<f64>,
    pub linv: Vec<f64>,
    pub alpha: Vec<f64>,
    pub sig: Vec<f64>,
    pub dsig: Vec<f64>,
    pub phi: Vec<f64>,
    pub dphi: Vec<f64>,
    pub kg: Vec<f64>,
    /// Warped inputs (n × d) and ∂w/∂ln a, ∂w/∂ln b of each entry.
    pub xw: Vec<f64>,
    pub dwa: Vec<f64>,
    pub dwb: Vec<f64>,
    pub gx: Vec<f64>,
    /// Relative jitter of the last factorisation.
    pub jitter: f64,
}

/// Number of noise parameters for a noise kind.
pub(crate) fn n_noise_params(noise: &NoiseKind) -> usize {
    match noise {
        NoiseKind::Homo => 1,
        NoiseKind::Fixed { m, .. } => m + 2,
        NoiseKind::Learnt { feats } => {
            let m = feats.n_centres();
            m + 2 + feats.scaled_centres().len()
        }
    }
}

/// Writes the noise parameter vector of a model.
pub(crate) fn noise_params(model: &NoiseModel) -> Vec<f64> {
    match model {
        NoiseModel::Homoscedastic { sigma } => vec![sigma.ln()],
        NoiseModel::Parametric {
            z,
            beta,
            zeta,
            features,
        } => {
            let mut v = vec![z.ln()];
            v.extend_from_slice(beta);
            v.push(zeta.max(1e-300).ln());
            if let Features::Kernel(k) = features {
                if k.learns_centres() {
                    v.extend_from_slice(k.scaled_centres());
                }
            }
            v
        }
    }
}

/// Builds a noise model from a parameter vector and a template.
pub(crate) fn noise_from_params(template: &NoiseModel, p: &[f64]) -> Result<NoiseModel> {
    Ok(match template {
        NoiseModel::Homoscedastic { .. } => NoiseModel::Homoscedastic { sigma: p[0].exp() },
        NoiseModel::Parametric { features, .. } => {
            let m = features.dim();
            let mut features = features.clone();
            if let Features::Kernel(k) = &mut features {
                if k.learns_centres() {
                    k.set_scaled_centres(&p[m + 2..])?;
                }
            }
            NoiseModel::Parametric {
                z: p[0].exp(),
                beta: p[1..1 + m].to_vec(),
                zeta: p[m + 1].exp(),
                features,
            }
        }
    })
}

impl<'a> Problem<'a> {
    /// The replicates' term: per point −(c_i − 1)·ln σ_i − S_i / (2σ_i²)
    /// − (c_i − 1)/2 · ln 2π − ½ ln c_i. With the GP term of the means
    /// (noise σ_i²/c_i) this is exactly the likelihood of every replicate
    /// as its own row (the ½ ln c_i is the Jacobian from the c_i returns
    /// to their mean and deviations); only the first two depend on θ.
    /// Gradient into `grad` (noise part, added).
    fn within_term(&self, ws: &Workspace, grad: Option<&mut [f64]>) -> f64 {
        let Some(w) = &self.within else { return 0.0 };
        let ln2pi = (2.0 * std::f64::consts::PI).ln();
        let mut v = 0.0;
        for (i, &(k, ss)) in w.iter().enumerate() {
            if k > 0.0 {
                let s = ws.sig[i];
                v += -k * s.ln() - 0.5 * ss / (s * s) - 0.5 * k * ln2pi - 0.5 * (k + 1.0).ln();
            }
        }
        if let Some(g) = grad {
            let nn = self.nn;
            for (i, &(k, ss)) in w.iter().enumerate() {
                if k > 0.0 {
                    let s = ws.sig[i];
                    let c = -k / s + ss / (s * s * s);
                    let row = &ws.dsig[i * nn..(i + 1) * nn];
                    for q in 0..nn {
                        g[q] += c * row[q];
                    }
                }
            }
        }
        v
    }

    /// Total number of parameters.
    pub fn n_params(&self) -> usize {
        self.nk + self.nn + self.nw
    }

    /// σ_i per point and, if `grad`, ∂σ_i/∂θ_noise (row-major n × nn) in ws.dsig.
    pub fn noise_sigma(&self, p: &[f64], ws: &mut Workspace, grad: bool) {
        let n = self.n;
        let nn = self.nn;
        ws.sig.resize(n, 0.0);
        if grad {
            ws.dsig.clear();
            ws.dsig.resize(n * nn, 0.0);
        }
        match &self.noise {
            NoiseKind::Homo => {
                let s = p[0].exp();
                ws.sig.iter_mut().for_each(|v| *v = s);
                if grad {
                    ws.dsig.iter_mut().for_each(|v| *v = s);
                }
            }
            NoiseKind::Fixed { m, phi } => {
                let m = *m;
                let z = p[0].exp();
                let beta = &p[1..1 + m];
                let zeta = p[1 + m].exp();
                for i in 0..n {
                    let f = &phi[i * m..(i + 1) * m];
                    let s: f64 = beta.iter().zip(f).map(|(b, q)| b * q).sum();
                    let a = z * s.exp();
                    ws.sig[i] = a + zeta;
                    if grad {
                        let row = &mut ws.dsig[i * nn..(i + 1) * nn];
                        row[0] = a;
                        for k in 0..m {
                            row[1 + k] = a * f[k];
                        }
                        row[1 + m] = zeta;
                    }
                }
            }
            NoiseKind::Learnt { feats } => {
                let m = feats.n_centres();
                let d = self.d;
                let mut f = feats.clone();
                // Centres in the parameter vector; values checked by bounds.
                let _ = f.set_scaled_centres(&p[m + 2..]);
                let z = p[0].exp();
                let beta = &p[1..1 + m];
                let zeta = p[1 + m].exp();
                ws.phi.resize(m, 0.0);
                ws.dphi.resize(m * d, 0.0);
                for i in 0..n {
                    let xi = &self.x[i * d..(i + 1) * d];
                    f.eval_with_centre_grad(
                        xi,
                        &mut ws.phi,
                        if grad { Some(&mut ws.dphi) } else { None },
                    );
                    let s: f64 = beta.iter().zip(&ws.phi).map(|(b, q)| b * q).sum();
                    let a = z * s.exp();
                    ws.sig[i] = a + zeta;
                    if grad {
                        let row = &mut ws.dsig[i * nn..(i + 1) * nn];
                        row[0] = a;
                        for k in 0..m {
                            row[1 + k] = a * ws.phi[k];
                        }
                        row[1 + m] = zeta;
                        for j in 0..m {
                            for k in 0..d {
                                row[m + 2 + j * d + k] = a * beta[j] * ws.dphi[j * d + k];
                            }
                        }
                    }
                }
            }
        }
    }

    /// Log marginal likelihood (+ log prior when set) at θ; gradient into
    /// `grad` when given. Errors only when K + Σ cannot be factorised.
    pub fn eval(&self, theta: &[f64], grad: Option<&mut [f64]>, ws: &mut Workspace) -> Result<f64> {
        let n = self.n;
        let d = self.d;
        let mut kern = self.kernel.clone();
        kern.set_log_params(&theta[..self.nk])?;
        let want = grad.is_some();
        let (nk, nn, nw) = (self.nk, self.nn, self.nw);
        self.noise_sigma(&theta[nk..nk + nn], ws, want);
        // The kernel's inputs: x, or w(x) with an input warp.
        let mut xw = std::mem::take(&mut ws.xw);
        if nw > 0 {
            let warp = InputWarp::from_log_params(&theta[nk + nn..nk + nn + nw]);
            xw.resize(n * d, 0.0);
            ws.dwa.resize(n * d, 0.0);
            ws.dwb.resize(n * d, 0.0);
            for i in 0..n {
                let r = i * d..(i + 1) * d;
                warp.apply_with_param_grad(
                    &self.x[r.clone()],
                    &mut xw[r.clone()],
                    &mut ws.dwa[r.clone()],
                    &mut ws.dwb[r],
                );
            }
        }
        let xs: &[f64] = if nw > 0 { &xw } else { self.x };
        // K + Σ, lower triangle, column-major.
        ws.k.resize(n * n, 0.0);
        for j in 0..n {
            let xj = &xs[j * d..(j + 1) * d];
            for i in j..n {
                let xi = &xs[i * d..(i + 1) * d];
                ws.k[j * n + i] = kern.eval(xi, xj);
            }
            ws.k[j * n + j] += ws.sig[j] * ws.sig[j] * self.inv_counts[j];
        }
        let mut l = std::mem::take(&mut ws.l);
        let r = factor_with_jitter(&ws.k, n, &mut l);
        ws.l = l;
        ws.jitter = match r {
            Ok(j) => j,
            Err(e) => {
                ws.xw = xw;
                return Err(e);
            }
        };
        ws.alpha.clear();
        ws.alpha.extend_from_slice(&self.y);
        chol::solve_l(&ws.l, n, &mut ws.alpha);
        let quad: f64 = ws.alpha.iter().map(|v| v * v).sum();
        chol::solve_lt(&ws.l, n, &mut ws.alpha);
        let logdet: f64 = (0..n).map(|i| ws.l[i * n + i].ln()).sum();
        let mut lml = -0.5 * quad - logdet - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
        if let Some(g) = grad {
            g.iter_mut().for_each(|v| *v = 0.0);
            chol::inverse_lower(&ws.l, n, &mut ws.linv, &mut ws.kinv);
            ws.kg.resize(nk, 0.0);
            ws.gx.resize(d, 0.0);
            let mut kg = std::mem::take(&mut ws.kg);
            let mut gx = std::mem::take(&mut ws.gx);
            let kv = kern.variance();
            let wbase = nk + nn;
            for j in 0..n {
                let xj = &xs[j * d..(j + 1) * d];
                let aj = ws.alpha[j];
                for i in j..n {
                    let xi = &xs[i * d..(i + 1) * d];
                    let w = ws.alpha[i] * aj - ws.kinv[j * n + i];
                    // off-diagonal pairs count twice in the trace; ½ cancels it
                    let wt = if i == j { 0.5 * w } else { w };
                    // ws.k holds k(x_i, x_j) below the diagonal (the
                    // diagonal also carries the noise, and k(x, x) = σ_f²).
                    let kij = if i == j { kv } else { ws.k[j * n + i] };
                    kern.grad_params_from_value(xi, xj, kij, &mut kg);
                    for q in 0..nk {
                        g[q] += wt * kg[q];
                    }
                    if nw > 0 && i != j {
                        // Stationary k: ∂k/∂w_j = −∂k/∂w_i, so
                        // ∂K_ij/∂θ = ∂k/∂w_i · (∂w_i/∂θ − ∂w_j/∂θ).
                        kern.eval_grad_x(xi, xj, &mut gx);
                        for q in 0..d {
                            let c = wt * gx[q];
                            g[wbase + q] += c * (ws.dwa[i * d + q] - ws.dwa[j * d + q]);
                            g[wbase + d + q] += c * (ws.dwb[i * d + q] - ws.dwb[j * d + q]);
                        }
                    }
                }
            }
            ws.kg = kg;
            ws.gx = gx;
            for i in 0..n {
                let w = ws.alpha[i] * ws.alpha[i] - ws.kinv[i * n + i];
                // ∂Σ_ii = 2 σ_i ∂σ_i / c_i
                let c = 0.5 * w * 2.0 * ws.sig[i] * self.inv_counts[i];
                let row = &ws.dsig[i * nn..(i + 1) * nn];
                for q in 0..nn {
                    g[nk + q] += c * row[q];
                }
            }
            lml += self.within_term(ws, Some(&mut g[nk..nk + nn]));
            if let Some(p) = &self.prior {
                lml += p.log_density(theta, Some(g));
            }
        } else {
            lml += self.within_term(ws, None);
            if let Some(p) = &self.prior {
                lml += p.log_density(theta, None);
            }
        }
        ws.xw = xw;
        Ok(lml)
    }

    /// Gaussian log likelihood of residuals r_i ~ N(0, σ_ν(x_i)²/c_i) over
    /// the noise parameters only (two-stage regression, stage 2).
    pub fn residual_loglik(
        &self,
        r: &[f64],
        p: &[f64],
        grad: Option<&mut [f64]>,
        ws: &mut Workspace,
    ) -> f64 {
        let want = grad.is_some();
        self.noise_sigma(p, ws, want);
        let nn = self.nn;
        let mut ll = 0.0;
        let c0 = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let mut gbuf = grad;
        if let Some(g) = gbuf.as_deref_mut() {
            g.iter_mut().for_each(|v| *v = 0.0);
        }
        for i in 0..self.n {
            let v = ws.sig[i] * ws.sig[i] * self.inv_counts[i];
            ll += -0.5 * v.ln() - 0.5 * r[i] * r[i] / v - c0;
            if let Some(g) = gbuf.as_deref_mut() {
                let dv = 0.5 / v - 0.5 * r[i] * r[i] / (v * v);
                // ∂v = 2 σ ∂σ / c
                let c = -dv * 2.0 * ws.sig[i] * self.inv_counts[i];
                let row = &ws.dsig[i * nn..(i + 1) * nn];
                for q in 0..nn {
                    g[q] += c * row[q];
                }
            }
        }
        ll + self.within_term(ws, gbuf)
    }
}
