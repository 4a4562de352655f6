-- The baseline of docs/benchmark.md's stage 3: experiments/cartpole_weights.lua
-- with the cost's weights fixed at their defaults, tuning λ and σ_ε alone on
-- the same budget (40 iterations × 3 episodes), the same start and the same
-- episodes; at the default weights its episodes are cartpole.lua's.
local cartpole = require("tasks.cartpole_weights")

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
    bo{ name = "bo_hetero" },  -- hetbo's default bo{}
  },
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 40,
  episodes = 3,
  steps = 200,
  seed = 1,
}
