-- Acrobot (paper Table II: T = 8, M = 30, λ ∈ [1e-10, 1.2], σ_ε ∈ [1e-10, 10]):
-- BO-hetero against BO-homo and CMA-ES on the built-in acrobot.
local acrobot = require("tasks.acrobot")

return experiment{
  task = acrobot,
  plant = builtin("acrobot", { init = "random" }),
  model = "acrobot",
  mppi = mppi{ horizon = 8, rollouts = 30 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 10.0},
  },
  methods = {
    bo{ name = "bo_hetero" },  -- hetbo's default bo{} (docs/benchmark.md)
    bo{ name = "bo_homo", noise = homo() },  -- the same with constant noise
    cmaes{},  -- population 4 + ⌊3 ln d⌋, σ0 = 0.3 of each range
    random{},
  },
  -- Every method starts at the same poor point (paper §V-D).
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 30,
  episodes = 3,
  steps = 200,
  seed = 1,
}
