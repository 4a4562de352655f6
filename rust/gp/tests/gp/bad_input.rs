//! Bad input gives a clear error or a bounded, reported jitter — never a panic.

use hetbo_gp::{
    BoxError, Data, Error, FeatureMap, Features, FitMethod, Gp, GpConfig, Hyper, InputBox, Kernel,
    KernelKind, NoiseModel, NoiseSpec, PolyFeatures,
};

fn line(n: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let x: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64 / n as f64]).collect();
    let y = x.iter().map(|p| (5.0 * p[0]).sin()).collect();
    (x, y)
}

#[test]
fn non_finite_y_and_x_are_named() {
    let (x, mut y) = line(10);
    y[3] = f64::NAN;
    let e = Data::new(x.clone(), y.clone()).unwrap_err();
    assert!(
        matches!(e, Error::InvalidData(_)) && e.to_string().contains("y[3]"),
        "{e}"
    );
    y[3] = f64::INFINITY;
    assert!(Data::new(x.clone(), y)
        .unwrap_err()
        .to_string()
        .contains("y[3]"));
    let (mut x2, y2) = line(10);
    x2[7][0] = f64::NEG_INFINITY;
    assert!(Data::new(x2, y2)
        .unwrap_err()
        .to_string()
        .contains("x[7][0]"));
}

#[test]
fn ragged_and_empty_data() {
    let (mut x, y) = line(5);
    x[2].push(1.0);
    assert!(matches!(
        Data::new(x, y).unwrap_err(),
        Error::Dimension { .. }
    ));
    assert!(Data::new(vec![], vec![]).is_err());
    let (x, _) = line(5);
    assert!(matches!(
        Data::new(x, vec![1.0; 4]).unwrap_err(),
        Error::Dimension { .. }
    ));
    let (x, y) = line(5);
    assert!(Data::new(x, y)
        .unwrap()
        .with_counts(vec![1, 1, 0, 1, 1])
        .is_err());
}

#[test]
fn too_few_points_for_the_parameters() {
    let (x, y) = line(3);
    let data = Data::new(x, y).unwrap();
    let f = Features::Polynomial(
        PolyFeatures::new(3, InputBox::new(vec![0.0], vec![1.0]).unwrap()).unwrap(),
    );
    let cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Parametric(f));
    let e = Gp::fit(&data, &cfg).unwrap_err();
    assert!(matches!(e, Error::TooFewPoints { n: 3, .. }), "{e}");
    let mut ts = cfg.clone();
    ts.method = FitMethod::TwoStage { mean_degree: 2 };
    assert!(matches!(
        Gp::fit(&data, &ts).unwrap_err(),
        Error::TooFewPoints { .. }
    ));
}

#[test]
fn duplicate_x_with_tiny_noise_gets_bounded_jitter() {
    let x = vec![vec![0.5]; 6]
        .into_iter()
        .chain((0..6).map(|i| vec![i as f64 / 6.0]))
        .collect::<Vec<_>>();
    let y: Vec<f64> = (0..12).map(|i| i as f64 * 0.01).collect();
    let data = Data::new(x, y).unwrap();
    let h = Hyper {
        input_warp: None,
        kernel: Kernel::SeIso {
            variance: 1.0,
            lengthscale: 0.3,
        },
        noise: NoiseModel::Homoscedastic { sigma: 1e-9 },
    };
    let gp = Gp::fit(&data, &GpConfig::fixed(h)).unwrap();
    assert!(
        gp.jitter() > 0.0 && gp.jitter() <= 1e-4,
        "jitter {}",
        gp.jitter()
    );
    let p = gp.predict(&[0.4]).unwrap();
    assert!(p.mean.is_finite() && p.latent_var.is_finite());
}

#[test]
fn ill_conditioned_kernel_is_jittered_or_rejected() {
    let (x, y) = line(60);
    let data = Data::new(x, y).unwrap();
    let h = Hyper {
        input_warp: None,
        kernel: Kernel::SeIso {
            variance: 1.0,
            lengthscale: 1e4,
        },
        noise: NoiseModel::Homoscedastic { sigma: 1e-12 },
    };
    match Gp::fit(&data, &GpConfig::fixed(h)) {
        Ok(gp) => assert!(gp.jitter() > 0.0 && gp.jitter() <= 1e-4 && gp.lml().is_finite()),
        Err(e) => assert!(matches!(e, Error::NotPositiveDefinite { .. }), "{e}"),
    }
}

#[test]
fn replicates_and_constant_y_fit() {
    // Five replicates at each of four points; a constant response.
    let x: Vec<Vec<f64>> = (0..20).map(|i| vec![(i / 5) as f64 / 3.0]).collect();
    let data = Data::new(x.clone(), vec![2.5; 20]).unwrap();
    let gp = Gp::fit(
        &data,
        &GpConfig::new(KernelKind::SeIso, NoiseSpec::Homoscedastic),
    )
    .unwrap();
    assert!((gp.predict(&[0.5]).unwrap().mean - 2.5).abs() < 1e-6);
    let y: Vec<f64> = (0..20).map(|i| (i % 5) as f64 + (i / 5) as f64).collect();
    let gp = Gp::fit(
        &Data::new(x, y).unwrap(),
        &GpConfig::new(KernelKind::SeArd, NoiseSpec::Homoscedastic),
    )
    .unwrap();
    assert!(gp.lml().is_finite());
}

struct Broken;
impl FeatureMap for Broken {
    fn dim(&self) -> usize {
        1
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<(), BoxError> {
        if x[0] > 0.5 {
            return Err("lua: attempt to index a nil value".into());
        }
        out[0] = if x[0] > 0.3 { f64::NAN } else { x[0] };
        Ok(())
    }
}

#[test]
fn custom_feature_map_errors() {
    let (x, y) = line(10);
    let data = Data::new(x, y).unwrap();
    let cfg = GpConfig::new(
        KernelKind::SeIso,
        NoiseSpec::Parametric(Features::Custom { dim: 1 }),
    );
    assert!(matches!(
        Gp::fit(&data, &cfg).unwrap_err(),
        Error::FeatureMapRequired(_)
    ));
    let e = data.clone().with_features(&Broken).unwrap_err();
    assert!(
        matches!(e, Error::FeatureMap { index: 4, .. }) && e.to_string().contains("not finite"),
        "{e}"
    );
    let e = Data::new(vec![vec![0.0], vec![0.6]], vec![1.0, 2.0])
        .unwrap()
        .with_features(&Broken)
        .unwrap_err();
    assert!(
        matches!(e, Error::FeatureMap { index: 1, .. }) && e.to_string().contains("nil value"),
        "{e}"
    );
}

#[test]
fn bad_parameters_and_prediction_points() {
    let (x, y) = line(10);
    let data = Data::new(x, y).unwrap();
    let mut cfg = GpConfig::new(KernelKind::SeIso, NoiseSpec::Homoscedastic);
    cfg.method = FitMethod::Fixed;
    assert!(matches!(
        Gp::fit(&data, &cfg).unwrap_err(),
        Error::InvalidParameter { .. }
    ));
    let h = Hyper {
        input_warp: None,
        kernel: Kernel::SeIso {
            variance: -1.0,
            lengthscale: 0.3,
        },
        noise: NoiseModel::Homoscedastic { sigma: 0.1 },
    };
    assert!(matches!(
        Gp::fit(&data, &GpConfig::fixed(h)).unwrap_err(),
        Error::InvalidParameter { .. }
    ));
    let gp = Gp::fit(
        &data,
        &GpConfig::new(KernelKind::SeIso, NoiseSpec::Homoscedastic),
    )
    .unwrap();
    assert!(matches!(
        gp.predict(&[0.1, 0.2]).unwrap_err(),
        Error::Dimension { .. }
    ));
    assert!(gp.predict(&[f64::NAN]).is_err());
    assert!(gp.predict_with_grad(&[f64::INFINITY]).is_err());
    assert!(InputBox::new(vec![1.0], vec![1.0]).is_err());
    assert!(PolyFeatures::new(0, InputBox::new(vec![0.0], vec![1.0]).unwrap()).is_err());
}
