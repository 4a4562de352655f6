//! Rolling out a [`LaneModel`] four rollouts per instruction.
//!
//! The buffers stay row-major (rollout, step, entry), as [`crate::Dynamics`]
//! promises; inside, each group of four rollouts is held transposed, one
//! rollout per lane of a four-lane register, and stepped as one. A rollout
//! is a chain of dependent steps, so four such groups are stepped side by
//! side for the CPU to overlap their latencies (4 measured faster than 2
//! and 8 here). Rows left over (fewer than four) take the `f64` step,
//! which gives the same bits.
//!
//! [`rows_costed`] is the same loop with a running cost added up per row
//! as the states are made (paper eq. 1, Σₜ c(sₜ, aₜ, t)), so that the
//! states need not be read back to be costed: the model's task cost
//! through [`LaneModel::step_lanes_costed`], or a program evaluated on
//! eight groups (32 rollouts) at a time, each instruction once per group
//! step, its `sin`/`cos` of the model's angle taken from the step
//! ([`LaneModel::step_lanes_angle`]). Either way a model whose step and
//! cost share trigonometry computes it once.

use crate::builtin_costs as costs;
use crate::builtin_models::LaneModel;
use crate::cost::RowCost;
use crate::expr::{GroupLanes, Program};
use crate::lane::f64x4;

/// Largest state and action length of a built-in model.
const MAX_X: usize = 8;
const MAX_U: usize = 4;

/// Rolls out `out.len() / (horizon × state_dim)` rows, as
/// [`crate::Model::rollout_rows`]. Where the CPU has AVX2 (decided at run
/// time) the lanes are one AVX register each; elsewhere wide's portable
/// `f64x4`. The same bits either way.
pub(crate) fn rows<M: LaneModel>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
) {
    rows_any_lane::<M, NONE>(m, state, controls, horizon, out, &mut [], None)
}

/// [`rows`], and `sums[j]` = Σₜ c(s_jt, a_jt, t) over row j's states
/// under `cost`, added from `f64`'s empty sum in time order: the bits of
/// the cost's [`crate::Cost::running`] summed by `iter().sum()`. `sums` has
/// one entry per row. False, with nothing done, when `cost` is another
/// model's task cost or a program of other state or action lengths.
pub(crate) fn rows_costed<M: LaneModel>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
    cost: RowCost<'_>,
    sums: &mut [f64],
) -> bool {
    match cost {
        RowCost::Task(c) if c == M::TASK => {
            rows_any_lane::<M, TASK>(m, state, controls, horizon, out, sums, None);
            true
        }
        RowCost::Program(p) if p.obs_dim() == m.state_dim() && p.action_dim() == m.action_dim() => {
            rows_any_lane::<M, PROGRAM>(m, state, controls, horizon, out, sums, Some(p));
            true
        }
        _ => false,
    }
}

/// What the rollout adds up into `sums` as it goes (its `COST` parameter):
/// nothing, the model's task cost, or a program.
const NONE: u8 = 0;
const TASK: u8 = 1;
const PROGRAM: u8 = 2;

#[inline(always)]
fn rows_any_lane<M: LaneModel, const COST: u8>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
    sums: &mut [f64],
    prog: Option<&Program>,
) {
    #[cfg(target_arch = "x86_64")]
    if crate::lane::avx::available() {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { rows_avx2::<M, COST>(m, state, controls, horizon, out, sums, prog) };
    }
    rows_any::<M, COST, f64x4>(m, state, controls, horizon, out, sums, prog)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn rows_avx2<M: LaneModel, const COST: u8>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
    sums: &mut [f64],
    prog: Option<&Program>,
) {
    rows_any::<M, COST, crate::lane::Avx4>(m, state, controls, horizon, out, sums, prog)
}

#[inline(always)]
fn rows_any<M: LaneModel, const COST: u8, V: GroupLanes>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
    sums: &mut [f64],
    prog: Option<&Program>,
) {
    let (nx, nu) = (m.state_dim(), m.action_dim());
    if horizon == 0 || nx == 0 || nx > MAX_X || nu > MAX_U {
        // Not a shape the lanes hold: the generic scalar loop.
        return scalar_rows::<M, COST>(m, state, controls, horizon, out, sums, prog);
    }
    let rows = out.len() / (horizon * nx);
    let (row_o, row_u) = (horizon * nx, horizon * nu);
    let mut j = 0;
    // A program's instructions are dispatched once per group step: eight
    // groups amortise that. The smaller sizes serve the rows left over
    // (the robot's M = 50 is 32 + 16 + 2: its traced cost took 1.42× the
    // built-in one with the 18 rows four at a time, 1.25× so).
    while COST == PROGRAM && j + 32 <= rows {
        group::<M, COST, V, 8>(m, state, controls, horizon, out, sums, prog, j);
        j += 32;
    }
    while j + 16 <= rows {
        group::<M, COST, V, 4>(m, state, controls, horizon, out, sums, prog, j);
        j += 16;
    }
    if j + 8 <= rows {
        group::<M, COST, V, 2>(m, state, controls, horizon, out, sums, prog, j);
        j += 8;
    }
    if j + 4 <= rows {
        group::<M, COST, V, 1>(m, state, controls, horizon, out, sums, prog, j);
        j += 4;
    }
    if j < rows {
        scalar_rows::<M, COST>(
            m,
            state,
            &controls[j * row_u..rows * row_u],
            horizon,
            &mut out[j * row_o..rows * row_o],
            if COST != NONE {
                &mut sums[j..rows]
            } else {
                &mut []
            },
            prog,
        );
    }
}

/// Rows `j0 .. j0 + 4G`, as G groups of four lanes.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn group<M: LaneModel, const COST: u8, V: GroupLanes, const G: usize>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
    sums: &mut [f64],
    prog: Option<&Program>,
    j0: usize,
) {
    let (nx, nu) = (m.state_dim(), m.action_dim());
    let (row_o, row_u) = (horizon * nx, horizon * nu);
    let zero = V::splat(0.0);
    let mut s = [[zero; MAX_X]; G];
    for sg in s.iter_mut() {
        for (d, x) in state.iter().enumerate().take(nx) {
            sg[d] = V::splat(*x);
        }
    }
    let mut run = [V::splat(empty_sum()); G];
    let mut u = [[zero; MAX_U]; G];
    let mut next = [[zero; MAX_X]; G];
    let prog = prog.filter(|_| COST == PROGRAM);
    let mut regs = prog.map_or(Vec::new(), |p| p.group_registers::<V, G>());
    // A program costs c(s_i, a_{i-1}, i-1) of the state step i starts
    // from, so that it can take that state's sine and cosine from the step
    // (`LaneModel::ANGLE`); the last state is costed after the loop.
    let mut u_prev = [[zero; MAX_U]; G];
    let mut trig = [(zero, zero); G];
    for i in 0..horizon {
        for (g, (sg, ug)) in s.iter_mut().zip(u.iter_mut()).enumerate() {
            // One next state serves every group unless a program reads the
            // groups' start states after their steps.
            let ng = &mut next[if COST == PROGRAM { g } else { 0 }];
            let j = j0 + 4 * g;
            let cu = j * row_u + i * nu;
            for (d, ud) in ug.iter_mut().enumerate().take(nu) {
                let k = cu + d;
                *ud = V::strided(controls, k, row_u);
            }
            if COST == TASK {
                // The cost of the state this step starts from, with the
                // step from it; the start state (i = 0) is not costed.
                let c = m.step_lanes_costed(&sg[..nx], &ug[..nu], &mut ng[..nx]);
                if i > 0 {
                    run[g] = run[g] + c;
                }
            } else if COST == PROGRAM {
                trig[g] = m.step_lanes_angle(&sg[..nx], &ug[..nu], &mut ng[..nx]);
            } else {
                m.step_lanes(&sg[..nx], &ug[..nu], &mut ng[..nx]);
            }
            let co = j * row_o + i * nx;
            for (d, x) in ng.iter().enumerate().take(nx) {
                let v = x.to_array();
                let k = co + d;
                out[k] = v[0];
                out[k + row_o] = v[1];
                out[k + 2 * row_o] = v[2];
                out[k + 3 * row_o] = v[3];
            }
            if COST != PROGRAM {
                sg[..nx].copy_from_slice(&ng[..nx]);
            }
        }
        if let Some(p) = prog {
            if i > 0 {
                let angle = M::ANGLE.map(|d| (d, &trig));
                let c = V::eval_groups(p, &mut regs, &s, &u_prev, i - 1, angle);
                for (r, c) in run.iter_mut().zip(c) {
                    *r = *r + c;
                }
            }
            for (sg, ng) in s.iter_mut().zip(&next) {
                sg[..nx].copy_from_slice(&ng[..nx]);
            }
            std::mem::swap(&mut u, &mut u_prev);
        }
    }
    if COST == TASK {
        for (g, sg) in s.iter().enumerate() {
            let v = (run[g] + costs::task_lanes(M::TASK, &sg[..nx])).to_array();
            sums[j0 + 4 * g..j0 + 4 * g + 4].copy_from_slice(&v);
        }
    }
    if let Some(p) = prog {
        // The last state, whose sine and cosine no step computes.
        let c = V::eval_groups(p, &mut regs, &s, &u_prev, horizon - 1, None);
        for (g, r) in run.iter().enumerate() {
            sums[j0 + 4 * g..j0 + 4 * g + 4].copy_from_slice(&(*r + c[g]).to_array());
        }
    }
}

/// What `f64`'s `Sum` starts from (−0.0), so that a sum added up here has
/// the bits of `iter().sum()`.
#[inline(always)]
fn empty_sum() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// One `f64` step at a time, eight rows side by side.
#[inline(always)]
fn scalar_rows<M: LaneModel, const COST: u8>(
    m: &M,
    state: &[f64],
    controls: &[f64],
    horizon: usize,
    out: &mut [f64],
    sums: &mut [f64],
    prog: Option<&Program>,
) {
    const GROUP: usize = 8;
    let (nx, nu) = (m.state_dim(), m.action_dim());
    let (row_o, row_u) = (horizon * nx, horizon * nu);
    if row_o == 0 {
        return;
    }
    if COST != NONE {
        // The states are written first, then costed: this path serves a
        // few leftover rows and unusual shapes only.
        scalar_rows::<M, NONE>(m, state, controls, horizon, out, &mut [], None);
        match prog {
            Some(p) if COST == PROGRAM => {
                let rows = sums.len();
                let batch = crate::cost::CostBatch {
                    obs: out,
                    actions: controls,
                    rollouts: rows,
                    horizon,
                    obs_dim: nx,
                    action_dim: nu,
                };
                let mut c = vec![0.0; rows * horizon];
                if p.running(&batch, &mut c).is_err() {
                    // Not reached (the lengths were checked); NaN sends the
                    // caller to the cost's own path, which names the error.
                    sums.fill(f64::NAN);
                    return;
                }
                for (sum, c) in sums.iter_mut().zip(c.chunks_exact(horizon)) {
                    *sum = c.iter().sum();
                }
            }
            _ => {
                for (o, sum) in out.chunks_exact(row_o).zip(sums.iter_mut()) {
                    *sum = o
                        .chunks_exact(nx)
                        .map(|s| costs::task_lanes::<f64>(M::TASK, s))
                        .sum();
                }
            }
        }
        return;
    }
    for (o, u) in out
        .chunks_mut(GROUP * row_o)
        .zip(controls.chunks(GROUP * row_u.max(1)))
    {
        let g = o.len() / row_o;
        for j in 0..g {
            m.step_lanes::<f64>(
                state,
                &u[j * row_u..j * row_u + nu],
                &mut o[j * row_o..j * row_o + nx],
            );
        }
        for i in 1..horizon {
            for j in 0..g {
                let k = j * row_o + i * nx;
                let (done, next) = o.split_at_mut(k);
                let a = j * row_u + i * nu;
                m.step_lanes::<f64>(&done[k - nx..], &u[a..a + nu], &mut next[..nx]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin_models::{Acrobot, CartPole, Pendulum, Unicycle};
    use crate::expr::{Binary, Op, Unary};

    /// The portable lanes (`f64x4`, the path of a CPU without AVX2) give
    /// what [`rows_costed`] gives on this machine, bit for bit, for the
    /// plain rollout, the task cost and a program with the model's angle
    /// in it. On an AVX2 machine nothing else runs that path.
    fn portable_equals_dispatched<M: LaneModel>(m: &M) {
        let (nx, nu) = (m.state_dim(), m.action_dim());
        // sin(s_angle)·cos(s_0) + a_0·t: the shared trig where there is one.
        let d = M::ANGLE.unwrap_or(0);
        let ops = vec![
            Op::Obs(d),
            Op::Unary(Unary::Sin, 0),
            Op::Obs(0),
            Op::Unary(Unary::Cos, 2),
            Op::Binary(Binary::Mul, 1, 3),
            Op::Act(0),
            Op::Time,
            Op::Binary(Binary::Mul, 5, 6),
            Op::Binary(Binary::Add, 4, 7),
        ];
        let p = Program::new(ops, nx, nu).unwrap();
        // 61 = 32 + 16 + 8 + 4 + 1: every group size and a scalar row.
        let (n, t) = (61, 11);
        let x0: Vec<f64> = (0..nx).map(|k| 0.4 - 0.3 * k as f64).collect();
        let u: Vec<f64> = (0..n * t * nu)
            .map(|k| 1.5 * (k as f64 * 0.37).sin())
            .collect();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (cost, c) in [
            (NONE, None),
            (TASK, Some(RowCost::Task(M::TASK))),
            (PROGRAM, Some(RowCost::Program(&p))),
        ] {
            let mut want = (vec![0.0; n * t * nx], vec![0.0; n]);
            match c {
                Some(c) => assert!(rows_costed(m, &x0, &u, t, &mut want.0, c, &mut want.1)),
                None => rows(m, &x0, &u, t, &mut want.0),
            }
            let mut got = (vec![0.0; n * t * nx], vec![0.0; n]);
            let sums: &mut [f64] = if cost == NONE { &mut [] } else { &mut got.1 };
            match cost {
                NONE => portable::<M, NONE>(m, &x0, &u, t, &mut got.0, sums, None),
                TASK => portable::<M, TASK>(m, &x0, &u, t, &mut got.0, sums, None),
                _ => portable::<M, PROGRAM>(m, &x0, &u, t, &mut got.0, sums, Some(&p)),
            }
            assert_eq!(
                bits(&got.0),
                bits(&want.0),
                "{}: states, mode {cost}",
                m.name()
            );
            assert_eq!(
                bits(&got.1),
                bits(&want.1),
                "{}: sums, mode {cost}",
                m.name()
            );
        }
    }

    /// The portable path of one mode as a function of its own: inlined
    /// into the test above, its three modes made one function that took
    /// LLVM four minutes to optimise.
    #[inline(never)]
    fn portable<M: LaneModel, const COST: u8>(
        m: &M,
        state: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut [f64],
        sums: &mut [f64],
        prog: Option<&Program>,
    ) {
        rows_any::<M, COST, f64x4>(m, state, controls, horizon, out, sums, prog)
    }

    #[test]
    fn portable_lanes_equal_the_dispatched_ones() {
        portable_equals_dispatched(&Pendulum::default());
        portable_equals_dispatched(&CartPole::default());
        portable_equals_dispatched(&Acrobot::default());
        portable_equals_dispatched(&Unicycle::default());
    }
}
