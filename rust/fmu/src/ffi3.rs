//! The FMI 3.0 co-simulation C API (`fmi3Functions.h`), exported unmangled
//! next to the FMI 2.0 one of [`crate::ffi`] (every name carries the `fmi3`
//! prefix, so both live in one library).
//!
//! Implemented: instantiation as co-simulation, initialization, Step Mode
//! (`fmi3DoStep`, entered directly by `fmi3ExitInitializationMode` since
//! there is no Event Mode), `fmi3GetFloat64` / `fmi3SetFloat64`, reset,
//! terminate, and get/set/free/serialize/deserialize of the FMU state — all
//! on the same [`Unit`] (plant or controller) the FMI 2.0 API drives. Every other function of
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

use crate::error::{FmuError, Result};
use crate::ffi::{slice, slice_mut, state_ref, StateBox, STATE_MAGIC};
use crate::instance::Phase;
use crate::unit::{Unit, UnitSnapshot};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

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

// Distinct from the FMI 2.0 component's magic: an fmi2Component handed to an
// fmi3 function (or the reverse) is rejected, not misread.
const INSTANCE3_MAGIC: u64 = 0x6865_7462_6f46_4d33; // "hetboFM3"

// repr(C), magic first: the magic of an unknown pointer is read as its first
// u64 before any reference to a Component3 is made (as in `ffi`).
#[repr(C)]
struct Component3 {
    magic: u64,
    name: CString,
    logger: Option<fmi3LogMessageCallback>,
    env: fmi3InstanceEnvironment,
    logging_on: bool,
    inst: Unit,
}

fn log_raw(
    logger: Option<fmi3LogMessageCallback>,
    env: fmi3InstanceEnvironment,
    name: &CStr,
    status: fmi3Status,
    category: &str,
    msg: &str,
) {
    let Some(logger) = logger else { return };
    // FMI 3.0's logger takes no instance name; put it in the message.
    let text = format!("{}: {msg}", name.to_string_lossy()).replace('\0', " ");
    let (Ok(msg), Ok(cat)) = (CString::new(text), CString::new(category)) else {
        return;
    };
    // SAFETY: the importer gave us this callback for this environment.
    unsafe { logger(env, status, cat.as_ptr(), msg.as_ptr()) };
}

impl Component3 {
    fn log(&self, status: fmi3Status, category: &str, msg: &str) {
        log_raw(self.logger, self.env, &self.name, status, category, msg);
    }
}

/// Runs `f` on the instance behind `c` with panic and pointer checks.
fn with(
    c: fmi3Instance,
    op: &'static str,
    f: impl FnOnce(&mut Component3) -> Result<fmi3Status>,
) -> fmi3Status {
    if c.is_null() {
        return FMI3_ERROR;
    }
    // SAFETY: c points at an instance of this library (FMI contract); both
    // instance types start with their u64 magic.
    if unsafe { *(c as *const u64) } != INSTANCE3_MAGIC {
        return FMI3_ERROR;
    }
    // SAFETY: made by fmi3InstantiateCoSimulation (magic checked); the
    // importer does not call one instance from two threads at once.
    let comp = unsafe { &mut *(c as *mut Component3) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(Ok(status)) => status,
        Ok(Err(e)) => {
            comp.log(FMI3_ERROR, "logStatusError", &format!("{op}: {e}"));
            FMI3_ERROR
        }
        Err(_) => {
            comp.log(
                FMI3_FATAL,
                "logStatusFatal",
                &format!("{op}: internal panic"),
            );
            FMI3_FATAL
        }
    }
}

/// Scalar variables only: FMI 3.0 passes nValues separately for arrays.
fn same_count(refs: usize, values: usize) -> Result<()> {
    if refs == values {
        Ok(())
    } else {
        Err(FmuError::ValueCount { refs, values })
    }
}

/// fmi3GetFloat64 of one reference: the FMI 2.0 variables plus `time`.
fn get_float64(inst: &Unit, vr: fmi3ValueReference) -> Result<f64> {
    let t = inst.time_vr();
    if vr == t {
        Ok(inst.time())
    } else if vr > t {
        Err(FmuError::BadValueReference {
            vr,
            count: t as usize + 1,
        })
    } else {
        inst.get(vr)
    }
}

fn set_float64(inst: &mut Unit, vr: fmi3ValueReference, v: f64) -> Result<()> {
    let t = inst.time_vr();
    if vr == t {
        Err(FmuError::NotSettable {
            name: "time".into(),
            when: "(it is the independent variable)",
        })
    } else if vr > t {
        Err(FmuError::BadValueReference {
            vr,
            count: t as usize + 1,
        })
    } else {
        inst.set(vr, v)
    }
}

fn store_state(slot: *mut fmi3FMUState, snap: UnitSnapshot) -> Result<()> {
    if slot.is_null() {
        return Err(FmuError::Null("FMUState*"));
    }
    // SAFETY: slot points at the importer's fmi3FMUState variable.
    let slot = unsafe { &mut *slot };
    if slot.is_null() {
        *slot = Box::into_raw(Box::new(StateBox {
            magic: STATE_MAGIC,
            snap,
        })) as fmi3FMUState;
    } else {
        state_ref(*slot)?.snap = snap;
    }
    Ok(())
}

fn out<T>(p: *mut T, what: &'static str, v: T) -> Result<()> {
    if p.is_null() {
        return Err(FmuError::Null(what));
    }
    // SAFETY: non-null out pointer from the importer.
    unsafe { *p = v };
    Ok(())
}

// ------------------------------------------------------------------ common

/// `fmi3GetVersion`.
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3SetDebugLogging`: switches the per-step log messages (errors are always logged).
#[no_mangle]
pub extern "C" fn fmi3SetDebugLogging(
    c: fmi3Instance,
    logging_on: fmi3Boolean,
    _n_categories: usize,
    _categories: *const fmi3String,
) -> fmi3Status {
    with(c, "fmi3SetDebugLogging", |comp| {
        comp.logging_on = logging_on != 0;
        Ok(FMI3_OK)
    })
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
    let r = catch_unwind(AssertUnwindSafe(|| {
        let name = if instance_name.is_null() {
            CString::from(c"hetbo")
        } else {
            // SAFETY: FMI strings are NUL-terminated.
            CString::from(unsafe { CStr::from_ptr(instance_name) })
        };
        let fail = |e: FmuError| {
            log_raw(
                log_message,
                instance_environment,
                &name,
                FMI3_ERROR,
                "logStatusError",
                &format!("fmi3InstantiateCoSimulation: {e}"),
            );
            std::ptr::null_mut()
        };
        if instantiation_token.is_null() {
            return fail(FmuError::Null("instantiationToken"));
        }
        if event_mode_used != 0 {
            return fail(FmuError::NoEventMode);
        }
        // SAFETY: NUL-terminated.
        let token = unsafe { CStr::from_ptr(instantiation_token) }
            .to_string_lossy()
            .into_owned();
        let resources = (!resource_path.is_null()).then(|| {
            // SAFETY: NUL-terminated.
            unsafe { CStr::from_ptr(resource_path) }
                .to_string_lossy()
                .into_owned()
        });
        let inst = match Unit::instantiate(&token, resources.as_deref()) {
            Ok(v) => v,
            Err(e) => return fail(e),
        };
        let comp = Box::new(Component3 {
            magic: INSTANCE3_MAGIC,
            name,
            logger: log_message,
            env: instance_environment,
            logging_on: logging_on != 0,
            inst,
        });
        Box::into_raw(comp) as fmi3Instance
    }));
    r.unwrap_or(std::ptr::null_mut())
}

fn refuse_instantiation(
    instance_name: fmi3String,
    env: fmi3InstanceEnvironment,
    log_message: Option<fmi3LogMessageCallback>,
    op: &str,
) -> fmi3Instance {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let name = if instance_name.is_null() {
            CString::from(c"hetbo")
        } else {
            // SAFETY: FMI strings are NUL-terminated.
            CString::from(unsafe { CStr::from_ptr(instance_name) })
        };
        log_raw(
            log_message,
            env,
            &name,
            FMI3_ERROR,
            "logStatusError",
            &format!("{op}: {}", FmuError::NotCoSimulation),
        );
    }));
    std::ptr::null_mut()
}

/// `fmi3InstantiateModelExchange`: refused (co-simulation only); returns null.
#[no_mangle]
pub extern "C" fn fmi3InstantiateModelExchange(
    instance_name: fmi3String,
    _instantiation_token: fmi3String,
    _resource_path: fmi3String,
    _visible: fmi3Boolean,
    _logging_on: fmi3Boolean,
    instance_environment: fmi3InstanceEnvironment,
    log_message: Option<fmi3LogMessageCallback>,
) -> fmi3Instance {
    refuse_instantiation(
        instance_name,
        instance_environment,
        log_message,
        "fmi3InstantiateModelExchange",
    )
}

/// `fmi3InstantiateScheduledExecution`: refused (co-simulation only); returns null.
#[no_mangle]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    instance_name: fmi3String,
    _instantiation_token: fmi3String,
    _resource_path: fmi3String,
    _visible: fmi3Boolean,
    _logging_on: fmi3Boolean,
    instance_environment: fmi3InstanceEnvironment,
    log_message: Option<fmi3LogMessageCallback>,
    _clock_update: fmi3UnusedCallback,
    _lock_preemption: fmi3UnusedCallback,
    _unlock_preemption: fmi3UnusedCallback,
) -> fmi3Instance {
    refuse_instantiation(
        instance_name,
        instance_environment,
        log_message,
        "fmi3InstantiateScheduledExecution",
    )
}

/// `fmi3FreeInstance`.
#[no_mangle]
pub extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: as in `with`; the importer frees each instance once.
        if unsafe { *(c as *const u64) } != INSTANCE3_MAGIC {
            return;
        }
        // SAFETY: magic checked.
        unsafe { *(c as *mut u64) = 0 };
        // SAFETY: made by Box::into_raw in fmi3InstantiateCoSimulation.
        drop(unsafe { Box::from_raw(c as *mut Component3) });
    }));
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
    with(c, "fmi3EnterInitializationMode", |comp| {
        comp.inst
            .setup(start_time, (stop_time_defined != 0).then_some(stop_time))?;
        comp.inst.enter_init()?;
        Ok(FMI3_OK)
    })
}

/// `fmi3ExitInitializationMode`: into Step Mode (eventModeUsed is always false).
#[no_mangle]
pub extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status {
    with(c, "fmi3ExitInitializationMode", |comp| {
        comp.inst.exit_init()?;
        Ok(FMI3_OK)
    })
}

/// `fmi3EnterStepMode`: the instance is in Step Mode already after
/// initialization (there is no Event Mode to leave), so this only checks that.
#[no_mangle]
pub extern "C" fn fmi3EnterStepMode(c: fmi3Instance) -> fmi3Status {
    with(c, "fmi3EnterStepMode", |comp| {
        if comp.inst.phase() == Phase::StepMode {
            Ok(FMI3_OK)
        } else {
            Err(FmuError::Phase {
                op: "enterStepMode",
                phase: comp.inst.phase(),
            })
        }
    })
}

/// `fmi3Terminate`.
#[no_mangle]
pub extern "C" fn fmi3Terminate(c: fmi3Instance) -> fmi3Status {
    with(c, "fmi3Terminate", |comp| {
        comp.inst.terminate()?;
        Ok(FMI3_OK)
    })
}

/// `fmi3Reset`: back to the state after instantiation.
#[no_mangle]
pub extern "C" fn fmi3Reset(c: fmi3Instance) -> fmi3Status {
    with(c, "fmi3Reset", |comp| {
        comp.inst.reset()?;
        Ok(FMI3_OK)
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
    with(c, "fmi3GetFloat64", |comp| {
        same_count(nvr, n_values)?;
        let vr = slice(vr, nvr, "valueReferences")?;
        let out = slice_mut(values, nvr, "values")?;
        for (o, &r) in out.iter_mut().zip(vr) {
            *o = get_float64(&comp.inst, r)?;
        }
        Ok(FMI3_OK)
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
    with(c, "fmi3SetFloat64", |comp| {
        same_count(nvr, n_values)?;
        let vr = slice(vr, nvr, "valueReferences")?;
        let vals = slice(values, nvr, "values")?;
        for (&r, &v) in vr.iter().zip(vals) {
            set_float64(&mut comp.inst, r, v)?;
        }
        Ok(FMI3_OK)
    })
}

macro_rules! no_vars3 {
    ($get:ident, $set:ident, $t:ty, $what:literal) => {
        #[doc = concat!("`", stringify!($get), "`: no ", $what, " variables; 0 refs succeed.")]
        #[no_mangle]
        pub extern "C" fn $get(
            c: fmi3Instance,
            _vr: *const fmi3ValueReference,
            nvr: usize,
            _values: *mut $t,
            _n_values: usize,
        ) -> fmi3Status {
            with(c, stringify!($get), |_| {
                if nvr == 0 {
                    Ok(FMI3_OK)
                } else {
                    Err(FmuError::NoSuchType($what))
                }
            })
        }
        #[doc = concat!("`", stringify!($set), "`: no ", $what, " variables; 0 refs succeed.")]
        #[no_mangle]
        pub extern "C" fn $set(
            c: fmi3Instance,
            _vr: *const fmi3ValueReference,
            nvr: usize,
            _values: *const $t,
            _n_values: usize,
        ) -> fmi3Status {
            with(c, stringify!($set), |_| {
                if nvr == 0 {
                    Ok(FMI3_OK)
                } else {
                    Err(FmuError::NoSuchType($what))
                }
            })
        }
    };
}
no_vars3!(fmi3GetFloat32, fmi3SetFloat32, fmi3Float32, "Float32");
no_vars3!(fmi3GetInt8, fmi3SetInt8, i8, "Int8");
no_vars3!(fmi3GetUInt8, fmi3SetUInt8, u8, "UInt8");
no_vars3!(fmi3GetInt16, fmi3SetInt16, i16, "Int16");
no_vars3!(fmi3GetUInt16, fmi3SetUInt16, u16, "UInt16");
no_vars3!(fmi3GetInt32, fmi3SetInt32, i32, "Int32");
no_vars3!(fmi3GetUInt32, fmi3SetUInt32, u32, "UInt32");
no_vars3!(fmi3GetInt64, fmi3SetInt64, i64, "Int64");
no_vars3!(fmi3GetUInt64, fmi3SetUInt64, u64, "UInt64");
no_vars3!(fmi3GetBoolean, fmi3SetBoolean, fmi3Boolean, "Boolean");
no_vars3!(fmi3GetString, fmi3SetString, fmi3String, "String");

/// `fmi3GetBinary`: this FMU has no Binary variables (zero references succeed).
#[no_mangle]
pub extern "C" fn fmi3GetBinary(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    nvr: usize,
    _value_sizes: *mut usize,
    _values: *mut fmi3Binary,
    _n_values: usize,
) -> fmi3Status {
    with(c, "fmi3GetBinary", |_| {
        if nvr == 0 {
            Ok(FMI3_OK)
        } else {
            Err(FmuError::NoSuchType("Binary"))
        }
    })
}

/// `fmi3SetBinary`: this FMU has no Binary variables (zero references succeed).
#[no_mangle]
pub extern "C" fn fmi3SetBinary(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    nvr: usize,
    _value_sizes: *const usize,
    _values: *const fmi3Binary,
    _n_values: usize,
) -> fmi3Status {
    with(c, "fmi3SetBinary", |_| {
        if nvr == 0 {
            Ok(FMI3_OK)
        } else {
            Err(FmuError::NoSuchType("Binary"))
        }
    })
}

/// `fmi3GetClock`: this FMU has no clocks (zero references succeed).
#[no_mangle]
pub extern "C" fn fmi3GetClock(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    nvr: usize,
    _values: *mut fmi3Clock,
) -> fmi3Status {
    with(c, "fmi3GetClock", |_| {
        if nvr == 0 {
            Ok(FMI3_OK)
        } else {
            Err(FmuError::NoSuchType("Clock"))
        }
    })
}

/// `fmi3SetClock`: this FMU has no clocks (zero references succeed).
#[no_mangle]
pub extern "C" fn fmi3SetClock(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    nvr: usize,
    _values: *const fmi3Clock,
) -> fmi3Status {
    with(c, "fmi3SetClock", |_| {
        if nvr == 0 {
            Ok(FMI3_OK)
        } else {
            Err(FmuError::NoSuchType("Clock"))
        }
    })
}

// --------------------------------------------------------------- FMU state

/// `fmi3GetFMUState`: allocates a snapshot, or overwrites `*state` if non-null.
#[no_mangle]
pub extern "C" fn fmi3GetFMUState(c: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    with(c, "fmi3GetFMUState", |comp| {
        let snap = comp.inst.snapshot()?;
        store_state(state, snap)?;
        Ok(FMI3_OK)
    })
}

/// `fmi3SetFMUState`.
#[no_mangle]
pub extern "C" fn fmi3SetFMUState(c: fmi3Instance, state: fmi3FMUState) -> fmi3Status {
    with(c, "fmi3SetFMUState", |comp| {
        comp.inst.check_serialize("fmi3SetFMUState")?;
        let snap = state_ref(state)?.snap.clone();
        comp.inst.restore(&snap)?;
        Ok(FMI3_OK)
    })
}

/// `fmi3FreeFMUState`: frees `*state` and sets it to null.
#[no_mangle]
pub extern "C" fn fmi3FreeFMUState(c: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    with(c, "fmi3FreeFMUState", |comp| {
        comp.inst.check_serialize("fmi3FreeFMUState")?;
        if state.is_null() {
            return Ok(FMI3_OK);
        }
        // SAFETY: state points at the importer's fmi3FMUState variable.
        let slot = unsafe { &mut *state };
        if !slot.is_null() {
            state_ref(*slot)?.magic = 0;
            // SAFETY: made by Box::into_raw in this crate.
            drop(unsafe { Box::from_raw(*slot as *mut StateBox) });
            *slot = std::ptr::null_mut();
        }
        Ok(FMI3_OK)
    })
}

/// `fmi3SerializedFMUStateSize`.
#[no_mangle]
pub extern "C" fn fmi3SerializedFMUStateSize(
    c: fmi3Instance,
    state: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    with(c, "fmi3SerializedFMUStateSize", |comp| {
        comp.inst.check_serialize("fmi3SerializedFMUStateSize")?;
        let n = state_ref(state)?.snap.serialized_size();
        out(size, "size", n)?;
        Ok(FMI3_OK)
    })
}

/// `fmi3SerializeFMUState`: the same bytes as fmi2SerializeFMUstate.
#[no_mangle]
pub extern "C" fn fmi3SerializeFMUState(
    c: fmi3Instance,
    state: fmi3FMUState,
    serialized_state: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    with(c, "fmi3SerializeFMUState", |comp| {
        comp.inst.check_serialize("fmi3SerializeFMUState")?;
        let data = state_ref(state)?.snap.to_bytes();
        if size < data.len() {
            return Err(FmuError::BufferSize {
                needed: data.len(),
                got: size,
            });
        }
        let dst = slice_mut(serialized_state, data.len(), "serializedState")?;
        dst.copy_from_slice(&data);
        Ok(FMI3_OK)
    })
}

/// `fmi3DeserializeFMUState`.
#[no_mangle]
pub extern "C" fn fmi3DeserializeFMUState(
    c: fmi3Instance,
    serialized_state: *const fmi3Byte,
    size: usize,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    with(c, "fmi3DeserializeFMUState", |comp| {
        comp.inst.check_serialize("fmi3DeserializeFMUState")?;
        let data = slice(serialized_state, size, "serializedState")?;
        let snap = comp.inst.snapshot_from_bytes(data)?;
        store_state(state, snap)?;
        Ok(FMI3_OK)
    })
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
    with(c, "fmi3DoStep", |comp| {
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
        if comp.logging_on {
            comp.log(
                FMI3_OK,
                "logAll",
                &format!("fmi3DoStep: t = {} s", comp.inst.time()),
            );
        }
        Ok(FMI3_OK)
    })
}

// ------------------------------------------------------------- unsupported

macro_rules! unsupported3 {
    ($name:ident ( $($arg:ident : $t:ty),* ) $why:literal) => {
        #[doc = concat!("`", stringify!($name), "`: not supported (", $why,
                        "); returns fmi3Error with a log message.")]
        #[no_mangle]
        pub extern "C" fn $name(c: fmi3Instance $(, $arg: $t)*) -> fmi3Status {
            with(c, stringify!($name), |_| {
                Err(FmuError::Unsupported(concat!(stringify!($name), " (", $why, ")")))
            })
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
        assert!(logged("not a hetbo FMU GUID"));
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
            crate::ffi::fmi2Instantiate(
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
        crate::ffi::fmi2FreeInstance(c2);
    }

    fn null() -> *mut fmi3Boolean {
        std::ptr::null_mut()
    }

    fn null_f() -> *mut f64 {
        std::ptr::null_mut()
    }
}
