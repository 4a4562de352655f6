//! A small bounded L-BFGS minimiser (projected L-BFGS with a backtracking
//! Armijo search along the projected path), after Byrd, Lu, Nocedal & Zhu's
//! L-BFGS-B in spirit: variables at a bound whose gradient points outward
//! are frozen for the step, the quasi-Newton direction acts on the rest.
//!
//! Used for the GP hyperparameters and public for acquisition maximisers.
//! Bounds may be infinite. A non-finite objective value is treated as
//! "outside the domain" and the step is shortened.

/// Options of [`minimize`].
#[derive(Clone, Debug)]
pub struct LbfgsOptions {
    /// Number of stored correction pairs.
    pub memory: usize,
    /// Maximum iterations.
    pub max_iters: usize,
    /// Maximum objective evaluations (line search included).
    pub max_evals: usize,
    /// Stop when the projected gradient's max-norm is below this.
    pub gtol: f64,
    /// Stop when the relative decrease of f over an iteration is below this.
    pub ftol: f64,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        LbfgsOptions {
            memory: 8,
            max_iters: 200,
            max_evals: 1000,
            gtol: 1e-6,
            ftol: 1e-10,
        }
    }
}

/// Why [`minimize`] stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// Projected gradient below `gtol`.
    Gradient,
    /// Relative decrease below `ftol`.
    Decrease,
    /// Iteration or evaluation budget exhausted.
    Budget,
    /// The line search found no decrease (at a kink, a bound or noise level).
    LineSearch,
    /// The objective was not finite at the start point.
    BadStart,
}

/// Result of [`minimize`].
#[derive(Clone, Debug)]
pub struct LbfgsResult {
    /// Best point found (inside the bounds).
    pub x: Vec<f64>,
    /// f at `x`.
    pub f: f64,
    /// Iterations taken.
    pub iters: usize,
    /// Objective evaluations.
    pub evals: usize,
    /// Why it stopped.
    pub stop: Stop,
}

fn project(x: &mut [f64], lo: &[f64], hi: &[f64]) {
    for i in 0..x.len() {
        x[i] = x[i].max(lo[i]).min(hi[i]);
    }
}

fn proj_grad_norm(x: &[f64], g: &[f64], lo: &[f64], hi: &[f64]) -> f64 {
    let mut m: f64 = 0.0;
    for i in 0..x.len() {
        let pg = if g[i] > 0.0 {
            (x[i] - lo[i]).min(g[i])
        } else {
            (x[i] - hi[i]).max(g[i])
        };
        m = m.max(pg.abs());
    }
    m
}

/// The quasi-Newton memory of a run (correction pairs), so that a run
/// stopped by its budget can be continued by [`minimize_with_memory`]
/// without rebuilding its curvature estimate.
#[derive(Clone, Debug, Default)]
pub struct Memory {
    s_hist: Vec<Vec<f64>>,
    y_hist: Vec<Vec<f64>>,
    rho: Vec<f64>,
}

/// Minimises `fg(x, grad) -> f` (which writes ∇f into `grad`) over the box
/// `lo <= x <= hi`, starting from `x0` (projected into the box).
///
/// Panics never; lengths of `x0`, `lo`, `hi` must agree (shorter bounds are
/// treated as unbounded in the missing coordinates).
pub fn minimize<F>(fg: F, x0: &[f64], lo: &[f64], hi: &[f64], opts: &LbfgsOptions) -> LbfgsResult
where
    F: FnMut(&[f64], &mut [f64]) -> f64,
{
    minimize_with_memory(fg, x0, lo, hi, opts, &mut Memory::default())
}

/// [`minimize`] starting with (and updating) the correction pairs in
/// `memory`: pass the memory of an earlier run and its end point to
/// continue that run. Pairs of another dimension are discarded.
pub fn minimize_with_memory<F>(
    mut fg: F,
    x0: &[f64],
    lo: &[f64],
    hi: &[f64],
    opts: &LbfgsOptions,
    memory: &mut Memory,
) -> LbfgsResult
where
    F: FnMut(&[f64], &mut [f64]) -> f64,
{
    let n = x0.len();
    let lo: Vec<f64> = (0..n)
        .map(|i| lo.get(i).copied().unwrap_or(f64::NEG_INFINITY))
        .collect();
    let hi: Vec<f64> = (0..n)
        .map(|i| hi.get(i).copied().unwrap_or(f64::INFINITY))
        .collect();
    let mut x = x0.to_vec();
    project(&mut x, &lo, &hi);
    let mut g = vec![0.0; n];
    let mut f = fg(&x, &mut g);
    let mut evals = 1;
    if !f.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return LbfgsResult {
            x,
            f,
            iters: 0,
            evals,
            stop: Stop::BadStart,
        };
    }
    let m = opts.memory.max(1);
    let mut s_hist: Vec<Vec<f64>> = std::mem::take(&mut memory.s_hist);
    let mut y_hist: Vec<Vec<f64>> = std::mem::take(&mut memory.y_hist);
    let mut rho: Vec<f64> = std::mem::take(&mut memory.rho);
    if s_hist.iter().chain(&y_hist).any(|v| v.len() != n) || rho.len() != s_hist.len() {
        s_hist.clear();
        y_hist.clear();
        rho.clear();
    }
    while s_hist.len() > m {
        s_hist.remove(0);
        y_hist.remove(0);
        rho.remove(0);
    }
    let mut d = vec![0.0; n];
    let mut xt = vec![0.0; n];
    let mut gt = vec![0.0; n];
    let mut alpha_buf = vec![0.0; m];
    let mut free = vec![true; n];
    let mut iters = 0;
    let stop;
    loop {
        if proj_grad_norm(&x, &g, &lo, &hi) <= opts.gtol {
            stop = Stop::Gradient;
            break;
        }
        if iters >= opts.max_iters || evals >= opts.max_evals {
            stop = Stop::Budget;
            break;
        }
        iters += 1;
        // Active set: at a bound with the gradient pushing outward.
        for i in 0..n {
            free[i] = !((x[i] <= lo[i] && g[i] > 0.0) || (x[i] >= hi[i] && g[i] < 0.0));
        }
        // Two-loop recursion on the free variables.
        for i in 0..n {
            d[i] = if free[i] { -g[i] } else { 0.0 };
        }
        let k = s_hist.len();
        for j in (0..k).rev() {
            let a = rho[j] * dotm(&s_hist[j], &d, &free);
            alpha_buf[j] = a;
            axpym(-a, &y_hist[j], &mut d, &free);
        }
        if k > 0 {
            let yy = dotm(&y_hist[k - 1], &y_hist[k - 1], &free);
            let sy = dotm(&s_hist[k - 1], &y_hist[k - 1], &free);
            if yy > 0.0 && sy > 0.0 {
                let gamma = sy / yy;
                for v in d.iter_mut() {
                    *v *= gamma;
                }
            }
        }
        for j in 0..k {
            let b = rho[j] * dotm(&y_hist[j], &d, &free);
            axpym(alpha_buf[j] - b, &s_hist[j], &mut d, &free);
        }
        let mut gd: f64 = (0..n).map(|i| g[i] * d[i]).sum();
        if gd >= 0.0 || gd.is_nan() {
            // Not a descent direction: reset the memory, steepest descent.
            s_hist.clear();
            y_hist.clear();
            rho.clear();
            for i in 0..n {
                d[i] = if free[i] { -g[i] } else { 0.0 };
            }
            gd = (0..n).map(|i| g[i] * d[i]).sum();
        }
        // First iteration: a step of unit length in the max-norm.
        let mut t = if s_hist.is_empty() {
            let dn = d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if dn > 0.0 {
                (1.0 / dn).min(1.0)
            } else {
                1.0
            }
        } else {
            1.0
        };
        let mut accepted = false;
        let mut ft = f;
        for _ in 0..40 {
            for i in 0..n {
                xt[i] = x[i] + t * d[i];
            }
            project(&mut xt, &lo, &hi);
            ft = fg(&xt, &mut gt);
            evals += 1;
            let dec: f64 = (0..n).map(|i| g[i] * (xt[i] - x[i])).sum();
            if ft.is_finite()
                && gt.iter().all(|v| v.is_finite())
                && ft <= f + 1e-4 * dec.min(0.0)
                && dec < 0.0
            {
                accepted = true;
                break;
            }
            if evals >= opts.max_evals {
                break;
            }
            t *= if ft.is_finite() { 0.5 } else { 0.1 };
        }
        let _ = gd;
        if !accepted {
            stop = Stop::LineSearch;
            break;
        }
        // Update the memory.
        let s: Vec<f64> = (0..n).map(|i| xt[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| gt[i] - g[i]).collect();
        let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
        let ss: f64 = s.iter().map(|a| a * a).sum();
        let yy: f64 = y.iter().map(|a| a * a).sum();
        if sy > 1e-12 * (ss * yy).sqrt() && sy > 0.0 {
            if s_hist.len() == m {
                s_hist.remove(0);
                y_hist.remove(0);
                rho.remove(0);
            }
            s_hist.push(s);
            y_hist.push(y);
            rho.push(1.0 / sy);
        }
        let rel = (f - ft) / f.abs().max(ft.abs()).max(1.0);
        x.copy_from_slice(&xt);
        g.copy_from_slice(&gt);
        f = ft;
        if rel <= opts.ftol {
            stop = Stop::Decrease;
            break;
        }
    }
    *memory = Memory {
        s_hist,
        y_hist,
        rho,
    };
    LbfgsResult {
        x,
        f,
        iters,
        evals,
        stop,
    }
}

#[inline]
fn dotm(a: &[f64], b: &[f64], mask: &[bool]) -> f64 {
    let mut s = 0.0;
    for i in 0..a.len() {
        if mask[i] {
            s += a[i] * b[i];
        }
    }
    s
}

#[inline]
fn axpym(a: f64, x: &[f64], y: &mut [f64], mask: &[bool]) {
    for i in 0..x.len() {
        if mask[i] {
            y[i] += a * x[i];
        }
    }
}
