//! Lists the registered plant kinds: every `src/plants/*.rs` that declares
//! `pub const KIND: PlantKind` becomes `pub mod NAME;` in `plants` and an
//! entry of `plants::KINDS`, so a new kind is one file (rust/runner/src/plants/mod.rs).

use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let dir = Path::new("src/plants");
    // A new file in the directory changes the directory's mtime.
    println!("cargo:rerun-if-changed=src/plants");
    let mut names = Vec::new();
    let entries = std::fs::read_dir(dir).expect("src/plants is readable");
    for entry in entries {
        let path = entry.expect("src/plants entry").path();
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default();
        if path.extension().and_then(|e| e.to_str()) != Some("rs") || stem == "mod" {
            continue;
        }
        println!("cargo:rerun-if-changed={}", path.display());
        let text = std::fs::read_to_string(&path).expect("a plant file is readable");
        // The declaration itself, at the start of a line (not a comment about it).
        if text
            .lines()
            .any(|l| l.starts_with("pub const KIND: PlantKind"))
        {
            names.push((
                stem.to_string(),
                path.canonicalize().expect("canonical path"),
            ));
        }
    }
    names.sort();
    let mut out = String::new();
    for (name, path) in &names {
        writeln!(
            out,
            "#[path = {:?}]\npub mod {name};",
            path.display().to_string()
        )
        .ok();
    }
    writeln!(out, "/// Every registered plant kind, by file name.").ok();
    writeln!(out, "pub const KINDS: &[&PlantKind] = &[").ok();
    for (name, _) in &names {
        writeln!(out, "    &{name}::KIND,").ok();
    }
    writeln!(out, "];").ok();
    let dest = Path::new(&std::env::var("OUT_DIR").expect("OUT_DIR")).join("plant_kinds.rs");
    std::fs::write(dest, out).expect("write plant_kinds.rs");
}
