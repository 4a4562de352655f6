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
