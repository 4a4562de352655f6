//! Search-space validation and unit-cube mapping.

use hetbo_opt::{DimSpec, OptError, Scale, Space};

#[test]
fn invalid_dimensions_name_the_dimension() {
    let cases = vec![
        (DimSpec::linear("lambda", 1.0, 1.0), "lambda"),
        (DimSpec::linear("lambda", 2.0, 1.0), "lambda"),
        (DimSpec::linear("sigma", f64::NAN, 1.0), "sigma"),
        (DimSpec::linear("sigma", 0.0, f64::INFINITY), "sigma"),
        (DimSpec::log("temp", 0.0, 1.0), "temp"),
        (DimSpec::log("temp", -1.0, 1.0), "temp"),
        (DimSpec::linear("horizon", 1.5, 10.0).integer(), "horizon"),
    ];
    for (d, name) in cases {
        let err = Space::new(vec![d.clone()]).unwrap_err();
        assert!(matches!(err, OptError::InvalidDim { .. }), "{d:?}: {err}");
        assert!(err.to_string().contains(name), "{err}");
    }
    assert!(matches!(Space::new(vec![]), Err(OptError::InvalidSpace(_))));
    let dup = Space::new(vec![
        DimSpec::linear("a", 0.0, 1.0),
        DimSpec::linear("a", 0.0, 2.0),
    ]);
    assert!(dup.unwrap_err().to_string().contains("`a`"));
}

#[test]
fn linear_and_log_mappings_round_trip() {
    let s = Space::new(vec![
        DimSpec::linear("lambda", 1e-10, 1.2),
        DimSpec::log("sigma", 0.01, 100.0),
    ])
    .unwrap();
    let u = s.to_unit(&[0.6, 1.0]).unwrap();
    assert!((u[0] - (0.6 - 1e-10) / (1.2 - 1e-10)).abs() < 1e-15);
    // log: 1.0 is the geometric midpoint of [0.01, 100]
    assert!((u[1] - 0.5).abs() < 1e-15);
    let x = s.from_unit(&[0.25, 0.75]);
    assert!((x[0] - (1e-10 + 0.25 * (1.2 - 1e-10))).abs() < 1e-15);
    assert!((x[1] - 10.0).abs() < 1e-12);
    // bounds map exactly
    assert_eq!(s.from_unit(&[0.0, 0.0]), vec![1e-10, 0.01]);
    assert_eq!(s.from_unit(&[1.0, 1.0]), vec![1.2, 100.0]);
    // out of the cube is clamped, NaN goes to the centre
    let x = s.from_unit(&[-3.0, f64::NAN]);
    assert_eq!(x[0], 1e-10);
    assert!((x[1] - 1.0).abs() < 1e-12);
    assert_eq!(s.dims()[1].scale, Scale::Log);
}

#[test]
fn integer_dims_produce_integers() {
    let s = Space::new(vec![
        DimSpec::linear("horizon", 5.0, 30.0).integer(),
        DimSpec::log("rollouts", 10.0, 1000.0).integer(),
    ])
    .unwrap();
    for k in 0..=200 {
        let u = k as f64 / 200.0;
        let x = s.from_unit(&[u, 1.0 - u]);
        assert_eq!(x[0].fract(), 0.0);
        assert_eq!(x[1].fract(), 0.0);
        s.check(&x).unwrap();
        // snapping is idempotent and lands on the evaluated point
        let su = s.snap_unit(&[u, 1.0 - u]);
        assert_eq!(s.from_unit(&su), x);
    }
    assert!(matches!(
        s.check(&[7.5, 10.0]),
        Err(OptError::NotInteger { .. })
    ));
}

#[test]
fn check_rejects_bad_points() {
    let s = Space::new(vec![
        DimSpec::linear("a", 0.0, 1.0),
        DimSpec::linear("b", -1.0, 1.0),
    ])
    .unwrap();
    assert!(matches!(
        s.check(&[0.5]),
        Err(OptError::DimMismatch {
            expected: 2,
            got: 1
        })
    ));
    let e = s.check(&[0.5, 1.5]).unwrap_err();
    assert!(e.to_string().contains("`b`"), "{e}");
    assert!(s.check(&[f64::NAN, 0.0]).is_err());
    assert!(s.to_unit(&[1.0 + 1e-12, 0.0]).is_ok());
}

proptest::proptest! {
    #[test]
    fn unit_round_trip_and_bounds(lo in -1e3f64..1e3, w in 1e-6f64..1e4, llo in 1e-8f64..10.0, lw in 1.01f64..1e6, u0 in -0.5f64..1.5, u1 in -0.5f64..1.5) {
        let s = Space::new(vec![DimSpec::linear("a", lo, lo + w), DimSpec::log("b", llo, llo * lw)]).unwrap();
        let x = s.from_unit(&[u0, u1]);
        s.check(&x).unwrap();
        let back = s.to_unit(&x).unwrap();
        proptest::prop_assert!((back[0] - u0.clamp(0.0, 1.0)).abs() < 1e-9);
        proptest::prop_assert!((back[1] - u1.clamp(0.0, 1.0)).abs() < 1e-9);
    }
}
