//! Task parameters (`params = {…}`, the `p` of cost/reward/terminal): read
//! and checked with file:line, inputs of one traced program whose values
//! change per point, and `score(s, a, t)` as the fixed yardstick.
use hetbo_mppi::Cost;
use hetbo_script::{CostPath, Task};

const TASK: &str =
    "return task{ name = \"w\", obs_dim = 2, action_dim = 1, action_bounds = {-2, 2},
  params = { w = 2, k = 0.5 },
  cost = function(s, a, t, p) return p.w * s[1] * s[1] + p.k * a[1] * a[1] + 0.1 * t end,
  terminal = function(s, p) return p.w * s[2] end,
  score = function(s, a, t) return -(s[1] * s[1]) end }
";

fn task(src: &str) -> Task {
    crate::common::host()
        .load_task_source(src, "tasks/w.lua")
        .unwrap()
}

fn instructions(t: &Task) -> usize {
    match t.cost_path() {
        CostPath::Traced { instructions } => *instructions,
        CostPath::PerState { reason } => panic!("per state: {reason}"),
    }
}

#[test]
fn parameters_are_inputs_of_one_trace_and_take_each_points_values() {
    let t = task(TASK);
    // Sorted by name: k, then w.
    assert_eq!(
        t.spec().params,
        vec![("k".to_string(), 0.5), ("w".to_string(), 2.0)]
    );
    let n = instructions(&t);
    assert!(t.traced_program().unwrap().reads_params());
    crate::trace::batch_equals_luajit(&t, 40, 7);
    // c(s, a, t) = w·s₁² + k·a₁² + 0.1·t, written out independently.
    let c = |w: f64, k: f64| w * 1.5 * 1.5 + k * 0.75 * 0.75 + 0.1 * 3.0;
    let at = |t: &Task| t.cost(&[1.5, -1.0], &[0.75], 3).unwrap();
    assert_eq!(at(&t), c(2.0, 0.5));
    assert_eq!(
        t.traced_program()
            .unwrap()
            .eval(&[1.5, -1.0], &[0.75], 3)
            .unwrap(),
        c(2.0, 0.5)
    );
    t.set_params(&[0.125, 8.0]).unwrap();
    assert_eq!(t.params(), vec![0.125, 8.0]);
    assert_eq!(at(&t), c(8.0, 0.125));
    assert_eq!(
        t.traced_program()
            .unwrap()
            .eval(&[1.5, -1.0], &[0.75], 3)
            .unwrap(),
        c(8.0, 0.125)
    );
    crate::trace::batch_equals_luajit(&t, 40, 7);
    // The terminal cost takes p too, on both paths.
    assert_eq!(t.terminal_cost(&[0.0, 3.0]).unwrap(), 24.0);
    let mut out = [0.0; 2];
    t.terminal(&[0.0, 3.0, 1.0, -1.0], 2, &mut out).unwrap();
    assert_eq!(out, [24.0, -8.0]);
    // Not traced again for new values.
    assert_eq!(instructions(&t), n);
    // The return adds up the score, whatever the parameters.
    assert_eq!(t.reward(&[1.5, -1.0], &[0.75], 3).unwrap(), -2.25);
    // A value that is not a number is refused, naming the parameter.
    let e = t.set_params(&[f64::NAN, 1.0]).unwrap_err().to_string();
    assert!(e.contains("parameter `k` = NaN"), "{e}");
    assert!(t.set_params(&[1.0]).is_err());
}

#[test]
fn a_task_without_score_returns_its_own_reward() {
    let t = task(&TASK.replace(
        ",\n  score = function(s, a, t) return -(s[1] * s[1]) end }",
        " }",
    ));
    assert!(!t.spec().has_score);
    assert_eq!(
        t.reward(&[1.5, -1.0], &[0.75], 3).unwrap(),
        -(2.0 * 2.25 + 0.5 * 0.5625 + 0.3)
    );
}

#[test]
fn an_undeclared_parameter_is_an_error_on_both_paths() {
    let t = task(&TASK.replace("p.k * a[1]", "p.kk * a[1]"));
    let CostPath::PerState { reason } = t.cost_path() else {
        panic!("traced")
    };
    assert!(
        reason.contains("p.kk does not exist: the task's params are k, w"),
        "{reason}"
    );
    let e = t.cost(&[1.0, 0.0], &[0.0], 0).unwrap_err().to_string();
    assert!(
        e.contains("p.kk does not exist: the task's params are k, w"),
        "{e}"
    );
    // A write to p is refused as well.
    let t = task(&TASK.replace("return p.w * s[1]", "p.w = 3; return p.w * s[1]"));
    let e = t.cost(&[1.0, 0.0], &[0.0], 0).unwrap_err().to_string();
    assert!(
        e.contains("writes p.w: a task's parameters are read-only"),
        "{e}"
    );
}

fn experiment(task_src: &str, space: &str) -> Result<hetbo_script::Experiment, String> {
    let h = crate::common::host();
    let src = format!(
        "local t = (function()\n{task_src}\nend)()\nreturn experiment{{ task = t, plant = builtin(\"pendulum\"),\n mppi = mppi{{ horizon = 5, rollouts = 5, lambda = 0.5, sigma = 0.5 }},\n search_space = {{ {space} }},\n tuner = random{{}},\n iterations = 2, episodes = 1, steps = 10 }}\n"
    );
    h.load_experiment_source(&src, "experiments/e.lua")
        .map_err(|e| e.to_string())
}

#[test]
fn a_search_space_tunes_declared_parameters_by_name() {
    let e = experiment(
        TASK,
        "lambda = {0.1, 1}, params = { w = {0.5, 8, scale = \"log\"} }",
    )
    .unwrap();
    let dims: Vec<&str> = e
        .spec
        .search_space
        .dims
        .iter()
        .map(|d| d.name.as_str())
        .collect();
    assert_eq!(dims, ["lambda", "w"]);
    assert!(e.spec.search_space.dims[1].is_log());
    let p = hetbo_script::spec::task_params_at(&e.spec.task, &e.spec.search_space, &[0.3, 4.0]);
    assert_eq!(p, vec![0.5, 4.0]);

    let err = experiment(TASK, "lambda = {0.1, 1}, params = { ww = {0.5, 8} }").unwrap_err();
    assert!(
        err.contains("experiments/e.lua:")
            && err.contains(
                "task `w` has no parameter `ww` (did you mean `w`?); its params are k, w"
            ),
        "{err}"
    );
    let no_score = TASK.replace(
        ",\n  score = function(s, a, t) return -(s[1] * s[1]) end }",
        " }",
    );
    let err = experiment(&no_score, "params = { w = {0.5, 8} }").unwrap_err();
    assert!(
        err.contains("tuning `w` changes task `w`'s cost, which is also the episode's return without a `score`"),
        "{err}"
    );
    let err = experiment(TASK, "params = { w = {8, 0.5} }").unwrap_err();
    assert!(
        err.contains("experiments/e.lua:9")
            && err.contains("params.w: need finite lo < hi, got [8, 0.5]"),
        "{err}"
    );
}

#[test]
fn bad_defaults_are_named_with_their_line() {
    let h = crate::common::host();
    for (params, want) in [
        (
            "params = { w = \"two\" }",
            "params.w: the default must be a finite number, got the string \"two\"",
        ),
        (
            "params = { w = 0/0 }",
            "params.w: the default must be a finite number",
        ),
        ("params = { 1, 2 }", "keys are parameter names"),
        (
            "params = 3",
            "expected { name = default, … } (numbers), got a number",
        ),
    ] {
        let src = TASK.replace("params = { w = 2, k = 0.5 }", params);
        let e = h
            .load_task_source(&src, "tasks/w.lua")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tasks/w.lua:2") && e.contains(want),
            "{params}: {e}"
        );
    }
}
