//! Every committed script passes `check_script`.
mod common;

#[test]
fn all_experiments_and_tasks_check() {
    for dir in ["experiments", "tasks"] {
        let mut n = 0;
        for e in std::fs::read_dir(common::scripts().join(dir)).unwrap() {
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
