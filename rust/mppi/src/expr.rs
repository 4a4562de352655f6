//! A running or terminal cost c(s, a, t) of eq. 1 as a straight-line
//! program, evaluated over a batch four states per instruction.
//!
//! This is the form a scripted cost takes once the script host has traced
//! it: hetbo-script calls a task's per-state `cost(s, a, t)` once on
//! symbolic values and records the arithmetic it does. Evaluated here, a
//! scripted cost runs on every thread inside MPPI's fused block pass, like a
//! Rust cost, instead of once per state in an interpreter.
//!
//! Semantics are the script language's, in the order the script wrote them:
//! `+ − × ÷`, `abs`, `sqrt`, `floor`, `ceil` are the IEEE operations; `exp`,
//! `log`, `tan`, `atan2`, `pow`, `fmod`, … the platform functions the
//! interpreter calls; `a % b` is a − ⌊a/b⌋·b (so NaN for b = 0, as
//! LuaJIT's); `min(x, y)` is x if x < y else y and `max(x, y)` x if x > y
//! else y, LuaJIT's `minsd`/`maxsd` order (a NaN on the right is the value,
//! one on the left is not); `x ^ 2` is x·x (what LuaJIT compiles it to). Only sine and cosine differ: they are [`crate::trig`]'s, the
//! functions of the built-in models and costs, within a few units in the
//! last place of the platform's.

use crate::cost::CostBatch;
use crate::error::{MppiError, Result};
use crate::lane::Vector;
use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use wide::f64x4;

/// A function of one value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)] // the names are the functions
pub enum Unary {
    Neg,
    Abs,
    Sqrt,
    Exp,
    Log,
    Log10,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Floor,
    Ceil,
}

impl Unary {
    /// Every function, in the order of the script host's codes (1-based
    /// there).
    pub const ALL: [Unary; 17] = [
        Unary::Neg,
        Unary::Abs,
        Unary::Sqrt,
        Unary::Exp,
        Unary::Log,
        Unary::Log10,
        Unary::Sin,
        Unary::Cos,
        Unary::Tan,
        Unary::Asin,
        Unary::Acos,
        Unary::Atan,
        Unary::Sinh,
        Unary::Cosh,
        Unary::Tanh,
        Unary::Floor,
        Unary::Ceil,
    ];
}

/// A function of two values (the left operand first).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)] // the names are the functions
pub enum Binary {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    /// Lua's `a % b` = a − ⌊a/b⌋·b.
    Mod,
    Min,
    Max,
    Atan2,
    /// C's `fmod` (Lua's `math.fmod`).
    Fmod,
}

impl Binary {
    /// Every function, in the order of the script host's codes (1-based
    /// there).
    pub const ALL: [Binary; 10] = [
        Binary::Add,
        Binary::Sub,
        Binary::Mul,
        Binary::Div,
        Binary::Pow,
        Binary::Mod,
        Binary::Min,
        Binary::Max,
        Binary::Atan2,
        Binary::Fmod,
    ];
}

/// One instruction. Operands are indices of earlier instructions; the last
/// instruction is the program's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    /// Entry `i` of the observation.
    Obs(usize),
    /// Entry `i` of the action.
    Act(usize),
    /// The 0-based step index t within the horizon.
    Time,
    /// A constant.
    Const(f64),
    /// Parameter `i` of the task (`p.name`): a constant of each batch,
    /// set between episodes ([`Program::set_params`]), so one program
    /// serves every value a tuner gives it.
    Param(usize),
    /// A function of one earlier value.
    Unary(Unary, usize),
    /// A function of two earlier values.
    Binary(Binary, usize, usize),
}

/// Programs longer than this are refused: each instruction holds a
/// register of 64 values per thread while a batch is evaluated.
pub const MAX_OPS: usize = 4096;

/// States evaluated together, instruction by instruction.
const CHUNK: usize = 64;

/// A validated program: operands refer to earlier instructions, inputs to
/// entries that exist, and only the instructions the value depends on are
/// kept.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    ops: Vec<Op>,
    obs_dim: usize,
    action_dim: usize,
    /// The task parameters' current values, read once per batch.
    params: ParamValues,
    /// (instruction, entry) of each observation and action read, filled in
    /// one pass over each chunk's rows.
    obs_leaves: Vec<(usize, usize)>,
    act_leaves: Vec<(usize, usize)>,
}

/// The values of a program's [`Op::Param`]s: bits in atomics, so that a
/// program shared by the threads of one batch reads them without a lock
/// and its owner sets them between episodes through `&self`. A clone
/// copies the values: it does not share them.
#[derive(Debug, Default)]
struct ParamValues(Box<[AtomicU64]>);

impl ParamValues {
    fn new(values: &[f64]) -> Self {
        Self(values.iter().map(|v| AtomicU64::new(v.to_bits())).collect())
    }
    fn get(&self, i: usize) -> f64 {
        f64::from_bits(self.0[i].load(Ordering::Relaxed))
    }
    fn values(&self) -> Vec<f64> {
        (0..self.0.len()).map(|i| self.get(i)).collect()
    }
}

impl Clone for ParamValues {
    fn clone(&self) -> Self {
        Self::new(&self.values())
    }
}

impl PartialEq for ParamValues {
    fn eq(&self, other: &Self) -> bool {
        self.values()
            .iter()
            .zip(other.values())
            .all(|(a, b)| a.to_bits() == b.to_bits())
            && self.0.len() == other.0.len()
    }
}

fn invalid(at: usize, reason: String) -> MppiError {
    MppiError::InvalidProgram { at, reason }
}

impl Program {
    /// Validates `ops` for observations of `obs_dim` and actions of
    /// `action_dim` entries (0 for a terminal cost, which has none), and
    /// drops the instructions the last one does not depend on.
    pub fn new(ops: Vec<Op>, obs_dim: usize, action_dim: usize) -> Result<Self> {
        Self::with_params(ops, obs_dim, action_dim, &[])
    }

    /// [`Program::new`] for a task with parameters whose current values
    /// are `params` ([`Op::Param`] `i` reads `params[i]`).
    pub fn with_params(
        ops: Vec<Op>,
        obs_dim: usize,
        action_dim: usize,
        params: &[f64],
    ) -> Result<Self> {
        if ops.is_empty() {
            return Err(invalid(0, "the program is empty".into()));
        }
        for (i, op) in ops.iter().enumerate() {
            let operand = |j: usize| {
                if j < i {
                    Ok(())
                } else {
                    Err(invalid(
                        i,
                        format!("operand {j} is not an earlier instruction"),
                    ))
                }
            };
            match *op {
                Op::Obs(d) if d >= obs_dim => {
                    return Err(invalid(i, format!("observation entry {d} of {obs_dim}")))
                }
                Op::Act(d) if d >= action_dim => {
                    return Err(invalid(i, format!("action entry {d} of {action_dim}")))
                }
                Op::Param(d) if d >= params.len() => {
                    return Err(invalid(
                        i,
                        format!("task parameter {d} of {}", params.len()),
                    ))
                }
                Op::Unary(_, a) => operand(a)?,
                Op::Binary(_, a, b) => {
                    operand(a)?;
                    operand(b)?
                }
                _ => {}
            }
        }
        // x ^ 2 is x·x, as LuaJIT compiles it.
        let ops: Vec<Op> = ops
            .iter()
            .map(|op| match *op {
                Op::Binary(Binary::Pow, a, b) if ops[b] == Op::Const(2.0) => {
                    Op::Binary(Binary::Mul, a, a)
                }
                other => other,
            })
            .collect();
        // Liveness from the value backwards, then renumbering.
        let mut live = vec![false; ops.len()];
        live[ops.len() - 1] = true;
        for i in (0..ops.len()).rev() {
            if !live[i] {
                continue;
            }
            match ops[i] {
                Op::Unary(_, a) => live[a] = true,
                Op::Binary(_, a, b) => {
                    live[a] = true;
                    live[b] = true;
                }
                _ => {}
            }
        }
        let mut index = vec![usize::MAX; ops.len()];
        let mut kept = Vec::new();
        for (i, op) in ops.iter().enumerate() {
            if !live[i] {
                continue;
            }
            index[i] = kept.len();
            kept.push(match *op {
                Op::Unary(u, a) => Op::Unary(u, index[a]),
                Op::Binary(f, a, b) => Op::Binary(f, index[a], index[b]),
                other => other,
            });
        }
        if kept.len() > MAX_OPS {
            return Err(invalid(
                kept.len() - 1,
                format!(
                    "{} instructions, more than {MAX_OPS} (a loop unrolled by the trace?)",
                    kept.len()
                ),
            ));
        }
        let leaves = |f: fn(&Op) -> Option<usize>| -> Vec<(usize, usize)> {
            kept.iter()
                .enumerate()
                .filter_map(|(i, op)| f(op).map(|d| (i, d)))
                .collect()
        };
        let obs_leaves = leaves(|op| match op {
            Op::Obs(d) => Some(*d),
            _ => None,
        });
        let act_leaves = leaves(|op| match op {
            Op::Act(d) => Some(*d),
            _ => None,
        });
        Ok(Self {
            ops: kept,
            obs_dim,
            action_dim,
            params: ParamValues::new(params),
            obs_leaves,
            act_leaves,
        })
    }

    /// Sets the task parameters' values for the batches that follow (the
    /// point a tuner asked for). The count must be the program's.
    pub fn set_params(&self, values: &[f64]) -> Result<()> {
        if values.len() != self.params.0.len() {
            return Err(MppiError::Dim {
                what: "task parameters of a cost program",
                expected: self.params.0.len(),
                got: values.len(),
            });
        }
        for (a, v) in self.params.0.iter().zip(values) {
            a.store(v.to_bits(), Ordering::Relaxed);
        }
        Ok(())
    }

    /// The task parameters' current values.
    pub fn params(&self) -> Vec<f64> {
        self.params.values()
    }

    /// Whether any instruction reads a task parameter.
    pub fn reads_params(&self) -> bool {
        self.ops.iter().any(|op| matches!(op, Op::Param(_)))
    }

    /// The instructions, after validation.
    pub fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// Observation length it reads.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length it reads (0 for a terminal cost).
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Registers for [`GroupLanes::eval_groups`], constants filled in.
    pub(crate) fn group_registers<V: Vector, const G: usize>(&self) -> Vec<[V; G]> {
        self.ops
            .iter()
            .map(|op| match *op {
                Op::Const(c) => [V::splat(c); G],
                Op::Param(i) => [V::splat(self.params.get(i)); G],
                _ => [V::splat(0.0); G],
            })
            .collect()
    }

    /// The value at G groups of four states held in lanes, as a laned
    /// rollout makes them: `obs[g][d]` is entry d of group g's states,
    /// `act[g][d]` of its actions, all at step `t`. Each instruction is
    /// the batch path's lane or scalar function, so the bits are
    /// [`Program::running`]'s. `regs` is from [`Program::group_registers`].
    /// `angle`, if given, is an entry d of the state and (sin, cos) of it
    /// in each group, which `sin`/`cos` of that entry then take (computed
    /// by the model's step with the same bits).
    #[inline(always)]
    fn eval_groups_in<V: Vector, const G: usize, const X: usize, const U: usize>(
        &self,
        regs: &mut [[V; G]],
        obs: &[[V; X]; G],
        act: &[[V; U]; G],
        t: usize,
        angle: Option<(usize, &[(V, V); G])>,
    ) -> [V; G] {
        let of_angle = |a: usize| match (angle, self.ops[a]) {
            (Some((d, sc)), Op::Obs(e)) if e == d => Some(sc),
            _ => None,
        };
        for (i, op) in self.ops.iter().enumerate() {
            let (done, rest) = regs.split_at_mut(i);
            let dst = &mut rest[0];
            match *op {
                Op::Unary(Unary::Sin, a) if of_angle(a).is_some() => {
                    if let Some(sc) = of_angle(a) {
                        *dst = std::array::from_fn(|g| sc[g].0);
                    }
                }
                Op::Unary(Unary::Cos, a) if of_angle(a).is_some() => {
                    if let Some(sc) = of_angle(a) {
                        *dst = std::array::from_fn(|g| sc[g].1);
                    }
                }
                Op::Obs(d) => *dst = std::array::from_fn(|g| obs[g][d]),
                Op::Act(d) => *dst = std::array::from_fn(|g| act[g][d]),
                Op::Time => *dst = [V::splat(t as f64); G],
                Op::Const(_) | Op::Param(_) => {}
                Op::Unary(u, a) => unary_group(u, &done[a], dst),
                Op::Binary(f, a, b) => binary_group(f, &done[a], &done[b], dst),
            }
        }
        regs[regs.len() - 1]
    }

    /// The value at one state, action and step (the scalar path, with the
    /// batch's bits).
    pub fn eval(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64> {
        self.check(obs.len(), action.len(), 1)?;
        let mut r = Vec::with_capacity(self.ops.len());
        for op in &self.ops {
            let v = match *op {
                Op::Obs(d) => obs[d],
                Op::Act(d) => action[d],
                Op::Time => t as f64,
                Op::Const(c) => c,
                Op::Param(i) => self.params.get(i),
                Op::Unary(u, a) => unary_scalar(u, r[a]),
                Op::Binary(f, a, b) => binary_scalar(f, r[a], r[b]),
            };
            r.push(v);
        }
        Ok(r[r.len() - 1])
    }

    fn check(&self, obs: usize, act: usize, n: usize) -> Result<()> {
        if obs != n * self.obs_dim {
            return Err(MppiError::Dim {
                what: "observations of a cost program",
                expected: n * self.obs_dim,
                got: obs,
            });
        }
        if act != n * self.action_dim {
            return Err(MppiError::Dim {
                what: "actions of a cost program",
                expected: n * self.action_dim,
                got: act,
            });
        }
        Ok(())
    }

    /// The running cost of every element of `batch` into `out`: element k
    /// has observation k, action k and t = k mod horizon.
    pub fn running(&self, batch: &CostBatch<'_>, out: &mut [f64]) -> Result<()> {
        let n = batch.rollouts * batch.horizon;
        if batch.obs_dim != self.obs_dim || batch.action_dim != self.action_dim {
            return Err(MppiError::Dim {
                what: "observation and action lengths of a cost program",
                expected: self.obs_dim + self.action_dim,
                got: batch.obs_dim + batch.action_dim,
            });
        }
        self.check(batch.obs.len(), batch.actions.len(), n)?;
        self.rows(batch.obs, batch.actions, batch.horizon, out)
    }

    /// The value at each row of `obs` (a terminal cost: no action, t = 0).
    pub fn terminal(&self, obs: &[f64], out: &mut [f64]) -> Result<()> {
        if self.action_dim != 0 {
            return Err(MppiError::Dim {
                what: "actions of a terminal cost program",
                expected: 0,
                got: self.action_dim,
            });
        }
        self.check(obs.len(), 0, out.len())?;
        self.rows(obs, &[], 1, out)
    }

    fn rows(&self, obs: &[f64], act: &[f64], horizon: usize, out: &mut [f64]) -> Result<()> {
        if !out.is_empty() && horizon == 0 {
            return Err(MppiError::Dim {
                what: "horizon of a cost batch",
                expected: 1,
                got: 0,
            });
        }
        let src = Src {
            obs,
            act,
            no: self.obs_dim,
            nu: self.action_dim,
            horizon,
        };
        REGISTERS.with(|cell| {
            let mut regs = cell.borrow_mut();
            regs.clear();
            regs.resize(self.ops.len() * CHUNK, 0.0);
            #[cfg(target_arch = "x86_64")]
            if crate::lane::avx::available() {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { eval_avx2(self, &src, out, &mut regs) };
            }
            eval_chunks::<f64x4>(self, &src, out, &mut regs)
        });
        Ok(())
    }
}

thread_local! {
    /// Each thread's registers, reused from batch to batch.
    static REGISTERS: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

struct Src<'a> {
    obs: &'a [f64],
    act: &'a [f64],
    no: usize,
    nu: usize,
    horizon: usize,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn eval_avx2(p: &Program, src: &Src<'_>, out: &mut [f64], regs: &mut [f64]) {
    eval_chunks::<crate::lane::Avx4>(p, src, out, regs)
}

/// Instruction by instruction over chunks of [`CHUNK`] states; each
/// instruction fills its register of the chunk.
#[inline(always)]
fn eval_chunks<V: Vector>(p: &Program, src: &Src<'_>, out: &mut [f64], regs: &mut [f64]) {
    let ops = &p.ops;
    for (i, op) in ops.iter().enumerate() {
        match *op {
            Op::Const(c) => regs[i * CHUNK..(i + 1) * CHUNK].fill(c),
            Op::Param(j) => regs[i * CHUNK..(i + 1) * CHUNK].fill(p.params.get(j)),
            _ => {}
        }
    }
    let last = (ops.len() - 1) * CHUNK;
    let mut k0 = 0;
    while k0 < out.len() {
        let len = CHUNK.min(out.len() - k0);
        // The inputs, reading each state's row once.
        leaves(
            &p.obs_leaves,
            &src.obs[k0 * src.no..(k0 + len) * src.no],
            src.no,
            regs,
        );
        leaves(
            &p.act_leaves,
            &src.act[k0 * src.nu..(k0 + len) * src.nu],
            src.nu,
            regs,
        );
        for (i, op) in ops.iter().enumerate() {
            let (done, rest) = regs.split_at_mut(i * CHUNK);
            let dst = &mut rest[..CHUNK];
            let reg = |j: usize| &done[j * CHUNK..(j + 1) * CHUNK];
            match *op {
                Op::Time => {
                    for (e, x) in dst[..len].iter_mut().enumerate() {
                        *x = ((k0 + e) % src.horizon) as f64;
                    }
                }
                Op::Obs(_) | Op::Act(_) | Op::Const(_) | Op::Param(_) => {}
                Op::Unary(u, a) => unary_lanes::<V>(u, reg(a), dst),
                Op::Binary(f, a, b) => binary_lanes::<V>(f, reg(a), reg(b), dst),
            }
        }
        out[k0..k0 + len].copy_from_slice(&regs[last..last + len]);
        k0 += len;
    }
}

/// A lane type whose groups a program is evaluated over by
/// [`GroupLanes::eval_groups`] (the arguments of
/// `Program::eval_groups_in`), in one function per lane type and group
/// count compiled for that type's instructions, not inlined into every
/// model's rollout: the interpreter and its sine and cosine are compiled
/// eight times, not once per model as well (hetbo-mppi's release build
/// took 35 s with it inlined, against 15 s before the programs).
pub(crate) trait GroupLanes: Vector {
    /// [`Program::eval_groups_in`] over this lane type, compiled for the
    /// target's baseline instructions unless the type overrides it.
    #[inline(never)]
    fn eval_groups<const G: usize, const X: usize, const U: usize>(
        p: &Program,
        regs: &mut [[Self; G]],
        obs: &[[Self; X]; G],
        act: &[[Self; U]; G],
        t: usize,
        angle: Option<(usize, &[(Self, Self); G])>,
    ) -> [Self; G] {
        p.eval_groups_in(regs, obs, act, t, angle)
    }
}

impl GroupLanes for f64x4 {}

#[cfg(target_arch = "x86_64")]
impl GroupLanes for crate::lane::Avx4 {
    #[inline(never)]
    fn eval_groups<const G: usize, const X: usize, const U: usize>(
        p: &Program,
        regs: &mut [[Self; G]],
        obs: &[[Self; X]; G],
        act: &[[Self; U]; G],
        t: usize,
        angle: Option<(usize, &[(Self, Self); G])>,
    ) -> [Self; G] {
        // SAFETY: an Avx4 is made only where AVX2 is available (its doc).
        unsafe { eval_groups_avx2(p, regs, obs, act, t, angle) }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn eval_groups_avx2<const G: usize, const X: usize, const U: usize>(
    p: &Program,
    regs: &mut [[crate::lane::Avx4; G]],
    obs: &[[crate::lane::Avx4; X]; G],
    act: &[[crate::lane::Avx4; U]; G],
    t: usize,
    angle: Option<(usize, &[(crate::lane::Avx4, crate::lane::Avx4); G])>,
) -> [crate::lane::Avx4; G] {
    p.eval_groups_in(regs, obs, act, t, angle)
}

/// Entry d of each row of `rows` (rows of `width`) into register i, for
/// each (i, d) of `leaves`.
#[inline(always)]
fn leaves(leaves: &[(usize, usize)], rows: &[f64], width: usize, regs: &mut [f64]) {
    if leaves.is_empty() {
        return;
    }
    for (e, row) in rows.chunks_exact(width).enumerate() {
        for &(i, d) in leaves {
            regs[i * CHUNK + e] = row[d];
        }
    }
}

#[inline(always)]
fn load<V: Vector>(x: &[f64]) -> V {
    V::from_array([x[0], x[1], x[2], x[3]])
}

// The loops below are macros, not functions taking closures: a closure's
// body is compiled on its own, outside the AVX2 function that inlines the
// loop, and its SIMD intrinsics then become calls (measured 6× slower).

/// `dst[k] = f(a[k])` four values at a time, `$x` bound to each vector.
macro_rules! lanes1 {
    ($a:expr, $dst:expr, |$x:ident| $f:expr) => {
        for (x, y) in $a.chunks_exact(4).zip($dst.chunks_exact_mut(4)) {
            let $x: V = load(x);
            y.copy_from_slice(&($f).to_array());
        }
    };
}

/// `dst[k] = f(a[k], b[k])` four values at a time.
macro_rules! lanes2 {
    ($a:expr, $b:expr, $dst:expr, |$x:ident, $y:ident| $f:expr) => {
        for ((x, z), y) in $a
            .chunks_exact(4)
            .zip($b.chunks_exact(4))
            .zip($dst.chunks_exact_mut(4))
        {
            let ($x, $y): (V, V) = (load(x), load(z));
            y.copy_from_slice(&($f).to_array());
        }
    };
}

#[inline(always)]
fn each1(a: &[f64], dst: &mut [f64], f: fn(f64) -> f64) {
    for (x, y) in a.iter().zip(dst.iter_mut()) {
        *y = f(*x);
    }
}

#[inline(always)]
fn each2(a: &[f64], b: &[f64], dst: &mut [f64], f: fn(f64, f64) -> f64) {
    for ((x, z), y) in a.iter().zip(b).zip(dst.iter_mut()) {
        *y = f(*x, *z);
    }
}

#[inline(always)]
fn unary_lanes<V: Vector>(u: Unary, a: &[f64], dst: &mut [f64]) {
    match u {
        Unary::Neg => lanes1!(a, dst, |x| x.neg()),
        Unary::Abs => lanes1!(a, dst, |x| x.abs()),
        Unary::Sqrt => lanes1!(a, dst, |x| x.sqrt()),
        Unary::Sin => lanes1!(a, dst, |x| x.sin()),
        Unary::Cos => lanes1!(a, dst, |x| x.cos()),
        other => each1(a, dst, scalar_fn(other)),
    }
}

#[inline(always)]
fn binary_lanes<V: Vector>(f: Binary, a: &[f64], b: &[f64], dst: &mut [f64]) {
    match f {
        Binary::Add => lanes2!(a, b, dst, |x, y| x + y),
        Binary::Sub => lanes2!(a, b, dst, |x, y| x - y),
        Binary::Mul => lanes2!(a, b, dst, |x, y| x * y),
        Binary::Div => lanes2!(a, b, dst, |x, y| x / y),
        Binary::Min => lanes2!(a, b, dst, |x, y| V::select(x.lt_v(y), x, y)),
        Binary::Max => lanes2!(a, b, dst, |x, y| V::select(x.gt_v(y), x, y)),
        other => each2(a, b, dst, scalar_fn2(other)),
    }
}

/// `dst[g] = f(a[g])` over G registers.
macro_rules! group1 {
    ($a:expr, $dst:expr, |$x:ident| $f:expr) => {
        for (y, &$x) in $dst.iter_mut().zip($a) {
            *y = $f;
        }
    };
}

/// `dst[g] = f(a[g], b[g])` over G registers.
macro_rules! group2 {
    ($a:expr, $b:expr, $dst:expr, |$x:ident, $y:ident| $f:expr) => {
        for ((d, &$x), &$y) in $dst.iter_mut().zip($a).zip($b) {
            *d = $f;
        }
    };
}

/// [`unary_lanes`] over G registers.
#[inline(always)]
fn unary_group<V: Vector, const G: usize>(u: Unary, a: &[V; G], dst: &mut [V; G]) {
    match u {
        Unary::Neg => group1!(a, dst, |x| x.neg()),
        Unary::Abs => group1!(a, dst, |x| x.abs()),
        Unary::Sqrt => group1!(a, dst, |x| x.sqrt()),
        Unary::Sin => group1!(a, dst, |x| x.sin()),
        Unary::Cos => group1!(a, dst, |x| x.cos()),
        other => scalar_group1(scalar_fn(other), a, dst),
    }
}

/// [`binary_lanes`] over G registers.
#[inline(always)]
fn binary_group<V: Vector, const G: usize>(f: Binary, a: &[V; G], b: &[V; G], dst: &mut [V; G]) {
    match f {
        Binary::Add => group2!(a, b, dst, |x, y| x + y),
        Binary::Sub => group2!(a, b, dst, |x, y| x - y),
        Binary::Mul => group2!(a, b, dst, |x, y| x * y),
        Binary::Div => group2!(a, b, dst, |x, y| x / y),
        Binary::Min => group2!(a, b, dst, |x, y| V::select(x.lt_v(y), x, y)),
        Binary::Max => group2!(a, b, dst, |x, y| V::select(x.gt_v(y), x, y)),
        other => scalar_group2(scalar_fn2(other), a, b, dst),
    }
}

/// A scalar function lane by lane over G registers.
#[inline(always)]
fn scalar_group1<V: Vector, const G: usize>(f: fn(f64) -> f64, a: &[V; G], dst: &mut [V; G]) {
    for (y, x) in dst.iter_mut().zip(a) {
        let mut v = x.to_array();
        for e in &mut v {
            *e = f(*e);
        }
        *y = V::from_array(v);
    }
}

/// A scalar function of two values lane by lane over G registers.
#[inline(always)]
fn scalar_group2<V: Vector, const G: usize>(
    f: fn(f64, f64) -> f64,
    a: &[V; G],
    b: &[V; G],
    dst: &mut [V; G],
) {
    for ((y, x), z) in dst.iter_mut().zip(a).zip(b) {
        let (mut v, w) = (x.to_array(), z.to_array());
        for (e, w) in v.iter_mut().zip(w) {
            *e = f(*e, w);
        }
        *y = V::from_array(v);
    }
}

/// The scalar function of a [`Unary`]; sine and cosine from [`crate::trig`].
fn scalar_fn(u: Unary) -> fn(f64) -> f64 {
    match u {
        Unary::Neg => |x| -x,
        Unary::Abs => f64::abs,
        Unary::Sqrt => f64::sqrt,
        Unary::Exp => f64::exp,
        Unary::Log => f64::ln,
        Unary::Log10 => f64::log10,
        Unary::Sin => crate::trig::sin,
        Unary::Cos => crate::trig::cos,
        Unary::Tan => f64::tan,
        Unary::Asin => f64::asin,
        Unary::Acos => f64::acos,
        Unary::Atan => f64::atan,
        Unary::Sinh => f64::sinh,
        Unary::Cosh => f64::cosh,
        Unary::Tanh => f64::tanh,
        Unary::Floor => f64::floor,
        Unary::Ceil => f64::ceil,
    }
}

fn lua_mod(a: f64, b: f64) -> f64 {
    a - (a / b).floor() * b
}

fn scalar_fn2(f: Binary) -> fn(f64, f64) -> f64 {
    match f {
        Binary::Add => |a, b| a + b,
        Binary::Sub => |a, b| a - b,
        Binary::Mul => |a, b| a * b,
        Binary::Div => |a, b| a / b,
        Binary::Pow => f64::powf,
        Binary::Mod => lua_mod,
        Binary::Min => |a, b| if a < b { a } else { b },
        Binary::Max => |a, b| if a > b { a } else { b },
        Binary::Atan2 => f64::atan2,
        Binary::Fmod => |a, b| a % b,
    }
}

fn unary_scalar(u: Unary, x: f64) -> f64 {
    scalar_fn(u)(x)
}

fn binary_scalar(f: Binary, a: f64, b: f64) -> f64 {
    scalar_fn2(f)(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pendulum_reward_cost() -> Program {
        // −(−(50 (cos θ − 1)² + θ̇²) + 4000), as the pendulum task writes it.
        use Op::*;
        Program::new(
            vec![
                Obs(0),
                Unary(super::Unary::Cos, 0),
                Const(1.0),
                Binary(super::Binary::Sub, 1, 2), // c
                Const(50.0),
                Binary(super::Binary::Mul, 4, 3),
                Binary(super::Binary::Mul, 5, 3),
                Obs(1),
                Binary(super::Binary::Mul, 7, 7),
                Binary(super::Binary::Add, 6, 8),
                Unary(super::Unary::Neg, 9),
                Const(4000.0),
                Binary(super::Binary::Add, 10, 11),
                Unary(super::Unary::Neg, 12),
            ],
            2,
            1,
        )
        .unwrap()
    }

    fn batch(n: usize, no: usize, nu: usize) -> (Vec<f64>, Vec<f64>) {
        let obs = (0..n * no)
            .map(|i| (i as f64 * 0.731).sin() * 4.0)
            .collect();
        let act = (0..n * nu)
            .map(|i| (i as f64 * 0.377).cos() * 2.0)
            .collect();
        (obs, act)
    }

    #[test]
    fn the_pendulum_program_is_its_rust_reward() {
        let p = pendulum_reward_cost();
        for (m, t) in [(1, 1), (3, 7), (16, 10), (37, 13)] {
            let n = m * t;
            let (obs, act) = batch(n, 2, 1);
            let b = CostBatch {
                obs: &obs,
                actions: &act,
                rollouts: m,
                horizon: t,
                obs_dim: 2,
                action_dim: 1,
            };
            let mut out = vec![f64::NAN; n];
            p.running(&b, &mut out).unwrap();
            for k in 0..n {
                let s = &obs[2 * k..2 * k + 2];
                let c = crate::trig::cos(s[0]) - 1.0;
                let want = -(-(50.0 * c * c + s[1] * s[1]) + 4000.0);
                assert_eq!(out[k].to_bits(), want.to_bits(), "element {k} of {m}×{t}");
                assert_eq!(
                    p.eval(s, &act[k..k + 1], k % t).unwrap().to_bits(),
                    want.to_bits()
                );
            }
        }
    }

    #[test]
    fn every_operation_in_lanes_equals_its_scalar_function() {
        // Operands that cross every branch: signs, zeros, ±∞, NaN, large
        // and tiny magnitudes, and angles beyond the trig's fast range.
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            2.0,
            3.7,
            -7.25,
            1e-300,
            1e300,
            2e5,
            -3e5,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            std::f64::consts::PI,
        ];
        let n = 203; // not a multiple of the chunk nor of four
        let obs: Vec<f64> = (0..2 * n)
            .map(|i| {
                if i % 3 == 0 {
                    special[(i / 3) % special.len()]
                } else {
                    ((i * 7919) % 1000) as f64 / 97.0 - 5.0
                }
            })
            .collect();
        let row = |k: usize| [obs[2 * k], obs[2 * k + 1]];
        for u in Unary::ALL {
            let p = Program::new(vec![Op::Obs(0), Op::Unary(u, 0)], 2, 0).unwrap();
            let mut out = vec![0.0; n];
            p.terminal(&obs, &mut out).unwrap();
            for k in 0..n {
                let want = unary_scalar(u, obs[2 * k]);
                assert_eq!(out[k].to_bits(), want.to_bits(), "{u:?}({})", obs[2 * k]);
                assert_eq!(p.eval(&row(k), &[], 0).unwrap().to_bits(), want.to_bits());
            }
        }
        for f in Binary::ALL {
            let p = Program::new(vec![Op::Obs(0), Op::Obs(1), Op::Binary(f, 0, 1)], 2, 0).unwrap();
            let mut out = vec![0.0; n];
            p.terminal(&obs, &mut out).unwrap();
            for k in 0..n {
                let (a, b) = (obs[2 * k], obs[2 * k + 1]);
                let want = binary_scalar(f, a, b);
                assert_eq!(out[k].to_bits(), want.to_bits(), "{f:?}({a}, {b})");
            }
        }
    }

    #[test]
    fn lua_semantics_of_mod_min_max_and_squares() {
        let m = |a, b| binary_scalar(Binary::Mod, a, b);
        assert_eq!(m(5.5, 2.0), 1.5);
        assert_eq!(m(-5.5, 2.0), 0.5); // the sign of the divisor, unlike fmod
        assert_eq!(binary_scalar(Binary::Fmod, -5.5, 2.0), -1.5);
        // LuaJIT's minsd/maxsd order: x < y ? x : y.
        assert!(binary_scalar(Binary::Min, 1.0, f64::NAN).is_nan());
        assert_eq!(binary_scalar(Binary::Min, f64::NAN, 1.0), 1.0);
        assert!(binary_scalar(Binary::Max, 0.0, f64::NAN).is_nan());
        assert_eq!(binary_scalar(Binary::Max, f64::NAN, 0.0), 0.0);
        assert_eq!(
            binary_scalar(Binary::Min, 0.0, -0.0).to_bits(),
            (-0.0f64).to_bits()
        );
        assert_eq!(
            binary_scalar(Binary::Max, -0.0, 0.0).to_bits(),
            0.0f64.to_bits()
        );
        assert!(m(1.0, 0.0).is_nan() && m(0.0, 0.0).is_nan());
        assert!(binary_scalar(Binary::Fmod, 1.0, 0.0).is_nan());
        assert_eq!(binary_scalar(Binary::Max, 2.0, 3.0), 3.0);
        // x ^ 2 becomes x·x and its constant is dropped.
        let p = Program::new(
            vec![Op::Obs(0), Op::Const(2.0), Op::Binary(Binary::Pow, 0, 1)],
            1,
            0,
        )
        .unwrap();
        assert_eq!(p.ops(), &[Op::Obs(0), Op::Binary(Binary::Mul, 0, 0)]);
        let x = 1.000_000_1_f64;
        assert_eq!(p.eval(&[x], &[], 0).unwrap().to_bits(), (x * x).to_bits());
    }

    #[test]
    fn the_step_index_and_actions_are_the_batchs() {
        // t · a₁ + s₁ over a batch: element k has t = k mod T.
        let p = Program::new(
            vec![
                Op::Time,
                Op::Act(1),
                Op::Binary(Binary::Mul, 0, 1),
                Op::Obs(0),
                Op::Binary(Binary::Add, 2, 3),
            ],
            1,
            2,
        )
        .unwrap();
        let (m, t) = (5, 29);
        let (obs, act) = batch(m * t, 1, 2);
        let b = CostBatch {
            obs: &obs,
            actions: &act,
            rollouts: m,
            horizon: t,
            obs_dim: 1,
            action_dim: 2,
        };
        let mut out = vec![0.0; m * t];
        p.running(&b, &mut out).unwrap();
        for k in 0..m * t {
            assert_eq!(
                out[k],
                (k % t) as f64 * act[2 * k + 1] + obs[k],
                "element {k}"
            );
        }
    }

    #[test]
    fn bad_programs_are_refused_with_the_instruction() {
        let e = Program::new(vec![], 1, 1).unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
        let e = Program::new(vec![Op::Obs(2)], 2, 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("instruction 0") && e.contains("observation entry 2 of 2"),
            "{e}"
        );
        let e = Program::new(vec![Op::Act(0)], 2, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("action entry 0 of 0"), "{e}");
        let e = Program::new(vec![Op::Obs(0), Op::Unary(Unary::Cos, 1)], 1, 0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("instruction 1") && e.contains("operand 1"),
            "{e}"
        );
        let mut long = vec![Op::Obs(0)];
        for i in 0..MAX_OPS {
            long.push(Op::Binary(Binary::Add, i, 0));
        }
        let e = Program::new(long, 1, 0).unwrap_err().to_string();
        assert!(e.contains("more than 4096"), "{e}");
        // Unused instructions are dropped, so they do not count.
        let p = Program::new(vec![Op::Obs(0), Op::Obs(1), Op::Unary(Unary::Abs, 0)], 2, 0).unwrap();
        assert_eq!(p.ops(), &[Op::Obs(0), Op::Unary(Unary::Abs, 0)]);
        // Wrong batch shapes are errors, not panics.
        let e = p
            .terminal(&[1.0, 2.0, 3.0], &mut [0.0; 2])
            .unwrap_err()
            .to_string();
        assert!(e.contains("observations of a cost program"), "{e}");
        let e = pendulum_reward_cost()
            .terminal(&[1.0, 2.0], &mut [0.0; 1])
            .unwrap_err()
            .to_string();
        assert!(e.contains("actions of a terminal cost program"), "{e}");
    }
}
