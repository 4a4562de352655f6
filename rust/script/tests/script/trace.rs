//! Traced task costs: every shipped task's cost becomes a program that Rust
//! evaluates, with LuaJIT's values; what cannot be traced stays per state in
//! LuaJIT and says why, naming the user's line.
use hetbo_mppi::{Cost, CostBatch, FnCost};
use hetbo_script::{CostPath, Task};

fn source(cost: &str) -> String {
    format!(
        "local params = {{ w = {{1, 2, 3}} }}\nreturn task{{ name = \"t\", obs_dim = 2, action_dim = 1, action_bounds = {{-2, 2}},\n  cost = function(s, a, t)\n{cost}\n  end }}\n"
    )
}

fn load(cost: &str) -> Task {
    crate::common::host()
        .load_task_source(&source(cost), "tasks/t.lua")
        .unwrap()
}

fn reason(t: &Task) -> String {
    match t.cost_path() {
        CostPath::PerState { reason } => reason.clone(),
        CostPath::Traced { instructions } => panic!("traced into {instructions} instructions"),
    }
}

/// The batch through the task's Cost against each state through LuaJIT
/// (`Task::cost`, the per-state call), to 10⁻¹²: the independent reference.
pub(crate) fn batch_equals_luajit(t: &Task, m: usize, h: usize) {
    let (no, nu) = (t.spec().obs_dim, t.spec().action_dim);
    let obs = crate::common::pseudo(m * h * no, 5);
    let act = crate::common::pseudo(m * h * nu, 6);
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: no,
        action_dim: nu,
    };
    let mut out = vec![f64::NAN; m * h];
    t.running(&b, &mut out).unwrap();
    for k in 0..m * h {
        let want = t
            .cost(
                &obs[k * no..(k + 1) * no],
                &act[k * nu..(k + 1) * nu],
                k % h,
            )
            .unwrap();
        assert!(
            (out[k] - want).abs() <= 1e-12 * (1.0 + want.abs()),
            "task `{}` element {k}: {} != {want}",
            t.spec().name,
            out[k]
        );
    }
}

#[test]
fn every_shipped_task_cost_is_traced_and_gives_luajits_values() {
    for name in [
        "pendulum",
        "cartpole",
        "acrobot",
        "half_cheetah",
        "reacher",
        "robot_circle",
    ] {
        let t = crate::common::host()
            .load_task(&crate::common::scripts().join(format!("tasks/{name}.lua")))
            .unwrap();
        let CostPath::Traced { instructions } = t.cost_path() else {
            panic!("task `{name}` not traced: {:?}", t.cost_path());
        };
        assert!(*instructions >= 3, "{name}: {instructions}");
        // The first batch goes whole through LuaJIT's check, on this
        // thread; then the program runs on every thread.
        assert!(t.as_sync().is_none(), "{name}: checked first");
        batch_equals_luajit(&t, 13, 7);
        assert!(
            t.as_sync().is_some(),
            "{name}: a traced cost runs on every thread"
        );
        let said = t.describe_cost_path();
        assert!(
            said.contains("traced into") && said.contains(&format!("tasks/{name}.lua:")),
            "{said}"
        );
        batch_equals_luajit(&t, 13, 7);
        // Large enough for MPPI's parallel path.
        batch_equals_luajit(&t, 1024, 10);
    }
}

#[test]
fn the_traced_pendulum_is_its_formula_with_hetbos_cosine() {
    // −(−(50 (cos θ − 1)² + θ̇²) + 4000) in the script's order, cos from
    // hetbo_mppi::trig: the same bits.
    let t = crate::common::host()
        .load_task(&crate::common::scripts().join("tasks/pendulum.lua"))
        .unwrap();
    let (m, h) = (64, 10);
    let obs = crate::common::pseudo(m * h * 2, 7);
    let act = crate::common::pseudo(m * h, 8);
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; m * h];
    t.running(&b, &mut out).unwrap();
    for k in 0..m * h {
        let (th, thd) = (obs[2 * k], obs[2 * k + 1]);
        let c = hetbo_mppi::trig::cos(th) - 1.0;
        let want = -(-(50.0 * c * c + thd * thd) + 4000.0);
        assert_eq!(out[k].to_bits(), want.to_bits(), "element {k}");
    }
}

#[test]
fn mppi_with_a_traced_cost_acts_as_with_the_same_cost_in_rust() {
    let t = crate::common::host()
        .load_task(&crate::common::scripts().join("tasks/pendulum.lua"))
        .unwrap();
    let rust = FnCost(|s: &[f64], _a: &[f64], _t: usize| {
        let c = hetbo_mppi::trig::cos(s[0]) - 1.0;
        -(-(50.0 * c * c + s[1] * s[1]) + 4000.0)
    });
    same_pendulum_actions(&t, &rust, (1024, 100), 3, 5);
}

/// MPPI on the built-in pendulum model at (M, T), one controller per cost
/// with the same seed, stepped along a crude plant from θ = 3: the actions
/// must be the same bits at every step.
fn same_pendulum_actions(
    x: &dyn Cost,
    y: &dyn Cost,
    (m, h): (usize, usize),
    seed: u64,
    steps: usize,
) {
    use hetbo_mppi::{Builtin, ModelDynamics, Mppi, MppiParams};
    let dynamics = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let p = MppiParams::new(0.7, vec![1.5], h, m).with_bounds(vec![-2.0], vec![2.0]);
    let (mut a, mut b) = (
        Mppi::new(p.validate(1).unwrap(), seed),
        Mppi::new(p.validate(1).unwrap(), seed),
    );
    let mut s = [3.0, 0.0];
    for k in 0..steps {
        let ua = a.step(&s, &dynamics, x).unwrap()[0];
        let ub = b.step(&s, &dynamics, y).unwrap()[0];
        assert_eq!(ua.to_bits(), ub.to_bits(), "(M, T) = ({m}, {h}), step {k}");
        s = [s[0] + 0.05 * s[1], s[1] + 0.05 * ua];
    }
}

#[test]
fn what_the_trace_supports_gives_luajits_values() {
    let t = load(
        "    local function sq(x) return x * x end\n\
         \x20   local acc = 0\n\
         \x20   for i = 1, 2 do acc = acc + sq(s[i]) * params.w[i] end\n\
         \x20   local v = math.min(acc, 7, math.abs(s[1]) + 1) + math.max(s[2], -1)\n\
         \x20   v = v + math.sqrt(acc + 1) + math.exp(-acc) + math.log(acc + 2) + math.log10(acc + 3)\n\
         \x20   v = v + math.atan2(s[2], s[1] + 4) + math.fmod(s[1] * 5, 1.5) + (s[2] * 7) % 2\n\
         \x20   v = v + math.floor(s[1] * 3) - math.ceil(s[2]) + math.tanh(a[1]) + s[1] ^ 2 + math.abs(s[2]) ^ 1.5\n\
         \x20   v = v + math.sin(s[1]) * math.cos(s[2]) + math.atan(s[1]) + math.sinh(a[1]) + math.cosh(a[1] / 2)\n\
         \x20   v = v + 0.99 ^ t * s[1] + t / 10 + (type(s[1]) == \"number\" and 1 or 0) + tonumber(s[2])\n\
         \x20   v = v + math.min(s[1]) + math.max(a[1]) + s[2] * \"2\" + \"0.5\" ^ s[1]\n\
         \x20   return -v",
    );
    let CostPath::Traced { .. } = t.cost_path() else {
        panic!("{:?}", t.cost_path())
    };
    batch_equals_luajit(&t, 17, 9);
    // A constant cost and a cost that returns an earlier value.
    let c = load("    return 3");
    assert!(
        matches!(c.cost_path(), CostPath::Traced { .. }),
        "{:?}",
        c.cost_path()
    );
    batch_equals_luajit(&c, 3, 4);
    let e = load("    local x = s[1] * 2\n    local y = x + s[2]\n    return x");
    assert!(
        matches!(e.cost_path(), CostPath::Traced { .. }),
        "{:?}",
        e.cost_path()
    );
    batch_equals_luajit(&e, 3, 4);
}

#[test]
fn what_cannot_be_traced_stays_per_state_and_says_why_where() {
    let cases = [
        (
            "    if s[1] > 0 then return s[1] end\n    return -s[1]",
            "tasks/t.lua:4: compares a state value with <",
        ),
        (
            "    if a[1] == 0 then return 1 end\n    return s[1]",
            "tasks/t.lua:4: compares values with == or ~=",
        ),
        (
            "    return s[1] + math.random()",
            "tasks/t.lua:4: calls math.random",
        ),
        (
            "    return #tostring(s[1])",
            "converts a state value to a string",
        ),
        ("    return s[1] + params.w[t + 1]", "tasks/t.lua:4: "),
        (
            "    local v = 0\n    for i = 1, 5000 do v = v + s[1] end\n    return v",
            "more than 4096 operations",
        ),
        // A tail call leaves no frame of the user's to name.
        ("    return math.log(s[1] + 4, 2)", "math.log with a base"),
    ];
    for (cost, want) in cases {
        let t = load(cost);
        let r = reason(&t);
        assert!(r.contains(want), "{cost}: {r}");
        assert!(t.as_sync().is_none(), "{cost}");
        let said = t.describe_cost_path();
        assert!(
            said.contains("per state in LuaJIT") && said.contains(want),
            "{said}"
        );
    }
    // What the trace cannot see is refused where it happens, naming the
    // construct and the line (not left to probe states to stumble on).
    let header = "local W = { [6] = 100 }\nlocal BLOCKED = { [5] = true }\nlocal n = 0\n";
    let seen = [
        ("    return s[1] * (params.w[t] or 10)", "tasks/t.lua:4: uses a state value as a table key"),
        ("    if W[t] then return 1 end\n    return s[1]", "tasks/t.lua:4: uses a state value as a table key"),
        ("    return s[1] + (W[t] ~= nil and 1 or 0)", "tasks/t.lua:4: uses a state value as a table key"),
        ("    return (type(W[t]) == \"number\" and 1 or 0)", "tasks/t.lua:4: uses a state value as a table key"),
        ("    if BLOCKED[math.floor(s[1] * 2)] then return 1000 end\n    return 0", "tasks/t.lua:4: uses a state value as a table key"),
        ("    return rawget(W, t) or s[1]", "tasks/t.lua:4: uses a state value as a table key (rawget)"),
        ("    return select(2, next(W, t)) or s[1]", "tasks/t.lua:4: uses a state value as a table key (next)"),
        ("    if rawequal(t, 6) then return 5 end\n    return s[1]", "tasks/t.lua:4: calls rawequal on a state value"),
        ("    local ok, big = pcall(function() return s[1] > 0 end)\n    return (ok and big) and 1 or s[1]", "pcall while tracing: tasks/t.lua:4: compares a state value with <"),
        ("    local ok = pcall(function() return 0 < t end)\n    return ok and 1 or s[1]", "an error caught by pcall while tracing"),
        ("    n = n + 1\n    return s[1] + 0 * n", "changes the upvalue `n` of the function at tasks/t.lua:3"),
        ("    counter = (counter or 0) + 1\n    return s[1]", "tasks/t.lua:4: writes the global `counter`"),
        ("    W[1] = s[1]\n    return s[1]", "tasks/t.lua:4: writes `1` of `W`"),
        ("    W[6] = W[6] + 1\n    return s[1]", "changes `6` of `W` during a call"),
        ("    setmetatable(W, nil)\n    return s[1]", "tasks/t.lua:4: sets the metatable of `W`, which outlives the call"),
        ("    setmetatable(s, nil)\n    return s[1]", "tasks/t.lua:4: sets the metatable of `s` or `a`, which outlives the call"),
    ];
    for (cost, want) in seen {
        let src = source(cost).replacen("local params", &format!("{header}local params"), 1);
        let src = src.replace("tasks/t.lua:4", "tasks/t.lua:7");
        let t = crate::common::host()
            .load_task_source(&src, "tasks/t.lua")
            .unwrap();
        let want = want
            .replace("t.lua:4", "t.lua:7")
            .replace("t.lua:3", "t.lua:6");
        let r = reason(&t);
        assert!(r.contains(&want), "{cost}: {r}");
        // What the trace wrote is put back: the per-state path starts where
        // the script left things.
        if !cost.contains("next(") {
            // (next with a key not in W is LuaJIT's own error.)
            batch_equals_luajit(&t, 2, 7);
        }
    }
    // The per-state path still gives the function's values.
    let t = load("    if s[1] > 0 then return s[1] end\n    return -s[1]");
    batch_equals_luajit(&t, 5, 6);
}

#[test]
fn a_table_made_during_the_call_and_keyed_by_the_state_stays_per_state() {
    // Tables the cost (or a function it calls) makes while it runs are not
    // there when the trace guards what the cost can reach; keyed by t or a
    // state cell they would read nil in the trace, for every state. The
    // keys are where no probe state or step goes (t = 6; cells 5 and 25).
    let header = "local function weights() return { [6] = 2 } end\nmath.W = { [6] = 3 }\nlocal Mt = { __index = function() return 0 end }\n";
    let cases = [
        "    local W = {}\n    W[6] = 100\n    if W[t] then return s[1] + W[t] end\n    return s[1]",
        "    local BLOCKED = { [25] = true }\n    if BLOCKED[math.floor(s[1] * 10)] then return 1000 end\n    return s[1]",
        "    return s[1] * ((function() return { [6] = 5 } end)()[t] or 1)",
        "    return s[1] * (weights()[t] or 1)",
        "    local D = setmetatable({}, Mt)\n    D[6] = 3\n    return s[1] + D[t]",
        "    local D = setmetatable({}, { __index = { [5] = 1 } })\n    return s[1] + (D[math.floor(s[2] * 2)] or 0)",
        "    local N = { w = { [6] = 2 } }\n    return s[1] * (N.w[t] or 1)",
        "    local T = { [t] = 1 }\n    return s[1] + (T[6] or 0)",
        "    local T = {}\n    T[t + 1] = 1\n    return s[1] + #T",
        "    return s[1] + (math.W[t] or 0)",
        "    s[t] = 7\n    return s[1]",
        "    return s[1] + (getmetatable(s)[t] or 0)",
    ];
    for cost in cases {
        let src = source(cost).replacen("local params", &format!("{header}local params"), 1);
        let t = crate::common::host()
            .load_task_source(&src, "tasks/t.lua")
            .unwrap();
        let r = reason(&t);
        // The line of the lookup: the cost starts at line 7.
        let line = 7 + cost
            .lines()
            .position(|l| l.contains("[t") || l.contains("[math") || l.contains("#T"))
            .unwrap();
        let want = format!("tasks/t.lua:{line}: uses a state value as a table key");
        assert!(r.contains(&want), "{cost}: {r}, want {want}");
        let said = t.describe_cost_path();
        assert!(
            said.contains("per state in LuaJIT") && said.contains(&want),
            "{said}"
        );
        // The per-state path gives the function's values, and the guards
        // are gone: `getmetatable` and new keys are the script's again.
        batch_equals_luajit(&t, 2, 7);
    }
    // Where the table is made and where it is read apart, with the line of
    // the read.
    let apart = [
        ("    local v = 0\n    for i = 1, 3 do\n      local w = { [i * 2] = i }\n      v = v + (w[t] or 0)\n    end\n    return v + s[1]", 10),
        ("    local function get(T, k) return T[k] end\n    return get({ [6] = 1 }, t) or s[1]", 7),
        ("    return (load(\"return { [6] = 1 }\")())[t] or s[1]", 7),
        ("    local function pack(...) return { ... } end\n    return pack(1, 2, 3, 4, 5, 6)[t] or s[1]", 8),
        ("    local T = setmetatable({}, { __index = function(tt, k) return rawget(tt, k) end })\n    return (T[t] or 0) + s[1]", 8),
        // A module required during the call is no table the trace reached
        // (required once before, so that the call gets the cached table).
        ("    return s[1] + (require(\"tasks.pendulum\")[t] or 0)", 8),
    ];
    for (cost, line) in apart {
        let (what, before) = if cost.contains("require") {
            (
                "calls require during the call",
                "local warm = require(\"tasks.pendulum\")\n",
            )
        } else {
            ("uses a state value as a table key", "")
        };
        let src =
            source(cost).replacen("local params", &format!("{before}{header}local params"), 1);
        let t = crate::common::host()
            .load_task_source(&src, "tasks/t.lua")
            .unwrap();
        let r = reason(&t);
        let want = format!("tasks/t.lua:{line}: {what}");
        assert!(r.contains(&want), "{cost}: {r}, want {want}");
        batch_equals_luajit(&t, 2, 7);
    }
    // A table made during the call and read with constant keys, or with
    // plain numbers, stays traced.
    let traced = [
        "    local w = { 1, 2 }\n    local v = 0\n    for i = 1, 2 do v = v + w[i] * s[i] end\n    return v",
        "    local p = { s[1], s[2] }\n    return p[1] * p[2] + #p",
        "    local D = setmetatable({}, Mt)\n    D.x = 2\n    return s[1] * D.x + D.y + (rawequal(getmetatable(D), Mt) and 1 or 100)",
        "    local q = { k = s[1] }\n    q.k = q.k * 2\n    return q.k + weights()[6]",
        "    local P = setmetatable({}, { __metatable = \"locked\" })\n    return s[1] + (getmetatable(P) == \"locked\" and 1 or 100)",
    ];
    for cost in traced {
        let src = source(cost).replacen("local params", &format!("{header}local params"), 1);
        let t = crate::common::host()
            .load_task_source(&src, "tasks/t.lua")
            .unwrap();
        assert!(
            matches!(t.cost_path(), CostPath::Traced { .. }),
            "{cost}: {:?}",
            t.cost_path()
        );
        batch_equals_luajit(&t, 3, 7);
        assert!(t.cost_check().switched.is_none(), "{cost}");
    }
}

#[test]
fn every_task_in_scripts_tasks_is_traced() {
    // Whatever is added there: the shipped costs keep the fast path.
    let dir = crate::common::scripts().join("tasks");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let temporary = p
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('_'));
        if temporary || p.extension().is_none_or(|x| x != "lua") {
            continue;
        }
        let t = crate::common::host().load_task(&p).unwrap();
        assert!(
            matches!(t.cost_path(), CostPath::Traced { .. }),
            "{}: {}",
            p.display(),
            t.describe_cost_path()
        );
        batch_equals_luajit(&t, 5, 7);
        n += 1;
    }
    assert!(n >= 6, "{n} tasks in {}", dir.display());
}

#[test]
fn the_check_period_keeps_the_checks_share_at_two_percent() {
    use hetbo_script::{check_period, CHECK_EVERY_MAX, CHECK_ROWS, CHECK_SHARE};
    // The share as check_period's doc counts it, written out again.
    let share = |m: usize, h: usize, terminal: bool, every: usize| {
        let (mf, hf) = (m as f64, h as f64);
        let rows = CHECK_ROWS.min(m) as f64;
        let last = if terminal { mf } else { 0.0 };
        let calls = rows + if terminal { 1.0 } else { 0.0 };
        let step = mf * hf + last;
        (2.0 * step + 4.0 * (rows * hf + last) + 300.0 * calls) / (every as f64 * step)
    };
    for m in [1, 2, 7, 32, 64, 256, 1024, 4096, 100_000] {
        for h in [1, 5, 20, 100, 1000] {
            for terminal in [false, true] {
                let k = check_period(m, h, terminal);
                assert!(
                    (1..=CHECK_EVERY_MAX).contains(&k),
                    "{m} {h} {terminal}: {k}"
                );
                if k < CHECK_EVERY_MAX {
                    assert!(
                        share(m, h, terminal, k) <= CHECK_SHARE,
                        "{m} {h} {terminal}: {k}"
                    );
                }
                // The fewest steps that do: one fewer is over the share.
                assert!(
                    share(m, h, terminal, k - 1) > CHECK_SHARE || k == 1,
                    "{m} {h} {terminal}: {k}"
                );
            }
        }
    }
    // The pendulum of the benchmarks: 1024 rollouts of 100 steps.
    assert_eq!(check_period(1024, 100, false), 101);
    assert_eq!(check_period(64, 20, false), 130);
    // A tiny batch is still checked every CHECK_EVERY_MAX steps.
    assert_eq!(check_period(1, 1, true), CHECK_EVERY_MAX);
}

#[test]
fn a_traced_cost_reports_a_bad_value_as_the_per_state_path_does() {
    let t = load("    return math.log(s[1] + 3)");
    assert!(
        matches!(t.cost_path(), CostPath::Traced { .. }),
        "{:?}",
        t.cost_path()
    );
    let (m, h) = (4, 5);
    let mut obs = vec![0.5; m * h * 2];
    obs[2 * 13] = -4.0; // rollout 2, step 3
    let act = vec![0.0; m * h];
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; m * h];
    let e = t.running(&b, &mut out).unwrap_err().to_string();
    assert!(
        e.contains("tasks/t.lua:3: in function `cost`: returned NaN, expected a finite number (at s = {-4, 0.5}, a = {0}, t = 3; its traced program, and LuaJIT gives the same)"),
        "{e}"
    );
    // Checked once: later batches are the program's alone, and say so.
    let e = t.running(&b, &mut out).unwrap_err().to_string();
    assert!(
        e.contains("returned NaN, expected a finite number (at s = {-4, 0.5}, a = {0}, t = 3; its traced program)"),
        "{e}"
    );
    // The per-state path names itself.
    let src = source("    return math.log(s[1] + 3)").replace(
        "action_bounds = {-2, 2},",
        "action_bounds = {-2, 2}, trace = false,",
    );
    let p = crate::common::host()
        .load_task_source(&src, "tasks/t.lua")
        .unwrap();
    let e = p.running(&b, &mut out).unwrap_err().to_string();
    assert!(
        e.contains("returned NaN, expected a finite number (at s = {-4, 0.5}, a = {0}, t = 3; per state in LuaJIT)"),
        "{e}"
    );
    // A wrong batch shape is the task's own error.
    let b = CostBatch { obs_dim: 3, ..b };
    let e = t.running(&b, &mut out).unwrap_err().to_string();
    assert!(
        e.contains("task `t`: batch observation length: expected 2, got 3"),
        "{e}"
    );
}

#[test]
fn trace_false_keeps_the_per_state_path() {
    let src = source("    return s[1]").replace(
        "action_bounds = {-2, 2},",
        "action_bounds = {-2, 2}, trace = false,",
    );
    let t = crate::common::host()
        .load_task_source(&src, "tasks/t.lua")
        .unwrap();
    assert_eq!(reason(&t), "`trace = false` in its task{…}");
    batch_equals_luajit(&t, 3, 3);
    let bad = source("    return s[1]").replace(
        "action_bounds = {-2, 2},",
        "action_bounds = {-2, 2}, trace = 1,",
    );
    let e = crate::common::host()
        .load_task_source(&bad, "tasks/t.lua")
        .unwrap_err()
        .to_string();
    assert!(e.contains("trace"), "{e}");
}

/// A cost that MPPI must evaluate state by state: the traced cost without
/// the pass that adds it up inside the rollout.
struct Unfused<'a>(&'a (dyn Cost + Sync));

impl Cost for Unfused<'_> {
    fn running(&self, b: &CostBatch<'_>, out: &mut [f64]) -> Result<(), hetbo_mppi::BoxError> {
        self.0.running(b, out)
    }
    fn terminal(
        &self,
        last: &[f64],
        obs_dim: usize,
        out: &mut [f64],
    ) -> Result<(), hetbo_mppi::BoxError> {
        self.0.terminal(last, obs_dim, out)
    }
    fn as_sync(&self) -> Option<&(dyn Cost + Sync)> {
        Some(self)
    }
}

#[test]
fn a_traced_cost_added_up_in_the_rollout_gives_the_actions_of_the_per_state_sums() {
    // The state, the action, the step index, a power (a scalar-only
    // function in the lanes) and a terminal cost.
    let src = source(
        "    return 10 * (1 - math.cos(s[1])) + 0.1 * s[2]^2 + 0.01 * a[1] * a[1] + 0.001 * t",
    )
    .replace(
        "  end }",
        "  end, terminal = function(s) return 5 * s[2] * s[2] end }",
    );
    let t = crate::common::host()
        .load_task_source(&src, "tasks/t.lua")
        .unwrap();
    assert!(
        matches!(t.cost_path(), CostPath::Traced { .. }),
        "{:?}",
        t.cost_path()
    );
    // Past the first batch's check, so that the program is there to wrap.
    batch_equals_luajit(&t, 3, 5);
    t.terminal(&[0.5, 0.5], 2, &mut [0.0]).unwrap();
    let unfused = Unfused(t.as_sync().unwrap());
    assert!(t.as_sync().unwrap().row_cost().is_some() && unfused.row_cost().is_none());
    // Rollout counts with every lane group and scalar leftovers.
    for mh in [(300, 30), (37, 12), (3, 5)] {
        same_pendulum_actions(&t, &unfused, mh, 5, 4);
    }
}

#[test]
fn a_bad_value_in_the_fused_pass_names_the_state() {
    use hetbo_mppi::{Builtin, ModelDynamics, Mppi, MppiParams};
    let t = load("    return math.log(s[1] + 3)");
    let dynamics = ModelDynamics(Builtin::from_name("pendulum").unwrap());
    let p = MppiParams::new(0.7, vec![1.5], 10, 64).with_bounds(vec![-2.0], vec![2.0]);
    let mut mppi = Mppi::new(p.validate(1).unwrap(), 1);
    let e = mppi
        .step(&[-3.5, 0.0], &dynamics, &t)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("tasks/t.lua:3: in function `cost`: returned NaN, expected a finite number (at s = {-3."),
        "{e}"
    );
}

fn batch(m: usize, h: usize, obs: Vec<f64>) -> (Vec<f64>, Vec<f64>, usize, usize) {
    let act = vec![0.25; m * h];
    (obs, act, m, h)
}

/// A cost that reads an upvalue which the task's `done` changes: the trace
/// records the value it had, and only the run-time check can see that
/// LuaJIT's function now computes something else (costs must be pure; this
/// one depends on a call of another function).
fn drifting(cost: &str, trace: bool) -> Task {
    let src = format!(
        "local scale = 1\nreturn task{{ name = \"t\", obs_dim = 2, action_dim = 1, action_bounds = {{-2, 2}}, trace = {trace},\n  cost = function(s, a, t)\n{cost}\n  end,\n  done = function(s) scale = 2 return false end }}\n"
    );
    crate::common::host()
        .load_task_source(&src, "tasks/t.lua")
        .unwrap()
}

#[test]
fn a_difference_found_on_the_first_batch_switches_to_the_per_state_path() {
    let t = drifting("    return s[1] * scale", true);
    assert!(
        matches!(t.cost_path(), CostPath::Traced { .. }),
        "{:?}",
        t.cost_path()
    );
    assert!(!t.done(&[0.0, 0.0]).unwrap());
    let _ = hetbo_script::take_cost_switches();
    let (m, h) = (4, 7);
    let (obs, act, ..) = batch(m, h, crate::common::pseudo(m * h * 2, 3));
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; m * h];
    t.running(&b, &mut out).unwrap();
    for k in 0..m * h {
        let want = t
            .cost(&obs[2 * k..2 * k + 2], &act[k..k + 1], k % h)
            .unwrap();
        assert_eq!(out[k].to_bits(), want.to_bits(), "element {k}");
        assert_eq!(want, 2.0 * obs[2 * k]);
    }
    let r = reason(&t);
    assert!(
        r.contains("its traced program gave")
            && r.contains("where LuaJIT gives")
            && r.contains("t = 0"),
        "{r}"
    );
    let check = t.cost_check();
    let said = check.switched.clone().expect("switched");
    assert!(
        said.contains("tasks/t.lua:3") && said.contains("per-state path"),
        "{said}"
    );
    assert_eq!(t.describe_cost_path(), said);
    assert!(hetbo_script::take_cost_switches().contains(&said));
    assert!(t.as_sync().is_none());
    batch_equals_luajit(&t, 3, 7);
}

#[test]
fn mppi_with_a_switched_cost_acts_as_with_the_per_state_copy() {
    let cost = "    return (s[1] - 3) ^ 2 * scale + 0.1 * a[1] * a[1]";
    let t = drifting(cost, true);
    assert!(matches!(t.cost_path(), CostPath::Traced { .. }));
    let per_state = drifting(cost, false);
    for x in [&t, &per_state] {
        x.done(&[0.0, 0.0]).unwrap();
    }
    same_pendulum_actions(&t, &per_state, (64, 7), 11, 4);
    assert!(t.cost_check().switched.is_some());
}

#[test]
fn a_difference_found_by_a_later_sampled_check_switches() {
    let t = drifting("    return s[1] * scale", true);
    assert!(matches!(t.cost_path(), CostPath::Traced { .. }));
    let (m, h) = (64, 20);
    let obs: Vec<f64> = crate::common::pseudo(m * h * 2, 4);
    let act = vec![0.0; m * h];
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; m * h];
    assert!(t.as_sync().is_none());
    t.running(&b, &mut out).unwrap();
    assert_eq!(t.cost_check().checks, 1);
    assert_eq!(t.cost_check().states, (m * h) as u64);
    // The period is the one for the batch's shape.
    let every = t.cost_check().every;
    assert_eq!(every, hetbo_script::check_period(m, h, false));
    assert!(
        every > 1 && every < hetbo_script::CHECK_EVERY_MAX,
        "{every}"
    );
    // The function changes after the first check.
    t.done(&[0.0, 0.0]).unwrap();
    // MPPI's steps: the program on every thread, then one checked batch.
    for _ in 1..every {
        assert!(t.as_sync().is_some());
    }
    assert!(t.as_sync().is_none());
    t.running(&b, &mut out).unwrap();
    for k in 0..m * h {
        assert_eq!(out[k], 2.0 * obs[2 * k], "element {k}");
    }
    let r = reason(&t);
    assert!(
        r.contains("its traced program gave")
            && r.contains("where LuaJIT gives")
            && r.contains("t = 0")
            && r.contains("(check 1 of the run)"),
        "{r}"
    );
    assert_eq!(t.cost_check().checks, 1);
}

#[test]
fn a_traced_cost_that_agrees_is_checked_and_stays_traced() {
    let t = load("    return s[1] * s[2] + a[1]");
    let (m, h) = (16, 6);
    let obs = crate::common::pseudo(m * h * 2, 9);
    let act = crate::common::pseudo(m * h, 10);
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: h,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut out = vec![0.0; m * h];
    for round in 0..3 {
        while t.as_sync().is_some() {}
        t.running(&b, &mut out).unwrap();
        let c = t.cost_check();
        assert_eq!(c.checks, round + 1);
        assert!(c.switched.is_none());
    }
    // Whole first batch, then CHECK_ROWS rollouts at every step.
    assert_eq!(
        t.cost_check().states,
        (m * h + 2 * hetbo_script::CHECK_ROWS * h) as u64
    );
    assert!(matches!(t.cost_path(), CostPath::Traced { .. }));
}

#[test]
fn min_and_max_with_nan_are_luajits_in_either_position() {
    // LuaJIT's math.min(x, y) is x < y ? x : y (minsd), interpreted and
    // compiled alike: NaN on the right is the value, on the left it is not.
    let t = load("    return math.min(s[1], s[2]) + 10 * math.max(s[1], s[2])");
    let p = t.traced_program().expect("traced");
    let nan = f64::NAN;
    let pairs = [(1.0, nan), (nan, 1.0), (0.0, -0.0), (-0.0, 0.0), (nan, nan)];
    // Enough states for LuaJIT to compile the batch loop and the cost.
    let m = 400;
    let obs: Vec<f64> = (0..m)
        .flat_map(|k| {
            let (x, y) = pairs[k % pairs.len()];
            [x, y]
        })
        .collect();
    let act = vec![0.0; m];
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: 1,
        obs_dim: 2,
        action_dim: 1,
    };
    let mut lua = vec![0.0; m];
    t.lua_running_costs(&b, &mut lua).unwrap();
    for k in 0..m {
        let (x, y) = pairs[k % pairs.len()];
        let min = if x < y { x } else { y };
        let max = if x > y { x } else { y };
        let want = min + 10.0 * max;
        let got = p.eval(&[x, y], &[0.0], 0).unwrap();
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        assert!(
            same(lua[k], want),
            "LuaJIT at ({x}, {y}): {} != {want}",
            lua[k]
        );
        assert!(same(got, want), "program at ({x}, {y}): {got} != {want}");
        // One state at a time, as the interpreter first runs it.
        let one = t.cost(&[x, y], &[0.0], 0);
        if want.is_finite() {
            assert!(same(one.unwrap(), want), "({x}, {y})");
        }
    }
}

#[test]
fn a_state_indexed_out_of_range_names_the_index_and_the_size() {
    let want = "s[3] does not exist: the state has 2 entries, s[1] to s[2]";
    let t = load("    return s[3] * 2");
    let r = reason(&t);
    assert!(r.contains(&format!("tasks/t.lua:4: {want}")), "{r}");
    let e = t.cost(&[1.0, 2.0], &[0.0], 0).unwrap_err().to_string();
    assert!(
        e.contains(&format!("tasks/t.lua:4: in function `cost`: {want}")),
        "{e}"
    );
    let b = CostBatch {
        obs: &[1.0, 2.0],
        actions: &[0.0],
        rollouts: 1,
        horizon: 1,
        obs_dim: 2,
        action_dim: 1,
    };
    let e = t.running(&b, &mut [0.0]).unwrap_err().to_string();
    assert!(e.contains(want), "{e}");
    let t = load("    return a[2] + s[0]");
    let r = reason(&t);
    assert!(
        r.contains("a[2] does not exist: the action has 1 entry, a[1] to a[1]"),
        "{r}"
    );
    let e = t.cost(&[1.0, 2.0], &[0.0], 0).unwrap_err().to_string();
    assert!(e.contains("a[2] does not exist"), "{e}");
}

#[test]
fn an_endless_loop_is_the_instruction_limit_on_either_path() {
    let t = load("    while true do end\n    return s[1]");
    let t0 = std::time::Instant::now();
    let r = reason(&t);
    let traced_s = t0.elapsed().as_secs_f64();
    assert!(
        r.contains("the trace ran more than 100000 loop iterations"),
        "{r}"
    );
    let b = CostBatch {
        obs: &[1.0, 2.0],
        actions: &[0.0],
        rollouts: 1,
        horizon: 1,
        obs_dim: 2,
        action_dim: 1,
    };
    let t1 = std::time::Instant::now();
    let e = t.running(&b, &mut [0.0]).unwrap_err().to_string();
    assert!(
        e.contains("tasks/t.lua:4") && e.contains("instruction limit exceeded"),
        "{e}"
    );
    eprintln!(
        "endless loop: trace given up in {traced_s:.3} s, the per-state error in {:.3} s",
        t1.elapsed().as_secs_f64()
    );
}
