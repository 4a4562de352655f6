//! One FMU instance: the state machine of FMI 2.0 / 3.0 co-simulation around
//! a built-in model. Pure Rust; `fmi2` (FMI 2.0) and `fmi3` (FMI 3.0) adapt it
//! to the two C APIs, so both run the very same instance code.

use crate::error::{FmuError, Result};
use crate::lifecycle::{Lifecycle, Phase};
use hetbo_mppi::{Builtin, Model};

/// What a value reference points at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Var {
    /// State entry `i` (output).
    State(usize),
    /// Action entry `i` (input).
    Input(usize),
    /// Initial state entry `i` (fixed parameter).
    Init(usize),
}

/// A copy of everything that determines the instance's future: the value
/// behind `fmi2FMUstate` / `fmi3FMUState`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSnapshot {
    /// Model name, so a snapshot is never applied to another model.
    pub model: &'static str,
    /// Phase at the time of the snapshot.
    pub phase: Phase,
    /// Simulation time.
    pub time: f64,
    /// Model state.
    pub state: Vec<f64>,
    /// Current inputs.
    pub input: Vec<f64>,
    /// Initial-state parameters.
    pub init: Vec<f64>,
}

const SNAP_TAG: &[u8; 8] = b"HBFMUST1";

impl PlantSnapshot {
    /// Serialized size: tag, phase, nx, nu (u32 each), then f64s
    /// time, state, input, init — all little-endian.
    pub fn serialized_size(&self) -> usize {
        8 + 12 + 8 * (1 + 2 * self.state.len() + self.input.len())
    }

    /// Little-endian bytes, see [`PlantSnapshot::serialized_size`].
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.serialized_size());
        out.extend_from_slice(SNAP_TAG);
        out.extend_from_slice(&self.phase.code().to_le_bytes());
        out.extend_from_slice(&(self.state.len() as u32).to_le_bytes());
        out.extend_from_slice(&(self.input.len() as u32).to_le_bytes());
        for v in std::iter::once(&self.time)
            .chain(&self.state)
            .chain(&self.input)
            .chain(&self.init)
        {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Parses bytes made by [`PlantSnapshot::to_bytes`] for `model`.
    pub fn from_bytes(model: &Builtin, bytes: &[u8]) -> Result<Self> {
        let bad = |m: String| FmuError::BadSerializedState(m);
        if bytes.len() < 20 || &bytes[..8] != SNAP_TAG {
            return Err(bad("it does not start with the hetbo FMU state tag".into()));
        }
        let u32_at =
            |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let phase = Phase::from_code(u32_at(8))
            .ok_or_else(|| bad(format!("unknown phase {}", u32_at(8))))?;
        let (nx, nu) = (u32_at(12) as usize, u32_at(16) as usize);
        if nx != model.state_dim() || nu != model.action_dim() {
            return Err(bad(format!(
                "it has {nx} states and {nu} inputs, the {} model has {} and {}",
                model.name(),
                model.state_dim(),
                model.action_dim()
            )));
        }
        let want = 20 + 8 * (1 + 2 * nx + nu);
        if bytes.len() != want {
            return Err(bad(format!("it is {} bytes, expected {want}", bytes.len())));
        }
        let vals: Vec<f64> = bytes[20..]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        Ok(Self {
            model: model.name(),
            phase,
            time: vals[0],
            state: vals[1..1 + nx].to_vec(),
            input: vals[1 + nx..1 + nx + nu].to_vec(),
            init: vals[1 + nx + nu..].to_vec(),
        })
    }
}

/// One co-simulation instance of a built-in model.
#[derive(Debug, Clone)]
pub struct PlantInstance {
    /// The model (the same type the controller rolls out).
    pub model: Builtin,
    /// Whether FMU state get/set/serialize is exported.
    pub state_support: bool,
    /// Phase, time and stop time.
    pub life: Lifecycle,
    /// Model state.
    pub state: Vec<f64>,
    /// Inputs (actions).
    pub input: Vec<f64>,
    /// Initial-state parameters.
    pub init: Vec<f64>,
    /// Scratch for the next state.
    next: Vec<f64>,
}

impl PlantInstance {
    /// A freshly instantiated model at its nominal initial state.
    pub fn new(model: Builtin, state_support: bool) -> Self {
        let init = model.initial_state();
        Self {
            model,
            state_support,
            life: Lifecycle::default(),
            state: init.clone(),
            input: vec![0.0; model.action_dim()],
            next: vec![0.0; model.state_dim()],
            init,
        }
    }

    /// Number of real variables (2·nx + nu).
    pub fn var_count(&self) -> usize {
        2 * self.model.state_dim() + self.model.action_dim()
    }

    /// Resolves a value reference.
    pub fn var(&self, vr: u32) -> Result<Var> {
        let (nx, nu) = (self.model.state_dim(), self.model.action_dim());
        let i = vr as usize;
        if i < nx {
            Ok(Var::State(i))
        } else if i < nx + nu {
            Ok(Var::Input(i - nx))
        } else if i < 2 * nx + nu {
            Ok(Var::Init(i - nx - nu))
        } else {
            Err(FmuError::BadValueReference {
                vr,
                count: self.var_count(),
            })
        }
    }

    /// The name of a variable, as in modelDescription.xml.
    pub fn var_name(&self, v: Var) -> String {
        match v {
            Var::State(i) => self.model.state_names()[i].to_string(),
            Var::Input(i) => crate::xml::input_name(&self.model, i),
            Var::Init(i) => format!("{}_init", self.model.state_names()[i]),
        }
    }

    /// fmi2GetReal for one reference.
    pub fn get(&self, vr: u32) -> Result<f64> {
        Ok(match self.var(vr)? {
            Var::State(i) => self.state[i],
            Var::Input(i) => self.input[i],
            Var::Init(i) => self.init[i],
        })
    }

    /// fmi2SetReal for one reference.
    pub fn set(&mut self, vr: u32, value: f64) -> Result<()> {
        let v = self.var(vr)?;
        FmuError::check_finite(value, || self.var_name(v))?;
        match v {
            Var::State(_) => return Err(FmuError::output(self.var_name(v))),
            Var::Input(i) => self.input[i] = value,
            Var::Init(i) => {
                self.life.check_fixed(|| self.var_name(v))?;
                self.init[i] = value;
                // Outputs are "calculated" from the initial state until the first step.
                self.state[i] = value;
            }
        }
        Ok(())
    }

    /// fmi2ExitInitializationMode.
    pub fn exit_init(&mut self) -> Result<()> {
        let (state, init) = (&mut self.state, &self.init);
        self.life.exit_init(|| {
            state.copy_from_slice(init);
            Ok(())
        })
    }

    /// fmi2Reset: back to the state after fmi2Instantiate.
    pub fn reset(&mut self) {
        *self = Self::new(self.model, self.state_support);
    }

    /// fmi2DoStep: h/dt model steps with the current inputs held.
    pub fn do_step(&mut self, current: f64, h: f64) -> Result<()> {
        let dt = self.model.dt();
        let n = self.life.check_step(current, h, || {
            let n = (h / dt).round();
            if !h.is_finite() || n < 1.0 || (n * dt - h).abs() > 1e-9 * h.max(dt) || n > 1e9 {
                return Err(FmuError::StepSize { h, dt });
            }
            Ok(n as u64)
        })?;
        for _ in 0..n {
            self.model.step(&self.state, &self.input, &mut self.next);
            std::mem::swap(&mut self.state, &mut self.next);
        }
        self.life.time = current + h;
        if !self.state.iter().all(|x| x.is_finite()) {
            self.life.phase = Phase::Error;
            return Err(FmuError::Diverged { t: self.life.time });
        }
        Ok(())
    }

    fn need_state(&self, op: &'static str) -> Result<()> {
        if self.state_support {
            Ok(())
        } else {
            Err(FmuError::NoStateSupport(op))
        }
    }

    /// fmi2GetFMUstate.
    pub fn snapshot(&self) -> Result<PlantSnapshot> {
        self.need_state("getFMUState")?;
        Ok(PlantSnapshot {
            model: self.model.name(),
            phase: self.life.phase,
            time: self.life.time,
            state: self.state.clone(),
            input: self.input.clone(),
            init: self.init.clone(),
        })
    }

    /// fmi2SetFMUstate.
    pub fn restore(&mut self, s: &PlantSnapshot) -> Result<()> {
        self.need_state("setFMUState")?;
        if s.model != self.model.name()
            || s.state.len() != self.state.len()
            || s.input.len() != self.input.len()
        {
            return Err(FmuError::BadSerializedState(format!(
                "the state belongs to model {}, this instance runs {}",
                s.model,
                self.model.name()
            )));
        }
        self.life.phase = s.phase;
        self.life.time = s.time;
        self.state.copy_from_slice(&s.state);
        self.input.copy_from_slice(&s.input);
        self.init.copy_from_slice(&s.init);
        Ok(())
    }

    /// Checks serialization is allowed (the same flag as get/set state).
    pub fn check_serialize(&self, op: &'static str) -> Result<()> {
        self.need_state(op)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stepping(name: &str) -> PlantInstance {
        let mut i = PlantInstance::new(Builtin::from_name(name).unwrap(), true);
        i.life.setup(0.0, None).unwrap();
        i.life.enter_init().unwrap();
        i.exit_init().unwrap();
        i
    }

    #[test]
    fn do_step_is_n_model_steps() {
        let mut i = stepping("pendulum");
        i.set(2, 1.5).unwrap();
        i.do_step(0.0, 0.15).unwrap();
        // Reference: three steps of the same model by hand.
        let m = Builtin::from_name("pendulum").unwrap();
        let mut s = m.initial_state();
        let mut n = vec![0.0; 2];
        for _ in 0..3 {
            m.step(&s, &[1.5], &mut n);
            s.copy_from_slice(&n);
        }
        assert_eq!(i.state, s);
        assert!((i.life.time - 0.15).abs() < 1e-15);
    }

    #[test]
    fn bad_step_sizes_and_times_are_errors() {
        let mut i = stepping("pendulum");
        assert!(matches!(
            i.do_step(0.0, 0.07),
            Err(FmuError::StepSize { .. })
        ));
        assert!(matches!(
            i.do_step(0.0, 0.0),
            Err(FmuError::StepSize { .. })
        ));
        assert!(matches!(
            i.do_step(0.0, f64::NAN),
            Err(FmuError::StepSize { .. })
        ));
        assert!(matches!(
            i.do_step(1.0, 0.05),
            Err(FmuError::TimeMismatch { .. })
        ));
        assert!(matches!(i.set(0, 1.0), Err(FmuError::NotSettable { .. })));
        assert!(matches!(
            i.set(2, f64::NAN),
            Err(FmuError::NonFinite { .. })
        ));
        assert!(matches!(i.set(3, 1.0), Err(FmuError::NotSettable { .. })));
        assert!(matches!(i.get(5), Err(FmuError::BadValueReference { .. })));
    }

    #[test]
    fn snapshot_round_trips_through_bytes() {
        let mut i = stepping("acrobot");
        i.set(4, 0.3).unwrap();
        i.do_step(0.0, 0.4).unwrap();
        let s = i.snapshot().unwrap();
        let b = s.to_bytes();
        assert_eq!(b.len(), s.serialized_size());
        let back = PlantSnapshot::from_bytes(&i.model, &b).unwrap();
        assert_eq!(back, s);
        i.do_step(0.4, 0.2).unwrap();
        let after = i.state.clone();
        i.restore(&back).unwrap();
        i.do_step(0.4, 0.2).unwrap();
        assert_eq!(i.state, after);
        let other = Builtin::from_name("pendulum").unwrap();
        assert!(PlantSnapshot::from_bytes(&other, &b).is_err());
        assert!(PlantSnapshot::from_bytes(&i.model, &b[..b.len() - 1]).is_err());
    }

    #[test]
    fn no_state_support_refuses_snapshots() {
        let i = PlantInstance::new(Builtin::from_name("pendulum").unwrap(), false);
        assert!(matches!(i.snapshot(), Err(FmuError::NoStateSupport(_))));
    }
}
