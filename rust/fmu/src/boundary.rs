//! What the FMI 2.0 ([`crate::fmi2`]) and FMI 3.0 ([`crate::fmi3`]) C APIs
//! share: the instance behind a handle, the panic and pointer checks every
//! exported function runs under, and the FMU-state functions. Each API
//! supplies only what differs ([`Api`]: status codes, instance magic, the
//! logger's signature), so both report errors the same way.

use crate::error::{FmuError, Result};
use crate::instance::{FmuInstance, InstanceSnapshot};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Marks a live FMU state box (shared by both APIs: the states are the same).
pub(crate) const STATE_MAGIC: u64 = 0x6865_7462_6f53_5441; // "hetboSTA"

/// One FMI version's side of the boundary. The provided functions run an
/// exported function's body on the instance behind a handle.
pub(crate) trait Api: Sized {
    /// First u64 of this API's instances; distinct per version, so a handle
    /// of one version given to the other is rejected, not misread.
    const MAGIC: u64;
    /// `fmiXOK`.
    const OK: c_int;
    /// `fmiXError`.
    const ERROR: c_int;
    /// `fmiXFatal`.
    const FATAL: c_int;
    /// What this version calls the token that picks the model: "GUID"
    /// (FMI 2.0) or "instantiation token" (FMI 3.0).
    const TOKEN: &'static str;
    /// The importer's logger callback.
    type Logger: Copy;

    /// Sends one complete message to `logger`.
    fn log_to(
        logger: Self::Logger,
        env: *mut c_void,
        name: &CStr,
        status: c_int,
        category: &str,
        msg: &str,
    );

    /// Runs `f` on the instance behind `c` with panic and pointer checks;
    /// an error is logged as `<op>: <message>` and becomes `fmiXError`, a
    /// panic `fmiXFatal`.
    fn with(
        c: *mut c_void,
        op: &'static str,
        f: impl FnOnce(&mut Component<Self>) -> Result<c_int>,
    ) -> c_int {
        let Some(comp) = component::<Self>(c) else {
            return Self::ERROR;
        };
        match catch_unwind(AssertUnwindSafe(|| f(comp))) {
            Ok(Ok(status)) => status,
            Ok(Err(e)) => {
                comp.log(Self::ERROR, "logStatusError", &format!("{op}: {e}"));
                Self::ERROR
            }
            Err(_) => {
                comp.log(
                    Self::FATAL,
                    "logStatusFatal",
                    &format!("{op}: internal panic"),
                );
                Self::FATAL
            }
        }
    }

    /// [`Api::with`] for a body that returns `fmiXOK` when it succeeds.
    fn run(
        c: *mut c_void,
        op: &'static str,
        f: impl FnOnce(&mut Component<Self>) -> Result<()>,
    ) -> c_int {
        Self::with(c, op, |comp| f(comp).map(|()| Self::OK))
    }

    /// [`Api::run`] for an FMU-state function: refused with `op` in the
    /// message unless the instance supports FMU states.
    fn run_state(
        c: *mut c_void,
        op: &'static str,
        f: impl FnOnce(&mut FmuInstance) -> Result<()>,
    ) -> c_int {
        Self::run(c, op, |comp| {
            comp.inst.check_serialize(op)?;
            f(&mut comp.inst)
        })
    }

    /// The body of `fmi2Instantiate` / `fmi3InstantiateCoSimulation`:
    /// `check` refuses what this API does not offer, the token picks the
    /// instance; null (after a logged error) when anything fails.
    #[allow(clippy::too_many_arguments)]
    fn instantiate(
        op: &str,
        name: *const c_char,
        logger: Option<Self::Logger>,
        env: *mut c_void,
        logging_on: bool,
        token: (*const c_char, &'static str),
        resources: *const c_char,
        check: impl FnOnce() -> Result<()>,
    ) -> *mut c_void {
        let r = catch_unwind(AssertUnwindSafe(|| {
            let name = instance_name(name);
            let made = check().and_then(|()| {
                let t = owned(token.0).ok_or(FmuError::Null(token.1))?;
                FmuInstance::instantiate(&t, owned(resources).as_deref(), Self::TOKEN)
            });
            match made {
                Ok(inst) => Box::into_raw(Box::new(Component::<Self> {
                    magic: Self::MAGIC,
                    name,
                    logger,
                    env,
                    logging_on,
                    inst,
                })) as *mut c_void,
                Err(e) => {
                    log::<Self>(logger, env, &name, &format!("{op}: {e}"));
                    std::ptr::null_mut()
                }
            }
        }));
        r.unwrap_or(std::ptr::null_mut())
    }

    /// The body of `fmiXFreeInstance`: frees an instance of this API once;
    /// anything else is ignored.
    fn free(c: *mut c_void) {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            if component::<Self>(c).is_none() {
                return;
            }
            // SAFETY: magic checked; the importer frees each instance once.
            unsafe { *(c as *mut u64) = 0 };
            // SAFETY: made by Box::into_raw in `instantiate`.
            drop(unsafe { Box::from_raw(c as *mut Component<Self>) });
        }));
    }
}

/// One instance of either API. repr(C), magic first: the magic of an
/// unknown pointer is read as its first u64 before any reference is made.
#[repr(C)]
pub(crate) struct Component<A: Api> {
    magic: u64,
    name: CString,
    logger: Option<A::Logger>,
    env: *mut c_void,
    /// Whether per-step messages are logged (errors always are).
    pub(crate) logging_on: bool,
    /// The plant or controller.
    pub(crate) inst: FmuInstance,
}

impl<A: Api> Component<A> {
    /// Logs to the importer, if it gave a logger.
    pub(crate) fn log(&self, status: c_int, category: &str, msg: &str) {
        if let Some(l) = self.logger {
            A::log_to(l, self.env, &self.name, status, category, msg);
        }
    }

    /// The per-step message of `op` (doStep) when debug logging is on.
    pub(crate) fn log_step(&self, op: &str) {
        if self.logging_on {
            let msg = format!("{op}: t = {} s", self.inst.time());
            self.log(A::OK, "logAll", &msg);
        }
    }
}

/// The instance behind `c`, if it is a live one of API `A`.
fn component<'a, A: Api>(c: *mut c_void) -> Option<&'a mut Component<A>> {
    if c.is_null() {
        return None;
    }
    // SAFETY: c points at an instance of this library (FMI contract); the
    // instances of both APIs start with their u64 magic.
    if unsafe { *(c as *const u64) } != A::MAGIC {
        return None;
    }
    // SAFETY: made by `Api::instantiate` (magic checked); the importer does
    // not call one instance from two threads at once.
    Some(unsafe { &mut *(c as *mut Component<A>) })
}

/// An error message for an instance that does not exist (yet or any more).
pub(crate) fn log<A: Api>(logger: Option<A::Logger>, env: *mut c_void, name: &CStr, msg: &str) {
    if let Some(l) = logger {
        A::log_to(l, env, name, A::ERROR, "logStatusError", msg);
    }
}

/// The instance name the importer gave, `hetbo` if none.
pub(crate) fn instance_name(p: *const c_char) -> CString {
    if p.is_null() {
        CString::from(c"hetbo")
    } else {
        // SAFETY: FMI strings are NUL-terminated.
        CString::from(unsafe { CStr::from_ptr(p) })
    }
}

/// A C string of the importer as Rust text, None for null.
fn owned(p: *const c_char) -> Option<String> {
    // SAFETY: FMI strings are NUL-terminated.
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// The importer's `n` elements at `p` (none for n = 0, even at null).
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

/// As [`slice`], writable.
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

/// Writes `v` to an out pointer of the importer.
pub(crate) fn out<T>(p: *mut T, what: &'static str, v: T) -> Result<()> {
    if p.is_null() {
        return Err(FmuError::Null(what));
    }
    // SAFETY: non-null out pointer from the importer.
    unsafe { *p = v };
    Ok(())
}

/// The body of a getter or setter of a type this FMU has no variables of:
/// zero references succeed.
pub(crate) fn no_variables(nvr: usize, what: &'static str) -> Result<()> {
    if nvr == 0 {
        Ok(())
    } else {
        Err(FmuError::NoSuchType(what))
    }
}

/// Reads `n` values through `get` into `values`; `what` names the two arrays.
pub(crate) fn get_each<T>(
    vr: *const u32,
    values: *mut T,
    n: usize,
    what: [&'static str; 2],
    mut get: impl FnMut(u32) -> Result<T>,
) -> Result<()> {
    let vr = slice(vr, n, what[0])?;
    for (o, &r) in slice_mut(values, n, what[1])?.iter_mut().zip(vr) {
        *o = get(r)?;
    }
    Ok(())
}

/// Sets `n` reals through `set`, stopping at the first refusal.
pub(crate) fn set_each(
    vr: *const u32,
    values: *const f64,
    n: usize,
    what: [&'static str; 2],
    mut set: impl FnMut(u32, f64) -> Result<()>,
) -> Result<()> {
    let vr = slice(vr, n, what[0])?;
    for (&r, &v) in vr.iter().zip(slice(values, n, what[1])?) {
        set(r, v)?;
    }
    Ok(())
}

/// Sets `n` integers through `set`, stopping at the first refusal.
pub(crate) fn set_each_int<T: Copy + Into<i128>>(
    vr: *const u32,
    values: *const T,
    n: usize,
    what: [&'static str; 2],
    mut set: impl FnMut(u32, i128) -> Result<()>,
) -> Result<()> {
    let vr = slice(vr, n, what[0])?;
    for (&r, &v) in vr.iter().zip(slice(values, n, what[1])?) {
        set(r, v.into())?;
    }
    Ok(())
}

/// What an `fmi2FMUstate` / `fmi3FMUState` points at (shared by both APIs).
#[repr(C)]
pub(crate) struct StateBox {
    magic: u64,
    snap: InstanceSnapshot,
}

/// The state box behind an FMU state pointer of this library.
fn state_ref<'a>(s: *mut c_void) -> Result<&'a mut StateBox> {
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

/// Puts `snap` into the importer's state variable `*slot`: a new box if it
/// is null, else the box it points at (`what` names `slot` in errors).
fn store_state(slot: *mut *mut c_void, what: &'static str, snap: InstanceSnapshot) -> Result<()> {
    if slot.is_null() {
        return Err(FmuError::Null(what));
    }
    // SAFETY: slot points at the importer's FMU state variable.
    let slot = unsafe { &mut *slot };
    if slot.is_null() {
        *slot = Box::into_raw(Box::new(StateBox {
            magic: STATE_MAGIC,
            snap,
        })) as *mut c_void;
    } else {
        state_ref(*slot)?.snap = snap;
    }
    Ok(())
}

/// fmiXGetFMUState.
pub(crate) fn get_state(
    inst: &FmuInstance,
    slot: *mut *mut c_void,
    what: &'static str,
) -> Result<()> {
    store_state(slot, what, inst.snapshot()?)
}

/// fmiXSetFMUState.
pub(crate) fn set_state(inst: &mut FmuInstance, state: *mut c_void) -> Result<()> {
    let snap = state_ref(state)?.snap.clone();
    inst.restore(&snap)
}

/// fmiXFreeFMUState: frees `*slot` and sets it to null.
pub(crate) fn free_state(slot: *mut *mut c_void) -> Result<()> {
    if slot.is_null() {
        return Ok(());
    }
    // SAFETY: slot points at the importer's FMU state variable.
    let slot = unsafe { &mut *slot };
    if !slot.is_null() {
        state_ref(*slot)?.magic = 0;
        // SAFETY: made by Box::into_raw in `store_state`.
        drop(unsafe { Box::from_raw(*slot as *mut StateBox) });
        *slot = std::ptr::null_mut();
    }
    Ok(())
}

/// fmiXSerializedFMUStateSize.
pub(crate) fn serialized_size(state: *mut c_void, size: *mut usize) -> Result<()> {
    let n = state_ref(state)?.snap.serialized_size();
    out(size, "size", n)
}

/// fmiXSerializeFMUState: the same bytes for both APIs.
pub(crate) fn serialize(state: *mut c_void, bytes: *mut u8, size: usize) -> Result<()> {
    let data = state_ref(state)?.snap.to_bytes();
    if size < data.len() {
        return Err(FmuError::BufferSize {
            needed: data.len(),
            got: size,
        });
    }
    slice_mut(bytes, data.len(), "serializedState")?.copy_from_slice(&data);
    Ok(())
}

/// fmiXDeserializeFMUState into `*slot` (`what` names `slot` in errors).
pub(crate) fn deserialize(
    inst: &FmuInstance,
    bytes: *const u8,
    size: usize,
    slot: *mut *mut c_void,
    what: &'static str,
) -> Result<()> {
    let snap = inst.snapshot_from_bytes(slice(bytes, size, "serializedState")?)?;
    store_state(slot, what, snap)
}

/// Exported functions this FMU does not provide: each logs `$msg` as not
/// supported and returns `fmiXError`. `$api` is the [`Api`] of the caller.
macro_rules! unsupported {
    ($api:ty, $handle:ty, $status:ty;
     $( $(#[$doc:meta])* $name:ident ( $($arg:ident : $t:ty),* ) => $msg:expr; )+) => {
        $(
            $(#[$doc])*
            #[no_mangle]
            pub extern "C" fn $name(c: $handle $(, $arg: $t)*) -> $status {
                <$api as $crate::boundary::Api>::with(c, stringify!($name), |_| {
                    Err($crate::error::FmuError::Unsupported($msg))
                })
            }
        )+
    };
}
pub(crate) use unsupported;

/// The exported functions whose bodies are the same in both APIs (only
/// their names and C types differ): instance lifetime, debug logging,
/// leaving initialization, terminate, reset, and the FMU-state functions.
/// `$slot` names the state out-pointer in errors.
macro_rules! shared_entries {
    ($api:ident, $handle:ty, $status:ty, $boolean:ty, $string:ty, $state:ty, $byte:ty, $slot:literal;
     $free:ident, $debug:ident, $exit:ident, $terminate:ident, $reset:ident,
     $get:ident, $set:ident, $free_state:ident, $size:ident, $serialize:ident, $deserialize:ident) => {
        #[doc = concat!("`", stringify!($free), "`: frees an instance of this API once; anything else is ignored.")]
        #[no_mangle]
        pub extern "C" fn $free(c: $handle) {
            $api::free(c)
        }

        #[doc = concat!("`", stringify!($debug), "`: switches the per-step log messages (errors are always logged).")]
        #[no_mangle]
        pub extern "C" fn $debug(
            c: $handle,
            logging_on: $boolean,
            _n_categories: usize,
            _categories: *const $string,
        ) -> $status {
            $api::run(c, stringify!($debug), |comp| {
                comp.logging_on = logging_on != 0;
                Ok(())
            })
        }

        #[doc = concat!("`", stringify!($exit), "`: into Step Mode.")]
        #[no_mangle]
        pub extern "C" fn $exit(c: $handle) -> $status {
            $api::run(c, stringify!($exit), |comp| comp.inst.exit_init())
        }

        #[doc = concat!("`", stringify!($terminate), "`.")]
        #[no_mangle]
        pub extern "C" fn $terminate(c: $handle) -> $status {
            $api::run(c, stringify!($terminate), |comp| comp.inst.terminate())
        }

        #[doc = concat!("`", stringify!($reset), "`: back to the state after instantiation.")]
        #[no_mangle]
        pub extern "C" fn $reset(c: $handle) -> $status {
            $api::run(c, stringify!($reset), |comp| comp.inst.reset())
        }

        #[doc = concat!("`", stringify!($get), "`: allocates a snapshot, or overwrites `*state` if non-null.")]
        #[no_mangle]
        pub extern "C" fn $get(c: $handle, state: *mut $state) -> $status {
            $api::run(c, stringify!($get), |comp| {
                $crate::boundary::get_state(&comp.inst, state, $slot)
            })
        }

        #[doc = concat!("`", stringify!($set), "`.")]
        #[no_mangle]
        pub extern "C" fn $set(c: $handle, state: $state) -> $status {
            $api::run_state(c, stringify!($set), |inst| {
                $crate::boundary::set_state(inst, state)
            })
        }

        #[doc = concat!("`", stringify!($free_state), "`: frees `*state` and sets it to null.")]
        #[no_mangle]
        pub extern "C" fn $free_state(c: $handle, state: *mut $state) -> $status {
            $api::run_state(c, stringify!($free_state), |_| {
                $crate::boundary::free_state(state)
            })
        }

        #[doc = concat!("`", stringify!($size), "`.")]
        #[no_mangle]
        pub extern "C" fn $size(c: $handle, state: $state, size: *mut usize) -> $status {
            $api::run_state(c, stringify!($size), |_| {
                $crate::boundary::serialized_size(state, size)
            })
        }

        #[doc = concat!("`", stringify!($serialize), "`: the same bytes in both FMI versions.")]
        #[no_mangle]
        pub extern "C" fn $serialize(
            c: $handle,
            state: $state,
            bytes: *mut $byte,
            size: usize,
        ) -> $status {
            $api::run_state(c, stringify!($serialize), |_| {
                $crate::boundary::serialize(state, bytes.cast(), size)
            })
        }

        #[doc = concat!("`", stringify!($deserialize), "`.")]
        #[no_mangle]
        pub extern "C" fn $deserialize(
            c: $handle,
            bytes: *const $byte,
            size: usize,
            state: *mut $state,
        ) -> $status {
            $api::run_state(c, stringify!($deserialize), |inst| {
                $crate::boundary::deserialize(inst, bytes.cast(), size, state, $slot)
            })
        }
    };
}
pub(crate) use shared_entries;

/// Getters and setters of types this FMU has no variables of: zero
/// references succeed, any other count is an error. The pair form
/// `get / set: T, <arguments after the values>` makes both of one type;
/// the `@` form one function with all its arguments after `nvr`.
macro_rules! empty_accessors {
    ($api:ident, $handle:ty, $vr:ty, $status:ty;
     $(@ $name:ident ( $($arg:ident : $at:ty),* ) $what:literal;)+) => {$(
        #[doc = concat!("`", stringify!($name), "`: no ", $what, " variables; 0 refs succeed.")]
        #[no_mangle]
        pub extern "C" fn $name(c: $handle, _vr: *const $vr, nvr: usize $(, $arg: $at)*) -> $status {
            $api::run(c, stringify!($name), |_| $crate::boundary::no_variables(nvr, $what))
        }
    )+};
    ($api:ident, $handle:ty, $vr:ty, $status:ty;
     $($get:ident / $set:ident : $t:ty $(, $extra:ident : $et:ty)* => $what:literal;)+) => {
        $crate::boundary::empty_accessors! { $api, $handle, $vr, $status; $(
            @ $get(_values: *mut $t $(, $extra: $et)*) $what;
            @ $set(_values: *const $t $(, $extra: $et)*) $what;
        )+ }
    };
}
pub(crate) use empty_accessors;
