//! The MPPI controller of the paper's §III-B.

use crate::cost::{Cost, CostBatch};
use crate::dynamics::Dynamics;
use crate::error::{MppiError, Result};
use crate::noise::Noise;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What is appended to the nominal sequence after the shift.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tail {
    /// Append a zero action (the paper: "start as 0").
    #[default]
    Zero,
    /// Repeat the last action of the sequence.
    RepeatLast,
}

/// MPPI settings as a user gives them; [`MppiParams::validate`] turns them
/// into [`ValidParams`] the control loop trusts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MppiParams {
    /// Temperature λ > 0.
    pub lambda: f64,
    /// Control-noise standard deviation σ_ε, one per action dimension, or a
    /// single value used for all.
    pub sigma: Vec<f64>,
    /// Horizon T ≥ 1.
    pub horizon: usize,
    /// Number of rollouts M ≥ 1.
    pub rollouts: usize,
    /// Lower action bounds (one per action dimension), if any.
    pub action_lo: Option<Vec<f64>>,
    /// Upper action bounds, if any.
    pub action_hi: Option<Vec<f64>>,
    /// What to append after shifting.
    pub tail: Tail,
}

/// Parameters checked against an action dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidParams {
    lambda: f64,
    sigma: Vec<f64>,
    horizon: usize,
    rollouts: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    tail: Tail,
}

impl ValidParams {
    /// Temperature λ.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }
    /// σ_ε per action dimension.
    pub fn sigma(&self) -> &[f64] {
        &self.sigma
    }
    /// Horizon T.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// Rollouts M.
    pub fn rollouts(&self) -> usize {
        self.rollouts
    }
    /// Action dimension.
    pub fn action_dim(&self) -> usize {
        self.sigma.len()
    }
}

fn check_positive(name: &'static str, v: f64) -> Result<()> {
    if !v.is_finite() || v <= 0.0 {
        return Err(MppiError::InvalidParam {
            name,
            reason: format!("must be a finite number > 0, got {v}"),
        });
    }
    Ok(())
}

fn check_sigma(sigma: &[f64], nu: usize) -> Result<Vec<f64>> {
    let sigma = match sigma.len() {
        1 => vec![sigma[0]; nu],
        n if n == nu => sigma.to_vec(),
        n => {
            return Err(MppiError::Dim {
                what: "sigma (one per action dimension, or one)",
                expected: nu,
                got: n,
            })
        }
    };
    for &s in &sigma {
        check_positive("sigma", s)?;
    }
    Ok(sigma)
}

impl MppiParams {
    /// Parameters with the bounds and tail left empty.
    pub fn new(lambda: f64, sigma: Vec<f64>, horizon: usize, rollouts: usize) -> Self {
        Self {
            lambda,
            sigma,
            horizon,
            rollouts,
            action_lo: None,
            action_hi: None,
            tail: Tail::Zero,
        }
    }

    /// Sets the action bounds.
    pub fn with_bounds(mut self, lo: Vec<f64>, hi: Vec<f64>) -> Self {
        self.action_lo = Some(lo);
        self.action_hi = Some(hi);
        self
    }

    /// Checks every field for an action dimension `nu`.
    pub fn validate(&self, nu: usize) -> Result<ValidParams> {
        if nu == 0 {
            return Err(MppiError::InvalidParam {
                name: "action_dim",
                reason: "must be ≥ 1".into(),
            });
        }
        check_positive("lambda", self.lambda)?;
        let sigma = check_sigma(&self.sigma, nu)?;
        if self.horizon == 0 {
            return Err(MppiError::InvalidParam {
                name: "horizon",
                reason: "must be ≥ 1".into(),
            });
        }
        if self.rollouts == 0 {
            return Err(MppiError::InvalidParam {
                name: "rollouts",
                reason: "must be ≥ 1".into(),
            });
        }
        let bound = |b: &Option<Vec<f64>>, fill: f64, what: &'static str| -> Result<Vec<f64>> {
            match b {
                None => Ok(vec![fill; nu]),
                Some(v) if v.len() != nu => Err(MppiError::Dim {
                    what,
                    expected: nu,
                    got: v.len(),
                }),
                Some(v) if v.iter().any(|x| x.is_nan()) => Err(MppiError::InvalidParam {
                    name: what,
                    reason: "contains NaN".into(),
                }),
                Some(v) => Ok(v.clone()),
            }
        };
        let lo = bound(&self.action_lo, f64::NEG_INFINITY, "action_lo")?;
        let hi = bound(&self.action_hi, f64::INFINITY, "action_hi")?;
        if let Some(d) = (0..nu).find(|&d| lo[d] >= hi[d]) {
            return Err(MppiError::InvalidParam {
                name: "action bounds",
                reason: format!(
                    "dimension {d}: lower {} is not below upper {}",
                    lo[d], hi[d]
                ),
            });
        }
        Ok(ValidParams {
            lambda: self.lambda,
            sigma,
            horizon: self.horizon,
            rollouts: self.rollouts,
            lo,
            hi,
            tail: self.tail,
        })
    }
}

/// Below this many predicted states a step runs on the calling thread:
/// handing work to the pool costs more than it saves.
const PARALLEL_STATES: usize = 4096;

/// Doubles of per-rollout data (noise, controls, observations, costs) a
/// block aims at: well inside a core's L2, so that sampling, rolling out and
/// costing a block touch memory that is still in cache.
const BLOCK_DOUBLES: usize = 16 * 1024;

/// Rollouts per block of the weighted update Σ w ε (fixed, so that the sum
/// is added up in the same order on any number of threads).
const UPDATE_BLOCK: usize = 64;

/// The MPPI controller: nominal sequence a*, noise, weights.
///
/// The noise of rollout j at control step n is a function of (episode seed,
/// n, j) alone (see `noise.rs`), each rollout is rolled out and costed on
/// its own, and every sum over rollouts is taken in a fixed block order, so
/// the chosen actions are bit-identical for a seed whatever the thread count.
#[derive(Debug, Clone)]
pub struct Mppi {
    p: ValidParams,
    seed: u64,
    noise: Noise,
    step_count: u64,
    a_star: Vec<f64>,
    eps: Vec<f64>,
    controls: Vec<f64>,
    obs: Vec<f64>,
    running: Vec<f64>,
    /// Σₜ of each rollout's running costs.
    sums: Vec<f64>,
    terminal: Vec<f64>,
    last: Vec<f64>,
    total: Vec<f64>,
    weights: Vec<f64>,
    action: Vec<f64>,
}

/// One block of rollouts: disjoint slices of the controller's buffers.
struct Block<'a> {
    first: usize,
    eps: &'a mut [f64],
    controls: &'a mut [f64],
    obs: &'a mut [f64],
    running: &'a mut [f64],
    sums: &'a mut [f64],
    terminal: &'a mut [f64],
    last: &'a mut [f64],
    total: &'a mut [f64],
}

/// What a step needs to read while it fills the blocks.
struct Shared<'a> {
    a_star: &'a [f64],
    sigma: &'a [f64],
    lo: &'a [f64],
    hi: &'a [f64],
    /// λ/σ_d², the control-cost factor per action dimension.
    ctrl_w: &'a [f64],
    horizon: usize,
    nu: usize,
    no: usize,
}

impl Mppi {
    /// A controller with a zero nominal sequence.
    pub fn new(p: ValidParams, seed: u64) -> Self {
        let nu = p.action_dim();
        let mut c = Self {
            a_star: vec![0.0; p.horizon * nu],
            p,
            seed,
            noise: Noise::new(seed),
            step_count: 0,
            eps: Vec::new(),
            controls: Vec::new(),
            obs: Vec::new(),
            running: Vec::new(),
            sums: Vec::new(),
            terminal: Vec::new(),
            last: Vec::new(),
            total: Vec::new(),
            weights: Vec::new(),
            action: vec![0.0; nu],
        };
        c.resize();
        c
    }

    fn resize(&mut self) {
        let (m, t, nu) = (self.p.rollouts, self.p.horizon, self.p.action_dim());
        self.a_star.resize(t * nu, 0.0);
        self.eps.resize(m * t * nu, 0.0);
        self.controls.resize(m * t * nu, 0.0);
        self.running.resize(m * t, 0.0);
        self.sums.resize(m, 0.0);
        self.terminal.resize(m, 0.0);
        self.total.resize(m, 0.0);
        self.weights.resize(m, 0.0);
    }

    /// The validated parameters in force.
    pub fn params(&self) -> &ValidParams {
        &self.p
    }

    /// Starts a new episode: zero nominal sequence, new seed.
    pub fn reset(&mut self, seed: u64) {
        self.seed = seed;
        self.noise = Noise::new(seed);
        self.step_count = 0;
        self.a_star.iter_mut().for_each(|a| *a = 0.0);
    }

    /// Changes λ and σ_ε (between episodes, or at any step). Both the noise
    /// sampler and the weights read them from here, so a change reaches both.
    pub fn set_lambda_sigma(&mut self, lambda: f64, sigma: &[f64]) -> Result<()> {
        check_positive("lambda", lambda)?;
        let sigma = check_sigma(sigma, self.p.action_dim())?;
        self.p.lambda = lambda;
        self.p.sigma = sigma;
        Ok(())
    }

    /// Replaces all parameters; the nominal sequence is kept where the new
    /// horizon overlaps it.
    pub fn set_params(&mut self, p: ValidParams) -> Result<()> {
        if p.action_dim() != self.p.action_dim() {
            return Err(MppiError::Dim {
                what: "action dimension",
                expected: self.p.action_dim(),
                got: p.action_dim(),
            });
        }
        self.p = p;
        self.resize();
        Ok(())
    }

    /// The nominal control sequence a*, `horizon × action_dim`.
    pub fn nominal(&self) -> &[f64] {
        &self.a_star
    }
    /// The (clamped) noise of the last step, `rollouts × horizon × action_dim`.
    pub fn last_noise(&self) -> &[f64] {
        &self.eps
    }
    /// The clamped perturbed controls v of the last step,
    /// `rollouts × horizon × action_dim`.
    pub fn last_controls(&self) -> &[f64] {
        &self.controls
    }
    /// The normalised weights of the last step.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }
    /// The total cost S_j = C_j + (λ/σ²)Σ a*·v of each rollout at the last step.
    pub fn rollout_costs(&self) -> &[f64] {
        &self.total
    }
    /// Predicted observations of the last step, `rollouts × horizon × obs_dim`.
    pub fn predicted(&self) -> &[f64] {
        &self.obs
    }

    /// One control step from `state`: sample, roll out, weigh, update, shift.
    /// Returns the action to apply.
    ///
    /// With a local model ([`Dynamics::block_rollout`]) and a thread-safe
    /// cost ([`Cost::as_sync`]), sampling, rollout and cost run fused, block
    /// by block of rollouts; otherwise the model and the cost each see the
    /// whole batch in one call.
    pub fn step(
        &mut self,
        state: &[f64],
        dynamics: &dyn Dynamics,
        cost: &dyn Cost,
    ) -> Result<&[f64]> {
        let (m, t, nu) = (self.p.rollouts, self.p.horizon, self.p.action_dim());
        if dynamics.action_dim() != nu {
            return Err(MppiError::Dim {
                what: "model action dimension",
                expected: nu,
                got: dynamics.action_dim(),
            });
        }
        if state.len() != dynamics.state_dim() {
            return Err(MppiError::Dim {
                what: "state",
                expected: dynamics.state_dim(),
                got: state.len(),
            });
        }
        if let Some(i) = state.iter().position(|x| !x.is_finite()) {
            return Err(MppiError::InvalidParam {
                name: "state",
                reason: format!("entry {i} is {}", state[i]),
            });
        }
        let no = dynamics.obs_dim();
        let local = dynamics.block_rollout();
        if local.is_some() && no != dynamics.state_dim() {
            return Err(MppiError::Dim {
                what: "observation of a local model (its state)",
                expected: dynamics.state_dim(),
                got: no,
            });
        }
        self.obs.resize(m * t * no, 0.0);
        self.last.resize(m * no, 0.0);
        let fused_cost = local.and(cost.as_sync());
        // A built-in task cost or a program is added up inside a built-in
        // model's rollout where the model has that pass (the same bits).
        let row_cost = fused_cost.and_then(|c| c.row_cost());
        let lambda = self.p.lambda;
        let ctrl_w: Vec<f64> = self.p.sigma.iter().map(|s| lambda / (s * s)).collect();
        let parallel = m * t >= PARALLEL_STATES && rayon::current_num_threads() > 1;
        // Rows per block: a multiple of 8 (two groups of four lanes).
        let per_row = t * (2 * nu + no + 1) + no + 2;
        let rows = ((BLOCK_DOUBLES / per_row.max(1)) / 8 * 8).clamp(8, 256);
        let (noise, step) = (&self.noise, self.step_count);
        {
            let sh = Shared {
                a_star: &self.a_star,
                sigma: &self.p.sigma,
                lo: &self.p.lo,
                hi: &self.p.hi,
                ctrl_w: &ctrl_w,
                horizon: t,
                nu,
                no,
            };
            let blocks = split_blocks(
                rows,
                &sh,
                &mut self.eps,
                &mut self.controls,
                &mut self.obs,
                &mut self.running,
                &mut self.sums,
                &mut self.terminal,
                &mut self.last,
                &mut self.total,
            );
            let run = |b: Block<'_>| -> Result<()> {
                sample_block(&sh, noise, step, &mut *b.eps, &mut *b.controls, b.first);
                if let Some(d) = local {
                    let summed = row_cost.is_some_and(|c| {
                        d.rollout_block_costed(state, b.controls, t, b.obs, c, b.sums)
                    });
                    if !summed {
                        d.rollout_block(state, b.controls, t, b.obs);
                    }
                    if let Some(c) = fused_cost {
                        cost_block(&sh, c, b, summed)?;
                    }
                }
                Ok(())
            };
            if parallel {
                blocks.into_par_iter().try_for_each(run)?;
            } else {
                blocks.into_iter().try_for_each(run)?;
            }
        }
        if local.is_none() {
            dynamics
                .rollout(state, &self.controls, m, t, &mut self.obs)
                .map_err(MppiError::Dynamics)?;
        }
        if fused_cost.is_none() {
            self.cost_whole(cost, &ctrl_w, parallel)?;
        }
        self.weigh()?;
        self.update(parallel);
        self.step_count += 1;
        Ok(&self.action)
    }

    /// Running and terminal cost of the whole batch in one call each, then
    /// the totals: for costs that must stay on this thread, or models that
    /// are not local.
    fn cost_whole(&mut self, cost: &dyn Cost, ctrl_w: &[f64], parallel: bool) -> Result<()> {
        let (m, t, nu) = (self.p.rollouts, self.p.horizon, self.p.action_dim());
        let no = self.obs.len() / (m * t);
        let batch = CostBatch {
            obs: &self.obs,
            actions: &self.controls,
            rollouts: m,
            horizon: t,
            obs_dim: no,
            action_dim: nu,
        };
        cost.running(&batch, &mut self.running)
            .map_err(MppiError::Cost)?;
        for j in 0..m {
            let k = (j * t + t - 1) * no;
            self.last[j * no..(j + 1) * no].copy_from_slice(&self.obs[k..k + no]);
        }
        cost.terminal(&self.last, no, &mut self.terminal)
            .map_err(MppiError::Cost)?;
        let (a_star, running, controls, terminal) =
            (&self.a_star, &self.running, &self.controls, &self.terminal);
        let each = |(j, s): (usize, &mut f64)| {
            *s = total_cost(
                terminal[j],
                running[j * t..(j + 1) * t].iter().sum(),
                a_star,
                &controls[j * t * nu..(j + 1) * t * nu],
                ctrl_w,
            );
        };
        if parallel {
            self.total
                .par_iter_mut()
                .with_min_len(64)
                .enumerate()
                .for_each(each);
        } else {
            self.total.iter_mut().enumerate().for_each(each);
        }
        Ok(())
    }

    /// w_j = exp(−(S_j − min S)/λ)/η from the totals S_j.
    fn weigh(&mut self) -> Result<()> {
        let lambda = self.p.lambda;
        if let Some(j) = self.total.iter().position(|s| !s.is_finite()) {
            return Err(MppiError::NonFiniteCost {
                rollout: j,
                value: self.total[j],
            });
        }
        let min = self.total.iter().copied().fold(f64::INFINITY, f64::min);
        let mut eta = 0.0;
        for (w, &s) in self.weights.iter_mut().zip(&self.total) {
            *w = (-(s - min) / lambda).exp();
            eta += *w;
        }
        // The best rollout has weight exp(0) = 1, so η ≥ 1 and this never divides by 0.
        self.weights.iter_mut().for_each(|w| *w /= eta);
        Ok(())
    }

    /// a* ← clamp(a* + Σ w ε); emit a*_0; shift; append the tail.
    fn update(&mut self, parallel: bool) {
        let (t, nu) = (self.p.horizon, self.p.action_dim());
        let row = t * nu;
        // Σ_j w_j ε_j in blocks of a fixed number of rollouts, then the
        // block sums in order: the same bits on any number of threads, or
        // on none (the blocks do not depend on the thread count).
        let (weights, eps) = (&self.weights, &self.eps);
        let block = |(w, e): (&[f64], &[f64])| {
            let mut acc = vec![0.0; row];
            for (&w, e) in w.iter().zip(e.chunks_exact(row)) {
                if w == 0.0 {
                    continue;
                }
                for (d, &x) in acc.iter_mut().zip(e) {
                    *d += w * x;
                }
            }
            acc
        };
        let partial: Vec<Vec<f64>> = if parallel {
            weights
                .par_chunks(UPDATE_BLOCK)
                .zip(eps.par_chunks(UPDATE_BLOCK * row))
                .map(block)
                .collect()
        } else {
            weights
                .chunks(UPDATE_BLOCK)
                .zip(eps.chunks(UPDATE_BLOCK * row))
                .map(block)
                .collect()
        };
        let mut delta = vec![0.0; row];
        for p in &partial {
            for (d, x) in delta.iter_mut().zip(p) {
                *d += x;
            }
        }
        for (k, (a, d)) in self.a_star.iter_mut().zip(&delta).enumerate() {
            let i = k % nu;
            *a = (*a + d).clamp(self.p.lo[i], self.p.hi[i]);
        }
        self.action.copy_from_slice(&self.a_star[..nu]);
        self.a_star.copy_within(nu.., 0);
        let tail_start = (t - 1) * nu;
        match self.p.tail {
            Tail::Zero => self.a_star[tail_start..].iter_mut().for_each(|a| *a = 0.0),
            Tail::RepeatLast => {
                if t > 1 {
                    let (head, tail) = self.a_star.split_at_mut(tail_start);
                    tail.copy_from_slice(&head[tail_start - nu..]);
                }
            }
        }
    }
}

/// Where a controller is in its episode, for saving and restoring it (an
/// FMU master rolling back): the noise of step k is drawn from (seed, k), so
/// seed, step count and nominal sequence determine every later action.
impl Mppi {
    /// The episode seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Control steps taken since the last reset.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// Puts the controller at step `step_count` of the episode `seed` with
    /// nominal sequence `nominal` (`horizon × action_dim`, as [`Mppi::nominal`]
    /// gives it), as if it had got there by stepping.
    pub fn resume_at(&mut self, seed: u64, step_count: u64, nominal: &[f64]) -> Result<()> {
        if nominal.len() != self.a_star.len() {
            return Err(MppiError::Dim {
                what: "nominal sequence",
                expected: self.a_star.len(),
                got: nominal.len(),
            });
        }
        if let Some(i) = nominal.iter().position(|x| !x.is_finite()) {
            return Err(MppiError::InvalidParam {
                name: "nominal sequence",
                reason: format!("entry {i} is {}", nominal[i]),
            });
        }
        self.seed = seed;
        self.noise = Noise::new(seed);
        self.step_count = step_count;
        self.a_star.copy_from_slice(nominal);
        Ok(())
    }
}

/// Cuts the per-rollout buffers into blocks of `rows` rollouts.
#[allow(clippy::too_many_arguments)]
fn split_blocks<'a>(
    rows: usize,
    sh: &Shared<'_>,
    eps: &'a mut [f64],
    controls: &'a mut [f64],
    obs: &'a mut [f64],
    running: &'a mut [f64],
    sums: &'a mut [f64],
    terminal: &'a mut [f64],
    last: &'a mut [f64],
    total: &'a mut [f64],
) -> Vec<Block<'a>> {
    let (t, nu, no) = (sh.horizon, sh.nu, sh.no);
    let (ru, ro) = (rows * t * nu, rows * t * no);
    // `max(1)`: chunks of an empty buffer (no = 0) must not have size 0.
    eps.chunks_mut(ru)
        .zip(controls.chunks_mut(ru))
        .zip(
            obs.chunks_mut(ro.max(1))
                .chain(std::iter::repeat_with(|| &mut [][..])),
        )
        .zip(running.chunks_mut(rows * t))
        .zip(sums.chunks_mut(rows))
        .zip(terminal.chunks_mut(rows))
        .zip(
            last.chunks_mut((rows * no).max(1))
                .chain(std::iter::repeat_with(|| &mut [][..])),
        )
        .zip(total.chunks_mut(rows))
        .enumerate()
        .map(
            |(b, (((((((eps, controls), obs), running), sums), terminal), last), total))| Block {
                first: b * rows,
                eps,
                controls,
                obs,
                running,
                sums,
                terminal,
                last,
                total,
            },
        )
        .collect()
}

/// Draws ε for the block's rollouts, forms v = clamp(a* + σ ε) and keeps
/// ε = v − a* (the clamped noise).
fn sample_block(
    sh: &Shared<'_>,
    noise: &Noise,
    step: u64,
    eps: &mut [f64],
    controls: &mut [f64],
    first: usize,
) {
    let row = sh.horizon * sh.nu;
    for (r, (e, v)) in eps
        .chunks_mut(row)
        .zip(controls.chunks_mut(row))
        .enumerate()
    {
        noise.row(step, first + r, e);
        perturb(sh, e, v);
    }
}

/// v = clamp(a* + σ ε, lo, hi) and ε ← v − a* (the clamped noise) for one
/// rollout's row.
#[inline]
fn perturb(sh: &Shared<'_>, e: &mut [f64], v: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if 4 % sh.nu == 0 && crate::lane::avx::available() {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { perturb_avx2(sh, e, v) };
    }
    perturb_scalar(sh, e, v, 0);
}

/// [`perturb`] from time step `from` on, one entry at a time.
#[inline(always)]
fn perturb_scalar(sh: &Shared<'_>, e: &mut [f64], v: &mut [f64], from: usize) {
    let nu = sh.nu;
    let (a, e, v) = (
        &sh.a_star[from * nu..],
        &mut e[from * nu..],
        &mut v[from * nu..],
    );
    let rows = a.chunks_exact(nu).zip(v.chunks_exact_mut(nu));
    for ((a_i, v_i), e_i) in rows.zip(e.chunks_exact_mut(nu)) {
        for d in 0..nu {
            let u = (a_i[d] + sh.sigma[d] * e_i[d]).clamp(sh.lo[d], sh.hi[d]);
            v_i[d] = u;
            e_i[d] = u - a_i[d];
        }
    }
}

/// [`perturb`] four entries per AVX instruction: with the action length
/// dividing 4, every four consecutive entries have the same σ and bounds
/// pattern. The same operations as the scalar loop, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn perturb_avx2(sh: &Shared<'_>, e: &mut [f64], v: &mut [f64]) {
    use crate::lane::{Avx4, Lane, Vector};
    let nu = sh.nu;
    let pattern = |x: &[f64]| Avx4::from_array([0, 1, 2, 3].map(|k| x[k % nu]));
    let (sigma, lo, hi) = (pattern(sh.sigma), pattern(sh.lo), pattern(sh.hi));
    let n = e.len().min(v.len()).min(sh.a_star.len());
    let mut k = 0;
    while k + 4 <= n {
        let a = Avx4::strided(sh.a_star, k, 1);
        let u = a + sigma * Avx4::strided(e, k, 1);
        let u = Avx4::select(u.gt_v(hi), hi, u);
        let u = Avx4::select(u.lt_v(lo), lo, u);
        v[k..k + 4].copy_from_slice(&u.to_array());
        e[k..k + 4].copy_from_slice(&(u - a).to_array());
        k += 4;
    }
    perturb_scalar(sh, e, v, k / nu);
}

/// Running and terminal cost of one block, then its totals. `summed`: the
/// rollout has already added up the running costs into `b.sums`.
fn cost_block(sh: &Shared<'_>, cost: &(dyn Cost + Sync), b: Block<'_>, summed: bool) -> Result<()> {
    let (t, nu, no) = (sh.horizon, sh.nu, sh.no);
    let n = b.total.len();
    // A sum that is not finite is costed again state by state, so that a
    // cost that refuses such a value names the state (else the same sums).
    let summed = summed && b.sums.iter().all(|s| s.is_finite());
    if !summed {
        let batch = CostBatch {
            obs: b.obs,
            actions: b.controls,
            rollouts: n,
            horizon: t,
            obs_dim: no,
            action_dim: nu,
        };
        cost.running(&batch, b.running).map_err(MppiError::Cost)?;
        let mut from = 0;
        #[cfg(target_arch = "x86_64")]
        if crate::lane::avx::available() {
            // SAFETY: the CPU has AVX2, checked just above.
            from = unsafe { sums_avx2(t, b.running, b.sums) };
        }
        for (j, s) in b.sums.iter_mut().enumerate().skip(from) {
            *s = b.running[j * t..(j + 1) * t].iter().sum();
        }
    }
    for j in 0..n {
        let k = (j * t + t - 1) * no;
        b.last[j * no..(j + 1) * no].copy_from_slice(&b.obs[k..k + no]);
    }
    cost.terminal(&b.last[..n * no], no, b.terminal)
        .map_err(MppiError::Cost)?;
    let mut from = 0;
    #[cfg(target_arch = "x86_64")]
    if crate::lane::avx::available() {
        // SAFETY: the CPU has AVX2, checked just above.
        from = unsafe { totals_avx2(sh, b.terminal, b.sums, b.controls, b.total) };
    }
    for (j, s) in b.total.iter_mut().enumerate().skip(from) {
        *s = total_cost(
            b.terminal[j],
            b.sums[j],
            sh.a_star,
            &b.controls[j * t * nu..(j + 1) * t * nu],
            sh.ctrl_w,
        );
    }
    Ok(())
}

/// `sums[j]` = `running[j·t..(j+1)·t].iter().sum()`, four rows at a time,
/// one per AVX lane, each lane summing in the scalar order (so the same
/// bits): a row's sum is one chain of dependent additions, and four run
/// side by side. Returns how many rows it did (a multiple of four); the
/// caller does the rest.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sums_avx2(t: usize, running: &[f64], sums: &mut [f64]) -> usize {
    use crate::lane::{Avx4, Lane, Vector};
    // What `f64`'s `Sum` starts from.
    let empty: f64 = std::iter::empty::<f64>().sum();
    let n = sums.len().min(running.len() / t.max(1));
    let mut j = 0;
    while j + 4 <= n {
        let mut run = Avx4::splat(empty);
        for i in 0..t {
            run = run + Avx4::strided(running, j * t + i, t);
        }
        sums[j..j + 4].copy_from_slice(&run.to_array());
        j += 4;
    }
    j
}

/// [`total_cost`] of four rollouts at a time, one per AVX lane, each lane
/// adding up the control term in the scalar order (so the same bits).
/// Returns how many rollouts it did (a multiple of four); the caller does
/// the rest.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn totals_avx2(
    sh: &Shared<'_>,
    terminal: &[f64],
    sums: &[f64],
    controls: &[f64],
    total: &mut [f64],
) -> usize {
    use crate::lane::{Avx4, Lane, Vector};
    let (t, nu) = (sh.horizon, sh.nu);
    let n = total.len();
    let mut j = 0;
    while j + 4 <= n {
        let c = Avx4::strided(terminal, j, 1) + Avx4::strided(sums, j, 1);
        let mut ctrl = Avx4::splat(0.0);
        for i in 0..t {
            for d in 0..nu {
                let wa = sh.ctrl_w[d] * sh.a_star[i * nu + d];
                ctrl = ctrl
                    + Avx4::splat(wa) * Avx4::strided(controls, j * t * nu + i * nu + d, t * nu);
            }
        }
        total[j..j + 4].copy_from_slice(&(c + ctrl).to_array());
        j += 4;
    }
    j
}

/// S_j = φ_j + Σ_t c_jt + Σ_t Σ_d (λ/σ_d²) a*_td v_jtd, summed in one fixed
/// order; `running` is Σ_t c_jt, added up by `iter().sum()` in time order.
#[inline]
fn total_cost(terminal: f64, running: f64, a_star: &[f64], v: &[f64], ctrl_w: &[f64]) -> f64 {
    let nu = ctrl_w.len();
    let mut c = terminal;
    c += running;
    let mut ctrl = 0.0;
    for (a_i, v_i) in a_star.chunks_exact(nu).zip(v.chunks_exact(nu)) {
        for d in 0..nu {
            ctrl += ctrl_w[d] * a_i[d] * v_i[d];
        }
    }
    c + ctrl
}

#[cfg(test)]
mod perturb_tests {
    use super::*;

    /// A step's shared inputs from a* and [σ, lo, hi, λ/σ²].
    fn shared<'a>(
        a_star: &'a [f64],
        [sigma, lo, hi, ctrl_w]: [&'a [f64]; 4],
        horizon: usize,
        nu: usize,
    ) -> Shared<'a> {
        Shared {
            a_star,
            sigma,
            lo,
            hi,
            ctrl_w,
            horizon,
            nu,
            no: 1,
        }
    }

    /// The AVX totals equal total_cost bit for bit, for rollout counts
    /// around the lane width, any action length, and a rollout of zeros.
    #[test]
    fn avx_totals_equal_scalar() {
        #[cfg(target_arch = "x86_64")]
        {
            if !crate::lane::avx::available() {
                eprintln!("no AVX2 on this CPU: the scalar totals are the only ones");
                return;
            }
            for nu in [1usize, 2, 3] {
                for (n, t) in [(1usize, 4usize), (4, 1), (5, 7), (8, 3), (9, 10), (13, 2)] {
                    let f = |k: usize, a: f64| a * ((k as f64) * 0.77 + a).sin();
                    let a_star: Vec<f64> = (0..t * nu).map(|k| f(k, 1.3)).collect();
                    let w: Vec<f64> = (0..nu).map(|d| 2.0 + d as f64).collect();
                    let mut terminal: Vec<f64> = (0..n).map(|k| f(k, 5.0)).collect();
                    let mut running: Vec<f64> = (0..n * t).map(|k| f(k, 40.0)).collect();
                    let mut controls: Vec<f64> = (0..n * t * nu).map(|k| f(k, 2.0)).collect();
                    // Rollout 0: every term a negative zero.
                    terminal[0] = -0.0;
                    running[..t].fill(-0.0);
                    controls[..t * nu].fill(0.0);
                    let sh = shared(&a_star, [&w, &w, &w, &w], t, nu);
                    let mut got = vec![f64::NAN; n];
                    let mut sums = vec![f64::NAN; n];
                    // SAFETY: AVX2 checked above.
                    let summed = unsafe { sums_avx2(t, &running, &mut sums) };
                    assert_eq!(summed, n / 4 * 4);
                    // SAFETY: as above.
                    let done = unsafe { totals_avx2(&sh, &terminal, &sums, &controls, &mut got) };
                    assert_eq!(done, n / 4 * 4);
                    for j in 0..done {
                        let sum: f64 = running[j * t..(j + 1) * t].iter().sum();
                        assert_eq!(sums[j].to_bits(), sum.to_bits(), "sum of row {j}");
                        let want = total_cost(
                            terminal[j],
                            sum,
                            &a_star,
                            &controls[j * t * nu..(j + 1) * t * nu],
                            &w,
                        );
                        assert_eq!(
                            got[j].to_bits(),
                            want.to_bits(),
                            "rollout {j}, n {n}, t {t}, nu {nu}"
                        );
                    }
                }
            }
        }
    }

    /// The AVX perturbation equals the scalar one bit for bit, for every
    /// action length it takes, rows that do not fill the last lane group,
    /// and samples far beyond the bounds.
    #[test]
    fn avx_perturbation_equals_scalar() {
        #[cfg(target_arch = "x86_64")]
        if !crate::lane::avx::available() {
            eprintln!("no AVX2 on this CPU: the scalar perturbation is the only one");
            return;
        }
        for nu in [1usize, 2, 4] {
            for horizon in [1usize, 3, 5, 8, 13] {
                let n = horizon * nu;
                let a_star: Vec<f64> = (0..n).map(|k| 0.9 * ((k as f64) * 1.7).sin()).collect();
                let sigma: Vec<f64> = (0..nu).map(|d| 0.5 + d as f64).collect();
                let lo: Vec<f64> = (0..nu).map(|d| -1.0 - 0.25 * d as f64).collect();
                let hi: Vec<f64> = (0..nu).map(|d| 1.0 + 0.5 * d as f64).collect();
                let sh = shared(&a_star, [&sigma, &lo, &hi, &sigma], horizon, nu);
                let e0: Vec<f64> = (0..n)
                    .map(|k| 3.0 * ((k as f64) * 0.37 + 0.2).cos() * (k % 3) as f64)
                    .collect();
                let (mut e1, mut v1) = (e0.clone(), vec![0.0; n]);
                perturb_scalar(&sh, &mut e1, &mut v1, 0);
                let (mut e2, mut v2) = (e0.clone(), vec![0.0; n]);
                perturb(&sh, &mut e2, &mut v2);
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&v1), bits(&v2), "controls, nu {nu}, horizon {horizon}");
                assert_eq!(bits(&e1), bits(&e2), "noise, nu {nu}, horizon {horizon}");
                assert!(v1
                    .iter()
                    .zip((0..n).map(|k| k % nu))
                    .all(|(v, d)| *v >= lo[d] && *v <= hi[d]));
            }
        }
    }
}
