//! The FMI 2.0 co-simulation C API (`fmi2Functions.h`), exported unmangled.
//!
//! Every function checks its pointers, runs under `catch_unwind` (a panic
//! becomes `fmi2Fatal`, never an unwind into C), and reports errors through
//! the importer's logger with the instance name and a readable message.
#![allow(non_snake_case, non_camel_case_types)]
// These functions are called from C by the FMU importer; pointer validity is
// the FMI contract, checked for null here, so they are safe Rust signatures.
#![allow(clippy::not_unsafe_ptr_arg_deref)]

use crate::boundary::{
    empty_accessors, get_each, out, set_each, set_each_int, shared_entries, unsupported, Api,
};
use crate::error::FmuError;
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};

/// `fmi2Component`.
pub type fmi2Component = *mut c_void;
/// `fmi2ComponentEnvironment`.
pub type fmi2ComponentEnvironment = *mut c_void;
/// `fmi2FMUstate`.
pub type fmi2FMUstate = *mut c_void;
/// `fmi2ValueReference`.
pub type fmi2ValueReference = c_uint;
/// `fmi2Real`.
pub type fmi2Real = f64;
/// `fmi2Integer`.
pub type fmi2Integer = c_int;
/// `fmi2Boolean`.
pub type fmi2Boolean = c_int;
/// `fmi2String`.
pub type fmi2String = *const c_char;
/// `fmi2Byte`.
pub type fmi2Byte = c_char;
/// `fmi2Status` (`fmi2OK` = 0 … `fmi2Pending` = 5).
pub type fmi2Status = c_int;
/// `fmi2Type`.
pub type fmi2Type = c_int;
/// `fmi2StatusKind`.
pub type fmi2StatusKind = c_int;

/// fmi2OK.
pub const FMI2_OK: fmi2Status = 0;
/// fmi2Warning.
pub const FMI2_WARNING: fmi2Status = 1;
/// fmi2Discard.
pub const FMI2_DISCARD: fmi2Status = 2;
/// fmi2Error.
pub const FMI2_ERROR: fmi2Status = 3;
/// fmi2Fatal.
pub const FMI2_FATAL: fmi2Status = 4;
const FMI2_COSIMULATION: fmi2Type = 1;
const FMI2_LAST_SUCCESSFUL_TIME: fmi2StatusKind = 2;

/// `fmi2CallbackLogger` (variadic; we always pass a complete message with `%` escaped).
pub type Logger = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    ...
);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct fmi2CallbackFunctions {
    /// Logger.
    pub logger: Option<Logger>,
    /// Allocator (unused: canNotUseMemoryManagementFunctions).
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// Deallocator (unused).
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// Asynchronous step callback (unused).
    pub step_finished: Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>,
    /// Passed back to the logger.
    pub component_environment: fmi2ComponentEnvironment,
}

/// The FMI 2.0 side of [`crate::boundary`].
pub(crate) struct Fmi2;

impl Api for Fmi2 {
    const MAGIC: u64 = 0x6865_7462_6f46_4d55; // "hetboFMU"
    const OK: c_int = FMI2_OK;
    const ERROR: c_int = FMI2_ERROR;
    const FATAL: c_int = FMI2_FATAL;
    const TOKEN: &'static str = "GUID";
    type Logger = Logger;

    fn log_to(
        logger: Logger,
        env: *mut c_void,
        name: &CStr,
        status: c_int,
        category: &str,
        msg: &str,
    ) {
        // The message is passed as the format string; escape % so no varargs are read.
        let Ok(msg) = CString::new(msg.replace('%', "%%").replace('\0', " ")) else {
            return;
        };
        let Ok(cat) = CString::new(category) else {
            return;
        };
        // SAFETY: the importer gave us this logger for this environment.
        unsafe { logger(env, name.as_ptr(), status, cat.as_ptr(), msg.as_ptr()) };
    }
}

/// `fmi2GetTypesPlatform`.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`: the GUID picks the model (see [`crate::guid`]).
///
/// # Safety
/// Pointers as in the FMI 2.0 standard.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    // SAFETY: null or the importer's callback struct.
    let (logger, env) = match unsafe { functions.as_ref() } {
        None => (None, std::ptr::null_mut()),
        Some(f) => (f.logger, f.component_environment),
    };
    Fmi2::instantiate(
        "fmi2Instantiate",
        instance_name,
        logger,
        env,
        logging_on != 0,
        (guid, "fmuGUID"),
        resource_location,
        || match fmu_type {
            FMI2_COSIMULATION => Ok(()),
            _ => Err(FmuError::NotCoSimulation),
        },
    )
}

shared_entries! { Fmi2, fmi2Component, fmi2Status, fmi2Boolean, fmi2String, fmi2FMUstate, fmi2Byte,
    "FMUstate*";
    fmi2FreeInstance, fmi2SetDebugLogging, fmi2ExitInitializationMode, fmi2Terminate, fmi2Reset,
    fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate, fmi2SerializedFMUstateSize,
    fmi2SerializeFMUstate, fmi2DeSerializeFMUstate
}

/// `fmi2SetupExperiment`.
#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    stop_time_defined: fmi2Boolean,
    stop_time: fmi2Real,
) -> fmi2Status {
    let stop = (stop_time_defined != 0).then_some(stop_time);
    Fmi2::run(c, "fmi2SetupExperiment", |comp| {
        comp.inst.setup(start_time, stop)
    })
}

/// `fmi2EnterInitializationMode`.
#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    Fmi2::run(c, "fmi2EnterInitializationMode", |comp| {
        comp.inst.enter_init()
    })
}

/// `fmi2GetReal`.
#[no_mangle]
pub extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    Fmi2::run(c, "fmi2GetReal", |comp| {
        get_each(vr, value, nvr, ["vr", "value"], |r| comp.inst.get(r))
    })
}

/// `fmi2SetReal`.
#[no_mangle]
pub extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    Fmi2::run(c, "fmi2SetReal", |comp| {
        set_each(vr, value, nvr, ["vr", "value"], |r, v| comp.inst.set(r, v))
    })
}

/// `fmi2GetInteger`: the controller's horizon, rollouts and seed.
#[no_mangle]
pub extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    Fmi2::run(c, "fmi2GetInteger", |comp| {
        get_each(vr, value, nvr, ["vr", "value"], |r| {
            let v = comp.inst.get_int(r)?;
            fmi2Integer::try_from(v).map_err(|_| FmuError::OutOfRange {
                name: format!("value reference {r}"),
                value: v.to_string(),
                range: "of fmi2Integer".into(),
            })
        })
    })
}

/// `fmi2SetInteger`: the controller's horizon, rollouts and seed, each
/// checked against its declared range.
#[no_mangle]
pub extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    Fmi2::run(c, "fmi2SetInteger", |comp| {
        set_each_int(vr, value, nvr, ["vr", "value"], |r, v| {
            comp.inst.set_int(r, v)
        })
    })
}

empty_accessors! { Fmi2, fmi2Component, fmi2ValueReference, fmi2Status;
    fmi2GetBoolean / fmi2SetBoolean: fmi2Boolean => "boolean";
    fmi2GetString / fmi2SetString: fmi2String => "string";
}

unsupported! { Fmi2, fmi2Component, fmi2Status;
    /// `fmi2GetDirectionalDerivative`: not provided (providesDirectionalDerivative is false).
    fmi2GetDirectionalDerivative(
        _vu: *const fmi2ValueReference, _nu: usize, _vk: *const fmi2ValueReference, _nk: usize,
        _dvk: *const fmi2Real, _dvu: *mut fmi2Real) => "fmi2GetDirectionalDerivative";
    /// `fmi2SetRealInputDerivatives`: not provided (canInterpolateInputs is false).
    fmi2SetRealInputDerivatives(
        _vr: *const fmi2ValueReference, _nvr: usize, _order: *const fmi2Integer,
        _value: *const fmi2Real) => "fmi2SetRealInputDerivatives";
    /// `fmi2GetRealOutputDerivatives`: not provided (maxOutputDerivativeOrder is 0).
    fmi2GetRealOutputDerivatives(
        _vr: *const fmi2ValueReference, _nvr: usize, _order: *const fmi2Integer,
        _value: *mut fmi2Real) => "fmi2GetRealOutputDerivatives";
    /// `fmi2CancelStep`: steps are synchronous, nothing to cancel.
    fmi2CancelStep() => "fmi2CancelStep (steps are synchronous)";
}

/// `fmi2DoStep`: h/dt steps of the built-in model with the inputs held.
#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: fmi2Component,
    current: fmi2Real,
    h: fmi2Real,
    _no_set_prior: fmi2Boolean,
) -> fmi2Status {
    Fmi2::run(c, "fmi2DoStep", |comp| {
        comp.inst.do_step(current, h)?;
        comp.log_step("fmi2DoStep");
        Ok(())
    })
}

/// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` gives the current time.
#[no_mangle]
pub extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    v: *mut fmi2Real,
) -> fmi2Status {
    Fmi2::with(c, "fmi2GetRealStatus", |comp| {
        if s != FMI2_LAST_SUCCESSFUL_TIME {
            return Ok(FMI2_DISCARD);
        }
        out(v, "value", comp.inst.time())?;
        Ok(FMI2_OK)
    })
}

/// Status getters with nothing to report: no step is ever pending
/// (fmi2Pending never happens), so they all return fmi2Discard.
macro_rules! discard_status {
    ($($name:ident: $t:ty;)+) => {$(
        #[doc = concat!("`", stringify!($name), "`: fmi2Discard (no step is ever pending).")]
        #[no_mangle]
        pub extern "C" fn $name(c: fmi2Component, _s: fmi2StatusKind, _v: *mut $t) -> fmi2Status {
            Fmi2::with(c, stringify!($name), |_| Ok(FMI2_DISCARD))
        }
    )+};
}
discard_status! {
    fmi2GetStatus: fmi2Status;
    fmi2GetIntegerStatus: fmi2Integer;
    fmi2GetBooleanStatus: fmi2Boolean;
    fmi2GetStringStatus: fmi2String;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guid;

    fn inst(model: &str, state: bool) -> fmi2Component {
        inst_of(&CString::new(guid(model, state)).unwrap())
    }

    fn inst_of(guid: &CStr) -> fmi2Component {
        // SAFETY: valid C strings, no callbacks.
        unsafe {
            fmi2Instantiate(
                c"t".as_ptr(),
                FMI2_COSIMULATION,
                guid.as_ptr(),
                std::ptr::null(),
                std::ptr::null(),
                0,
                0,
            )
        }
    }

    #[test]
    fn c_api_steps_and_restores_state() {
        let c = inst("pendulum", true);
        assert!(!c.is_null());
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_OK);
        let u = [1.0];
        assert_eq!(fmi2SetReal(c, [2u32].as_ptr(), 1, u.as_ptr()), FMI2_OK);
        let mut s: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut s), FMI2_OK);
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 1), FMI2_OK);
        let mut a = [0.0; 2];
        assert_eq!(
            fmi2GetReal(c, [0u32, 1].as_ptr(), 2, a.as_mut_ptr()),
            FMI2_OK
        );
        let mut n = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(c, s, &mut n), FMI2_OK);
        let mut buf = vec![0 as c_char; n];
        assert_eq!(fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), n), FMI2_OK);
        let mut s2: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate(c, buf.as_ptr(), n, &mut s2),
            FMI2_OK
        );
        assert_eq!(fmi2SetFMUstate(c, s2), FMI2_OK);
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 1), FMI2_OK);
        let mut b = [0.0; 2];
        assert_eq!(
            fmi2GetReal(c, [0u32, 1].as_ptr(), 2, b.as_mut_ptr()),
            FMI2_OK
        );
        assert_eq!(a, b);
        assert_eq!(fmi2FreeFMUstate(c, &mut s), FMI2_OK);
        assert!(s.is_null());
        assert_eq!(fmi2FreeFMUstate(c, &mut s2), FMI2_OK);
        assert_eq!(fmi2DoStep(c, 5.0, 0.1, 1), FMI2_ERROR);
        assert_eq!(
            fmi2GetReal(c, [99u32].as_ptr(), 1, a.as_mut_ptr()),
            FMI2_ERROR
        );
        assert_eq!(
            fmi2GetReal(c, std::ptr::null(), 1, a.as_mut_ptr()),
            FMI2_ERROR
        );
        fmi2FreeInstance(c);
    }

    #[test]
    fn nostate_variant_and_bad_guid() {
        let c = inst("pendulum", false);
        let mut s: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut s), FMI2_ERROR);
        fmi2FreeInstance(c);
        assert!(inst_of(c"nope").is_null());
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.1, 0), FMI2_ERROR);
    }
}
