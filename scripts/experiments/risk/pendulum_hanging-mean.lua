-- pendulum_hanging.lua with the default objective, the mean: what a user
-- who does not ask for the bad days gets, scored on the same 10th
-- percentile by the risk report.
local pendulum = require("tasks.pendulum")

return experiment{
  task = pendulum,
  plant = builtin("pendulum", { init = "nominal" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  methods = {
    bo{ name = "bo_mean" },
  },
  safety = { min_return = 765000 },  -- failures counted, nothing refused
  start = { lambda = 1.0, sigma = 1.0 },
  iterations = 20,
  episodes = 5,
  steps = 200,
  seed = 1,
}
