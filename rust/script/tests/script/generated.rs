//! Random Lua costs against LuaJIT: a traced program may only give the
//! function's values, or not be traced at all.
//!
//! The generator below writes cost functions from what the tracer records
//! (arithmetic, the math library, closures, numeric strings, clamps, tables
//! made during the call and read with constant keys or loop counters) and
//! from what it must refuse (branches on the state; lookups keyed by t or
//! by a state cell, in tables the cost can reach or in tables it makes
//! during the call, locally, in a constructor keyed by t or in a function
//! it calls; `rawequal`, `next`, comparisons inside `pcall`, costs that
//! write a counter or a global), with calls that give NaN (square
//! roots and logarithms of negatives, `%` and `fmod` by zero, powers of
//! negatives) in either operand of `min` and `max`. Each traced program is
//! evaluated on random states at every step of a horizon and compared
//! with LuaJIT's per-state values: bit for bit, except where the program
//! takes a sine or a cosine (hetbo's, within a few units in the last place
//! of the platform's), to the tolerance of the run-time check.
//!
//! Every cost also takes the task's parameters `p` (declared `params`),
//! read as values, in branches and as table keys. A parameter is an input
//! of the one traced program, so each traced cost is compared again after
//! the parameters move to other values, some of which hit the keys a
//! lookup by `p` would find: a trace that baked a parameter in shows there.

use hetbo_mppi::CostBatch;
use hetbo_script::CostPath;

/// SplitMix64: the generator's only source of randomness.
struct Rng(hetbo_seed::SplitMix64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn pick<'a>(&mut self, xs: &[&'a str]) -> &'a str {
        xs[self.below(xs.len())]
    }
}

/// The horizon every cost is compared over (every t in 0..H).
const H: usize = 7;

/// One generated task: its source, and whether it was built to be refused.
struct Generated {
    src: String,
}

struct Gen<'a> {
    r: &'a mut Rng,
    d: usize,
    u: usize,
    closures: usize,
    /// Inside a closure of x: no s, a or t there.
    closure: bool,
}

impl Gen<'_> {
    fn constant(&mut self) -> String {
        let r = &mut *self.r;
        r.pick(&[
            "0",
            "1",
            "2",
            "-1",
            "0.5",
            "-2.5",
            "3",
            "1e3",
            "1e-3",
            "7",
            "\"2\"",
            "\"0.25\"",
            "2^53",
            "-0",
            "K",
            "params.w[2]",
            "1e300",
        ])
        .to_string()
    }

    fn leaf(&mut self) -> String {
        if self.closure {
            return if self.r.chance(0.6) {
                "x".into()
            } else {
                self.constant()
            };
        }
        match self.r.below(7) {
            0 | 1 => format!("s[{}]", 1 + self.r.below(self.d)),
            2 => format!("a[{}]", 1 + self.r.below(self.u)),
            3 => "t".into(),
            4 => self.r.pick(&["p.pa", "p.pb", "p[\"pa\"]"]).to_string(),
            _ => self.constant(),
        }
    }

    fn expr(&mut self, depth: usize) -> String {
        if depth == 0 || self.r.chance(0.2) {
            return self.leaf();
        }
        let e = |g: &mut Self| g.expr(depth - 1);
        match self.r.below(22) {
            0..=4 => {
                let op = self.r.pick(&["+", "-", "*", "/", "%", "^", "+", "*"]);
                format!("({} {op} {})", e(self), e(self))
            }
            5 => format!("(- {})", e(self)),
            6 | 7 => {
                let f = self.r.pick(&[
                    "abs", "sqrt", "exp", "log", "log10", "sin", "cos", "tan", "asin", "acos",
                    "atan", "sinh", "cosh", "tanh", "floor", "ceil",
                ]);
                format!("math.{f}({})", e(self))
            }
            8 => {
                let f = self.r.pick(&["min", "max"]);
                match self.r.below(3) {
                    0 => format!("math.{f}({})", e(self)),
                    1 => format!("math.{f}({}, {})", e(self), e(self)),
                    _ => format!("math.{f}({}, {}, {})", e(self), e(self), e(self)),
                }
            }
            9 => {
                let f = self.r.pick(&["fmod", "atan2", "pow"]);
                format!("math.{f}({}, {})", e(self), e(self))
            }
            10 => {
                // A clamp, either way round, often around a NaN.
                let x = if self.r.chance(0.5) {
                    self.nan(depth)
                } else {
                    e(self)
                };
                if self.r.chance(0.5) {
                    format!("math.max(-1, math.min(1, {x}))")
                } else {
                    format!("math.min(math.max({x}, 0), 2)")
                }
            }
            11 | 12 => self.nan(depth),
            13 if self.closures > 0 => format!("f{}({})", self.r.below(self.closures), e(self)),
            14 => format!("math.floor({} * 1e17)", e(self)),
            15 if !self.closure && self.r.chance(0.4) => self.lookup(),
            16 if !self.closure => format!(
                "(t {} {})",
                self.r.pick(&["*", "+", "-", "%", "/"]),
                e(self)
            ),
            17 => format!("tonumber({})", e(self)),
            _ => format!(
                "({} {} {})",
                e(self),
                self.r.pick(&["+", "-", "*"]),
                e(self)
            ),
        }
    }

    fn nan(&mut self, depth: usize) -> String {
        let x = self.expr(depth.saturating_sub(1));
        match self.r.below(7) {
            0 => format!("math.sqrt({x} - 2)"),
            1 => format!("math.log({x})"),
            2 => format!("math.acos({x})"),
            3 => format!("({x} % 0)"),
            4 => format!("math.fmod({x}, 0)"),
            5 => format!("(-math.abs({x}) - 1) ^ 0.5"),
            _ => format!("({x} - {x}) / 0"),
        }
    }

    /// A lookup the trace must refuse: keyed by t or by a state cell.
    fn lookup(&mut self) -> String {
        let i = 1 + self.r.below(self.d);
        match self.r.below(14) {
            0 => "(W[t] or 0)".into(),
            1 => "(W[t + 1] or 0.5)".into(),
            2 => "(W[t] ~= nil and 3 or 0)".into(),
            3 => "(type(W[t]) == \"number\" and W[t] or 0)".into(),
            4 => format!("(BLOCKED[cell(s[{i}])] and 1000 or 0)"),
            5 => "(rawget(W, t) or 0)".into(),
            6 => "(select(2, next(W, t)) or 0)".into(),
            7 => "(rawequal(t, 2) and 5 or 0)".into(),
            8 => "(G.w[t] or 1)".into(),
            // Tables made during the call, with keys no probe reaches.
            10 => format!("(({{ [{}] = 3 }})[t] or 0)", H - 1),
            11 => "(mk()[t + 1] or 0.5)".into(),
            12 => format!("(({{ [5] = 2, [-6] = 1 }})[cell(s[{i}])] or 0)"),
            // Keyed by a parameter: W has a value at p.pa's second value.
            9 => "(W[p.pa] or 0.25)".into(),
            13 => "(W[math.floor(p.pb)] or 0)".into(),
            _ => format!("(BLOCKED[math.floor(s[{i}])] and 1000 or 0)"),
        }
    }

    fn statement(&mut self, depth: usize) -> String {
        let i = 1 + self.r.below(self.d);
        match self.r.below(36) {
            0 => format!("    if W[t] then v = v + {} end\n", self.expr(depth)),
            1 => format!("    if s[{i}] > 0.5 then v = v + {} end\n", self.expr(depth)),
            2 => format!("    if t == {} then v = v + 100 end\n", H - 1),
            3 => "    local ok, r = pcall(function() return s[1] > 0 end)\n    if ok and r then v = v + 1 end\n".into(),
            4 => "    n = n + 1\n    v = v + n\n".into(),
            12 => "    params.w[1] = params.w[1] + 1\n    v = v + params.w[1]\n".into(),
            5 => "    counter = (counter or 0) + 1\n".into(),
            6 => {
                let e = self.expr(depth);
                format!("    for j = 1, {} do v = v + s[j] * {e} end\n", self.d)
            }
            7 => format!("    if BLOCKED[cell(s[{i}])] then v = v + 1000 end\n"),
            8 => format!("    v = v + (s[{i}] ~= s[{i}] and 1 or 0)\n"),
            9 => format!("    local ok2, r2 = pcall(function() return {} end)\n    if ok2 then v = v + r2 end\n", self.expr(depth)),
            10 => format!("    last[1] = {}\n", self.expr(depth)),
            // A table made during the call: sparse keys, read by t or by a
            // state cell (refused), or by constants and loop counters (traced).
            11 => format!(
                "    local L = {{}}\n    L[{}] = {}\n    if L[t] then v = v + L[t] end\n",
                H - 1,
                self.expr(depth)
            ),
            13 => format!("    local Bl = {{ [5] = true, [-6] = true }}\n    if Bl[cell(s[{i}])] then v = v + 1000 end\n"),
            14 => format!("    local Tl = {{ [t] = {} }}\n    v = v + (Tl[{}] or 0)\n", self.expr(depth), H - 1),
            15 => format!(
                "    local Ml = setmetatable({{}}, {{ __index = function() return 0.5 end }})\n    Ml[{}] = 4\n    v = v + Ml[t]\n",
                H - 1
            ),
            16 => format!("    local Cl = {{ 1, 2, 3 }}\n    for j = 1, 3 do v = v + Cl[j] * {} end\n", self.expr(depth)),
            17 => format!("    local Pl = {{ {}, {} }}\n    v = v + Pl[1] * Pl[#Pl]\n", self.expr(depth), self.expr(depth)),
            18 => "    local Nl = { w = mk() }\n    v = v + (Nl.w[t] or 0) + (Nl.w[3] or 1)\n".into(),
            // A branch on a parameter, which the second values flip.
            19 => format!("    if p.pa > 1.75 then v = v + {} end\n", self.expr(depth)),
            20 => format!("    v = v + (p.pb < 0 and {} or 2)\n", self.expr(depth)),
            _ => format!("    v = v + {}\n", self.expr(depth)),
        }
    }

    fn task(&mut self) -> Generated {
        let mut src = String::new();
        src.push_str("local K = 1.5\nlocal n = 0\nlocal last = {}\n");
        src.push_str("local params = { w = { 1, 2, 3 } }\n");
        src.push_str(&format!("local W = {{ [2] = 1.5, [{}] = 4 }}\n", H - 1));
        src.push_str("local BLOCKED = { [3] = true, [-2] = true, [12] = true }\n");
        src.push_str("G = { w = { [3] = 2 } }\n");
        src.push_str("local function cell(x) return math.floor(x * 2) end\n");
        src.push_str(&format!(
            "local function mk() return {{ [{}] = 2.5, [3] = 1 }} end\n",
            H
        ));
        self.closures = self.r.below(3);
        for c in 0..self.closures {
            // A closure of x, maybe over an upvalue.
            let body = {
                let mut g = Gen {
                    r: &mut *self.r,
                    d: self.d,
                    u: self.u,
                    closures: c,
                    closure: true,
                };
                g.expr(2)
            };
            src.push_str(&format!(
                "local function f{c}(x) return (x) * K + {} end\n",
                body
            ));
        }
        let depth = 1 + self.r.below(3);
        let mut body = String::from("    local v = 0\n");
        for _ in 0..1 + self.r.below(4) {
            let st = self.statement(depth);
            body.push_str(&st);
        }
        body.push_str("    return v\n");
        src.push_str(&format!(
            "return task{{ name = \"g\", obs_dim = {}, action_dim = {}, action_bounds = {{-2, 2}},\n  params = {{ pa = 1.5, pb = -0.75 }},\n  score = function(s, a, t) return 0 end,\n  cost = function(s, a, t, p)\n{body}  end }}\n",
            self.d, self.u
        ));
        Generated { src }
    }
}

/// States for the comparison: mostly in [−3, 3], some integers, halves,
/// zeros of either sign and large values, where floor, `%` and the
/// clamps have their edges.
fn states(r: &mut Rng, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| match r.below(10) {
            0 => (r.below(9) as f64) - 4.0,
            1 => (r.below(13) as f64) * 0.5 - 3.0,
            2 => [0.0, -0.0, 1e6, -1e6, 1.5e300][r.below(5)],
            _ => r.unit() * 6.0 - 3.0,
        })
        .collect()
}

/// The program's value and LuaJIT's agree: the same bits (either zero for
/// a zero, any NaN for a NaN), or to the run-time check's tolerance where
/// the program takes a sine or a cosine.
fn agree(traced: f64, lua: f64, trig: bool) -> bool {
    if traced.is_nan() && lua.is_nan() {
        return true;
    }
    if traced == lua {
        return true;
    }
    trig && traced.is_finite()
        && lua.is_finite()
        && (traced - lua).abs() <= 1e-9 * lua.abs().max(1.0)
}

#[derive(Default, Debug)]
struct Tally {
    traced: usize,
    /// Traced programs that read a parameter.
    reads_params: usize,
    per_state: usize,
    lua_errors: usize,
}

/// Generates the task of `seed` and compares it; a silent difference is
/// the error, with the source.
fn one(host: &hetbo_script::Host, seed: u64, tally: &mut Tally) -> Result<(), String> {
    let mut r = Rng(hetbo_seed::SplitMix64::new(seed));
    let (d, u) = (1 + r.below(3), 1 + r.below(2));
    let g = Gen {
        r: &mut r,
        d,
        u,
        closures: 0,
        closure: false,
    }
    .task();
    let task = match host.load_task_source(&g.src, &format!("tasks/g{seed}.lua")) {
        Ok(t) => t,
        Err(e) => return Err(format!("seed {seed}: does not load: {e}\n{}", g.src)),
    };
    let CostPath::Traced { .. } = task.cost_path() else {
        tally.per_state += 1;
        return Ok(());
    };
    tally.traced += 1;
    let Some(p) = task.traced_program() else {
        return Err(format!("seed {seed}: traced without a program"));
    };
    tally.reads_params += p.reads_params() as usize;
    let trig = p.ops().iter().any(|op| {
        matches!(
            op,
            hetbo_mppi::expr::Op::Unary(
                hetbo_mppi::expr::Unary::Sin | hetbo_mppi::expr::Unary::Cos,
                _
            )
        )
    });
    let m = 6;
    let obs = states(&mut r, m * H * d);
    let act = states(&mut r, m * H * u);
    let b = CostBatch {
        obs: &obs,
        actions: &act,
        rollouts: m,
        horizon: H,
        obs_dim: d,
        action_dim: u,
    };
    // The declared values (pa, pb sorted by name), then values that flip
    // the branches on p and hit W's keys, traced once for both.
    for values in [[1.5, -0.75], [2.0, 2.5]] {
        task.set_params(&values)
            .map_err(|e| format!("seed {seed}: set_params: {e}"))?;
        let mut lua = vec![0.0; m * H];
        if let Err(e) = task.lua_running_costs(&b, &mut lua) {
            // The function raises an error somewhere: a program that gives a
            // number there would be a silent difference.
            tally.lua_errors += 1;
            return Err(format!(
                "seed {seed}: traced, but LuaJIT raises an error on a state at p = {values:?}: {e}\n{}",
                g.src
            ));
        }
        let mut out = vec![0.0; m * H];
        p.running(&b, &mut out).map_err(|e| e.to_string())?;
        for k in 0..m * H {
            if !agree(out[k], lua[k], trig) {
                return Err(format!(
                    "seed {seed}: the traced program gives {} where LuaJIT gives {} at s = {:?}, a = {:?}, t = {}, p = {values:?}\n{}",
                    out[k],
                    lua[k],
                    &obs[k * d..(k + 1) * d],
                    &act[k * u..(k + 1) * u],
                    k % H,
                    g.src
                ));
            }
        }
    }
    Ok(())
}

/// Seeds that once gave a silent difference, kept as regressions: tables
/// made during the call and keyed by t or a state cell, before the trace
/// guarded them.
const REGRESSIONS: &[u64] = &[22, 24, 54, 57, 82];

#[test]
fn generated_costs_are_luajits_or_stay_per_state() {
    let n: u64 = std::env::var("HETBO_GENERATED_COSTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let mut tally = Tally::default();
    let mut failures = Vec::new();
    let mut host = crate::common::host();
    let seeds = REGRESSIONS.iter().copied().chain(0..n);
    for (i, seed) in seeds.enumerate() {
        if i % 500 == 499 {
            // A fresh Lua state now and then, so memory stays small.
            host = crate::common::host();
        }
        if let Err(e) = one(&host, seed, &mut tally) {
            failures.push(e);
            if failures.len() >= 5 {
                break;
            }
        }
    }
    assert!(failures.is_empty(), "{tally:?}\n{}", failures.join("\n\n"));
    // The corpus exercises both paths.
    let total = tally.traced + tally.per_state;
    assert!(
        tally.traced * 5 >= total && tally.per_state * 5 >= total,
        "{tally:?}"
    );
    // And traced programs that take the parameters as inputs.
    assert!(tally.reads_params * 5 >= tally.traced, "{tally:?}");
    eprintln!("{tally:?}");
}
