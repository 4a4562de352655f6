//! Bad scripts give errors naming the file, the line and the function.
use hetbo_mppi::{Cost, CostBatch};
use hetbo_script::{Host, Limits, ScriptError};

fn task_with_cost(body: &str) -> String {
    // The cost function starts on line 6; its body on line 7.
    format!(
        "-- test task\nlocal bad\nreturn task{{\n  name = \"t\", obs_dim = 2, action_dim = 1,\n  action_bounds = {{-1, 1}},\n  cost = function(s, a, t)\n    {body}\n  end,\n}}\n"
    )
}

/// Runs the cost both ways (single call and MPPI batch) and returns both errors.
fn cost_errors(host: &Host, body: &str) -> [ScriptError; 2] {
    let t = host
        .load_task_source(&task_with_cost(body), "tasks/bad.lua")
        .unwrap();
    let single = t.cost(&[0.1, 0.2], &[0.0], 0).unwrap_err();
    let obs = [0.1, 0.2, 0.3, 0.4];
    let act = [0.0, 0.5];
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: 1,
        horizon: 2,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = [0.0; 2];
    let batch = t.running(&b, &mut out).unwrap_err();
    let batch = *batch.downcast::<ScriptError>().unwrap();
    [single, batch]
}

fn assert_runtime(e: &ScriptError, location: &str, needle: &str) {
    match e {
        ScriptError::Runtime {
            location: l,
            function,
            message,
        } => {
            assert_eq!(l, location, "{e}");
            assert_eq!(function, "cost", "{e}");
            assert!(message.contains(needle), "{e}");
        }
        other => panic!("expected a runtime error, got {other}"),
    }
    let s = e.to_string();
    assert!(
        s.starts_with(&format!("{location}: in function `cost`")),
        "{s}"
    );
}

#[test]
fn syntax_error_names_file_and_line() {
    let src = "return task{\n  name = \"t\"\n  obs_dim = 2,\n}\n";
    let e = crate::common::host()
        .load_task_source(src, "tasks/syntax.lua")
        .unwrap_err();
    assert!(
        matches!(&e, ScriptError::Syntax { location, .. } if location == "tasks/syntax.lua:3"),
        "{e}"
    );
    assert!(e.to_string().contains("'}' expected"), "{e}");
}

#[test]
fn runtime_error_in_cost() {
    for e in cost_errors(&crate::common::host(), "return s[1] + bad.x") {
        assert_runtime(&e, "tasks/bad.lua:7", "attempt to index upvalue 'bad'");
    }
}

#[test]
fn error_called_in_cost() {
    for e in cost_errors(&crate::common::host(), "error(\"no cost today\")") {
        assert_runtime(&e, "tasks/bad.lua:7", "no cost today");
    }
}

#[test]
fn cost_returning_nil_nan_or_string() {
    let h = crate::common::host();
    for (body, needle) in [
        ("return nil", "returned nil, expected a finite number"),
        ("return 0/0", "returned NaN, expected a finite number"),
        ("return 1/0", "returned inf, expected a finite number"),
        (
            "return \"cheap\"",
            "returned a string \"cheap\", expected a finite number",
        ),
        ("return {}", "returned a table"),
    ] {
        let [single, batch] = cost_errors(&h, body);
        // A bad return value is reported at the function's definition.
        assert_runtime(&single, "tasks/bad.lua:6", needle);
        assert!(
            single
                .to_string()
                .contains("at s = {0.1, 0.2}, a = {0}, t = 0"),
            "{single}"
        );
        assert_runtime(&batch, "tasks/bad.lua:6", needle);
        assert!(
            batch
                .to_string()
                .contains("at s = {0.1, 0.2}, a = {0}, t = 0"),
            "{batch}"
        );
    }
}

#[test]
fn bad_value_later_in_the_batch_names_the_state() {
    let h = crate::common::host();
    let t = h
        .load_task_source(
            &task_with_cost("if t == 1 then return nil end return s[1]"),
            "tasks/bad.lua",
        )
        .unwrap();
    let obs = [0.1, 0.2, 0.3, 0.4];
    let act = [0.0, 0.5];
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: 1,
        horizon: 2,
        obs_dim: 2,
        action_dim: 1,
    };
    let e = t.running(&b, &mut [0.0; 2]).unwrap_err().to_string();
    assert!(e.contains("at s = {0.3, 0.4}, a = {0.5}, t = 1"), "{e}");
}

#[test]
fn infinite_loop_in_cost() {
    let h = Host::with_limits(
        crate::common::scripts(),
        Limits {
            memory_bytes: 64 << 20,
            loop_iterations: 100_000,
        },
    )
    .unwrap();
    for e in cost_errors(&h, "while true do end") {
        assert_runtime(&e, "tasks/bad.lua:7", "instruction limit exceeded");
    }
}

#[test]
fn unknown_key_names_key_file_and_line() {
    let src = "local p = require(\"tasks.pendulum\")\nreturn experiment{\n  task = p,\n  plant = builtin(\"pendulum\"),\n  mppi = mppi{ lamda = 1.0, sigma = 1.0,\n    horizon = 10, rollouts = 10 },\n  search_space = { lambda = {0.1, 1} },\n  tuner = random{},\n  iterations = 1, episodes = 1, steps = 1,\n}\n";
    let e = crate::common::host()
        .load_experiment_source(src, "experiments/typo.lua")
        .unwrap_err();
    let s = e.to_string();
    assert!(
        matches!(&e, ScriptError::Config { location, .. } if location == "experiments/typo.lua:5"),
        "{s}"
    );
    assert!(
        s.contains("unknown key `lamda`")
            && s.contains("did you mean `lambda`?")
            && s.contains("mppi{…}"),
        "{s}"
    );
}

/// A misspelt key of the experiment itself is reported at its own line,
/// not at `return experiment{`; so is a wrong value of a key.
#[test]
fn misspelt_experiment_key_names_its_own_line() {
    let src = "local p = require(\"tasks.pendulum\")\nreturn experiment{\n  task = p,\n  plant = builtin(\"pendulum\"),\n  mppi = mppi{ horizon = 10, rollouts = 10 },\n  search_space = { lambda = {0.1, 1}, sigma = {0.1, 1} },\n  -- the tuner:\n  tunr = random{},\n  iterations = 1, episodes = 1, steps = 1,\n}\n";
    let e = crate::common::host()
        .load_experiment_source(src, "experiments/typo.lua")
        .unwrap_err();
    let s = e.to_string();
    assert!(
        s.starts_with("experiments/typo.lua:8: in experiment{…}: unknown key `tunr`")
            && s.contains("did you mean `tuner`?"),
        "{s}"
    );
    let src = src
        .replace("  tunr = random{},", "  tuner = random{},")
        .replace("iterations = 1, episodes", "iterations = 1,\n  episodes")
        .replace("episodes = 1,", "episodes = -1,");
    let s = crate::common::host()
        .load_experiment_source(&src, "experiments/range.lua")
        .unwrap_err()
        .to_string();
    assert!(
        s.starts_with("experiments/range.lua:10: in experiment{…}.episodes"),
        "{s}"
    );
}

#[test]
fn unknown_key_in_a_task_module() {
    let src = "return task{ name = \"t\", obs_dim = 1, action_dim = 1, action_bounds = {-1, 1},\n  cost = function(s) return 0 end,\n  termnial = function(s) return 0 end }\n";
    let s = crate::common::host()
        .load_task_source(src, "tasks/t.lua")
        .unwrap_err()
        .to_string();
    assert!(
        s.starts_with("tasks/t.lua:3: in task{…}: unknown key `termnial`")
            && s.contains("did you mean `terminal`?"),
        "{s}"
    );
}

#[test]
fn wrong_types_and_ranges_are_named() {
    let h = crate::common::host();
    let base = |mppi: &str, space: &str, tuner: &str| {
        format!("return experiment{{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = {mppi},\n search_space = {space},\n tuner = {tuner},\n iterations = 2, episodes = 1, steps = 10 }}\n")
    };
    for (src, needle) in [
        (
            base(
                "mppi{ horizon = 10.5, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "random{}",
            ),
            "mppi{…}.horizon: must be an integer ≥ 1, got 10.5",
        ),
        (
            base(
                "mppi{ horizon = \"ten\", rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "random{}",
            ),
            "expected a number, got the string \"ten\"",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0, 1}, sigma = {0.1, 1} }",
                "random{}",
            ),
            "lambda must stay > 0",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {1, 0.1}, sigma = {0.1, 1} }",
                "random{}",
            ),
            "need finite lo < hi",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ fit = \"mle\" }",
            ),
            "bo{…}.fit: unknown variant `mle`, expected one of `ml`, `two_stage`, `map`",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ noise = poly(0) }",
            ),
            "poly{…}.degree: must be an integer ≥ 1",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "ucb(1.2)",
            ),
            "expected bo{…} or cmaes{…} or random{…} or grid{…}, got ucb{…}",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1} }",
                "random{}",
            ),
            "sigma: is required unless the search space tunes sigma",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ noise = homo(), fit = \"map\", priors = { z = lognormal(0, 1) } }",
            ),
            "`z` belongs to a heteroscedastic noise model",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ noise = poly(2), fit = \"map\", priors = { noise = lognormal(0, 1) } }",
            ),
            "`noise` is the constant σ_n of homo()",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ priors = { z = normal(0, 1) } }",
            ),
            "`z` is a positive parameter: give lognormal(mu, sigma)",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ priors = { beta = lognormal(0, 1) } }",
            ),
            "`beta` can be negative: give normal(mu, sigma)",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ kernel = \"matern52\" }",
            ),
            "bo{…}.kernel: unknown variant `matern52`, expected one of `auto`, `se`, `se_ard`, `rq`",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ warp = \"log\" }",
            ),
            "bo{…}.warp: unknown variant `log`, expected `none` or `yeo_johnson`",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ input_warp = \"beta\" }",
            ),
            "bo{…}.input_warp: unknown variant `beta`, expected one of `auto`, `none`, `kumaraswamy`",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ preset = \"papper\" }",
            ),
            "bo{…}.preset: `papper` is not a named bo{…} configuration (named: default, hetero, homo, paper)",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                &format!(
                    "bo{{ noise = prior({:?}, {{ features = kernel_features{{ centres = {{{{0.5, 0.5}}}} }} }}) }}",
                    crate::common::scripts().join("experiments/data/pendulum_grid.csv")
                ),
            ),
            "must be poly(…) or kernel_features{ centres = n }",
        ),
        (
            base(
                "mppi{ horizon = 10, rollouts = 10 }",
                "{ lambda = {0.1, 1}, sigma = {0.1, 1} }",
                "bo{ noise = kernel_features{ centres = 3, lengthscale = {0.3, 0.6} } }",
            ),
            "per-dimension lengthscales need explicit centres",
        ),
    ] {
        let s = h
            .load_experiment_source(&src, "experiments/e.lua")
            .unwrap_err()
            .to_string();
        assert!(s.contains(needle), "{s}\n  wanted: {needle}");
        assert!(s.starts_with("experiments/e.lua:"), "{s}");
    }
}

#[test]
fn noise_function_errors_name_the_function() {
    let src = "return experiment{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{ horizon = 10, rollouts = 10 },\n search_space = { lambda = {0.1, 1}, sigma = {0.1, 1} },\n tuner = bo{ noise = function(x)\n   return { x[1], x[3].y }\n end },\n iterations = 2, episodes = 1, steps = 10 }\n";
    let s = crate::common::host()
        .load_experiment_source(src, "experiments/n.lua")
        .unwrap_err()
        .to_string();
    assert!(
        s.starts_with("experiments/n.lua:5: in function `noise`"),
        "{s}"
    );
}

/// The script's prior names map onto hetbo-gp's, in the script's key order.
#[test]
fn priors_map_by_name_and_kind() {
    let src = "return experiment{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{ horizon = 10, rollouts = 10 },\n search_space = { lambda = {0.1, 1}, sigma = {0.1, 1} },\n tuner = bo{ priors = { signal = lognormal(0, 1), zeta = lognormal(-2, 1), beta = normal(0, 2) } },\n iterations = 2, episodes = 1, steps = 10 }\n";
    let exp = crate::common::host()
        .load_experiment_source(src, "experiments/e.lua")
        .expect("loads");
    let b = exp.spec.tuner().bo().expect("bo");
    let hetbo_opt::FitConfig::Map { by_name, .. } = &b.fit else {
        panic!("{:?}", b.fit)
    };
    assert_eq!(
        by_name,
        &vec![
            ("beta".to_string(), 0.0, 2.0),
            ("variance".to_string(), 0.0, 1.0),
            ("zeta".to_string(), -2.0, 1.0),
        ]
    );
}

/// Prior data is read when the experiment loads; a bad row is named by
/// file, line and column.
#[test]
fn bad_prior_data_names_file_line_and_column() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("grid.csv");
    let exp = dir.path().join("e.lua");
    let src = "return experiment{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{ horizon = 10, rollouts = 10 },\n search_space = { lambda = {0.1, 1}, sigma = {0.1, 1} },\n tuner = bo{ noise = prior(\"grid.csv\", { features = poly(2) }) },\n iterations = 2, episodes = 1, steps = 10 }\n";
    std::fs::write(&exp, src).expect("write");
    let h = crate::common::host();
    for (data, needle) in [
        (
            "lambda,sigma,return\n0.5,0.5,1\n0.2,oops,2\n",
            ":3: column \"sigma\": \"oops\" is not a finite number",
        ),
        (
            "lambda,sigma,return\n0.5,0.5\n",
            ":2: 2 cells, the header has 3",
        ),
        (
            "lambda,return\n0.5,1\n",
            "no column \"sigma\" (columns: lambda, return)",
        ),
        (
            "lambda,sigma,r\n0.5,0.5,1\n",
            "no column \"y\" or \"return\"",
        ),
    ] {
        std::fs::write(&csv, data).expect("write");
        let e = h.load_experiment(&exp).unwrap_err().to_string();
        assert!(e.contains(needle), "{e}\n  wanted: {needle}");
        assert!(e.contains(&csv.display().to_string()), "{e}");
    }
    std::fs::write(&csv, "lambda,sigma,return\n0.5,0.5,1\n0.2,0.3,2\n").expect("write");
    let e = h.load_experiment(&exp).expect("good data loads");
    let Some(hetbo_opt::NoiseConfig::Prior { x, y, .. }) = e.spec.tuner().bo().map(|b| &b.noise)
    else {
        panic!("a prior noise model")
    };
    assert_eq!((x.len(), y.as_slice()), (2, &[1.0, 2.0][..]));
}

fn risk_experiment(lines: &str) -> String {
    // The risk keys start on line 8.
    format!(
        "local p = require(\"tasks.pendulum\")\nreturn experiment{{\n  task = p,\n  plant = builtin(\"pendulum\"),\n  mppi = mppi{{ horizon = 10, rollouts = 10 }},\n  search_space = {{ lambda = {{0.1, 1}}, sigma = {{0.1, 1}} }},\n  tuner = random{{}}, start = {{ lambda = 0.5, sigma = 0.5 }},\n{lines}\n  iterations = 1, episodes = 3, steps = 1,\n}}\n"
    )
}

#[test]
fn objectives_and_safety_are_read_into_the_risk_setting() {
    let host = crate::common::host();
    let e = host
        .load_experiment_source(
            &risk_experiment(
                "  objective = quantile(0.1),\n  safety = { min_return = -5, probability = 0.2 },",
            ),
            "experiments/risk.lua",
        )
        .unwrap();
    assert_eq!(
        e.spec.risk,
        hetbo_opt::Risk {
            objective: hetbo_opt::Objective::Quantile { q: 0.1 },
            safety: Some(hetbo_opt::Safety {
                min_return: -5.0,
                probability: 0.2
            }),
        }
    );
    let e = host
        .load_experiment_source(
            &risk_experiment("  objective = mean_minus_std(1.5), safety = { min_return = 0 },"),
            "experiments/risk.lua",
        )
        .unwrap();
    assert_eq!(
        e.spec.risk.objective,
        hetbo_opt::Objective::MeanMinusStd { k: 1.5 }
    );
    let s = e.spec.risk.safety.unwrap();
    assert!(!s.enforced(), "no probability: failures counted only");
    let e = host
        .load_experiment_source(
            &risk_experiment("  objective = cvar(0.1),"),
            "experiments/risk.lua",
        )
        .unwrap();
    assert_eq!(
        e.spec.risk.objective,
        hetbo_opt::Objective::Cvar { alpha: 0.1 }
    );
    let e = host
        .load_experiment_source(&risk_experiment(""), "experiments/risk.lua")
        .unwrap();
    assert!(e.spec.risk.is_neutral());
}

#[test]
fn bad_objectives_and_safety_name_the_line_and_the_setting() {
    let host = crate::common::host();
    let mut bad = Vec::new();
    for (lines, want) in [
        (
            "  objective = quantile(1.5),",
            "experiments/risk.lua:8: in quantile{…}: objective quantile(q): q must be strictly between 0 and 1, got 1.5",
        ),
        (
            "  objective = cvar(0),",
            "experiments/risk.lua:8: in cvar{…}: objective cvar(alpha): alpha must be strictly between 0 and 1, got 0",
        ),
        (
            "  objective = quantile(),",
            "experiments/risk.lua:8: in quantile{…}.q: is required",
        ),
        (
            "  objective = \"quantile\",",
            "experiments/risk.lua:2: in experiment{…}.objective: expected mean{…} or quantile{…} or mean_minus_std{…} or cvar{…}, got the string \"quantile\"",
        ),
        (
            "  safety = { min_return = -5, probability = 0 },",
            "experiments/risk.lua:8: in experiment{…}.safety: safety.probability: must be in (0, 1]",
        ),
        (
            "  safety = { min_return = -5, probabilty = 0.1 },",
            "unknown key `probabilty`",
        ),
    ] {
        let e = host
            .load_experiment_source(&risk_experiment(lines), "experiments/risk.lua")
            .map(|_| ())
            .unwrap_err()
            .to_string();
        if !e.contains(want) {
            bad.push(format!("{lines}\n  got: {e}\n  want: {want}"));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // A spread of one episode is no statistic.
    let src =
        risk_experiment("  objective = quantile(0.1),").replace("episodes = 3", "episodes = 1");
    let e = host
        .load_experiment_source(&src, "experiments/risk.lua")
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("experiments/risk.lua:8") && e.contains("needs episodes ≥ 2"),
        "{e}"
    );
}
