-- Cart-pole (paper Table II: T = 10, M = 100, λ ∈ [1e-10, 1.2], σ_ε ∈ [1e-10, 3]):
-- BO-hetero against BO-homo and CMA-ES on the built-in cart-pole.
local cartpole = require("tasks.cartpole")

return experiment{
  task = cartpole,
  plant = builtin("cartpole", { init = "random" }),
  model = "cartpole",
  mppi = mppi{ horizon = 10, rollouts = 100 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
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
