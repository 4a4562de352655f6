//! Runs every `lua` block of docs/scripting.md: plain blocks must load (and a
//! task's cost must evaluate); `lua error` blocks must fail with the message
//! given in their `-- error:` comment (`…` stands for any text).
use std::path::PathBuf;

#[test]
fn doc_examples_run() {
    let doc = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/scripting.md"),
    )
    .unwrap();
    let mut blocks = Vec::new();
    let mut cur: Option<(bool, String)> = None;
    for line in doc.lines() {
        match (&mut cur, line.trim_end()) {
            (None, "```lua") => cur = Some((false, String::new())),
            (None, "```lua error") => cur = Some((true, String::new())),
            (Some(_), "```") => blocks.push(cur.take().unwrap()),
            (Some((_, s)), l) => {
                s.push_str(l);
                s.push('\n');
            }
            _ => {}
        }
    }
    assert!(blocks.len() >= 8, "only {} lua blocks", blocks.len());
    for (i, (fails, src)) in blocks.iter().enumerate() {
        let first = src.lines().next().unwrap_or("");
        let name = first
            .strip_prefix("-- ")
            .and_then(|r| r.split_whitespace().next())
            .filter(|p| p.ends_with(".lua"))
            .map(str::to_string)
            .unwrap_or_else(|| format!("doc_example_{i}.lua"));
        let h = crate::common::host();
        let result: Result<(), hetbo_script::ScriptError> = if src.contains("return experiment{") {
            h.load_experiment_source(src, &name).map(|_| ())
        } else if src.contains("return task{") {
            h.load_task_source(src, &name).and_then(|t| {
                let s = vec![0.1; t.spec().obs_dim];
                let a = vec![0.0; t.spec().action_dim];
                t.cost(&s, &a, 0).map(|_| ())
            })
        } else {
            h.run_source(src, &name).map(|_| ())
        };
        if *fails {
            let want = src
                .lines()
                .find_map(|l| l.trim_start().strip_prefix("-- error: "))
                .unwrap_or_else(|| panic!("block {i} has no `-- error:` line"));
            let got = result
                .expect_err(&format!("block {i} ({name}) should fail"))
                .to_string();
            for part in want.split('…').map(str::trim).filter(|p| !p.is_empty()) {
                assert!(got.contains(part), "block {i}: {got}\n  wanted: {part}");
            }
        } else if let Err(e) = result {
            panic!("block {i} ({name}) failed: {e}");
        }
    }
}
