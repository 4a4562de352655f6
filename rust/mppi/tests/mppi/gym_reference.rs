//! The built-in models against Gymnasium's own implementations, on fixtures
//! written by `tests/models/gen_gym_fixtures.py`.

use hetbo_mppi::{Builtin, Model};
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    x0: Vec<f64>,
    actions: Vec<Vec<f64>>,
    states: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Fixtures {
    pendulum: Vec<Case>,
    cartpole: Vec<Case>,
    acrobot: Vec<Case>,
}

fn fixtures() -> Fixtures {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/models/gym_fixtures.json"
    );
    let text = std::fs::read_to_string(path).expect("fixture file");
    serde_json::from_str(&text).expect("fixture JSON")
}

fn check(name: &str, cases: &[Case], tol: f64) {
    let model = Builtin::from_name(name).unwrap();
    for (c, case) in cases.iter().enumerate() {
        let mut s = case.x0.clone();
        let mut next = vec![0.0; s.len()];
        for (i, (a, want)) in case.actions.iter().zip(&case.states).enumerate() {
            model.step(&s, a, &mut next);
            for (k, (&g, &w)) in next.iter().zip(want).enumerate() {
                assert!(
                    (g - w).abs() <= tol * w.abs().max(1.0),
                    "{name} case {c} step {i} entry {k}: hetbo {g}, Gymnasium {w}"
                );
            }
            // Follow Gymnasium's state so that errors do not compound.
            s.clone_from(want);
        }
    }
}

#[test]
fn pendulum_matches_gymnasium() {
    check("pendulum", &fixtures().pendulum, 1e-12);
}

#[test]
fn cartpole_matches_gymnasium() {
    check("cartpole", &fixtures().cartpole, 1e-12);
}

#[test]
fn acrobot_matches_gymnasium() {
    check("acrobot", &fixtures().acrobot, 1e-10);
}
