-- cartpole.lua's quantile objective with safe exploration: BO proposes no
-- setting whose predicted probability of an episode below −100 (a falling
-- pole) exceeds 0.1, and stays near settings seen safe where its model is
-- unsure. Model-free tuners cannot predict a failure, so only BO runs here;
-- cartpole.lua's CMA-ES and random search are the same runs with safety
-- counted, not applied.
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
    bo{ name = "bo_hetero_safe" },
    bo{ name = "bo_homo_safe", noise = homo() },
  },
  objective = quantile(0.1),
  safety = { min_return = -100, probability = 0.1 },
  start = { lambda = 1.0, sigma = 1.0 },
  iterations = 20,
  episodes = 5,
  steps = 200,
  seed = 1,
}
