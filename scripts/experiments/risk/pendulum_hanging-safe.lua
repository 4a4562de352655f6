-- pendulum_hanging.lua's quantile objective with safe exploration: BO
-- proposes no setting whose predicted probability of an episode below
-- 765 000 (no swing-up) exceeds 0.1, and stays near settings seen safe
-- where its model is unsure. Only BO can predict a failure, so only BO runs
-- here; pendulum_hanging.lua's other methods count failures, nothing more.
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
    bo{ name = "bo_hetero_safe" },
    bo{ name = "bo_homo_safe", noise = homo() },
  },
  objective = quantile(0.1),
  safety = { min_return = 765000, probability = 0.1 },
  start = { lambda = 1.0, sigma = 1.0 },
  iterations = 20,
  episodes = 5,
  steps = 200,
  seed = 1,
}
