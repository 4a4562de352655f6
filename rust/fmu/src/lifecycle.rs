//! The FMI 2.0 / 3.0 co-simulation state machine both kinds of instance
//! (plant [`crate::PlantInstance`], controller [`crate::ControllerInstance`])
//! run: one copy, so the plant and the controller accept and refuse the same
//! calls in the same phases with the same messages.

use crate::error::{FmuError, Result};

/// Co-simulation phases (the states of the FMI 2.0 / 3.0 state machines that
/// matter here; FMI 3.0's Event and Configuration Modes are not offered).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// After fmi2Instantiate / fmi3InstantiateCoSimulation or a reset.
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    Initialization,
    /// Stepping (FMI 3.0: Step Mode, entered directly by ExitInitializationMode).
    StepMode,
    /// After terminate.
    Terminated,
    /// After a step failed; only reset, free and getters are allowed.
    Error,
}

impl Phase {
    const ALL: [Phase; 5] = [
        Phase::Instantiated,
        Phase::Initialization,
        Phase::StepMode,
        Phase::Terminated,
        Phase::Error,
    ];

    /// The number serialized FMU states store for the phase.
    pub fn code(self) -> u32 {
        self as u32
    }

    /// The phase of a [`Phase::code`], if it is one.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
}

/// Phase, time and stop time of one instance, with the checks every FMI
/// call makes on them; the instance adds what its model does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lifecycle {
    /// Current phase.
    pub phase: Phase,
    /// Simulation time (s).
    pub time: f64,
    /// Stop time from fmi2SetupExperiment / fmi3EnterInitializationMode, if defined.
    pub stop_time: Option<f64>,
}

impl Default for Lifecycle {
    fn default() -> Self {
        Self {
            phase: Phase::Instantiated,
            time: 0.0,
            stop_time: None,
        }
    }
}

impl Lifecycle {
    /// Refuses `op` unless the phase is one of `allowed`.
    pub fn expect(&self, op: &'static str, allowed: &[Phase]) -> Result<()> {
        if allowed.contains(&self.phase) {
            Ok(())
        } else {
            Err(FmuError::Phase {
                op,
                phase: self.phase,
            })
        }
    }

    /// Refuses setting the fixed parameter `name` once initialization has ended.
    pub fn check_fixed(&self, name: impl FnOnce() -> String) -> Result<()> {
        if matches!(self.phase, Phase::Instantiated | Phase::Initialization) {
            Ok(())
        } else {
            Err(FmuError::NotSettable {
                name: name(),
                when: "after initialization (it is a fixed parameter)",
            })
        }
    }

    /// fmi2SetupExperiment / the times of fmi3EnterInitializationMode.
    pub fn setup(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        self.expect("setupExperiment", &[Phase::Instantiated])?;
        FmuError::check_finite(start, || "startTime".into())?;
        self.time = start;
        self.stop_time = stop;
        Ok(())
    }

    /// Enter initialization mode.
    pub fn enter_init(&mut self) -> Result<()> {
        self.expect("enterInitializationMode", &[Phase::Instantiated])?;
        self.phase = Phase::Initialization;
        Ok(())
    }

    /// Exit initialization mode: `finish` is the instance's own part (it
    /// runs only in the right phase); Step Mode follows only if it succeeds.
    pub fn exit_init(&mut self, finish: impl FnOnce() -> Result<()>) -> Result<()> {
        self.expect("exitInitializationMode", &[Phase::Initialization])?;
        finish()?;
        self.phase = Phase::StepMode;
        Ok(())
    }

    /// Terminate.
    pub fn terminate(&mut self) -> Result<()> {
        self.expect("terminate", &[Phase::StepMode, Phase::Error])?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// Checks a doStep from `current` over `h`, in this order: Step Mode,
    /// `current` is this instance's time, `size` (the instance's rule for
    /// `h`, whose value it returns), the step ends by the stop time.
    pub fn check_step<T>(
        &self,
        current: f64,
        h: f64,
        size: impl FnOnce() -> Result<T>,
    ) -> Result<T> {
        self.expect("doStep", &[Phase::StepMode])?;
        let tol = 1e-9 * self.time.abs().max(1.0);
        if !current.is_finite() || (current - self.time).abs() > tol {
            return Err(FmuError::TimeMismatch {
                expected: self.time,
                got: current,
            });
        }
        let v = size()?;
        if let Some(stop) = self.stop_time {
            if self.time + h > stop + tol {
                return Err(FmuError::PastStop {
                    to: self.time + h,
                    stop,
                });
            }
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_codes_round_trip() {
        for (i, p) in Phase::ALL.iter().enumerate() {
            assert_eq!(p.code(), i as u32);
            assert_eq!(Phase::from_code(i as u32), Some(*p));
        }
        assert_eq!(Phase::from_code(5), None);
    }

    #[test]
    fn calls_out_of_phase_are_refused() {
        let mut l = Lifecycle::default();
        assert!(l.exit_init(|| Ok(())).is_err());
        assert!(l.terminate().is_err());
        l.setup(1.0, Some(2.0)).unwrap();
        l.enter_init().unwrap();
        assert!(l.setup(0.0, None).is_err());
        assert!(l.exit_init(|| Err(FmuError::NoEventMode)).is_err());
        assert_eq!(l.phase, Phase::Initialization);
        l.exit_init(|| Ok(())).unwrap();
        assert!(l.check_fixed(|| "x".into()).is_err());
        assert!(matches!(
            l.check_step(1.0, 1.5, || Ok(())),
            Err(FmuError::PastStop { .. })
        ));
        l.check_step(1.0, 1.0, || Ok(())).unwrap();
        l.terminate().unwrap();
    }
}
