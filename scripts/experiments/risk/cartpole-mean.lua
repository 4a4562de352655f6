-- The mean-objective default bo{} on cartpole.lua's budget (20 points × 5
-- episodes, the same start and seeds): what a user who does not ask for the
-- bad days gets. The benchmark scores its recommendations by the 10th
-- percentile of their fresh episodes, like everyone else's.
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
    bo{ name = "bo_mean" },
  },
  safety = { min_return = -100 },  -- failures counted, nothing refused
  start = { lambda = 1.0, sigma = 1.0 },
  iterations = 20,
  episodes = 5,
  steps = 200,
  seed = 1,
}
