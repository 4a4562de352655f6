//! The Table I tasks: values at given states against hand-computed numbers,
//! the goal having the highest reward, and the batched cost agreeing with
//! single calls and with the same cost written in Rust.
use hetbo_mppi::{Cost, CostBatch, FnCost};
use std::f64::consts::PI;

fn task(name: &str) -> hetbo_script::Task {
    crate::common::host()
        .load_task(&crate::common::scripts().join(format!("tasks/{name}.lua")))
        .unwrap()
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} != {b}");
}

#[test]
fn pendulum_values() {
    let t = task("pendulum");
    // θ = π/3: cos θ − 1 = −0.5 → 50·0.25 = 12.5; θ̇² = 0.25; r = 4000 − 12.75.
    close(t.reward(&[PI / 3.0, 0.5], &[0.0], 0).unwrap(), 3987.25);
    close(t.cost(&[PI / 3.0, 0.5], &[1.0], 0).unwrap(), -3987.25);
    close(t.reward(&[0.0, 0.0], &[0.0], 0).unwrap(), 4000.0);
    close(t.reward(&[PI, 0.0], &[0.0], 0).unwrap(), 3800.0);
}

#[test]
fn cartpole_values() {
    let t = task("cartpole");
    // −(0.1² + 500 sin²0.3 + 0.2² + 0.4²), sin 0.3 = 0.29552020666134
    close(
        t.reward(&[0.1, 0.2, 0.3, 0.4], &[0.0], 0).unwrap(),
        -43.87609627258041,
    );
    close(t.reward(&[0.0; 4], &[3.0], 0).unwrap(), 0.0);
}

#[test]
fn acrobot_values_and_goal() {
    let t = task("acrobot");
    close(t.reward(&[0.0, 0.0, 0.0, 0.0], &[0.0], 0).unwrap(), -2.0); // hanging down
    close(t.reward(&[PI, 0.0, 0.0, 0.0], &[0.0], 0).unwrap(), 2.0); // upright
    close(
        t.reward(&[PI / 2.0, PI / 2.0, 0.0, 0.0], &[0.0], 0)
            .unwrap(),
        1.0,
    ); // link 1 level, link 2 up
       // The upright arm beats every other configuration on a grid.
    let best = t.reward(&[PI, 0.0, 0.0, 0.0], &[0.0], 0).unwrap();
    for i in 0..36 {
        for j in 0..36 {
            let (a, b) = (-PI + i as f64 * PI / 18.0, -PI + j as f64 * PI / 18.0);
            if (a.abs() - PI).abs() < 1e-9 && b.abs() < 1e-9 {
                continue;
            }
            assert!(
                t.reward(&[a, b, 0.0, 0.0], &[0.0], 0).unwrap() < best,
                "θ = ({a}, {b})"
            );
        }
    }
}

#[test]
fn pendulum_goal_is_best() {
    let t = task("pendulum");
    let best = t.reward(&[0.0, 0.0], &[0.0], 0).unwrap();
    for i in 1..72 {
        let th = -PI + i as f64 * PI / 36.0;
        if th.abs() < 1e-9 {
            continue;
        }
        assert!(t.reward(&[th, 0.0], &[0.0], 0).unwrap() < best);
    }
}

#[test]
fn half_cheetah_values_and_done() {
    let t = task("half_cheetah");
    let mut s = [0.0; 17];
    s[1] = 0.3; // rooty (inclination)
    s[8] = 1.5; // forward speed
                // 1.5 − 0.01·(6·0.25) − 0.3
    close(t.reward(&s, &[0.5; 6], 0).unwrap(), 1.185);
    s[1] = -0.3;
    close(t.reward(&s, &[0.5; 6], 0).unwrap(), 1.185);
    assert!(!t.done(&s).unwrap());
    s[1] = 1.6;
    assert!(t.done(&s).unwrap());
    s[1] = -1.6;
    assert!(t.done(&s).unwrap());
    s[1] = 1.5;
    assert!(!t.done(&s).unwrap());
}

#[test]
fn reacher_values() {
    let t = task("reacher");
    let mut s = [0.0; 10];
    s[8] = 0.3;
    s[9] = 0.4;
    // −0.5 − 0.01·(1 + 1)
    close(t.reward(&s, &[1.0, -1.0], 0).unwrap(), -0.52);
}

#[test]
fn robot_circle_values() {
    let t = task("robot_circle");
    // 1 m outside the unit circle, 0.5 m/s: √(1² + 0.3²)
    close(
        t.cost(&[2.0, 0.0, 0.0, 0.5, 0.0], &[0.0, 0.0], 0).unwrap(),
        1.044030650891055,
    );
    // On the circle at the reference speed.
    close(
        t.cost(&[0.0, -1.0, 0.0, 0.2, 0.3], &[0.0, 0.0], 0).unwrap(),
        0.0,
    );
}

#[test]
fn batch_matches_single_calls_for_every_task() {
    for name in [
        "pendulum",
        "cartpole",
        "acrobot",
        "half_cheetah",
        "reacher",
        "robot_circle",
    ] {
        let t = task(name);
        let (no, nu) = (t.spec().obs_dim, t.spec().action_dim);
        let (m, h) = (7, 5);
        let obs = crate::common::pseudo(m * h * no, 1);
        let act = crate::common::pseudo(m * h * nu, 2);
        let mut out = vec![0.0; m * h];
        let b = CostBatch {
            obs: &obs,
            actions: &act,
            rollouts: m,
            horizon: h,
            obs_dim: no,
            action_dim: nu,
        };
        t.running(&b, &mut out).unwrap();
        for k in 0..m * h {
            let c = t
                .cost(
                    &obs[k * no..(k + 1) * no],
                    &act[k * nu..(k + 1) * nu],
                    k % h,
                )
                .unwrap();
            close(out[k], c);
        }
    }
}

#[test]
fn lua_pendulum_cost_equals_rust_cost() {
    let t = task("pendulum");
    let rust = FnCost(|s: &[f64], _a: &[f64], _t: usize| {
        let c = s[0].cos() - 1.0;
        50.0 * c * c + s[1] * s[1] - 4000.0
    });
    // 10 240 states: large enough for the parallel path (per-thread replicas).
    let (m, h) = (1024, 10);
    let obs = crate::common::pseudo(m * h * 2, 3);
    let act = crate::common::pseudo(m * h, 4);
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let (mut a, mut r) = (vec![0.0; m * h], vec![0.0; m * h]);
    t.running(&b, &mut a).unwrap();
    rust.running(&b, &mut r).unwrap();
    for (x, y) in a.iter().zip(&r) {
        close(*x, *y);
    }
}

#[test]
fn mppi_step_runs_with_a_lua_cost() {
    use hetbo_mppi::{Builtin, ModelDynamics, Mppi, MppiParams};
    let exp =
        hetbo_script::load_experiment(&crate::common::scripts().join("experiments/pendulum.lua"))
            .unwrap();
    let sp = &exp.spec;
    let x = [0.7, 1.5];
    let p: MppiParams = sp.mppi.params_at(&sp.search_space, &x, &sp.task);
    assert_eq!(
        (p.lambda, p.sigma.clone(), p.horizon, p.rollouts),
        (0.7, vec![1.5], 10, 10)
    );
    let mut c = Mppi::new(p.validate(1).unwrap(), 1);
    let dynamics = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let a = c.step(&[PI, 0.0], &dynamics, exp.task()).unwrap();
    assert!(a[0].abs() <= 2.0);
}

#[test]
fn parallel_batch_reports_errors_with_location() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("tasks")).unwrap();
    let path = dir.path().join("tasks/picky.lua");
    std::fs::write(
        &path,
        "return task{ name = \"picky\", obs_dim = 2, action_dim = 1, action_bounds = {-1, 1},\n  cost = function(s, a, t)\n    if s[1] > 2.999 then return nil end\n    return s[1]\n  end }\n",
    )
    .unwrap();
    let t = hetbo_script::Host::new(dir.path())
        .unwrap()
        .load_task(&path)
        .unwrap();
    let (m, h) = (1024, 10);
    let mut obs = vec![0.5; m * h * 2];
    let act = vec![0.0; m * h];
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; m * h];
    t.running(&b, &mut out).unwrap();
    assert!(out.iter().all(|&c| c == 0.5));
    let k = 900 * h + 3; // rollout 900, step 3: in the second half of the batch
    obs[2 * k] = 3.0;
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let e = t.running(&b, &mut out).unwrap_err().to_string();
    assert!(
        e.contains("picky.lua:2: in function `cost`: returned nil"),
        "{e}"
    );
    assert!(e.contains("at s = {3, 0.5}, a = {0}, t = 3"), "{e}");
}
