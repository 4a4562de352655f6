//! The built-in models. Each is defined once, here; `hetbo sim` serves these
//! same structs over Zenoh and `rust/fmu` exports them as FMUs.

use crate::builtin_costs::TaskCost;
use crate::error::{MppiError, Result};
use crate::lane::Lane;
use crate::model::Model;
use std::f64::consts::PI;

#[inline(always)]
fn clamp<L: Lane>(x: L, lo: f64, hi: f64) -> L {
    // A NaN action is applied as zero so that the state never becomes NaN.
    x.nan_to_zero().clamp(lo, hi)
}

/// A built-in model whose step is written once over [`Lane`]: `f64` for the
/// plant, four rollouts at a time for MPPI, with the same bits.
pub trait LaneModel: Model + Sized {
    /// The task whose built-in cost (Table I) goes with this model.
    const TASK: TaskCost;

    /// One step on `L` lanes: `next = f(s, a)`, with `s`, `a`, `next` of
    /// the state, action and state length. [`Model::step`] is this with `f64`.
    fn step_lanes<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]);

    /// [`LaneModel::step_lanes`], returning the running cost of `s` under
    /// [`LaneModel::TASK`] with the bits of that cost alone. A model whose
    /// step and cost share trigonometry overrides this to compute it once.
    #[inline(always)]
    fn step_lanes_costed<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) -> L {
        self.step_lanes(s, a, next);
        crate::builtin_costs::task_lanes(Self::TASK, s)
    }

    /// The state entry whose sine and cosine the step computes from the
    /// state it starts from, if one: a cost program's `sin` and `cos` of
    /// that entry are then the step's (`sin_cos`, the same bits as `sin`
    /// and `cos` alone).
    const ANGLE: Option<usize> = None;

    /// [`LaneModel::step_lanes`], returning (sin, cos) of entry
    /// [`LaneModel::ANGLE`] of `s` (zeros where there is none). A model
    /// with an angle overrides this to compute them once for both.
    #[inline(always)]
    fn step_lanes_angle<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) -> (L, L) {
        self.step_lanes(s, a, next);
        match Self::ANGLE {
            Some(d) => s[d].sin_cos(),
            None => (L::splat(0.0), L::splat(0.0)),
        }
    }
}

/// Wraps an angle into [-π, π).
#[inline]
pub fn wrap_angle(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// Gymnasium `Pendulum-v1` with its constants.
///
/// State `[θ, θ̇]`, θ = 0 upright, counter-clockwise positive; action `[u]`,
/// torque in [-2, 2] N·m. Semi-implicit Euler with dt = 0.05 s, as Gymnasium:
///
/// θ̇' = clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, ±8), θ' = θ + θ̇'·dt,
/// with g = 10, m = 1, l = 1. θ is not wrapped (the cost uses cos θ).
#[derive(Debug, Clone, Copy)]
pub struct Pendulum {
    /// Gravity (m/s²).
    pub g: f64,
    /// Mass (kg).
    pub m: f64,
    /// Length (m).
    pub l: f64,
    /// Step (s).
    pub dt: f64,
    /// Speed limit (rad/s).
    pub max_speed: f64,
    /// Torque limit (N·m).
    pub max_torque: f64,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self {
            g: 10.0,
            m: 1.0,
            l: 1.0,
            dt: 0.05,
            max_speed: 8.0,
            max_torque: 2.0,
        }
    }
}

impl Model for Pendulum {
    fn name(&self) -> &'static str {
        "pendulum"
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["theta", "theta_dot"]
    }
    fn action_names(&self) -> &'static [&'static str] {
        &["torque"]
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-self.max_torque], vec![self.max_torque])
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![PI, 0.0]
    }
    fn init_spread(&self) -> Vec<f64> {
        vec![PI, 1.0]
    }
    #[inline]
    fn step(&self, s: &[f64], a: &[f64], next: &mut [f64]) {
        self.step_lanes(s, a, next)
    }
    fn rollout_rows(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]) {
        crate::rollout::rows(self, state, controls, horizon, out)
    }
    fn rollout_rows_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        crate::rollout::rows_costed(self, state, controls, horizon, out, cost, sums)
    }
}

impl Pendulum {
    /// The step given sin θ.
    #[inline(always)]
    fn step_sin<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L], sin: L) {
        let u = clamp(a[0], -self.max_torque, self.max_torque);
        let (th, thdot) = (s[0], s[1]);
        let (c_sin, c_u) = (
            3.0 * self.g / (2.0 * self.l),
            3.0 / (self.m * self.l * self.l),
        );
        let acc = sin * c_sin + u * c_u;
        let w = (thdot + acc * self.dt).clamp(-self.max_speed, self.max_speed);
        next[0] = th + w * self.dt;
        next[1] = w;
    }
}

impl LaneModel for Pendulum {
    const TASK: TaskCost = TaskCost::Pendulum;
    #[inline(always)]
    fn step_lanes<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) {
        self.step_sin(s, a, next, s[0].sin())
    }
    #[inline(always)]
    fn step_lanes_costed<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) -> L {
        // One sin_cos of θ: sin for the step, cos for the cost.
        let (sin, cos) = s[0].sin_cos();
        self.step_sin(s, a, next, sin);
        crate::builtin_costs::pendulum_cos(cos, s[1])
    }
    const ANGLE: Option<usize> = Some(0);
    #[inline(always)]
    fn step_lanes_angle<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) -> (L, L) {
        let sc = s[0].sin_cos();
        self.step_sin(s, a, next, sc.0);
        sc
    }
}

/// Gymnasium `CartPole-v1` physics with a continuous force.
///
/// State `[x, ẋ, θ, θ̇]`, θ = 0 upright; action `[F]` in [-10, 10] N
/// (Gymnasium's `force_mag`). Constants g = 9.8, m_c = 1.0, m_p = 0.1,
/// half-length l = 0.5, τ = 0.02 s, explicit Euler as Gymnasium's default:
///
/// tmp = (F + m_p l θ̇² sin θ)/(m_c + m_p),
/// θ̈ = (g sin θ − cos θ · tmp) / (l (4/3 − m_p cos²θ/(m_c + m_p))),
/// ẍ = tmp − m_p l θ̈ cos θ/(m_c + m_p).
#[derive(Debug, Clone, Copy)]
pub struct CartPole {
    /// Gravity (m/s²).
    pub g: f64,
    /// Cart mass (kg).
    pub m_cart: f64,
    /// Pole mass (kg).
    pub m_pole: f64,
    /// Half pole length (m).
    pub half_length: f64,
    /// Force limit (N).
    pub force_mag: f64,
    /// Step (s).
    pub tau: f64,
}

impl Default for CartPole {
    fn default() -> Self {
        Self {
            g: 9.8,
            m_cart: 1.0,
            m_pole: 0.1,
            half_length: 0.5,
            force_mag: 10.0,
            tau: 0.02,
        }
    }
}

impl Model for CartPole {
    fn name(&self) -> &'static str {
        "cartpole"
    }
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn dt(&self) -> f64 {
        self.tau
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["x", "x_dot", "theta", "theta_dot"]
    }
    fn action_names(&self) -> &'static [&'static str] {
        &["force"]
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-self.force_mag], vec![self.force_mag])
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![0.0; 4]
    }
    fn init_spread(&self) -> Vec<f64> {
        vec![0.05; 4]
    }
    #[inline]
    fn step(&self, s: &[f64], a: &[f64], next: &mut [f64]) {
        self.step_lanes(s, a, next)
    }
    fn rollout_rows(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]) {
        crate::rollout::rows(self, state, controls, horizon, out)
    }
    fn rollout_rows_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        crate::rollout::rows_costed(self, state, controls, horizon, out, cost, sums)
    }
}

impl LaneModel for CartPole {
    const TASK: TaskCost = TaskCost::CartPole;
    #[inline(always)]
    fn step_lanes<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) {
        self.step_sin_cos(s, a, next, s[2].sin_cos())
    }
    #[inline(always)]
    fn step_lanes_costed<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) -> L {
        // The step's sin θ serves the cost too.
        let sc = s[2].sin_cos();
        self.step_sin_cos(s, a, next, sc);
        crate::builtin_costs::cartpole_sin(s, sc.0)
    }
    const ANGLE: Option<usize> = Some(2);
    #[inline(always)]
    fn step_lanes_angle<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) -> (L, L) {
        let sc = s[2].sin_cos();
        self.step_sin_cos(s, a, next, sc);
        sc
    }
}

impl CartPole {
    /// The step given (sin θ, cos θ).
    #[inline(always)]
    fn step_sin_cos<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L], (sin, cos): (L, L)) {
        let f = clamp(a[0], -self.force_mag, self.force_mag);
        let (x, xd, th, thd) = (s[0], s[1], s[2], s[3]);
        let total = self.m_cart + self.m_pole;
        let pml = self.m_pole * self.half_length;
        let tmp = (f + thd * pml * thd * sin) / total;
        let den = (L::splat(4.0 / 3.0) - cos * self.m_pole * cos / total) * self.half_length;
        let thacc = (sin * self.g - cos * tmp) / den;
        let xacc = tmp - thacc * pml * cos / total;
        next[0] = x + xd * self.tau;
        next[1] = xd + xacc * self.tau;
        next[2] = th + thd * self.tau;
        next[3] = thd + thacc * self.tau;
    }
}

/// Gymnasium `Acrobot-v1` ("book" dynamics) with a continuous elbow torque.
///
/// State `[θ₁, θ₂, θ̇₁, θ̇₂]`, θ₁ = 0 hanging down, θ₂ relative to link 1;
/// action `[τ]` in [-1, 1] N·m on the elbow. Constants l₁ = l₂ = 1, m₁ = m₂ = 1,
/// l_c1 = l_c2 = 0.5, I₁ = I₂ = 1, g = 9.8, dt = 0.2 s, one RK4 step per dt as
/// Gymnasium; afterwards the angles are wrapped into [-π, π) and the speeds
/// clipped to ±4π and ±9π.
#[derive(Debug, Clone, Copy)]
pub struct Acrobot {
    /// Step (s).
    pub dt: f64,
    /// Torque limit (N·m).
    pub max_torque: f64,
}

impl Default for Acrobot {
    fn default() -> Self {
        Self {
            dt: 0.2,
            max_torque: 1.0,
        }
    }
}

impl Acrobot {
    const L1: f64 = 1.0;
    const M1: f64 = 1.0;
    const M2: f64 = 1.0;
    const LC1: f64 = 0.5;
    const LC2: f64 = 0.5;
    const I1: f64 = 1.0;
    const I2: f64 = 1.0;
    const G: f64 = 9.8;
    const MAX_VEL_1: f64 = 4.0 * PI;
    const MAX_VEL_2: f64 = 9.0 * PI;

    /// Time derivative of `[θ₁, θ₂, θ̇₁, θ̇₂]` under torque `tau`.
    #[inline(always)]
    pub fn derivs<L: Lane>(s: [L; 4], tau: L) -> [L; 4] {
        let (m1, m2, l1, lc1, lc2, i1, i2, g) = (
            Self::M1,
            Self::M2,
            Self::L1,
            Self::LC1,
            Self::LC2,
            Self::I1,
            Self::I2,
            Self::G,
        );
        let [t1, t2, dt1, dt2] = s;
        let (sin2, cos2) = t2.sin_cos();
        // The constant factors of Gymnasium's expressions, grouped as they
        // evaluate left to right there, so that the bits are Gymnasium's.
        let d1 = (cos2 * (2.0 * l1 * lc2) + (l1 * l1 + lc2 * lc2)) * m2 + m1 * lc1 * lc1 + i1 + i2;
        let d2 = (cos2 * (l1 * lc2) + lc2 * lc2) * m2 + i2;
        let phi2 = (t1 + t2 - PI / 2.0).cos() * (m2 * lc2 * g);
        let phi1 = dt2 * (-m2 * l1 * lc2) * dt2 * sin2 - dt2 * (2.0 * m2 * l1 * lc2) * dt1 * sin2
            + (t1 - PI / 2.0).cos() * ((m1 * lc1 + m2 * l1) * g)
            + phi2;
        let ddt2 = (d2 / d1 * phi1 + tau - dt1 * (m2 * l1 * lc2) * dt1 * sin2 - phi2)
            / (L::splat(m2 * lc2 * lc2 + i2) - d2 * d2 / d1);
        let ddt1 = (d2 * ddt2 + phi1).neg() / d1;
        [dt1, dt2, ddt1, ddt2]
    }
}

impl Model for Acrobot {
    fn name(&self) -> &'static str {
        "acrobot"
    }
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["theta1", "theta2", "theta1_dot", "theta2_dot"]
    }
    fn action_names(&self) -> &'static [&'static str] {
        &["elbow_torque"]
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-self.max_torque], vec![self.max_torque])
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![0.0; 4]
    }
    fn init_spread(&self) -> Vec<f64> {
        vec![0.1; 4]
    }
    #[inline]
    fn step(&self, s: &[f64], a: &[f64], next: &mut [f64]) {
        self.step_lanes(s, a, next)
    }
    fn rollout_rows(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]) {
        crate::rollout::rows(self, state, controls, horizon, out)
    }
    fn rollout_rows_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        crate::rollout::rows_costed(self, state, controls, horizon, out, cost, sums)
    }
}

impl LaneModel for Acrobot {
    const TASK: TaskCost = TaskCost::Acrobot;
    #[inline(always)]
    fn step_lanes<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) {
        let tau = clamp(a[0], -self.max_torque, self.max_torque);
        let y0 = [s[0], s[1], s[2], s[3]];
        let h = self.dt;
        let add = |y: [L; 4], k: [L; 4], c: f64| {
            [
                y[0] + k[0] * c,
                y[1] + k[1] * c,
                y[2] + k[2] * c,
                y[3] + k[3] * c,
            ]
        };
        let k1 = Self::derivs(y0, tau);
        let k2 = Self::derivs(add(y0, k1, h / 2.0), tau);
        let k3 = Self::derivs(add(y0, k2, h / 2.0), tau);
        let k4 = Self::derivs(add(y0, k3, h), tau);
        let mut y = [y0[0]; 4];
        for i in 0..4 {
            y[i] = y0[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * (h / 6.0);
        }
        next[0] = y[0].wrap_angle();
        next[1] = y[1].wrap_angle();
        next[2] = y[2].clamp(-Self::MAX_VEL_1, Self::MAX_VEL_1);
        next[3] = y[3].clamp(-Self::MAX_VEL_2, Self::MAX_VEL_2);
    }
}

/// Kinematic unicycle, the model MPPI rolls out for a skid-steer robot.
///
/// State `[x, y, ψ, v, ω]` (position in m, heading in rad, and the speeds
/// being applied); action `[v, ω]`, forward speed in [-1, 1] m/s and yaw rate
/// in [-2, 2] rad/s. Exact integration of a constant (v, ω) over dt = 0.02 s:
/// x' = x + v·dt·cos(ψ + ω dt/2)·sinc(ω dt/2), likewise y with sin, ψ' = ψ + ω dt.
/// It ignores wheel slip: the point of the robot experiment is that the plant
/// is not this model.
#[derive(Debug, Clone, Copy)]
pub struct Unicycle {
    /// Step (s).
    pub dt: f64,
    /// Speed limit (m/s).
    pub max_v: f64,
    /// Yaw-rate limit (rad/s).
    pub max_omega: f64,
}

impl Default for Unicycle {
    fn default() -> Self {
        Self {
            dt: 0.02,
            max_v: 1.0,
            max_omega: 2.0,
        }
    }
}

impl Model for Unicycle {
    fn name(&self) -> &'static str {
        "unicycle"
    }
    fn state_dim(&self) -> usize {
        5
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn state_names(&self) -> &'static [&'static str] {
        &["x", "y", "yaw", "v", "omega"]
    }
    fn action_names(&self) -> &'static [&'static str] {
        &["v", "omega"]
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (
            vec![-self.max_v, -self.max_omega],
            vec![self.max_v, self.max_omega],
        )
    }
    fn initial_state(&self) -> Vec<f64> {
        vec![0.0; 5]
    }
    fn init_spread(&self) -> Vec<f64> {
        vec![0.0; 5]
    }
    #[inline]
    fn step(&self, s: &[f64], a: &[f64], next: &mut [f64]) {
        self.step_lanes(s, a, next)
    }
    fn rollout_rows(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]) {
        crate::rollout::rows(self, state, controls, horizon, out)
    }
    fn rollout_rows_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        crate::rollout::rows_costed(self, state, controls, horizon, out, cost, sums)
    }
}

impl LaneModel for Unicycle {
    const TASK: TaskCost = TaskCost::UnicycleCircle;
    #[inline(always)]
    fn step_lanes<L: Lane>(&self, s: &[L], a: &[L], next: &mut [L]) {
        let v = clamp(a[0], -self.max_v, self.max_v);
        let w = clamp(a[1], -self.max_omega, self.max_omega);
        let half = w * 0.5 * self.dt;
        // sin(h)/h → 1 as h → 0; the division's 0/0 in the other branch is discarded.
        let sinc = L::select(half.abs().lt(1e-9), L::splat(1.0), half.sin() / half);
        let dist = v * self.dt * sinc;
        let mid = s[2] + half;
        let (sm, cm) = mid.sin_cos();
        next[0] = s[0] + dist * cm;
        next[1] = s[1] + dist * sm;
        next[2] = s[2] + w * self.dt;
        next[3] = v;
        next[4] = w;
    }
}

/// Any built-in model, chosen by name at run time.
#[derive(Debug, Clone, Copy)]
pub enum Builtin {
    /// [`Pendulum`].
    Pendulum(Pendulum),
    /// [`CartPole`].
    CartPole(CartPole),
    /// [`Acrobot`].
    Acrobot(Acrobot),
    /// [`Unicycle`].
    Unicycle(Unicycle),
}

/// Names accepted by [`Builtin::from_name`].
pub const BUILTIN_NAMES: [&str; 4] = ["pendulum", "cartpole", "acrobot", "unicycle"];

impl Builtin {
    /// The model called `name`, with its default constants.
    pub fn from_name(name: &str) -> Result<Self> {
        Ok(match name {
            "pendulum" => Self::Pendulum(Pendulum::default()),
            "cartpole" => Self::CartPole(CartPole::default()),
            "acrobot" => Self::Acrobot(Acrobot::default()),
            "unicycle" => Self::Unicycle(Unicycle::default()),
            other => return Err(MppiError::UnknownModel(other.to_string())),
        })
    }

    fn inner(&self) -> &dyn Model {
        match self {
            Self::Pendulum(m) => m,
            Self::CartPole(m) => m,
            Self::Acrobot(m) => m,
            Self::Unicycle(m) => m,
        }
    }
}

impl Model for Builtin {
    fn name(&self) -> &'static str {
        self.inner().name()
    }
    fn state_dim(&self) -> usize {
        self.inner().state_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner().action_dim()
    }
    fn dt(&self) -> f64 {
        self.inner().dt()
    }
    fn state_names(&self) -> &'static [&'static str] {
        self.inner().state_names()
    }
    fn action_names(&self) -> &'static [&'static str] {
        self.inner().action_names()
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner().action_bounds()
    }
    fn initial_state(&self) -> Vec<f64> {
        self.inner().initial_state()
    }
    fn init_spread(&self) -> Vec<f64> {
        self.inner().init_spread()
    }
    #[inline]
    fn step(&self, s: &[f64], a: &[f64], next: &mut [f64]) {
        // Match once per call; the arms inline the concrete step.
        match self {
            Self::Pendulum(m) => m.step(s, a, next),
            Self::CartPole(m) => m.step(s, a, next),
            Self::Acrobot(m) => m.step(s, a, next),
            Self::Unicycle(m) => m.step(s, a, next),
        }
    }
    fn rollout_rows(&self, state: &[f64], controls: &[f64], horizon: usize, out: &mut [f64]) {
        // One match per batch: the concrete model's loop has its step inlined.
        match self {
            Self::Pendulum(m) => m.rollout_rows(state, controls, horizon, out),
            Self::CartPole(m) => m.rollout_rows(state, controls, horizon, out),
            Self::Acrobot(m) => m.rollout_rows(state, controls, horizon, out),
            Self::Unicycle(m) => m.rollout_rows(state, controls, horizon, out),
        }
    }
    fn rollout_rows_costed(
        &self,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        cost: crate::cost::RowCost<'_>,
        sums: &mut [f64],
    ) -> bool {
        match self {
            Self::Pendulum(m) => m.rollout_rows_costed(state, controls, horizon, out, cost, sums),
            Self::CartPole(m) => m.rollout_rows_costed(state, controls, horizon, out, cost, sums),
            Self::Acrobot(m) => m.rollout_rows_costed(state, controls, horizon, out, cost, sums),
            Self::Unicycle(m) => m.rollout_rows_costed(state, controls, horizon, out, cost, sums),
        }
    }
}
