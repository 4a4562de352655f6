-- hetbo trusted prelude. Runs with the full LuaJIT library (ffi, debug, jit)
-- and hands user scripts only a sandboxed environment. Nothing here is
-- reachable from user code except the functions placed into the sandbox.
local ffi, debug, jit = require("ffi"), require("debug"), require("jit")
local type, pairs, ipairs, select, error, tostring, setmetatable, rawget, collectgarbage =
  type, pairs, ipairs, select, error, tostring, setmetatable, rawget, collectgarbage
local string, math, table = string, math, table
local inf = math.huge

local P = {}

-- Loop-iteration budget per call: ctr[0] counts, ctr[1] is the limit.
-- Memory: ctr[2] counts down the ticks to the next memory check, ctr[3] is
-- the soft memory limit in bytes (0: none), ctr[4] the host's limit.
-- Doubles, not int64, so that the interpreter never boxes them.
local ctr = ffi.new("double[5]")
ctr[1] = 1e7
function P.set_loop_limit(n) ctr[1] = n end

-- Ticks between two memory checks.
local MEMORY_CHECK_TICKS = 4096
ctr[2] = MEMORY_CHECK_TICKS
-- A state past 7/8 of the host's memory limit stops with an error at the
-- user's line; the limit itself is enforced by the allocator, and an
-- allocation that fails there has no line (Lua calls no handler for it).
function P.set_memory_limit(bytes)
  ctr[3] = bytes * 7 / 8
  ctr[4] = bytes
end

-- While a cost is traced (interpreted, under a debug hook) the budget is
-- much lower: a trace that runs this long is given up and the cost stays
-- per state, where the full budget is spent at compiled speed. So an
-- endless loop is the same error, as quickly, on either path.
local TRACE_BUDGET = 100000
local tracing_budget = false
local function over_budget()
  if tracing_budget then
    error(string.format("the trace ran more than %d loop iterations (a long or endless loop;"
      .. " the per-state path applies the full limit)", TRACE_BUDGET), 0)
  end
  error(string.format("instruction limit exceeded: more than %.0f loop iterations in one call"
    .. " (an infinite loop?)", ctr[1]), 3)
end
local function check_memory()
  ctr[2] = MEMORY_CHECK_TICKS
  local soft = ctr[3]
  if soft <= 0 or collectgarbage("count") * 1024 <= soft then return end
  collectgarbage("collect")
  local used = collectgarbage("count") * 1024
  if used > soft then
    error(string.format("memory limit exceeded: the script holds %.1f MiB, more than 7/8 of"
      .. " its %.0f MiB limit", used / 1048576, ctr[4] / 1048576), 3)
  end
end
-- Called at the top of every loop body of user code (inserted by the host).
local function tick()
  local c = ctr[0] + 1
  ctr[0] = c
  if c > ctr[1] then over_budget() end
  local m = ctr[2] - 1
  ctr[2] = m
  if m <= 0 then check_memory() end
end

-- Where a constructor was called from: file and line of the user's call.
local function caller(level)
  local info = debug.getinfo(level + 1, "Sl")
  if not info then return "?", 0 end
  local src = info.source or "?"
  if src:sub(1, 1) == "@" then src = src:sub(2) end
  return src, info.currentline or 0
end

-- Constructor metadata, keyed weakly by the table a constructor returned.
local meta = setmetatable({}, { __mode = "k" })
function P.meta(t)
  local m = meta[t]
  if m then return m.kind, m.file, m.line end
  return nil
end

-- While a cost is traced, a table made by the prelude for the user (a
-- positional constructor's) is watched like the user's own new tables.
local made_while_tracing = nil

local function tagged(kind, t, level)
  if type(t) ~= "table" then
    error(string.format("%s{…} expects a table of settings, got %s", kind, type(t)), level + 1)
  end
  local file, line = caller(level + 1)
  meta[t] = { kind = kind, file = file, line = line }
  return t
end

-- The constructors' names, from the host (host.rs TABLE_CTORS and
-- POSITIONAL_CTORS): table constructors, and positional ones with the keys
-- their arguments become.
local TABLE_CTORS, POSITIONAL_CTORS = ...

-- Table constructors: name{ key = value, … }.
local ctors = {}
for _, k in ipairs(TABLE_CTORS) do
  ctors[k] = function(t)
    if t == nil then t = {} end
    local r = tagged(k, t, 2) -- not a tail call: `caller` counts frames
    return r
  end
end
-- Call constructors with positional arguments.
local function positional(kind, names)
  return function(...)
    local n = select("#", ...)
    if n > #names then
      error(string.format("%s(…) takes at most %d argument(s), got %d", kind, #names, n), 2)
    end
    local t = { __args = n }
    for i = 1, n do t[names[i]] = (select(i, ...)) end
    if made_while_tracing then made_while_tracing(t) end
    local r = tagged(kind, t, 2) -- not a tail call: `caller` counts frames
    return r
  end
end
for k, names in pairs(POSITIONAL_CTORS) do ctors[k] = positional(k, names) end

-- The sandbox: what user scripts see. Libraries are copied so that a user
-- script cannot change what the prelude (or another script) uses.
local function copy(t, drop)
  local c = {}
  for k, v in pairs(t) do
    if not (drop and drop[k]) then c[k] = v end
  end
  return c
end

local forbidden = {
  io = true, ffi = true, debug = true, jit = true, package = true, dofile = true,
  loadfile = true, loadstring = true, setfenv = true, getfenv = true, collectgarbage = true,
  newproxy = true, module = true,
}

local base = {
  assert = assert, error = error, ipairs = ipairs, next = next, pairs = pairs,
  pcall = pcall, select = select, tonumber = tonumber, tostring = tostring, type = type,
  unpack = unpack, xpcall = xpcall, rawequal = rawequal, rawget = rawget, rawset = rawset,
  setmetatable = setmetatable, getmetatable = getmetatable,
  math = copy(math), table = copy(table),
  string = copy(string, { dump = true }),
  bit = copy(require("bit")),
  os = { time = os.time, clock = os.clock, date = os.date },
  _VERSION = _VERSION,
}
for k, v in pairs(ctors) do base[k] = v end

-- Tracing. A per-state cost called once on symbolic values records the
-- arithmetic it does as a straight-line program (hetbo_mppi::expr::Program),
-- which Rust then evaluates over MPPI's batches on every thread. What such
-- a program cannot express stops the trace with the reason and the user's
-- line: a comparison or a branch on a state value, a string operation on
-- one, a call whose result is not a function of (s, a, t). The cost then
-- stays in the per-state loop below (make_running).
--
-- Instructions are four numbers each: kind, then its operands (indices of
-- earlier instructions, from 0) or its value; the codes below are the
-- orders of hetbo_mppi::expr::Unary::ALL and Binary::ALL, from 1.
local K_OBS, K_ACT, K_TIME, K_CONST, K_UN, K_BIN, K_PARAM = 1, 2, 3, 4, 5, 6, 7
local UN = { neg = 1, abs = 2, sqrt = 3, exp = 4, log = 5, log10 = 6, sin = 7, cos = 8,
  tan = 9, asin = 10, acos = 11, atan = 12, sinh = 13, cosh = 14, tanh = 15, floor = 16,
  ceil = 17 }
local BIN = { add = 1, sub = 2, mul = 3, div = 4, pow = 5, mod = 6, min = 7, max = 8,
  atan2 = 9, fmod = 10 }
local MAX_TRACE = 4096
local getmetatable, tonumber = getmetatable, tonumber
local Sym, ID = {}, {}
local prog = nil -- the instructions while a trace runs
-- `type` first: LuaJIT compiles it to a type check that a number passes at
-- once, where getmetatable of a number would stop the compiled trace.
local function is_sym(x)
  return type(x) == "table" and getmetatable(x) == Sym
end

local function emit(kind, p1, p2, p3)
  if not prog then
    error("a state value kept from a traced call was used after it", 3)
  end
  local n = #prog
  if n >= 4 * MAX_TRACE then
    error(string.format("more than %d operations (a loop unrolled by the trace?)", MAX_TRACE), 0)
  end
  prog[n + 1], prog[n + 2], prog[n + 3], prog[n + 4] = kind, p1, p2 or 0, p3 or 0
  return setmetatable({ [ID] = n / 4 }, Sym)
end
-- What the trace saw that the user's code could have swallowed (a refusal
-- caught by pcall, say): the first one, with its file:line. A trace with
-- one fails, whatever the function returned.
local failure = nil
local function where(level)
  local info = debug.getinfo(level + 1, "Sl")
  if not info then return "?:0" end
  local src = info.source or "?"
  if src:sub(1, 1) == "@" then src = src:sub(2) end
  return string.format("%s:%d", src, info.currentline or 0)
end
-- Stops the trace: `level` 1 is the caller of the function calling fail.
local function fail(msg, level)
  local full = where(level + 2) .. ": " .. msg
  failure = failure or full
  error(full, 0)
end
local KEY_REFUSED = "uses a state value as a table key: a traced cost cannot look values up by the state"

-- The instruction of an operand; `level` 1 is the caller of the function
-- calling operand (the user's code for a metamethod or a wrapper). A
-- numeric string is a number, as in Lua's arithmetic.
local function operand(x, what, level)
  if getmetatable(x) == Sym then return x[ID] end
  local tx = type(x)
  if tx == "number" then return emit(K_CONST, x)[ID] end
  if tx == "string" then
    local n = tonumber(x)
    if n then return emit(K_CONST, n)[ID] end
  end
  error(string.format("%s of a state value and a %s", what, tx), (level or 1) + 2)
end
local function binop(code, what)
  return function(x, y) return emit(K_BIN, code, operand(x, what), operand(y, what)) end
end
Sym.__add, Sym.__sub = binop(BIN.add, "+"), binop(BIN.sub, "-")
Sym.__mul, Sym.__div = binop(BIN.mul, "*"), binop(BIN.div, "/")
Sym.__pow, Sym.__mod = binop(BIN.pow, "^"), binop(BIN.mod, "%")
Sym.__unm = function(x) return emit(K_UN, UN.neg, x[ID]) end
local function refuse(what)
  return function() fail(what .. ": a traced cost cannot branch on the state", 1) end
end
Sym.__lt = refuse("compares a state value with <, <=, > or >=")
Sym.__le = Sym.__lt
Sym.__eq = refuse("compares state values with == or ~=")
Sym.__concat = refuse("joins a state value to a string")
Sym.__len = refuse("takes the length of a state value")
Sym.__call = refuse("calls a state value")
Sym.__index = refuse("indexes a state value")
Sym.__newindex = Sym.__index
Sym.__tostring = refuse("converts a state value to a string")
Sym.__metatable = Sym

-- The sandbox's math functions record an instruction when given a state
-- value, and are the library's functions otherwise.
local smath = base.math
for name, code in pairs(UN) do
  local f = math[name]
  if f and name ~= "log" then
    smath[name] = function(x)
      if is_sym(x) then return emit(K_UN, code, x[ID]) end
      return f(x)
    end
  end
end
do
  local log = math.log
  smath.log = function(x, b)
    if is_sym(x) or is_sym(b) then
      if b ~= nil then fail("math.log with a base is not traced", 1) end
      return emit(K_UN, UN.log, x[ID])
    end
    if b == nil then return log(x) end
    return log(x, b)
  end
end
for name, code in pairs({ pow = BIN.pow, fmod = BIN.fmod, atan2 = BIN.atan2 }) do
  local f = math[name]
  if f then
    local what = "math." .. name
    smath[name] = function(x, y)
      if is_sym(x) or is_sym(y) then
        return emit(K_BIN, code, operand(x, what), operand(y, what))
      end
      return f(x, y)
    end
  end
end
-- min and max fold left to right as LuaJIT does: min(x, y) is
-- x < y ? x : y (so a NaN on the right wins, one on the left loses), and
-- one argument is itself.
for name, code in pairs({ min = BIN.min, max = BIN.max }) do
  local f = math[name]
  local what = "math." .. name
  local function fold(n, ...)
    local acc = (...)
    if n == 1 then return acc end
    acc = emit(K_BIN, code, operand(acc, what, 2), operand((select(2, ...)), what, 2))
    for i = 3, n do
      acc = emit(K_BIN, code, acc[ID], operand((select(i, ...)), what, 2))
    end
    return acc
  end
  smath[name] = function(...)
    local n = select("#", ...)
    if n == 2 then
      local x, y = ...
      if is_sym(x) or is_sym(y) then
        return emit(K_BIN, code, operand(x, what), operand(y, what))
      end
      return f(x, y)
    end
    for i = 1, n do
      if is_sym((select(i, ...))) then return fold(n, ...) end
    end
    return f(...)
  end
end
-- Calls whose value is not a function of their arguments.
local function not_while_tracing(what, f)
  return function(...)
    if prog then fail(what .. ": a traced cost must be a function of (s, a, t) alone", 1) end
    return f(...)
  end
end
smath.random = not_while_tracing("calls math.random", math.random)
smath.randomseed = not_while_tracing("calls math.randomseed", math.randomseed)
base.os.clock = not_while_tracing("calls os.clock", os.clock)
base.os.time = not_while_tracing("calls os.time", os.time)
base.os.date = not_while_tracing("calls os.date", os.date)
-- A state value is a number to the script.
base.type = function(x)
  if is_sym(x) then return "number" end
  return type(x)
end
base.tonumber = function(x, b)
  if b == nil then
    if is_sym(x) then return x end
    return tonumber(x)
  end
  return tonumber(x, b)
end
-- What sees a state value as the table it is, not as a number.
do
  local rawequal_, rawset_, next_ = rawequal, rawset, next
  local key = "uses a state value as a table key"
  local why = ": a traced cost cannot look values up by the state"
  base.rawequal = function(x, y)
    if is_sym(x) or is_sym(y) then
      fail("calls rawequal on a state value: a traced cost cannot branch on the state", 1)
    end
    return rawequal_(x, y)
  end
  base.rawget = function(t, k)
    if is_sym(k) then fail(key .. " (rawget)" .. why, 1) end
    return rawget(t, k)
  end
  base.rawset = function(t, k, v)
    if is_sym(k) then fail(key .. " (rawset)" .. why, 1) end
    return rawset_(t, k, v)
  end
  base.next = function(t, k)
    if is_sym(k) then fail(key .. " (next)" .. why, 1) end
    return next_(t, k)
  end
  -- An error caught while tracing (a refused comparison, LuaJIT's own
  -- "attempt to compare number with table") means the trace did not see
  -- what the function does: it fails, naming the error.
  local pcall_, xpcall_ = pcall, xpcall
  local function caught(ok, ...)
    if not ok and prog then
      -- LuaJIT compares a number with a table without asking the metatable.
      local why = tostring((...)):gsub("attempt to compare %a+ with %a+",
        "compares a state value with <, <=, > or >=: a traced cost cannot branch on the state")
      failure = failure or ("an error caught by pcall while tracing: " .. why)
    end
    return ok, ...
  end
  base.pcall = function(f, ...)
    if not prog then return pcall_(f, ...) end
    return caught(pcall_(f, ...))
  end
  base.xpcall = function(f, h)
    if not prog then return xpcall_(f, h) end
    return caught(xpcall_(f, h))
  end
end

-- `==` and `~=` on a state value and a number give false without a
-- metamethod, so a branch on them would be traced silently one way. The
-- trace refuses any function it ran that compares with them: the opcodes of
-- LuaJIT 2.1 (ISEQV, ISNEV, ISEQN, ISNEN), checked here on functions
-- compiled for the purpose.
local jutil = require("jit.util")
local funcbc, funcinfo, band = jutil.funcbc, jutil.funcinfo, require("bit").band
local EQ = { [4] = true, [5] = true, [8] = true, [9] = true }
local function first_eq(f)
  local pc = 0
  while true do
    local ins = funcbc(f, pc)
    if not ins then return nil end
    if EQ[band(ins, 0xff)] then return pc end
    pc = pc + 1
  end
end
local eq_checked = first_eq(function(x, y) if x == y then return 1 end return 2 end) ~= nil
  and first_eq(function(x) if x == 1 then return 1 end return 2 end) ~= nil
  and first_eq(function(x, y) if x < y then return 1 end return 2 end) == nil

-- s[k] and a[k] out of range are errors that name the index and the size,
-- on both paths (Lua would give nil, and an error about arithmetic on it).
local function index_error(letter, what, n)
  return {
    __index = function(_, k)
      -- s[t] is an entry of s for some t: the trace cannot say which.
      if prog and is_sym(k) then fail(KEY_REFUSED, 1) end
      local key
      if is_sym(k) then key = "a state value"
      elseif type(k) == "string" then key = string.format("%q", k)
      else key = tostring(k) end
      error(string.format("%s[%s] does not exist: the %s has %d entr%s, %s[1] to %s[%d]",
        letter, key, what, n, n == 1 and "y" or "ies", letter, letter, n), 2)
    end,
  }
end
local index_mts = {}
local function index_mt(letter, n)
  local k = letter .. n
  local mt = index_mts[k]
  if not mt then
    mt = index_error(letter, letter == "s" and "state" or "action", n)
    index_mts[k] = mt
  end
  return mt
end
P.index_mt = index_mt

-- The trace's own s and a: a state value written as a key (`s[t] = x`) is
-- refused, since LuaJIT writes one of the entries there.
local trace_mts = {}
local function trace_index_mt(letter, n)
  local k = letter .. n
  local mt = trace_mts[k]
  if not mt then
    mt = {
      __index = index_mt(letter, n).__index,
      __newindex = function(t, key, v)
        if is_sym(key) then fail(KEY_REFUSED, 1) end
        rawset(t, key, v)
      end,
    }
    trace_mts[k] = mt
  end
  return mt
end

-- What a cost can reach before it is called: the tables and Lua functions
-- behind its upvalues and globals, the sandbox's libraries and what a
-- script hung on them (`math.W = {…}`), not the prelude's own. During the
-- trace each table gets a guard that refuses a state value as a key and a
-- write to a new key; before and after, their contents and the functions'
-- upvalues are compared, so that a cost that writes anything that outlives
-- the call (a counter, a cache, a global) falls back, and what the trace
-- wrote is put back.
-- The real globals are the prelude's and LuaJIT's (its library functions
-- written in Lua, such as table.remove, have them as environment).
local skip_reach = { [base] = true, [P] = true, [Sym] = true, [meta] = true, [_G] = true }
local libs = {}
for k, v in pairs(base) do
  if type(v) == "table" then libs[k] = v end
end
local rawnext = next
-- Functions the walk need not enter: what the libraries hold when the
-- prelude starts (LuaJIT's, some written in Lua) and the prelude's own.
local plain_fn = setmetatable({}, { __mode = "k" })
for _, lib in pairs(libs) do
  for _, v in pairs(lib) do
    if type(v) == "function" then plain_fn[v] = true end
  end
end
local function reach_from(fn, skip)
  local r = { tables = {}, funcs = {}, names = {}, envs = {}, snap = {}, ups = {}, mts = {} }
  local seen = {}
  local walk
  local function add(v, name)
    seen[v] = true
    r.tables[#r.tables + 1] = v
    r.names[v] = name
    local copy = {}
    for k, x in rawnext, v do
      copy[k] = x
      local kn = type(k) == "string" and (name .. "." .. k) or (name .. "[" .. tostring(k) .. "]")
      walk(k, name .. " (a key)")
      walk(x, kn)
    end
    r.snap[v] = copy
    local mt = debug.getmetatable(v)
    if mt then walk(mt, "the metatable of " .. name) end
  end
  walk = function(v, name)
    local tv = type(v)
    if tv == "table" then
      if seen[v] or skip_reach[v] or skip[v] or debug.getmetatable(v) == Sym then return end
      add(v, name)
    elseif tv == "function" then
      if seen[v] or plain_fn[v] then return end
      seen[v] = true
      local info = debug.getinfo(v, "S")
      if info.what == "C" or info.source:sub(1, 6) == "=hetbo" then
        plain_fn[v] = true
        return
      end
      r.funcs[#r.funcs + 1] = v
      local ups, i = {}, 1
      while true do
        local un, x = debug.getupvalue(v, i)
        if not un then break end
        ups[i] = x
        walk(x, "`" .. un .. "`")
        i = i + 1
      end
      r.ups[v] = ups
      local env = getfenv(v)
      if type(env) == "table" and not seen[env] then
        r.envs[env] = true
        walk(env, "the globals")
      end
    end
  end
  walk(fn, "the cost")
  for k, lib in pairs(libs) do
    if not seen[lib] then add(lib, "`" .. k .. "`") end
  end
  return r
end
local function same(x, y)
  return rawequal(x, y) or (x ~= x and y ~= y)
end
local function slot(r, t, k)
  local ks = type(k) == "string" and k or tostring(k)
  if r.envs[t] then return string.format("the global `%s`", ks) end
  return string.format("`%s` of %s", ks, r.names[t] or "a table")
end
local function guard(r)
  for _, t in ipairs(r.tables) do
    local old = debug.getmetatable(t)
    r.mts[t] = old or false
    local mt = {}
    if old then for k, v in rawnext, old do mt[k] = v end end
    local oi = old and old.__index
    mt.__index = function(tt, k)
      if is_sym(k) then fail(KEY_REFUSED, 1) end
      if oi == nil then return nil end
      if type(oi) == "function" then return oi(tt, k) end
      return oi[k]
    end
    mt.__newindex = function(_, k)
      if is_sym(k) then fail(KEY_REFUSED, 1) end
      fail(string.format("writes %s, which outlives the call: a traced cost must be a function"
        .. " of (s, a, t) alone", slot(r, t, k)), 1)
    end
    debug.setmetatable(t, mt)
  end
end
local function unguard(r)
  for _, t in ipairs(r.tables) do
    debug.setmetatable(t, r.mts[t] or nil)
  end
end
-- The first change since the walk, described; and puts everything back.
local function changes(r)
  local what
  for _, t in ipairs(r.tables) do
    local copy, n, m = r.snap[t], 0, 0
    for k, v in rawnext, t do
      n = n + 1
      if not what and not same(copy[k], v) then what = slot(r, t, k) end
    end
    for _ in rawnext, copy do m = m + 1 end
    if not what and n ~= m then
      for k in rawnext, copy do
        if rawget(t, k) == nil then what = slot(r, t, k) break end
      end
    end
    if what then break end
  end
  if not what then
    for _, f in ipairs(r.funcs) do
      local ups = r.ups[f]
      for i = 1, #ups do
        local un, x = debug.getupvalue(f, i)
        if not same(ups[i], x) then
          local info = debug.getinfo(f, "S")
          local src = info.source
          if src:sub(1, 1) == "@" then src = src:sub(2) end
          what = string.format("the upvalue `%s` of the function at %s:%d", un, src,
            info.linedefined or 0)
          break
        end
      end
      if what then break end
    end
  end
  if not what then return nil end
  for _, t in ipairs(r.tables) do
    local copy = r.snap[t]
    for k in rawnext, t do
      if copy[k] == nil then rawset(t, k, nil) end
    end
    for k, v in rawnext, copy do rawset(t, k, v) end
  end
  for _, f in ipairs(r.funcs) do
    local ups = r.ups[f]
    for i = 1, #ups do debug.setupvalue(f, i, ups[i]) end
  end
  return string.format("changes %s during a call, which the program cannot do: a traced cost"
    .. " must be a function of (s, a, t) alone", what)
end

-- Tables made during the call (`local W = {}; W[19] = 100`, `{ [3] = true }`,
-- another function's `return { … }`) do not exist when the guards above are set,
-- and a state value as a key of one is a plain lookup that gives nil: the
-- trace would record only the "absent" branch. So while a function that
-- makes tables runs, a count hook looks, before every instruction, at the
-- registers its table-making instructions (TNEW, TDUP) write: a table
-- there that the trace has not seen gets a guard that refuses a state value
-- as a key and is otherwise invisible (new keys are written, a metatable
-- the script sets is kept and used, `getmetatable` gives the script's).
-- The instruction after TNEW/TDUP is in the same frame, so every new table
-- is guarded before the script can use it; guarding a table twice or one
-- that was not new changes nothing. The opcodes are LuaJIT 2.1's, checked
-- on functions compiled for the purpose.
local TNEW, TDUP, rshift = 52, 53, require("bit").rshift
local function ops_of(f)
  local set, pc = {}, 0
  while true do
    local ins = funcbc(f, pc)
    if not ins then return set end
    set[band(ins, 0xff)] = true
    pc = pc + 1
  end
end
local tables_checked = ops_of(function() return {} end)[TNEW]
  and ops_of(function() return { 1, 2 } end)[TDUP]
  and not ops_of(function(x) return x end)[TNEW]
-- For each Lua function of the user's (a chunk from `load` included, whose
-- `what` is "main"): the registers (as 1-based slots) that its TNEW and
-- TDUP write, or false.
local makers = setmetatable({}, { __mode = "k" })
local function maker_slots(f)
  local m = makers[f]
  if m ~= nil then return m end
  m = false
  local info = debug.getinfo(f, "S")
  if info.what ~= "C" and info.source:sub(1, 6) ~= "=hetbo" and not plain_fn[f] then
    local pc, seen = 0, {}
    while true do
      local ins = funcbc(f, pc)
      if not ins then break end
      local op = band(ins, 0xff)
      if op == TNEW or op == TDUP then
        local slot = band(rshift(ins, 8), 0xff) + 1
        if not seen[slot] then
          seen[slot] = true
          m = m or {}
          m[#m + 1] = slot
        end
      end
      pc = pc + 1
    end
  end
  makers[f] = m
  return m
end
-- The tables guarded as new during this trace, with the metatable each
-- had or the script gave it since (false: none); `known` the tables that
-- are not to be guarded so (the reachable ones have their own guards).
local fresh, fresh_list, known, reach_now = {}, {}, {}, nil
local function fresh_index(t, k)
  if is_sym(k) then fail(KEY_REFUSED, 1) end
  local m, oi = fresh[t], nil
  if m then oi = rawget(m, "__index") end
  if oi == nil then return nil end
  if type(oi) == "function" then return oi(t, k) end
  return oi[k]
end
local function fresh_newindex(t, k, v)
  if is_sym(k) then fail(KEY_REFUSED, 1) end
  local m, on = fresh[t], nil
  if m then on = rawget(m, "__newindex") end
  if on == nil then
    rawset(t, k, v)
  elseif type(on) == "function" then
    on(t, k, v)
  else
    on[k] = v
  end
end
local plain_guard = { __index = fresh_index, __newindex = fresh_newindex }
local function fresh_guard(m)
  if not m then return plain_guard end
  local g = {}
  for k, v in rawnext, m do g[k] = v end
  g.__index, g.__newindex = fresh_index, fresh_newindex
  return g
end
local function adopt(t)
  if known[t] or fresh[t] ~= nil or debug.getmetatable(t) == Sym then return end
  local m = debug.getmetatable(t)
  fresh[t] = m or false
  fresh_list[#fresh_list + 1] = t
  debug.setmetatable(t, fresh_guard(m))
end
local function unadopt()
  for i = #fresh_list, 1, -1 do
    local t = fresh_list[i]
    debug.setmetatable(t, fresh[t] or nil)
    fresh[t] = nil
    fresh_list[i] = nil
  end
end
-- The sandbox's getmetatable and setmetatable see through the guards.
do
  local getmetatable_, setmetatable_ = getmetatable, setmetatable
  local function own(t)
    local m = fresh[t]
    if m == nil and reach_now then m = reach_now.mts[t] end
    return m
  end
  base.getmetatable = function(x)
    if not prog or type(x) ~= "table" then return getmetatable_(x) end
    local m = own(x)
    if m == nil then
      m = getmetatable_(x)
      -- A prelude table the script can now index (the metatable of s).
      if type(m) == "table" then adopt(m) end
      return m
    end
    if not m then return nil end
    local p = rawget(m, "__metatable")
    if p ~= nil then return p end
    return m
  end
  base.setmetatable = function(t, m)
    if prog and type(t) == "table" then
      if m ~= nil and type(m) ~= "table" then
        error("bad argument #2 to 'setmetatable' (nil or table expected)", 2)
      end
      if fresh[t] ~= nil then
        local cur = fresh[t]
        if cur and rawget(cur, "__metatable") ~= nil then
          error("cannot change a protected metatable", 2)
        end
        fresh[t] = m or false
        debug.setmetatable(t, fresh_guard(m))
        return t
      end
      if known[t] then
        -- A table it can reach, or s or a (which the per-state loop reuses).
        local name = reach_now and reach_now.names[t] or "`s` or `a`"
        fail(string.format("sets the metatable of %s, which outlives the call: a traced cost"
          .. " must be a function of (s, a, t) alone", name), 1)
      end
    end
    return setmetatable_(t, m)
  end
end
made_while_tracing = function(t)
  if prog then adopt(t) end
end

-- A task's parameters as its functions see them (`p.w_angle`): read-only,
-- and a name the task did not declare is an error naming the ones it did,
-- on both paths. `vals` holds the values by name.
local function params_proxy(vals, names, on_write)
  return setmetatable({}, {
    __index = function(_, k)
      local v = vals[k]
      if v == nil then
        error(string.format("p.%s does not exist: the task's params are %s", tostring(k),
          #names > 0 and table.concat(names, ", ") or "none (params = { name = default, … } in task{…})"), 2)
      end
      return v
    end,
    __newindex = on_write or function(_, k)
      error(string.format("writes p.%s: a task's parameters are read-only", tostring(k)), 2)
    end,
  })
end

-- The table `p` of a task with parameters `names` (defaults `values`) and
-- the table of its values, which `P.set_params` changes between episodes.
function P.new_params(names, values)
  local vals = {}
  for i = 1, #names do vals[names[i]] = values[i] end
  return params_proxy(vals, names), vals
end
function P.set_params(vals, names, values)
  for i = 1, #names do vals[names[i]] = values[i] end
end
-- `fn` called with the task's parameters `p` after its own arguments.
function P.with_params(fn, p, terminal)
  if terminal then return function(s) return fn(s, p) end end
  return function(s, a, t) return fn(s, a, t, p) end
end

-- Runs `fn` on symbolic s (nobs entries), a (nact entries, none for a
-- terminal cost), t and, with `names`, the task's parameters p; returns the
-- instructions (the last one the value, times `sign`), or nil and why the
-- function cannot be traced. A parameter is an input of the program, not a
-- constant, so one trace serves every value a tuner gives it.
function P.trace(fn, nobs, nact, sign, terminal, names)
  if not eq_checked or not tables_checked then
    return nil, "this LuaJIT's bytecode is not the one hetbo checks branches in"
  end
  local pvals, psym = {}, nil
  if names then
    psym = params_proxy(pvals, names, function(_, k)
      fail(string.format("writes p.%s: a task's parameters are read-only", tostring(k)), 1)
    end)
  end
  prog = {}
  failure = nil
  local s = setmetatable({}, trace_index_mt("s", nobs))
  local a = setmetatable({}, trace_index_mt("a", nact))
  for i = 1, nobs do s[i] = emit(K_OBS, i - 1) end
  for i = 1, nact do a[i] = emit(K_ACT, i - 1) end
  local t = (not terminal) and emit(K_TIME, 0) or nil
  if names then
    for i = 1, #names do pvals[names[i]] = emit(K_PARAM, i - 1) end
  end
  local reach = reach_from(fn, { [s] = true, [a] = true, [psym or s] = true })
  known = { [s] = true, [a] = true, [Sym] = true }
  if psym then known[psym] = true end
  for _, tb in ipairs(reach.tables) do known[tb] = true end
  local ran = {}
  local getinfo, getlocal, sethook = debug.getinfo, debug.getlocal, debug.sethook
  local require_ = rawget(base, "require")
  local counting = false
  local function hook(event)
    if event == "count" then
      -- Before each instruction: guard what the function's TNEW/TDUP made.
      local info = getinfo(2, "f")
      local slots = info and makers[info.func]
      if slots then
        for i = 1, #slots do
          local _, v = getlocal(2, slots[i])
          if type(v) == "table" then adopt(v) end
        end
      end
      return
    end
    local info = getinfo(2, "f")
    if info then
      if info.func == require_ and not failure then
        -- A module's tables were not reachable before the call.
        failure = where(3) .. ": calls require during the call: a traced cost reaches its"
          .. " modules through upvalues (`local m = require(…)` outside the function)"
      end
      ran[info.func] = true
      if maker_slots(info.func) and not counting then
        counting = true
        sethook(hook, "c", 1)
      end
    end
  end
  -- The hook runs in the interpreter only: no compiled code while tracing.
  jit.flush()
  jit.off()
  guard(reach)
  reach_now = reach
  local limit = ctr[1]
  ctr[1] = math.min(limit, TRACE_BUDGET)
  tracing_budget = true
  sethook(hook, "c")
  ctr[0] = 0
  local ok, r
  if terminal then ok, r = pcall(fn, s, psym) else ok, r = pcall(fn, s, a, t, psym) end
  sethook()
  tracing_budget = false
  ctr[1] = limit
  unadopt()
  reach_now = nil
  known = {}
  unguard(reach)
  jit.on()
  local changed = changes(reach)
  local out = prog
  prog = nil
  -- The first thing the trace could not see, if it saw one before an error.
  if failure then return nil, failure end
  if not ok then
    -- LuaJIT compares a number with a table without asking the metatable.
    local why = tostring(r):gsub("attempt to compare %a+ with %a+",
      "compares a state value with <, <=, > or >=: a traced cost cannot branch on the state")
    return nil, why
  end
  if changed then return nil, changed end
  if getmetatable(r) ~= Sym then
    if type(r) ~= "number" then
      return nil, string.format("returned a %s, not a number", type(r))
    end
    prog = out
    r = emit(K_CONST, r)
    prog = nil
  end
  for f in pairs(ran) do
    local info = debug.getinfo(f, "S")
    local pc = info.what ~= "C" and info.source:sub(1, 6) ~= "=hetbo" and not plain_fn[f]
      and first_eq(f)
    if pc then
      local src = info.source
      if src:sub(1, 1) == "@" then src = src:sub(2) end
      return nil, string.format("%s:%d: compares values with == or ~=: a traced cost cannot"
        .. " branch on the state", src, funcinfo(f, pc).currentline or 0)
    end
  end
  if sign < 0 then
    prog = out
    emit(K_UN, UN.neg, r[ID])
    prog = nil
  elseif r[ID] ~= #out / 4 - 1 then
    -- The value must be the last instruction: −(−r) has r's bits.
    prog = out
    emit(K_UN, UN.neg, emit(K_UN, UN.neg, r[ID])[ID])
    prog = nil
  end
  return out
end

base.__hb_tick = tick

-- `load` of source text only, in a fresh sandbox; bytecode is refused.
function base.load(chunk, name, mode, env)
  if type(chunk) ~= "string" then
    error("load: only a source string is allowed in hetbo scripts", 2)
  end
  if chunk:byte(1) == 27 then
    error("load: binary (bytecode) chunks are not allowed in hetbo scripts", 2)
  end
  if mode ~= nil and mode ~= "t" then
    error("load: only mode \"t\" (text) is allowed in hetbo scripts", 2)
  end
  return P.host_load(chunk, name or "=(load)", env)
end

-- Strings share one metatable; lock it so a script cannot change it.
getmetatable("").__metatable = false

local base_mt = {
  __index = function(_, k)
    if forbidden[k] then
      error(string.format("`%s` is not available in hetbo scripts (sandbox)", tostring(k)), 2)
    end
    return nil
  end,
}
setmetatable(base, base_mt)
for _, k in ipairs({ "execute", "exit", "remove", "rename", "tmpname", "getenv", "setlocale" }) do
  base.os[k] = nil
end
setmetatable(base.os, {
  __index = function(_, k)
    error(string.format("`os.%s` is not available in hetbo scripts (sandbox)", tostring(k)), 2)
  end,
})

-- A fresh environment per chunk: globals a script defines stay its own.
function P.new_env()
  -- __index is the table itself (not a function) so that a sandbox error
  -- raised by `base`'s own __index points at the user's line.
  return setmetatable({}, { __index = base })
end

-- Runs a loaded user chunk with a fresh budget.
function P.run(f, ...)
  ctr[0] = 0
  return f(...)
end

-- Definition site of a user function, for error messages.
function P.defined(f)
  local info = debug.getinfo(f, "S")
  local src = info.source or "?"
  if src:sub(1, 1) == "@" then src = src:sub(2) end
  return src, info.linedefined or 0
end

local function bad(c)
  return type(c) ~= "number" or c ~= c or c == inf or c == -inf
end

-- Batch running cost over FFI views of the batch (rollouts × horizon).
-- `sign` is 1 for a cost and -1 for a reward. The generated loop fills two
-- reused tables and calls the user's per-state function; on a bad return it
-- stops and reports the element index and the value.
local running_cache = {}
-- With `raw`, a non-finite number is a value like any other (the check of
-- a traced program against the function wants it); only a non-number stops.
function P.make_running(fn, sign, nobs, nact, raw)
  local key = nobs .. ":" .. nact .. ":" .. sign .. ":" .. tostring(raw)
  local maker = running_cache[key]
  if not maker then
    local fill_s, fill_a = {}, {}
    for i = 1, nobs do fill_s[i] = string.format("s[%d] = o[bo + %d]", i, i - 1) end
    for i = 1, nact do fill_a[i] = string.format("u[%d] = a[ba + %d]", i, i - 1) end
    local neg = sign < 0 and "-" or ""
    local src = string.format([[
local ffi, ctr, bad, fn, smt, umt = ...
local s, u = setmetatable({}, smt), setmetatable({}, umt)
for i = 1, %d do s[i] = 0 end
for i = 1, %d do u[i] = 0 end
return function(po, pa, pout, m, T)
  local o = ffi.cast("const double*", po)
  local a = ffi.cast("const double*", pa)
  local out = ffi.cast("double*", pout)
  for j = 0, m - 1 do
    for t = 0, T - 1 do
      local k = j * T + t
      local bo, ba = k * %d, k * %d
      %s
      %s
      ctr[0] = 0
      local c = fn(s, u, t)
      if %s then return k, c end
      out[k] = %sc
    end
  end
  return nil
end
]], nobs, nact, nobs, nact, table.concat(fill_s, "; "), table.concat(fill_a, "; "),
      raw and 'type(c) ~= "number"' or "bad(c)", neg)
    maker = assert(loadstring(src, "=hetbo batch cost"))
    running_cache[key] = maker
  end
  return maker(ffi, ctr, bad, fn, index_mt("s", nobs), index_mt("a", nact))
end

-- Batch terminal cost over `m` last observations.
function P.make_terminal(fn, sign, nobs, raw)
  local s = setmetatable({}, index_mt("s", nobs))
  local bad = raw and function(c) return type(c) ~= "number" end or bad
  for i = 1, nobs do s[i] = 0 end
  return function(po, pout, m)
    local o = ffi.cast("const double*", po)
    local out = ffi.cast("double*", pout)
    for j = 0, m - 1 do
      local bo = j * nobs
      for i = 1, nobs do s[i] = o[bo + i - 1] end
      ctr[0] = 0
      local c = fn(s)
      if bad(c) then return j, c end
      out[j] = sign * c
    end
    return nil
  end
end

-- One call of a per-state function on arrays given as tables.
function P.call(fn, ...)
  ctr[0] = 0
  return fn(...)
end

-- One call of a cost, reward, terminal or done function on a state s and
-- an action a (tables of numbers; a may be absent), whose entries out of
-- range are errors as in the batch loops.
function P.call_state(fn, s, a, t)
  setmetatable(s, index_mt("s", #s))
  ctr[0] = 0
  if a == nil then return fn(s) end
  setmetatable(a, index_mt("a", #a))
  return fn(s, a, t)
end

-- JIT settings: defaults are fine; make sure it is on.
jit.on()

P.base = base
return P
