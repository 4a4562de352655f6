//! The sandbox refuses every forbidden facility with a clear error, and the
//! memory and loop limits stop runaway scripts.
use hetbo_script::{Host, Limits, ScriptError};

fn refused(src: &str, needle: &str) {
    let h = crate::common::host();
    let e = h.run_source(src, "sandbox_test.lua").expect_err(src);
    let msg = e.to_string();
    assert!(msg.contains(needle), "{src}: {msg}");
    assert!(
        msg.contains("sandbox_test.lua:1"),
        "{src}: no location in {msg}"
    );
}

#[test]
fn forbidden_globals() {
    for name in [
        "io",
        "ffi",
        "debug",
        "jit",
        "package",
        "dofile",
        "loadfile",
        "loadstring",
        "setfenv",
        "getfenv",
        "collectgarbage",
        "newproxy",
        "module",
    ] {
        refused(
            &format!("local x = {name}"),
            &format!("`{name}` is not available in hetbo scripts (sandbox)"),
        );
    }
}

#[test]
fn forbidden_calls() {
    refused("os.execute('true')", "`os.execute` is not available");
    refused("os.exit(1)", "`os.exit` is not available");
    refused("os.remove('/tmp/x')", "`os.remove` is not available");
    refused("os.getenv('HOME')", "`os.getenv` is not available");
    refused("io.open('/etc/passwd')", "`io` is not available");
    refused(
        "package.loadlib('libc.so.6', 'system')",
        "`package` is not available",
    );
}

#[test]
fn string_dump_is_gone_and_bytecode_is_refused() {
    let h = crate::common::host();
    let v = h.run_source("return string.dump == nil", "t.lua").unwrap();
    assert_eq!(v, mlua::Value::Boolean(true));
    let e = h
        .run_source("local f = load('\\27LJ\\2 rest')", "t.lua")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("binary (bytecode) chunks are not allowed") && e.contains("t.lua:1"),
        "{e}"
    );
    let e = h
        .run_source("local f = load('return 1', 'x', 'b')", "t.lua")
        .unwrap_err()
        .to_string();
    assert!(e.contains("only mode \"t\""), "{e}");
    // Text chunks load, in the sandbox.
    let v = h
        .run_source("return load('return io')()", "t.lua")
        .unwrap_err()
        .to_string();
    assert!(v.contains("`io` is not available"), "{v}");
    let v = h
        .run_source("return load('return 1 + 2')()", "t.lua")
        .unwrap();
    assert_eq!(v, mlua::Value::Number(3.0));
}

#[test]
fn string_metatable_is_locked() {
    let h = crate::common::host();
    assert_eq!(
        h.run_source("return getmetatable('')", "t.lua").unwrap(),
        mlua::Value::Boolean(false)
    );
}

#[test]
fn require_resolves_under_scripts_only() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("tasks")).unwrap();
    std::fs::write(dir.path().join("tasks/m.lua"), "return { answer = 42 }").unwrap();
    std::fs::write(dir.path().join("outside.lua"), "return 1").unwrap();
    let h = Host::new(dir.path().join("tasks")).unwrap();
    assert!(h.run_source("return require('m').answer", "r.lua").is_ok());
    for (m, needle) in [
        ("../outside", "dot-separated identifiers"),
        ("/etc/passwd", "dot-separated identifiers"),
        ("nope", "no file"),
    ] {
        let e = h
            .run_source(&format!("local m = require('{m}')"), "r.lua")
            .unwrap_err();
        assert!(matches!(e, ScriptError::Require { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains(needle) && msg.contains("r.lua:1"), "{msg}");
    }
}

#[test]
fn memory_limit_stops_a_hog() {
    let h = Host::with_limits(
        crate::common::scripts(),
        Limits {
            memory_bytes: 32 << 20,
            loop_iterations: 1e9 as u64,
        },
    )
    .unwrap();
    let e = h
        .run_source(
            "local t = {}\nfor i = 1, 1e8 do t[i] = string.rep('x', 100) .. i end",
            "hog.lua",
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("memory limit exceeded"), "{e}");
    // Stopped at the line that grows, before the allocator's hard limit.
    assert!(e.starts_with("hog.lua:2: in function `main chunk`"), "{e}");
    assert!(e.contains("of its 32 MiB limit"), "{e}");
    // Memory held in a task's cost is found at its line too.
    let task = "local held = {}\nreturn task{ name = \"t\", obs_dim = 1, action_dim = 1, action_bounds = {-1, 1},\n  cost = function(s)\n    for i = 1, 1e8 do held[#held + 1] = string.rep('y', 200) .. i end\n    return 0\n  end }\n";
    let t = h.load_task_source(task, "tasks/hog.lua").unwrap();
    let e = t.cost(&[0.0], &[0.0], 0).unwrap_err().to_string();
    assert!(
        e.starts_with("tasks/hog.lua:4: in function `cost`: memory limit exceeded"),
        "{e}"
    );
}

/// One allocation past the limit fails inside the allocator, where Lua
/// knows no line: the error names the script and says why there is no line.
#[test]
fn memory_limit_in_one_allocation_says_why_no_line_is_known() {
    let h = Host::with_limits(
        crate::common::scripts(),
        Limits {
            memory_bytes: 32 << 20,
            loop_iterations: 1e9 as u64,
        },
    )
    .unwrap();
    let e = h
        .run_source(
            "local n = 64 * 1024 * 1024\nlocal s = string.rep('x', n)\nreturn #s",
            "big.lua",
        )
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("big.lua: in function `main chunk`: memory limit exceeded"),
        "{e}"
    );
    assert!(e.contains("Lua reports no line"), "{e}");
    assert!(!e.contains(":?"), "{e}");
}

#[test]
fn loop_limit_stops_loops_of_every_kind() {
    let h = Host::with_limits(
        crate::common::scripts(),
        Limits {
            memory_bytes: 64 << 20,
            loop_iterations: 100_000,
        },
    )
    .unwrap();
    for (src, line) in [
        ("local x = 0\nwhile true do x = x + 1 end", 2),
        ("local x = 0\n\nrepeat x = x + 1 until false", 3),
        ("for i = 1, math.huge do end", 1),
        ("local x = 0\n::top:: x = x + 1\ngoto top", 3),
        ("local function f(n) return f(n + 1) end\nreturn f(0)", 1),
    ] {
        let e = h.run_source(src, "spin.lua").unwrap_err().to_string();
        assert!(e.contains("instruction limit exceeded"), "{src}: {e}");
        assert!(e.contains(&format!("spin.lua:{line}")), "{src}: {e}");
    }
    // A long but finite loop within the budget is fine.
    assert!(h
        .run_source(
            "local s = 0 for i = 1, 50000 do s = s + i end return s",
            "ok.lua"
        )
        .is_ok());
}
