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

local function over_budget()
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

local function tagged(kind, t, level)
  if type(t) ~= "table" then
    error(string.format("%s{…} expects a table of settings, got %s", kind, type(t)), level + 1)
  end
  local file, line = caller(level + 1)
  meta[t] = { kind = kind, file = file, line = line }
  return t
end

-- Table constructors: name{ key = value, … }.
local ctors = {}
for _, k in ipairs({ "task", "search_space", "mppi", "experiment", "bo", "cmaes", "random",
  "grid", "kernel_features", "zenoh", "robot" }) do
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
    local r = tagged(kind, t, 2) -- not a tail call: `caller` counts frames
    return r
  end
end
ctors.ucb = positional("ucb", { "kappa" })
ctors.ei = positional("ei", { "xi" })
ctors.aei = positional("aei", {})
ctors.homo = positional("homo", {})
ctors.poly = positional("poly", { "degree", "basis" })
ctors.builtin = positional("builtin", { "model", "options" })
ctors.prior = positional("prior", { "path", "options" })
ctors.lognormal = positional("lognormal", { "mu", "sigma" })
ctors.normal = positional("normal", { "mu", "sigma" })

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
function P.make_running(fn, sign, nobs, nact)
  local key = nobs .. ":" .. nact .. ":" .. sign
  local maker = running_cache[key]
  if not maker then
    local fill_s, fill_a = {}, {}
    for i = 1, nobs do fill_s[i] = string.format("s[%d] = o[bo + %d]", i, i - 1) end
    for i = 1, nact do fill_a[i] = string.format("u[%d] = a[ba + %d]", i, i - 1) end
    local neg = sign < 0 and "-" or ""
    local src = string.format([[
local ffi, ctr, bad, fn = ...
local s, u = {}, {}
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
      if bad(c) then return k, c end
      out[k] = %sc
    end
  end
  return nil
end
]], nobs, nact, nobs, nact, table.concat(fill_s, "; "), table.concat(fill_a, "; "), neg)
    maker = assert(loadstring(src, "=hetbo batch cost"))
    running_cache[key] = maker
  end
  return maker(ffi, ctr, bad, fn)
end

-- Batch terminal cost over `m` last observations.
function P.make_terminal(fn, sign, nobs)
  local s = {}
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

-- JIT settings: defaults are fine; make sure it is on.
jit.on()

P.base = base
return P
