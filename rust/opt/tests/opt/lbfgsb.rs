//! The bounded L-BFGS that maximises acquisitions (hetbo-gp's projected
//! L-BFGS-B) on standard test problems with known minima.

#![allow(clippy::needless_range_loop)]

use hetbo_gp::lbfgs::{minimize, LbfgsOptions as LbfgsbOptions, Stop};

fn rosenbrock(x: &[f64], g: &mut [f64]) -> f64 {
    let n = x.len();
    let mut f = 0.0;
    g.iter_mut().for_each(|v| *v = 0.0);
    for i in 0..n - 1 {
        let a = x[i + 1] - x[i] * x[i];
        let b = 1.0 - x[i];
        f += 100.0 * a * a + b * b;
        g[i] += -400.0 * x[i] * a - 2.0 * b;
        g[i + 1] += 200.0 * a;
    }
    f
}

#[test]
fn rosenbrock_2d_and_5d() {
    let opts = LbfgsbOptions {
        max_iters: 2000,
        max_evals: 10000,
        ..Default::default()
    };
    let r = minimize(rosenbrock, &[-1.2, 1.0], &[-5.0; 2], &[5.0; 2], &opts);
    assert!(r.f < 1e-10, "{r:?}");
    assert!(
        (r.x[0] - 1.0).abs() < 1e-5 && (r.x[1] - 1.0).abs() < 1e-5,
        "{r:?}"
    );
    let r = minimize(rosenbrock, &[0.0; 5], &[-5.0; 5], &[5.0; 5], &opts);
    assert!(r.f < 1e-10, "{r:?}");
    for v in &r.x {
        assert!((v - 1.0).abs() < 1e-4, "{r:?}");
    }
    // unbounded works too
    let inf = f64::INFINITY;
    let r = minimize(rosenbrock, &[-1.2, 1.0], &[-inf; 2], &[inf; 2], &opts);
    assert!(r.f < 1e-10, "{r:?}");
}

#[test]
fn rosenbrock_with_active_bound() {
    // With x0 <= 0.5 the constrained minimum is on the bound x0 = 0.5, x1 = 0.25.
    let opts = LbfgsbOptions {
        max_iters: 2000,
        max_evals: 10000,
        ..Default::default()
    };
    let r = minimize(rosenbrock, &[-1.2, 1.0], &[-2.0, -2.0], &[0.5, 2.0], &opts);
    assert!((r.x[0] - 0.5).abs() < 1e-9, "{r:?}");
    assert!((r.x[1] - 0.25).abs() < 1e-6, "{r:?}");
    assert!((r.f - 0.25).abs() < 1e-9, "{r:?}");
}

fn branin(x: &[f64], g: &mut [f64]) -> f64 {
    use std::f64::consts::PI;
    let (a, b, c, r, s, t) = (
        1.0,
        5.1 / (4.0 * PI * PI),
        5.0 / PI,
        6.0,
        10.0,
        1.0 / (8.0 * PI),
    );
    let q = x[1] - b * x[0] * x[0] + c * x[0] - r;
    g[0] = 2.0 * a * q * (-2.0 * b * x[0] + c) - s * (1.0 - t) * x[0].sin();
    g[1] = 2.0 * a * q;
    a * q * q + s * (1.0 - t) * x[0].cos() + s
}

#[test]
fn branin_reaches_a_global_minimum_from_a_grid_of_starts() {
    let minima = [
        (-std::f64::consts::PI, 12.275),
        (std::f64::consts::PI, 2.275),
        (9.42478, 2.475),
    ];
    let opts = LbfgsbOptions::default();
    let mut hits = 0;
    for i in 0..5 {
        for j in 0..5 {
            let x0 = [-5.0 + 15.0 * i as f64 / 4.0, 15.0 * j as f64 / 4.0];
            let r = minimize(branin, &x0, &[-5.0, 0.0], &[10.0, 15.0], &opts);
            assert!(r.x[0] >= -5.0 && r.x[0] <= 10.0 && r.x[1] >= 0.0 && r.x[1] <= 15.0);
            if (r.f - 0.397887).abs() < 1e-5 {
                hits += 1;
                assert!(
                    minima
                        .iter()
                        .any(|m| (r.x[0] - m.0).abs() < 1e-3 && (r.x[1] - m.1).abs() < 1e-3),
                    "{r:?}"
                );
            } else {
                // every local result is a stationary point with f above the optimum
                assert!(r.f > 0.397887, "{r:?}");
            }
        }
    }
    assert!(
        hits >= 20,
        "only {hits} of 25 starts reached a global minimum"
    );
}

#[test]
fn quadratic_with_bounds_active_lands_on_the_projection() {
    // f = Σ w_i (x_i − c_i)², minimum over the box is clamp(c).
    let c = [2.0, -3.0, 0.3, 0.9, -0.2, 5.0];
    let w = [1.0, 10.0, 0.5, 100.0, 3.0, 0.01];
    let lo = [0.0; 6];
    let hi = [1.0; 6];
    let f = |x: &[f64], g: &mut [f64]| {
        let mut v = 0.0;
        for i in 0..6 {
            v += w[i] * (x[i] - c[i]).powi(2);
            g[i] = 2.0 * w[i] * (x[i] - c[i]);
        }
        v
    };
    let r = minimize(f, &[0.5; 6], &lo, &hi, &LbfgsbOptions::default());
    for i in 0..6 {
        assert!((r.x[i] - c[i].clamp(0.0, 1.0)).abs() < 1e-8, "{i}: {r:?}");
    }
    assert!(matches!(r.stop, Stop::Gradient | Stop::Decrease), "{r:?}");
}

#[test]
fn bad_input_is_reported_not_a_panic() {
    let f = |_: &[f64], g: &mut [f64]| {
        g[0] = 0.0;
        f64::NAN
    };
    assert_eq!(
        minimize(f, &[0.0], &[0.0], &[1.0], &LbfgsbOptions::default()).stop,
        Stop::BadStart
    );
    // a region where f is infinite is treated as out of reach
    let wall = |x: &[f64], g: &mut [f64]| {
        g[0] = -1.0;
        if x[0] > 0.7 {
            f64::INFINITY
        } else {
            -x[0]
        }
    };
    let r = minimize(wall, &[0.0], &[0.0], &[1.0], &LbfgsbOptions::default());
    assert!(r.x[0] <= 0.7 && r.x[0] > 0.69, "{r:?}");
}
