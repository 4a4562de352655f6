//! The MPPI controller of the paper's §III-B.

use crate::cost::{Cost, CostBatch};
use crate::dynamics::Dynamics;
use crate::error::{MppiError, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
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

/// SplitMix64 finaliser: decorrelates (seed, step, rollout) into one RNG seed.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The MPPI controller: nominal sequence a*, noise, weights.
///
/// Each rollout draws its noise from its own generator, seeded from
/// (episode seed, step, rollout index), and rolls out independently, so the
/// chosen actions are bit-identical for a seed whatever the thread count.
#[derive(Debug, Clone)]
pub struct Mppi {
    p: ValidParams,
    seed: u64,
    step_count: u64,
    a_star: Vec<f64>,
    eps: Vec<f64>,
    controls: Vec<f64>,
    obs: Vec<f64>,
    running: Vec<f64>,
    terminal: Vec<f64>,
    last: Vec<f64>,
    total: Vec<f64>,
    weights: Vec<f64>,
    action: Vec<f64>,
}

impl Mppi {
    /// A controller with a zero nominal sequence.
    pub fn new(p: ValidParams, seed: u64) -> Self {
        let nu = p.action_dim();
        let mut c = Self {
            a_star: vec![0.0; p.horizon * nu],
            p,
            seed,
            step_count: 0,
            eps: Vec::new(),
            controls: Vec::new(),
            obs: Vec::new(),
            running: Vec::new(),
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
        self.obs.resize(m * t * no, 0.0);
        self.last.resize(m * no, 0.0);
        self.sample();
        dynamics
            .rollout(state, &self.controls, m, t, &mut self.obs)
            .map_err(MppiError::Dynamics)?;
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
        self.weigh()?;
        self.update();
        self.step_count += 1;
        Ok(&self.action)
    }

    /// Draws ε, forms v = clamp(a* + ε) and keeps ε = v − a* (the clamped noise).
    fn sample(&mut self) {
        let (t, nu) = (self.p.horizon, self.p.action_dim());
        let row = t * nu;
        let base = mix(self.seed ^ mix(self.step_count));
        let (a_star, sigma, lo, hi) = (&self.a_star, &self.p.sigma, &self.p.lo, &self.p.hi);
        self.eps
            .par_chunks_mut(row)
            .zip(self.controls.par_chunks_mut(row))
            .enumerate()
            .for_each(|(j, (e, v))| {
                let mut rng = ChaCha8Rng::seed_from_u64(mix(
                    base ^ (j as u64).wrapping_mul(0xA24B_AED4_963E_E407)
                ));
                // Nested (step, dimension) loops: no integer division in the hot loop.
                let rows = a_star.chunks_exact(nu).zip(v.chunks_exact_mut(nu));
                for ((a_i, v_i), e_i) in rows.zip(e.chunks_exact_mut(nu)) {
                    for d in 0..nu {
                        let n: f64 = StandardNormal.sample(&mut rng);
                        let u = (a_i[d] + sigma[d] * n).clamp(lo[d], hi[d]);
                        v_i[d] = u;
                        e_i[d] = u - a_i[d];
                    }
                }
            });
    }

    /// S_j = C_j + (λ/σ²) Σ a*·v_j; w_j = exp(−(S_j − min S)/λ)/η.
    fn weigh(&mut self) -> Result<()> {
        let (t, nu) = (self.p.horizon, self.p.action_dim());
        let lambda = self.p.lambda;
        let inv_var: Vec<f64> = self.p.sigma.iter().map(|s| lambda / (s * s)).collect();
        let (a_star, running, controls, terminal) =
            (&self.a_star, &self.running, &self.controls, &self.terminal);
        // Each S_j is summed by one task in a fixed order: the same bits on
        // any number of threads.
        self.total
            .par_iter_mut()
            .with_min_len(64)
            .enumerate()
            .for_each(|(j, total)| {
                let mut c = terminal[j];
                c += running[j * t..(j + 1) * t].iter().sum::<f64>();
                let v = &controls[j * t * nu..(j + 1) * t * nu];
                let mut ctrl = 0.0;
                for (a_i, v_i) in a_star.chunks_exact(nu).zip(v.chunks_exact(nu)) {
                    for d in 0..nu {
                        ctrl += inv_var[d] * a_i[d] * v_i[d];
                    }
                }
                *total = c + ctrl;
            });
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
    fn update(&mut self) {
        let (t, nu) = (self.p.horizon, self.p.action_dim());
        let row = t * nu;
        // Σ_j w_j ε_j in blocks of a fixed number of rollouts, then the
        // block sums in order: parallel, and the same bits on any number of
        // threads (the blocks do not depend on the thread count).
        const BLOCK: usize = 64;
        let (weights, eps) = (&self.weights, &self.eps);
        let partial: Vec<Vec<f64>> = weights
            .par_chunks(BLOCK)
            .zip(eps.par_chunks(BLOCK * row))
            .map(|(w, e)| {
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
            })
            .collect();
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
        self.step_count = step_count;
        self.a_star.copy_from_slice(nominal);
        Ok(())
    }
}
