//! The FMI 3.0 co-simulation C API (`fmi3Functions.h`), exported unmangled
//! next to the FMI 2.0 one of [`crate::fmi2`] (every name carries the `fmi3`
//! prefix, so both live in one library).
//!
//! Implemented: instantiation as co-simulation, initialization, Step Mode
//! (`fmi3DoStep`, entered directly by `fmi3ExitInitializationMode` since
//! there is no Event Mode), `fmi3GetFloat64` / `fmi3SetFloat64`, reset,
//! terminate, and get/set/free/serialize/deserialize of the FMU state — all
//! on the same [`FmuInstance`] (plant or controller) the FMI 2.0 API drives. Every other function of
//! the standard (Model Exchange, Scheduled Execution, clocks, event mode,
//! derivatives, dependencies, other variable types) is exported so importers
//! that bind the whole API at load time (fmpy) can load the library, and
//! returns `fmi3Error` with a log message saying it is not supported (typed
//! getters/setters of types without variables succeed for zero references).
//!
//! Every function checks its pointers, runs under `catch_unwind` (a panic
//! becomes `fmi3Fatal`, never an unwind into C), and reports errors through
//! the importer's `logMessage` callback with the instance name.
#![allow(non_snake_case, non_camel_case_types)]
// Called from C by the FMU importer; pointer validity is the FMI contract,
// checked for null here, so these are safe Rust signatures.
#![allow(clippy::not_unsafe_ptr_arg_deref)]
// The signatures are fixed by fmi3FunctionTypes.h.
#![allow(clippy::too_many_arguments)]

use crate::boundary::{
    self, empty_accessors, get_each, out, set_each, set_each_int, shared_entries, unsupported, Api,
};
use crate::error::{FmuError, Result};
use crate::instance::FmuInstance;
use crate::lifecycle::Phase;
use std::ffi::{c_char, c_int, c_void, CStr, CString};

/// `fmi3Instance`.
pub type fmi3Instance = *mut c_void;
/// `fmi3InstanceEnvironment`.
pub type fmi3InstanceEnvironment = *mut c_void;
/// `fmi3FMUState`.
pub type fmi3FMUState = *mut c_void;
/// `fmi3ValueReference`.
pub type fmi3ValueReference = u32;
/// `fmi3Float64`.
pub type fmi3Float64 = f64;
/// `fmi3Float32`.
pub type fmi3Float32 = f32;
/// `fmi3Boolean` (C `bool`). Read as a byte, so a non-canonical value from
/// the caller is "true" rather than undefined behaviour.
pub type fmi3Boolean = u8;
/// `fmi3Clock` (C `bool`).
pub type fmi3Clock = u8;
/// `fmi3String`.
pub type fmi3String = *const c_char;
/// `fmi3Byte`.
pub type fmi3Byte = u8;
/// `fmi3Binary`.
pub type fmi3Binary = *const fmi3Byte;
/// `fmi3Status` (`fmi3OK` = 0 … `fmi3Fatal` = 4).
pub type fmi3Status = c_int;
/// `fmi3DependencyKind`.
pub type fmi3DependencyKind = c_int;
/// `fmi3IntervalQualifier`.
pub type fmi3IntervalQualifier = c_int;

/// fmi3OK.
pub const FMI3_OK: fmi3Status = 0;
/// fmi3Warning.
pub const FMI3_WARNING: fmi3Status = 1;
/// fmi3Discard.
pub const FMI3_DISCARD: fmi3Status = 2;
/// fmi3Error.
pub const FMI3_ERROR: fmi3Status = 3;
/// fmi3Fatal.
pub const FMI3_FATAL: fmi3Status = 4;

/// `fmi3LogMessageCallback`: not variadic in FMI 3.0; the message is plain text.
pub type fmi3LogMessageCallback = unsafe extern "C" fn(
    fmi3InstanceEnvironment,
    fmi3Status,
    fmi3String, // category
    fmi3String, // message
);

/// `fmi3IntermediateUpdateCallback` (never called: providesIntermediateUpdate is false).
pub type fmi3IntermediateUpdateCallback = unsafe extern "C" fn(
    fmi3InstanceEnvironment,
    fmi3Float64,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Float64,
);

/// A callback this FMU never calls (clock update, preemption locks).
pub type fmi3UnusedCallback = Option<unsafe extern "C" fn()>;

/// The FMI 3.0 side of [`crate::boundary`].
pub(crate) struct Fmi3;

impl Api for Fmi3 {
    const MAGIC: u64 = 0x6865_7462_6f46_4d33; // "hetboFM3"
    const OK: c_int = FMI3_OK;
    const ERROR: c_int = FMI3_ERROR;
    const FATAL: c_int = FMI3_FATAL;
    const TOKEN: &'static str = "instantiation token";
    type Logger = fmi3LogMessageCallback;

    fn log_to(
        logger: fmi3LogMessageCallback,
        env: *mut c_void,
        name: &CStr,
        status: c_int,
        category: &str,
        msg: &str,
    ) {
        // FMI 3.0's logger takes no instance name; put it in the message.
        let text = format!("{}: {msg}", name.to_string_lossy()).replace('\0', " ");
        let (Ok(msg), Ok(cat)) = (CString::new(text), CString::new(category)) else {
            return;
        };
        // SAFETY: the importer gave us this callback for this environment.
        unsafe { logger(env, status, cat.as_ptr(), msg.as_ptr()) };
    }
}

/// How errors name the arrays of fmi3GetFloat64 / fmi3SetFloat64.
const VALUES: [&str; 2] = ["valueReferences", "values"];

/// Scalar variables only: FMI 3.0 passes nValues separately for arrays.
fn same_count(refs: usize, values: usize) -> Result<()> {
    if refs == values {
        Ok(())
    } else {
        Err(FmuError::ValueCount { refs, values })
    }
}

/// A Float64 reference: one of the variables FMI 2.0 has too (those
/// before `time` and a controller's task parameters after it), or (None)
/// `time`.
fn shared_vr(inst: &FmuInstance, vr: fmi3ValueReference) -> Result<Option<u32>> {
    let (t, end) = (inst.time_vr(), inst.vr_end());
    if vr == t {
        Ok(None)
    } else if vr < end {
        Ok(Some(vr))
    } else {
        Err(FmuError::BadValueReference {
            vr,
            count: end as usize,
        })
    }
}

/// fmi3GetFloat64 of one reference.
fn get_float64(inst: &FmuInstance, vr: fmi3ValueReference) -> Result<f64> {
    match shared_vr(inst, vr)? {
        Some(vr) => inst.get(vr),
        None => Ok(inst.time()),
    }
}

/// fmi3SetFloat64 of one reference.
fn set_float64(inst: &mut FmuInstance, vr: fmi3ValueReference, v: f64) -> Result<()> {
    match shared_vr(inst, vr)? {
        Some(vr) => inst.set(vr, v),
        None => Err(FmuError::NotSettable {
            name: "time".into(),
            when: "(it is the independent variable)",
        }),
    }
}

// ------------------------------------------------------------------ common

/// `fmi3GetVersion`.
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3InstantiateCoSimulation`: the instantiationToken picks the model
/// (see [`crate::guid`]). Event Mode cannot be requested (hasEventMode is
/// false); early return and intermediate variables are never used.
///
/// # Safety
/// Pointers as in the FMI 3.0 standard.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: fmi3String,
    instantiation_token: fmi3String,
    resource_path: fmi3String,
    _visible: fmi3Boolean,
    logging_on: fmi3Boolean,
    event_mode_used: fmi3Boolean,
    _early_return_allowed: fmi3Boolean,
    _required_intermediate_variables: *const fmi3ValueReference,
    _n_required_intermediate_variables: usize,
    instance_environment: fmi3InstanceEnvironment,
    log_message: Option<fmi3LogMessageCallback>,
    _intermediate_update: Option<fmi3IntermediateUpdateCallback>,
) -> fmi3Instance {
    Fmi3::instantiate(
        "fmi3InstantiateCoSimulation",
        instance_name,
        log_message,
        instance_environment,
        logging_on != 0,
        (instantiation_token, "instantiationToken"),
        resource_path,
        // A missing token is reported before a refused Event Mode.
        || {
            if instantiation_token.is_null() {
                Err(FmuError::Null("instantiationToken"))
            } else if event_mode_used != 0 {
                Err(FmuError::NoEventMode)
            } else {
                Ok(())
            }
        },
    )
}

/// Logs `op: <only co-simulation is exported>` and returns null.
fn refuse_instantiation(
    instance_name: fmi3String,
    env: fmi3InstanceEnvironment,
    log_message: Option<fmi3LogMessageCallback>,
    op: &str,
) -> fmi3Instance {
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let name = boundary::instance_name(instance_name);
        let msg = format!("{op}: {}", FmuError::NotCoSimulation);
        boundary::log::<Fmi3>(log_message, env, &name, &msg);
    }));
    std::ptr::null_mut()
}

/// The instantiations of the interface types this FMU does not export:
/// each logs that co-simulation is the only one and returns null.
macro_rules! refused_instantiation {
    ($($name:ident($($arg:ident: $t:ty),*);)+) => {$(
        #[doc = concat!("`", stringify!($name), "`: refused (co-simulation only); returns null.")]
        #[no_mangle]
        pub extern "C" fn $name(
            instance_name: fmi3String,
            _instantiation_token: fmi3String,
            _resource_path: fmi3String,
            _visible: fmi3Boolean,
            _logging_on: fmi3Boolean,
            instance_environment: fmi3InstanceEnvironment,
            log_message: Option<fmi3LogMessageCallback>
            $(, $arg: $t)*
        ) -> fmi3Instance {
            refuse_instantiation(instance_name, instance_environment, log_message, stringify!($name))
        }
    )+};
}
refused_instantiation! {
    fmi3InstantiateModelExchange();
    fmi3InstantiateScheduledExecution(
        _clock_update: fmi3UnusedCallback,
        _lock_preemption: fmi3UnusedCallback,
        _unlock_preemption: fmi3UnusedCallback
    );
}

shared_entries! { Fmi3, fmi3Instance, fmi3Status, fmi3Boolean, fmi3String, fmi3FMUState, fmi3Byte,
    "FMUState*";
    fmi3FreeInstance, fmi3SetDebugLogging, fmi3ExitInitializationMode, fmi3Terminate, fmi3Reset,
    fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize,
    fmi3SerializeFMUState, fmi3DeserializeFMUState
}

/// `fmi3EnterInitializationMode`: start and (optional) stop time as
/// fmi2SetupExperiment gives them; the tolerance is irrelevant (fixed-step model).
#[no_mangle]
pub extern "C" fn fmi3EnterInitializationMode(
    c: fmi3Instance,
    _tolerance_defined: fmi3Boolean,
    _tolerance: fmi3Float64,
    start_time: fmi3Float64,
    stop_time_defined: fmi3Boolean,
    stop_time: fmi3Float64,
) -> fmi3Status {
    let stop = (stop_time_defined != 0).then_some(stop_time);
    Fmi3::run(c, "fmi3EnterInitializationMode", |comp| {
        comp.inst.setup(start_time, stop)?;
        comp.inst.enter_init()
    })
}

/// `fmi3EnterStepMode`: the instance is in Step Mode already after
/// initialization (there is no Event Mode to leave), so this only checks that.
#[no_mangle]
pub extern "C" fn fmi3EnterStepMode(c: fmi3Instance) -> fmi3Status {
    Fmi3::run(c, "fmi3EnterStepMode", |comp| {
        comp.inst.life().expect("enterStepMode", &[Phase::StepMode])
    })
}

// --------------------------------------------------------------- variables

/// `fmi3GetFloat64`: states (outputs), inputs, initial-state parameters, `time`.
#[no_mangle]
pub extern "C" fn fmi3GetFloat64(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Float64,
    n_values: usize,
) -> fmi3Status {
    Fmi3::run(c, "fmi3GetFloat64", |comp| {
        same_count(nvr, n_values)?;
        get_each(vr, values, nvr, VALUES, |r| get_float64(&comp.inst, r))
    })
}

/// `fmi3SetFloat64`: inputs, and the initial-state parameters before initialization ends.
#[no_mangle]
pub extern "C" fn fmi3SetFloat64(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Float64,
    n_values: usize,
) -> fmi3Status {
    Fmi3::run(c, "fmi3SetFloat64", |comp| {
        same_count(nvr, n_values)?;
        set_each(vr, values, nvr, VALUES, |r, v| {
            set_float64(&mut comp.inst, r, v)
        })
    })
}

/// `fmi3GetUInt64`: the controller's horizon, rollouts and seed.
#[no_mangle]
pub extern "C" fn fmi3GetUInt64(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut u64,
    n_values: usize,
) -> fmi3Status {
    Fmi3::run(c, "fmi3GetUInt64", |comp| {
        same_count(nvr, n_values)?;
        get_each(vr, values, nvr, VALUES, |r| comp.inst.get_int(r))
    })
}

/// `fmi3SetUInt64`: the controller's horizon, rollouts and seed, each
/// checked against its declared range.
#[no_mangle]
pub extern "C" fn fmi3SetUInt64(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const u64,
    n_values: usize,
) -> fmi3Status {
    Fmi3::run(c, "fmi3SetUInt64", |comp| {
        same_count(nvr, n_values)?;
        set_each_int(vr, values, nvr, VALUES, |r, v| comp.inst.set_int(r, v))
    })
}

empty_accessors! { Fmi3, fmi3Instance, fmi3ValueReference, fmi3Status;
    fmi3GetFloat32 / fmi3SetFloat32: fmi3Float32, _n_values: usize => "Float32";
    fmi3GetInt8 / fmi3SetInt8: i8, _n_values: usize => "Int8";
    fmi3GetUInt8 / fmi3SetUInt8: u8, _n_values: usize => "UInt8";
    fmi3GetInt16 / fmi3SetInt16: i16, _n_values: usize => "Int16";
    fmi3GetUInt16 / fmi3SetUInt16: u16, _n_values: usize => "UInt16";
    fmi3GetInt32 / fmi3SetInt32: i32, _n_values: usize => "Int32";
    fmi3GetUInt32 / fmi3SetUInt32: u32, _n_values: usize => "UInt32";
    fmi3GetInt64 / fmi3SetInt64: i64, _n_values: usize => "Int64";
    fmi3GetBoolean / fmi3SetBoolean: fmi3Boolean, _n_values: usize => "Boolean";
    fmi3GetString / fmi3SetString: fmi3String, _n_values: usize => "String";
}
empty_accessors! { Fmi3, fmi3Instance, fmi3ValueReference, fmi3Status;
    @ fmi3GetBinary(_value_sizes: *mut usize, _values: *mut fmi3Binary, _n_values: usize) "Binary";
    @ fmi3SetBinary(_value_sizes: *const usize, _values: *const fmi3Binary, _n_values: usize) "Binary";
    @ fmi3GetClock(_values: *mut fmi3Clock) "Clock";
    @ fmi3SetClock(_values: *const fmi3Clock) "Clock";
}

// ------------------------------------------------------------ co-simulation

/// `fmi3DoStep`: h/dt steps of the built-in model with the inputs held. It
/// never needs event handling, never asks to terminate, never returns early.
#[no_mangle]
pub extern "C" fn fmi3DoStep(
    c: fmi3Instance,
    current_communication_point: fmi3Float64,
    communication_step_size: fmi3Float64,
    _no_set_fmu_state_prior_to_current_point: fmi3Boolean,
    event_handling_needed: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    early_return: *mut fmi3Boolean,
    last_successful_time: *mut fmi3Float64,
) -> fmi3Status {
    Fmi3::run(c, "fmi3DoStep", |comp| {
        for (p, what) in [
            (event_handling_needed, "eventHandlingNeeded"),
            (terminate_simulation, "terminateSimulation"),
            (early_return, "earlyReturn"),
        ] {
            out(p, what, 0)?;
        }
        if last_successful_time.is_null() {
            return Err(FmuError::Null("lastSuccessfulTime"));
        }
        let r = comp
            .inst
            .do_step(current_communication_point, communication_step_size);
        out(last_successful_time, "lastSuccessfulTime", comp.inst.time())?;
        r?;
        comp.log_step("fmi3DoStep");
        Ok(())
    })
}

// ------------------------------------------------------------- unsupported

/// The FMI 3.0 functions this FMU does not provide, each with why.
macro_rules! unsupported3 {
    ($name:ident ( $($arg:ident : $t:ty),* ) $why:literal) => {
        unsupported! { Fmi3, fmi3Instance, fmi3Status;
            #[doc = concat!("`", stringify!($name), "`: not supported (", $why,
                            "); returns fmi3Error with a log message.")]
            $name($($arg: $t),*) => concat!(stringify!($name), " (", $why, ")");
        }
    };
}

unsupported3!(fmi3EnterEventMode() "hasEventMode is false");
unsupported3!(fmi3EnterConfigurationMode() "there are no structural parameters");
unsupported3!(fmi3ExitConfigurationMode() "there are no structural parameters");
unsupported3!(fmi3GetNumberOfVariableDependencies(
    _vr: fmi3ValueReference, _n: *mut usize) "dependencies are not provided");
unsupported3!(fmi3GetVariableDependencies(
    _dependent: fmi3ValueReference, _element_indices_of_dependent: *mut usize,
    _independents: *mut fmi3ValueReference, _element_indices_of_independents: *mut usize,
    _dependency_kinds: *mut fmi3DependencyKind, _n: usize) "dependencies are not provided");
unsupported3!(fmi3GetDirectionalDerivative(
    _unknowns: *const fmi3ValueReference, _n_unknowns: usize,
    _knowns: *const fmi3ValueReference, _n_knowns: usize,
    _seed: *const fmi3Float64, _n_seed: usize,
    _sensitivity: *mut fmi3Float64, _n_sensitivity: usize) "providesDirectionalDerivatives is false");
unsupported3!(fmi3GetAdjointDerivative(
    _unknowns: *const fmi3ValueReference, _n_unknowns: usize,
    _knowns: *const fmi3ValueReference, _n_knowns: usize,
    _seed: *const fmi3Float64, _n_seed: usize,
    _sensitivity: *mut fmi3Float64, _n_sensitivity: usize) "providesAdjointDerivatives is false");
unsupported3!(fmi3GetOutputDerivatives(
    _vr: *const fmi3ValueReference, _nvr: usize, _orders: *const i32,
    _values: *mut fmi3Float64, _n_values: usize) "maxOutputDerivativeOrder is 0");
unsupported3!(fmi3GetIntervalDecimal(
    _vr: *const fmi3ValueReference, _nvr: usize, _intervals: *mut fmi3Float64,
    _qualifiers: *mut fmi3IntervalQualifier) "there are no clocks");
unsupported3!(fmi3GetIntervalFraction(
    _vr: *const fmi3ValueReference, _nvr: usize, _counters: *mut u64,
    _resolutions: *mut u64, _qualifiers: *mut fmi3IntervalQualifier) "there are no clocks");
unsupported3!(fmi3GetShiftDecimal(
    _vr: *const fmi3ValueReference, _nvr: usize, _shifts: *mut fmi3Float64) "there are no clocks");
unsupported3!(fmi3GetShiftFraction(
    _vr: *const fmi3ValueReference, _nvr: usize, _counters: *mut u64,
    _resolutions: *mut u64) "there are no clocks");
unsupported3!(fmi3SetIntervalDecimal(
    _vr: *const fmi3ValueReference, _nvr: usize, _intervals: *const fmi3Float64) "there are no clocks");
unsupported3!(fmi3SetIntervalFraction(
    _vr: *const fmi3ValueReference, _nvr: usize, _counters: *const u64,
    _resolutions: *const u64) "there are no clocks");
unsupported3!(fmi3SetShiftDecimal(
    _vr: *const fmi3ValueReference, _nvr: usize, _shifts: *const fmi3Float64) "there are no clocks");
unsupported3!(fmi3SetShiftFraction(
    _vr: *const fmi3ValueReference, _nvr: usize, _counters: *const u64,
    _resolutions: *const u64) "there are no clocks");
unsupported3!(fmi3EvaluateDiscreteStates() "there are no discrete states");
unsupported3!(fmi3UpdateDiscreteStates(
    _discrete_states_need_update: *mut fmi3Boolean, _terminate_simulation: *mut fmi3Boolean,
    _nominals_changed: *mut fmi3Boolean, _values_changed: *mut fmi3Boolean,
    _next_event_time_defined: *mut fmi3Boolean, _next_event_time: *mut fmi3Float64)
    "there is no Event Mode");
unsupported3!(fmi3EnterContinuousTimeMode() "Model Exchange is not exported");
unsupported3!(fmi3CompletedIntegratorStep(
    _no_set_fmu_state_prior: fmi3Boolean, _enter_event_mode: *mut fmi3Boolean,
    _terminate_simulation: *mut fmi3Boolean) "Model Exchange is not exported");
unsupported3!(fmi3SetTime(_time: fmi3Float64) "Model Exchange is not exported");
unsupported3!(fmi3SetContinuousStates(
    _x: *const fmi3Float64, _nx: usize) "Model Exchange is not exported");
unsupported3!(fmi3GetContinuousStateDerivatives(
    _derivatives: *mut fmi3Float64, _nx: usize) "Model Exchange is not exported");
unsupported3!(fmi3GetEventIndicators(
    _event_indicators: *mut fmi3Float64, _n: usize) "Model Exchange is not exported");
unsupported3!(fmi3GetContinuousStates(
    _x: *mut fmi3Float64, _nx: usize) "Model Exchange is not exported");
unsupported3!(fmi3GetNominalsOfContinuousStates(
    _nominals: *mut fmi3Float64, _nx: usize) "Model Exchange is not exported");
unsupported3!(fmi3GetNumberOfEventIndicators(_n: *mut usize) "Model Exchange is not exported");
unsupported3!(fmi3GetNumberOfContinuousStates(_n: *mut usize) "Model Exchange is not exported");
unsupported3!(fmi3ActivateModelPartition(
    _clock_reference: fmi3ValueReference, _activation_time: fmi3Float64)
    "Scheduled Execution is not exported");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guid;
    use hetbo_mppi::{Builtin, Model};
    use std::sync::Mutex;

    static LOG: Mutex<Vec<String>> = Mutex::new(Vec::new());

    unsafe extern "C" fn logger(
        _env: fmi3InstanceEnvironment,
        _status: fmi3Status,
        _category: fmi3String,
        message: fmi3String,
    ) {
        // SAFETY: the FMU passes a NUL-terminated message.
        let m = unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .into_owned();
        if let Ok(mut l) = LOG.lock() {
            l.push(m);
        }
    }

    fn logged(what: &str) -> bool {
        LOG.lock().unwrap().iter().any(|m| m.contains(what))
    }

    fn inst(token: &CStr, event_mode: bool) -> fmi3Instance {
        // SAFETY: valid C strings, a valid logger.
        unsafe {
            fmi3InstantiateCoSimulation(
                c"t3".as_ptr(),
                token.as_ptr(),
                std::ptr::null(),
                0,
                0,
                event_mode as u8,
                0,
                std::ptr::null(),
                0,
                std::ptr::null_mut(),
                Some(logger),
                None,
            )
        }
    }

    fn step(c: fmi3Instance, t: f64, h: f64) -> fmi3Status {
        let (mut e, mut term, mut early, mut last) = (7u8, 7u8, 7u8, -1.0);
        let s = fmi3DoStep(c, t, h, 1, &mut e, &mut term, &mut early, &mut last);
        if s == FMI3_OK {
            assert_eq!((e, term, early), (0, 0, 0));
            assert!((last - (t + h)).abs() < 1e-12);
        }
        s
    }

    #[test]
    fn fmi3_steps_like_the_model_and_restores_state() {
        let g = CString::new(guid("pendulum", true)).unwrap();
        let c = inst(&g, false);
        assert!(!c.is_null());
        // Start value before initialization, as FMI 3.0 importers set it.
        assert_eq!(
            fmi3SetFloat64(c, [3u32].as_ptr(), 1, [3.0].as_ptr(), 1),
            FMI3_OK
        );
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), FMI3_OK);
        assert_eq!(fmi3ExitInitializationMode(c), FMI3_OK);
        assert_eq!(fmi3EnterStepMode(c), FMI3_OK);
        assert_eq!(
            fmi3SetFloat64(c, [2u32].as_ptr(), 1, [1.0].as_ptr(), 1),
            FMI3_OK
        );
        let mut s: fmi3FMUState = std::ptr::null_mut();
        assert_eq!(fmi3GetFMUState(c, &mut s), FMI3_OK);
        assert_eq!(step(c, 0.0, 0.1), FMI3_OK);
        let mut a = [0.0; 3];
        assert_eq!(
            fmi3GetFloat64(c, [0u32, 1, 5].as_ptr(), 3, a.as_mut_ptr(), 3),
            FMI3_OK
        );
        // Reference: two steps of hetbo-mppi's pendulum by hand.
        let m = Builtin::from_name("pendulum").unwrap();
        let (mut x, mut n) = (vec![3.0, 0.0], vec![0.0; 2]);
        for _ in 0..2 {
            m.step(&x, &[1.0], &mut n);
            x.copy_from_slice(&n);
        }
        assert_eq!(&a[..2], &x[..]);
        assert!((a[2] - 0.1).abs() < 1e-15, "time = {}", a[2]);
        // Serialize the earlier state, deserialize, restore, step again.
        let mut size = 0usize;
        assert_eq!(fmi3SerializedFMUStateSize(c, s, &mut size), FMI3_OK);
        let mut buf = vec![0u8; size];
        assert_eq!(fmi3SerializeFMUState(c, s, buf.as_mut_ptr(), size), FMI3_OK);
        let mut s2: fmi3FMUState = std::ptr::null_mut();
        assert_eq!(
            fmi3DeserializeFMUState(c, buf.as_ptr(), size, &mut s2),
            FMI3_OK
        );
        assert_eq!(fmi3SetFMUState(c, s2), FMI3_OK);
        assert_eq!(step(c, 0.0, 0.1), FMI3_OK);
        let mut b = [0.0; 3];
        assert_eq!(
            fmi3GetFloat64(c, [0u32, 1, 5].as_ptr(), 3, b.as_mut_ptr(), 3),
            FMI3_OK
        );
        assert_eq!(a, b);
        assert_eq!(fmi3FreeFMUState(c, &mut s), FMI3_OK);
        assert!(s.is_null());
        assert_eq!(fmi3FreeFMUState(c, &mut s2), FMI3_OK);
        // Errors: reported, logged, the instance keeps working.
        assert_eq!(
            fmi3SetFloat64(c, [5u32].as_ptr(), 1, [1.0].as_ptr(), 1),
            FMI3_ERROR
        );
        assert!(logged("time"));
        assert_eq!(
            fmi3GetFloat64(c, [6u32].as_ptr(), 1, a.as_mut_ptr(), 1),
            FMI3_ERROR
        );
        assert_eq!(
            fmi3GetFloat64(c, [0u32].as_ptr(), 1, a.as_mut_ptr(), 2),
            FMI3_ERROR
        );
        assert!(logged("nValues = 2"));
        assert_eq!(
            fmi3GetFloat64(c, std::ptr::null(), 1, a.as_mut_ptr(), 1),
            FMI3_ERROR
        );
        assert_eq!(step(c, 5.0, 0.1), FMI3_ERROR);
        let null = std::ptr::null_mut();
        assert_eq!(
            fmi3DoStep(c, 0.1, 0.05, 1, null, null, null, std::ptr::null_mut()),
            FMI3_ERROR
        );
        assert!(logged("is a null pointer"));
        assert_eq!(fmi3EnterEventMode(c), FMI3_ERROR);
        assert!(logged(
            "fmi3EnterEventMode (hasEventMode is false) is not supported"
        ));
        assert_eq!(
            fmi3GetInt32(c, std::ptr::null(), 0, std::ptr::null_mut(), 0),
            FMI3_OK
        );
        assert_eq!(step(c, 0.1, 0.05), FMI3_OK);
        // Reset: back to instantiated, nominal start value again.
        assert_eq!(fmi3Terminate(c), FMI3_OK);
        assert_eq!(fmi3Reset(c), FMI3_OK);
        assert_eq!(fmi3EnterStepMode(c), FMI3_ERROR);
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), FMI3_OK);
        assert_eq!(fmi3ExitInitializationMode(c), FMI3_OK);
        assert_eq!(
            fmi3GetFloat64(c, [0u32].as_ptr(), 1, a.as_mut_ptr(), 1),
            FMI3_OK
        );
        assert_eq!(a[0], m.initial_state()[0]);
        fmi3FreeInstance(c);
    }

    #[test]
    fn fmi3_refusals() {
        let g = CString::new(guid("pendulum", false)).unwrap();
        let c = inst(&g, false);
        assert!(!c.is_null());
        let mut s: fmi3FMUState = std::ptr::null_mut();
        assert_eq!(fmi3GetFMUState(c, &mut s), FMI3_ERROR);
        assert!(logged("without FMU state support"));
        fmi3FreeInstance(c);
        let g = CString::new(guid("pendulum", true)).unwrap();
        assert!(inst(&g, true).is_null());
        assert!(logged("no Event Mode"));
        assert!(inst(c"nope", false).is_null());
        // FMI 3.0 calls it the instantiation token.
        assert!(logged(
            "instantiation token `nope` is not one of a hetbo FMU"
        ));
        let me = fmi3InstantiateModelExchange(
            c"me".as_ptr(),
            g.as_ptr(),
            std::ptr::null(),
            0,
            0,
            std::ptr::null_mut(),
            Some(logger),
        );
        assert!(me.is_null());
        assert!(logged("co-simulation only"));
        assert_eq!(
            fmi3DoStep(
                std::ptr::null_mut(),
                0.0,
                0.1,
                0,
                null(),
                null(),
                null(),
                null_f()
            ),
            FMI3_ERROR
        );
        // An FMI 2.0 component is not an FMI 3.0 instance.
        // SAFETY: valid C strings, no callbacks.
        let c2 = unsafe {
            crate::fmi2::fmi2Instantiate(
                c"t2".as_ptr(),
                1,
                g.as_ptr(),
                std::ptr::null(),
                std::ptr::null(),
                0,
                0,
            )
        };
        assert!(!c2.is_null());
        assert_eq!(fmi3Reset(c2), FMI3_ERROR);
        fmi3FreeInstance(c2); // ignored: wrong magic
        crate::fmi2::fmi2FreeInstance(c2);
    }

    fn null() -> *mut fmi3Boolean {
        std::ptr::null_mut()
    }

    fn null_f() -> *mut f64 {
        std::ptr::null_mut()
    }
}
