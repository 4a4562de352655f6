-- Cart-pole tuning the cost's angle and position weights beside λ and σ_ε
-- (d = 4): tasks/cartpole_weights.lua, whose return is the paper's reward
-- whatever the weights. Everything else is experiments/cartpole.lua's, so
-- at the default weights both run the same episodes.
local cartpole = require("tasks.cartpole_weights")

return experiment{
  task = cartpole,
  plant = builtin("cartpole", { init = "random" }),
  model = "cartpole",
  mppi = mppi{ horizon = 10, rollouts = 100 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
    params = {
      w_angle = {10, 5000, scale = "log"},
      w_pos = {0.01, 100, scale = "log"},
    },
  },
  methods = {
    bo{ name = "bo_hetero" },  -- hetbo's default bo{}: SE-ARD and 8 design points at d = 4
    bo{ name = "bo_homo", noise = homo() },
    cmaes{},  -- population 4 + ⌊3 ln 4⌋ = 8
    random{},
  },
  -- The same poor start as experiments/cartpole.lua, at the default weights.
  start = { lambda = 0.05, sigma = 0.1, w_angle = 500, w_pos = 1 },
  iterations = 40,
  episodes = 3,
  steps = 200,
  seed = 1,
}
