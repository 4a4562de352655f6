//! The FMI 2.0 co-simulation C API (`fmi2Functions.h`), exported unmangled.
//!
//! Every function checks its pointers, runs under `catch_unwind` (a panic
//! becomes `fmi2Fatal`, never an unwind into C), and reports errors through
//! the importer's logger with the instance name and a readable message.
#![allow(non_snake_case, non_camel_case_types)]
// These functions are called from C by the FMU importer; pointer validity is
// the FMI contract, checked for null here, so they are safe Rust signatures.
#![allow(clippy::not_unsafe_ptr_arg_deref)]

use crate::error::{FmuError, Result};
use crate::unit::{Unit, UnitSnapshot};
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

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

const COMPONENT_MAGIC: u64 = 0x6865_7462_6f46_4d55; // "hetboFMU"
pub(crate) const STATE_MAGIC: u64 = 0x6865_7462_6f53_5441; // "hetboSTA"

// repr(C), magic first: `with` reads the first u64 of an unknown pointer
// before making a reference (FMI 3.0 instances of `ffi3` start the same way).
#[repr(C)]
struct Component {
    magic: u64,
    name: CString,
    logger: Option<Logger>,
    env: fmi2ComponentEnvironment,
    logging_on: bool,
    inst: Unit,
}

/// What an `fmi2FMUstate` / `fmi3FMUState` points at (shared by both APIs).
#[repr(C)]
pub(crate) struct StateBox {
    pub(crate) magic: u64,
    pub(crate) snap: UnitSnapshot,
}

fn log_raw(
    logger: Option<Logger>,
    env: fmi2ComponentEnvironment,
    name: &CStr,
    status: fmi2Status,
    category: &str,
    msg: &str,
) {
    let Some(logger) = logger else { return };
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

impl Component {
    fn log(&self, status: fmi2Status, category: &str, msg: &str) {
        log_raw(self.logger, self.env, &self.name, status, category, msg);
    }
}

/// Runs `f` on the component behind `c` with panic and pointer checks.
fn with(
    c: fmi2Component,
    op: &'static str,
    f: impl FnOnce(&mut Component) -> Result<fmi2Status>,
) -> fmi2Status {
    if c.is_null() {
        return FMI2_ERROR;
    }
    // SAFETY: c points at an instance of this library (FMI contract); FMI 2.0
    // and 3.0 instances both start with their u64 magic.
    if unsafe { *(c as *const u64) } != COMPONENT_MAGIC {
        return FMI2_ERROR;
    }
    // SAFETY: made by fmi2Instantiate (magic checked); the importer does not
    // call one instance from two threads at once.
    let comp = unsafe { &mut *(c as *mut Component) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(Ok(status)) => status,
        Ok(Err(e)) => {
            comp.log(FMI2_ERROR, "logStatusError", &format!("{op}: {e}"));
            FMI2_ERROR
        }
        Err(_) => {
            comp.log(
                FMI2_FATAL,
                "logStatusFatal",
                &format!("{op}: internal panic"),
            );
            FMI2_FATAL
        }
    }
}

pub(crate) fn slice<'a, T>(p: *const T, n: usize, what: &'static str) -> Result<&'a [T]> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(FmuError::Null(what));
    }
    // SAFETY: the importer passes n valid elements at p (FMI contract).
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

pub(crate) fn slice_mut<'a, T>(p: *mut T, n: usize, what: &'static str) -> Result<&'a mut [T]> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(FmuError::Null(what));
    }
    // SAFETY: as in `slice`.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

pub(crate) fn state_ref<'a>(s: *mut c_void) -> Result<&'a mut StateBox> {
    if s.is_null() {
        return Err(FmuError::Null("FMUstate"));
    }
    // SAFETY: s was made by Get/DeserializeFMUstate of this library (FMI
    // contract); a StateBox starts with its u64 magic.
    if unsafe { *(s as *const u64) } != STATE_MAGIC {
        return Err(FmuError::BadSerializedState(
            "the FMUstate pointer was not made by this FMU".into(),
        ));
    }
    // SAFETY: magic checked.
    Ok(unsafe { &mut *(s as *mut StateBox) })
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
    let r = catch_unwind(AssertUnwindSafe(|| {
        let (logger, env) = if functions.is_null() {
            (None, std::ptr::null_mut())
        } else {
            // SAFETY: non-null, points at the importer's callback struct.
            let f = unsafe { &*functions };
            (f.logger, f.component_environment)
        };
        let name = if instance_name.is_null() {
            CString::from(c"hetbo")
        } else {
            // SAFETY: FMI strings are NUL-terminated.
            CString::from(unsafe { CStr::from_ptr(instance_name) })
        };
        let fail = |msg: String| {
            log_raw(
                logger,
                env,
                &name,
                FMI2_ERROR,
                "logStatusError",
                &format!("fmi2Instantiate: {msg}"),
            );
            std::ptr::null_mut()
        };
        if fmu_type != FMI2_COSIMULATION {
            return fail(FmuError::NotCoSimulation.to_string());
        }
        if guid.is_null() {
            return fail(FmuError::Null("fmuGUID").to_string());
        }
        // SAFETY: NUL-terminated.
        let g = unsafe { CStr::from_ptr(guid) }
            .to_string_lossy()
            .into_owned();
        let resources = (!resource_location.is_null()).then(|| {
            // SAFETY: NUL-terminated.
            unsafe { CStr::from_ptr(resource_location) }
                .to_string_lossy()
                .into_owned()
        });
        let inst = match Unit::instantiate(&g, resources.as_deref()) {
            Ok(v) => v,
            Err(e) => return fail(e.to_string()),
        };
        let comp = Box::new(Component {
            magic: COMPONENT_MAGIC,
            name,
            logger,
            env,
            logging_on: logging_on != 0,
            inst,
        });
        Box::into_raw(comp) as fmi2Component
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// `fmi2FreeInstance`.
#[no_mangle]
pub extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: as in `with`; the importer frees each instance once.
        if unsafe { *(c as *const u64) } != COMPONENT_MAGIC {
            return;
        }
        // SAFETY: magic checked.
        unsafe { *(c as *mut u64) = 0 };
        // SAFETY: made by Box::into_raw in fmi2Instantiate.
        drop(unsafe { Box::from_raw(c as *mut Component) });
    }));
}

/// `fmi2SetDebugLogging`.
#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    _n: usize,
    _categories: *const fmi2String,
) -> fmi2Status {
    with(c, "fmi2SetDebugLogging", |comp| {
        comp.logging_on = logging_on != 0;
        Ok(FMI2_OK)
    })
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
    with(c, "fmi2SetupExperiment", |comp| {
        comp.inst
            .setup(start_time, (stop_time_defined != 0).then_some(stop_time))?;
        Ok(FMI2_OK)
    })
}

/// `fmi2EnterInitializationMode`.
#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2EnterInitializationMode", |comp| {
        comp.inst.enter_init()?;
        Ok(FMI2_OK)
    })
}

/// `fmi2ExitInitializationMode`.
#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2ExitInitializationMode", |comp| {
        comp.inst.exit_init()?;
        Ok(FMI2_OK)
    })
}

/// `fmi2Terminate`.
#[no_mangle]
pub extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2Terminate", |comp| {
        comp.inst.terminate()?;
        Ok(FMI2_OK)
    })
}

/// `fmi2Reset`.
#[no_mangle]
pub extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2Reset", |comp| {
        comp.inst.reset()?;
        Ok(FMI2_OK)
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
    with(c, "fmi2GetReal", |comp| {
        let vr = slice(vr, nvr, "vr")?;
        let out = slice_mut(value, nvr, "value")?;
        for (o, &r) in out.iter_mut().zip(vr) {
            *o = comp.inst.get(r)?;
        }
        Ok(FMI2_OK)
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
    with(c, "fmi2SetReal", |comp| {
        let vr = slice(vr, nvr, "vr")?;
        let vals = slice(value, nvr, "value")?;
        for (&r, &v) in vr.iter().zip(vals) {
            comp.inst.set(r, v)?;
        }
        Ok(FMI2_OK)
    })
}

macro_rules! no_vars {
    ($get:ident, $set:ident, $t:ty, $what:literal) => {
        /// Getter of a type this FMU has no variables of.
        #[no_mangle]
        pub extern "C" fn $get(
            c: fmi2Component,
            _vr: *const fmi2ValueReference,
            nvr: usize,
            _v: *mut $t,
        ) -> fmi2Status {
            with(c, stringify!($get), |_| {
                if nvr == 0 {
                    Ok(FMI2_OK)
                } else {
                    Err(FmuError::NoSuchType($what))
                }
            })
        }
        /// Setter of a type this FMU has no variables of.
        #[no_mangle]
        pub extern "C" fn $set(
            c: fmi2Component,
            _vr: *const fmi2ValueReference,
            nvr: usize,
            _v: *const $t,
        ) -> fmi2Status {
            with(c, stringify!($set), |_| {
                if nvr == 0 {
                    Ok(FMI2_OK)
                } else {
                    Err(FmuError::NoSuchType($what))
                }
            })
        }
    };
}
no_vars!(fmi2GetInteger, fmi2SetInteger, fmi2Integer, "integer");
no_vars!(fmi2GetBoolean, fmi2SetBoolean, fmi2Boolean, "boolean");
no_vars!(fmi2GetString, fmi2SetString, fmi2String, "string");

/// `fmi2GetFMUstate`: allocates a snapshot, or overwrites `*state` if non-null.
#[no_mangle]
pub extern "C" fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    with(c, "fmi2GetFMUstate", |comp| {
        let snap = comp.inst.snapshot()?;
        if state.is_null() {
            return Err(FmuError::Null("FMUstate*"));
        }
        // SAFETY: state points at the importer's fmi2FMUstate variable.
        let slot = unsafe { &mut *state };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(StateBox {
                magic: STATE_MAGIC,
                snap,
            })) as fmi2FMUstate;
        } else {
            state_ref(*slot)?.snap = snap;
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2SetFMUstate`.
#[no_mangle]
pub extern "C" fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    with(c, "fmi2SetFMUstate", |comp| {
        comp.inst.check_serialize("fmi2SetFMUstate")?;
        let snap = state_ref(state)?.snap.clone();
        comp.inst.restore(&snap)?;
        Ok(FMI2_OK)
    })
}

/// `fmi2FreeFMUstate`.
#[no_mangle]
pub extern "C" fn fmi2FreeFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    with(c, "fmi2FreeFMUstate", |comp| {
        comp.inst.check_serialize("fmi2FreeFMUstate")?;
        if state.is_null() {
            return Ok(FMI2_OK);
        }
        // SAFETY: state points at the importer's fmi2FMUstate variable.
        let slot = unsafe { &mut *state };
        if !slot.is_null() {
            state_ref(*slot)?.magic = 0;
            // SAFETY: made by Box::into_raw in this module.
            drop(unsafe { Box::from_raw(*slot as *mut StateBox) });
            *slot = std::ptr::null_mut();
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2SerializedFMUstateSize`.
#[no_mangle]
pub extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    with(c, "fmi2SerializedFMUstateSize", |comp| {
        comp.inst.check_serialize("fmi2SerializedFMUstateSize")?;
        let n = state_ref(state)?.snap.serialized_size();
        if size.is_null() {
            return Err(FmuError::Null("size"));
        }
        // SAFETY: non-null out pointer.
        unsafe { *size = n };
        Ok(FMI2_OK)
    })
}

/// `fmi2SerializeFMUstate`.
#[no_mangle]
pub extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    with(c, "fmi2SerializeFMUstate", |comp| {
        comp.inst.check_serialize("fmi2SerializeFMUstate")?;
        let data = state_ref(state)?.snap.to_bytes();
        if size < data.len() {
            return Err(FmuError::BufferSize {
                needed: data.len(),
                got: size,
            });
        }
        let out = slice_mut(bytes as *mut u8, data.len(), "serializedState")?;
        out.copy_from_slice(&data);
        Ok(FMI2_OK)
    })
}

/// `fmi2DeSerializeFMUstate`.
#[no_mangle]
pub extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    with(c, "fmi2DeSerializeFMUstate", |comp| {
        comp.inst.check_serialize("fmi2DeSerializeFMUstate")?;
        let data = slice(bytes as *const u8, size, "serializedState")?;
        let snap = comp.inst.snapshot_from_bytes(data)?;
        if state.is_null() {
            return Err(FmuError::Null("FMUstate*"));
        }
        // SAFETY: state points at the importer's fmi2FMUstate variable.
        let slot = unsafe { &mut *state };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(StateBox {
                magic: STATE_MAGIC,
                snap,
            })) as fmi2FMUstate;
        } else {
            state_ref(*slot)?.snap = snap;
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2GetDirectionalDerivative`: not provided (providesDirectionalDerivative is false).
#[no_mangle]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _vu: *const fmi2ValueReference,
    _nu: usize,
    _vk: *const fmi2ValueReference,
    _nk: usize,
    _dvk: *const fmi2Real,
    _dvu: *mut fmi2Real,
) -> fmi2Status {
    with(c, "fmi2GetDirectionalDerivative", |_| {
        Err(FmuError::Unsupported("fmi2GetDirectionalDerivative"))
    })
}

/// `fmi2SetRealInputDerivatives`: not provided (canInterpolateInputs is false).
#[no_mangle]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    with(c, "fmi2SetRealInputDerivatives", |_| {
        Err(FmuError::Unsupported("fmi2SetRealInputDerivatives"))
    })
}

/// `fmi2GetRealOutputDerivatives`: not provided (maxOutputDerivativeOrder is 0).
#[no_mangle]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    with(c, "fmi2GetRealOutputDerivatives", |_| {
        Err(FmuError::Unsupported("fmi2GetRealOutputDerivatives"))
    })
}

/// `fmi2DoStep`: h/dt steps of the built-in model with the inputs held.
#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: fmi2Component,
    current: fmi2Real,
    h: fmi2Real,
    _no_set_prior: fmi2Boolean,
) -> fmi2Status {
    with(c, "fmi2DoStep", |comp| {
        comp.inst.do_step(current, h)?;
        if comp.logging_on {
            comp.log(
                FMI2_OK,
                "logAll",
                &format!("fmi2DoStep: t = {} s", comp.inst.time()),
            );
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2CancelStep`: steps are synchronous, nothing to cancel.
#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    with(c, "fmi2CancelStep", |_| {
        Err(FmuError::Unsupported(
            "fmi2CancelStep (steps are synchronous)",
        ))
    })
}

/// `fmi2GetStatus`: only meaningful after fmi2Pending, which never happens.
#[no_mangle]
pub extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    _s: fmi2StatusKind,
    _v: *mut fmi2Status,
) -> fmi2Status {
    with(c, "fmi2GetStatus", |_| Ok(FMI2_DISCARD))
}

/// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` gives the current time.
#[no_mangle]
pub extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    v: *mut fmi2Real,
) -> fmi2Status {
    with(c, "fmi2GetRealStatus", |comp| {
        if s != FMI2_LAST_SUCCESSFUL_TIME {
            return Ok(FMI2_DISCARD);
        }
        if v.is_null() {
            return Err(FmuError::Null("value"));
        }
        // SAFETY: non-null out pointer.
        unsafe { *v = comp.inst.time() };
        Ok(FMI2_OK)
    })
}

/// `fmi2GetIntegerStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    _s: fmi2StatusKind,
    _v: *mut fmi2Integer,
) -> fmi2Status {
    with(c, "fmi2GetIntegerStatus", |_| Ok(FMI2_DISCARD))
}

/// `fmi2GetBooleanStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    _s: fmi2StatusKind,
    _v: *mut fmi2Boolean,
) -> fmi2Status {
    with(c, "fmi2GetBooleanStatus", |_| Ok(FMI2_DISCARD))
}

/// `fmi2GetStringStatus`.
#[no_mangle]
pub extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    _s: fmi2StatusKind,
    _v: *mut fmi2String,
) -> fmi2Status {
    with(c, "fmi2GetStringStatus", |_| Ok(FMI2_DISCARD))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guid;

    fn inst(model: &str, state: bool) -> fmi2Component {
        let g = CString::new(guid(model, state)).unwrap();
        // SAFETY: valid C strings, no callbacks.
        unsafe {
            fmi2Instantiate(
                c"t".as_ptr(),
                FMI2_COSIMULATION,
                g.as_ptr(),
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
        let g = c"nope";
        // SAFETY: valid C strings.
        let bad = unsafe {
            fmi2Instantiate(
                c"t".as_ptr(),
                FMI2_COSIMULATION,
                g.as_ptr(),
                std::ptr::null(),
                std::ptr::null(),
                0,
                0,
            )
        };
        assert!(bad.is_null());
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.1, 0), FMI2_ERROR);
    }
}
