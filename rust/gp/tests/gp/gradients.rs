//! Analytic gradients against central finite differences, over random
//! parameters (proptest): kernel gradients in log parameters and in x, the
//! log marginal likelihood gradient for every parameter kind (kernel, σ_n,
//! z, β, ζ, learnt centres; polynomial, kernel and custom features), and
//! the posterior mean / std gradient in x; with an input warp, the
//! gradient in its concentrations and the chain rule through it in x.

use hetbo_gp::{
    hyper_from_params, hyper_to_params, log_marginal_likelihood, param_names, BoxError, Data,
    FeatureKernel, FeatureMap, Features, Gp, GpConfig, Hyper, InputBox, InputWarp, Kernel,
    KernelFeatures, NoiseModel, PolyFeatures,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn close(what: &str, analytic: f64, fd: f64, tol: f64) -> Result<(), TestCaseError> {
    let err = (analytic - fd).abs() / analytic.abs().max(fd.abs()).max(1.0);
    prop_assert!(
        err <= tol,
        "{what}: analytic {analytic}, finite difference {fd}, err {err:e}"
    );
    Ok(())
}

fn kernel_of(kind: u8, d: usize, lv: f64, ll: &[f64], la: f64) -> Kernel {
    match kind % 3 {
        0 => Kernel::SeIso {
            variance: lv.exp(),
            lengthscale: ll[0].exp(),
        },
        1 => Kernel::SeArd {
            variance: lv.exp(),
            lengthscales: ll[..d].iter().map(|v| v.exp()).collect(),
        },
        _ => Kernel::RationalQuadratic {
            variance: lv.exp(),
            lengthscale: ll[0].exp(),
            alpha: la.exp(),
        },
    }
}

struct Sines;
impl FeatureMap for Sines {
    fn dim(&self) -> usize {
        2
    }
    fn eval(&self, x: &[f64], out: &mut [f64]) -> Result<(), BoxError> {
        out[0] = (2.0 * x[0]).sin();
        out[1] = x[1] * x[0];
        Ok(())
    }
}

fn data(seed: u64, n: usize) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<Vec<f64>> = (0..n)
        .map(|_| vec![rng.random_range(0.0..1.0), rng.random_range(-1.0..2.0)])
        .collect();
    let y: Vec<f64> = x
        .iter()
        .map(|p| (3.0 * p[0]).sin() + 0.3 * p[1] + 0.2 * rng.random_range(-1.0..1.0))
        .collect();
    Data::new(x, y).unwrap()
}

/// 14 points in the unit square (input warping needs the unit cube).
fn unit_data(seed: u64, n: usize) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<Vec<f64>> = (0..n)
        .map(|_| vec![rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)])
        .collect();
    let y: Vec<f64> = x
        .iter()
        .map(|p| (5.0 * p[0].sqrt()).sin() + 0.3 * p[1] + 0.2 * rng.random_range(-1.0..1.0))
        .collect();
    Data::new(x, y).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn lml_gradient_with_input_warp(seed in 0u64..1000, kind in 0u8..3, noise_kind in 0u8..3,
                                    lv in -0.5f64..0.5, l0 in -1.5f64..-0.3, l1 in -1.0f64..0.0, la in -1.0f64..1.0,
                                    w in prop::collection::vec(-1.2f64..1.2, 4),
                                    lz in -2.5f64..-0.5, b0 in -1.0f64..1.0, c in prop::collection::vec(-0.8f64..0.8, 4)) {
        let dat = unit_data(seed, 14);
        let bx = InputBox::new(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap();
        let noise = match noise_kind {
            0 => NoiseModel::Homoscedastic { sigma: lz.exp() },
            k => {
                let features = if k == 1 {
                    Features::Polynomial(PolyFeatures::new(2, bx.clone()).unwrap())
                } else {
                    Features::Kernel(KernelFeatures::new(FeatureKernel::Se { lengthscale: 0.5 },
                        &[bx.unscale(&c[0..2]), bx.unscale(&c[2..4])], true, bx.clone()).unwrap())
                };
                let m = features.dim();
                let beta: Vec<f64> = (0..m).map(|j| b0 / (1.0 + j as f64)).collect();
                NoiseModel::Parametric { z: lz.exp(), beta, zeta: 0.03, features }
            }
        };
        let hyper = Hyper {
            kernel: kernel_of(kind, 2, lv, &[l0, l1], la),
            noise,
            input_warp: Some(InputWarp { a: vec![w[0].exp(), w[1].exp()], b: vec![w[2].exp(), w[3].exp()] }),
        };
        let (_, g) = log_marginal_likelihood(&dat, &hyper, true).unwrap();
        let th = hyper_to_params(&hyper);
        let names = param_names(&hyper);
        prop_assert_eq!(names.len(), th.len());
        prop_assert_eq!(&names[th.len() - 4..], &["ln warp_a[0]", "ln warp_a[1]", "ln warp_b[0]", "ln warp_b[1]"]);
        let h = 1e-6;
        for q in 0..th.len() {
            let mut tp = th.clone(); tp[q] += h;
            let mut tm = th.clone(); tm[q] -= h;
            let fp = log_marginal_likelihood(&dat, &hyper_from_params(&hyper, &tp).unwrap(), true).unwrap().0;
            let fm = log_marginal_likelihood(&dat, &hyper_from_params(&hyper, &tm).unwrap(), true).unwrap().0;
            close(&format!("dLML/d{}", names[q]), g[q], (fp - fm) / (2.0 * h), 2e-5)?;
        }
    }

    #[test]
    fn posterior_gradient_through_input_warp(seed in 0u64..1000, kind in 0u8..3, l0 in -1.5f64..-0.3,
                                             w in prop::collection::vec(-1.2f64..1.2, 4),
                                             x0 in 0.01f64..0.99, x1 in 0.01f64..0.99) {
        let dat = unit_data(seed, 20);
        let hyper = Hyper {
            kernel: kernel_of(kind, 2, 0.0, &[l0, l0 + 0.3], 0.2),
            noise: NoiseModel::Homoscedastic { sigma: 0.1 },
            input_warp: Some(InputWarp { a: vec![w[0].exp(), w[1].exp()], b: vec![w[2].exp(), w[3].exp()] }),
        };
        let gp = Gp::fit(&dat, &GpConfig::fixed(hyper)).unwrap();
        let x = [x0, x1];
        let g = gp.predict_with_grad(&x).unwrap();
        let (m, v) = gp.predict_latent(&x).unwrap();
        prop_assert!((g.mean - m).abs() < 1e-12 * m.abs().max(1.0));
        let batch = gp.predict_latent_batch(&[x.to_vec()]).unwrap();
        prop_assert!((batch[0].0 - m).abs() < 1e-12 * m.abs().max(1.0) && (batch[0].1 - v).abs() < 1e-12);
        let h = 1e-7;
        for q in 0..2 {
            let mut xp = x; xp[q] += h;
            let mut xm = x; xm[q] -= h;
            let (mp, vp) = gp.predict_latent(&xp).unwrap();
            let (mm, vm) = gp.predict_latent(&xm).unwrap();
            close(&format!("dmean/dx[{q}]"), g.d_mean[q], (mp - mm) / (2.0 * h), 1e-5)?;
            close(&format!("dstd/dx[{q}]"), g.d_std[q], (vp.sqrt() - vm.sqrt()) / (2.0 * h), 1e-5)?;
        }
    }

    #[test]
    fn kernel_param_and_x_gradients(kind in 0u8..3, lv in -1.0f64..1.0, l0 in -1.0f64..0.7, l1 in -1.0f64..0.7,
                                   la in -1.5f64..1.5, a in prop::collection::vec(-1.0f64..1.0, 2),
                                   b in prop::collection::vec(-1.0f64..1.0, 2)) {
        let k = kernel_of(kind, 2, lv, &[l0, l1], la);
        let p = k.log_params();
        let mut g = vec![0.0; p.len()];
        let v = k.eval_grad_params(&a, &b, &mut g);
        prop_assert!((v - k.eval(&a, &b)).abs() < 1e-14);
        let h = 1e-6;
        for q in 0..p.len() {
            let (mut kp, mut km) = (k.clone(), k.clone());
            let mut pp = p.clone(); pp[q] += h; kp.set_log_params(&pp).unwrap();
            let mut pm = p.clone(); pm[q] -= h; km.set_log_params(&pm).unwrap();
            let fd = (kp.eval(&a, &b) - km.eval(&a, &b)) / (2.0 * h);
            close(&format!("dk/dlog p[{q}] ({:?})", k.kind()), g[q], fd, 1e-6)?;
        }
        let mut gx = vec![0.0; 2];
        k.eval_grad_x(&a, &b, &mut gx);
        for q in 0..2 {
            let mut ap = a.clone(); ap[q] += h;
            let mut am = a.clone(); am[q] -= h;
            let fd = (k.eval(&ap, &b) - k.eval(&am, &b)) / (2.0 * h);
            close(&format!("dk/dx[{q}]"), gx[q], fd, 1e-6)?;
        }
    }

    #[test]
    fn lml_gradient_every_parameter(seed in 0u64..1000, kind in 0u8..3, noise_kind in 0u8..5,
                                    lv in -0.5f64..0.5, l0 in -1.2f64..0.0, l1 in -0.5f64..0.5, la in -1.0f64..1.0,
                                    lz in -2.5f64..-0.5, b0 in -1.0f64..1.0, b1 in -1.0f64..1.0, lzeta in -4.0f64..-1.5,
                                    c in prop::collection::vec(-1.0f64..1.0, 6)) {
        let mut dat = data(seed, 14);
        let kernel = kernel_of(kind, 2, lv, &[l0, l1], la);
        let bx = InputBox::new(vec![0.0, -1.0], vec![1.0, 2.0]).unwrap();
        let noise = match noise_kind {
            0 => NoiseModel::Homoscedastic { sigma: lz.exp() },
            k => {
                let features = match k {
                    1 => Features::Polynomial(PolyFeatures::new(2, bx.clone()).unwrap()),
                    2 => Features::Kernel(KernelFeatures::new(FeatureKernel::Rq { lengthscale: 0.6, alpha: 1.3 },
                        &[bx.unscale(&c[0..2]), bx.unscale(&c[2..4]), bx.unscale(&c[4..6])], true, bx.clone()).unwrap()),
                    3 => Features::Kernel(KernelFeatures::new(FeatureKernel::Se { lengthscale: 0.5 },
                        &[bx.unscale(&c[0..2]), bx.unscale(&c[2..4])], true, bx.clone()).unwrap()),
                    _ => { dat = dat.with_features(&Sines).unwrap(); Features::Custom { dim: 2 } }
                };
                let m = features.dim();
                let beta: Vec<f64> = (0..m).map(|j| if j % 2 == 0 { b0 } else { b1 } / (1.0 + j as f64)).collect();
                NoiseModel::Parametric { z: lz.exp(), beta, zeta: lzeta.exp(), features }
            }
        };
        let hyper = Hyper { kernel, noise, input_warp: None };
        let (_, g) = log_marginal_likelihood(&dat, &hyper, true).unwrap();
        let th = hyper_to_params(&hyper);
        let names = param_names(&hyper);
        prop_assert_eq!(names.len(), th.len());
        let h = 1e-6;
        for q in 0..th.len() {
            let mut tp = th.clone(); tp[q] += h;
            let mut tm = th.clone(); tm[q] -= h;
            let fp = log_marginal_likelihood(&dat, &hyper_from_params(&hyper, &tp).unwrap(), true).unwrap().0;
            let fm = log_marginal_likelihood(&dat, &hyper_from_params(&hyper, &tm).unwrap(), true).unwrap().0;
            close(&format!("dLML/d{}", names[q]), g[q], (fp - fm) / (2.0 * h), 2e-5)?;
        }
    }

    #[test]
    fn posterior_gradient_in_x(seed in 0u64..1000, kind in 0u8..3, lv in -0.5f64..0.5, l0 in -1.2f64..0.0,
                               l1 in -0.5f64..0.5, la in -1.0f64..1.0, x0 in 0.0f64..1.0, x1 in -1.0f64..2.0) {
        let dat = data(seed, 20);
        let hyper = Hyper {
            input_warp: None,
            kernel: kernel_of(kind, 2, lv, &[l0, l1], la),
            noise: NoiseModel::Homoscedastic { sigma: 0.1 },
        };
        let gp = Gp::fit(&dat, &GpConfig::fixed(hyper)).unwrap();
        let x = [x0, x1];
        let g = gp.predict_with_grad(&x).unwrap();
        let (m, v) = gp.predict_latent(&x).unwrap();
        prop_assert!((g.mean - m).abs() < 1e-12 * m.abs().max(1.0));
        prop_assert!((g.std - v.sqrt()).abs() < 1e-12);
        let h = 1e-6;
        for q in 0..2 {
            let mut xp = x; xp[q] += h;
            let mut xm = x; xm[q] -= h;
            let (mp, vp) = gp.predict_latent(&xp).unwrap();
            let (mm, vm) = gp.predict_latent(&xm).unwrap();
            close(&format!("dmean/dx[{q}]"), g.d_mean[q], (mp - mm) / (2.0 * h), 1e-5)?;
            close(&format!("dstd/dx[{q}]"), g.d_std[q], (vp.sqrt() - vm.sqrt()) / (2.0 * h), 1e-5)?;
        }
    }
}
