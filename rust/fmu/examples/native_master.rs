//! A compiled FMI 3.0 master: loads an extracted controller FMU and an
//! extracted plant FMU with `dlopen` and closes the loop between them, as
//! scripts/fmu/master.py does through fmpy, timing the controller's
//! `fmi3SetFloat64` + `fmi3DoStep` + `fmi3GetFloat64` and the plant's. It
//! shows what the controller FMU costs per step when the master's own call
//! path is a few nanoseconds, as in OMSimulator or an SSP runner.
//!
//! ```text
//! native_master STEPS H THRASH_BYTES  CTRL_DIR CTRL_ID CTRL_TOKEN CTRL_IN CTRL_OUT  PLANT_DIR PLANT_ID PLANT_TOKEN PLANT_IN PLANT_OUT
//! ```
//!
//! `*_IN` / `*_OUT` are comma-separated value references (the controller's
//! observation inputs and action outputs; the plant's action inputs and
//! observation outputs, in the same order). Between steps, outside the timed
//! calls, the master reads and writes `THRASH_BYTES` of its own memory (0:
//! nothing), standing in for an interpreted master's footprint in the caches.
//! Prints one line per step: the action's and the plant's next outputs' bits
//! in hex (comma-separated), then the controller's and the plant's call time
//! in nanoseconds. scripts/bench_fmu_controller.py
//! runs it.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

use libloading::{Library, Symbol};

type Inst = *mut c_void;
type Logger = unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);
type Instantiate = unsafe extern "C" fn(
    *const c_char,
    *const c_char,
    *const c_char,
    bool,
    bool,
    bool,
    bool,
    *const u32,
    usize,
    *mut c_void,
    Option<Logger>,
    *const c_void,
) -> Inst;
type EnterInit = unsafe extern "C" fn(Inst, bool, f64, f64, bool, f64) -> c_int;
type OnInst = unsafe extern "C" fn(Inst) -> c_int;
type Free = unsafe extern "C" fn(Inst);
type Floats = unsafe extern "C" fn(Inst, *const u32, usize, *mut f64, usize) -> c_int;
type DoStep =
    unsafe extern "C" fn(Inst, f64, f64, bool, *mut bool, *mut bool, *mut bool, *mut f64) -> c_int;

unsafe extern "C" fn log(_: *mut c_void, status: c_int, cat: *const c_char, msg: *const c_char) {
    let s = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the FMU passes NUL-terminated strings.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    eprintln!("fmu [status {status}] {}: {}", s(cat), s(msg));
}

/// One loaded FMU instance and the functions the loop calls.
struct Fmu {
    _lib: Library,
    inst: Inst,
    set: Floats,
    get: Floats,
    step: DoStep,
    terminate: OnInst,
    free: Free,
    inputs: Vec<u32>,
    outputs: Vec<u32>,
}

fn vrs(s: &str) -> Result<Vec<u32>, String> {
    s.split(',')
        .map(|v| {
            v.parse()
                .map_err(|e| format!("bad value reference {v:?}: {e}"))
        })
        .collect()
}

fn ok(status: c_int, what: &str) -> Result<(), String> {
    if status == 0 {
        Ok(())
    } else {
        Err(format!("{what} returned status {status}"))
    }
}

impl Fmu {
    fn load(dir: &str, id: &str, token: &str, inputs: &str, outputs: &str) -> Result<Self, String> {
        let so = format!("{dir}/binaries/{}-linux/{id}.so", std::env::consts::ARCH);
        // SAFETY: an FMU binary; its initialisers are hetbo's own or the plant's.
        let lib = unsafe { Library::new(&so) }.map_err(|e| format!("{so}: {e}"))?;
        // SAFETY: each symbol is read as its FMI 3.0 signature, declared above.
        unsafe {
            fn sym<T: Copy>(lib: &Library, so: &str, name: &str) -> Result<T, String> {
                // SAFETY: the caller names T as the symbol's signature.
                let s: Symbol<T> = unsafe { lib.get(name.as_bytes()) }
                    .map_err(|e| format!("{so}: {name}: {e}"))?;
                Ok(*s)
            }
            let instantiate: Instantiate = sym(&lib, &so, "fmi3InstantiateCoSimulation")?;
            let enter: EnterInit = sym(&lib, &so, "fmi3EnterInitializationMode")?;
            let exit: OnInst = sym(&lib, &so, "fmi3ExitInitializationMode")?;
            let mut fmu = Fmu {
                inst: std::ptr::null_mut(),
                set: sym(&lib, &so, "fmi3SetFloat64")?,
                get: sym(&lib, &so, "fmi3GetFloat64")?,
                step: sym(&lib, &so, "fmi3DoStep")?,
                terminate: sym(&lib, &so, "fmi3Terminate")?,
                free: sym(&lib, &so, "fmi3FreeInstance")?,
                inputs: vrs(inputs)?,
                outputs: vrs(outputs)?,
                _lib: lib,
            };
            let c = |s: &str| CString::new(s).map_err(|e| e.to_string());
            let (name, token, res) = (c(id)?, c(token)?, c(&format!("{dir}/resources/"))?);
            fmu.inst = instantiate(
                name.as_ptr(),
                token.as_ptr(),
                res.as_ptr(),
                false,
                false,
                false,
                false,
                std::ptr::null(),
                0,
                std::ptr::null_mut(),
                Some(log),
                std::ptr::null(),
            );
            if fmu.inst.is_null() {
                return Err(format!("{so}: fmi3InstantiateCoSimulation returned NULL"));
            }
            // From here on, Drop terminates and frees the instance.
            ok(
                enter(fmu.inst, false, 0.0, 0.0, false, 0.0),
                "fmi3EnterInitializationMode",
            )?;
            ok(exit(fmu.inst), "fmi3ExitInitializationMode")?;
            Ok(fmu)
        }
    }

    /// set(inputs) + doStep(t, h) + get(outputs); each status checked.
    fn call(&self, input: &[f64], t: f64, h: f64, output: &mut [f64]) -> Result<(), String> {
        let (mut ev, mut term, mut early, mut last) = (false, false, false, 0.0);
        // SAFETY: arrays of the lengths passed; the instance is live.
        unsafe {
            let (i, o) = (&self.inputs, &self.outputs);
            let s1 = (self.set)(
                self.inst,
                i.as_ptr(),
                i.len(),
                input.as_ptr() as *mut f64,
                input.len(),
            );
            let s2 = (self.step)(
                self.inst, t, h, true, &mut ev, &mut term, &mut early, &mut last,
            );
            let s3 = (self.get)(
                self.inst,
                o.as_ptr(),
                o.len(),
                output.as_mut_ptr(),
                output.len(),
            );
            ok(s1, "fmi3SetFloat64")?;
            ok(s2, "fmi3DoStep")?;
            ok(s3, "fmi3GetFloat64")
        }
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        if self.inst.is_null() {
            return;
        }
        // SAFETY: the instance is live and freed once.
        unsafe {
            (self.terminate)(self.inst);
            (self.free)(self.inst);
        }
    }
}

fn run(args: &[String]) -> Result<(), String> {
    let [steps, h, thrash, c_dir, c_id, c_tok, c_in, c_out, p_dir, p_id, p_tok, p_in, p_out] = args
    else {
        return Err("usage: native_master STEPS H THRASH_BYTES CTRL_DIR CTRL_ID CTRL_TOKEN CTRL_IN CTRL_OUT PLANT_DIR PLANT_ID PLANT_TOKEN PLANT_IN PLANT_OUT".into());
    };
    let num = |s: &str, what: &str| s.parse::<f64>().map_err(|e| format!("{what} {s:?}: {e}"));
    let (steps, h, thrash) = (
        num(steps, "STEPS")? as usize,
        num(h, "H")?,
        num(thrash, "THRASH_BYTES")? as usize,
    );
    let ctrl = Fmu::load(c_dir, c_id, c_tok, c_in, c_out)?;
    let plant = Fmu::load(p_dir, p_id, p_tok, p_in, p_out)?;
    let mut obs = vec![0.0; ctrl.inputs.len()];
    let mut act = vec![0.0; ctrl.outputs.len()];
    let mut junk = vec![0u64; thrash / 8];
    // The plant's start outputs: a get after initialisation.
    // SAFETY: as in `call`.
    ok(
        unsafe {
            (plant.get)(
                plant.inst,
                plant.outputs.as_ptr(),
                obs.len(),
                obs.as_mut_ptr(),
                obs.len(),
            )
        },
        "fmi3GetFloat64",
    )?;
    let mut rows = Vec::with_capacity(steps);
    let mut t = 0.0;
    for k in 0..steps {
        let t0 = Instant::now();
        ctrl.call(&obs, t, h, &mut act)?;
        let t1 = Instant::now();
        plant.call(&act, t, h, &mut obs)?;
        let t2 = Instant::now();
        t += h;
        for (j, x) in junk.iter_mut().enumerate() {
            *x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add((j ^ k) as u64);
        }
        black_box(&mut junk);
        rows.push((act.clone(), obs.clone(), t1 - t0, t2 - t1));
    }
    let bits = |v: &[f64]| -> String {
        let b: Vec<String> = v.iter().map(|x| format!("{:016x}", x.to_bits())).collect();
        b.join(",")
    };
    let mut out = String::new();
    for (a, s, c, p) in rows {
        out += &format!(
            "{} {} {} {}\n",
            bits(&a),
            bits(&s),
            c.as_nanos(),
            p.as_nanos()
        );
    }
    print!("{out}");
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("native_master: {e}");
            ExitCode::FAILURE
        }
    }
}
