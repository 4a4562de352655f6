//! The MPPI controller as an FMU instance: the FMI 2.0 / 3.0 co-simulation
//! state machine around a [`hetbo_control::Controller`] — the controller
//! `hetbo episode` steps, not a copy of it.
//!
//! Value references (both FMI versions): `0..nu` the action (outputs),
//! `nu..nu+no` the observation (inputs), then `lambda` and one σ_ε per
//! action dimension (tunable parameters), then `horizon`, `rollouts` and
//! `seed` (fixed integer parameters: FMI 3.0 UInt64, FMI 2.0 Integer); FMI
//! 3.0 adds `time` after them ([`ControllerInstance::time_vr`]). With a
//! script cost, the task's parameters (`p`) follow, one tunable real each
//! named `task.<name>`, from `time`'s reference + 1 on in both versions
//! (FMI 2.0 has no variable at `time`'s reference), so every reference
//! before them is that of an FMU of a task without parameters.
//!
//! Every value is checked where it is set: a size of 0, a seed from 2^53 on,
//! a horizon or rollout count past [`SIZE_MAX`], or a T × M whose buffers
//! would pass [`hetbo_mppi::MEMORY_CAP`] is an error naming the value (and
//! the bytes), never a silent change or an allocation that aborts the host.
//! Serialized states carry the export's fingerprint
//! ([`ControllerInstance::fingerprint`]), so a state of another export is
//! refused by name.
//!
//! One `doStep` of one control step (the model's dt) runs one MPPI step on
//! the observation set before it and holds the action it returns until the
//! next `doStep`.

use crate::error::{FmuError, Result};
use crate::lifecycle::{Lifecycle, Phase};
use hetbo_control::{Controller, ControllerSpec, ControllerState};
use hetbo_mppi::Model;
use std::path::{Path, PathBuf};

/// Largest horizon and rollout count accepted (T × M must also fit the memory cap).
pub const SIZE_MAX: u64 = 10_000_000;

/// Largest seed accepted: 2^53 - 1, so a seed is exact wherever it travels
/// as a double (JSON, SSP parameter files, Python floats).
pub const SEED_MAX: u64 = (1 << 53) - 1;

/// Names of the FMU's parameters after the inputs, in value-reference order.
pub fn parameter_names(spec: &ControllerSpec) -> Vec<String> {
    let mut v = vec!["lambda".to_string()];
    v.extend(sigma_names(spec));
    v.extend(["horizon", "rollouts", "seed"].map(String::from));
    v.extend(task_param_names(spec));
    v
}

/// The FMU variables of the task's parameters, `task.<name>` in the task's
/// order: the cost's `p.<name>`, kept apart from λ, σ and the sizes by the
/// prefix. Empty for a built-in cost, which has none.
pub fn task_param_names(spec: &ControllerSpec) -> Vec<String> {
    match spec.cost {
        hetbo_control::CostSource::Builtin => Vec::new(),
        hetbo_control::CostSource::Script { .. } => spec
            .task_params
            .iter()
            .map(|(n, _)| format!("task.{n}"))
            .collect(),
    }
}

/// The exported values of [`task_param_names`]' variables.
fn task_param_starts(spec: &ControllerSpec) -> Vec<f64> {
    match spec.cost {
        hetbo_control::CostSource::Builtin => Vec::new(),
        hetbo_control::CostSource::Script { .. } => {
            spec.task_params.iter().map(|(_, v)| *v).collect()
        }
    }
}

/// `sigma` for one action dimension, else `sigma_<action name>`.
pub fn sigma_names(spec: &ControllerSpec) -> Vec<String> {
    if spec.action_names.len() == 1 {
        vec!["sigma".into()]
    } else {
        spec.action_names
            .iter()
            .map(|a| format!("sigma_{a}"))
            .collect()
    }
}

/// What a value reference of the controller FMU points at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CtrlVar {
    /// Action entry `i` (output).
    Action(usize),
    /// Observation entry `i` (input).
    Obs(usize),
    /// λ (tunable parameter).
    Lambda,
    /// σ_ε of action dimension `i` (tunable parameter).
    Sigma(usize),
    /// Horizon T (fixed parameter).
    Horizon,
    /// Rollouts M (fixed parameter).
    Rollouts,
    /// Seed (fixed parameter).
    Seed,
    /// Task parameter `i` of a script cost (tunable parameter).
    TaskParam(usize),
}

impl CtrlVar {
    /// Whether it is an integer variable (horizon, rollouts, seed).
    pub fn is_integer(self) -> bool {
        matches!(self, CtrlVar::Horizon | CtrlVar::Rollouts | CtrlVar::Seed)
    }
}

/// A snapshot of a controller instance: everything that decides its future.
#[derive(Debug, Clone, PartialEq)]
pub struct CtrlSnapshot {
    fingerprint: String,
    phase: Phase,
    time: f64,
    obs: Vec<f64>,
    action: Vec<f64>,
    horizon: u64,
    rollouts: u64,
    seed: u64,
    state: Option<ControllerState>,
    lambda: f64,
    sigma: Vec<f64>,
    task_params: Vec<f64>,
}

const CTRL_TAG: &[u8; 8] = b"HBMPPIS3";
/// The tag's first bytes, shared by every version of the format.
const CTRL_TAG_FAMILY: &[u8; 7] = b"HBMPPIS";
/// Longest fingerprint a serialized state may carry.
const FINGERPRINT_MAX: usize = 4096;

impl CtrlSnapshot {
    /// Little-endian bytes: tag, the fingerprint's length (u32) and UTF-8
    /// bytes, phase, nu, no, horizon (u32 each); time,
    /// observation, action, λ, σ_ε (f64); rollouts, seed (u64); the task
    /// parameters' count (u32) and values (f64); then a byte saying whether
    /// a controller state follows, and if so its seed, step count (u64), λ,
    /// σ_ε and nominal sequence (f64).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(CTRL_TAG);
        b.extend_from_slice(&(self.fingerprint.len() as u32).to_le_bytes());
        b.extend_from_slice(self.fingerprint.as_bytes());
        for v in [
            self.phase.code(),
            self.action.len() as u32,
            self.obs.len() as u32,
            self.horizon as u32,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let f = |b: &mut Vec<u8>, v: &f64| b.extend_from_slice(&v.to_le_bytes());
        f(&mut b, &self.time);
        self.obs.iter().for_each(|v| f(&mut b, v));
        self.action.iter().for_each(|v| f(&mut b, v));
        f(&mut b, &self.lambda);
        self.sigma.iter().for_each(|v| f(&mut b, v));
        b.extend_from_slice(&self.rollouts.to_le_bytes());
        b.extend_from_slice(&self.seed.to_le_bytes());
        b.extend_from_slice(&(self.task_params.len() as u32).to_le_bytes());
        self.task_params.iter().for_each(|v| f(&mut b, v));
        match &self.state {
            None => b.push(0),
            Some(s) => {
                b.push(1);
                b.extend_from_slice(&s.seed.to_le_bytes());
                b.extend_from_slice(&s.step_count.to_le_bytes());
                f(&mut b, &s.lambda);
                s.sigma.iter().for_each(|v| f(&mut b, v));
                s.nominal.iter().for_each(|v| f(&mut b, v));
            }
        }
        b
    }

    /// Serialized size in bytes.
    pub fn serialized_size(&self) -> usize {
        self.to_bytes().len()
    }
}

/// Reads little-endian values off the front of a byte slice.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        if self.0.len() < N {
            return Err(FmuError::BadSerializedState("it ends early".into()));
        }
        let (h, t) = self.0.split_at(N);
        self.0 = t;
        let mut a = [0u8; N];
        a.copy_from_slice(h);
        Ok(a)
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn f64s(&mut self, n: usize) -> Result<Vec<f64>> {
        // n comes from the blob: never more than the bytes that are there.
        if self.0.len() / 8 < n {
            return Err(FmuError::BadSerializedState("it ends early".into()));
        }
        (0..n).map(|_| self.f64()).collect()
    }
}

/// One co-simulation instance of the MPPI controller.
pub struct ControllerInstance {
    spec: ControllerSpec,
    fingerprint: String,
    scripts: Option<PathBuf>,
    ctrl: Controller,
    /// Phase, time and stop time.
    pub life: Lifecycle,
    obs: Vec<f64>,
    action: Vec<f64>,
    lambda: f64,
    sigma: Vec<f64>,
    /// The task parameters' values, in [`task_param_names`]' order.
    task_params: Vec<f64>,
    horizon: u64,
    rollouts: u64,
    seed: u64,
    dt: f64,
}

impl std::fmt::Debug for ControllerInstance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerInstance")
            .field("spec", &self.spec.name)
            .field("phase", &self.life.phase)
            .field("time", &self.life.time)
            .finish()
    }
}

fn ctrl_err(e: hetbo_control::ControlError) -> FmuError {
    FmuError::Controller(e.to_string())
}

/// The fingerprint of an export: its token, model, T, M, cost and the
/// hetbo version that serialises its states.
fn fingerprint(token: &str, spec: &ControllerSpec) -> String {
    let cost = match &spec.cost {
        hetbo_control::CostSource::Builtin => "the Rust cost".to_string(),
        hetbo_control::CostSource::Script { experiment } => format!("the Lua task {experiment}"),
    };
    format!(
        "`{token}` ({}, T = {}, M = {}, {cost}, hetbo-fmu {})",
        spec.model,
        spec.horizon,
        spec.rollouts,
        env!("CARGO_PKG_VERSION")
    )
}

impl ControllerInstance {
    /// Reads `controller.json` (and, for a script cost, the scripts under
    /// `scripts/`) from the FMU's resources directory and builds the
    /// controller. `token` must be the GUID (FMI 2.0) or instantiation
    /// token (FMI 3.0) the spec was exported with; `term` is what the
    /// caller's FMI version calls it, for the messages.
    pub fn load(resources: &Path, token: &str, term: &str) -> Result<Self> {
        let file = resources.join("controller.json");
        let text = std::fs::read_to_string(&file)
            .map_err(|e| FmuError::Resource(format!("{}: cannot read: {e}", file.display())))?;
        let want = crate::xml::controller_guid(&text);
        if want != token {
            return Err(FmuError::Resource(format!(
                "{} belongs to {term} `{want}`, not `{token}` (the modelDescription.xml and resources/ come from different exports)",
                file.display()
            )));
        }
        let spec = ControllerSpec::from_json(&text)
            .map_err(|e| FmuError::Resource(format!("{}: {e}", file.display())))?;
        let scripts = match spec.cost {
            hetbo_control::CostSource::Builtin => None,
            hetbo_control::CostSource::Script { .. } => Some(resources.join("scripts")),
        };
        let mut c = Self::new(spec, scripts)?;
        c.fingerprint = fingerprint(token, &c.spec);
        Ok(c)
    }

    /// An instance of `spec`; a script cost is loaded from `scripts`.
    pub fn new(spec: ControllerSpec, scripts: Option<PathBuf>) -> Result<Self> {
        let ctrl = Controller::new(&spec, scripts.as_deref()).map_err(ctrl_err)?;
        let (nu, no) = (spec.action_names.len(), spec.obs_names.len());
        if nu != ctrl.model().action_dim() || no != ctrl.model().state_dim() {
            return Err(FmuError::Resource(format!(
                "controller.json names {no} observations and {nu} actions, model `{}` has {} and {}",
                spec.model,
                ctrl.model().state_dim(),
                ctrl.model().action_dim()
            )));
        }
        // The variables are the spec's; the cost must read exactly those.
        let names: Vec<&str> = match spec.cost {
            hetbo_control::CostSource::Builtin => Vec::new(),
            hetbo_control::CostSource::Script { .. } => {
                spec.task_params.iter().map(|(n, _)| n.as_str()).collect()
            }
        };
        if names != ctrl.task_param_names() {
            return Err(FmuError::Resource(format!(
                "controller.json lists the task parameters [{}], the task of `{}` declares [{}] (export it again)",
                names.join(", "),
                spec.name,
                ctrl.task_param_names().join(", ")
            )));
        }
        let dt = ctrl.model().dt();
        Ok(Self {
            task_params: task_param_starts(&spec),
            fingerprint: fingerprint(&crate::xml::controller_guid(&spec.to_json()), &spec),
            obs: vec![0.0; no],
            action: vec![0.0; nu],
            lambda: spec.lambda,
            sigma: spec.sigma.clone(),
            horizon: spec.horizon as u64,
            rollouts: spec.rollouts as u64,
            seed: spec.seed,
            life: Lifecycle::default(),
            dt,
            spec,
            scripts,
            ctrl,
        })
    }

    /// The spec in use.
    pub fn spec(&self) -> &ControllerSpec {
        &self.spec
    }

    /// What a serialized state must carry to be restored here: the export's
    /// token and its model, T, M, cost and hetbo version.
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// Refuses T, M whose controller would pass the memory cap.
    fn check_size(&self, horizon: u64, rollouts: u64) -> Result<()> {
        let mut s = self.spec.clone();
        s.horizon = horizon as usize;
        s.rollouts = rollouts as usize;
        s.check_memory().map(|_| ()).map_err(ctrl_err)
    }

    /// Number of variables before `time`'s reference, shared by both FMI
    /// versions (the task parameters come after `time`).
    pub fn var_count(&self) -> usize {
        let (nu, no) = (self.action.len(), self.obs.len());
        nu + no + 1 + nu + 3
    }

    /// FMI 3.0's `time`: the reference after the variables of
    /// [`ControllerInstance::var_count`], before the task parameters.
    pub fn time_vr(&self) -> u32 {
        self.var_count() as u32
    }

    /// One past the last value reference: after `time` and the task
    /// parameters.
    pub fn vr_end(&self) -> u32 {
        (self.var_count() + 1 + self.task_params.len()) as u32
    }

    /// Number of task-parameter variables (0 for a built-in cost).
    pub fn task_param_count(&self) -> usize {
        self.task_params.len()
    }

    /// Resolves a value reference.
    pub fn var(&self, vr: u32) -> Result<CtrlVar> {
        let (nu, no) = (self.action.len(), self.obs.len());
        let i = vr as usize;
        Ok(if i < nu {
            CtrlVar::Action(i)
        } else if i < nu + no {
            CtrlVar::Obs(i - nu)
        } else if i == nu + no {
            CtrlVar::Lambda
        } else if i < nu + no + 1 + nu {
            CtrlVar::Sigma(i - nu - no - 1)
        } else if i == 2 * nu + no + 1 {
            CtrlVar::Horizon
        } else if i == 2 * nu + no + 2 {
            CtrlVar::Rollouts
        } else if i == 2 * nu + no + 3 {
            CtrlVar::Seed
        } else if i > self.var_count() && i < self.vr_end() as usize {
            CtrlVar::TaskParam(i - self.var_count() - 1)
        } else {
            return Err(FmuError::BadValueReference {
                vr,
                count: self.var_count() + self.task_params.len(),
            });
        })
    }

    fn name(&self, v: CtrlVar) -> String {
        match v {
            CtrlVar::Action(i) => self.spec.action_names[i].clone(),
            CtrlVar::Obs(i) => self.spec.obs_names[i].clone(),
            CtrlVar::Lambda => "lambda".into(),
            CtrlVar::Sigma(i) => sigma_names(&self.spec)[i].clone(),
            CtrlVar::Horizon => "horizon".into(),
            CtrlVar::Rollouts => "rollouts".into(),
            CtrlVar::Seed => "seed".into(),
            CtrlVar::TaskParam(i) => task_param_names(&self.spec)[i].clone(),
        }
    }

    /// The variable behind `vr` if it is a real one.
    fn real_var(&self, vr: u32) -> Result<CtrlVar> {
        let v = self.var(vr)?;
        if v.is_integer() {
            return Err(FmuError::WrongType {
                name: self.name(v),
                kind: "an integer (FMI 3.0 UInt64, FMI 2.0 Integer)",
            });
        }
        Ok(v)
    }

    /// The variable behind `vr` if it is an integer one.
    fn int_var(&self, vr: u32) -> Result<CtrlVar> {
        let v = self.var(vr)?;
        if !v.is_integer() {
            return Err(FmuError::WrongType {
                name: self.name(v),
                kind: "a real (FMI 3.0 Float64, FMI 2.0 Real)",
            });
        }
        Ok(v)
    }

    /// Value of one real variable.
    pub fn get(&self, vr: u32) -> Result<f64> {
        Ok(match self.real_var(vr)? {
            CtrlVar::Action(i) => self.action[i],
            CtrlVar::Obs(i) => self.obs[i],
            CtrlVar::Lambda => self.lambda,
            CtrlVar::Sigma(i) => self.sigma[i],
            CtrlVar::TaskParam(i) => self.task_params[i],
            CtrlVar::Horizon | CtrlVar::Rollouts | CtrlVar::Seed => {
                unreachable!("real_var refuses integers")
            }
        })
    }

    /// Value of one integer variable (horizon, rollouts, seed).
    pub fn get_int(&self, vr: u32) -> Result<u64> {
        Ok(match self.int_var(vr)? {
            CtrlVar::Horizon => self.horizon,
            CtrlVar::Rollouts => self.rollouts,
            _ => self.seed,
        })
    }

    /// Sets one integer variable before initialization ends: horizon and
    /// rollouts in [1, [`SIZE_MAX`]] with T × M within the memory cap, the
    /// seed in [0, [`SEED_MAX`]]. `value` is as wide as any FMI integer
    /// type, so a negative one is refused by name too.
    pub fn set_int(&mut self, vr: u32, value: i128) -> Result<()> {
        let v = self.int_var(vr)?;
        self.life.check_fixed(|| self.name(v))?;
        let (lo, hi) = match v {
            CtrlVar::Seed => (0, SEED_MAX),
            _ => (1, SIZE_MAX),
        };
        if value < i128::from(lo) || value > i128::from(hi) {
            return Err(FmuError::OutOfRange {
                name: self.name(v),
                value: value.to_string(),
                range: format!("[{lo}, {hi}]"),
            });
        }
        let value = value as u64;
        match v {
            CtrlVar::Horizon => {
                self.check_size(value, self.rollouts)?;
                self.horizon = value;
            }
            CtrlVar::Rollouts => {
                self.check_size(self.horizon, value)?;
                self.rollouts = value;
            }
            _ => self.seed = value,
        }
        Ok(())
    }

    /// Sets one real variable: observations any time, λ, σ_ε and the task
    /// parameters any time (they reach the sampler, the weights and the
    /// cost at the next step).
    pub fn set(&mut self, vr: u32, value: f64) -> Result<()> {
        let v = self.real_var(vr)?;
        FmuError::check_finite(value, || self.name(v))?;
        match v {
            CtrlVar::Action(_) => return Err(FmuError::output(self.name(v))),
            CtrlVar::Obs(i) => self.obs[i] = value,
            CtrlVar::Lambda | CtrlVar::Sigma(_) => {
                let (mut l, mut s) = (self.lambda, self.sigma.clone());
                match v {
                    CtrlVar::Lambda => l = value,
                    CtrlVar::Sigma(i) => s[i] = value,
                    _ => {}
                }
                // Checked now, so a bad value is refused at the call that set it.
                self.ctrl.set_lambda_sigma(l, &s).map_err(ctrl_err)?;
                (self.lambda, self.sigma) = (l, s);
            }
            CtrlVar::TaskParam(i) => {
                let mut p = self.task_params.clone();
                p[i] = value;
                self.ctrl.set_task_params(&p).map_err(ctrl_err)?;
                self.task_params = p;
            }
            CtrlVar::Horizon | CtrlVar::Rollouts | CtrlVar::Seed => {
                unreachable!("real_var refuses integers")
            }
        }
        Ok(())
    }

    /// Exit initialization mode: the controller is rebuilt with the final
    /// fixed parameters and starts its episode at `seed`.
    pub fn exit_init(&mut self) -> Result<()> {
        self.life.exit_init(|| {
            let mut spec = self.spec.clone();
            spec.lambda = self.lambda;
            spec.sigma = self.sigma.clone();
            spec.horizon = self.horizon as usize;
            spec.rollouts = self.rollouts as usize;
            spec.seed = self.seed;
            // Checked again here: the sizes may have come from a restored state.
            spec.check_memory().map_err(ctrl_err)?;
            if spec != self.spec {
                self.ctrl = Controller::new(&spec, self.scripts.as_deref()).map_err(ctrl_err)?;
            }
            // The values in force (set before, or by a restored state): the
            // task parameters through the cost's hook, without a rebuild.
            self.ctrl
                .set_lambda_sigma(self.lambda, &self.sigma)
                .map_err(ctrl_err)?;
            self.ctrl
                .set_task_params(&self.task_params)
                .map_err(ctrl_err)?;
            self.ctrl.reset(self.seed);
            Ok(())
        })
    }

    /// Reset: back to the state after instantiation (the exported start values).
    pub fn reset(&mut self) -> Result<()> {
        let fingerprint = std::mem::take(&mut self.fingerprint);
        *self = Self::new(self.spec.clone(), self.scripts.clone())?;
        self.fingerprint = fingerprint;
        Ok(())
    }

    /// One communication step = one control step: one MPPI step on the
    /// current observation; the action is the output until the next step.
    pub fn do_step(&mut self, current: f64, h: f64) -> Result<()> {
        let dt = self.dt;
        self.life.check_step(current, h, || {
            if !h.is_finite() || (h - dt).abs() > 1e-9 * dt {
                return Err(FmuError::ControlStep { h, dt });
            }
            Ok(())
        })?;
        match self.ctrl.step(&self.obs) {
            Ok(a) => self.action.copy_from_slice(a),
            Err(e) => {
                // A script or MPPI failure leaves the controller mid-step.
                self.life.phase = Phase::Error;
                return Err(ctrl_err(e));
            }
        }
        self.life.time = current + h;
        Ok(())
    }

    /// FMU state.
    pub fn snapshot(&self) -> CtrlSnapshot {
        CtrlSnapshot {
            fingerprint: self.fingerprint.clone(),
            phase: self.life.phase,
            time: self.life.time,
            obs: self.obs.clone(),
            action: self.action.clone(),
            horizon: self.horizon,
            rollouts: self.rollouts,
            seed: self.seed,
            state: matches!(
                self.life.phase,
                Phase::StepMode | Phase::Terminated | Phase::Error
            )
            .then(|| self.ctrl.state()),
            lambda: self.lambda,
            sigma: self.sigma.clone(),
            task_params: self.task_params.clone(),
        }
    }

    /// Returns to a snapshot of this controller.
    pub fn restore(&mut self, s: &CtrlSnapshot) -> Result<()> {
        self.check_fingerprint(&s.fingerprint)?;
        if s.obs.len() != self.obs.len()
            || s.action.len() != self.action.len()
            || s.task_params.len() != self.task_params.len()
        {
            return Err(FmuError::BadSerializedState(format!(
                "it has {} observations, {} actions and {} task parameters, this controller {}, {} and {}",
                s.obs.len(),
                s.action.len(),
                s.task_params.len(),
                self.obs.len(),
                self.action.len(),
                self.task_params.len()
            )));
        }
        if let Some(st) = &s.state {
            let built = (
                self.ctrl.mppi().params().horizon() as u64,
                self.ctrl.mppi().params().rollouts() as u64,
            );
            if built != (s.horizon, s.rollouts) {
                let mut spec = self.spec.clone();
                spec.horizon = s.horizon as usize;
                spec.rollouts = s.rollouts as usize;
                self.ctrl = Controller::new(&spec, self.scripts.as_deref()).map_err(ctrl_err)?;
            }
            self.ctrl
                .restore(st)
                .map_err(|e| FmuError::BadSerializedState(e.to_string()))?;
        }
        self.ctrl
            .set_task_params(&s.task_params)
            .map_err(|e| FmuError::BadSerializedState(e.to_string()))?;
        self.life.phase = s.phase;
        self.life.time = s.time;
        self.obs.clone_from(&s.obs);
        self.action.clone_from(&s.action);
        self.horizon = s.horizon;
        self.rollouts = s.rollouts;
        self.seed = s.seed;
        self.lambda = s.lambda;
        self.sigma.clone_from(&s.sigma);
        self.task_params.clone_from(&s.task_params);
        Ok(())
    }

    /// Refuses a state saved by another export.
    fn check_fingerprint(&self, theirs: &str) -> Result<()> {
        if theirs == self.fingerprint {
            return Ok(());
        }
        Err(FmuError::BadSerializedState(format!(
            "it was saved by the controller FMU {theirs}; this is {}",
            self.fingerprint
        )))
    }

    /// Parses [`CtrlSnapshot::to_bytes`] output for this controller.
    pub fn snapshot_from_bytes(&self, bytes: &[u8]) -> Result<CtrlSnapshot> {
        let bad = |m: &str| FmuError::BadSerializedState(m.into());
        if bytes.len() >= 8 && &bytes[..7] == CTRL_TAG_FAMILY && &bytes[..8] != CTRL_TAG {
            return Err(bad(
                "it was saved by a hetbo version with another state format",
            ));
        }
        if bytes.len() < 8 || &bytes[..8] != CTRL_TAG {
            return Err(bad("it is not a hetbo MPPI controller state"));
        }
        let mut r = Reader(&bytes[8..]);
        let n = r.u32()? as usize;
        if n > FINGERPRINT_MAX || r.0.len() < n {
            return Err(bad("its fingerprint is cut off or too long"));
        }
        let (fp, rest) = r.0.split_at(n);
        r.0 = rest;
        let fingerprint = std::str::from_utf8(fp)
            .map_err(|_| bad("its fingerprint is not UTF-8"))?
            .to_string();
        self.check_fingerprint(&fingerprint)?;
        let phase = Phase::from_code(r.u32()?).ok_or_else(|| bad("unknown phase"))?;
        let (nu, no, horizon) = (r.u32()? as usize, r.u32()? as usize, r.u32()? as u64);
        if nu != self.action.len() || no != self.obs.len() {
            return Err(bad("it belongs to a controller of other dimensions"));
        }
        if horizon == 0 || horizon > SIZE_MAX {
            return Err(bad("its horizon is out of range"));
        }
        let time = r.f64()?;
        let obs = r.f64s(no)?;
        let action = r.f64s(nu)?;
        let lambda = r.f64()?;
        let sigma = r.f64s(nu)?;
        let rollouts = r.u64()?;
        let seed = r.u64()?;
        if rollouts == 0 || rollouts > SIZE_MAX || seed > SEED_MAX {
            return Err(bad("its rollouts or seed are out of range"));
        }
        let np = r.u32()? as usize;
        if np != self.task_params.len() {
            return Err(bad("it belongs to a controller of other task parameters"));
        }
        let task_params = r.f64s(np)?;
        if task_params.iter().any(|v| !v.is_finite()) {
            return Err(bad("a task parameter in it is not finite"));
        }
        let state = match r.take::<1>()?[0] {
            0 => None,
            1 => {
                let (cseed, step_count, l) = (r.u64()?, r.u64()?, r.f64()?);
                let s = r.f64s(nu)?;
                let n = horizon as usize * nu;
                if r.0.len() != 8 * n {
                    return Err(bad("its nominal sequence has the wrong length"));
                }
                Some(ControllerState {
                    seed: cseed,
                    step_count,
                    lambda: l,
                    sigma: s,
                    nominal: r.f64s(n)?,
                })
            }
            _ => return Err(bad("bad controller-state flag")),
        };
        if !r.0.is_empty() {
            return Err(bad("it has trailing bytes"));
        }
        Ok(CtrlSnapshot {
            fingerprint,
            phase,
            time,
            obs,
            action,
            horizon,
            rollouts,
            seed,
            state,
            lambda,
            sigma,
            task_params,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stepping(spec: &ControllerSpec) -> ControllerInstance {
        let mut c = ControllerInstance::new(spec.clone(), None).unwrap();
        c.life.setup(0.0, None).unwrap();
        c.life.enter_init().unwrap();
        c.exit_init().unwrap();
        c
    }

    fn spec() -> ControllerSpec {
        ControllerSpec::builtin("pendulum", 0.5, vec![2.0], 8, 16, 11).unwrap()
    }

    /// The instance's actions are the controller's, stepped by hand.
    #[test]
    fn do_step_is_one_controller_step() {
        let s = spec();
        let mut c = stepping(&s);
        let mut reference = Controller::new(&s, None).unwrap();
        let m = *reference.model();
        let mut x = m.initial_state();
        let mut next = vec![0.0; 2];
        for k in 0..20 {
            c.set(1, x[0]).unwrap();
            c.set(2, x[1]).unwrap();
            c.do_step(k as f64 * 0.05, 0.05).unwrap();
            let want = reference.step(&x).unwrap().to_vec();
            assert_eq!(c.get(0).unwrap(), want[0]);
            m.step(&x, &want, &mut next);
            x.clone_from(&next);
        }
    }

    #[test]
    fn snapshot_bytes_round_trip_and_restore() {
        let mut c = stepping(&spec());
        for k in 0..5 {
            c.set(1, 3.0 - 0.1 * k as f64).unwrap();
            c.do_step(k as f64 * 0.05, 0.05).unwrap();
        }
        let snap = c.snapshot();
        let bytes = snap.to_bytes();
        let back = c.snapshot_from_bytes(&bytes).unwrap();
        assert_eq!(back, snap);
        c.do_step(0.25, 0.05).unwrap();
        let a = c.get(0).unwrap();
        c.set(3, 0.9).unwrap(); // λ
        c.do_step(0.30, 0.05).unwrap();
        c.restore(&back).unwrap();
        assert_eq!(c.get(3).unwrap(), 0.5);
        c.do_step(0.25, 0.05).unwrap();
        assert_eq!(c.get(0).unwrap(), a);
        assert!(c.snapshot_from_bytes(&bytes[..bytes.len() - 1]).is_err());
        assert!(c.snapshot_from_bytes(b"HBFMUST1....").is_err());
    }

    #[test]
    fn refusals() {
        let mut c = ControllerInstance::new(spec(), None).unwrap();
        // vr: 0 torque, 1 theta, 2 theta_dot, 3 lambda, 4 sigma, 5 T, 6 M, 7 seed.
        assert!(matches!(c.set(0, 1.0), Err(FmuError::NotSettable { .. })));
        assert!(matches!(
            c.set(1, f64::NAN),
            Err(FmuError::NonFinite { .. })
        ));
        assert!(matches!(c.set(3, -1.0), Err(FmuError::Controller(_))));
        // T, M and the seed are integers: the real functions refuse them.
        assert!(matches!(c.set(5, 2.5), Err(FmuError::WrongType { .. })));
        assert!(matches!(c.set(5, 4.0), Err(FmuError::WrongType { .. })));
        assert!(matches!(c.get(5), Err(FmuError::WrongType { .. })));
        assert!(matches!(c.set_int(3, 1), Err(FmuError::WrongType { .. })));
        assert!(matches!(c.get(8), Err(FmuError::BadValueReference { .. })));
        c.set_int(5, 4).unwrap();
        c.set_int(7, 99).unwrap();
        assert_eq!(c.get_int(7).unwrap(), 99);
        c.life.setup(0.0, None).unwrap();
        c.life.enter_init().unwrap();
        c.exit_init().unwrap();
        assert_eq!(c.ctrl.mppi().params().horizon(), 4);
        assert_eq!(c.ctrl.mppi().seed(), 99);
        assert!(matches!(c.set_int(6, 8), Err(FmuError::NotSettable { .. })));
        assert!(matches!(
            c.do_step(0.0, 0.1),
            Err(FmuError::ControlStep { .. })
        ));
        assert!(matches!(
            c.do_step(1.0, 0.05),
            Err(FmuError::TimeMismatch { .. })
        ));
        c.do_step(0.0, 0.05).unwrap();
    }

    /// Zero sizes, seeds from 2^53 on, negatives and sizes past the range
    /// are refused by name at set time; nothing is changed silently.
    #[test]
    fn out_of_range_integers_are_refused_at_set() {
        let mut c = ControllerInstance::new(spec(), None).unwrap();
        for (vr, v, range) in [
            (5, 0, "[1, 10000000]"),
            (6, 0, "[1, 10000000]"),
            (5, -3, "[1, 10000000]"),
            (6, 10_000_001, "[1, 10000000]"),
            (7, 1 << 53, "[0, 9007199254740991]"),
            (7, -1, "[0, 9007199254740991]"),
        ] {
            let e = c.set_int(vr, v).unwrap_err().to_string();
            assert!(e.contains(range) && e.contains(&v.to_string()), "{e}");
        }
        assert_eq!((c.get_int(5).unwrap(), c.get_int(6).unwrap()), (8, 16));
        c.set_int(7, (1 << 53) - 1).unwrap();
        c.set_int(5, 1).unwrap();
        c.set_int(6, 1).unwrap();
    }

    /// T = 10^7 with M = 512 would need ~205 GB: refused at set with the
    /// bytes, and the instance keeps its sizes.
    #[test]
    fn sizes_past_the_memory_cap_are_refused_at_set_and_at_init() {
        let mut c = ControllerInstance::new(spec(), None).unwrap();
        c.set_int(6, 512).unwrap();
        let e = c.set_int(5, 10_000_000).unwrap_err().to_string();
        assert!(e.contains("needs 204880024584 bytes"), "{e}");
        assert!(e.contains("4294967296"), "{e}");
        assert_eq!(c.get_int(5).unwrap(), 8);
        // Either order: T first with M = 1 fits, then M = 512 does not.
        c.set_int(6, 1).unwrap();
        c.set_int(5, 10_000_000).unwrap();
        assert!(c.set_int(6, 512).unwrap_err().to_string().contains("bytes"));
        // Sizes that arrive by a restored state are checked at initialization.
        let mut snap = ControllerInstance::new(spec(), None).unwrap().snapshot();
        snap.horizon = 10_000_000;
        snap.rollouts = 512;
        let mut d = ControllerInstance::new(spec(), None).unwrap();
        d.restore(&snap).unwrap();
        d.life.setup(0.0, None).unwrap();
        d.life.enter_init().unwrap();
        let e = d.exit_init().unwrap_err().to_string();
        assert!(e.contains("needs 204880024584 bytes"), "{e}");
    }

    /// A state of a T = 10, M = 10 export is refused by a T = 20, M = 512
    /// one, naming both; the same export takes it.
    #[test]
    fn a_state_of_another_export_is_refused_by_name() {
        let small = ControllerSpec::builtin("pendulum", 0.6, vec![2.0], 10, 10, 1).unwrap();
        let big = ControllerSpec::builtin("pendulum", 0.5, vec![2.0], 20, 512, 1).unwrap();
        let mut a = stepping(&small);
        a.set(1, 3.0).unwrap();
        a.do_step(0.0, 0.05).unwrap();
        let bytes = a.snapshot().to_bytes();
        let b = stepping(&big);
        let e = b.snapshot_from_bytes(&bytes).unwrap_err().to_string();
        assert!(
            e.contains("T = 10, M = 10") && e.contains("T = 20, M = 512"),
            "{e}"
        );
        assert!(
            e.contains(a.fingerprint()) && e.contains(b.fingerprint()),
            "{e}"
        );
        let mut b = b;
        assert!(b.restore(&a.snapshot()).is_err());
        assert_eq!(a.snapshot_from_bytes(&bytes).unwrap(), a.snapshot());
        // The earlier format (tag HBMPPIS1) is named as such.
        let mut old = bytes.clone();
        old[7] = b'1';
        let e = a.snapshot_from_bytes(&old).unwrap_err().to_string();
        assert!(e.contains("another state format"), "{e}");
    }

    fn scripts() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts")
    }

    /// The shipped cart-pole with its weights as task parameters, sorted
    /// by name (w_angle, w_omega, w_pos, w_vel), w_angle as given.
    fn weights_spec(w_angle: f64) -> ControllerSpec {
        let mut s = ControllerSpec::builtin("cartpole", 1.0, vec![2.0], 10, 64, 5).unwrap();
        s.cost = hetbo_control::CostSource::Script {
            experiment: "experiments/cartpole_weights.lua".into(),
        };
        s.task_params = [
            ("w_angle", w_angle),
            ("w_omega", 1.0),
            ("w_pos", 1.0),
            ("w_vel", 1.0),
        ]
        .map(|(n, v)| (n.to_string(), v))
        .to_vec();
        s
    }

    // cart-pole: nu = 1, no = 4; λ 5, σ 6, T 7, M 8, seed 9, FMI 3.0 time 10.
    const W_ANGLE: u32 = 11;

    fn weights(w_angle: f64) -> ControllerInstance {
        ControllerInstance::new(weights_spec(w_angle), Some(scripts())).unwrap()
    }

    fn init(c: &mut ControllerInstance) {
        c.life.setup(0.0, None).unwrap();
        c.life.enter_init().unwrap();
        c.exit_init().unwrap();
    }

    /// Observations to feed a cart-pole controller, one per step.
    fn obs(k: usize) -> [f64; 4] {
        let t = k as f64 * 0.1;
        [0.2 * t.sin(), 0.1, 0.4 - 0.05 * t, -0.2 * t.cos()]
    }

    fn step_on(c: &mut ControllerInstance, k: usize) -> f64 {
        for (i, v) in obs(k).into_iter().enumerate() {
            c.set(1 + i as u32, v).unwrap();
        }
        c.do_step(k as f64 * c.dt, c.dt).unwrap();
        c.get(0).unwrap()
    }

    /// Every reference of the same model with the built-in cost is where it
    /// was; `time`'s stays free; the task parameters come after it.
    #[test]
    fn task_parameters_come_after_time_and_keep_the_old_references() {
        let rust = ControllerSpec::builtin("cartpole", 1.0, vec![2.0], 10, 64, 5).unwrap();
        let old = ControllerInstance::new(rust.clone(), None).unwrap();
        let new = weights(500.0);
        assert_eq!((old.var_count(), new.var_count()), (10, 10));
        assert_eq!((old.time_vr(), new.time_vr()), (10, 10));
        for vr in 0..10 {
            assert_eq!(old.var(vr).unwrap(), new.var(vr).unwrap(), "vr {vr}");
        }
        assert!(matches!(
            new.var(10),
            Err(FmuError::BadValueReference { .. })
        ));
        for (i, vr) in (11..15).enumerate() {
            assert_eq!(new.var(vr).unwrap(), CtrlVar::TaskParam(i));
        }
        let e = new.var(15).unwrap_err().to_string();
        assert!(e.contains("value reference 15"), "{e}");
        assert_eq!((old.vr_end(), new.vr_end()), (11, 15));
        assert_eq!(
            &parameter_names(&new.spec)[..5],
            &parameter_names(&rust)[..]
        );
        assert_eq!(
            &parameter_names(&new.spec)[5..],
            ["task.w_angle", "task.w_omega", "task.w_pos", "task.w_vel"]
        );
        assert_eq!(new.get(W_ANGLE).unwrap(), 500.0);
        assert_eq!(new.get(13).unwrap(), 1.0);
        // A built-in cost has no parameters, whatever the spec carries.
        let mut b = weights_spec(50.0);
        b.cost = hetbo_control::CostSource::Builtin;
        let b = ControllerInstance::new(b, None).unwrap();
        assert_eq!((b.vr_end(), b.task_param_count()), (11, 0));
        assert!(b.get(W_ANGLE).is_err());
    }

    /// w_angle set on an instance exported at 500, before initialisation,
    /// gives the actions of an instance exported at 50.
    #[test]
    fn a_task_parameter_set_before_init_is_the_export_at_that_value() {
        let mut want = weights(50.0);
        init(&mut want);
        let mut got = weights(500.0);
        got.set(W_ANGLE, 50.0).unwrap();
        init(&mut got);
        let mut other = weights(500.0);
        init(&mut other);
        let mut differ = 0;
        for k in 0..15 {
            let a = step_on(&mut got, k);
            assert_eq!(a, step_on(&mut want, k), "step {k}");
            differ += usize::from(a != step_on(&mut other, k));
        }
        assert!(
            differ > 10,
            "w_angle 50 and 500 give other actions at only {differ} steps"
        );
        assert_eq!(got.get(W_ANGLE).unwrap(), 50.0);
        // Reset returns to the exported value.
        got.reset().unwrap();
        assert_eq!(got.get(W_ANGLE).unwrap(), 500.0);
    }

    /// Set between steps, w_angle changes the actions from that step on:
    /// they are those of a controller built at the new value (not through
    /// the setter) from the state the instance had.
    #[test]
    fn a_task_parameter_set_between_steps_changes_the_next_steps() {
        let mut c = weights(500.0);
        init(&mut c);
        let mut same = weights(500.0);
        init(&mut same);
        for k in 0..5 {
            assert_eq!(step_on(&mut c, k), step_on(&mut same, k));
        }
        let mut reference = Controller::new(&weights_spec(50.0), Some(&scripts())).unwrap();
        reference.restore(&c.ctrl.state()).unwrap();
        c.set(W_ANGLE, 50.0).unwrap();
        let mut differ = 0;
        for k in 5..15 {
            let a = step_on(&mut c, k);
            assert_eq!(a, reference.step(&obs(k)).unwrap()[0], "step {k}");
            differ += usize::from(a != step_on(&mut same, k));
        }
        assert!(differ > 5, "the change moved only {differ} actions");
    }

    #[test]
    fn bad_task_parameter_values_and_types_are_refused_by_name() {
        let mut c = weights(500.0);
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = c.set(W_ANGLE, v).unwrap_err();
            assert!(matches!(e, FmuError::NonFinite { .. }), "{e}");
            assert!(e.to_string().contains("task.w_angle"), "{e}");
        }
        assert_eq!(c.get(W_ANGLE).unwrap(), 500.0);
        let e = c.set_int(W_ANGLE, 3).unwrap_err();
        assert!(matches!(e, FmuError::WrongType { .. }) && e.to_string().contains("task.w_angle"));
        assert!(matches!(c.get_int(14), Err(FmuError::WrongType { .. })));
        assert!(matches!(
            c.set(15, 1.0),
            Err(FmuError::BadValueReference { .. })
        ));
        init(&mut c);
        let e = c.set(12, f64::NAN).unwrap_err().to_string();
        assert!(e.contains("task.w_omega"), "{e}");
        // Tunable: settable in step mode.
        c.set(12, 2.0).unwrap();
        assert_eq!(c.get(12).unwrap(), 2.0);
    }

    /// A serialized state carries the task parameters: restored, the value
    /// and the actions after it are those at the save.
    #[test]
    fn a_state_carries_the_task_parameters() {
        let mut c = weights(500.0);
        init(&mut c);
        c.set(W_ANGLE, 80.0).unwrap();
        for k in 0..3 {
            step_on(&mut c, k);
        }
        let bytes = c.snapshot().to_bytes();
        let want: Vec<f64> = (3..6).map(|k| step_on(&mut c, k)).collect();
        c.set(W_ANGLE, 9000.0).unwrap();
        let back = c.snapshot_from_bytes(&bytes).unwrap();
        c.restore(&back).unwrap();
        assert_eq!(c.get(W_ANGLE).unwrap(), 80.0);
        let got: Vec<f64> = (3..6).map(|k| step_on(&mut c, k)).collect();
        assert_eq!(got, want);
        // A fresh instance, from the bytes alone.
        let mut d = weights(500.0);
        d.restore(&d.snapshot_from_bytes(&bytes).unwrap()).unwrap();
        assert_eq!(d.get(W_ANGLE).unwrap(), 80.0);
        let got: Vec<f64> = (3..6).map(|k| step_on(&mut d, k)).collect();
        assert_eq!(got, want);
    }

    /// A controller.json whose task parameters are not the task's is
    /// refused at load, naming both lists.
    #[test]
    fn a_spec_without_every_task_parameter_is_refused() {
        let mut s = weights_spec(500.0);
        s.task_params.remove(1);
        let e = ControllerInstance::new(s, Some(scripts()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[w_angle, w_pos, w_vel]") && e.contains("[w_angle, w_omega, w_pos, w_vel]"),
            "{e}"
        );
    }

    #[test]
    fn resources_are_checked_at_load() {
        let d = tempfile::tempdir().unwrap();
        let e = ControllerInstance::load(d.path(), "hetbo:1:mppi:0", "GUID").unwrap_err();
        assert!(e.to_string().contains("controller.json"), "{e}");
        let json = spec().to_json();
        std::fs::write(d.path().join("controller.json"), &json).unwrap();
        let e = ControllerInstance::load(d.path(), "hetbo:1:mppi:0", "GUID").unwrap_err();
        assert!(e.to_string().contains("different exports"), "{e}");
        assert!(e.to_string().contains("belongs to GUID"), "{e}");
        let e = ControllerInstance::load(d.path(), "hetbo:1:mppi:0", "instantiation token")
            .unwrap_err();
        assert!(
            e.to_string().contains("belongs to instantiation token"),
            "{e}"
        );
        ControllerInstance::load(d.path(), &crate::xml::controller_guid(&json), "GUID").unwrap();
    }
}
