//! A run on a built-in plant with a built-in rollout model needs no network:
//! it opens no Zenoh session at all. One test in its own binary, so that no
//! other test opens a session in this process meanwhile.

use hetbo_runner::app::{self, RunOptions};
use hetbo_runner::progress::Mode;
use hetbo_runner::RunKind;
use std::path::Path;

#[test]
fn a_builtin_run_opens_no_zenoh_session() {
    let exp = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/experiments/pendulum.lua");
    let dir = tempfile::tempdir().expect("tempdir");
    let o = RunOptions {
        experiment: exp,
        methods: vec!["random".into()],
        seeds: Some(1),
        iterations: Some(2),
        episodes: Some(2),
        out: Some(dir.path().join("run")),
        workers: Some(2),
        batch: 1,
        progress: Some(Mode::Quiet),
        ..Default::default()
    };
    let r = app::run(&o, RunKind::Run).expect("the run");
    assert_eq!(r.ran, 4);
    assert_eq!(
        hetbo_link::sessions_opened(),
        0,
        "a builtin plant and model must be stepped without Zenoh"
    );
    // The counter does count: the session a zenoh{…} plant would open.
    let cfg = hetbo_link::LinkConfig::load(None)
        .and_then(|c| c.with_endpoints(hetbo_link::Role::Runtime, &[], &[]))
        .expect("config");
    let _s = hetbo_link::open_session(&cfg, hetbo_link::Role::Runtime).expect("session");
    assert_eq!(hetbo_link::sessions_opened(), 1);
}
