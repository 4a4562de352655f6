//! The four-lane step and rollout of every built-in model against the
//! scalar step: equal bit for bit (the requirement is 1e-12; the equations
//! are the same operations in the same order, so they agree exactly).

use hetbo_mppi::lane::step_four_each;
use hetbo_mppi::*;
use proptest::prelude::*;

/// Steps four (state, action) pairs with each lane type and the scalar step
/// and compares.
fn check<M: LaneModel>(m: &M, states: &[Vec<f64>], actions: &[Vec<f64>]) {
    let (nx, nu) = (m.state_dim(), m.action_dim());
    let s: Vec<[f64; 4]> = (0..nx)
        .map(|d| [0, 1, 2, 3].map(|k| states[k][d]))
        .collect();
    let a: Vec<[f64; 4]> = (0..nu)
        .map(|d| [0, 1, 2, 3].map(|k| actions[k][d]))
        .collect();
    let each = step_four_each(m, &s, &a);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        assert_eq!(each.len(), 2, "the AVX lanes were not tested");
    }
    for (lane, got) in each {
        check_one(m, lane, &got, states, actions);
    }
}

fn check_one<M: LaneModel>(
    m: &M,
    lane: &str,
    got: &[[f64; 4]],
    states: &[Vec<f64>],
    actions: &[Vec<f64>],
) {
    let nx = m.state_dim();
    let cost = builtin_costs::for_model(m.name()).unwrap();
    for k in 0..4 {
        // The cost of the state the step starts from, as the task's.
        let c = cost(&states[k], &actions[k]);
        assert_eq!(
            got[nx][k].to_bits(),
            c.to_bits(),
            "{} {lane} lane {k}: costed step's cost {} against the task's {c}",
            m.name(),
            got[nx][k]
        );
        let mut want = vec![0.0; nx];
        m.step(&states[k], &actions[k], &mut want);
        for d in 0..nx {
            let g = got[d][k];
            assert!(
                g.to_bits() == want[d].to_bits() || (g - want[d]).abs() <= 1e-12,
                "{} {lane} lane {k} entry {d}: lanes {g}, scalar {}",
                m.name(),
                want[d]
            );
            assert_eq!(
                g.to_bits(),
                want[d].to_bits(),
                "{} {lane} not bit-identical",
                m.name()
            );
        }
    }
}

fn model_case<M: LaneModel + Clone + std::fmt::Debug>(
    m: M,
    scale: f64,
) -> impl Strategy<Value = (M, Vec<Vec<f64>>, Vec<Vec<f64>>)> {
    let (nx, nu) = (m.state_dim(), m.action_dim());
    // States well beyond the physical range, and actions beyond the bounds
    // (the clamp is part of the step).
    let s = prop::collection::vec(prop::collection::vec(-scale..scale, nx), 4);
    let a = prop::collection::vec(prop::collection::vec(-30.0f64..30.0, nu), 4);
    (Just(m), s, a)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]
    #[test]
    fn pendulum_lanes((m, s, a) in model_case(Pendulum::default(), 20.0)) { check(&m, &s, &a) }
    #[test]
    fn cartpole_lanes((m, s, a) in model_case(CartPole::default(), 20.0)) { check(&m, &s, &a) }
    #[test]
    fn acrobot_lanes((m, s, a) in model_case(Acrobot::default(), 40.0)) { check(&m, &s, &a) }
    #[test]
    fn unicycle_lanes((m, s, a) in model_case(Unicycle::default(), 20.0)) { check(&m, &s, &a) }
    #[test]
    fn unicycle_lanes_near_zero_yaw_rate((m, s, a) in model_case(Unicycle::default(), 3.0)
        .prop_map(|(m, s, a)| (m, s, a.into_iter().map(|v| vec![v[0], v[1] * 1e-9]).collect::<Vec<_>>()))) {
        check(&m, &s, &a)
    }
}

#[test]
fn special_values_take_the_same_path() {
    let nan = f64::NAN;
    let big = 1e6;
    for name in BUILTIN_NAMES {
        let m = Builtin::from_name(name).unwrap();
        let (nx, nu) = (m.state_dim(), m.action_dim());
        use std::f64::consts::PI;
        // Zeros, the trig's slow path, the wrap's boundaries (±π, and 1e5
        // where the fast trig range ends), actions on their bounds.
        let cases = [
            ([0.0, -0.0, big, -PI], [nan, 0.0, -0.0, 1e300]),
            ([PI, 1e5, -1e5, 3.0 * PI], [2.0, -2.0, 10.0, -10.0]),
        ];
        for (xs, us) in cases {
            let states: Vec<Vec<f64>> = xs.iter().map(|&x| vec![x; nx]).collect();
            let actions: Vec<Vec<f64>> = us.iter().map(|&u| vec![u; nu]).collect();
            match m {
                Builtin::Pendulum(p) => check(&p, &states, &actions),
                Builtin::CartPole(p) => check(&p, &states, &actions),
                Builtin::Acrobot(p) => check(&p, &states, &actions),
                Builtin::Unicycle(p) => check(&p, &states, &actions),
            }
        }
    }
}

/// The batch rollout (lanes, groups of eight and four, scalar remainder)
/// equals stepping each rollout alone, for row counts around the group sizes.
#[test]
fn rollout_rows_equal_scalar_steps() {
    for name in BUILTIN_NAMES {
        let m = Builtin::from_name(name).unwrap();
        let (nx, nu) = (m.state_dim(), m.action_dim());
        let x0: Vec<f64> = (0..nx).map(|d| 0.3 - 0.2 * d as f64).collect();
        for rows in [1, 3, 4, 5, 8, 11, 12, 13, 16, 17, 24, 28, 31, 33] {
            let t = 23;
            let u: Vec<f64> = (0..rows * t * nu)
                .map(|k| 2.5 * ((k as f64) * 0.731).sin())
                .collect();
            let mut out = vec![0.0; rows * t * nx];
            m.rollout_rows(&x0, &u, t, &mut out);
            for j in 0..rows {
                let mut s = x0.clone();
                let mut next = vec![0.0; nx];
                for i in 0..t {
                    let a = &u[(j * t + i) * nu..(j * t + i + 1) * nu];
                    m.step(&s, a, &mut next);
                    let got = &out[(j * t + i) * nx..(j * t + i + 1) * nx];
                    assert_eq!(
                        got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        next.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        "{name}: rows {rows}, rollout {j}, step {i}"
                    );
                    s.clone_from(&next);
                }
            }
        }
    }
}

/// The batched task cost (four states per AVX instruction where the CPU has
/// AVX2) equals the scalar per-state cost bit for bit, for batch sizes
/// around the lane width, observations longer than the cost reads, and
/// states that take the trig's slow path.
fn check_cost(name: &str, states: &[f64], obs_dim: usize) {
    let cost = builtin_costs::TaskCost::for_model(name).unwrap();
    let scalar = builtin_costs::for_model(name).unwrap();
    let n = states.len() / obs_dim;
    let batch = CostBatch {
        obs: states,
        actions: &[],
        rollouts: n,
        horizon: 1,
        obs_dim,
        action_dim: 0,
    };
    let mut out = vec![f64::NAN; n];
    cost.running(&batch, &mut out).unwrap();
    for (k, s) in states.chunks_exact(obs_dim).enumerate() {
        let want = scalar(s, &[]);
        assert_eq!(
            out[k].to_bits(),
            want.to_bits(),
            "{name} state {k} {s:?}: batch {}, scalar {want}",
            out[k]
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]
    #[test]
    fn task_costs_in_lanes_equal_scalar(
        n in 1usize..23,
        extra in 0usize..2,
        seed in prop::collection::vec(-30.0f64..30.0, 23 * 7),
    ) {
        for name in BUILTIN_NAMES {
            let need = builtin_costs::TaskCost::for_model(name).unwrap().obs_dim();
            let d = need + extra;
            check_cost(name, &seed[..n * d], d);
        }
    }
}

#[test]
fn task_costs_in_lanes_take_the_slow_path_alike() {
    let odd = [0.0, -0.0, 1e6, -1e300, f64::NAN, f64::INFINITY, 3.0, -7.5];
    for name in BUILTIN_NAMES {
        let d = builtin_costs::TaskCost::for_model(name).unwrap().obs_dim();
        let states: Vec<f64> = (0..9 * d)
            .map(|k| odd[(k * 5 + k / d) % odd.len()])
            .collect();
        check_cost(name, &states, d);
    }
}

/// (start-state scale, rows) of the costed-rollout tests: row counts
/// around every lane group size, and start angles on the trig's slow path.
const COSTED_CASES: &[(f64, usize)] = &[
    (1.0, 1),
    (1.0, 3),
    (1.0, 4),
    (1.0, 9),
    (1.0, 13),
    (1.0, 17),
    (1.0, 36),
    (3.0e5, 21),
];

/// `rows` rows of `t` steps from a start state scaled by `x0_scale` with
/// `cost` added up, asserting the states are the plain rollout's, bit for
/// bit: (states, controls, sums).
fn costed_rollout(
    m: &Builtin,
    x0_scale: f64,
    rows: usize,
    t: usize,
    cost: RowCost<'_>,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (nx, nu) = (m.state_dim(), m.action_dim());
    let x0: Vec<f64> = (0..nx).map(|d| (0.3 - 0.2 * d as f64) * x0_scale).collect();
    let u: Vec<f64> = (0..rows * t * nu)
        .map(|k| 2.5 * ((k as f64) * 0.731).sin())
        .collect();
    let mut plain = vec![0.0; rows * t * nx];
    m.rollout_rows(&x0, &u, t, &mut plain);
    let mut out = vec![f64::NAN; rows * t * nx];
    let mut sums = vec![f64::NAN; rows];
    assert!(m.rollout_rows_costed(&x0, &u, t, &mut out, cost, &mut sums));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&out),
        bits(&plain),
        "{}: rows {rows}, x0 {x0:?}",
        m.name()
    );
    (plain, u, sums)
}

/// A built-in model's rollout with its task cost added up in the same pass
/// gives the states of the plain rollout and, per row, the scalar cost of
/// each state summed in time order, bit for bit: for row counts around the
/// lane groups and start states whose angles take the trig's slow path.
/// Another task's cost is refused, with nothing written.
#[test]
fn rollout_with_its_task_cost_equals_rollout_then_cost() {
    for name in BUILTIN_NAMES {
        let m = Builtin::from_name(name).unwrap();
        let (nx, nu) = (m.state_dim(), m.action_dim());
        let task = builtin_costs::TaskCost::for_model(name).unwrap();
        let scalar = builtin_costs::for_model(name).unwrap();
        for &(x0_scale, rows) in COSTED_CASES {
            let t = 19;
            let (plain, _u, sums) = costed_rollout(&m, x0_scale, rows, t, RowCost::Task(task));
            for j in 0..rows {
                let want: f64 = plain[j * t * nx..(j + 1) * t * nx]
                    .chunks_exact(nx)
                    .map(|s| scalar(s, &[]))
                    .sum();
                assert_eq!(
                    sums[j].to_bits(),
                    want.to_bits(),
                    "{name}: rows {rows}, x0 scale {x0_scale}, row {j}: {} against {want}",
                    sums[j]
                );
            }
        }
        // Another model's task cost: refused, nothing written.
        let other = BUILTIN_NAMES.iter().find(|n| **n != name).unwrap();
        let other = builtin_costs::TaskCost::for_model(other).unwrap();
        let (mut out, mut sums) = (vec![7.0; 4 * nx], vec![7.0; 1]);
        let x0 = vec![0.1; nx];
        assert!(!m.rollout_rows_costed(
            &x0,
            &vec![0.0; 4 * nu],
            4,
            &mut out,
            RowCost::Task(other),
            &mut sums
        ));
        assert!(out.iter().chain(&sums).all(|&x| x == 7.0));
    }
}

/// A program over every entry of the state and action, the step index,
/// and every function the programs have: each function's argument kept in
/// its domain so that no value is NaN (whose bits the comparison could not
/// rely on).
fn every_op_program(nx: usize, nu: usize) -> expr::Program {
    use expr::{Binary, Op, Unary};
    let mut ops = Vec::new();
    let push = |ops: &mut Vec<Op>, op: Op| {
        ops.push(op);
        ops.len() - 1
    };
    // y_d = 0.1 + 0.5 |sin(s_d)|, in [0.1, 0.6]: every function's domain.
    let c01 = push(&mut ops, Op::Const(0.1));
    let c05 = push(&mut ops, Op::Const(0.5));
    let mut ys = Vec::new();
    for d in 0..nx {
        let s = push(&mut ops, Op::Obs(d));
        let sin = push(&mut ops, Op::Unary(Unary::Sin, s));
        let abs = push(&mut ops, Op::Unary(Unary::Abs, sin));
        let half = push(&mut ops, Op::Binary(Binary::Mul, c05, abs));
        ys.push(push(&mut ops, Op::Binary(Binary::Add, c01, half)));
    }
    let time = push(&mut ops, Op::Time);
    let mut acc = push(&mut ops, Op::Binary(Binary::Mul, time, c01));
    for d in 0..nu {
        let a = push(&mut ops, Op::Act(d));
        let a2 = push(&mut ops, Op::Binary(Binary::Mul, a, a));
        acc = push(&mut ops, Op::Binary(Binary::Add, acc, a2));
    }
    for d in 0..nx {
        // The raw state too, unbounded as it is.
        let s = push(&mut ops, Op::Obs(d));
        let c = push(&mut ops, Op::Unary(Unary::Cos, s));
        acc = push(&mut ops, Op::Binary(Binary::Add, acc, c));
    }
    for (k, u) in Unary::ALL.into_iter().enumerate() {
        let v = push(&mut ops, Op::Unary(u, ys[k % nx]));
        acc = push(&mut ops, Op::Binary(Binary::Sub, acc, v));
    }
    for (k, f) in Binary::ALL.into_iter().enumerate() {
        let v = push(&mut ops, Op::Binary(f, ys[k % nx], ys[(k + 1) % nx]));
        acc = push(&mut ops, Op::Binary(Binary::Add, acc, v));
    }
    let _ = acc;
    expr::Program::new(ops, nx, nu).unwrap()
}

/// A program cost added up inside a built-in model's rollout gives the
/// states of the plain rollout and, per row, the program's batch values
/// ([`expr::Program::running`]) summed in time order, bit for bit: every
/// model, every function, row counts around the lane groups, start angles
/// on the trig's slow path. A program of other lengths is refused, with
/// nothing written.
#[test]
fn rollout_with_a_program_cost_equals_rollout_then_program() {
    for name in BUILTIN_NAMES {
        let m = Builtin::from_name(name).unwrap();
        let (nx, nu) = (m.state_dim(), m.action_dim());
        let p = every_op_program(nx, nu);
        for &(x0_scale, rows) in COSTED_CASES {
            let t = 19;
            let (plain, u, sums) = costed_rollout(&m, x0_scale, rows, t, RowCost::Program(&p));
            let batch = CostBatch {
                obs: &plain,
                actions: &u,
                rollouts: rows,
                horizon: t,
                obs_dim: nx,
                action_dim: nu,
            };
            let mut c = vec![0.0; rows * t];
            p.running(&batch, &mut c).unwrap();
            for j in 0..rows {
                let want: f64 = c[j * t..(j + 1) * t].iter().sum();
                if want.is_nan() && x0_scale > 1.0 {
                    // A state that overflowed (the cart-pole's at 10⁵ rad/s):
                    // NaN in both, its bits not compared.
                    assert!(
                        sums[j].is_nan(),
                        "{name}: rows {rows}, row {j}: {}",
                        sums[j]
                    );
                    continue;
                }
                assert!(
                    want.is_finite(),
                    "{name}: rows {rows}, x0 scale {x0_scale}, row {j}: {want}"
                );
                assert_eq!(
                    sums[j].to_bits(),
                    want.to_bits(),
                    "{name}: rows {rows}, x0 scale {x0_scale}, row {j}: {} against {want}",
                    sums[j]
                );
            }
        }
        // A program of another state length: refused, nothing written.
        let other = every_op_program(nx + 1, nu);
        let (mut out, mut sums) = (vec![7.0; 4 * nx], vec![7.0; 1]);
        let x0 = vec![0.1; nx];
        let u = vec![0.0; 4 * nu];
        assert!(!m.rollout_rows_costed(&x0, &u, 4, &mut out, RowCost::Program(&other), &mut sums));
        assert!(out.iter().chain(&sums).all(|&x| x == 7.0));
    }
}
