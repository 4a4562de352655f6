//! Every committed script passes `check_script`.
#[test]
fn all_experiments_and_tasks_check() {
    for dir in ["experiments", "tasks"] {
        let mut n = 0;
        for e in std::fs::read_dir(crate::common::scripts().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "lua") {
                let r = hetbo_script::check_script(&p);
                assert!(r.is_ok(), "{}: {}", p.display(), r.unwrap_err());
                n += 1;
            }
        }
        assert!(n >= 6, "{dir}: only {n} scripts");
    }
}

#[test]
fn origins_point_at_the_constructor_lines() {
    let exp =
        hetbo_script::load_experiment(&crate::common::scripts().join("experiments/pendulum.lua"))
            .unwrap();
    // `return task{` is on line 8 of tasks/pendulum.lua, `return experiment{` on line 11.
    assert_eq!(exp.spec.task.origin.line, 8, "{}", exp.spec.task.origin);
    assert!(exp.spec.task.origin.file.ends_with("tasks/pendulum.lua"));
    assert_eq!(exp.spec.origin.line, 11, "{}", exp.spec.origin);
    assert_eq!(exp.spec.methods[0].name, "bo_hetero");
}

/// A script's `bo{}` is hetbo-opt's one default, `preset = "paper"` its
/// named paper configuration, and keys amend either.
#[test]
fn bo_defaults_are_hetbo_opts() {
    use hetbo_opt::{BoConfig, NoiseConfig, TunerConfig, WarpConfig};
    let h = crate::common::host();
    let tuner = |t: &str| {
        let src = format!(
            "return experiment{{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{{ horizon = 5, rollouts = 5 }},\n search_space = {{ lambda = {{0.1, 1}}, sigma = {{0.1, 1}} }},\n tuner = {t},\n iterations = 2, episodes = 1, steps = 10 }}\n"
        );
        let e = h.load_experiment_source(&src, "experiments/e.lua").unwrap();
        e.spec.methods[0].tuner.clone()
    };
    assert_eq!(tuner("bo{}"), TunerConfig::Bo(BoConfig::default()));
    assert_eq!(
        tuner("bo{ preset = \"paper\" }"),
        TunerConfig::Bo(BoConfig::paper())
    );
    assert_eq!(
        tuner("bo{ preset = \"paper\", noise = homo() }"),
        TunerConfig::Bo(BoConfig {
            noise: NoiseConfig::Homo,
            ..BoConfig::paper()
        })
    );
    assert_eq!(
        tuner("bo{ warp = \"none\" }"),
        TunerConfig::Bo(BoConfig {
            warp: WarpConfig::None,
            ..BoConfig::default()
        })
    );
    assert_eq!(
        tuner("bo{ input_warp = \"kumaraswamy\" }"),
        TunerConfig::Bo(BoConfig {
            input_warp: hetbo_opt::InputWarpConfig::Kumaraswamy,
            ..BoConfig::default()
        })
    );
}

/// `hetbo check` names what BO runs where its defaults grow with the
/// dimension: the design of max(5, 2d) points and the kernel.
#[test]
fn check_names_the_design_and_kernel_that_grow_with_d() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("experiments/tasks")).unwrap();
    std::fs::copy(
        crate::common::scripts().join("tasks/pendulum.lua"),
        dir.path().join("experiments/tasks/pendulum.lua"),
    )
    .unwrap();
    let exp_with = |space: &str, extra: &str| {
        let p = dir.path().join("experiments/e.lua");
        std::fs::write(
            &p,
            format!(
                "return experiment{{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{{ horizon = 5, rollouts = 5 }},\n search_space = {{ {space} }},\n methods = {{ bo{{ name = \"a\" }}, bo{{ name = \"b\", init = 7, kernel = \"se\", input_warp = \"none\" }}, random{{}} }},\n iterations = 2, steps = 10{extra} }}\n"
            ),
        )
        .unwrap();
        hetbo_script::check_script(&p)
            .unwrap_or_else(|e| panic!("{space}: {e}"))
            .summary
            .join("\n")
    };
    let exp = |space: &str| exp_with(space, ", episodes = 1");
    let two = exp("lambda = {0.1, 1}, sigma = {0.1, 1}");
    assert!(
        two.contains("BO at d = 2: a (design 5 points, kernel se, input warp kumaraswamy), b (design 7 points, kernel se, input warp none)"),
        "{two}"
    );
    // The default input warp is off for a risk objective (InputWarpConfig::Auto).
    let risky = exp_with(
        "lambda = {0.1, 1}, sigma = {0.1, 1}",
        ", objective = quantile(0.1), episodes = 3",
    );
    assert!(
        risky.contains("a (design 5 points, kernel se, input warp none)"),
        "{risky}"
    );
    let three = exp("lambda = {0.1, 1}, sigma = {0.1, 1}, horizon = {3, 9}");
    assert!(
        three.contains(
            "BO at d = 3: a (design 6 points, kernel se_ard, input warp kumaraswamy), b (design 7 points, kernel se, input warp none)"
        ),
        "{three}"
    );
}
