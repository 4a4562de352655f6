//! Acquisitions against an independent reference: EI by numerical
//! quadrature of E[max(f − f*, 0)], gradients by finite differences.

use hetbo_opt::acq::{log_h, norm_cdf, phi_over_h, Acquisition};

/// h(z) = ∫₀^∞ s φ(s − z) ds by composite Simpson on [0, z⁺ + 40].
fn h_quadrature(z: f64) -> f64 {
    let top = z.max(0.0) + 40.0;
    let n = 400_000;
    let dx = top / n as f64;
    let f = |s: f64| s * (-(s - z) * (s - z) / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let mut acc = f(0.0) + f(top);
    for i in 1..n {
        acc += f(i as f64 * dx) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    acc * dx / 3.0
}

#[test]
fn normal_cdf_matches_tabulated_values() {
    // values from the closed form 0.5·erfc(t/√2), tabulated to 16 digits
    let table = [
        (-1.0, 0.15865525393145707),
        (-5.0, 2.866515718791939e-7),
        (-10.0, 7.619853024160527e-24),
        (0.0, 0.5),
        (1.5, 0.9331927987311419),
    ];
    for (z, p) in table {
        assert!(
            (norm_cdf(z) - p).abs() <= 1e-14 * p,
            "{z}: {} vs {p}",
            norm_cdf(z)
        );
    }
}

#[test]
fn log_h_matches_quadrature() {
    for z in [
        -35.0, -25.0, -12.0, -6.0, -5.0001, -4.9999, -3.0, -1.0, 0.0, 0.7, 3.0, 8.0,
    ] {
        let want = h_quadrature(z).ln();
        let got = log_h(z);
        assert!(
            (got - want).abs() < 1e-8 * want.abs().max(1.0),
            "z = {z}: {got} vs {want}"
        );
    }
    // far tail (quadrature underflows): log h → −z²/2 − ln√(2π) − 2 ln|z|
    for z in [-50.0f64, -1e3, -1e6] {
        let asym = -z * z / 2.0 - 0.5 * (2.0 * std::f64::consts::PI).ln() - 2.0 * (-z).ln();
        assert!((log_h(z) - asym).abs() < 3.0 / (z * z), "{z}");
        assert!(phi_over_h(z).is_finite() && phi_over_h(z) > 0.0);
    }
}

#[test]
fn log_ei_gradients_match_finite_differences() {
    let a = Acquisition::LogEi { xi: 0.01 };
    for &(mu, sigma, best) in &[
        (0.3, 0.2, 0.1),
        (0.0, 0.05, 1.0),
        (2.0, 1.0, 0.0),
        (-3.0, 0.1, 0.5),
        (0.0, 1e-3, 10.0),
        (0.0, 0.4, 7.0),
    ] {
        let (v, dm, ds) = a.eval(mu, sigma, best);
        assert!(v.is_finite());
        let e = 1e-6 * sigma;
        let fm = (a.eval(mu + e, sigma, best).0 - a.eval(mu - e, sigma, best).0) / (2.0 * e);
        let fs = (a.eval(mu, sigma + e, best).0 - a.eval(mu, sigma - e, best).0) / (2.0 * e);
        assert!(
            (dm - fm).abs() <= 1e-5 * fm.abs().max(1.0),
            "dmu {dm} vs {fm} at {mu},{sigma},{best}"
        );
        assert!(
            (ds - fs).abs() <= 1e-5 * fs.abs().max(1.0),
            "dsigma {ds} vs {fs} at {mu},{sigma},{best}"
        );
        // EI itself where it does not underflow
        let ei = sigma * h_quadrature((mu - best - 0.01) / sigma);
        if ei > 1e-300 {
            assert!(
                (v - ei.ln()).abs() < 1e-7 * v.abs().max(1.0),
                "{v} vs {}",
                ei.ln()
            );
        }
    }
    let u = Acquisition::Ucb { kappa: 1.2 };
    assert_eq!(u.eval(1.0, 0.5, 0.0), (1.6, 1.0, 1.2));
}
