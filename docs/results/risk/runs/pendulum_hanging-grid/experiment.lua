-- The grid that fixed pendulum_hanging.lua's failure bound:
--   hetbo grid experiment.lua --points 12 --repeats 10
local pendulum = require("tasks.pendulum")
return experiment{
  task = pendulum,
  plant = builtin("pendulum", { init = "nominal" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  search_space = search_space{ lambda = {1e-10, 1.2}, sigma = {1e-10, 3.0} },
  tuner = bo{},
  iterations = 20, episodes = 10, steps = 200, seed = 1,
}
