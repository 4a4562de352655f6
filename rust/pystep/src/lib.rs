//! The MuJoCo bridge's lockstep step without the Python interpreter.
//!
//! A lockstep plant answers one step request per control step, and on a CPU
//! that has just woken each interpreted line and each numpy or pybind11 call
//! costs microseconds. `scripts/sim/mujoco_bridge.py` therefore declares its
//! step queryable with a `MujocoStep` as the callback: well-formed step
//! requests are decoded, clamped, stepped with `mj_step` on the bridge's own
//! `mjData`, read back with `mj_getState` and answered here; everything else
//! (the first request, malformed ones, a simulator that is not reset or has
//! diverged) goes to the Python server's `handle`, which owns every error
//! message. The frame format is `hetbo-wire`'s (docs/protocol.md): the reply
//! is written by its [`StepReplyWriter`] and the action read with its
//! [`f64s`]; the replies decode to the same values as the Python path's
//! (tests/python/test_pystep.py).
//!
//! MuJoCo is called through the function pointers of the `libmujoco` the
//! Python bindings loaded, on the pointers of their `mjModel`/`mjData`, so the
//! Python side and this one step one simulation.

use hetbo_wire::{f64s, StepReplyWriter};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyList};
use std::ffi::c_void;
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

type MjStep = unsafe extern "C" fn(*const c_void, *mut c_void);
type MjGetState = unsafe extern "C" fn(*const c_void, *const c_void, *mut f64, u32);

/// Actions longer than this go through Python (a stack buffer holds one).
const MAX_ACTIONS: usize = 64;

/// Where the bridge's MuJoCo lives and how its step reply is laid out: a
/// dict from `MujocoSim.native_step`, every address the Python side's
/// (`ctypes` function pointers, `_address`, numpy `ctypes.data`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct Layout {
    /// `mj_step` and `mj_getState`.
    step: usize,
    get_state: usize,
    /// The `mjModel`, the `mjData` and its `ctrl` array.
    model: usize,
    data: usize,
    ctrl: usize,
    /// MuJoCo's warning counters and their stride (bytes), and the indices
    /// of the warnings that mean MuJoCo reset a diverged simulation.
    warnings: usize,
    warning_stride: usize,
    unstable: Vec<usize>,
    /// The actuators' ctrlrange.
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The `mjtState` spec of the state vector, its length, the physics
    /// steps per control step and the obs as ranges of the state vector.
    spec: u32,
    nstate: usize,
    frame_skip: usize,
    obs: Vec<(usize, usize)>,
}

/// The step handler of one MuJoCo bridge (see the crate docs).
///
/// Zenoh may call it from several threads at once (two clients stepping one
/// instance); the server's lock serialises the steps, as in Python, and the
/// scratch buffers are only touched under it.
#[pyclass(module = "hetbo_pystep", frozen)]
struct MujocoStep {
    l: Layout,
    step: MjStep,
    get_state: MjGetState,
    /// The Python server (`hbproto.Server`) and simulator (`MujocoSim`).
    server: PyObject,
    sim: PyObject,
    /// The learnt request header (`Server._step_req`) once the server has one.
    request: OnceLock<(Vec<u8>, usize)>,
    scratch: Mutex<Scratch>,
    timing: Option<Py<PyList>>,
}

/// The buffers of one step, reused.
struct Scratch {
    state: Vec<f64>,
    /// The reply frames of this simulator's shapes.
    reply: StepReplyWriter,
}

// The addresses are the bridge's mjModel/mjData, used only under the GIL and
// the server's lock, as the Python code uses them.
unsafe impl Send for MujocoStep {}
unsafe impl Sync for MujocoStep {}

#[pymethods]
impl MujocoStep {
    /// Builds the handler from the bridge's [`Layout`] (a dict).
    #[new]
    #[pyo3(signature = (layout, server, sim, timing=None))]
    fn new(
        layout: Layout,
        server: PyObject,
        sim: PyObject,
        timing: Option<Py<PyList>>,
    ) -> PyResult<Self> {
        let l = layout;
        if [l.step, l.get_state, l.model, l.data, l.ctrl, l.warnings].contains(&0) {
            return Err(PyValueError::new_err("MujocoStep: a null address"));
        }
        if l.lo.len() != l.hi.len()
            || l.lo.is_empty()
            || l.lo.len() > MAX_ACTIONS
            || l.frame_skip == 0
            || l.nstate == 0
        {
            return Err(PyValueError::new_err(format!(
                "MujocoStep: {} actuators (1 to {MAX_ACTIONS} supported), frame skip {}, state size {}",
                l.lo.len(),
                l.frame_skip,
                l.nstate
            )));
        }
        if l.obs.iter().any(|&(a, b)| a >= b || b > l.nstate) {
            return Err(PyValueError::new_err(
                "MujocoStep: an obs range outside the state",
            ));
        }
        let n_obs: usize = l.obs.iter().map(|(a, b)| b - a).sum();
        // SAFETY: the caller passes the addresses of mj_step and mj_getState.
        let (step, get_state) = unsafe {
            (
                std::mem::transmute::<usize, MjStep>(l.step),
                std::mem::transmute::<usize, MjGetState>(l.get_state),
            )
        };
        let scratch = Scratch {
            state: vec![0.0; l.nstate],
            reply: StepReplyWriter::new(n_obs, l.nstate),
        };
        Ok(Self {
            l,
            step,
            get_state,
            server,
            sim,
            request: OnceLock::new(),
            scratch: Mutex::new(scratch),
            timing,
        })
    }

    /// The queryable callback: answers `query` (a zenoh `Query`).
    fn __call__(&self, py: Python<'_>, query: &Bound<'_, PyAny>) -> PyResult<()> {
        let t0 = Instant::now();
        let reply = match self.answer(py, query) {
            Ok(r) => r,
            Err(e) => {
                // As the Python callback: an internal error reply, never a dead callback.
                let msg = format!("step: {e}");
                self.server
                    .bind(py)
                    .getattr("_internal_error")?
                    .call1((msg,))?
            }
        };
        if let Err(e) = query.call_method1("reply", (query.getattr("key_expr")?, reply)) {
            let log = self.server.bind(py).getattr("log")?;
            log.call1((format!("step: could not send reply: {e}"),))?;
        }
        if let Some(t) = &self.timing {
            t.bind(py).append(t0.elapsed().as_secs_f64())?;
        }
        Ok(())
    }
}

/// Releases the server's lock when dropped.
struct Held<'py>(Bound<'py, PyAny>);

impl Drop for Held<'_> {
    fn drop(&mut self) {
        let _ = self.0.call_method0("release");
    }
}

impl MujocoStep {
    fn answer<'py>(
        &self,
        py: Python<'py>,
        query: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let payload = query.getattr("payload")?;
        let data = if payload.is_none() {
            PyBytes::new(py, b"")
        } else {
            payload
                .call_method0("to_bytes")?
                .downcast_into::<PyBytes>()?
        };
        if let Some(r) = self.fast(py, data.as_bytes())? {
            return Ok(r.into_any());
        }
        let server = self.server.bind(py);
        let reply = server.call_method1("handle", ("step", &data))?;
        if self.request.get().is_none() {
            let learnt = server.getattr("_step_req")?;
            if !learnt.is_none() {
                let _ = self.request.set(learnt.extract()?);
            }
        }
        Ok(reply)
    }

    /// A well-formed request on a reset, stable simulator: stepped here.
    /// `None` hands the request to the Python server.
    fn fast<'py>(&self, py: Python<'py>, req: &[u8]) -> PyResult<Option<Bound<'py, PyBytes>>> {
        let Some((head, len)) = self.request.get() else {
            return Ok(None);
        };
        if req.len() != *len || !req.starts_with(head) {
            return Ok(None);
        }
        let l = &self.l;
        let nu = l.lo.len();
        let action = &req[head.len()..];
        if action.len() != 8 * nu {
            return Ok(None);
        }
        let mut u = [0.0f64; MAX_ACTIONS];
        for (i, v) in f64s(action).enumerate() {
            if !v.is_finite() {
                return Ok(None); // the server names the bad entry
            }
            u[i] = v.clamp(l.lo[i], l.hi[i]);
        }
        let server = self.server.bind(py);
        let lock = server.getattr("lock")?;
        lock.call_method0("acquire")?;
        let _held = Held(lock);
        if !server.getattr("is_reset")?.is_truthy()?
            || !self.sim.bind(py).getattr("_diverged")?.is_none()
        {
            return Ok(None);
        }
        // Uncontended: the server's lock is held.
        let Ok(mut scratch) = self.scratch.lock() else {
            return Ok(None);
        };
        let scratch = &mut *scratch;
        // SAFETY: ctrl points at the bridge's mjData.ctrl (nu doubles); the
        // model and data are alive while the Python simulator is, and the
        // server's lock keeps every other MuJoCo call out.
        unsafe {
            std::ptr::copy_nonoverlapping(u.as_ptr(), l.ctrl as *mut f64, nu);
            for _ in 0..l.frame_skip {
                (self.step)(l.model as *const c_void, l.data as *mut c_void);
            }
        }
        if l.unstable.iter().any(|&i| {
            // SAFETY: i indexes MuJoCo's warning array (mjNWARNING entries).
            unsafe {
                std::ptr::read_unaligned(
                    (l.warnings as *const u8).add(i * l.warning_stride) as *const i32
                ) != 0
            }
        }) {
            // MuJoCo reset a diverged simulation: the simulator words the error.
            let reply = self.sim.bind(py).call_method0("_diverged_reply")?;
            return Ok(Some(reply.downcast_into::<PyBytes>()?));
        }
        // SAFETY: state holds mj_stateSize(model, spec) doubles.
        unsafe {
            (self.get_state)(
                l.model as *const c_void,
                l.data as *const c_void,
                scratch.state.as_mut_ptr(),
                l.spec,
            )
        };
        if !scratch.state.iter().all(|x| x.is_finite()) {
            let reply = server.call_method1(
                "_internal_error",
                ("step: the simulation produced a non-finite state (it diverged); reset it",),
            )?;
            return Ok(Some(reply.downcast_into::<PyBytes>()?));
        }
        self.encode(py, scratch).map(Some)
    }

    /// The step reply frame of `s.state` (the time is its first entry),
    /// written straight into the Python bytes object.
    fn encode<'py>(&self, py: Python<'py>, s: &mut Scratch) -> PyResult<Bound<'py, PyBytes>> {
        let err = |e: hetbo_wire::WireError| PyValueError::new_err(format!("MujocoStep: {e}"));
        s.reply.set(s.state[0], None, false, false).map_err(err)?;
        let values = self
            .l
            .obs
            .iter()
            .flat_map(|&(a, b)| &s.state[a..b])
            .chain(&s.state)
            .copied();
        let w = &s.reply;
        PyBytes::new_with(py, w.frame_len(), |out| w.write(values, out).map_err(err))
    }
}

/// The module `hetbo_pystep`.
#[pymodule]
fn hetbo_pystep(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<MujocoStep>()
}
