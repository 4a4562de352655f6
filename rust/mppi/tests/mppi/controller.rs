//! Behaviour of the MPPI controller on the built-in models.

use hetbo_mppi::builtin_costs::{self, StateFnCost};
use hetbo_mppi::builtin_models::wrap_angle;
use hetbo_mppi::*;

fn pendulum_ctrl(lambda: f64, sigma: f64, t: usize, m: usize, seed: u64) -> Mppi {
    let p = MppiParams::new(lambda, vec![sigma], t, m).with_bounds(vec![-2.0], vec![2.0]);
    Mppi::new(p.validate(1).unwrap(), seed)
}

/// Runs an episode; returns the states visited and the actions applied.
fn episode(
    ctrl: &mut Mppi,
    model: Builtin,
    x0: Vec<f64>,
    steps: usize,
    cost: &dyn Cost,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let dynamics = ModelDynamics(model);
    let mut s = x0;
    let mut states = vec![s.clone()];
    let mut actions = Vec::new();
    let mut next = vec![0.0; s.len()];
    for _ in 0..steps {
        let a = ctrl.step(&s, &dynamics, cost).unwrap().to_vec();
        model.step(&s, &a, &mut next);
        s.clone_from(&next);
        states.push(s.clone());
        actions.extend(a);
    }
    (states, actions)
}

#[test]
fn pendulum_swings_up_and_holds() {
    // Hanging down, at rest: the hardest start. 10 s at dt = 0.05 is 200 steps.
    // λ = 1, σ = 0.8, T = 20 (1 s), M = 256 with the paper's pendulum cost.
    // Longer horizons (T = 40) and larger noise (σ = 1.5) also swing up but
    // hold only to about ±0.14 rad: with a zero tail, the far end of a long
    // horizon is mostly noise. Eight seeds, so a lucky one cannot pass it.
    for seed in 0..8 {
        let mut ctrl = pendulum_ctrl(1.0, 0.8, 20, 256, seed);
        let (states, _) = episode(
            &mut ctrl,
            Builtin::from_name("pendulum").unwrap(),
            vec![std::f64::consts::PI, 0.0],
            200,
            &StateFnCost(builtin_costs::pendulum),
        );
        let last = &states[states.len() - 40..];
        let worst = last
            .iter()
            .map(|s| wrap_angle(s[0]).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.1,
            "seed {seed}: pendulum not held upright over the last 2 s: max |θ| = {worst}"
        );
    }
}

#[test]
fn same_seed_same_actions_on_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut ctrl = pendulum_ctrl(0.5, 1.0, 30, 300, 42);
            episode(
                &mut ctrl,
                Builtin::from_name("pendulum").unwrap(),
                vec![3.0, 0.0],
                30,
                &StateFnCost(builtin_costs::pendulum),
            )
            .1
        })
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.len(), 30);
    // Bit-identical, not merely close.
    assert_eq!(
        one.iter().map(|a| a.to_bits()).collect::<Vec<_>>(),
        two.iter().map(|a| a.to_bits()).collect::<Vec<_>>()
    );
    let other_seed = {
        let mut ctrl = pendulum_ctrl(0.5, 1.0, 30, 300, 43);
        episode(
            &mut ctrl,
            Builtin::from_name("pendulum").unwrap(),
            vec![3.0, 0.0],
            30,
            &StateFnCost(builtin_costs::pendulum),
        )
        .1
    };
    assert_ne!(
        one, other_seed,
        "a different seed must give different actions"
    );
}

#[test]
fn weights_sum_to_one_and_concentrate_as_lambda_vanishes() {
    let model = ModelDynamics(Builtin::from_name("cartpole").unwrap());
    let s = [0.1, 0.0, 0.2, 0.0];
    let mut spread_prev = f64::INFINITY;
    for &lambda in &[10.0, 1.0, 0.1, 1e-3, 1e-6] {
        let p = MppiParams::new(lambda, vec![2.0], 15, 200);
        let mut ctrl = Mppi::new(p.validate(1).unwrap(), 3);
        ctrl.step(&s, &model, &StateFnCost(builtin_costs::cartpole))
            .unwrap();
        let w = ctrl.weights();
        let sum: f64 = w.iter().sum();
        assert!(
            (sum - 1.0).abs() < 1e-12,
            "weights sum to {sum} at λ = {lambda}"
        );
        assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)));
        // Effective sample size 1/Σw² shrinks towards 1 as λ → 0.
        let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
        assert!(
            ess <= spread_prev + 1e-9,
            "ESS grew from {spread_prev} to {ess} as λ fell to {lambda}"
        );
        spread_prev = ess;
        if lambda <= 1e-6 {
            let best = ctrl
                .rollout_costs()
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))
                .unwrap()
                .0;
            assert!(
                w[best] > 1.0 - 1e-9,
                "λ → 0 must put all mass on the best rollout, got {}",
                w[best]
            );
        }
    }
}

#[test]
fn lambda_sigma_change_reaches_sampler_and_weights() {
    // Unbounded actions, so the sampled noise is exactly σ·N(0, 1).
    let model = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let cost = StateFnCost(builtin_costs::pendulum);
    let p = MppiParams::new(1.0, vec![0.5], 20, 2000);
    let mut ctrl = Mppi::new(p.validate(1).unwrap(), 11);
    let s = [2.5, 0.3];
    for _ in 0..3 {
        ctrl.step(&s, &model, &cost).unwrap();
    }
    let std = |e: &[f64]| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    assert!((std(ctrl.last_noise()) - 0.5).abs() < 0.01);

    let (lambda, sigma) = (0.05, 2.0);
    ctrl.set_lambda_sigma(lambda, &[sigma]).unwrap();
    let a_star = ctrl.nominal().to_vec();
    assert!(
        a_star.iter().any(|&a| a != 0.0),
        "need a non-zero a* to see the control term"
    );
    ctrl.step(&s, &model, &cost).unwrap();
    // The sampler uses the new σ.
    let got = std(ctrl.last_noise());
    assert!(
        (got - sigma).abs() < 0.02 * sigma,
        "noise std {got} after σ changed to {sigma}"
    );
    // The weights use the new λ and σ: recompute S_j and w_j independently.
    let (t, m) = (20, 2000);
    let v = ctrl.last_controls();
    let obs = ctrl.predicted();
    let expect: Vec<f64> = (0..m)
        .map(|j| {
            (0..t)
                .map(|i| {
                    let k = j * t + i;
                    builtin_costs::pendulum(&obs[2 * k..2 * k + 2], &v[k..k + 1])
                        + lambda / (sigma * sigma) * a_star[i] * v[k]
                })
                .sum()
        })
        .collect();
    for (j, (&e, &g)) in expect.iter().zip(ctrl.rollout_costs()).enumerate() {
        assert!(
            (e - g).abs() <= 1e-9 * e.abs().max(1.0),
            "S_{j}: expected {e}, got {g}"
        );
    }
    let min = expect.iter().copied().fold(f64::INFINITY, f64::min);
    let eta: f64 = expect.iter().map(|s| (-(s - min) / lambda).exp()).sum();
    for (j, &w) in ctrl.weights().iter().enumerate() {
        let e = (-(expect[j] - min) / lambda).exp() / eta;
        assert!((e - w).abs() < 1e-12, "w_{j}: expected {e}, got {w}");
    }
}

#[test]
fn clamped_noise_is_used() {
    let model = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let p = MppiParams::new(1.0, vec![5.0], 10, 100).with_bounds(vec![-0.5], vec![0.5]);
    let mut ctrl = Mppi::new(p.validate(1).unwrap(), 5);
    for _ in 0..4 {
        let a_star = ctrl.nominal().to_vec();
        let a = ctrl
            .step(&[1.0, 0.0], &model, &StateFnCost(builtin_costs::pendulum))
            .unwrap()[0];
        assert!((-0.5..=0.5).contains(&a));
        let v = ctrl.last_controls();
        let e = ctrl.last_noise();
        for (k, (&vk, &ek)) in v.iter().zip(e).enumerate() {
            assert!((-0.5..=0.5).contains(&vk), "control {vk} outside bounds");
            assert_eq!(ek, vk - a_star[k % 10], "noise must be the clamped one");
        }
    }
}

#[test]
fn tail_zero_and_repeat_last() {
    let model = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    for tail in [Tail::Zero, Tail::RepeatLast] {
        let mut p = MppiParams::new(1.0, vec![1.0], 5, 50);
        p.tail = tail;
        let mut ctrl = Mppi::new(p.validate(1).unwrap(), 1);
        ctrl.step(&[2.0, 0.0], &model, &StateFnCost(builtin_costs::pendulum))
            .unwrap();
        let a = ctrl.nominal();
        match tail {
            Tail::Zero => assert_eq!(a[4], 0.0),
            Tail::RepeatLast => assert_eq!(a[4], a[3]),
        }
    }
}

#[test]
fn invalid_parameters_are_typed_errors() {
    let bad = [
        MppiParams::new(0.0, vec![1.0], 10, 10),
        MppiParams::new(-1.0, vec![1.0], 10, 10),
        MppiParams::new(f64::NAN, vec![1.0], 10, 10),
        MppiParams::new(1.0, vec![0.0], 10, 10),
        MppiParams::new(1.0, vec![f64::INFINITY], 10, 10),
        MppiParams::new(1.0, vec![1.0], 0, 10),
        MppiParams::new(1.0, vec![1.0], 10, 0),
        MppiParams::new(1.0, vec![1.0, 1.0, 1.0], 10, 10),
        MppiParams::new(1.0, vec![1.0], 10, 10)
            .with_bounds(vec![1.0, 2.0, 0.0], vec![3.0, 4.0, 1.0]),
        MppiParams::new(1.0, vec![1.0], 10, 10).with_bounds(vec![1.0, 2.0], vec![1.0, 4.0]),
    ];
    for p in bad {
        let e = p.validate(2).unwrap_err();
        assert!(!e.to_string().is_empty());
    }
    let mut ctrl = Mppi::new(
        MppiParams::new(1.0, vec![1.0], 5, 5).validate(1).unwrap(),
        0,
    );
    let model = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let cost = StateFnCost(builtin_costs::pendulum);
    assert!(matches!(
        ctrl.step(&[1.0], &model, &cost),
        Err(MppiError::Dim { .. })
    ));
    assert!(matches!(
        ctrl.step(&[f64::NAN, 0.0], &model, &cost),
        Err(MppiError::InvalidParam { .. })
    ));
    let cart = ModelDynamics(Builtin::from_name("unicycle").unwrap());
    assert!(matches!(
        ctrl.step(&[0.0; 5], &cart, &cost),
        Err(MppiError::Dim { .. })
    ));
    assert!(ctrl.set_lambda_sigma(-1.0, &[1.0]).is_err());
    assert!(ctrl.set_lambda_sigma(1.0, &[1.0, 2.0]).is_err());
    let nan_cost = FnCost(|_: &[f64], _: &[f64], _| f64::NAN);
    assert!(matches!(
        ctrl.step(&[1.0, 0.0], &model, &nan_cost),
        Err(MppiError::NonFiniteCost { .. })
    ));
    assert!(matches!(
        Builtin::from_name("pendullum"),
        Err(MppiError::UnknownModel(_))
    ));
}

/// Zero rollouts or a zero horizon is an empty rollout (nothing to write),
/// not a panic in the parallel chunking; sizes that do not fit are refused.
#[test]
fn empty_rollouts_are_empty_and_oversized_ones_are_refused() {
    let d = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let s = [0.1, 0.0];
    for (m, t) in [(0, 10), (10, 0), (0, 0)] {
        let mut out = vec![0.0; m * t * 2];
        d.rollout(&s, &vec![0.5; m * t], m, t, &mut out)
            .unwrap_or_else(|e| panic!("M = {m}, T = {t}: {e}"));
    }
    let e = d
        .rollout(&s, &[0.5; 4], usize::MAX, 3, &mut [0.0; 8])
        .unwrap_err()
        .to_string();
    assert!(e.contains("rollout controls"), "{e}");
}

/// A cost that must stay on the controller's thread (as a Lua cost does):
/// the controller hands it the whole batch in one call.
struct OneThread<'a>(&'a (dyn Cost + Sync));

impl Cost for OneThread<'_> {
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), BoxError> {
        self.0.running(b, out)
    }
    fn terminal(&self, last: &[f64], obs_dim: usize, out: &mut [f64]) -> Result<(), BoxError> {
        self.0.terminal(last, obs_dim, out)
    }
}

/// A model that is not local (as a remote simulator is): one rollout call
/// per step over the whole batch.
struct WholeBatch<D>(D);

impl<D: Dynamics> Dynamics for WholeBatch<D> {
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    fn rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        self.0.rollout(state, controls, m, horizon, out)
    }
}

/// The fused path (model and cost per block) and the whole-batch paths
/// (a non-local model, a one-thread cost) choose the same actions, bit for
/// bit, on every built-in model with its task cost, in and out of a pool.
#[test]
fn fused_and_whole_batch_paths_agree() {
    for name in BUILTIN_NAMES {
        let model = Builtin::from_name(name).unwrap();
        let nu = model.action_dim();
        let (lo, hi) = model.action_bounds();
        let task = builtin_costs::builtin(name).unwrap();
        let x0: Vec<f64> = (0..model.state_dim())
            .map(|d| 0.4 - 0.3 * d as f64)
            .collect();
        let run = |dynamics: &dyn Dynamics, cost: &(dyn Cost + Sync), threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let p = MppiParams::new(0.8, vec![0.9; nu], 40, 203)
                    .with_bounds(lo.clone(), hi.clone());
                let mut ctrl = Mppi::new(p.validate(nu).unwrap(), 17);
                let mut s = x0.clone();
                let mut next = vec![0.0; s.len()];
                let mut bits = Vec::new();
                for _ in 0..6 {
                    let a = ctrl.step(&s, dynamics, cost).unwrap().to_vec();
                    model.step(&s, &a, &mut next);
                    s.clone_from(&next);
                    bits.extend(a.iter().map(|x| x.to_bits()));
                    bits.extend(ctrl.last_noise().iter().map(|x| x.to_bits()));
                    bits.extend(ctrl.weights().iter().map(|x| x.to_bits()));
                }
                bits
            })
        };
        let local = ModelDynamics(model);
        let remote = WholeBatch(ModelDynamics(model));
        let want = run(&local, task.as_ref(), 2);
        for threads in [1, 2] {
            assert!(
                want == run(&local, task.as_ref(), threads),
                "{name}: fused, {threads} threads"
            );
            assert!(
                want == run(&local, &OneThread(task.as_ref()), threads),
                "{name}: one-thread cost"
            );
            assert!(
                want == run(&remote, task.as_ref(), threads),
                "{name}: non-local model"
            );
            assert!(
                want == run(&remote, &OneThread(task.as_ref()), threads),
                "{name}: both"
            );
        }
    }
}

/// The noise of rollout j is a function of (seed, step, j): the same rows on
/// one and two threads, and the same first rows whatever the number of rollouts.
#[test]
fn noise_stream_depends_on_seed_step_and_rollout_only() {
    let model = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let cost = StateFnCost(builtin_costs::pendulum);
    let noise = |m: usize, threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // Unbounded, so ε is σ times the stream itself.
            let p = MppiParams::new(1.0, vec![1.0], 50, m);
            let mut ctrl = Mppi::new(p.validate(1).unwrap(), 5);
            ctrl.step(&[1.0, 0.0], &model, &cost).unwrap();
            ctrl.last_noise().to_vec()
        })
    };
    let one = noise(1000, 1);
    let two = noise(1000, 2);
    assert_eq!(
        one.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        two.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    let fewer = noise(37, 2);
    assert_eq!(fewer[..], one[..37 * 50]);
}
