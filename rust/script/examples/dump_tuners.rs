//! Prints the tuner configuration of every method of every shipped
//! experiment (scripts/experiments/**.lua) as JSON, the golden file of the
//! script tests' `shipped_experiments_keep_their_tuner_configs`:
//! `cargo run -p hetbo-script --example dump_tuners > rust/script/tests/script/shipped_tuners.json`.
//! A prior's data is given by its row counts, its file relative to the
//! repository.
use std::path::Path;

/// The configuration with a prior's data replaced by its row counts.
fn normalise(v: &mut serde_json::Value, root: &str) {
    match v {
        serde_json::Value::Object(m) => {
            if m.get("kind").and_then(|k| k.as_str()) == Some("prior") {
                for k in ["x", "y"] {
                    let n = m.get(k).and_then(|a| a.as_array()).map_or(0, Vec::len);
                    m.insert(k.into(), n.into());
                }
                if let Some(serde_json::Value::String(s)) = m.get_mut("source") {
                    *s = s.replace(root, "");
                }
            }
            m.values_mut().for_each(|v| normalise(v, root));
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|v| normalise(v, root)),
        _ => {}
    }
}

/// Every shipped experiment's methods, by file under scripts/experiments.
pub fn dump() -> serde_json::Value {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let repo = repo.canonicalize().expect("the repository");
    let root = repo.join("scripts/experiments");
    let mut files = Vec::new();
    for d in [root.clone(), root.join("select")] {
        for e in std::fs::read_dir(&d).expect("scripts/experiments") {
            let p = e.expect("an entry").path();
            // `_…` files are tests' temporary copies, which come and go.
            let temporary = p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('_'));
            if !temporary && p.extension().is_some_and(|x| x == "lua") {
                files.push(p);
            }
        }
    }
    files.sort();
    let mut out = serde_json::Map::new();
    for p in files {
        let rel = p
            .strip_prefix(&root)
            .expect("under root")
            .display()
            .to_string();
        let mut v = match hetbo_script::load_experiment(&p) {
            Ok(e) => serde_json::json!(e
                .spec
                .methods
                .iter()
                // As each runs in the experiment's space: defaults that grow
                // with the dimension (BO's design and kernel) made concrete.
                .map(|m| {
                    let d = e.spec.search_space.dims.len();
                    serde_json::json!({"name": m.name, "tuner": m.tuner.resolved(d)})
                })
                .collect::<Vec<_>>()),
            Err(e) => serde_json::json!({ "error": e.to_string() }),
        };
        normalise(&mut v, &format!("{}/", repo.display()));
        out.insert(rel, v);
    }
    serde_json::Value::Object(out)
}

#[allow(dead_code)] // the script tests include this file for `dump`
fn main() {
    println!("{}", serde_json::to_string_pretty(&dump()).expect("JSON"));
}
