//! Errors of the FMU export; each becomes `fmi2Error` / `fmi3Error` plus a log message.

/// Everything an FMI call into a hetbo FMU can get wrong.
#[derive(Debug, thiserror::Error)]
pub enum FmuError {
    /// The GUID (FMI 3.0: instantiationToken) is not one this library serves.
    #[error("{term} `{token}` is not one of a hetbo FMU (expected `hetbo:1:<model>:<state|nostate>` or `hetbo:1:mppi:<hash>`)")]
    BadGuid {
        /// What the FMI version calls it: "GUID" or "instantiation token".
        term: &'static str,
        /// The value given.
        token: String,
    },
    /// The GUID names an unknown model.
    #[error("GUID names unknown model: {0}")]
    UnknownModel(#[from] hetbo_mppi::MppiError),
    /// Only co-simulation is exported.
    #[error(
        "this FMU exports co-simulation only (FMI 2.0 fmuType must be fmi2CoSimulation, \
         FMI 3.0 must use fmi3InstantiateCoSimulation)"
    )]
    NotCoSimulation,
    /// A null pointer where a value was required.
    #[error("{0} is a null pointer")]
    Null(&'static str),
    /// A value reference outside the model's variables.
    #[error("value reference {vr} does not exist (this model has {count} real variables)")]
    BadValueReference {
        /// Offending reference.
        vr: u32,
        /// Number of variables.
        count: usize,
    },
    /// A variable that cannot be set (outputs) or not in this phase (parameters).
    #[error("variable `{name}` cannot be set {when}")]
    NotSettable {
        /// Variable name.
        name: String,
        /// Why: "(it is an output)" or "after initialization".
        when: &'static str,
    },
    /// A call that is not allowed in the instance's current state.
    #[error("{op} is not allowed in phase {phase:?}")]
    Phase {
        /// The FMI function.
        op: &'static str,
        /// The phase the instance is in.
        phase: crate::Phase,
    },
    /// A non-finite number passed in.
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// What carried it.
        what: String,
        /// The value.
        value: f64,
    },
    /// A communication step that is not a whole number of model steps.
    #[error(
        "communication step size {h} s is not a positive whole multiple of the model step {dt} s"
    )]
    StepSize {
        /// Requested step.
        h: f64,
        /// Model step.
        dt: f64,
    },
    /// doStep's current time disagrees with the instance's time.
    #[error("currentCommunicationPoint {got} s differs from the FMU's time {expected} s")]
    TimeMismatch {
        /// The FMU's time.
        expected: f64,
        /// The caller's.
        got: f64,
    },
    /// A step past the stop time given to fmi2SetupExperiment.
    #[error("step to {to} s would pass the stop time {stop} s")]
    PastStop {
        /// Where the step would end.
        to: f64,
        /// The stop time.
        stop: f64,
    },
    /// The model produced a non-finite state.
    #[error("the model state became non-finite at t = {t} s")]
    Diverged {
        /// Time of the step.
        t: f64,
    },
    /// FMU state functions on an FMU built without them.
    #[error(
        "{0}: this FMU is built without FMU state support \
         (FMI 2.0 canGetAndSetFMUstate / FMI 3.0 canGetAndSetFMUState = \"false\")"
    )]
    NoStateSupport(&'static str),
    /// A serialized FMU state that does not belong to this model.
    #[error("serialized FMU state rejected: {0}")]
    BadSerializedState(String),
    /// A buffer too small for the serialized state.
    #[error("serialized FMU state needs {needed} bytes, the buffer has {got}")]
    BufferSize {
        /// Bytes required.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// A type this FMU has no variables of (integer, boolean, string).
    #[error("{0}: this FMU has no variables of that type")]
    NoSuchType(&'static str),
    /// FMI 3.0 array access: nValues must equal nValueReferences (all variables are scalars).
    #[error(
        "nValues = {values} but {refs} value references were given (every variable is a scalar)"
    )]
    ValueCount {
        /// Number of value references.
        refs: usize,
        /// Number of values.
        values: usize,
    },
    /// FMI 3.0 Event Mode was requested; this FMU has none (hasEventMode="false").
    #[error("eventModeUsed = true, but this FMU has no Event Mode (hasEventMode=\"false\")")]
    NoEventMode,
    /// The controller refused a value or failed a step (MPPI, or the task
    /// script with its file:line).
    #[error("{0}")]
    Controller(String),
    /// A file of the FMU's resources/ is missing or does not fit.
    #[error("resource: {0}")]
    Resource(String),
    /// A controller communication step that is not one control step.
    #[error(
        "communication step size {h} s: the controller makes one control step of {dt} s per doStep"
    )]
    ControlStep {
        /// Requested step.
        h: f64,
        /// The control step.
        dt: f64,
    },
    /// A variable accessed through the getter or setter of another type.
    #[error("variable `{name}` is {kind}: use the functions of that type")]
    WrongType {
        /// Variable name.
        name: String,
        /// Its type, with the FMI functions that read and write it.
        kind: &'static str,
    },
    /// A value outside the range modelDescription.xml declares.
    #[error("{name} = {value} is outside its range {range}")]
    OutOfRange {
        /// Variable name.
        name: String,
        /// The value given.
        value: String,
        /// The declared range.
        range: String,
    },
    /// A function the FMU does not provide.
    #[error("{0} is not supported by this FMU")]
    Unsupported(&'static str),
}

impl FmuError {
    /// Refuses a non-finite `value` passed in for `what`.
    pub(crate) fn check_finite(value: f64, what: impl FnOnce() -> String) -> Result<()> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(FmuError::NonFinite {
                what: what(),
                value,
            })
        }
    }

    /// Refuses setting the output `name`.
    pub(crate) fn output(name: String) -> Self {
        FmuError::NotSettable {
            name,
            when: "(it is an output)",
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = FmuError> = std::result::Result<T, E>;
