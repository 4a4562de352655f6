//! The tuners a run started with, recorded in its journal header and held
//! to on `hetbo resume`.
//!
//! A tuner's configuration is the experiment's table (or a `--method`
//! preset) with hetbo-opt's defaults filled in. The experiment's hash
//! guards the table, but not the defaults: a newer hetbo may resume a run
//! that an older one started, and a changed default (say `bo{}`'s
//! `input_warp`) would then tune the rest of the run differently from its
//! start, without a word. So the header records each method's full
//! configuration ([`RunSpec::tuners`]), and a resume goes on with it. Only
//! what the journal cannot say is refused: a setting added since the run
//! began (its old behaviour is unknown) or a recorded configuration this
//! hetbo cannot read; `--accept-tuner-change` finishes such a run with this
//! hetbo's configuration, and the journal records that it did.

use crate::error::{Result, RunnerError};
use hetbo_opt::TunerConfig;
use hetbo_report::journal::RunSpec;
use hetbo_script::spec::Method;
use serde_json::Value;
use std::collections::BTreeMap;

/// Each method's configuration in its journalled (serde) form.
pub fn record(methods: &[Method]) -> BTreeMap<String, Value> {
    methods
        .iter()
        .filter_map(|m| Some((m.name.clone(), serde_json::to_value(&m.tuner).ok()?)))
        .collect()
}

/// One place where a recorded configuration and this hetbo's differ.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// The setting, dotted (`input_warp`, `acquisition.kappa`).
    pub path: String,
    /// Its recorded value; `None` where the journal lacks the setting.
    pub then: Option<Value>,
    /// This hetbo's value.
    pub now: Value,
}

/// Where `then` (recorded) and `now` differ. Objects of the same `kind`
/// (or without one) are compared key by key; anything else as a whole.
/// A key only the journal has is not listed: reading it back fails, and
/// that is reported on its own.
pub fn differences(then: &Value, now: &Value) -> Vec<Difference> {
    let mut out = Vec::new();
    walk("", then, now, &mut out);
    out
}

fn walk(path: &str, then: &Value, now: &Value, out: &mut Vec<Difference>) {
    match (then, now) {
        (Value::Object(a), Value::Object(b)) if a.get("kind") == b.get("kind") => {
            for (k, bv) in b {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match a.get(k) {
                    None => out.push(Difference {
                        path: p,
                        then: None,
                        now: bv.clone(),
                    }),
                    Some(av) => walk(&p, av, bv, out),
                }
            }
        }
        _ if then != now => out.push(Difference {
            path: if path.is_empty() {
                "kind".into()
            } else {
                path.into()
            },
            then: Some(then.clone()),
            now: now.clone(),
        }),
        _ => {}
    }
}

fn show(v: &Value) -> String {
    match v {
        Value::String(s) => format!("`{s}`"),
        v => format!("`{v}`"),
    }
}

fn describe(d: &[Difference]) -> String {
    d.iter()
        .map(|d| match &d.then {
            Some(t) => format!("{} ({} then, {} now)", d.path, show(t), show(&d.now)),
            None => format!("{} (not recorded, {} now)", d.path, show(&d.now)),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Sets each of `methods`' tuners to the one the run in `dir` started with
/// (its header's `tuners`), and returns what to tell the user, one line
/// per method that differed. Refuses, naming the settings, where the
/// journal cannot say what the run used, unless `accept_change`.
pub fn reconcile(
    dir: &std::path::Path,
    spec: &RunSpec,
    methods: &mut [Method],
    accept_change: bool,
) -> Result<Vec<String>> {
    let mut notes = Vec::new();
    if spec.tuners.is_empty() {
        notes.push(
            "warning: this run's journal predates recorded tuner configurations, so hetbo cannot hold the rest of the run to the configuration it started with: it goes on with this hetbo's (a default changed since, such as bo{}'s input_warp, applies from here on)"
                .to_string(),
        );
        return Ok(notes);
    }
    let mut refused = Vec::new();
    for m in methods.iter_mut() {
        let now = serde_json::to_value(&m.tuner)
            .map_err(|e| RunnerError::Config(format!("method `{}`: {e}", m.name)))?;
        let Some(then) = spec.tuners.get(&m.name) else {
            refused.push(format!("method `{}` has no recorded configuration", m.name));
            continue;
        };
        let diff = differences(then, &now);
        let unknown: Vec<Difference> = diff.iter().filter(|d| d.then.is_none()).cloned().collect();
        let parsed = serde_json::from_value::<TunerConfig>(then.clone());
        match parsed {
            Ok(cfg) if unknown.is_empty() => {
                if !diff.is_empty() {
                    notes.push(format!(
                        "method `{}`: resumed with the tuner configuration the run started with; this hetbo's would differ in {}",
                        m.name,
                        describe(&diff)
                    ));
                }
                m.tuner = cfg;
            }
            Ok(_) => refused.push(format!(
                "method `{}`'s journal lacks settings this hetbo has added since the run began: {}",
                m.name,
                describe(&unknown)
            )),
            Err(e) => refused.push(format!(
                "method `{}`'s recorded configuration is not one this hetbo can read ({e})",
                m.name
            )),
        }
    }
    if refused.is_empty() {
        return Ok(notes);
    }
    if !accept_change {
        return Err(RunnerError::Replay(format!(
            "cannot resume {} with the tuners it started with: {}. Resume it with the hetbo that started it, or pass --accept-tuner-change to finish it with this hetbo's configuration (the journal records that it did)",
            dir.display(),
            refused.join("; ")
        )));
    }
    for r in refused {
        notes.push(format!(
            "warning: --accept-tuner-change: {r}; the rest of the run uses this hetbo's configuration"
        ));
    }
    Ok(notes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn equal_configurations_have_no_differences() {
        let v = serde_json::to_value(TunerConfig::named("hetero").unwrap()).unwrap();
        assert!(differences(&v, &v).is_empty());
    }

    #[test]
    fn a_changed_value_and_a_missing_setting_are_named() {
        let then =
            json!({"kind": "bo", "warp": "none", "acquisition": {"kind": "ucb", "kappa": 2.0}});
        let now = json!({"kind": "bo", "warp": "none", "input_warp": "auto",
                         "acquisition": {"kind": "ucb", "kappa": 3.0}});
        let d = differences(&then, &now);
        assert_eq!(
            d,
            vec![
                Difference {
                    path: "acquisition.kappa".into(),
                    then: Some(json!(2.0)),
                    now: json!(3.0)
                },
                Difference {
                    path: "input_warp".into(),
                    then: None,
                    now: json!("auto")
                },
            ]
        );
        assert_eq!(
            describe(&d),
            "acquisition.kappa (`2.0` then, `3.0` now), input_warp (not recorded, `auto` now)"
        );
    }

    #[test]
    fn another_kind_differs_as_a_whole() {
        let then = json!({"acquisition": {"kind": "ucb", "kappa": 2.0}});
        let now = json!({"acquisition": {"kind": "log_ei", "xi": 0.0}});
        let d = differences(&then, &now);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].path, "acquisition");
        assert_eq!(
            differences(&json!({"kind": "cmaes"}), &json!({"kind": "bo"}))[0].path,
            "kind"
        );
    }
}
