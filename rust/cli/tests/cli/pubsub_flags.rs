//! The command-line flags `pubsub.toml`'s header comment names are the
//! flags the commands it names accept.

use crate::support::*;

use std::time::Duration;

/// The lines of the header comment (everything before the first table).
fn header() -> Vec<String> {
    read(&repo().join("pubsub.toml"))
        .lines()
        .take_while(|l| !l.starts_with('['))
        .map(str::to_string)
        .collect()
}

fn flags(line: &str) -> Vec<String> {
    line.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(str::to_string)
        .collect()
}

#[test]
fn flags_in_the_pubsub_header_are_the_commands_flags() {
    let mut commands: Vec<String> = Vec::new();
    let mut checked = 0;
    for line in header() {
        let text = line.trim_start_matches('#').trim();
        // `hetbo run, hetbo resume, …:` opens a group of flags.
        if text.starts_with("hetbo ") && text.contains(':') {
            let names = text.split(['(', ':']).next().unwrap_or_default();
            commands = names
                .split(',')
                .filter_map(|c| c.trim().strip_prefix("hetbo "))
                .map(str::to_string)
                .collect();
            // `(and the bridges: --config, …)`: flags of scripts/sim/hbproto/config.py.
            if let Some(b) = text.split("the bridges:").nth(1) {
                let py = read(&repo().join("scripts/sim/hbproto/config.py"));
                for f in flags(b) {
                    assert!(py.contains(&format!("\"{f}\"")), "the bridges take no {f}");
                    checked += 1;
                }
            }
            continue;
        }
        if !text.starts_with("--") {
            continue;
        }
        let f = &flags(text)[0];
        assert!(!commands.is_empty(), "{f} is named for no command: {line}");
        for c in &commands {
            let help = run_within(
                hetbo().args([c.as_str(), "--help"]),
                Duration::from_secs(30),
            );
            assert!(help.status.success(), "hetbo {c} --help: {}", help.stderr);
            assert!(
                help.stdout.contains(&format!("{f} ")),
                "pubsub.toml names `hetbo {c} {f}`, which hetbo {c} does not take:\n{}",
                help.stdout
            );
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} flags found in the header");
}
