//! Tuner tables are read into hetbo-opt's configuration by serde: a Lua
//! table and the same settings written as JSON give one configuration,
//! unknown keys are suggested from the configuration's own fields, and a
//! bad value is named with its key and line.
use hetbo_opt::{BoConfig, CmaEsConfig, TunerConfig};
use hetbo_script::ScriptError;

/// An experiment around `tuner`, the tuner starting on line 5.
fn experiment(tuner: &str) -> String {
    format!(
        "return experiment{{ task = require(\"tasks.pendulum\"), plant = builtin(\"pendulum\"),\n mppi = mppi{{ horizon = 5, rollouts = 5 }},\n search_space = {{ lambda = {{0.1, 1}}, sigma = {{0.1, 1}} }},\n iterations = 2, episodes = 1, steps = 10,\n tuner = {tuner} }}\n"
    )
}

fn load(tuner: &str) -> Result<TunerConfig, ScriptError> {
    crate::common::host()
        .load_experiment_source(&experiment(tuner), "experiments/e.lua")
        .map(|e| e.spec.methods[0].tuner.clone())
}

/// The JSON of each pair is written by hand from the serde schema of
/// hetbo-opt (its field and variant names), the Lua as users write it.
#[test]
fn lua_tables_and_their_json_are_one_config() {
    for (lua, json) in [
        ("bo{}", r#"{"kind": "bo"}"#),
        (
            "bo{ init = 7, kernel = \"rq\", warp = \"none\", refit = false,\n noise_learning = \"means\", acquisition = ei(0.1),\n noise = poly(4, \"total\"), fit = \"two_stage\", gp_restarts = 2 }",
            r#"{"kind": "bo", "n_init": 7, "kernel": "rq", "warp": "none", "refit": false,
                "noise_learning": "means", "acquisition": {"kind": "log_ei", "xi": 0.1},
                "noise": {"kind": "poly", "degree": 4, "total": true},
                "fit": {"kind": "two_stage"}, "gp_restarts": 2}"#,
        ),
        (
            "bo{ noise = homo(), acquisition = ucb(2), fit = \"map\",\n priors = { lengthscale = lognormal(-1, 0.5) } }",
            r#"{"kind": "bo", "noise": {"kind": "homo"}, "acquisition": {"kind": "ucb", "kappa": 2},
                "fit": {"kind": "map", "by_name": [["lengthscale", -1, 0.5]]}}"#,
        ),
        (
            "bo{ noise = kernel_features{ centres = 3, kernel = \"se\", lengthscale = 0.25 } }",
            r#"{"kind": "bo", "noise": {"kind": "kernel", "per_dim": 3, "lengthscale": 0.25}}"#,
        ),
        (
            "bo{ preset = \"paper\", init = 3 }",
            r#"{"kind": "bo", "warp": "none", "input_warp": "none", "kernel": "se", "n_init": 3}"#,
        ),
        (
            "cmaes{ sigma0 = 0.2, popsize = 2 }",
            r#"{"kind": "cmaes", "sigma0": 0.2, "population": 2}"#,
        ),
        ("cmaes{}", r#"{"kind": "cmaes"}"#),
        ("grid{ points = 7 }", r#"{"kind": "grid", "points": [7]}"#),
        ("grid{ points = {4, 6} }", r#"{"kind": "grid", "points": [4, 6]}"#),
        ("random{}", r#"{"kind": "random"}"#),
    ] {
        let want: TunerConfig = serde_json::from_str(json).expect(json);
        let got = load(lua).unwrap_or_else(|e| panic!("{lua}: {e}"));
        assert_eq!(got, want, "{lua}");
    }
}

/// One default per setting, hetbo-opt's: an empty table is the
/// configuration's `Default`.
#[test]
fn empty_tables_are_hetbo_opts_defaults() {
    assert_eq!(load("bo{}").unwrap(), TunerConfig::Bo(BoConfig::default()));
    assert_eq!(
        load("cmaes{}").unwrap(),
        TunerConfig::Cmaes(CmaEsConfig::default())
    );
    assert_eq!(
        load("bo{ preset = \"homo\" }").unwrap(),
        TunerConfig::named("homo").unwrap()
    );
}

/// The suggestion comes from the configuration's fields: `gp_restarts`
/// and `max_fit_points` are settings no script spelt before they were
/// read by serde.
#[test]
fn unknown_tuner_keys_are_suggested_from_the_schema() {
    for (tuner, key, hint) in [
        ("bo{\n  inti = 3 }", "inti", "init"),
        ("bo{\n  gp_restart = 3 }", "gp_restart", "gp_restarts"),
        (
            "bo{\n  max_fit_point = 30 }",
            "max_fit_point",
            "max_fit_points",
        ),
        ("cmaes{\n  popsiz = 4 }", "popsiz", "popsize"),
        ("grid{\n  point = 4 }", "point", "points"),
    ] {
        let e = load(tuner).expect_err(tuner);
        let s = e.to_string();
        assert!(
            matches!(&e, ScriptError::Config { location, .. } if location == "experiments/e.lua:6"),
            "{s}"
        );
        assert!(
            s.contains(&format!("unknown key `{key}`"))
                && s.contains(&format!("did you mean `{hint}`?")),
            "{s}"
        );
    }
}

/// A wrong value is reported at its own key's line, with the key.
#[test]
fn bad_tuner_values_name_their_key_and_line() {
    for (tuner, context, what) in [
        (
            "bo{ refit = true,\n  kernel = \"matern\" }",
            "bo{…}.kernel",
            "unknown variant `matern`, expected one of `auto`, `se`, `se_ard`, `rq`",
        ),
        (
            "bo{ refit = true,\n  init = \"five\" }",
            "bo{…}.init",
            "invalid type: string \"five\", expected usize",
        ),
        (
            "bo{ kernel = \"se\",\n  fit = \"mpa\" }",
            "bo{…}.fit",
            "unknown variant `mpa`, expected one of `ml`, `two_stage`, `map`",
        ),
        (
            "cmaes{ sigma0 = 0.3,\n  popsize = 1.5 }",
            "cmaes{…}.popsize",
            "invalid type: floating point `1.5`",
        ),
        (
            "cmaes{ popsize = 4,\n  sigma0 = -1 }",
            "cmaes{…}.sigma0",
            "must be a finite number > 0, got -1",
        ),
        ("grid{ }", "grid{…}.points", "is required"),
    ] {
        let s = load(tuner).expect_err(tuner).to_string();
        let line = if tuner.contains('\n') { 6 } else { 5 };
        assert!(
            s.starts_with(&format!("experiments/e.lua:{line}: in {context}: ")) && s.contains(what),
            "{tuner}: {s}"
        );
    }
}

/// Counts that hetbo-opt's check refuses are refused at load time, at
/// the constructor when the key is written under another name.
#[test]
fn counts_are_checked_at_load_time() {
    let s = load("bo{ init = 0 }").unwrap_err().to_string();
    assert!(
        s.starts_with("experiments/e.lua:5: in bo{…}.n_init: must be at least 1, got 0"),
        "{s}"
    );
    let s = load("grid{ points = 1 }").unwrap_err().to_string();
    assert!(
        s.contains("grid{…}.points: must be at least 2, got 1"),
        "{s}"
    );
    let s = load("bo{ preset = \"cmaes\" }").unwrap_err().to_string();
    assert!(
        s.contains("bo{…}.preset: `cmaes` is not a named bo{…} configuration (named: default, hetero, homo, paper)"),
        "{s}"
    );
    let s = load("bo{ seed = 3 }").unwrap_err().to_string();
    assert!(s.contains("unknown key `seed`"), "{s}");
}

/// A Lua φ(x) travels with its method's configuration: the handle in the
/// configuration finds it, in the method and in any copy of its
/// configuration (what `--method hetero` runs).
#[test]
fn a_lua_feature_map_is_found_by_its_configs_handle() {
    use hetbo_gp::FeatureMap;
    let src =
        experiment("bo{ name = \"mine\", noise = function(x) return { x[1], 2 * x[2] } end }")
            .replace(
                "tuner = bo{",
                "methods = { cmaes{}, bo{ noise = homo() }, bo{",
            )
            .replace("end } }", "end } } }");
    let e = crate::common::host()
        .load_experiment_source(&src, "experiments/e.lua")
        .unwrap_or_else(|e| panic!("{src}: {e}"));
    let m = &e.spec.methods[2];
    assert_eq!(m.name, "mine");
    let copy = m.tuner.clone();
    let h = copy.custom_map().expect("a handle");
    let f = e.feature_map(h).expect("the map");
    let mut out = [0.0; 2];
    f.eval(&[0.25, 0.5], &mut out).unwrap();
    assert_eq!(out, [0.25, 1.0]);
    assert!(e.spec.methods[..2]
        .iter()
        .all(|m| m.tuner.custom_map().is_none()));
}

#[path = "../../examples/dump_tuners.rs"]
mod dump_tuners;

/// Every shipped experiment reads into the configurations it had before
/// tuner tables went through serde: `shipped_tuners.json` was written by
/// `examples/dump_tuners.rs` against the hand-written reader serde
/// replaced (commit a41b434), so the same scripts run the same tuners.
#[test]
fn shipped_experiments_keep_their_tuner_configs() {
    let want: serde_json::Value =
        serde_json::from_str(include_str!("shipped_tuners.json")).expect("the golden file");
    let got = dump_tuners::dump();
    let (want, got) = (want.as_object().unwrap(), got.as_object().unwrap());
    // Experiments added since the golden file was written (the risk
    // experiments, which the old reader could not read) only add keys.
    for file in want.keys() {
        assert!(got.contains_key(file), "{file} is no longer shipped");
    }
    assert!(want.len() >= 16, "{} experiments", want.len());
    for (file, w) in want {
        if let Err(at) = holds(w, &got[file], file.clone()) {
            panic!(
                "{at}: the golden file has {w}, the reader gives {}",
                got[file]
            );
        }
    }
}

/// Every key and value of `want` is in `got`, recursively. A tuner option
/// added since the golden file was written adds a key (its default) and
/// leaves every recorded one as it was, so it needs no new golden file.
fn holds(want: &serde_json::Value, got: &serde_json::Value, at: String) -> Result<(), String> {
    use serde_json::Value::{Array, Object};
    match (want, got) {
        (Object(w), Object(g)) => w.iter().try_for_each(|(k, v)| match g.get(k) {
            Some(gv) => holds(v, gv, format!("{at}.{k}")),
            None => Err(format!("{at}.{k} is missing")),
        }),
        (Array(w), Array(g)) if w.len() == g.len() => w
            .iter()
            .zip(g)
            .enumerate()
            .try_for_each(|(i, (a, b))| holds(a, b, format!("{at}[{i}]"))),
        (w, g) if w == g => Ok(()),
        _ => Err(at),
    }
}

#[test]
fn the_golden_comparison_ignores_new_keys_only() {
    let w = serde_json::json!({"a": 1, "b": [{"c": 2}]});
    assert!(holds(
        &w,
        &serde_json::json!({"a": 1, "b": [{"c": 2, "new": 0}], "d": 3}),
        "x".into()
    )
    .is_ok());
    assert_eq!(
        holds(
            &w,
            &serde_json::json!({"a": 1, "b": [{"c": 3}]}),
            "x".into()
        ),
        Err("x.b[0].c".into())
    );
    assert_eq!(
        holds(&w, &serde_json::json!({"b": [{"c": 2}]}), "x".into()),
        Err("x.a is missing".into())
    );
    assert!(holds(&w, &serde_json::json!({"a": 1, "b": []}), "x".into()).is_err());
}
